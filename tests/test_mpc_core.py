"""Tests of the generic NMPC core (problem, transcription, solvers, nmpc) and the 2-D benchmark.

Reference values come from outside the code under test: the discrete algebraic Riccati equation
(scipy) for the linear-quadratic case, and the closed-loop figures other NMPC stacks reach on the
benchmark (docs/benchmarks.md: max|theta| after 15 s ~ 0.033 rad, final
|p - 10| ~ 0.006 m).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from crane_pin.exceptions import ControllerError
from mpc import NMPC, OCP, PathConstraint, RunStats, SoftConstraint, SolveStats, StateFeedback
from mpc.crane import planar as crane2d

DT = 0.1
#: the NMPC's C built at -O0: these tests check what the compiled functions compute, not their
#: speed, and their configurations (the 2-D benchmark's, 1.2 MB of C: gcc -O2 25 s CPU) are
#: this module's own
pytestmark = pytest.mark.usefixtures("unoptimised_nmpc_builds")


def _double_integrator_ocp(N: int, with_bounds: bool = False) -> tuple[OCP, np.ndarray]:
    """Double integrator; RK4 is exact for it, so the discrete model is A, B below."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    f = ca.Function("di", [x, u], [ca.vertcat(x[1], u)])
    A = np.array([[1.0, DT], [0.0, 1.0]])
    B = np.array([[DT**2 / 2], [DT]])
    Q, R = np.diag([10.0, 1.0]), np.array([[0.5]])
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    ocp = OCP(f, N=N, dt=DT, Q=Q, Q_N=P, R=R,
              u_lb=-0.5 if with_bounds else None, u_ub=0.5 if with_bounds else None)
    return ocp, K


@pytest.fixture(scope="module")
def _benchmark_nmpcs(unoptimised_nmpc_builds) -> list[NMPC]:
    """Two NMPCs of the 2-D benchmark, built once for the module: a build costs ~2 s CPU even
    with its C in the compile cache (the CasADi graph, and the generated C that keys it)."""
    return [NMPC(crane2d.problem(), "sqp-rti", ref=crane2d.REFERENCE) for _ in range(2)]


@pytest.fixture
def benchmark_nmpcs(_benchmark_nmpcs: list[NMPC]) -> list[NMPC]:
    """The module's two benchmark NMPCs as new: reset (a reset controller repeats a fresh one,
    test_mpc_qp.py::test_a_reset_controller_repeats_a_fresh_one) and without a deadline."""
    for ctl in _benchmark_nmpcs:
        ctl.reset()
        ctl.max_wall_ms = np.inf
    return _benchmark_nmpcs


@pytest.mark.parametrize("solver", ["sqp-rti", "sqp", "ipopt", "fatrop"])
def test_lq_case_matches_riccati(solver):
    # with the DARE solution as terminal weight the finite-horizon optimum is u0 = -K x0 exactly
    ocp, K = _double_integrator_ocp(N=20)
    ctl = NMPC(ocp, solver)
    for x0 in ([1.0, 0.0], [-0.3, 0.7], [2.0, -1.0]):
        ctl.reset()
        u = ctl.solve(np.array(x0))
        np.testing.assert_allclose(u, -K @ np.array(x0), rtol=1e-6, atol=1e-7)
        assert ctl.last.success and not ctl.last.fallback


def test_lq_receding_horizon_follows_lqr_closed_loop():
    # warm-started RTI along a closed loop stays on the LQR law (the QP is exact for LQ)
    ocp, K = _double_integrator_ocp(N=30)
    ctl = NMPC(ocp, "sqp-rti")
    A = np.array([[1.0, DT], [0.0, 1.0]])
    B = np.array([[DT**2 / 2], [DT]])
    x = np.array([1.0, 0.5])
    for _ in range(20):
        u = ctl.solve(x)
        np.testing.assert_allclose(u, -K @ x, atol=1e-7)
        x = A @ x + B @ u
    assert ctl.stats.fallbacks == 0


def test_timeout_applies_shifted_previous_plan_and_is_counted(benchmark_nmpcs):
    ctl = benchmark_nmpcs[0]
    x = np.zeros(4)
    for k in range(5):
        ctl.solve(x, crane2d.forecast(k * DT))
    plan = ctl.plan
    ctl.max_wall_ms = 0.0  # every solve is now "too late": forced time-out
    u1 = ctl.solve(x, crane2d.forecast(0.5))
    u2 = ctl.solve(x, crane2d.forecast(0.6))
    assert ctl.last.fallback and ctl.last.status == "timeout"
    np.testing.assert_array_equal(u1, plan[1])
    np.testing.assert_array_equal(u2, plan[2])
    assert ctl.stats.fallbacks == 2 and ctl.stats.summary()["fallbacks"] == 2
    ctl.max_wall_ms = np.inf
    ctl.solve(x, crane2d.forecast(0.7))
    assert ctl.last.success and ctl.plan_age == 0 and ctl.stats.solves == 8


def test_warm_start_outlives_the_solver_buffer_and_a_late_answer_is_dropped(benchmark_nmpcs):
    # the structured solver hands back a view of its answer buffer, which the next solve
    # overwrites: the controller keeps its warm start apart (in the solver's input, which the
    # solver leaves as it was), and after a late answer (timeout) warm-starts from its previous
    # warm start shifted, not from the answer left in the buffer
    ctl, ref = benchmark_nmpcs
    assert ctl.structured
    x = np.zeros(4)
    for k in range(3):
        ctl.solve(x, crane2d.forecast(k * DT))
        ref.solve(x, crane2d.forecast(k * DT))
    tr, z = ctl.tr, ctl.backend._rt.out
    # the packed hand-over gives the unpacked one's answer (same history), as a view
    x0a = np.concatenate([x, ctl._u_prev]) if tr.augment else x
    out = ref.backend.solve(ref._w, ref._lam_x, ref._lam_g, ref._P, x0a)
    wl, none_x, none_g, *rest = ctl.backend.solve(ctl._wl, None, None, ctl._P, x0a)
    assert none_x is none_g is None and rest == list(out[3:])
    assert np.shares_memory(wl, z)
    assert not any(np.shares_memory(a, ref.backend._rt.z) for a in out[:3])
    np.testing.assert_array_equal(wl, np.concatenate(out[:3]))
    kept = (ctl._w, ctl._lam_x, ctl._lam_g, ctl._plan)
    assert not any(np.shares_memory(a, z) for a in kept)
    w, lx, lg, plan = (a.copy() for a in kept)
    ctl.inject_fault("timeout")
    ctl.solve(x, crane2d.forecast(3 * DT))
    assert ctl.last.status == "timeout"
    # the plan untouched by the late solve, the warm start (kept in place) that before it,
    # shifted
    np.testing.assert_array_equal(ctl._plan, plan)
    np.testing.assert_array_equal(ctl._w, tr.shift(w))
    np.testing.assert_array_equal(ctl._lam_x, tr.shift(lx))
    np.testing.assert_array_equal(ctl._lam_g, tr.shift_g(lg))
    assert not np.array_equal(ctl._w, tr.shift(z[:tr.nw]))  # the late answer was there


def test_solver_failure_then_braking_law_after_plan_runs_out():
    ocp, _ = _double_integrator_ocp(N=5)
    brake = lambda x: np.array([-x[1]])  # noqa: E731
    ctl = NMPC(ocp, "ipopt", max_iter=0, fallback=brake)  # ipopt cannot converge in 0 iterations
    x = np.array([1.0, 0.3])
    u = ctl.solve(x)
    assert ctl.last.fallback and not ctl.last.success
    np.testing.assert_array_equal(u, brake(x))  # no plan yet: braking law
    assert ctl.stats.fallbacks == 1


def test_failure_mid_run_uses_plan_then_brake():
    ocp, _ = _double_integrator_ocp(N=3)
    ctl = NMPC(ocp, "sqp-rti", fallback=lambda x: np.array([-2.0 * x[1]]))
    x = np.array([1.0, 0.0])
    ctl.solve(x)
    plan = ctl.plan
    ctl.max_wall_ms = 0.0
    got = [ctl.solve(x) for _ in range(4)]
    np.testing.assert_array_equal(got[0], plan[1])
    np.testing.assert_array_equal(got[1], plan[2])
    np.testing.assert_array_equal(got[2], [-0.0])  # plan (N=3) used up: braking law
    assert ctl.stats.fallbacks == 4


def test_constraints_hold_along_closed_loop(benchmark_nmpcs):
    ctl = benchmark_nmpcs[0]
    cl = crane2d.run(ctl, t_end=8.0)
    assert np.abs(cl.u).max() <= 1.0 + 1e-9
    assert np.abs(cl.x[:, 2]).max() <= 1.5 + 1e-6
    assert np.abs(cl.x[:, 2]).max() > 1.45  # the speed limit is actually reached
    assert ctl.stats.fallbacks == 0


def test_soft_sway_limit_holds_when_it_can(benchmark_nmpcs):
    base = crane2d.problem()
    free = crane2d.run(benchmark_nmpcs[0], t_end=6.0)
    limit = 0.6 * np.abs(free.x[:, 1]).max()
    th = ca.SX.sym("x", 4)
    sway = ca.Function("sway", [th, ca.SX.sym("w")], [th[1]])
    soft = OCP(base.dynamics, N=base.N, dt=base.dt, Q=np.diag(base.Q), Q_N=np.diag(base.Q_N),
               R=0.1, x_lb=base.x_lb, x_ub=base.x_ub, u_lb=-1, u_ub=1,
               soft=[SoftConstraint(sway, -limit, limit, l1=1e6, l2=1.0)])
    for solver in ("sqp-rti", "ipopt"):
        cl = crane2d.run(NMPC(soft, solver, ref=crane2d.REFERENCE), t_end=6.0)
        assert np.abs(cl.x[:, 1]).max() <= limit * 1.02, solver
        assert np.abs(cl.u).max() <= 1.0 + 1e-9


def test_hard_path_constraint_holds_and_solvers_agree():
    # c = v + 0.5 u <= 0.3 (a "motor force" style limit mixing state and input)
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 0)
    f = ca.Function("di", [x, u], [ca.vertcat(x[1], u)])
    c = ca.Function("c", [x, u, p], [x[1] + 0.5 * u])
    ocp = OCP(f, N=20, dt=DT, Q=[10.0, 1.0], R=0.1, path=[PathConstraint(c, -np.inf, 0.3)])
    A = np.array([[1.0, DT], [0.0, 1.0]])
    B = np.array([DT**2 / 2, DT])
    finals = {}
    for solver in ("sqp-rti", "sqp", "ipopt", "fatrop"):
        ctl = NMPC(ocp, solver, ref=[1.0, 0.0])
        xk = np.zeros(2)
        for _ in range(30):
            uk = ctl.solve(xk)[0]
            assert xk[1] + 0.5 * uk <= 0.3 + 1e-7, solver
            xk = A @ xk + B * uk
        finals[solver] = xk
        assert ctl.stats.fallbacks == 0
    for solver, xf in finals.items():
        np.testing.assert_allclose(xf, finals["sqp"], atol=1e-5, err_msg=solver)


def test_unavailable_linear_solver_is_survived():
    # ma27 is a valid ipopt option whose HSL library is not installed: fails at solve time
    ocp, _ = _double_integrator_ocp(N=5)
    ctl = NMPC(ocp, "ipopt", solver_options={"ipopt.linear_solver": "ma27"})
    u = ctl.solve(np.array([1.0, 0.0]))
    assert ctl.last.fallback and ctl.stats.fallbacks == 1
    np.testing.assert_array_equal(u, [0.0])  # default braking law: input nearest zero


def test_benchmark_closed_loop_matches_other_stacks(benchmark_nmpcs):
    ctl = benchmark_nmpcs[0]
    assert isinstance(ctl, StateFeedback)
    cl = crane2d.run(ctl)
    assert cl.max_sway_late == pytest.approx(0.033, abs=0.0015)
    assert cl.final_error == pytest.approx(0.006, abs=0.002)
    hook = cl.x[:, 0] + crane2d.R_ROPE * np.sin(cl.x[:, 1])
    assert abs(hook[-1] - 10.0) < 0.5  # the hook hangs near the target, offset by drag only
    s = ctl.stats.summary()
    assert s["solves"] == 300 and s["fallbacks"] == 0


def test_step_record_equals_the_dataclass_and_stays_frozen():
    ocp, _ = _double_integrator_ocp(N=5)
    ctl = NMPC(ocp, "sqp-rti")
    for _ in range(3):
        ctl.solve(np.array([1.0, 0.0]))
    rec = ctl.last
    fields = dataclasses.asdict(rec)
    assert rec == SolveStats(**fields) and ctl.stats.records[-1] is rec
    assert list(fields) == [f.name for f in dataclasses.fields(SolveStats)]
    with pytest.raises(dataclasses.FrozenInstanceError):
        rec.status = "changed"


def test_run_stats_keep_added_and_appended_solves_in_order():
    stats = RunStats()
    stats.add("rti", True, 1, 0.4, False)
    stats.append(SolveStats("timeout", False, 1, 9.0, True))
    stats.add("qp_failed", False, 1, 0.5, True)
    assert stats.solves == 3 and stats.fallbacks == 2 and stats.late == 1
    assert [r.status for r in stats.records] == ["rti", "timeout", "qp_failed"]
    assert stats.last is stats.records[-1] and stats.last == SolveStats("qp_failed", False, 1,
                                                                        0.5, True)
    assert stats == RunStats(stats.records) and stats != RunStats()
    assert stats.summary()["statuses"] == {"rti": 1, "timeout": 1, "qp_failed": 1}
    assert RunStats().last is None


def test_x0_as_list_column_or_strided_view_gives_the_same_input():
    ocp, _ = _double_integrator_ocp(N=5, with_bounds=True)
    x = np.array([1.0, -0.4])
    strided = np.array([1.0, 9.0, -0.4])[::2]
    got = [NMPC(ocp, "sqp-rti").solve(x0) for x0 in (x, x.tolist(), x[:, None], strided)]
    for u in got[1:]:
        np.testing.assert_array_equal(u, got[0])
    with pytest.raises(ControllerError, match="x0"):
        NMPC(ocp, "sqp-rti").solve(np.zeros(3))


def test_bad_inputs_raise_controller_error():
    ocp, _ = _double_integrator_ocp(N=5)
    with pytest.raises(ControllerError, match="solver"):
        NMPC(ocp, "nope")
    ctl = NMPC(ocp, "sqp-rti")
    with pytest.raises(ControllerError, match="x0"):
        ctl.solve(np.array([1.0, np.nan]))
    with pytest.raises(ControllerError, match="ref"):
        ctl.solve(np.zeros(2), ref=np.zeros(3))
    with pytest.raises(ControllerError, match="'N'"):
        OCP(ocp.dynamics, N=0, dt=0.1)
