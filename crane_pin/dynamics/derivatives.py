"""Analytical derivatives of the crane dynamics and of its RK4 shooting map, from Pinocchio.

Continuous part, ``v̇ = a(q, v, u, w)`` of :class:`~crane_pin.dynamics.CraneDynamics`:
``pin.computeABADerivatives(q, v, τ, f_ext)`` gives ``∂v̇/∂q``, ``∂v̇/∂v`` (external forces held
constant in the joints' local frames) and ``M⁻¹ = ∂v̇/∂τ``; the friction and drag terms follow by
the chain rule, as in :func:`crane_pin.analysis.jacobians.dynamics_jacobians` (same formulas, with
the smoothed Coulomb slope ``c/v_s sech²(v/v_s)`` always kept: this is the exact derivative of the
model, which a shooting map needs):

    ∂v̇/∂v += M⁻¹ diag(−d − (c/v_s) sech²(v/v_s))
    ∂v̇/∂q += M⁻¹ Σ_b J_bᵀ [I; [p_b]×] ∂f_b/∂r ([Rᵀw]× J_ω − ∂v_p/∂q)
    ∂v̇/∂v += M⁻¹ Σ_b J_bᵀ [I; [p_b]×] ∂f_b/∂r (−J_p)
    ∂v̇/∂u  = M⁻¹ S

Discrete part, the classic RK4 step ``x⁺ = x + h/6 (k₁ + 2k₂ + 2k₃ + k₄)`` on ``x = [q; v]``
(``q̇ = v``, every crane joint has ``nq = nv``) with ``u`` and ``w`` held. Its Jacobian
``Φ = ∂x⁺/∂(x, u)`` is the chain rule through the four stages: with ``y_i`` the stage points and
``Σ_i = ∂y_i/∂(x, u)``,

    Σ₁ = Σ,  Σ₂ = Σ + h/2 K₁,  Σ₃ = Σ + h/2 K₂,  Σ₄ = Σ + h K₃,
    K_i = ∂f/∂x(y_i) Σ_i + [0  ∂f/∂u(y_i)],     Σ⁺ = Σ + h/6 (K₁ + 2K₂ + 2K₃ + K₄),

starting from ``Σ = [I 0]`` and repeated over the substeps. ``∂f/∂x = [[0, I], [∂v̇/∂q, ∂v̇/∂v]]``
is never formed: ``K_i = [Σ_i,v; ∂v̇/∂q Σ_i,q + ∂v̇/∂v Σ_i,v + [0 M⁻¹S]]``. This is the exact
derivative of the same RK4 map the CasADi twin gives (:mod:`crane_pin.symbolic.twin`), at the cost
of four ABA-derivative calls per substep instead of a dense symbolic Jacobian of ABA whose size
grows with the square of the number of joints.

``jacobian="frozen"`` trades that exactness for one ABA-derivative call per interval: the Jacobian
``J̃ = ∂(f, 0)/∂(x, u)`` at the midpoint ``½(x + x⁺)`` of the interval's nonlinear step is held
over the interval and ``Φ = P(hJ̃)^M`` with ``P(hJ̃) = I + hJ̃ + (hJ̃)²/2 + (hJ̃)³/6 + (hJ̃)⁴/24``
(the RK4 step of the linearised ODE, ``M`` substeps); ``x⁺`` is still the RK4 step of the
nonlinear model. In a real-time iteration this is an inexact Jacobian with exact gaps: a
converged iterate still satisfies the model's dynamics, the QP's sensitivities carry an error
that grows with the change of ``J`` over the interval (the midpoint's is second order in it, the
start's first order: on the 8-link chain hanging in 12 m/s wind ``max |ΔA| / max |A|`` 1.0 %
against 3.0 % at the start, 78 % against 116 % at random kinks of 0.03 rad whose 64 rad/s link
modes turn by 6 rad over the interval; exact at rest).

``blocks`` goes one step further for a horizon: consecutive intervals (e.g. the NMPC's move
blocks) share the frozen Jacobian at the block's midpoint in time, so a horizon of 40 intervals
takes 11 ABA derivatives and 11 polynomials; the states ``x⁺`` are still every interval's own
nonlinear step. The error grows with the change of ``J`` over the block: on the horizons the
chain twin's MPC linearises moving 10 m in 12 m/s wind, ``max |ΔA| / max |A|`` at most 6.4e-4
against the exact Jacobian (6.3e-5 with one per interval; ``benchmarks/chain_linearisation.py``).

Cost (8-link chain, 18 joints, 9 drag bodies, on a loaded 2-core machine): the ABA derivatives
are ~60 µs a call; written in numpy the drag and friction terms above are ~80 small array
operations, ~0.4 ms a call, so ``compiled=True`` takes them (the same laws on the twin's
kinematics, differentiated by CasADi) from one compiled function called through zero-copy
buffers, and leaves numpy the two products with ``M⁻¹``. ``benchmarks/chain_linearisation.py``
measures every variant.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from crane_pin import laws
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.exceptions import SimulationError
from crane_pin.symbolic.buffered import BufferedFunction

#: Jacobian modes of :class:`RK4Linearisation`.
JACOBIANS = ("stages", "frozen")
#: gcc flags of :func:`drag_friction_function`: at -O2 it compiles as fast as at -O1 (16 s for
#: the 8-link chain) and a horizon's derivatives take 10 % less time (measured 3.1 against
#: 3.45 ms for 40 intervals, load 2.8).
DRAG_FLAGS = ("-O2", "-fPIC", "-shared")


@dataclass(frozen=True)
class AccelerationDerivatives:
    """``v̇`` and its partial derivatives at one point.

    Attributes
    ----------
    a : numpy.ndarray
        ``v̇`` (nv,) [m/s² or rad/s²].
    dq, dv : numpy.ndarray
        ``∂v̇/∂q``, ``∂v̇/∂v`` (nv, nv).
    du : numpy.ndarray
        ``∂v̇/∂u = M⁻¹ S`` (nv, nu) [1/kg or 1/(kg m²)].
    """

    a: np.ndarray
    dq: np.ndarray
    dv: np.ndarray
    du: np.ndarray


class DynamicsDerivatives:
    """``v̇`` of a :class:`CraneDynamics` with its exact derivatives (see the module docstring).

    Holds its own ``pin.Data`` and work arrays (creating a ``pin.Data`` costs more than a
    derivative evaluation, and at the chain's size numpy's per-array overhead is most of the
    cost), so one instance must not be shared between threads.

    Parameters
    ----------
    dyn : CraneDynamics
        The dynamics (its ``coulomb_velocity`` and air density are the ones differentiated).
    compiled : bool
        Compute the friction torque, the drag wrenches and their derivatives ``∂f_b/∂(q, v)``
        in one compiled CasADi function of the kinematics (:func:`drag_friction_function`, the
        same laws, differentiated by CasADi; gcc once per crane, cached on disk) instead of the
        Pinocchio frame derivatives and numpy above: ~0.1 ms instead of ~0.5 ms per evaluation
        on the 8-link chain, where the numpy version is ~80 small array operations. Pinocchio's
        ABA derivatives are the same in both. Without a compiler the function runs uncompiled.
    """

    def __init__(self, dyn: CraneDynamics, compiled: bool = False) -> None:
        crane, model = dyn.crane, dyn.model
        if dyn.nq != dyn.nv:
            raise SimulationError(f"crane '{crane.name}': derivatives of x = [q; v] need "
                                  f"nq == nv, got nq={dyn.nq}, nv={dyn.nv}")
        if crane.closures:
            raise SimulationError(f"crane '{crane.name}' has loop closures (a multi-rope "
                                  "block): its dynamics are constrained, not plain ABA")
        for b in dyn.drag.bodies:
            frame = model.frames[b.frame]
            if frame.parentJoint != b.joint or not np.allclose(frame.placement.rotation,
                                                               np.eye(3)):
                raise SimulationError(f"crane '{crane.name}': drag body '{b.name}' needs a frame "
                                      "on its joint with the joint's axes")
        self.dyn, self.model = dyn, model
        self.data = model.createData()
        self.kin = model.createData()
        drag, nv = dyn.drag, dyn.nv
        self._frames = list(drag.frames)
        self._joints = list(drag.joints)
        self._cda, self._rho = drag.cda, drag.rho
        p = drag.points  # [p]× of each drag point: the moment p × f about its joint
        lever = np.zeros((len(p), 3, 3))
        lever[:, 0, 1], lever[:, 0, 2], lever[:, 1, 2] = -p[:, 2], p[:, 1], -p[:, 0]
        lever[:, 1, 0], lever[:, 2, 0], lever[:, 2, 1] = p[:, 2], -p[:, 1], p[:, 0]
        self._lever = lever
        # bodies sharing a joint (a rope link and the hook below it) add into one wrench
        self._unique = sorted(set(self._joints))
        self._sum = np.array([[float(j == k) for j in self._joints] for k in self._unique])
        self._fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            self._fext.append(pin.Force.Zero())
        # writable views of the stored wrenches: no pin.Force is built per call
        self._wrench = [self._fext[j].np for j in self._unique]
        self._zeros = np.zeros(nv)
        self._actuated = np.asarray(dyn.actuated)
        friction = dyn.friction
        self._viscous, self._coulomb = friction.viscous, friction.coulomb
        self._v_s = friction.coulomb_velocity
        n = len(self._frames)
        self._jac = np.zeros((n, 6, nv))      # LOCAL frame Jacobians [J_p; J_ω] of the points
        self._dvp = np.zeros((n, 3, nv))      # ∂v_p/∂q of their LOCAL velocities
        self._rot = np.zeros((n, 2, 3))       # first two rows of each joint's rotation
        self._dr = np.zeros((n, 3, 2 * nv))   # ∂r/∂(q, v) of each relative air velocity
        #: ``[∂v̇/∂q  ∂v̇/∂v]`` (nv, 2 nv), ``v̇`` (nv,) and ``M⁻¹`` of the last :meth:`evaluate`
        self.jx = np.zeros((nv, 2 * nv))
        self.a = np.zeros(nv)
        self.minv = np.zeros((nv, nv))
        self._pre = None
        if compiled:
            self._pre = BufferedFunction(drag_friction_function(dyn), compile=DRAG_FLAGS)
            for i, view in enumerate(self._wrench):  # written straight into the pin.Force
                self._pre.bind_result(1 + i, view)
        # pin 4.1 fills both triangles of Minv; older releases only the upper one
        pin.computeABADerivatives(model, self.data, crane.q0, self._zeros, self._zeros)
        self._mirror = not np.array_equal(self.data.Minv, self.data.Minv.T)

    def _aba_part(self, slope: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:attr:`minv` and the ABA part of :attr:`jx` from the last ABA derivatives: ``[∂a/∂q,
        ∂a/∂v + M⁻¹ diag(∂τ_friction/∂v)]`` (``slope``: the friction's slope per joint)."""
        data, nv = self.data, self.dyn.nv
        minv = self.minv
        minv[:] = data.Minv
        if self._mirror:
            minv[:] = np.triu(minv) + np.triu(minv, 1).T
        jx = self.jx
        jx[:, :nv] = data.ddq_dq
        jx[:, nv:] = data.ddq_dv
        jx[:, nv:] += minv * slope
        return minv, jx

    def _evaluate_compiled(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                           wind: np.ndarray) -> None:
        """:meth:`evaluate` through :func:`drag_friction_function`."""
        model, data, nv, pre = self.model, self.data, self.dyn.nv, self._pre
        x, uu, w = pre.args
        x[:nv] = q
        x[nv:] = v
        uu[:] = u
        w[:] = wind[:2]
        pre()
        tau, jp, df, slope = pre.res[0], *pre.res[-3:]
        pin.computeABADerivatives(model, data, q, v, tau, self._fext)
        minv, jx = self._aba_part(slope)
        if len(self._frames):  # column-major CasADi outputs: J_pᵀ (nv, 3n), (∂f/∂(q, v))ᵀ
            jx += minv @ (jp.reshape(nv, -1) @ df.reshape(2 * nv, -1).T)
        self.a[:] = data.ddq

    def evaluate(self, q: np.ndarray, v: np.ndarray, u: np.ndarray, wind: np.ndarray) -> None:
        """Fill :attr:`a`, :attr:`jx` and :attr:`minv` at ``(q, v)`` for motor forces ``u`` [N]
        and a uniform horizontal wind ``wind = (w_x, w_y)`` [m/s] (the arrays are overwritten by
        the next call; :meth:`__call__` returns copies)."""
        if self._pre is not None:
            self._evaluate_compiled(q, v, u, wind)
            return
        model, data, kin, nv = self.model, self.data, self.kin, self.dyn.nv
        tau = laws.friction_torque(v, self._viscous, self._coulomb, self._v_s, laws.NUMPY)
        tau[self._actuated] += u
        n = len(self._frames)
        if n:
            # placements, velocities and their derivatives in one pass; the drag points'
            # velocities are their LOCAL frame Jacobians times v (the same numbers WindDrag
            # reads one by one)
            pin.computeForwardKinematicsDerivatives(model, kin, q, v, self._zeros)
            local = pin.ReferenceFrame.LOCAL
            jac, dvp, rot, oMi = self._jac, self._dvp, self._rot, kin.oMi
            for i, (f, j) in enumerate(zip(self._frames, self._joints, strict=True)):
                dv_dq, jac[i] = pin.getFrameVelocityDerivatives(model, kin, f, local)
                dvp[i] = dv_dq[:3]
                rot[i] = oMi[j].rotation[:2]
            jp, jw = jac[:, :3], jac[:, 3:]
            w_local = wind[0] * rot[:, 0] + wind[1] * rot[:, 1]  # Rᵀ (w_x, w_y, 0)
            rel = w_local - jp @ v
            f_local = laws.drag_force(self._cda, rel, self._rho, laws.NUMPY)
            wrench = self._sum @ np.hstack([f_local, (self._lever @ f_local[:, :, None])[:, :, 0]])
            for view, wr in zip(self._wrench, wrench, strict=True):
                view[:] = wr
            pin.computeABADerivatives(model, data, q, v, tau, self._fext)
        else:
            pin.computeABADerivatives(model, data, q, v, tau)
        minv, jx = self._aba_part(laws.friction_slope(v, self._viscous, self._coulomb, self._v_s))
        if n:
            # ∂r/∂q = [Rᵀw]× J_ω − ∂v_p/∂q and ∂r/∂v = −J_p, all bodies at once; the generalised
            # force Σ_b J_pᵀ ∂f/∂r ∂r as one (nv, 3n) @ (3n, 2nv) product
            dr = self._dr
            wx, wy, wz = w_local[:, 0, None], w_local[:, 1, None], w_local[:, 2, None]
            dr[:, 0, :nv] = wy * jw[:, 2] - wz * jw[:, 1]
            dr[:, 1, :nv] = wz * jw[:, 0] - wx * jw[:, 2]
            dr[:, 2, :nv] = wx * jw[:, 1] - wy * jw[:, 0]
            dr[:, :, :nv] -= dvp
            dr[:, :, nv:] = -jp
            df = laws.drag_force_jacobian(self._cda, rel, self._rho)  # (n, 3, 3)
            jp_df = (np.transpose(jp, (0, 2, 1)) @ df).transpose(1, 0, 2).reshape(nv, 3 * n)
            jx += minv @ (jp_df @ dr.reshape(3 * n, 2 * nv))
        self.a[:] = data.ddq

    def evaluate_many(self, x: np.ndarray, u: np.ndarray,
                      wind: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`evaluate` at the rows of ``x = [q, v]`` (n, 2 nv), ``u`` (n, nu) [N] and
        ``wind`` (n, 2) [m/s]: stacked ``(a, jx, minv)``, (n, nv), (n, nv, 2 nv), (n, nv, nv).

        Only Pinocchio's ABA derivatives and the compiled function run per row; the products
        with ``M⁻¹`` are one stacked numpy operation each (at the chain's size numpy's overhead
        per operation, not its arithmetic, is the cost)."""
        nv, n = self.dyn.nv, len(x)
        a, jx, minv = np.empty((n, nv)), np.empty((n, nv, 2 * nv)), np.empty((n, nv, nv))
        if self._pre is None:
            for k in range(n):
                self.evaluate(x[k, :nv], x[k, nv:], u[k], wind[k])
                a[k], jx[k], minv[k] = self.a, self.jx, self.minv
            return a, jx, minv
        model, data, pre = self.model, self.data, self._pre
        xa, ua, wa = pre.args
        tau, jp, df, slope = pre.res[0], *pre.res[-3:]
        jp_t, df_t = jp.reshape(nv, -1), df.reshape(2 * nv, -1)  # the column-major outputs
        slopes, gen = np.empty((n, 1, nv)), np.empty((n, nv, 2 * nv))
        for k in range(n):
            xa[:] = x[k]
            ua[:] = u[k]
            wa[:] = wind[k]
            pre()
            pin.computeABADerivatives(model, data, x[k, :nv], x[k, nv:], tau, self._fext)
            minv[k], a[k], slopes[k, 0] = data.Minv, data.ddq, slope
            jx[k, :, :nv], jx[k, :, nv:] = data.ddq_dq, data.ddq_dv
            gen[k] = jp_t @ df_t.T  # Σ_b J_pᵀ ∂f_b/∂(q, v)
        if self._mirror:
            minv = np.triu(minv) + np.swapaxes(np.triu(minv, 1), 1, 2)
        jx[:, :, nv:] += minv * slopes
        jx += minv @ gen
        return a, jx, minv

    def __call__(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                 wind: np.ndarray) -> AccelerationDerivatives:
        """Derivatives at ``(q, v)`` for motor forces ``u`` [N] and a uniform horizontal wind
        ``wind = (w_x, w_y)`` [m/s] at every drag body."""
        nv = self.dyn.nv
        self.evaluate(np.asarray(q, dtype=float), np.asarray(v, dtype=float),
                      np.asarray(u, dtype=float), np.asarray(wind, dtype=float))
        return AccelerationDerivatives(a=self.a.copy(), dq=self.jx[:, :nv].copy(),
                                       dv=self.jx[:, nv:].copy(),
                                       du=self.minv[:, self._actuated])


def drag_friction_function(dyn: CraneDynamics) -> ca.Function:
    """``(x, u, w) -> (τ, wrench_1 .. wrench_m, J_p, ∂f/∂(q, v), ∂τ_f/∂v)`` of
    :class:`DynamicsDerivatives` as one CasADi Function, from the twin's kinematics
    (:func:`crane_pin.symbolic.aba.kinematics_sx`) and the same laws as
    :mod:`crane_pin.symbolic.twin`.

    ``x = [q; v]``, ``u`` the motor forces [N], ``w`` the horizontal wind [m/s]; out: the joint
    torques ``τ = S u + τ_f(v)`` (nv,), the drag wrench ``[f; p × f]`` (6,) of each joint
    carrying a drag body, in its LOCAL frame (one output each, in joint order), the stacked
    drag-point Jacobians ``J_p`` (3n, nv), the Jacobian of the stacked drag forces ``f_b`` with
    respect to ``(q, v)`` (3n, 2nv) (their column-major storage reads row-major as the
    transposes) and the friction slope (nv,). The rail-end buffers are left out, as in the
    numpy path (they act only past the travel limits).
    """
    from crane_pin.symbolic.aba import kinematics_sx  # the symbolic core: only when compiled

    crane, model, drag = dyn.crane, dyn.model, dyn.drag
    nq, nv = dyn.nq, dyn.nv
    x, u, w = ca.SX.sym("x", nq + nv), ca.SX.sym("u", dyn.nu), ca.SX.sym("w", 2)
    q, v = x[:nq], x[nq:]
    xp = laws.casadi_namespace()
    friction = dyn.friction
    tau_f = laws.friction_torque(v, ca.DM(friction.viscous), ca.DM(friction.coulomb),
                                 friction.coulomb_velocity, xp)
    tau = tau_f + ca.DM(np.eye(nv)[:, np.asarray(dyn.actuated)]) @ u
    kin = kinematics_sx(model, q, v)
    unique = sorted(set(drag.joints))
    wrench = {j: ca.SX.zeros(6, 1) for j in unique}
    cda = np.broadcast_to(np.asarray(drag.cda, dtype=float), (len(drag.joints),))
    forces, points = [], []
    for j, p, c in zip(drag.joints, drag.points, cda, strict=True):
        vel, point = kin.velocity[j - 1], ca.DM(p)
        vp = vel[:3] + ca.cross(vel[3:], point)
        rel = kin.world[j - 1].rotation.T @ ca.vertcat(w, 0) - vp
        f = laws.drag_force(float(c), rel, drag.rho, xp)
        wrench[j] = wrench[j] + ca.vertcat(f, ca.cross(point, f))
        forces.append(f)
        points.append(vp)
    f_all, vp_all = ca.vertcat(*forces), ca.vertcat(*points)
    outs = [tau, *wrench.values(), ca.jacobian(vp_all, v), ca.jacobian(f_all, x),
            ca.diag(ca.jacobian(tau_f, v))]
    return ca.Function(f"drag_friction_{crane.name}", [x, u, w], [ca.densify(o) for o in outs])


def _compose(second: tuple[np.ndarray, np.ndarray],
             first: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """``(A₂ A₁, A₂ B₁ + B₂)``: the affine map ``z ↦ A z + B u`` (u held) of ``first`` then
    ``second``, stacked."""
    return second[0] @ first[0], second[0] @ first[1] + second[1]


def _linear_rk4(jx: np.ndarray, ju: np.ndarray, h: float,
                substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` (n, nx, nx), (n, nx, nu) of ``substeps`` RK4 steps ``h`` [s] of the linear
    ODE ``ż = J̃ z``, ``J̃ = [[0, I, 0], [∂v̇/∂q, ∂v̇/∂v, ∂v̇/∂u]]`` from the stacked
    ``jx = [∂v̇/∂q ∂v̇/∂v]`` (n, nq, nx) and ``ju = ∂v̇/∂u`` (n, nq, nu).

    One step is the polynomial ``P(hJ̃) = I + hJ̃ + (hJ̃)²/2 + (hJ̃)³/6 + (hJ̃)⁴/24 = [[A₁, B₁],
    [0, I]]``, evaluated by Horner's rule on its top rows ``Y`` (nx, nx + nu) only, ``Y ← I +
    (h/k) J̃ Y`` for ``k = 4, 3, 2, 1``: the product ``J̃ Y`` is ``[Y_v; jx Y + [0 ju]]``, one
    (nq, nx) × (nx, nx + nu) product (the first, on ``I + hJ̃/4``, half of one), three and a
    half products where the RK4 stages took four full ones; the substeps then compose by
    squaring (the binary powers of the step).
    """
    n, nq, nx = jx.shape
    eye = np.eye(nx, nx + ju.shape[2])
    y = np.empty((n, nx, nx + ju.shape[2]))
    c = h / 4
    y[:, :nq] = c * eye[nq:]  # I + (h/4) J̃: the v rows of the identity move up
    y[:, nq:, :nx] = c * jx
    y[:, nq:, nx:] = c * ju
    y += eye
    for k in (3, 2, 1):
        c = h / k
        prod = jx @ y if k < 3 else jx[:, :, nq:] @ y[:, nq:]
        if k == 3:  # jq times the q rows [I, (h/4) I, 0] of I + (h/4) J̃
            prod[:, :, :nq] += jx[:, :, :nq]
            prod[:, :, nq:nx] += (h / 4) * jx[:, :, :nq]
        prod[:, :, nx:] += ju
        y[:, :nq] = c * y[:, nq:]
        y[:, nq:] = c * prod
        y += eye
    step, total, m = (y[:, :, :nx], y[:, :, nx:]), None, substeps
    while m:
        if m & 1:
            total = step if total is None else _compose(step, total)
        m >>= 1
        if m:
            step = _compose(step, step)
    return total


def _jacobian_blocks(blocks: Sequence[int], jacobian: str) -> tuple[int, ...]:
    """``blocks`` of :class:`RK4Linearisation` checked: positive ints, ``"frozen"`` mode."""
    if jacobian != "frozen":
        raise SimulationError(f"RK4 linearisation: Jacobian blocks need jacobian='frozen', "
                              f"got {jacobian!r}")
    try:
        out = tuple(int(b) for b in blocks)
        ok = len(out) > 0 and all(b == v and b >= 1 for b, v in zip(out, blocks, strict=True))
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise SimulationError(f"RK4 linearisation: Jacobian blocks must be positive integers "
                              f"(intervals per Jacobian), got {blocks!r}")
    return out


def _block_midpoints(blocks: tuple[int, ...], x: np.ndarray, x_next: np.ndarray,
                     force: np.ndarray, w: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State, force and wind (rows) at the midpoint in time of each block of intervals: for an
    odd length the midpoint of its middle interval's step, ``½(x_j + x⁺_j)`` with that
    interval's force and wind; for an even one the end ``x⁺_j`` of the first half, the force
    and wind the mean of the two intervals that meet there. A block of one interval is the
    per-interval point."""
    first = np.cumsum((0, *blocks))[:-1]
    size = np.asarray(blocks)
    j = first + (size - 1) // 2
    even = (size % 2 == 0)[:, None]
    after = np.minimum(j + 1, len(x) - 1)  # inside the block where it is used (even: size >= 2)
    point = np.where(even, x_next[j], 0.5 * (x[j] + x_next[j]))
    return (point, np.where(even, 0.5 * (force[j] + force[after]), force[j]),
            np.where(even, 0.5 * (w[j] + w[after]), w[j]))


class RK4Linearisation:
    """The RK4 shooting map ``x⁺ = F(x, u, w)`` over one interval and its exact Jacobians.

    Parameters
    ----------
    dyn : CraneDynamics
    dt : float
        Interval [s].
    substeps : int
        Equal RK4 steps per interval.
    u_scale : array_like, optional
        Force per unit input [N]: ``F`` takes ``u / u_scale`` (e.g. inputs scaled by the force
        limits, as the NMPC uses them); default 1 (inputs in newtons).
    jacobian : {"stages", "frozen"}
        ``"stages"``: the exact Jacobian, the chain rule through every RK4 stage (four ABA
        derivatives per substep). ``"frozen"``: the Jacobian at the midpoint of the interval's
        nonlinear step held over the interval (one ABA derivative per interval; see the module
        docstring).
    step : casadi.Function or callable, optional
        ``step(x, u, w) -> x⁺`` with the scaled input ``u``: the state map of the ``"frozen"``
        mode (e.g. the compiled CasADi RK4 of the twin, the same model; a Function is mapped
        over the intervals of a :meth:`horizon` and called once, through zero-copy buffers);
        default the RK4 of ``dyn``'s acceleration.
    compiled : bool
        Drag and friction derivatives from the compiled function of
        :class:`DynamicsDerivatives` (``compiled=True`` there).
    blocks : sequence of int, optional
        ``"frozen"`` mode, :meth:`horizon` only: consecutive intervals (their counts, summing to
        the horizon's ``n``) that share one frozen Jacobian, taken at the block's midpoint in
        time (see the module docstring); e.g. the NMPC's move blocks, 11 Jacobians instead of
        40. ``None``: one per interval. The states ``x⁺`` stay those of every interval's
        nonlinear step.

    Examples
    --------
    >>> from crane_pin import load
    >>> crane = load("shipyard_gantry")
    >>> lin = RK4Linearisation(CraneDynamics(crane), dt=0.1, substeps=1)
    >>> x_next, A, B = lin(np.concatenate([crane.q0, np.zeros(4)]), np.zeros(2), np.zeros(2))
    """

    def __init__(self, dyn: CraneDynamics, dt: float, substeps: int = 1,
                 u_scale: np.ndarray | float = 1.0, jacobian: str = "stages",
                 step: ca.Function | Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
                 | None = None, compiled: bool = False,
                 blocks: Sequence[int] | None = None) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise SimulationError(f"RK4 linearisation: dt must be > 0 [s], got {dt!r}")
        if int(substeps) != substeps or substeps < 1:
            raise SimulationError(f"RK4 linearisation: substeps must be an integer >= 1, "
                                  f"got {substeps!r}")
        if jacobian not in JACOBIANS:
            raise SimulationError(f"RK4 linearisation: jacobian must be one of {JACOBIANS}, "
                                  f"got {jacobian!r}")
        self.jacobian, self.step = jacobian, step
        self.blocks = blocks
        self._maps: dict[int, BufferedFunction] = {}  # step mapped over n intervals, by n
        self.deriv = DynamicsDerivatives(dyn, compiled=compiled)
        self.dt, self.substeps = float(dt), int(substeps)
        self.nq, self.nu = dyn.nq, dyn.nu
        self.u_scale = np.broadcast_to(np.asarray(u_scale, dtype=float), (dyn.nu,)).copy()
        self.evaluations = 0

    @property
    def blocks(self) -> tuple[int, ...] | None:
        """Intervals per shared Jacobian of :meth:`horizon` (``None``: one per interval); set
        it to the NMPC's move blocks once they are known (checked: positive integers, the
        ``"frozen"`` mode; all ones is ``None``)."""
        return self._blocks

    @blocks.setter
    def blocks(self, blocks: Sequence[int] | None) -> None:
        out = None if blocks is None else _jacobian_blocks(blocks, self.jacobian)
        self._blocks = None if out is None or max(out) == 1 else out

    def _stage(self, y: np.ndarray, force: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``[f(y) | K]`` of one RK4 stage at the columns ``y = [y | Σ]``, with
        ``K = ∂f/∂x(y) Σ + [0 ∂f/∂u]``."""
        nq, d = self.nq, self.deriv
        d.evaluate(y[:nq, 0], y[nq:, 0], force, w)
        self.evaluations += 1
        k = np.empty_like(y)
        k[:nq] = y[nq:]
        k[nq:, 0] = d.a
        k[nq:, 1:] = d.jx @ y[:, 1:]
        k[nq:, 1 + 2 * nq:] += d.minv[:, d._actuated] * self.u_scale
        return k

    def __call__(self, x: np.ndarray, u: np.ndarray,
                 w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x⁺, A, B)``: the state after ``dt`` [s] from ``x`` with the (scaled) input ``u``
        and wind ``w`` [m/s] held, ``A = ∂x⁺/∂x`` (nx, nx) and ``B = ∂x⁺/∂u`` (nx, nu)."""
        x = np.asarray(x, dtype=float).ravel()
        nx = 2 * self.nq
        u = np.asarray(u, dtype=float).ravel()
        force = u * self.u_scale
        w = np.asarray(w, dtype=float).ravel()[:2]
        h = self.dt / self.substeps
        if self.jacobian == "frozen":
            return self._frozen(x, u, force, w, h)
        # x and Σ advance together through the one RK4 step, as columns [x | Σ]
        z = np.zeros((nx, 1 + nx + self.nu))
        z[:, 0], z[:, 1:1 + nx] = x, np.eye(nx)
        for _ in range(self.substeps):
            z = laws.rk4_step(lambda c, y: self._stage(y, force, w), z, h)
        return z[:, 0], z[:, 1:1 + nx], z[:, 1 + nx:]

    def _frozen(self, x: np.ndarray, u: np.ndarray, force: np.ndarray, w: np.ndarray,
                h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x⁺, A, B)`` with the Jacobian at the step's midpoint held over the interval."""
        x_next, A, B = self._horizon(x[None], u[None], w[None], None)
        return x_next[0], A[0], B[0]

    def horizon(self, x: np.ndarray, u: np.ndarray,
                p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x⁺, A, B)`` of ``n`` consecutive intervals at once (a shooting horizon): the rows
        of ``x`` (n, nx), ``u`` (n, nu) (scaled) and ``p`` (n, ≥ 2) (the wind [m/s] first)
        give ``x⁺`` (n, nx), ``A`` (n, nx, nx) and ``B`` (n, nx, nu). Without :attr:`blocks`
        the same numbers as ``n`` calls; the ``"frozen"`` mode does the matrix algebra of all
        the intervals as stacked numpy operations, and with :attr:`blocks` one Jacobian per
        block."""
        x, u = np.atleast_2d(np.asarray(x, dtype=float)), np.atleast_2d(np.asarray(u, float))
        w = np.atleast_2d(np.asarray(p, dtype=float))[:, :2]
        if self.jacobian != "frozen":
            rows = [self(xk, uk, wk) for xk, uk, wk in zip(x, u, w, strict=True)]
            return tuple(np.array(part) for part in zip(*rows, strict=True))
        if self.blocks is not None and sum(self.blocks) != len(x):
            raise SimulationError(f"RK4 linearisation: the Jacobian blocks {self.blocks} cover "
                                  f"{sum(self.blocks)} intervals, the horizon has {len(x)}")
        return self._horizon(x, u, w, self.blocks)

    def _horizon(self, x: np.ndarray, u: np.ndarray, w: np.ndarray,
                 blocks: tuple[int, ...] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`horizon` of the ``"frozen"`` mode with these Jacobian ``blocks``."""
        nq, n = self.nq, len(x)
        nx = 2 * nq
        force = u * self.u_scale
        h = self.dt / self.substeps
        if isinstance(self.step, ca.Function):
            # all the intervals in one call of the mapped map: x, u, w as columns, and the
            # rows of a C-order (n, k) array are the columns of CasADi's column-major (k, n)
            if n not in self._maps:
                self._maps[n] = BufferedFunction(self.step.map(n))
            mapped = self._maps[n]
            for arg, rows in zip(mapped.args, (x, u, w), strict=True):
                arg[:] = rows.ravel()
            mapped()
            x_next = mapped.res[0].reshape(n, nx).copy()
        else:
            x_next = np.empty((n, nx))
            for k in range(n):
                x_next[k] = self._next_state(x[k], u[k], force[k], w[k], h)
        # the Jacobian at the midpoint of the nonlinear step: the mean of the Jacobians along
        # the interval to second order (at the start it is right to first order only)
        if blocks is None:
            points = 0.5 * (x + x_next), force, w
        else:
            points = _block_midpoints(blocks, x, x_next, force, w)
        _, jx, minv = self.deriv.evaluate_many(*points)
        self.evaluations += len(jx)
        A, B = _linear_rk4(jx, minv[:, :, self.deriv._actuated] * self.u_scale, h,
                           self.substeps)
        if blocks is not None:  # each block's map for each of its intervals
            held = np.repeat(np.arange(len(blocks)), blocks)
            A, B = A[held], B[held]
        return x_next, A, B

    def _next_state(self, x: np.ndarray, u: np.ndarray, force: np.ndarray, w: np.ndarray,
                    h: float) -> np.ndarray:
        """``x⁺`` of the ``"frozen"`` mode without a CasADi :attr:`step`: the callable, else
        the RK4 of ``dyn``'s acceleration."""
        if self.step is not None:
            return np.asarray(self.step(x, u, w), dtype=float).ravel()
        dyn = self.deriv.dyn
        for _ in range(self.substeps):
            x = laws.rk4_step(lambda c, y: dyn.rhs(0.0, y, force, w), x, h)
        return x

    def __repr__(self) -> str:
        return (f"RK4Linearisation({self.deriv.dyn.crane.name!r}, dt={self.dt}, "
                f"substeps={self.substeps}, jacobian={self.jacobian!r})")
