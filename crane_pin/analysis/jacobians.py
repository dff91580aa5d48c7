"""Analytical Jacobians of the crane dynamics ``v̇ = f(q, v, u, w)`` with Pinocchio.

``pin.computeABADerivatives(q, v, τ, f_ext)`` gives ``∂v̇/∂q`` and ``∂v̇/∂v`` with the external
forces held constant *in the joints' local frames*, and ``M⁻¹ = ∂v̇/∂τ``. The rest is the chain
rule through the two state-dependent force terms:

Friction, ``τ_f = −d v − c tanh(v/v_s)``:

    ∂τ_f/∂v = −diag(d + (c/v_s) sech²(v/v_s))                 (Coulomb slope optional)

Drag on body ``b`` (joint ``j``, point ``p`` in the joint frame, rotation ``R``):

    r   = Rᵀ (w_x, w_y, 0) − v_p            relative air velocity in joint axes [m/s]
    f   = ½ ρ C_D A |r| r,                  ∂f/∂r = ½ ρ C_D A (|r| I + r rᵀ/|r|)
                                            (:func:`crane_pin.laws.drag_force_jacobian`)
    ∂r/∂q = [Rᵀw]_× J_ω − ∂v_p/∂q,  ∂r/∂v = −J_p,  ∂r/∂w = Rᵀ[:, :2]
    wrench = (f, p × f)  on joint j,   ∂v̇/∂wrench = M⁻¹ J_jᵀ

with ``J_ω``, ``J_p`` the LOCAL angular joint Jacobian and linear frame Jacobian of the drag point,
and ``∂v_p/∂q`` from ``pin.getFrameVelocityDerivatives`` (LOCAL). ``[a]_×`` is the cross-product
matrix: a world-fixed vector seen in a frame rotating by ``δθ`` changes by ``a × δθ``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from crane_pin import laws
from crane_pin.dynamics.constrained import ConstrainedCraneDynamics
from crane_pin.dynamics.forward import CraneDynamics


def skew(a: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[a]_×`` with ``[a]_× b = a × b``."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


@dataclass(frozen=True)
class DynamicsJacobians:
    """Partial derivatives of ``v̇`` at one point.

    Attributes
    ----------
    dq, dv : numpy.ndarray
        ``∂v̇/∂q``, ``∂v̇/∂v`` (nv, nv).
    du : numpy.ndarray
        ``∂v̇/∂u = M⁻¹ S`` (nv, nu) [1/kg].
    dw : numpy.ndarray
        ``∂v̇/∂w`` (nv, 2) for a uniform wind ``(w_x, w_y)`` [1/s].
    minv : numpy.ndarray
        ``M⁻¹`` (nv, nv).
    """

    dq: np.ndarray
    dv: np.ndarray
    du: np.ndarray
    dw: np.ndarray
    minv: np.ndarray


def dynamics_jacobians(dyn: CraneDynamics, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                       wind: np.ndarray, coulomb_slope: bool = False) -> DynamicsJacobians:
    """Jacobians of :meth:`CraneDynamics.acceleration` at ``(q, v, u, wind)``.

    Parameters
    ----------
    dyn : CraneDynamics
    q, v : numpy.ndarray
        Configuration and velocity.
    u : numpy.ndarray
        Motor forces [N].
    wind : numpy.ndarray
        Uniform horizontal wind ``(w_x, w_y)`` [m/s].
    coulomb_slope : bool
        Include the slope ``c/v_s · sech²(v/v_s)`` of the smoothed Coulomb friction. It is the
        exact derivative of the model, but at ``v = 0`` it is a huge artificial damping
        (``c/v_s``, e.g. 5·10⁵ N·s/m for the shipyard gantry) valid only for ``|v| ≪ v_s``;
        without it the actuated axes see only their viscous friction, as during travel
        (``|v| ≫ v_s``, where ``tanh`` is flat).
    """
    model = dyn.model
    nv = model.nv
    data = model.createData()
    kin = model.createData()
    q, v, wind = (np.asarray(a, dtype=float) for a in (q, v, wind))
    tau = dyn.joint_torques(v, np.asarray(u, dtype=float))
    drag = dyn.drag

    fext = None
    if len(drag):
        pin.forwardKinematics(model, kin, q, v)
        fext, _ = drag.external_forces(kin, np.broadcast_to(wind, (len(drag), 2)))
    if fext is None:
        pin.computeABADerivatives(model, data, q, v, tau)
    else:
        pin.computeABADerivatives(model, data, q, v, tau, fext)
    dq, dv = data.ddq_dq.copy(), data.ddq_dv.copy()
    minv = np.triu(data.Minv) + np.triu(data.Minv, 1).T  # symmetric whichever triangle is set

    dv += minv * dyn.friction.slope(v, coulomb=coulomb_slope)[None, :]

    dwrench_dq = np.zeros((nv, nv))  # generalised drag force τ_d = Σ J_jᵀ wrench_j
    dwrench_dv = np.zeros((nv, nv))
    dwrench_dw = np.zeros((nv, 2))
    if len(drag):
        pin.computeForwardKinematicsDerivatives(model, kin, q, v, np.zeros(nv))
        pin.computeJointJacobians(model, kin, q)
        local = pin.ReferenceFrame.LOCAL
        for body in drag.bodies:
            rot = kin.oMi[body.joint].rotation
            jac = pin.getJointJacobian(model, kin, body.joint, local)
            dvp_dq, dvp_dv = pin.getFrameVelocityDerivatives(model, kin, body.frame, local)
            wind_local = rot.T @ np.array([wind[0], wind[1], 0.0])
            vp = pin.getFrameVelocity(model, kin, body.frame, local).linear
            df_drel = laws.drag_force_jacobian(body.cda, wind_local - vp, drag.rho)
            to_wrench = jac.T @ np.vstack([np.eye(3), skew(body.point)]) @ df_drel
            dwrench_dq += to_wrench @ (skew(wind_local) @ jac[3:] - dvp_dq[:3])
            dwrench_dv += to_wrench @ (-dvp_dv[:3])
            dwrench_dw += to_wrench @ rot.T[:, :2]
    return DynamicsJacobians(dq=dq + minv @ dwrench_dq, dv=dv + minv @ dwrench_dv,
                             du=minv[:, dyn.actuated].copy(), dw=minv @ dwrench_dw, minv=minv)


def constrained_jacobians(dyn: ConstrainedCraneDynamics, q: np.ndarray, v: np.ndarray,
                          u: np.ndarray, wind: np.ndarray,
                          coulomb_slope: bool = False) -> DynamicsJacobians:
    """Jacobians of the closed-loop (multi-rope) dynamics, by central differences.

    Pinocchio 4.1's ``computeConstraintDynamicsDerivatives`` has no external forces, so the
    wind enters only through differences here: ``∂v̇/∂q``, ``∂v̇/∂v``, ``∂v̇/∂w`` with steps
    ``h = 1e-6 (1 + |x|)`` (truncation ~h², round-off ~ε/h, so ~1e-10 relative), and the
    constrained inverse inertia ``G = ∂v̇/∂τ`` column by column (``v̇`` is affine in ``τ``, so a
    unit step is exact to round-off). ``G`` stands where ``M⁻¹`` stands for a tree: it maps a
    generalised force to the accelerations the loops allow. The Coulomb slope is left out unless
    ``coulomb_slope`` (as in :func:`dynamics_jacobians`).
    """
    q, v, u, wind = (np.asarray(a, dtype=float) for a in (q, v, u, wind))
    nv = dyn.nv

    def acc(qq: np.ndarray, vv: np.ndarray, ww: np.ndarray) -> np.ndarray:
        return dyn.acceleration(qq, vv, u, ww)

    def central(f, x: np.ndarray) -> np.ndarray:
        cols = []
        for i in range(len(x)):
            h = 1e-6 * (1.0 + abs(x[i]))
            e = np.zeros(len(x))
            e[i] = h
            cols.append((f(x + e) - f(x - e)) / (2 * h))
        return np.column_stack(cols)

    dq = central(lambda qq: acc(qq, v, wind), q)
    dv = central(lambda vv: acc(q, vv, wind), v)
    dw = central(lambda ww: acc(q, v, ww), wind)
    tau = dyn.joint_torques(v, u) + dyn.external_torque(q, v, wind, 0.0)

    def solve(t: np.ndarray) -> np.ndarray:
        return pin.constraintDynamics(dyn.model, dyn.data, q, v, t, dyn.constraints,
                                      dyn.constraint_data, dyn.settings).copy()

    base = solve(tau)
    scale = max(1.0, float(np.max(np.abs(tau))))
    minv = np.column_stack([(solve(tau + scale * np.eye(nv)[i]) - base) / scale
                            for i in range(nv)])
    if not coulomb_slope:  # differences saw the slope: take it out again
        friction = dyn.friction
        coulomb_part = laws.friction_slope(v, 0.0, friction.coulomb, friction.coulomb_velocity)
        dv -= minv * coulomb_part[None, :]
    return DynamicsJacobians(dq=dq, dv=dv, du=minv[:, dyn.actuated].copy(), dw=dw, minv=minv)
