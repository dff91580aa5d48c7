"""The Pinocchio-derivative linearisation of the RK4 shooting map against the CasADi twin."""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest

from crane_pin.dynamics import CraneDynamics
from crane_pin.dynamics.derivatives import DynamicsDerivatives, RK4Linearisation
from crane_pin.exceptions import SimulationError
from crane_pin.model import load
from crane_pin.symbolic.integrators import rk4_step
from crane_pin.symbolic.twin import casadi_crane_dynamics

#: Coulomb smoothing of the NMPC's prediction (wider than the plant's, see CraneMPC).
V_S = 0.05


def _twin_map(crane, dt, substeps):
    """The twin's RK4 map over one interval, inputs scaled by the force limits."""
    f = casadi_crane_dynamics(crane, coulomb_velocity=V_S)
    x = ca.SX.sym("x", 2 * crane.nq)
    u = ca.SX.sym("u", len(crane.actuators))
    w = ca.SX.sym("w", 2)
    xn = x
    for _ in range(substeps):
        xn = rk4_step(f, xn, u * ca.DM(crane.force_limits.astype(float)), w, dt / substeps)
    return ca.Function("F", [x, u, w], [xn])


def _central_differences(F, x, u, w, eps=1e-6):
    def ev(xx, uu):
        return F(xx, uu, w).full().ravel()

    A = np.column_stack([(ev(x + e, u) - ev(x - e, u)) / (2 * eps)
                         for e in eps * np.eye(x.size)])
    B = np.column_stack([(ev(x, u + e) - ev(x, u - e)) / (2 * eps)
                         for e in eps * np.eye(u.size)])
    return ev(x, u), A, B


@pytest.mark.parametrize("name, substeps, compiled", [("shipyard_gantry", 1, False),
                                                      ("shipyard_gantry", 1, True),
                                                      ("shipyard_gantry_chain", 4, False),
                                                      ("inteco_3d_crane", 2, False)])
def test_rk4_linearisation_equals_finite_differences_of_the_twin(name, substeps, compiled):
    """Both paths of the drag and friction derivatives: numpy, and the compiled function the
    chain twin's NMPC uses (on the one-link gantry, whose rope and hook also share a joint: the
    chain's would cost a 20 s compile; test_compiled_horizon... ties the two paths together)."""
    crane = load(name)
    rng = np.random.default_rng(3)
    # off equilibrium, moving, in a cross wind: every drag, friction and Coriolis term active
    x = np.concatenate([crane.q0 + 0.05 * rng.standard_normal(crane.nq),
                        0.1 * rng.standard_normal(crane.nv)])
    u = rng.uniform(-0.5, 0.5, len(crane.actuators))
    w = np.array([11.0, -4.0])
    lin = RK4Linearisation(CraneDynamics(crane, coulomb_velocity=V_S), dt=0.1,
                           substeps=substeps, u_scale=crane.force_limits, compiled=compiled)
    x_next, A, B = lin(x, u, w)
    assert lin.evaluations == 4 * substeps
    F = _twin_map(crane, 0.1, substeps)
    x_fd, A_fd, B_fd = _central_differences(F, x, u, w)
    np.testing.assert_allclose(x_next, x_fd, rtol=0, atol=1e-10 * (1 + np.abs(x_fd).max()))
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-7 * (1 + np.abs(A_fd).max()))
    np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-7 * (1 + np.abs(B_fd).max()))


def test_frozen_jacobian_linearisation_of_the_chain():
    """``jacobian="frozen"``: one ABA derivative per interval; the state map stays the exact RK4
    map; the Jacobian is exact where it does not change over the interval (at rest under the
    holding force, still air) and near it in the chain's swinging working range."""
    from mpc.crane.task import holding_force

    crane = load("shipyard_gantry_chain")
    scale = crane.force_limits.astype(float)
    dyn = CraneDynamics(crane, coulomb_velocity=V_S)
    exact = RK4Linearisation(dyn, dt=0.1, substeps=4, u_scale=scale)
    frozen = RK4Linearisation(dyn, dt=0.1, substeps=4, u_scale=scale, jacobian="frozen")
    u = holding_force(crane) / scale
    rest = np.concatenate([crane.q0, np.zeros(crane.nv)])
    for a, b in zip(exact(rest, u, np.zeros(2)), frozen(rest, u, np.zeros(2)), strict=True):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
    assert frozen.evaluations == 1
    rng = np.random.default_rng(1)
    x = np.concatenate([crane.q0 + 0.002 * rng.standard_normal(crane.nq),
                        0.002 * rng.standard_normal(crane.nv)])
    w = np.array([12.0, 2.0])
    (xe, Ae, Be), (xf, Af, Bf) = exact(x, u, w), frozen(x, u, w)
    np.testing.assert_allclose(xf, xe, rtol=0, atol=1e-12)
    # measured: 0.35 % and 0.02 % of the largest entry with the Jacobian at the step's midpoint
    # (0.94 % and 0.03 % with the one at the interval's start)
    assert np.abs(Af - Ae).max() <= 0.007 * np.abs(Ae).max()
    assert np.abs(Bf - Be).max() <= 0.0005 * np.abs(Be).max()
    # the state map may come from elsewhere (the compiled twin in CraneMPC): it is used as given,
    # a CasADi Function through its buffers
    shifted = RK4Linearisation(dyn, dt=0.1, substeps=4, u_scale=scale, jacobian="frozen",
                               step=lambda x, u, w: x + 1.0)
    np.testing.assert_array_equal(shifted(x, u, w)[0], x + 1.0)
    # a horizon at once (stacked matrix algebra): the same numbers as interval by interval
    xs = np.stack([x, rest, 0.5 * (x + rest)])
    us, ps = np.stack([u, -u, 0 * u]), np.array([[12.0, 2.0], [0.0, 0.0], [-5.0, 9.0]])
    for k, part in enumerate(frozen.horizon(xs, us, ps)):
        one = np.stack([frozen(xk, uk, pk)[k] for xk, uk, pk in zip(xs, us, ps, strict=True)])
        np.testing.assert_allclose(part, one, rtol=0, atol=1e-13 * np.abs(one).max())
    F = _twin_map(crane, 0.1, 4)
    buffered = RK4Linearisation(dyn, dt=0.1, substeps=4, u_scale=scale, jacobian="frozen", step=F)
    for _ in range(2):  # the buffers are reused: the second call must not see the first's
        np.testing.assert_allclose(buffered(x, u, w)[0], xe, rtol=0, atol=1e-12)
        x, xe = rest, exact(rest, u, w)[0]
    with pytest.raises(SimulationError, match="jacobian must be one of"):
        RK4Linearisation(dyn, dt=0.1, jacobian="exact")


def test_jacobian_blocks_share_the_jacobian_at_each_blocks_midpoint():
    """``blocks``: one frozen Jacobian per block of consecutive intervals, at the block's
    midpoint in time (an odd block: the midpoint of its middle interval's step; an even one:
    the end of its first half), the states of every interval's step unchanged; on a rollout of
    the swinging chain in wind it stays near the exact Jacobian of each interval."""
    from mpc.crane.task import holding_force

    crane = load("shipyard_gantry_chain")
    scale = crane.force_limits.astype(float)
    dyn = CraneDynamics(crane, coulomb_velocity=V_S)
    frozen = RK4Linearisation(dyn, dt=0.1, substeps=4, u_scale=scale, jacobian="frozen")
    blocks = (1, 3, 4)
    blocked = RK4Linearisation(dyn, dt=0.1, substeps=4, u_scale=scale, jacobian="frozen",
                               blocks=blocks)
    # from rest, the carriages pushed for 1 s in a cross wind: the chain swings as it does in a
    # move (random kinks would excite its 64 rad/s link modes, which no MPC horizon holds)
    u = holding_force(crane) / scale + np.array([0.3, -0.1])
    w = np.array([12.0, 2.0])
    x = [np.concatenate([crane.q0, np.zeros(crane.nv)])]
    for _ in range(10):
        x[-1] = frozen(x[-1], u, w)[0]
    for _ in range(7):  # a consistent horizon: each state the step of the one before
        x.append(frozen(x[-1], u, w)[0])
    X, U, P = np.array(x), np.tile(u, (8, 1)), np.tile(w, (8, 1))
    (xf, Af, Bf), (xb, Ab, Bb) = frozen.horizon(X, U, P), blocked.horizon(X, U, P)
    assert blocked.evaluations == 3
    np.testing.assert_array_equal(xb, xf)
    tight = {"rtol": 0, "atol": 1e-12 * np.abs(Af).max()}
    np.testing.assert_allclose(Ab[0], Af[0], **tight)
    np.testing.assert_allclose(Bb[0], Bf[0], rtol=0, atol=1e-12 * np.abs(Bf).max())
    for k in (1, 2, 3):  # odd block: the middle interval's own midpoint
        np.testing.assert_allclose(Ab[k], Af[2], **tight)
        np.testing.assert_allclose(Bb[k], Bf[2], rtol=0, atol=1e-12 * np.abs(Bf).max())
    # even block 4..7: the Jacobian at x⁺_5 (a state map whose step midpoint is that point)
    at = xf[5]
    point = RK4Linearisation(dyn, dt=0.1, substeps=4, u_scale=scale, jacobian="frozen",
                             step=lambda xk, uk, wk: 2 * at - xk)
    _, A5, B5 = point(at, u, w)
    for k in (4, 5, 6, 7):
        np.testing.assert_allclose(Ab[k], A5, **tight)
        np.testing.assert_allclose(Bb[k], B5, rtol=0, atol=1e-12 * np.abs(B5).max())
    # against the exact Jacobian through the RK4 stages, interval by interval: measured at most
    # 0.015 % (A) and 0.060 % (B) of the largest entry per block, 0.0014 % and 0.011 % with one
    # Jacobian per interval
    exact = RK4Linearisation(dyn, dt=0.1, substeps=4, u_scale=scale)
    for k in range(8):
        _, Ae, Be = exact(X[k], u, w)
        assert np.abs(Ab[k] - Ae).max() <= 1e-3 * np.abs(Ae).max(), k
        assert np.abs(Bb[k] - Be).max() <= 5e-3 * np.abs(Be).max(), k
    with pytest.raises(SimulationError, match=r"cover 8 intervals, the horizon has 7"):
        blocked.horizon(X[:7], U[:7], P[:7])
    with pytest.raises(SimulationError, match="need jacobian='frozen'"):
        RK4Linearisation(dyn, dt=0.1, blocks=(2, 2))
    for bad in ((2, 0), (1.5, 2), "ab"):
        with pytest.raises(SimulationError, match="positive integers"):
            RK4Linearisation(dyn, dt=0.1, jacobian="frozen", blocks=bad)
    blocked.blocks = (1,) * 8  # one per interval: the unblocked horizon
    assert blocked.blocks is None


@pytest.mark.skipif(shutil.which("gcc") is None, reason="the blocked condensing is compiled C")
def test_an_external_linearisation_takes_the_blocked_qp_past_its_state_limit():
    """``move_blocking="auto"`` condenses in C at any state count when the stage linearisation
    comes from a callback (the chain twin's Pinocchio derivatives; no symbolic Jacobian), and
    says so; without one the limit :data:`mpc.nmpc.rti.BLOCKED_MAX_STATES` stands."""
    from mpc import NMPC, OCP
    from mpc.nmpc.integrators import rk4
    from mpc.nmpc.rti import BLOCKED_MAX_STATES, default_blocks

    n = BLOCKED_MAX_STATES // 2 + 1  # coupled oscillators: 2 n states, past the limit
    x, u = ca.SX.sym("x", 2 * n), ca.SX.sym("u", 2)
    push = ca.vertcat(u, ca.SX.zeros(n - 2))
    spring = ca.vertcat(x[1:n], 0) - 2 * x[:n] + ca.vertcat(0, x[:n - 1])
    f = ca.Function("springs", [x, u], [ca.vertcat(x[n:], spring - 0.1 * x[n:] + push)])
    ocp = OCP(f, N=40, dt=0.1, Q=np.ones(2 * n), R=0.1, R_du=1.0, u_lb=-1.0, u_ub=1.0)
    F = rk4(ocp.dynamics, ocp.dt, ocp.substeps)
    xs, us, ps = ca.SX.sym("x", 2 * n), ca.SX.sym("u", 2), ca.SX.sym("p", ocp.np)
    stage = ca.Function("lin", [xs, us, ps], [F(xs, us, ps), ca.jacobian(F(xs, us, ps), xs),
                                              ca.jacobian(F(xs, us, ps), us)])

    def linearize(xk, uk, pk):
        xn, A, B = (o.full() for o in stage(xk, uk, pk))
        return xn.ravel(), A, B

    external = NMPC(ocp, "sqp-rti", linearize=linearize)
    assert external.backend.blocks == default_blocks(40)
    assert "move blocking" in external.qp_path and "daqp" in external.qp_path
    assert f"at {2 * n} states condensed in C on the external linearisation" in \
        external.qp_reason
    x0 = np.r_[np.ones(n), np.zeros(n)]
    for _ in range(3):
        external.solve(x0)
    assert external.stats.solves == 3 and external.stats.fallbacks == 0
    assert "too large for full condensing even with move blocking" in NMPC(ocp, "sqp-rti").qp_reason


@pytest.mark.skipif(shutil.which("gcc") is None, reason="the blocked condensing is compiled C")
def test_the_chain_twin_mpc_condenses_in_c_with_one_jacobian_per_move_block():
    """The 8-link chain's full twin in ``CraneMPC``: the move-blocked C condensing (not sparse
    HPIPM), said in the QP path and its reason, and the Pinocchio linearisation with one
    frozen Jacobian per move block; a few closed-loop steps without a fallback."""
    from crane_pin.simulation import simulate
    from crane_pin.wind import ConstantWind
    from mpc.crane.controller import CraneMPC
    from mpc.nmpc.rti import default_blocks

    crane = load("shipyard_gantry_chain")
    # uncompiled (gcc builds of the chain's functions would cost more than the test), and a
    # short cold start: the test is about the path, not the plan
    ctrl = CraneMPC(crane, (3.0, 0.0), forecast="persistence", model="twin",
                    max_wall_ms=np.inf,
                    nmpc_options={"compile_stage": False, "cold_iterations": 2})
    path, reason = ctrl.nmpc.qp_path, ctrl.nmpc.qp_reason
    assert path.startswith("full condensing with move blocking 1,1,1,1,2,2,4,4,8,8,8"), path
    assert path.endswith("daqp") and "at 36 states condensed in C on the external" in reason
    lin = ctrl.nmpc.backend.linearize
    assert lin.blocks == default_blocks(40)
    assert ctrl.linearisation == "pinocchio (frozen Jacobian per move block)"
    simulate(crane, ctrl, ConstantWind(12.0), duration=0.2, integrator="rk4")
    summary = ctrl.summary()  # the cold start, then a real-time iteration
    assert summary["solves"] == 2 and summary["fallbacks"] == 0
    assert lin.evaluations > 0 and lin.evaluations % 11 == 0  # 11 Jacobians per horizon


def test_compiled_horizon_equals_the_numpy_path_interval_by_interval():
    """The compiled drag part through the stacked path of ``horizon`` (what the NMPC's horizon
    call runs) against the numpy derivatives one interval at a time."""
    crane = load("shipyard_gantry")
    dyn = CraneDynamics(crane, coulomb_velocity=V_S)
    scale = crane.force_limits.astype(float)
    batch = RK4Linearisation(dyn, dt=0.1, substeps=2, u_scale=scale, jacobian="frozen",
                             compiled=True)
    single = RK4Linearisation(dyn, dt=0.1, substeps=2, u_scale=scale, jacobian="frozen")
    rng = np.random.default_rng(5)
    xs = np.array([np.concatenate([crane.q0 + 0.05 * rng.standard_normal(crane.nq),
                                   0.1 * rng.standard_normal(crane.nv)]) for _ in range(4)])
    us, ps = rng.uniform(-0.5, 0.5, (4, 2)), np.array([[11.0, -4.0], [0, 0], [3, 3], [-8, 1]])
    for k, part in enumerate(batch.horizon(xs, us, ps)):
        one = np.stack([single(xk, uk, pk)[k] for xk, uk, pk in zip(xs, us, ps, strict=True)])
        np.testing.assert_allclose(part, one, rtol=0, atol=1e-11 * np.abs(one).max())
    assert batch.evaluations == 4


def test_acceleration_derivatives_in_still_air_at_rest():
    """No wind, no motion: the drag guard (|r| = 0) must give the slope 0, not NaN."""
    crane = load("shipyard_gantry")
    dd = DynamicsDerivatives(CraneDynamics(crane))
    d = dd(crane.q0, np.zeros(crane.nv), np.zeros(2), np.zeros(2))
    assert np.all(np.isfinite(d.dq)) and np.all(np.isfinite(d.dv))
    np.testing.assert_allclose(d.a, CraneDynamics(crane).acceleration(
        crane.q0, np.zeros(crane.nv), np.zeros(2)), atol=1e-12)


def test_multirope_block_is_refused_with_a_clear_error():
    crane = load("shipyard_gantry_2rope")
    with pytest.raises(SimulationError, match="loop closures"):
        DynamicsDerivatives(CraneDynamics(crane))


def test_the_rti_takes_a_whole_horizon_in_one_call_when_the_callback_has_one():
    """``linearize.horizon`` (all stages as rows, stacked results) fills the QP data in the
    same layout as the stage-by-stage calls: the same closed loop, and only horizon calls."""
    from mpc import NMPC, OCP
    from mpc.crane import planar as crane2d
    from mpc.nmpc.integrators import rk4

    base = crane2d.problem()
    ocp = OCP(base.dynamics, N=10, dt=0.1, Q=np.diag(base.Q), Q_N=np.diag(base.Q_N), R=0.1,
              R_du=1.0, x_lb=base.x_lb, x_ub=base.x_ub, u_lb=-1.0, u_ub=1.0)
    F = rk4(ocp.dynamics, ocp.dt, ocp.substeps)
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
    stage = ca.Function("lin", [x, u, p], [F(x, u, p), ca.jacobian(F(x, u, p), x),
                                           ca.jacobian(F(x, u, p), u)])

    def linearize(xk, uk, pk):
        xn, A, B = (o.full() for o in stage(xk, uk, pk))
        return xn.ravel(), A, B

    class Horizon:
        calls = 0

        def __call__(self, xk, uk, pk):
            raise AssertionError("the stage-by-stage path was taken")

        def horizon(self, X, U, P):
            self.calls += 1
            return tuple(np.array(r) for r in zip(*map(linearize, X, U, P), strict=True))

    def closed_loop(ctl):
        plant, xk, us = crane2d.plant(), np.zeros(4), []
        for k in range(8):
            us.append(ctl.solve(xk, crane2d.forecast(k * 0.1, ocp.N), ref=crane2d.REFERENCE))
            xk = plant(xk, us[-1], k * 0.1).full().ravel()
        return np.array(us)

    for kw in ({}, {"condensing": "sparse"}):
        batch = Horizon()
        got = closed_loop(NMPC(ocp, "sqp-rti", linearize=batch, **kw))
        np.testing.assert_allclose(got, closed_loop(NMPC(ocp, "sqp-rti", linearize=linearize,
                                                         **kw)), rtol=0, atol=1e-12)
        assert batch.calls >= 8
