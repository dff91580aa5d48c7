"""Crane NMPC and baselines in closed loop: quality targets, failure survival, constraints."""

from __future__ import annotations

import numpy as np
import pytest

from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.simulation.metrics import (
    closed_loop_stats,
    constraint_violations,
    drag_equilibrium_gain,
)
from crane_pin.wind import ConstantWind
from mpc.crane import scenarios
from mpc.crane.controller import DEADLINE_FRACTION, CraneMPC
from mpc.crane.model import PendulumParameters, pendulum_model, pendulum_period, twin_model
from mpc.crane.profiles import TrapezoidProfile, shaper
from mpc.nmpc.integrators import rk4

#: Length [s] of the transport runs: the trapezoid's hook never settles inside the arrival band
#: (its swing stays ~0.5 m), so its residual window starts at the planned end of the move (39.3
#: s); the MPC arrives at ~44 s. 70 s leaves both windows longer than one pendulum period (10 s):
#: a window of a fraction of a swing (the trapezoid "arrived" at 54.45 s of a 55 s run) measures
#: the swing's phase, not its amplitude.
TRANSPORT_DURATION = 70.0


@pytest.fixture(scope="module")
def transport_runs():
    # the MPC without its deadline: these tests check what it does, and a loaded test machine
    # must not turn them into fallback tests (the deadline has its own test, speed lives in
    # benchmarks/crane_mpc.py)
    sc = scenarios.transport(duration=TRANSPORT_DURATION)
    return sc, {"trapezoid": sc.run("trapezoid"), "mpc": sc.run("mpc", max_wall_ms=np.inf)}


def test_drag_gain_matches_hand_moment_balance():
    crane = load("shipyard_gantry")
    # hook 20 t at 25 m with C_D A 60 m², rope 1250 kg rod with C_D A 6 m² (centre at 12.5 m)
    k = 0.5 * 1.2 * (60 * 25 + 6 * 12.5) / (9.81 * (20000 * 25 + 1250 * 12.5))
    assert drag_equilibrium_gain(crane) == pytest.approx(k, rel=1e-9)


def test_pendulum_model_matches_twin():
    crane = load("shipyard_gantry")
    tw, pm = twin_model(crane), pendulum_model(crane)
    Ft, Fp = rk4(tw.f, 0.05), rk4(pm.f, 0.05)
    q0 = crane.q0.copy()
    q0[2], q0[3] = 0.04, -0.02
    xt, xp = tw.state(q0, np.zeros(4)), pm.state(q0, np.zeros(4))
    worst = 0.0
    for k in range(200):  # 10 s, about one pendulum period, with a force step and wind
        u = np.array([0.5, -0.3]) if k < 60 else np.zeros(2)
        xt = Ft(xt, u, [12.0, 3.0]).full().ravel()
        xp = Fp(xp, u, [12.0, 3.0]).full().ravel()
        d = tw.hook(xt).full().ravel() - pm.hook(xp).full().ravel()
        worst = max(worst, float(np.abs(d[:2]).max()))
    travel = float(np.abs(xt[:2]).max())
    assert travel > 1.0
    assert worst < 0.03 * travel


def _pendulum_linearisation(crane):
    """``(A, B)`` of the reduced model at rest in still air, ``B`` per newton."""
    import casadi as ca

    pm = pendulum_model(crane)
    x, u = ca.SX.sym("x", 8), ca.SX.sym("u", 2)
    xdot = pm.f(x, u, ca.DM.zeros(2))
    jac = ca.Function("pendulum_jacobians", [x, u], [ca.jacobian(xdot, x), ca.jacobian(xdot, u)])
    A, B = jac(pm.state(crane.q0, np.zeros(crane.nv)), np.zeros(2))
    return A.full(), B.full() / pm.u_scale


def test_pendulum_model_linearisation_equals_pinocchio():
    """One rigid link: the reduced model is the Pinocchio model, term for term, at rest."""
    from crane_pin.analysis import linearize
    from crane_pin.dynamics import CraneDynamics

    crane = load("shipyard_gantry")
    crane.model.gravity.linear = np.array([0.0, 0.0, -9.0])   # catches a hard-coded 9.81
    ss = linearize(crane, inputs="force", dynamics=CraneDynamics(crane, coulomb_velocity=0.01),
                   coulomb_slope=True)
    A, B = _pendulum_linearisation(crane)
    scale = np.abs(ss.A).max()
    np.testing.assert_allclose(A, ss.A, rtol=1e-6, atol=1e-9 * scale)
    np.testing.assert_allclose(B, ss.B[:, :2], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)),
                               np.sort_complex(np.linalg.eigvals(ss.A)), rtol=1e-6, atol=1e-9)


def test_pendulum_model_sway_modes_closed_forms():
    """Frictionless, g = 9 m/s²: cart–pendulum ``ω² = g S / (J − S²/M)`` with force inputs,
    ``ω² = g S / J`` and sway gain ``−S/J`` with acceleration inputs (S, J the first moment and
    inertia of the suspended bodies about the pivot, M all mass the axis moves)."""
    from crane_pin.analysis import linearize

    crane = load("shipyard_gantry")
    g = 9.0
    crane.model.gravity.linear = np.array([0.0, 0.0, -g])
    crane.model.damping[:] = 0.0
    crane.model.friction[:] = 0.0
    # hook 20 t at 25 m (3 × 3 × 2 m box), rope 1250 kg, 25 m rod of Ø 0.2 m
    S = 20000 * 25 + 1250 * 12.5
    J = (20000 * 25 ** 2 + 20000 * (3 ** 2 + 2 ** 2) / 12
         + 1250 * 25 ** 2 / 3 + 1250 * 3 * 0.1 ** 2 / 12)
    mom = crane.pendulum_moments()
    assert mom.first == pytest.approx(S, rel=1e-12) and mom.inertia == pytest.approx(J, rel=1e-12)
    par = PendulumParameters.from_crane(crane)
    assert par.m_eq * par.l_eq == pytest.approx(S, rel=1e-12)
    assert par.m_eq * par.l_eq ** 2 == pytest.approx(J, rel=1e-12)
    axis_mass = [crane.mass_below(crane.roles.joints[r]) for r in ("gantry", "trolley")]
    np.testing.assert_allclose(par.carriage_mass + par.m_eq, axis_mass, rtol=1e-12)
    assert pendulum_period(crane) == pytest.approx(2 * np.pi * np.sqrt(J / (g * S)), rel=1e-12)
    A, B = _pendulum_linearisation(crane)
    coupled = sorted(np.sqrt(g * S / (J - S * S / m)) for m in axis_mass)
    omega = sorted(np.abs(np.linalg.eigvals(A).imag))[-4::2]
    np.testing.assert_allclose(omega, coupled, rtol=1e-6)
    # force → sway acceleration: −S / (M J − S²) per newton, both planes
    np.testing.assert_allclose(np.diag(B[6:8]), [-S / (m * J - S * S) for m in axis_mass],
                               rtol=1e-6)
    acc = linearize(crane, inputs="acceleration")
    w_acc = sorted(np.abs(np.linalg.eigvals(acc.A).imag))[-2:]
    np.testing.assert_allclose(w_acc, [np.sqrt(g * S / J)] * 2, rtol=1e-6)
    np.testing.assert_allclose(np.diag(acc.B[6:8, :2]), [-S / J] * 2, rtol=1e-6)
    assert -1 / par.l_eq == pytest.approx(-S / J, rel=1e-12)


def test_mpc_deadline_defaults_to_half_the_control_period():
    crane = load("shipyard_gantry")
    ctrl = CraneMPC(crane, [5.0, 0.0], forecast="persistence", N=20)
    assert ctrl.nmpc.max_wall_ms == pytest.approx(DEADLINE_FRACTION * ctrl.control_dt * 1e3)
    backend = ctrl.nmpc.backend
    real = backend.solve

    def slow(*args):   # every tenth warm solve arrives after the deadline
        out = real(*args)
        slow.n += 1
        if slow.n % 10 == 0:
            import time

            time.sleep(1.2 * ctrl.nmpc.max_wall_ms / 1e3)
        return out

    slow.n = 0
    backend.solve = slow
    traj = simulate(crane, ctrl, ConstantWind(8.0), duration=3.0, dt=0.05)
    summary = traj.info["controller_stats"]
    injected = (summary["solves"] - 1) // 10   # the cold first solve has its own backend
    # a loaded machine may make an honest solve late too: at least the injected ones count
    assert injected == 2 and summary["late"] >= injected
    assert summary["late"] == summary["nmpc"]["statuses"]["timeout"] <= summary["fallbacks"]
    assert summary["backup_qp_calls"] == ctrl.nmpc.backup_qp_calls
    stats = closed_loop_stats(traj, crane, [5.0, 0.0])
    assert stats["late_solves"] == summary["late"] and stats["fallbacks"] == summary["fallbacks"]
    assert stats["backup_qp_calls"] == summary["backup_qp_calls"]


def test_trapezoid_and_zvd_closed_forms():
    prof = TrapezoidProfile([0.0], [10.0], 1.0, 0.5)
    # 2 s ramp (1 m), 8 s cruise, 2 s brake: 12 s
    assert prof.duration == pytest.approx(12.0)
    p, v, a = prof(1.0)
    assert p[0] == pytest.approx(0.25) and v[0] == pytest.approx(0.5) and a[0] == 0.5
    assert prof(12.5)[0][0] == pytest.approx(10.0)
    t, amp = shaper("zvd", 10.0)
    np.testing.assert_allclose(t, [0, 5, 10])
    np.testing.assert_allclose(amp, [0.25, 0.5, 0.25])


def test_mpc_cuts_residual_sway_85_percent(transport_runs):
    """Residual sway about the drag equilibrium after arrival, MPC (perfect forecast, read along
    the hook's path) against the trapezoid, each window at least one pendulum period long.

    Measured (70 s): trapezoid 0.0218 rad, MPC 0.0028 rad, a cut of 87 %. The 90 % of the
    earlier, non-travelling gust is not reached for a physical reason: the gust now travels with
    the 12 m/s mean wind and falls at the hook (29.7-37.7 s) while the gantry brakes; through the
    gust the MPC holds the hook on its reference with the gantry on its speed bound (98 % of the
    URDF limit, 0.657 m/s), ends 0.4 m past the target and creeps back leaning 0.0028 rad behind
    the equilibrium. With the bound at the URDF limit itself (``speed_margin=1``) the cut is 91 %.
    """
    sc, runs = transport_runs
    base, mpc = runs["trapezoid"][1], runs["mpc"][1]
    period = pendulum_period(sc.crane)
    assert mpc["arrival_time_s"] is not None
    for stats in (base, mpc):
        assert TRANSPORT_DURATION - stats["window_start_s"] >= period
    assert mpc["residual_sway_rad"] <= 0.15 * base["residual_sway_rad"]
    assert mpc["constraint_violations"] == 0


def test_constraints_hold_along_the_closed_loop(transport_runs):
    sc, runs = transport_runs
    traj = runs["mpc"][0]
    assert constraint_violations(sc.crane, traj) == {"travel": 0, "speed": 0, "force": 0}
    model = sc.crane.model
    iv = sc.crane.actuator_v_indices
    assert np.all(np.abs(traj.v[:, iv]) <= model.velocityLimit[iv])
    assert np.all(np.abs(traj.u) <= sc.crane.force_limits)


def test_mpc_cuts_hold_error_40_percent_against_lqr():
    sc = scenarios.resonant_hold(duration=30.0)
    err = {}
    for name in ("lqr", "mpc"):
        traj, _ = sc.run(name)
        stats = closed_loop_stats(traj, sc.crane, sc.target, tolerance=np.inf)
        err[name] = stats["hook_error_rms_m"]
        assert stats["constraint_violations"] == 0
    assert err["mpc"] <= 0.6 * err["lqr"]


def test_injected_solver_failure_is_survived_and_counted():
    crane = load("shipyard_gantry")
    ctrl = CraneMPC(crane, [5.0, 0.0], forecast="persistence", N=20)
    backend = ctrl.nmpc.backend
    real = backend.solve
    calls = {"n": 0}

    def flaky(*args):
        calls["n"] += 1
        if 10 <= calls["n"] < 16:
            raise RuntimeError("injected solver failure")
        return real(*args)

    backend.solve = flaky
    traj = simulate(crane, ctrl, ConstantWind(8.0), duration=6.0, dt=0.05)
    summary = traj.info["controller_stats"]
    assert summary["solves"] == 60
    assert summary["fallbacks"] == 6
    stats = closed_loop_stats(traj, crane, [5.0, 0.0])
    assert stats["fallbacks"] == 6 and stats["constraint_violations"] == 0
    assert np.all(np.isfinite(traj.q))
    # during the failure the shifted plan keeps the move going
    assert traj.v[-1, 0] > 0.05


def test_reading_the_true_field_is_kept_out_of_the_controllers_time():
    # the oracle reads the simulation's field along the hook's path: the plant's work, which a
    # spatial field may make slow (its lattice grows on demand); the controller's time leaves
    # it out and reports it apart
    import time

    class SlowField(ConstantWind):
        def velocity_along(self, times, points):
            time.sleep(0.02)
            return super().velocity_along(times, points)

    crane = load("shipyard_gantry")
    ctrl = CraneMPC(crane, [5.0, 0.0], forecast="perfect", N=20)
    simulate(crane, ctrl, SlowField(8.0), duration=1.0, dt=0.05)
    s = ctrl.summary()
    assert s["field_read_ms"]["median"] >= 20.0
    assert s["solve_time_ms"]["median"] < s["field_read_ms"]["median"]
    assert s["solve_cpu_ms"]["median"] < 20.0  # sleeping costs no CPU time anyway
    assert ctrl.forecaster.field_seconds >= 0.02 * s["solves"]
