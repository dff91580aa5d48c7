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
from mpc import scenarios
from mpc.crane_model import pendulum_model, twin_model
from mpc.crane_nmpc import CraneMPC
from mpc.integrators import rk4
from mpc.profiles import TrapezoidProfile, shaper


@pytest.fixture(scope="module")
def transport_runs():
    sc = scenarios.transport(duration=55.0)
    return sc, {name: sc.run(name) for name in ("trapezoid", "mpc")}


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


def test_mpc_cuts_residual_sway_90_percent(transport_runs):
    _, runs = transport_runs
    base, mpc = runs["trapezoid"][1], runs["mpc"][1]
    assert mpc["arrival_time_s"] is not None
    assert mpc["residual_sway_rad"] <= 0.1 * base["residual_sway_rad"]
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
