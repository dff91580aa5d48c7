"""Tests of the bounded-time structured QP path of the NMPC (mpc.nmpc.rti): condensing, HPIPM, caps,
fault injection, the input-rate augmentation and the external linearisation interface.

References come from outside the code under test: the general-sparse Gauss-Newton SQP
(:class:`mpc.nmpc.solvers.GaussNewtonSQP` with qrqp, the earlier path, rate penalty written on
``u_k - u_{k-1}`` directly) and finite differences of the RK4 map.
"""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest

from crane_pin.exceptions import ControllerError
from mpc import NMPC, OCP
from mpc.crane import planar as crane2d
from mpc.nmpc.integrators import rk4
from mpc.nmpc.problem import SoftConstraint
from mpc.nmpc.rti import StructuredSQP, default_blocks, default_slack_blocks

DT = 0.1
#: the NMPC's C built at -O0: these tests check what the compiled functions compute, not their
#: speed (a deadline here is one no step meets, or the general-sparse path's, which these flags
#: do not build), and their configurations are this module's own or test_daqp_c's (gcc -O2
#: ~30 s CPU of this module's own builds, 12.6 s of them the RTI agreement's N = 20 paths)
pytestmark = pytest.mark.usefixtures("unoptimised_nmpc_builds")
#: the move-blocked path condenses in compiled C (mpc.nmpc.condensing)
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None,
                               reason="the blocked condensing is compiled C")


def _crane_ocp(N: int, R_du: float = 0.0) -> OCP:
    """The 2-D benchmark crane on a shorter horizon (nonlinear, input and speed bounds)."""
    base = crane2d.problem()
    return OCP(base.dynamics, N=N, dt=DT, Q=np.diag(base.Q), Q_N=np.diag(base.Q_N), R=0.1,
               R_du=R_du, x_lb=base.x_lb, x_ub=base.x_ub, u_lb=-1.0, u_ub=1.0)


def _closed_loop(ctl: NMPC, steps: int, x0=(0.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    plant = crane2d.plant()
    x = np.array(x0, float)
    us = []
    for k in range(steps):
        u = ctl.solve(x, crane2d.forecast(k * DT, ctl.problem.N), ref=crane2d.REFERENCE)
        us.append(u.copy())
        x = plant(x, u, k * DT).full().ravel()
    return np.array(us)


@needs_gcc
def test_default_is_structured_and_condensing_follows_size():
    ctl = NMPC(_crane_ocp(10), "sqp-rti")
    assert ctl.structured and isinstance(ctl.backend, StructuredSQP)
    assert ctl.backend.condensing == "full" and ctl.backend.qpsol == "daqp"
    legacy = NMPC(_crane_ocp(10), "sqp-rti", qpsol="qrqp")
    assert not legacy.structured
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    di = ca.Function("di", [x, u], [ca.vertcat(x[1], u)])
    big = OCP(di, N=70, dt=DT, Q=[1.0, 0.1], R=0.1, u_lb=-1, u_ub=1)  # 70 inputs: too many
    blocked = NMPC(big, "sqp-rti")  # ... unblocked: held over the default blocks
    assert blocked.structured and blocked.backend.blocks == default_blocks(70)
    assert "move blocking" in blocked.qp_path
    assert f"held over {len(default_blocks(70))} blocks" in blocked.qp_reason
    assert not NMPC(big, "sqp-rti", move_blocking=None).structured
    sparse = NMPC(big, "sqp-rti", condensing="sparse", compile_stage=False)
    assert sparse.structured and sparse.backend.qpsol == "hpipm"


@pytest.mark.parametrize("condensing", ["full", "sparse"])
def test_rate_augmentation_equals_the_coupled_rate_penalty(condensing):
    # u_prev carried in the state (stage-local rate term) against the rate term written on
    # u_k - u_{k-1} with u_{-1} a parameter: the same NLP, so the same converged inputs
    ocp = _crane_ocp(12, R_du=5.0)
    new = NMPC(ocp, "sqp", condensing=condensing, tol=1e-10)
    old = NMPC(ocp, "sqp", qpsol="qrqp", backup_qpsol="osqp", tol=1e-10)
    assert new.tr.augment and new.tr.nxa == ocp.nx + ocp.nu and not old.tr.augment
    x0 = (8.5, 0.05, 1.2, -0.1)  # arriving fast: braking, the rate term shapes it
    u_new, u_old = _closed_loop(new, 15, x0), _closed_loop(old, 15, x0)
    np.testing.assert_allclose(u_new, u_old, atol=1e-6)
    assert np.abs(np.diff(u_new[:, 0])).max() > 1e-3  # the rate term is actually exercised
    assert new.stats.fallbacks == old.stats.fallbacks == 0


def test_full_and_sparse_agree_with_the_general_sparse_rti():
    ocp = _crane_ocp(20)
    runs = {c: _closed_loop(NMPC(ocp, "sqp-rti", condensing=c), 20) for c in ("full", "sparse")}
    runs["full qpoases"] = _closed_loop(NMPC(ocp, "sqp-rti", qpsol="qpoases"), 20)
    ref = _closed_loop(NMPC(ocp, "sqp-rti", qpsol="qrqp"), 20)
    for c, u in runs.items():
        np.testing.assert_allclose(u, ref, atol=1e-6, err_msg=c)
    assert np.abs(ref).max() == pytest.approx(1.0)  # the input bound is active


@pytest.mark.parametrize("kw", [{}, pytest.param({"move_blocking": (1, 1, 2, 2, 4),
                                                  "compile_stage": False}, marks=needs_gcc)],
                         ids=["unblocked", "blocked"])
def test_injected_qp_failures_and_timeouts_are_survived_and_counted(kw):
    brake = lambda x: np.array([-0.5 * x[2]])  # noqa: E731
    ctl = NMPC(_crane_ocp(10), "sqp-rti", fallback=brake, **kw)
    x = np.array([0.0, 0.0, 0.3, 0.0])
    ctl.solve(x, [8.0], ref=crane2d.REFERENCE)
    plan = ctl.plan
    ctl.inject_fault("qp_failure", 2)
    ctl.inject_fault("timeout")
    got = [ctl.solve(x, [8.0], ref=crane2d.REFERENCE) for _ in range(3)]
    for k in range(3):
        np.testing.assert_array_equal(got[k], plan[k + 1])  # the shifted previous plan
    assert [r.status for r in ctl.stats.records[1:]] == ["qp_failed", "qp_failed", "timeout"]
    s = ctl.fallback_summary()
    assert s == {"fallbacks": 3, "reasons": {"qp_failed": 2, "timeout": 1}, "plan": 3,
                 "law": 0, "injected": 3, "late": 1}
    # the plan (N = 10) runs out: the backup law takes over, still counted
    ctl.inject_fault("qp_failure", 8)
    for _ in range(8):
        u = ctl.solve(x, [8.0], ref=crane2d.REFERENCE)
    np.testing.assert_array_equal(u, brake(x))
    s = ctl.fallback_summary()
    assert s["fallbacks"] == 11 and s["law"] == 2 and s["plan"] == 9
    ctl.solve(x, [8.0], ref=crane2d.REFERENCE)
    assert ctl.last.success and ctl.plan_age == 0


@pytest.mark.parametrize("kw", [{"condensing": "full"}, {"condensing": "sparse"},
                                pytest.param({"move_blocking": (1, 1, 1, 1, 2, 2, 4, 8)},
                                             marks=needs_gcc)],
                         ids=["full", "sparse", "blocked"])
def test_capped_qp_returns_a_feasible_input_or_falls_back(kw):
    # a QP iteration cap far too small for the start of the move (many bounds become active)
    ocp = _crane_ocp(20)
    ctl = NMPC(ocp, "sqp-rti", qp_max_iter=2, **kw)
    us = _closed_loop(ctl, 30)
    assert np.all(np.abs(us) <= 1.0 + 1e-12)
    statuses = {r.status for r in ctl.stats.records}
    assert statuses & {"qp_capped", "qp_failed"}  # the cap was hit
    for r in ctl.stats.records:
        assert r.success != r.fallback
        assert r.status in ("rti", "converged", "capped", "qp_capped", "qp_failed", "max_iter")
    assert ctl.stats.fallbacks == sum(ctl.fallback_reasons.values())


def test_time_budget_stops_sqp_between_iterations():
    ctl = NMPC(_crane_ocp(10), "sqp", tol=0.0, max_iter=50)
    ctl.solve(np.zeros(4), [8.0], ref=crane2d.REFERENCE)  # cold, exempt
    ctl.max_wall_ms = 1e-3  # no second iteration fits: the first one's step is returned
    u = ctl.solve(np.array([0.1, 0.0, 0.2, 0.0]), [8.0], ref=crane2d.REFERENCE)
    assert ctl.last.iterations == 1 and np.all(np.abs(u) <= 1.0)
    assert ctl.last.status == "timeout" and ctl.last.fallback  # still late: rejected, counted


def test_daqp_warm_start_from_the_shifted_working_set_reduces_qp_iterations():
    # mid-move (input bound active on many stages): the same step from the shifted multipliers
    # of the previous one and from none, each on a fresh DAQP workspace
    ctl = NMPC(_crane_ocp(20), "sqp-rti")
    _closed_loop(ctl, 8)
    be = ctl.backend
    x0a = ctl.tr.state0(np.array([0.4, -0.02, 0.9, 0.0]), ctl._u_prev)
    iters = {}
    # copies: the controller keeps its warm start in the solver's input, which these solves fill
    w, P = ctl._w.copy(), ctl._P.copy()
    for name, lx, lg in (("cold", np.zeros_like(ctl._lam_x), np.zeros_like(ctl._lam_g)),
                         ("warm", ctl._lam_x.copy(), ctl._lam_g.copy())):
        be.reset()
        out = be.solve(w, lx, lg, P, x0a)
        assert out[4] and be._rt.exitflag == 1
        iters[name] = be._rt.iterations
    assert iters["cold"] >= 5 and iters["warm"] < 0.5 * iters["cold"], iters


def test_missing_daqp_is_a_clear_error(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "daqp", None)  # import daqp now raises ImportError
    with pytest.raises(ControllerError, match="pip install daqp"):
        NMPC(_crane_ocp(10), "sqp-rti")
    assert NMPC(_crane_ocp(10), "sqp-rti", qpsol="qpoases").backend.qpsol == "qpoases"
    with pytest.raises(ControllerError, match="condensing='full'"):
        NMPC(_crane_ocp(10), "sqp-rti", qpsol="daqp", condensing="sparse")


def test_qpoases_warm_start_reduces_qp_iterations():
    ocp = _crane_ocp(20)
    ctl = NMPC(ocp, "sqp-rti", qpsol="qpoases")
    _closed_loop(ctl, 8)
    be = ctl.backend
    x = np.array([0.4, -0.02, 0.9, 0.0])
    P, w = ctl._P.copy(), ctl._w.copy()
    x0a = ctl.tr.state0(x, ctl._u_prev)
    prev = be.qp_data(w, P, ctl.tr.state0(x * 0.98, ctl._u_prev))
    now = be.qp_data(w, P, x0a)
    cold = be.make_qp()
    cold(**now)
    n_cold = cold.stats()["iter_count"]
    warm = be.make_qp()
    warm(**prev)  # the previous step's QP: its active set is the hot start
    warm(**now)
    n_warm = warm.stats()["iter_count"]
    assert n_cold >= 5 and n_warm < 0.5 * n_cold


@needs_gcc
def test_external_linearisation_equals_the_casadi_jacobian():
    ocp = _crane_ocp(10, R_du=1.0)
    F = rk4(ocp.dynamics, ocp.dt, ocp.substeps)
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
    ocp_map = ca.Function("lin", [x, u, p], [F(x, u, p), ca.jacobian(F(x, u, p), x),
                                             ca.jacobian(F(x, u, p), u)])
    calls = []

    def linearize(xk, uk, pk):
        calls.append((xk.shape, uk.shape, pk.shape))
        xn, A, B = (o.full() for o in ocp_map(xk, uk, pk))
        return xn.ravel(), A, B

    for kw in ({"condensing": "full"}, {"condensing": "sparse"},
               {"move_blocking": (1, 1, 2, 2, 4)}):
        calls.clear()
        ext = NMPC(ocp, "sqp-rti", linearize=linearize, **kw)
        # the callback replaces the symbolic stage Jacobian: it is never built (for the chain
        # twin it took most of a 20-minute build)
        assert ext.tr._stage_lin is None
        ref = NMPC(ocp, "sqp-rti", **kw)
        np.testing.assert_allclose(_closed_loop(ext, 10), _closed_loop(ref, 10), atol=1e-9)
        assert calls and set(calls) == {((4,), (1,), (1,))}  # original state, never augmented
    with pytest.raises(ControllerError, match="linearize"):
        NMPC(ocp, "ipopt", linearize=linearize)
    bad = NMPC(ocp, "sqp-rti", linearize=lambda x, u, p: (x, np.eye(4), np.zeros(4)))
    with pytest.raises(ControllerError, match=r"B \(4, 1\)"):
        bad.solve(np.zeros(4), [8.0], ref=crane2d.REFERENCE)


def _qp_memory(ctl: NMPC):
    """The object holding the QP solver's memory: DAQP's workspace, qpOASES' solver, or the
    general-sparse path's step."""
    if not ctl.structured:
        return ctl.backend._step
    rt = ctl.backend._rt
    return rt.model if ctl.backend.qpsol == "daqp" else rt._qp


@pytest.mark.parametrize("qpsol", [None, "qpoases", "osqp"])
def test_a_reset_controller_repeats_a_fresh_one(qpsol):
    # reset() must clear every state a run leaves behind, the QP solvers' own memory included
    # (DAQP's workspace and qpOASES' hot-start working set on the structured path; on the
    # general-sparse path the steps are rebuilt, which also clears the osqp backup's adapted rho)
    ocp = _crane_ocp(10)
    used = NMPC(ocp, "sqp-rti", qpsol=qpsol)
    _closed_loop(used, 12, x0=(3.0, 0.1, 0.5, 0.0))
    used.reset()
    again = _closed_loop(used, 12)
    first_qp = _qp_memory(used)
    assert first_qp is not None
    fresh = _closed_loop(NMPC(ocp, "sqp-rti", qpsol=qpsol), 12)
    np.testing.assert_array_equal(again, fresh)
    used.reset()
    assert _qp_memory(used) is not first_qp


def test_a_backup_qp_that_cannot_answer_in_time_is_not_tried():
    """A rejected QP answer goes to the backup solver only if the backup's time estimate (its
    last duration, decayed at each skip) fits in what is left of the deadline: a backup slower
    than the deadline runs once, then the steps fail at once (counted fallbacks, the reason
    said) instead of overrunning, until the estimate has decayed and it is tried again."""
    import time

    ctl = NMPC(_crane_ocp(10), "sqp-rti", qpsol="qrqp", max_wall_ms=20.0)
    assert not ctl.structured
    _closed_loop(ctl, 2)
    sqp = ctl.backend
    first = sqp._step

    def rejected():  # the first solver's answer failing the KKT check
        out = first().copy()
        out[-3] = np.inf
        return out

    def slow_backup():  # a backup that answers well, but after 40 ms
        time.sleep(0.04)
        return first()

    sqp._step, sqp._backup = rejected, slow_backup
    plant, x = crane2d.plant(), np.zeros(4)
    times, statuses = [], []
    for k in range(4):
        u = ctl.solve(x, crane2d.forecast(k * DT, 10), ref=crane2d.REFERENCE)
        times.append(ctl.last.wall_ms)
        statuses.append(ctl.last.status)
        x = plant(x, u, k * DT).full().ravel()
    assert sqp.backup_calls == 1 and sqp.backup_skips == 3
    assert statuses[0] == "timeout"  # answered, but too late
    assert all(s.startswith("qp_failed: backup QP skipped") for s in statuses[1:])
    assert max(times[1:]) < 20.0 <= times[0]
    assert ctl.fallback_reasons == {"timeout": 1, "qp_failed": 3}
    # each skip forgets a little of the slow answer (BACKUP_ESTIMATE_DECAY): tried again later
    for k in range(4, 10):
        ctl.solve(x, crane2d.forecast(k * DT, 10), ref=crane2d.REFERENCE)
        if sqp.backup_calls == 2:
            break
    assert sqp.backup_calls == 2 and 4 <= sqp.backup_skips <= 8


def _blocking_map(N: int, nu: int, ns: int, blocks, slack_blocks) -> np.ndarray:
    """``T`` with ``v = T V``: the stage-wise (u_k, s_k) of the unblocked QP from the blocked
    QP's variables (the input blocks' first, then the slack blocks')."""
    ub = np.repeat(np.arange(len(blocks)), blocks)
    sb = np.repeat(np.arange(len(slack_blocks)), slack_blocks)
    n_in = len(blocks) * nu
    T = np.zeros((N * (nu + ns), n_in + len(slack_blocks) * ns))
    for k in range(N):
        for a in range(nu):
            T[k * (nu + ns) + a, ub[k] * nu + a] = 1.0
        for a in range(ns):
            T[k * (nu + ns) + nu + a, n_in + sb[k] * ns + a] = 1.0
    return T


@needs_gcc
@pytest.mark.parametrize("substeps", [1, 3])
def test_move_blocking_condenses_to_the_blocked_projection_of_the_unblocked_qp(substeps):
    # the C condensing (mpc.nmpc.condensing) against the SX one of the unblocked problem: the
    # blocked QP is the unblocked one with v = T V substituted (H -> T^T H T, g -> T^T g,
    # A -> A T; rows and their bounds unchanged, a variable's bounds the tightest of its
    # stages), for one interval per block, for input blocks and for coarser slack blocks; a
    # soft constraint (slacks in v) and the rate weight (augmented state) included; with RK4
    # substeps the blocked path's stage Jacobian is the chain rule over them, the SX path's
    # the Jacobian of the whole interval
    x, p = ca.SX.sym("x", 4), ca.SX.sym("p", 1)
    base = _crane_ocp(12, R_du=5.0)
    soft = SoftConstraint(ca.Function("sway", [x, p], [ca.vertcat(x[1], x[3])]), -0.05, 0.05,
                          l1=100.0, l2=1.0)
    ocp = OCP(base.dynamics, N=12, dt=DT, substeps=substeps, Q=base.Q, Q_N=base.Q_N, R=0.1,
              R_du=5.0, x_lb=base.x_lb, x_ub=base.x_ub, u_lb=-1.0, u_ub=1.0, soft=[soft])
    # uncompiled (CasADi's virtual machine): the same values, no gcc in the test
    sx = NMPC(ocp, "sqp-rti", condensing="full", move_blocking=None, compile_stage=False)
    assert sx.backend._cspec is None
    rng = np.random.default_rng(1)
    tr = sx.tr
    w, P = 0.1 * rng.standard_normal(tr.nw), 0.5 * rng.standard_normal(tr.nP)
    x0 = 0.1 * rng.standard_normal(tr.nxa)
    ref = {k: np.asarray(v) for k, v in sx.backend.qp_data(w, P, x0).items()}
    lbx, ubx = ref["lbx"].ravel(), ref["ubx"].ravel()
    for blocks, slacks in (((1,) * 12, None), ((1, 1, 2, 4, 4), None),
                           ((1, 1, 2, 4, 4), (4, 8))):
        ctl = NMPC(ocp, "sqp-rti", move_blocking=blocks, slack_blocking=slacks,
                   compile_stage=False)
        assert f"move blocking {','.join(map(str, blocks))}" in ctl.qp_path
        T = _blocking_map(12, ocp.nu, ocp.ns, blocks, slacks or blocks)
        got = ctl.backend.qp_data(w, P, x0)
        scale = np.abs(ref["h"]).max()
        np.testing.assert_allclose(got["h"], T.T @ ref["h"] @ T, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(got["g"], T.T @ ref["g"].ravel(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got["a"], ref["a"] @ T, rtol=1e-12, atol=1e-12)
        for k in ("lba", "uba"):
            np.testing.assert_allclose(got[k], ref[k].ravel(), rtol=1e-12, atol=1e-12)
        used = T.astype(bool)
        np.testing.assert_array_equal(got["lbx"], [lbx[c].max() for c in used.T])
        np.testing.assert_array_equal(got["ubx"], [ubx[c].min() for c in used.T])


def test_without_a_compiler_auto_blocking_falls_back_to_the_general_sparse_path(monkeypatch):
    """The blocked condensing is C: where it cannot be built, ``auto`` does not block (the
    general-sparse qrqp path, which needs no compiler, as before move blocking) and says why."""
    from mpc.nmpc import controller

    def no_compiler():
        raise ControllerError("the condensing C code could not be built: no C compiler")

    monkeypatch.setattr(controller.blocked_condensing, "library", no_compiler)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    di = ca.Function("di", [x, u], [ca.vertcat(x[1], u)])
    big = OCP(di, N=70, dt=DT, Q=[1.0, 0.1], R=0.1, u_lb=-1, u_ub=1)
    ctl = NMPC(big, "sqp-rti")
    assert not ctl.structured
    assert ctl.qp_reason == "move blocking off: no C compiler for its condensing"


@needs_gcc
def test_move_blocking_options():
    ocp = _crane_ocp(10)
    assert NMPC(ocp, "sqp-rti").backend.blocks == (1,) * 10  # small: not blocked
    small = NMPC(ocp, "sqp-rti")
    assert "without blocking, in C" in small.qp_reason  # the unblocked QP, the C condensing
    assert small.qp_path == "full condensing in C, daqp" and small.backend._cspec is not None
    assert NMPC(ocp, "sqp-rti", move_blocking=None).backend._cspec is None  # CasADi's SX
    for bad in ((1, 2), (0, 10), (2.5, 7.5), "sometimes"):
        with pytest.raises(ControllerError, match="move.blocking"):
            NMPC(ocp, "sqp-rti", move_blocking=bad)
    with pytest.raises(ControllerError, match="full-condensing"):
        NMPC(ocp, "sqp-rti", move_blocking=(5, 5), condensing="sparse")
    with pytest.raises(ControllerError, match="slack_blocking needs move blocking"):
        NMPC(ocp, "sqp-rti", slack_blocking=(5, 5))
    # too many states for unblocked condensing, N within the blocks' single head: auto blocks
    # every interval of the inputs but the slacks by default_slack_blocks, as its reason counts
    x8, u2, p1 = ca.SX.sym("x", 8), ca.SX.sym("u", 2), ca.SX.sym("p")
    f8 = ca.Function("f8", [x8, u2, p1], [ca.vertcat(x8[4:], u2, u2)])
    sway = SoftConstraint(ca.Function("h", [x8, p1], [x8[:2]]), -0.1, 0.1, l1=1e3)
    wide = NMPC(OCP(f8, N=5, dt=DT, Q=np.ones(8), R=0.1, u_lb=-1, u_ub=1, soft=[sway]),
                "sqp-rti")
    assert wide.backend.blocks == (1,) * 5 and wide.backend.slack_blocks == (4, 1)
    assert "slacks over 2" in wide.qp_reason and "(slacks 4,1)" in wide.qp_path
    assert default_blocks(40) == (1, 1, 1, 1, 2, 2, 4, 4, 8, 8, 8)
    assert default_slack_blocks(40) == (4, 36) and default_slack_blocks(3) == (3,)
    for n in (1, 7, 33, 100):
        assert sum(default_blocks(n)) == n
