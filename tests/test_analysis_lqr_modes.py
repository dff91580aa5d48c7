"""LQR baseline margins, chain modes against a free simulation, and the ``analyze`` CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from forked import case_key, fork_tests, outcome
from typer.testing import CliRunner

import crane_pin.cli.analyze  # noqa: F401  (registers the command)
from crane_pin.analysis import (
    channel,
    closed_loop,
    design_lqr,
    equilibrium,
    linearize,
    loop_transfer,
    margins,
)
from crane_pin.cli.app import app
from crane_pin.description import AxisSpec, CraneSpec, HookSpec, RopeSpec, to_urdf
from crane_pin.exceptions import AnalysisError
from crane_pin.model import load, load_urdf_string
from crane_pin.simulation import simulate


def _axis(mass: float) -> AxisSpec:
    return AxisSpec(mass=mass, lower=-50.0, upper=50.0, force_limit=1e6, speed_limit=10.0)


@pytest.mark.parametrize("inputs", ["force", "acceleration"])
def test_lqr_loop_has_the_lqr_guaranteed_margins(inputs):
    crane = load("shipyard_gantry")
    sys = linearize(crane, at=equilibrium(crane, wind=[10.0, 0.0]), inputs=inputs)
    design = design_lqr(sys, crane=crane)
    assert np.all(design.poles.real < 0)
    assert np.all(np.linalg.eigvals(closed_loop(design).A).real < 0)
    for name in design.inputs:
        m = margins(loop_transfer(design, name))
        # Safonov–Athans: diagonal R gives PM >= 60 deg and no upward gain limit per channel
        assert m.phase_margin_deg >= 60.0
        assert m.gain_margin_db == math.inf or m.gain_margin_db <= -6.0 + 1e-6


def test_margins_of_a_known_loop():
    """L(s) = 2/(s+1)^3: |L| = 1 at ω = √(2^(2/3) − 1), phase −180° at ω = √3 with |L| = 1/4."""
    import control as ct

    loop = ct.ss(ct.tf([2.0], [1.0, 3.0, 3.0, 1.0]))
    m = margins(loop)
    wc = math.sqrt(2 ** (2 / 3) - 1)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(4.0), abs=1e-3)
    assert m.phase_crossover_rad_s == pytest.approx(math.sqrt(3.0), rel=1e-4)
    assert m.phase_margin_deg == pytest.approx(180 - 3 * math.degrees(math.atan(wc)), abs=1e-3)


def test_lqr_needs_crane_or_weights_and_checks_shapes():
    sys = linearize(load("shipyard_gantry"))
    with pytest.raises(AnalysisError, match="need crane"):
        design_lqr(sys)
    with pytest.raises(AnalysisError, match="Q must be 8x8"):
        design_lqr(sys, Q=np.eye(3), R=np.eye(2))


def _chain_mode_frequencies_match_free_simulation() -> None:
    """Three-link rope with mass: the linear x-plane modes are the FFT peaks of the hook motion."""
    spec = CraneSpec(name="chain3", height=8.0, gantry=_axis(200.0), trolley=_axis(100.0),
                     rope=RopeSpec(length=3.0, n_links=3, mass_per_length=10.0,
                                   swing_limit=3.0),
                     hook=HookSpec(mass=10.0, point_mass=True))
    crane = load_urdf_string(to_urdf(spec), "chain3")
    sys = linearize(crane, outputs=["hook_x"])
    poles = channel(sys, "hook_x", "F_gantry").poles()
    predicted = np.sort(poles.imag[poles.imag > 1e-3])
    assert len(predicted) == 3
    dt = 0.005
    traj = simulate(crane, duration=60.0, dt=dt,
                    q0={"rope_1_sway_x": 0.01, "rope_2_sway_x": -0.01, "rope_3_sway_x": 0.01})
    x = traj.hook[:, 0] - traj.hook[:, 0].mean()
    n_fft = 8 * len(x)
    spectrum = np.abs(np.fft.rfft(x * np.hanning(len(x)), n_fft))
    omega = 2 * np.pi * np.fft.rfftfreq(n_fft, dt)
    for w in predicted:
        band = np.flatnonzero((omega > 0.9 * w) & (omega < 1.1 * w))
        i = band[np.argmax(spectrum[band])]
        a, b, c = np.log(spectrum[i - 1: i + 2])
        measured = omega[i] + 0.5 * (a - c) / (a - 2 * b + c) * (omega[1] - omega[0])
        assert measured == pytest.approx(w, rel=2e-3)


def test_cli_json_has_the_required_keys():
    result = CliRunner().invoke(app, ["analyze", "shipyard_gantry", "--wind", "10@90",
                                      "--json", "--dt", "0.1"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    for key in ("poles", "natural_frequencies_rad_s", "periods_s", "damping_ratios",
                "dc_gain_sway_per_wind", "equilibrium_sway_rad", "gain_margin_db",
                "phase_margin_deg", "discrete_poles"):
        assert key in data
    assert all(len(p) == 2 for p in data["poles"])
    # wind towards +y: the hook swings to +y, sway_y ≈ atan(F/W) with rope + hook drag
    crane = load("shipyard_gantry")
    drag = 0.5 * 1.2 * sum(b.cda for b in crane.drag_bodies) * 100.0
    assert data["equilibrium_sway_rad"][1] == pytest.approx(
        math.atan(drag / (crane.suspended_mass * 9.81)), rel=0.05)
    assert data["dc_gain_sway_per_wind"]["y"] > data["dc_gain_sway_per_wind"]["x"] > 0
    assert data["phase_margin_deg"] >= 60.0
    # along the rails the 460 t gantry barely moves: close to the fixed-pivot 2π√(r/g)
    assert max(data["periods_s"]) == pytest.approx(2 * math.pi * math.sqrt(25.0 / 9.81),
                                                   rel=0.05)


def _cli_writes_plots_and_summary(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["analyze", "inteco_3d_crane", "--input", "acceleration",
                                      "--plots", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "phase margin" in result.output
    for name in ("bode", "nichols", "pole_zero", "step"):
        png = tmp_path / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def runs(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The two longest tests below side by side in forked children
    (:func:`forked.fork_tests`; 3.9 and 3.6 s at load ~4: the 60 s chain run, the CLI's
    plots)."""
    return fork_tests(request, {
        "test_cli_writes_plots_and_summary":
        lambda: _cli_writes_plots_and_summary(tmp_path_factory.mktemp("plots")),
        "test_chain_mode_frequencies_match_free_simulation":
        _chain_mode_frequencies_match_free_simulation})


def test_chain_mode_frequencies_match_free_simulation(runs, request):
    outcome(runs[case_key(request.node)])


def test_cli_writes_plots_and_summary(runs, request):
    outcome(runs[case_key(request.node)])


@pytest.mark.parametrize("args, message", [
    (["--dt", "0"], "dt must be a finite number > 0 s, got 0.0"),
    (["--input", "jerk"], "got 'jerk'"),
    (["--wind", "fast"], "fast"),
])
def test_cli_bad_input_exits_2_with_a_message(args, message):
    result = CliRunner().invoke(app, ["analyze", "shipyard_gantry", *args])
    assert result.exit_code == 2
    assert message in result.output
