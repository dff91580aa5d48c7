"""Carriages: brakes hold in a storm, drives hold position, buffers stop a carriage at the rail
end in every mode (free included, on both engines and in the twin), the compiled engine brakes
and drives as the Pinocchio path does, and a run that reaches a rail end or a speed limit says
so."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import crane_pin.cli.simulate  # noqa: F401  (registers the command)
from crane_pin.cli.app import app
from crane_pin.dynamics.carriages import BUFFER_BANDWIDTH, Carriages, carriage_events
from crane_pin.dynamics.constrained import dynamics_for
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.exceptions import SimulationError
from crane_pin.model import load
from crane_pin.simulation import simulate

runner = CliRunner()


@pytest.fixture(scope="module")
def crane():
    return load("shipyard_gantry")


def test_braked_carriages_hold_in_20_m_s_wind(crane):
    wind = "const:20@45"
    braked = dynamics_for(crane, carriages="braked")
    traj = simulate(crane, wind=wind, duration=60.0, dynamics=braked)
    axes = crane.actuator_v_indices
    assert np.max(np.abs(traj.q[:, axes])) < 1e-3      # held to the millimetre
    # on average over the swing the brakes carry the whole drag (momentum balance)
    late = traj.t >= 20.0
    w = np.array([20.0, 20.0]) / np.sqrt(2)
    forces = np.array([braked.carriages.forces(q, v) for q, v in zip(traj.q[late],
                                                                      traj.v[late])])
    drag = np.array([braked.drag_forces(q, v, w).sum(axis=0)[:2]
                     for q, v in zip(traj.q[late], traj.v[late])])
    np.testing.assert_allclose(-forces.mean(axis=0), drag.mean(axis=0), rtol=0.05)
    assert carriage_events(crane, traj.t, traj.q, traj.v, traj.u, braked.carriages) == []
    free = simulate(crane, wind=wind, duration=60.0)
    assert np.max(np.abs(free.q[:, axes])) > 1.0        # without brakes the storm moves it


def test_buffers_stop_a_carriage_at_the_rail_end(crane):
    driven = dynamics_for(crane, carriages="driven")
    start = {"trolley_travel": 24.0}
    driven.carriages.engage(crane.q0 + np.eye(crane.nq)[crane.q_index("trolley_travel")] * 24)
    traj = simulate(crane, duration=20.0, q0=start, v0={"trolley_travel": 1.9}, dynamics=driven)
    i = crane.q_index("trolley_travel")
    assert 25.0 < traj.q[:, i].max() < 25.3          # into the buffer, about v/omega
    assert abs(traj.q[-1, i] - 24.0) < 0.5           # the drive pulls it back (load swinging)
    events = carriage_events(crane, traj.t, traj.q, traj.v, traj.u, driven.carriages)
    assert any("on its rail-end buffer" in e for e in events)
    assert any("exceeded its speed limit 0.6" in e for e in events)


def test_cli_says_so_and_records_the_brake_force(tmp_path):
    out = tmp_path / "run.csv"
    result = runner.invoke(app, ["simulate", "shipyard_gantry", "--wind", "const:20",
                                 "--duration", "10", "--carriages", "braked", "-o", str(out)])
    assert result.exit_code == 0, result.output
    frame = pd.read_csv(out)
    assert frame["carriage_force_gantry"].min() < -1e4   # the brake holds against the drag
    result = runner.invoke(app, ["simulate", "shipyard_gantry", "--duration", "5", "--q0",
                                 "trolley_travel=24.5", "--v0", "trolley_travel=1.9", "-o",
                                 str(out)])
    assert result.exit_code == 0, result.output
    assert "warning: trolley reached its travel limit [-25, 25] m" in result.output
    assert "on its rail-end buffer" in result.output     # free carriages have them too
    for args, message in ((["--carriages", "parked"], "choose one of free, braked, driven"),
                          (["--carriages", "braked", "--controller", "lqr", "--target", "1,0"],
                           "the controller drives them")):
        result = runner.invoke(app, ["simulate", "shipyard_gantry", *args, "-o", str(out)])
        assert result.exit_code == 2 and message in result.output


@pytest.mark.parametrize("mode", ["braked", "driven"])
def test_cli_says_so_with_brakes_and_drives_too(tmp_path, mode):
    # the trolley thrown at its rail end at 1.9 m/s (limit 0.6 m/s), on the compiled engine
    result = runner.invoke(app, ["simulate", "shipyard_gantry", "--duration", "3", "--q0",
                                 "trolley_travel=24.5", "--v0", "trolley_travel=1.9",
                                 "--carriages", mode, "-o", str(tmp_path / "run.csv")])
    assert result.exit_code == 0, result.output
    assert "warning: trolley reached its travel limit [-25, 25] m" in result.output
    assert "on its rail-end buffer" in result.output
    assert "warning: trolley exceeded its speed limit 0.6 m/s" in result.output
    assert ("brake reached its holding force" in result.output) == (mode == "braked")


@pytest.mark.parametrize("integrator", ["dopri5", "rk4"])
def test_the_checks_read_the_run_between_wide_rows(crane, integrator):
    # rows 1 s apart step over the trolley's 0.36 s buffer contact at t = 0.3 s: the checks
    # read the run itself (every step of rk4, every 0.05 s of dopri5), the rows stay the rows
    kw = {"duration": 5.0, "q0": {"trolley_travel": 24.5}, "v0": {"trolley_travel": 1.9},
          "integrator": integrator}
    coarse = simulate(crane, sample_dt=1.0, **kw)
    fine = simulate(crane, sample_dt=0.05 if integrator == "dopri5" else None, **kw)
    buffer = [e for e in coarse.info["carriage_events"] if "rail-end buffer" in e]
    assert buffer and buffer[0].startswith("trolley reached its travel limit [-25, 25] m at "
                                           "t = 0.")
    assert coarse.info["carriage_events"] == fine.info["carriage_events"]
    in_rows = coarse.t[coarse.q[:, crane.q_index("trolley_travel")] > 25.0]
    assert len(in_rows) == 0 or in_rows[0] > 1.0     # the rows miss the first contact
    rows = np.searchsorted(fine.t, coarse.t - 1e-9)
    np.testing.assert_allclose(fine.t[rows], coarse.t, atol=1e-12)
    np.testing.assert_allclose(fine.q[rows], coarse.q, atol=1e-12)


def test_unknown_axis_is_an_error(crane):
    with pytest.raises(SimulationError, match="'hoist' is not a travel axis"):
        Carriages(crane, {"hoist": "braked"})


def test_free_carriages_stop_on_the_rail_end_buffers(crane):
    # the README's free trolley at 1.9 m/s towards its rail end at 25 m: no controller, no brake
    i = crane.q_index("trolley_travel")
    runs = {engine: simulate(crane, duration=8.0, q0={"trolley_travel": 24.5},
                             v0={"trolley_travel": 1.9}, engine=engine)
            for engine in ("pinocchio", "compiled")}
    kinetic = 0.5 * crane.mass_below(crane.roles.joints["trolley"]) * 1.9 ** 2
    for engine, traj in runs.items():
        assert traj.info["engine"] == engine
        assert 25.0 < traj.q[:, i].max() < 25.0 + 1.9 / BUFFER_BANDWIDTH   # within about v/ω_s
        assert traj.q[-1, i] < 25.0 and traj.v[-1, i] < 0.0      # pushed back, not through
        assert traj.energy[0] - traj.energy[-1] > 0.5 * kinetic   # the buffer absorbs the run-in
        events = carriage_events(crane, traj.t, traj.q, traj.v, traj.u)
        assert any(e.startswith("trolley reached its travel limit [-25, 25] m") and
                   "on its rail-end buffer" in e for e in events)
    # the compiled twin has the same buffers as the Pinocchio path (measured 3e-5 m apart)
    np.testing.assert_allclose(runs["compiled"].q, runs["pinocchio"].q, rtol=0, atol=1e-3)


def test_free_buffers_act_only_past_the_travel_limits(crane):
    # Inside the travel the free crane is exactly the URDF's (the physics checks keep their
    # meaning); past a limit the buffer pushes back, never pulls, in pin and in the twin alike.
    from crane_pin.symbolic.twin import casadi_crane_dynamics

    free = CraneDynamics(crane)
    f = casadi_crane_dynamics(crane)
    g, t = crane.q_index("gantry_travel"), crane.q_index("trolley_travel")
    q, v = crane.q0.copy(), np.zeros(crane.nv)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q[[g, t]] = rng.uniform([-99.9, -24.9], [99.9, 24.9])
        v[:] = rng.uniform(-2.0, 2.0, crane.nv)
        assert not np.any(free.carriages.torque(q, v))
    for x_g, x_t, v_g, v_t in ((100.2, 0.0, 0.5, 0.0), (0.0, -25.1, 0.0, -0.3),
                               (-100.05, 25.02, 1.5, -1.0)):
        q[[g, t]], v[[g, t]] = (x_g, x_t), (v_g, v_t)
        tau = free.carriages.torque(q, v)
        for j, x, xd, lo, hi in ((g, x_g, v_g, -100.0, 100.0), (t, x_t, v_t, -25.0, 25.0)):
            if x > hi:
                assert tau[j] < 0.0 or xd < 0.0
            elif x < lo:
                assert tau[j] > 0.0 or xd > 0.0
            else:
                assert tau[j] == 0.0
            assert tau[j] * (x - np.clip(x, lo, hi)) <= 0.0     # pushes back only
        x = np.concatenate([q, v])
        u, w = np.array([1e4, -2e3]), np.array([8.0, -3.0])
        np.testing.assert_allclose(np.asarray(f(x, u, w)).ravel(), free.rhs(0.0, x, u, w),
                                   rtol=1e-9, atol=1e-9)
    # the third state leaves the gantry's buffer (at 1.5 m/s out of it): it does not pull
    assert free.carriages.torque(q, v)[g] == 0.0


@pytest.mark.parametrize("mode, case", [("braked", "wind"), ("driven", "wind"),
                                        ("driven", "move"), ("braked", "slip")])
def test_the_compiled_engine_brakes_and_drives_as_the_pinocchio_path(crane, mode, case):
    # The twin has the brakes and drives (the hold positions an input of its library): a braked
    # or driven run is compiled by default and equals the Pinocchio path, in a 20 m/s storm,
    # during a move the drive makes to a hold 3 m and 2 m away (at its speed limit), and with a
    # brake slipping at its holding force under carriages thrown at 0.5 m/s
    kw = {"wind": "const:20@45", "duration": 20.0, "rtol": 1e-10, "atol": 1e-12}
    if case == "slip":
        kw["v0"] = {"gantry_travel": 0.5, "trolley_travel": -0.4}
    runs = {}
    for engine in ("pinocchio", "auto"):
        dyn = dynamics_for(crane, carriages=mode)
        if case == "move":
            dyn.carriages.hold["gantry"] += 3.0
            dyn.carriages.hold["trolley"] -= 2.0
        runs[engine] = simulate(crane, dynamics=dyn, engine=engine, **kw)
    pin_run, compiled = runs["pinocchio"], runs["auto"]
    assert compiled.info["engine"] == "compiled" and "engine_note" not in compiled.info
    assert pin_run.info["engine"] == "pinocchio"
    # measured: 2e-14 m (storm), 7e-9 m (move), 1.1e-8 m (slip): the kinks of the speed limit
    # and of the saturation cost the error control a little on both engines
    tol = 1e-8 if case == "wind" else 3e-8
    assert np.max(np.abs(compiled.hook - pin_run.hook)) < tol
    np.testing.assert_allclose(compiled.q, pin_run.q, rtol=0, atol=3 * tol)
    assert compiled.info["carriage_events"] == pin_run.info["carriage_events"]
    g = crane.q_index("gantry_travel")
    if case == "move":    # it moved, at the drive's speed limit
        assert abs(compiled.q[-1, g] - 3.0) < 0.1
        assert any("gantry exceeded its speed limit" in e
                   for e in compiled.info["carriage_events"])
    if case == "slip":
        assert any("brake reached its holding force" in e
                   for e in compiled.info["carriage_events"])


def test_the_compiled_twin_takes_the_hold_positions_as_inputs(crane):
    # one library per carriage modes, whatever the hold; the free crane's has no extra inputs
    from crane_pin.simulation import compiled

    braked = Carriages(crane, "braked")
    assert compiled._engine_key(crane, 1.2, 0.01) != compiled._engine_key(
        crane, 1.2, 0.01, tuple((a.role, a.mode) for a in braked.held))
    free = compiled.CompiledStepper(crane, None, 1e-7, 1e-8, 1.2, 0.01)
    assert free._f.args[1].size == len(crane.actuators)
    braked.hold["gantry"] = 4.0
    stepper = compiled.CompiledStepper(crane, None, 1e-7, 1e-8, 1.2, 0.01, carriages=braked)
    assert stepper._f.args[1].size == len(crane.actuators) + 2
    x = np.concatenate([crane.q0, np.zeros(crane.nv)])
    dyn = CraneDynamics(crane, carriages=braked)
    u = np.array([1e3, -2e3])
    np.testing.assert_allclose(stepper.derivative(0.0, x, u), dyn.rhs(0.0, x, u, None),
                               rtol=1e-12, atol=1e-12)
    assert dyn.rhs(0.0, x, u, None)[crane.nv + crane.q_index("gantry_travel")] > 0.1


@pytest.mark.parametrize("mode", ["free", "braked", {"gantry": "braked", "trolley": "driven"}])
def test_the_forces_along_a_run_are_the_forces_of_each_state(crane, mode):
    # the run's checks read every state at once: the same numbers as state by state, on and
    # off the buffers, saturated or not, below and above the speed limits
    carriages = Carriages(crane, mode)
    rng = np.random.default_rng(7)
    for a in carriages.axes:
        carriages.hold[a.role] += rng.normal()
    q, v = crane.q0 + np.zeros((300, 1)), 0.8 * rng.standard_normal((300, crane.nv))
    q[:, crane.q_index("gantry_travel")] = rng.uniform(-101.0, 101.0, 300)
    q[:, crane.q_index("trolley_travel")] = rng.uniform(-25.3, 25.3, 300)
    rows = np.array([carriages.forces(x, xd) for x, xd in zip(q, v)])
    np.testing.assert_array_equal(carriages.forces_along(q, v), rows)
    assert np.any(rows != 0.0)
