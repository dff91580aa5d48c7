"""Friction identification recovers known parameters from a noisy synthetic record.

The record is a simulation of ``shipyard_gantry`` (true values in its spec: gantry 5000 N·s/m and
5000 N, trolley 1000 N·s/m and 1000 N, pivot damping 50000 N·m·s/rad) driven by a multisine
force on both axes, with sensor noise added: 1 mm on the travel encoders, 1 mrad on the rope
angles, 5 mm/s and 2 mrad/s on the velocities.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import crane_pin.cli.identify  # noqa: F401  (registers the command)
from crane_pin.cli.app import app
from crane_pin.exceptions import IdentificationError
from crane_pin.identify import identify_friction
from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.simulation.trajectory import Trajectory

TRUTH = {"gantry_viscous": 5000.0, "gantry_coulomb": 5000.0, "trolley_viscous": 1000.0,
         "trolley_coulomb": 1000.0, "pivot_damping": 50000.0}
GUESS = {"gantry_viscous": 2500.0, "gantry_coulomb": 10000.0, "trolley_viscous": 2000.0,
         "trolley_coulomb": 500.0, "pivot_damping": 100000.0}


def _excitation(t, q, v, w):
    # Multisine with a slowly varying amplitude: slow and fast passes tell viscous from Coulomb.
    env = 0.6 + 0.4 * np.sin(2 * np.pi * t / 70)
    return env * np.array([40e3 * np.sin(2 * np.pi * t / 25) + 15e3 * np.sin(2 * np.pi * t / 9 + 1),
                           12e3 * np.sin(2 * np.pi * t / 17 + 0.5)
                           + 5e3 * np.sin(2 * np.pi * t / 6.3)])


@pytest.fixture(scope="module")
def record_csv(tmp_path_factory):
    crane = load("shipyard_gantry")
    traj = simulate(crane, controller=_excitation, duration=100.0, dt=0.05)
    rng = np.random.default_rng(7)
    traj.q = traj.q + rng.normal(size=traj.q.shape) * [1e-3, 1e-3, 1e-3, 1e-3]
    traj.v = traj.v + rng.normal(size=traj.v.shape) * [5e-3, 5e-3, 2e-3, 2e-3]
    return traj.to_csv(tmp_path_factory.mktemp("identify") / "run.csv")


def test_recovers_friction_within_five_percent(record_csv):
    crane = load("shipyard_gantry")
    result = identify_friction(crane, Trajectory.load(record_csv), initial=GUESS)
    for name, value, low, high in zip(result.names, result.values, result.low, result.high):
        assert value == pytest.approx(TRUTH[name], rel=0.05), name
        assert high > low and high - low < 0.2 * TRUTH[name], name   # informative interval
    assert 0.5 < result.rms_residual < 1.5   # residuals at the noise level


def test_cli_identify_writes_json(record_csv, tmp_path):
    out = tmp_path / "fit.json"
    res = CliRunner().invoke(app, ["identify", "shipyard_gantry", str(record_csv), "--fit",
                                   "gantry_viscous,trolley_viscous", "--initial",
                                   "gantry_viscous=3000", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "gantry_viscous" in res.output and "95 % CI" in res.output
    fit = json.loads(out.read_text())
    assert fit["gantry_viscous"]["value"] == pytest.approx(5000.0, rel=0.05)
    assert fit["gantry_viscous"]["unit"] == "N·s/m"


@pytest.fixture(scope="module")
def short_record_csv(tmp_path_factory):
    """A 5-s record: enough for the checks made before a fit (the 100-s one costs 4 s)."""
    traj = simulate(load("shipyard_gantry"), controller=_excitation, duration=5.0, dt=0.05)
    return traj.to_csv(tmp_path_factory.mktemp("identify_short") / "run.csv")


def test_cli_identify_reports_bad_input(short_record_csv):
    record_csv = short_record_csv
    res = CliRunner().invoke(app, ["identify", "shipyard_gantry", str(record_csv), "--fit",
                                   "rail_grease"])
    assert res.exit_code == 2 and "rail_grease" in res.output
    res = CliRunner().invoke(app, ["identify", "inteco_3d_crane", str(record_csv)])
    assert res.exit_code == 2 and "joints" in res.output


def test_parameters_need_a_positive_start(short_record_csv):
    with pytest.raises(IdentificationError, match="pivot_damping"):
        identify_friction(load("shipyard_gantry"), Trajectory.load(short_record_csv),
                          ("pivot_damping",), initial={"pivot_damping": 0.0})


def test_rollout_at_the_true_parameters_is_the_simulation():
    # Like with like: the CasADi rollout of the twin (friction coefficients as symbols, set to the
    # URDF's values) must reproduce crane_pin.simulate's RK4 to rounding error when both take the
    # same steps. The rollout's default substeps (0.0125 s, rollout.MAX_SUBSTEP) against one
    # 0.05 s RK4 step per sample differ by RK4's own error, 1.06e-6 m over this run: that, not
    # the wind, was the "1e-6 m since the rework". The wind is linear between knots on the step
    # grid (interp="linear": a record's default spline is not), so the rollout's stage winds
    # interpolated from the record are the simulated ones.
    from crane_pin.identify.parameters import PARAMETERS, FrictionParameters
    from crane_pin.identify.rollout import MAX_SUBSTEP, Rollout
    from crane_pin.wind.recorded import RecordedWind

    class StandingRecord(RecordedWind):
        """The record felt alike by every body: a recorded series advects with its mean wind,
        and the rollout here is given one wind for all bodies."""

        def mean_velocity(self) -> np.ndarray:
            return np.zeros(2)

    crane = load("shipyard_gantry")
    knots = np.arange(0.0, 20.5, 0.5)
    wind = StandingRecord(knots, np.c_[9.0 + 3.0 * np.sin(knots), 2.0 * np.cos(0.7 * knots)],
                          interp="linear")
    dt = 0.05
    start = {"q0": {"rope_1_sway_x": 0.03}, "v0": {"gantry_travel": 0.2}}
    params = FrictionParameters(PARAMETERS, crane)
    np.testing.assert_allclose(params.values(), [TRUTH[n] for n in PARAMETERS], rtol=1e-12)
    # one RK4 step per sample, as simulate(dt=0.05)
    record = simulate(crane, controller=_excitation, wind=wind, duration=20.0, dt=dt, **start)
    x = np.hstack([record.q, record.v])
    got = Rollout(crane, params, record.u[:-1], record.wind, dt, substeps=1).states(
        x[0], params.values())
    assert np.ptp(record.q[:, crane.q_index("rope_1_sway_y")]) > 1e-3   # the wind does act
    np.testing.assert_allclose(got, x, rtol=0, atol=1e-12)
    # the default substeps, as simulate at that step with the forces held over each sample
    fine = simulate(crane, controller=_excitation, wind=wind, duration=20.0, dt=MAX_SUBSTEP,
                    control_dt=dt, sample_dt=dt, **start)
    xf = np.hstack([fine.q, fine.v])
    np.testing.assert_allclose(fine.t, record.t, rtol=0, atol=1e-12)
    got = Rollout(crane, params, fine.u[:-1], fine.wind, dt).states(xf[0], params.values())
    np.testing.assert_allclose(got, xf, rtol=0, atol=1e-12)
    # and the two step sizes differ by RK4's error, which the comparison above must not hide
    assert 1e-8 < np.max(np.abs(xf - x)) < 1e-4


def test_rollout_refines_its_substeps_where_a_carriage_meets_its_buffer():
    """The free trolley runs into its rail-end buffer and bounces: fixed 0.0125-s substeps
    across the buffer's kinks leave the rollout 54 µm off a converged record; with the
    intervals in contact refined (:func:`buffer_contact_intervals`) it is within 10 µm, and
    only those intervals pay."""
    from crane_pin.dynamics.carriages import rail_buffers
    from crane_pin.identify.parameters import PARAMETERS, FrictionParameters
    from crane_pin.identify.rollout import Rollout, buffer_contact_intervals

    crane = load("shipyard_gantry")
    dt = 0.05
    record = simulate(crane, duration=8.0, sample_dt=dt, rtol=1e-11, atol=1e-12,
                      q0={"trolley_travel": 23.5, "rope_1_sway_x": 0.02},
                      v0={"trolley_travel": 0.8})
    trolley = crane.q_index("trolley_travel")
    assert record.q[:, trolley].max() > 25.02  # 2 cm into the buffer (the limit is 25 m)
    contact = buffer_contact_intervals(rail_buffers(crane), record.q, record.v, dt)
    assert 0 < contact.sum() < 0.3 * len(contact)
    assert not contact[:30].any()  # 1.5 s of free travel before the buffer
    params = FrictionParameters(PARAMETERS, crane)
    x = np.hstack([record.q, record.v])
    errors = [np.max(np.abs(Rollout(crane, params, record.u[:-1], record.wind, dt,
                                    refined=refined).states(x[0], params.values()) - x)[:, trolley])
              for refined in (None, contact)]
    assert errors[0] > 3e-5 and errors[1] < 1e-5, errors


def test_rollout_jacobian_is_the_derivative_of_its_states_compiled_or_not():
    # The compiled substep (C through the compile cache) must be CasADi's virtual machine's
    # arithmetic to rounding, and the sensitivities it carries, mapped onto θ by the shares
    # (pivot_damping: 1/2 on each sway joint), the derivative of the states: central
    # differences agree to their own error (at most 3e-6 of a column, the pivot damping's, whose
    # derivative is ~1e-9 m per N·m·s/rad: rounding).
    from crane_pin.identify.parameters import PARAMETERS, FrictionParameters
    from crane_pin.identify.rollout import Rollout

    crane = load("shipyard_gantry")
    dt = 0.05
    record = simulate(crane, controller=_excitation, wind="gust:6:8:t0=0.5:rise=1@60",
                      duration=2.0, dt=dt, q0={"rope_1_sway_x": 0.05},
                      v0={"gantry_travel": 0.3, "trolley_travel": -0.2})
    params = FrictionParameters(PARAMETERS, crane)
    x0 = np.hstack([record.q[0], record.v[0]])
    theta = params.values() * np.array([0.8, 1.3, 1.1, 0.7, 1.2])
    rollouts = [Rollout(crane, params, record.u[:-1], record.wind, dt, compiled=compiled)
                for compiled in (True, False)]
    # the first one is the C (a missing compiler would fall back to the virtual machine and
    # compare it with itself)
    from crane_pin.identify.rollout import COULOMB_VELOCITY, substep_kernels

    assert [k.class_name() for k in substep_kernels(crane, COULOMB_VELOCITY)] != [
        "SXFunction", "SXFunction"]
    (xs, jac), (xs_vm, jac_vm) = (r.jacobian(x0, theta) for r in rollouts)
    scale = np.max(np.abs(jac_vm), axis=0)
    assert np.all(scale > 0)
    np.testing.assert_allclose(xs, xs_vm, rtol=1e-13, atol=0)
    np.testing.assert_allclose(xs, rollouts[0].states(x0, theta), rtol=1e-13, atol=0)
    np.testing.assert_allclose(jac / scale, jac_vm / scale, rtol=0, atol=1e-12)
    z = np.concatenate([x0, theta])
    step = 1e-6 * np.maximum(np.abs(z), 1.0)
    for j in range(z.size):
        up, down = z.copy(), z.copy()
        up[j] += step[j]
        down[j] -= step[j]
        states = [rollouts[0].states(v[: len(x0)], v[len(x0):])[1:].ravel() for v in (up, down)]
        central = (states[0] - states[1]) / (2 * step[j])
        assert np.max(np.abs(central - jac[:, j])) < 1e-5 * scale[j], j


def test_rollout_without_a_compiler_runs_in_the_virtual_machine(monkeypatch, caplog):
    import logging

    import crane_pin.identify.rollout as rollout
    from crane_pin.exceptions import SymbolicError

    def no_compiler(functions):
        raise SymbolicError("no C compiler found (tried None, gcc, cc)")

    monkeypatch.setattr(rollout, "compile_functions", no_compiler)
    with caplog.at_level(logging.INFO, logger=rollout.__name__):
        kernels = rollout.substep_kernels(load("shipyard_gantry"), 0.01)
    assert [k.class_name() for k in kernels] == ["SXFunction", "SXFunction"]
    assert "not compiled: no C compiler found" in caplog.text


def test_a_rollout_too_large_to_compile_runs_in_the_virtual_machine(monkeypatch, caplog):
    import logging

    import crane_pin.identify.rollout as rollout

    monkeypatch.setattr(rollout, "MAX_COMPILED_INSTRUCTIONS", 1000)
    with caplog.at_level(logging.INFO, logger=rollout.__name__):
        kernels = rollout.substep_kernels(load("shipyard_gantry"), 0.01)
    assert [k.class_name() for k in kernels] == ["SXFunction", "SXFunction"]
    assert "instructions (compiled up to 1000)" in caplog.text


def test_a_replayed_wind_file_is_read_again_when_it_changes(tmp_path):
    # the parsed field of a SPEC is kept for the fits of one run's record, but the text of a
    # file: SPEC does not say whether the file changed: it is parsed every time
    from crane_pin.identify.friction import _replay_field

    path = tmp_path / "wind.csv"
    path.write_text("t,speed,direction\n0,5,0\n100,5,0\n")
    spec = f"file:{path}"
    assert _replay_field(spec).velocity(10.0, 10.0)[0] == pytest.approx(5.0)
    path.write_text("t,speed,direction\n0,15,0\n100,15,0\n")
    assert _replay_field(spec).velocity(10.0, 10.0)[0] == pytest.approx(15.0)
    assert _replay_field(f"FILE:{path}").velocity(10.0, 10.0)[0] == pytest.approx(15.0)
    path.write_text("t,speed,direction\n0,7,0\n100,7,0\n")
    assert _replay_field(f"FILE:{path}").velocity(10.0, 10.0)[0] == pytest.approx(7.0)
    assert _replay_field("const:8") is _replay_field("const:8")  # the cached kind
