"""The model-hierarchy study (crane_pin.studies.models, ``crane-pin study models``).

Test cranes are built from specs: frictionless drives, no pivot damping and no drag unless a test
wants them, so the reduced models' assumptions hold exactly and only the one under test breaks.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from crane_pin.analysis import DrivenDynamics
from crane_pin.cli import app
from crane_pin.description import AxisSpec, CraneSpec, HookSpec, RopeSpec, to_urdf
from crane_pin.dynamics import CraneDynamics
from crane_pin.exceptions import SimulationError
from crane_pin.model import load, load_urdf_string
from crane_pin.reference import exact_period, small_angle_period
from crane_pin.studies import models as ms

RNG = np.random.default_rng(20261216)


def _crane(rope_mass_per_length: float, hook_mass: float = 100.0, length: float = 10.0,
           point_mass: bool = True):
    axis = AxisSpec(mass=100.0, lower=-50.0, upper=50.0, force_limit=1e6, speed_limit=2.0)
    spec = CraneSpec(name="study_twin", height=length + 5.0, gantry=axis, trolley=axis,
                     rope=RopeSpec(length=length, mass_per_length=rope_mass_per_length,
                                   swing_limit=2.0),
                     hook=HookSpec(mass=hook_mass, size=(0.4, 0.4, 0.4), point_mass=point_mass))
    return load_urdf_string(to_urdf(spec), "study_twin")


def _rows(study):
    return {r["model"]: r for r in study.rows}


def _runs(study):
    return {r.name: r for r in study.runs}


def test_small_amplitude_still_air_models_agree_to_the_linearisation_error():
    crane = _crane(rope_mass_per_length=0.1)  # rope/hook mass 0.01
    theta0, length = 0.01, 10.0
    plan = ms.make_scenario(crane, "free", 20.0, {"rope_1_sway_x": theta0})
    study = ms.model_study(crane, plan, max_links=2, engine="pinocchio")
    rows = _rows(study)
    assert study.finest == "chain2"
    assert set(rows) == {"pendulum", "linear_pendulum", "damped_hook", "aksjonov8",
                         "linear_statespace", "multibody", "chain2"}
    linearisation = length * theta0 ** 2  # the linear output drops L(1 − cos θ) ≈ L θ²/2
    for name in ("linear_pendulum", "linear_statespace"):
        assert 0.1 * linearisation < rows[name]["hook_error_peak_m"] < linearisation, name
    # the nonlinear planar models are the rigid rope and hook exactly (no drag, no damping);
    # what is left is the light rope's flexibility, far below the linearisation error
    for name in ("pendulum", "damped_hook", "aksjonov8", "multibody"):
        assert rows[name]["hook_error_peak_m"] < 0.05 * linearisation, name
    runs = _runs(study)
    np.testing.assert_allclose(runs["pendulum"].hook, runs["multibody"].hook, atol=1e-7)


def test_nonlinear_period_is_the_elliptic_one_and_the_linear_row_misses_it():
    crane = _crane(rope_mass_per_length=0.0)
    theta0 = math.pi / 4
    plan = ms.make_scenario(crane, "free", 60.0, {"rope_1_sway_x": theta0})
    study = ms.model_study(crane, plan, models=["pendulum", "linear_pendulum", "multibody"],
                           engine="pinocchio")
    rows = _rows(study)
    length = ms.derive(crane).length
    assert rows["pendulum"]["period_s"] == pytest.approx(exact_period(theta0, length), rel=2e-5)
    assert rows["multibody"]["period_s"] == pytest.approx(exact_period(theta0, length), rel=2e-5)
    assert rows["linear_pendulum"]["period_s"] == pytest.approx(small_angle_period(length),
                                                                rel=2e-5)
    # physics reference §6.1: T/T0 = 1.039973 at 45°
    ratio = rows["pendulum"]["period_s"] / rows["linear_pendulum"]["period_s"]
    assert ratio == pytest.approx(1.039973, abs=5e-5)
    assert rows["linear_pendulum"]["hook_error_peak_m"] > 1.0  # a large-amplitude phase slip


def test_heavy_rope_chain_converges_at_the_rate_of_its_discretisation():
    """A chain of N uniform rods converges to the continuous rope as 1/N² in its first mode
    (physics reference §6.4): successive period changes shrink 4× per doubling of N."""
    crane = _crane(rope_mass_per_length=20.0)  # rope/hook mass 2
    plan = ms.make_scenario(crane, "free", 60.0, {"rope_1_sway_x": 0.02})
    study = ms.model_study(crane, plan, models=["multibody", "chain2", "chain4", "chain8"],
                           max_links=8)
    periods = {r["model"]: r["period_s"] for r in study.rows}
    assert study.finest == "chain8"
    steps = [periods["chain2"] - periods["multibody"], periods["chain4"] - periods["chain2"],
             periods["chain8"] - periods["chain4"]]
    assert all(s > 0 for s in steps)  # from below: rods are stiffer than the rope
    assert 3.2 < steps[1] / steps[2] < 4.8  # second order (first order would give 2)
    errors = [_rows(study)[m]["hook_error_rms_m"] for m in ("multibody", "chain2", "chain4")]
    assert errors[0] > errors[1] > errors[2]


def test_eight_state_model_equals_ten_state_with_the_rope_held():
    crane = load("inteco_3d_crane")
    plan = ms.make_scenario(crane, "free", 5.0, {"rope_1_sway_x": 0.2, "rope_1_sway_y": -0.1},
                            {"rope_1_sway_y": 0.3})
    assert "ma10" in ms.applicable_models(crane)
    study = ms.model_study(crane, plan, models=["aksjonov8", "ma10"], engine="pinocchio")
    runs = _runs(study)
    np.testing.assert_allclose(runs["ma10"].hook, runs["aksjonov8"].hook, atol=1e-9)
    np.testing.assert_allclose(runs["ma10"].sway, runs["aksjonov8"].sway, atol=1e-8)
    assert np.ptp(runs["ma10"].sway[:, 1]) > 0.1  # really 3-D


def test_ten_state_model_follows_the_hoist():
    crane = load("inteco_3d_crane")
    plan = ms.make_scenario(crane, "transport", 4.0)
    study = ms.model_study(crane, plan, models=["ma10", "multibody"])
    runs = _runs(study)
    drop = runs["multibody"].hook[0, 2] - runs["multibody"].hook[-1, 2]
    assert drop > 0.1  # the transport scenario lowers the rope
    assert abs(runs["ma10"].hook[-1, 2] - runs["multibody"].hook[-1, 2]) < 1e-3 * drop


def _foreign_urdf() -> tuple[str, dict[str, str]]:
    text = to_urdf(ms.spec_from_crane(load("shipyard_gantry")))
    for old, new in (("gantry_travel", "rail_travel"), ("trolley_travel", "crab_travel"),
                     ("rope_1_sway_x", "sheave_pitch"), ("rope_1_sway_y", "sheave_roll"),
                     ('"hook"', '"block"')):
        text = text.replace(old, new)
    return text, {"gantry": "rail_travel", "trolley": "crab_travel", "hook": "block"}


def test_models_of_a_foreign_named_urdf_use_its_roles():
    text, roles = _foreign_urdf()
    foreign = load_urdf_string(text, "foreign.urdf", roles=roles)
    native = load("shipyard_gantry")
    assert ms.derive(foreign) == ms.derive(native)
    assert ms.spec_from_crane(foreign).rope == ms.spec_from_crane(native).rope
    plan = ms.make_scenario(foreign, "free", 10.0, {"sheave_pitch": 0.05})
    study = ms.model_study(foreign, plan, models=["pendulum", "damped_hook", "multibody"],
                           max_links=2, engine="pinocchio")
    assert "gantry=rail_travel" in study.derivation[0] and "hook=block" in study.derivation[0]
    reference = ms.model_study(native, ms.make_scenario(native, "free", 10.0,
                                                        {"rope_1_sway_x": 0.05}),
                               models=["pendulum", "damped_hook", "multibody"], max_links=2,
                               engine="pinocchio")
    for mine, theirs in zip(study.rows, reference.rows):
        assert mine["model"] == theirs["model"]
        assert mine["hook_error_rms_m"] == pytest.approx(theirs["hook_error_rms_m"], rel=1e-6,
                                                         abs=1e-9)


@pytest.mark.parametrize("name", ["shipyard_gantry", "inteco_3d_crane"])
def test_derived_spec_has_the_cranes_dynamics(name):
    crane = load(name)
    twin = load_urdf_string(to_urdf(ms.spec_from_crane(crane)), "derived")
    assert twin.joint_names == crane.joint_names
    a, b = CraneDynamics(crane), CraneDynamics(twin)
    for _ in range(20):
        q = crane.q0 + RNG.uniform(-0.3, 0.3, crane.nq)
        v = RNG.uniform(-0.5, 0.5, crane.nv)
        u = RNG.uniform(-1.0, 1.0, a.nu) * crane.force_limits * 0.1
        w = RNG.uniform(-15.0, 15.0, 2)
        np.testing.assert_allclose(b.acceleration(q, v, u, w), a.acceleration(q, v, u, w),
                                   rtol=1e-9, atol=1e-9)


def test_driven_crane_follows_the_commanded_accelerations():
    crane = load("shipyard_gantry_chain")
    driven, armature = ms.driven_crane(crane)
    exact, heavy = DrivenDynamics(CraneDynamics(crane)), CraneDynamics(driven)
    for _ in range(10):
        q = crane.q0 + RNG.uniform(-0.2, 0.2, crane.nq)
        v = RNG.uniform(-0.3, 0.3, crane.nv)
        a = RNG.uniform(-0.5, 0.5, 2)
        w = RNG.uniform(-15.0, 15.0, 2)
        want = exact.acceleration(q, v, a, w)
        got = heavy.acceleration(q, v, armature * a, w)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * np.abs(want).max())


def test_validity_map_reads_the_sweep_rows():
    rows = [{"axis": "amplitude", "value": v, "unit": "rad", "model": "linear_pendulum",
             "finest": "multibody", "hook_error_peak_m": e, "hook_error_rms_m": e,
             "within_tolerance": e <= ms.TOLERANCE_M}
            for v, e in ((0.02, 0.001), (0.1, 0.004), (0.4, 0.2))]
    rows += [dict(r, model="multibody", hook_error_peak_m=0.0, within_tolerance=True)
             for r in rows]
    (line,) = ms.validity_map(rows)
    assert line == ("`linear_pendulum` is within 1 cm of the finest model for amplitude ≤ "
                    "0.1 rad.")


def test_validity_sweep_on_one_axis(tmp_path):
    crane = _crane(rope_mass_per_length=0.0)
    rows = ms.validity_sweep(crane, duration=8.0, axes=["amplitude"])
    lin = [r for r in rows if r["model"] == "linear_pendulum"]
    assert [r["value"] for r in lin] == list(ms.SWEEP["amplitude"])
    errors = [r["hook_error_peak_m"] for r in lin]
    assert errors == sorted(errors)  # the small-angle error grows with the amplitude
    assert lin[0]["within_tolerance"] and not lin[-1]["within_tolerance"]
    paths = ms.write_validity(rows, tmp_path)
    assert "`linear_pendulum` is within 1 cm" in paths[1].read_text()


def test_cli_writes_the_table(tmp_path):
    out = tmp_path / "study"
    result = CliRunner().invoke(app, ["study", "models", "shipyard_gantry", "--scenario", "gust",
                                      "--duration", "12", "--max-links", "1", "-o", str(out)])
    assert result.exit_code == 0, result.output
    with (out / "models.csv").open() as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert tuple(reader.fieldnames) == ms.COLUMNS
    assert [r["model"] for r in rows] == ["pendulum", "linear_pendulum", "damped_hook",
                                          "aksjonov8", "linear_statespace", "multibody"]
    assert float(rows[-1]["hook_error_peak_m"]) == 0.0
    # in a gust the undamped, drag-free models miss by far more than the damped hook
    assert float(rows[2]["hook_error_peak_m"]) < 0.2 * float(rows[0]["hook_error_peak_m"])
    for name in ("models.md", "models_hook_paths.png", "models_error_time.png",
                 "models_error_states.png"):
        assert (out / name).stat().st_size > 0
    assert "equivalent length l = I/S" in result.output


def test_cli_bad_scenario_exits_2(tmp_path):
    result = CliRunner().invoke(app, ["study", "models", "shipyard_gantry", "--scenario",
                                      "storm", "-o", str(tmp_path)])
    assert result.exit_code == 2
    assert "scenario 'storm'" in result.output


def test_multirope_crane_is_the_finest_model_and_sets_the_equivalent_length():
    """Two parallel ropes: the block translates, so its equivalent length is the rope's 24 m
    (README, multi-rope modes), not I/S about the suspension point."""
    crane = load("shipyard_gantry_2rope")
    assert ms.applicable_models(crane)[-1] == "multirope"
    d = ms.derive(crane)
    assert d.length == pytest.approx(24.0, rel=0.01)
    plan = ms.make_scenario(crane, "free", 20.0)
    study = ms.model_study(crane, plan, models=["pendulum", "damped_hook"])
    rows = _rows(study)
    assert study.finest == "multirope"
    assert rows["pendulum"]["period_s"] == pytest.approx(rows["multirope"]["period_s"], rel=1e-3)
    assert rows["damped_hook"]["hook_error_peak_m"] < ms.TOLERANCE_M
    with pytest.raises(SimulationError, match="still air"):
        ms.make_scenario(crane, "gust")
