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
``J̃ = ∂(f, 0)/∂(x, u)`` at the interval's start is held over the interval and ``Φ = P(hJ̃)^M``
with ``P(hJ̃) = I + hJ̃ + (hJ̃)²/2 + (hJ̃)³/6 + (hJ̃)⁴/24`` (the RK4 step of the linearised ODE,
``M`` substeps); ``x⁺`` is still the RK4 step of the nonlinear model. In a real-time iteration
this is an inexact Jacobian with exact gaps: a converged iterate still satisfies the model's
dynamics, the QP's sensitivities carry an error of order ``h ‖∂J/∂x‖ ‖Δx‖`` over the interval.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from crane_pin import laws
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.exceptions import SimulationError

#: Jacobian modes of :class:`RK4Linearisation`.
JACOBIANS = ("stages", "frozen")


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

    Holds its own ``pin.Data`` (creating one costs more than a derivative evaluation), so one
    instance must not be shared between threads.

    Parameters
    ----------
    dyn : CraneDynamics
        The dynamics (its ``coulomb_velocity`` and air density are the ones differentiated).
    """

    def __init__(self, dyn: CraneDynamics) -> None:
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
        drag = dyn.drag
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
        self._zeros = np.zeros(dyn.nv)
        # pin 4.1 fills both triangles of Minv; older releases only the upper one
        pin.computeABADerivatives(model, self.data, crane.q0, self._zeros, self._zeros)
        self._mirror = not np.array_equal(self.data.Minv, self.data.Minv.T)

    def __call__(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                 wind: np.ndarray) -> AccelerationDerivatives:
        """Derivatives at ``(q, v)`` for motor forces ``u`` [N] and a uniform horizontal wind
        ``wind = (w_x, w_y)`` [m/s] at every drag body."""
        dyn, model, data, kin = self.dyn, self.model, self.data, self.kin
        wind = np.asarray(wind, dtype=float)
        tau = dyn.joint_torques(v, np.asarray(u, dtype=float))
        n = len(self._frames)
        if n:
            # placements, velocities and their derivatives in one pass; the drag points'
            # velocities are their LOCAL frame Jacobians times v (the same numbers WindDrag
            # reads one by one)
            pin.computeForwardKinematicsDerivatives(model, kin, q, v, self._zeros)
            local = pin.ReferenceFrame.LOCAL
            pairs = [pin.getFrameVelocityDerivatives(model, kin, f, local) for f in self._frames]
            dvp_dq = np.array([p[0][:3] for p in pairs])     # (n, 3, nv), joint axes
            jac = np.array([p[1] for p in pairs])            # (n, 6, nv): [J_p; J_ω]
            jp = jac[:, :3]
            rots = np.array([kin.oMi[j].rotation for j in self._joints])
            w_local = wind[0] * rots[:, 0, :] + wind[1] * rots[:, 1, :]  # Rᵀ (w_x, w_y, 0)
            rel = w_local - jp @ v
            f_local = laws.drag_force(self._cda, rel, self._rho, laws.NUMPY)
            wrench = self._sum @ np.hstack([f_local, (self._lever @ f_local[:, :, None])[:, :, 0]])
            fext = self._fext
            for j, wr in zip(self._unique, wrench, strict=True):
                fext[j] = pin.Force(wr)
            pin.computeABADerivatives(model, data, q, v, tau, fext)
        else:
            pin.computeABADerivatives(model, data, q, v, tau)
        minv = data.Minv
        if self._mirror:
            minv = np.triu(minv) + np.triu(minv, 1).T
        dtau_dv = dyn.friction.slope(v)
        dq = data.ddq_dq.copy()
        dv = data.ddq_dv + minv * dtau_dv[None, :]
        if n:
            df = laws.drag_force_jacobian(self._cda, rel, self._rho)  # (n, 3, 3)
            to_gen = np.transpose(jp, (0, 2, 1)) @ df            # (n, nv, 3) = J_pᵀ ∂f/∂r
            wx = np.zeros((n, 3, 3))
            wx[:, 0, 1], wx[:, 0, 2], wx[:, 1, 2] = -w_local[:, 2], w_local[:, 1], -w_local[:, 0]
            wx[:, 1, 0], wx[:, 2, 0], wx[:, 2, 1] = w_local[:, 2], -w_local[:, 1], w_local[:, 0]
            dq += minv @ (to_gen @ (wx @ jac[:, 3:] - dvp_dq)).sum(axis=0)
            dv -= minv @ (to_gen @ jp).sum(axis=0)
        return AccelerationDerivatives(a=data.ddq.copy(), dq=dq, dv=dv,
                                       du=minv[:, dyn.actuated])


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
        derivatives per substep). ``"frozen"``: the Jacobian at the interval's start held over
        the interval (one ABA derivative per interval; see the module docstring).
    step : callable, optional
        ``step(x, u, w) -> x⁺`` with the scaled input ``u``: the state map of the ``"frozen"``
        mode (e.g. the compiled CasADi RK4 of the twin, the same model); default the RK4 of
        ``dyn``'s acceleration.

    Examples
    --------
    >>> from crane_pin import load
    >>> crane = load("shipyard_gantry")
    >>> lin = RK4Linearisation(CraneDynamics(crane), dt=0.1, substeps=1)
    >>> x_next, A, B = lin(np.concatenate([crane.q0, np.zeros(4)]), np.zeros(2), np.zeros(2))
    """

    def __init__(self, dyn: CraneDynamics, dt: float, substeps: int = 1,
                 u_scale: np.ndarray | float = 1.0, jacobian: str = "stages",
                 step: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None
                 ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise SimulationError(f"RK4 linearisation: dt must be > 0 [s], got {dt!r}")
        if int(substeps) != substeps or substeps < 1:
            raise SimulationError(f"RK4 linearisation: substeps must be an integer >= 1, "
                                  f"got {substeps!r}")
        if jacobian not in JACOBIANS:
            raise SimulationError(f"RK4 linearisation: jacobian must be one of {JACOBIANS}, "
                                  f"got {jacobian!r}")
        self.jacobian, self.step = jacobian, step
        self.deriv = DynamicsDerivatives(dyn)
        self.dt, self.substeps = float(dt), int(substeps)
        self.nq, self.nu = dyn.nq, dyn.nu
        self.u_scale = np.broadcast_to(np.asarray(u_scale, dtype=float), (dyn.nu,)).copy()
        self.evaluations = 0

    def _stage(self, y: np.ndarray, sig: np.ndarray, u: np.ndarray, w: np.ndarray):
        """``(f(y), K)`` of one RK4 stage with ``K = ∂f/∂x(y) Σ + [0 ∂f/∂u]``."""
        nq = self.nq
        d = self.deriv(y[:nq], y[nq:], u, w)
        self.evaluations += 1
        k = np.concatenate([y[nq:], d.a])
        K = np.empty_like(sig)
        K[:nq] = sig[nq:]
        K[nq:] = d.dq @ sig[:nq] + d.dv @ sig[nq:]
        K[nq:, 2 * nq:] += d.du * self.u_scale[None, :]
        return k, K

    def __call__(self, x: np.ndarray, u: np.ndarray,
                 w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x⁺, A, B)``: the state after ``dt`` [s] from ``x`` with the (scaled) input ``u``
        and wind ``w`` [m/s] held, ``A = ∂x⁺/∂x`` (nx, nx) and ``B = ∂x⁺/∂u`` (nx, nu)."""
        x = np.asarray(x, dtype=float).ravel()
        nx = 2 * self.nq
        force = np.asarray(u, dtype=float).ravel() * self.u_scale
        w = np.asarray(w, dtype=float).ravel()[:2]
        h = self.dt / self.substeps
        if self.jacobian == "frozen":
            return self._frozen(x, np.asarray(u, dtype=float).ravel(), force, w, h)
        # x and Σ advance together through the one RK4 step, as columns [x | Σ]
        z = np.zeros((nx, 1 + nx + self.nu))
        z[:, 0], z[:, 1:1 + nx] = x, np.eye(nx)

        def stage(c: float, y: np.ndarray) -> np.ndarray:
            k, K = self._stage(y[:, 0], y[:, 1:], force, w)
            return np.column_stack([k, K])

        for _ in range(self.substeps):
            z = laws.rk4_step(stage, z, h)
        return z[:, 0], z[:, 1:1 + nx], z[:, 1 + nx:]

    def _frozen(self, x: np.ndarray, u: np.ndarray, force: np.ndarray, w: np.ndarray,
                h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x⁺, A, B)`` with the Jacobian at ``x`` held over the interval."""
        nq, nu = self.nq, self.nu
        nx = 2 * nq
        d = self.deriv(x[:nq], x[nq:], force, w)
        self.evaluations += 1
        jac = np.zeros((nx + nu, nx + nu))  # ∂(ẋ, u̇)/∂(x, u), u held: its rows are zero
        jac[:nq, nq:nx] = np.eye(nq)
        jac[nq:nx, :nq], jac[nq:nx, nq:nx] = d.dq, d.dv
        jac[nq:nx, nx:] = d.du * self.u_scale[None, :]
        # the RK4 step of the linear ODE ż = J̃ z is the matrix polynomial P(hJ̃)
        phi = np.linalg.matrix_power(
            laws.rk4_step(lambda c, y: jac @ y, np.eye(nx + nu), h), self.substeps)
        if self.step is not None:
            x_next = np.asarray(self.step(x, u, w), dtype=float).ravel()
        else:
            dyn = self.deriv.dyn
            x_next = x
            for _ in range(self.substeps):
                x_next = laws.rk4_step(lambda c, y: dyn.rhs(0.0, y, force, w), x_next, h)
        return x_next, phi[:nx, :nx], phi[:nx, nx:]

    def __repr__(self) -> str:
        return (f"RK4Linearisation({self.deriv.dyn.crane.name!r}, dt={self.dt}, "
                f"substeps={self.substeps}, jacobian={self.jacobian!r})")
