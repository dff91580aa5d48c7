"""Featherstone's articulated-body algorithm (ABA) and forward kinematics in CasADi SX.

The symbolic twin of ``pin.aba(model, data, q, v, tau, fext)`` (LOCAL convention) for trees of
1-DoF prismatic and revolute joints (see :mod:`crane_pin.symbolic.joints`). Everything is in each
joint's local frame, like Pinocchio; ``model.armature`` is added to the joint-space inertia ``D``
exactly as ``pin.aba`` does, while ``model.damping``/``model.friction`` are ignored (as by pin.aba).

Three passes (Featherstone 2008, Table 7.1), for joint ``i`` with parent ``l``, ``iXl = liMi^-1``:

1. outward:  ``v_i = iXl v_l + S_i qd_i``,  ``c_i = v_i x (S_i qd_i)``,
   ``I^A_i = I_i``,  ``p^A_i = v_i x* (I_i v_i) - f^ext_i``
2. inward:   ``U_i = I^A_i S_i``,  ``D_i = S_i^T U_i + armature_i``,  ``u_i = tau_i - S_i^T p^A_i``;
   ``I^a = I^A_i - U_i U_i^T / D_i``,  ``p^a = p^A_i + I^a c_i + U_i u_i / D_i``,
   ``I^A_l += liMi . I^a``,  ``p^A_l += liMi . p^a``
3. outward:  ``a_0 = -g``,  ``a'_i = iXl a_l + c_i``,  ``qdd_i = (u_i - U_i^T a'_i) / D_i``,
   ``a_i = a'_i + S_i qdd_i``
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import pinocchio as pin

from crane_pin.symbolic.joints import Joint1Dof, joint_from_model
from crane_pin.symbolic.spatial import (
    Placement,
    motion_cross_force,
    motion_cross_motion,
    spatial_inertia,
    symmetric_from_upper,
)


@dataclass(frozen=True)
class KinematicsSX:
    """Forward kinematics of every joint ``i = 1..njoints-1`` (list index ``i - 1``).

    ``local`` holds ``liMi`` (joint frame in its parent joint frame), ``world`` holds ``oMi``,
    ``velocity`` the spatial velocity of joint frame i expressed in frame i ([m/s; rad/s]) and
    ``bias`` the velocity-product acceleration ``c_i = v_i x (S_i qd_i)``.
    """

    joints: list[Joint1Dof]
    local: list[Placement]
    world: list[Placement]
    velocity: list[ca.SX]
    bias: list[ca.SX]

    def point_velocity_world(self, joint: int, point: ca.SX) -> ca.SX:
        """World-frame linear velocity [m/s] of a point fixed at ``point`` [m] in joint frame
        ``joint`` (1-based): ``oR_i (v_i + w_i x r)``."""
        vel = self.velocity[joint - 1]
        return self.world[joint - 1].rotation @ (vel[:3] + ca.cross(vel[3:], point))

    def __repr__(self) -> str:
        return f"KinematicsSX({len(self.joints)} joints: {[j.name for j in self.joints]})"


def kinematics_sx(model: pin.Model, q: ca.SX, v: ca.SX) -> KinematicsSX:
    """Placements and velocities of every joint of ``model`` at configuration ``q`` and ``v``."""
    joints = [joint_from_model(model, i) for i in range(1, model.njoints)]
    local: list[Placement] = []
    world: list[Placement] = []
    velocity: list[ca.SX] = []
    bias: list[ca.SX] = []
    for i, joint in enumerate(joints, start=1):
        parent = model.parents[i]
        liMi = Placement.from_se3(model.jointPlacements[i]) * joint.placement(q)
        vJ = joint.motion_subspace() * v[joint.idx_v]
        if parent > 0:
            vi = liMi.act_inv_motion(velocity[parent - 1]) + vJ
            oMi = world[parent - 1] * liMi
        else:
            vi, oMi = vJ, liMi
        local.append(liMi)
        world.append(oMi)
        velocity.append(vi)
        bias.append(motion_cross_motion(vi, vJ))
    return KinematicsSX(joints=joints, local=local, world=world, velocity=velocity, bias=bias)


def aba_sx(model: pin.Model, q: ca.SX, v: ca.SX, tau: ca.SX, fext: ca.SX,
           kinematics: KinematicsSX | None = None) -> ca.SX:
    """Joint accelerations ``qdd`` [m/s^2 or rad/s^2] (nv,) as an SX expression.

    Parameters
    ----------
    model : pin.Model
        Kinematic tree of supported 1-DoF joints.
    q, v, tau : ca.SX
        Configuration (nq,), velocity (nv,), joint efforts (nv,) [N or N m].
    fext : ca.SX
        (6, njoints-1): column ``j`` is the spatial force on joint ``j+1``'s body, expressed in
        that joint's local frame, ``[f; n]`` like ``pin.Force``.
    kinematics : KinematicsSX, optional
        Output of :func:`kinematics_sx` for the same ``q``, ``v`` (avoids building it twice).
    """
    kin = kinematics if kinematics is not None else kinematics_sx(model, q, v)
    n = len(kin.joints)
    S = [j.motion_subspace() for j in kin.joints]
    inertias = [spatial_inertia(model.inertias[i].mass, model.inertias[i].lever,
                                model.inertias[i].inertia) for i in range(1, n + 1)]
    Ia = list(inertias)
    pA = [motion_cross_force(kin.velocity[k], inertias[k] @ kin.velocity[k]) - fext[:, k]
          for k in range(n)]
    armature = model.armature

    U: list[ca.SX] = [None] * n
    D: list[ca.SX] = [None] * n
    u: list[ca.SX] = [None] * n
    for k in reversed(range(n)):
        iv = kin.joints[k].idx_v
        U[k] = Ia[k] @ S[k]
        D[k] = S[k].T @ U[k] + float(armature[iv])
        u[k] = tau[iv] - S[k].T @ pA[k]
        parent = model.parents[k + 1]
        if parent > 0:
            U_Dinv = U[k] / D[k]
            Ia_a = symmetric_from_upper(Ia[k] - U_Dinv @ U[k].T)
            pa = pA[k] + Ia_a @ kin.bias[k] + U_Dinv * u[k]
            Ia[parent - 1] = Ia[parent - 1] + kin.local[k].act_inertia(Ia_a)
            pA[parent - 1] = pA[parent - 1] + kin.local[k].act_force(pa)

    a0 = ca.SX(ca.DM(-model.gravity.vector))
    acc: list[ca.SX] = [None] * n
    qdd = [None] * model.nv
    for k in range(n):
        parent = model.parents[k + 1]
        a_parent = a0 if parent == 0 else acc[parent - 1]
        a_prime = kin.local[k].act_inv_motion(a_parent) + kin.bias[k]
        qdd_k = (u[k] - U[k].T @ a_prime) / D[k]
        qdd[kin.joints[k].idx_v] = qdd_k
        acc[k] = a_prime + S[k] * qdd_k
    return ca.vertcat(*qdd)


def symbolic_aba(model: pin.Model) -> ca.Function:
    """CasADi Function ``aba(q[nq], v[nv], tau[nv], fext[6, njoints-1]) -> a[nv]``.

    Equals ``pin.aba(model, data, q, v, tau, fext_list)`` with
    ``fext_list = [pin.Force.Zero()] + [pin.Force(fext[:, j]) for j in ...]`` (LOCAL convention).

    Raises
    ------
    crane_pin.exceptions.SymbolicError
        If a joint of ``model`` is of an unsupported type.
    """
    q = ca.SX.sym("q", model.nq)
    v = ca.SX.sym("v", model.nv)
    tau = ca.SX.sym("tau", model.nv)
    fext = ca.SX.sym("fext", 6, model.njoints - 1)
    a = aba_sx(model, q, v, tau, fext)
    return ca.Function("aba", [q, v, tau, fext], [a], ["q", "v", "tau", "fext"], ["a"])


def symbolic_kinematics(model: pin.Model) -> ca.Function:
    """CasADi Function ``kinematics(q, v, points) -> (rotation, translation, position, velocity)``.

    ``points`` (3, njoints-1): column ``j`` is a point [m] in joint ``j+1``'s local frame. Outputs:
    ``rotation`` (3, 3*(njoints-1)), block ``j`` = ``oR_{j+1}``; ``translation`` (3, njoints-1) =
    ``op_{j+1}`` [m]; ``position`` (3, njoints-1) = world position of point ``j`` [m];
    ``velocity`` (3, njoints-1) = world-frame linear velocity of point ``j`` [m/s]
    (what the wind drag ``F = 1/2 rho C_D A |w - v_p| (w - v_p)`` needs).
    """
    q = ca.SX.sym("q", model.nq)
    v = ca.SX.sym("v", model.nv)
    points = ca.SX.sym("points", 3, model.njoints - 1)
    kin = kinematics_sx(model, q, v)
    n = len(kin.joints)
    rotation = ca.horzcat(*[M.rotation for M in kin.world])
    translation = ca.horzcat(*[M.translation for M in kin.world])
    position = ca.horzcat(*[kin.world[k].act_point(points[:, k]) for k in range(n)])
    velocity = ca.horzcat(*[kin.point_velocity_world(k + 1, points[:, k]) for k in range(n)])
    return ca.Function(
        "kinematics", [q, v, points], [rotation, translation, position, velocity],
        ["q", "v", "points"], ["rotation", "translation", "position", "velocity"],
    )
