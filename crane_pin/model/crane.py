"""The :class:`Crane`: a Pinocchio model plus what makes it a crane.

A crane holds the ``pin.Model`` built from its URDF (the one source of physics), its visual and
collision geometry, the resolved :class:`~crane_pin.model.roles.Roles`, and the wind-drag bodies
read from the URDF's ``crane_pin:aerodynamics`` elements. Everything else — numeric dynamics, the
CasADi twin, linearisations — is derived from this object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from crane_pin import laws
from crane_pin.model.closures import LoopClosure
from crane_pin.model.roles import Roles


@dataclass(frozen=True)
class DragBody:
    """A body the wind pushes on: ``F = ½ ρ C_D A |w − v_p| (w − v_p)`` at point ``p``.

    Attributes
    ----------
    name : str
        Link name.
    joint : int
        Pinocchio joint id the link is attached to.
    point : numpy.ndarray
        Point where drag acts (the link's centre of mass), in the joint frame [m].
    cda : float
        Drag coefficient times projected area ``C_D·A`` [m²].
    frame : int
        Id of the operational frame ``drag:<name>`` that :func:`crane_pin.load` adds at
        ``point`` (axes of the joint), so Pinocchio can give the point's velocity directly.
    """

    name: str
    joint: int
    point: np.ndarray
    cda: float
    frame: int


@dataclass(frozen=True)
class PendulumMoments:
    """Moments of the suspended bodies about the suspension point, hanging at ``crane.q0``.

    ``d`` is the depth of a point below the suspension point. The bodies taken as one rigid
    pendulum have the small-sway frequency ``ω² = g S / I`` and the drag-equilibrium gain
    ``k = ρ/2 · D / (g S)`` (:func:`crane_pin.simulation.metrics.drag_equilibrium_gain`).

    Attributes
    ----------
    mass : float
        ``m = Σ m_i`` [kg].
    first : float
        First mass moment ``S = Σ m_i d_i`` [kg·m] (``d_i`` of the centres of mass).
    inertia : float
        Moment of inertia ``I = Σ (m_i d_i² + I_i)`` [kg·m²] about the horizontal axis through
        the suspension point normal to the x–z sway plane (``I_i`` the body's own, about its
        centre of mass; the shipped rods and hooks are symmetric, so the y–z plane is the same).
    drag : float
        Drag-area moment ``D = Σ_b (C_D A)_b d_b`` [m³] over the drag bodies.
    height : float
        World height of the suspension point [m].
    """

    mass: float
    first: float
    inertia: float
    drag: float
    height: float

    @property
    def length(self) -> float:
        """Equivalent point-pendulum length ``l_eq = I / S`` [m] (same period)."""
        return self.inertia / self.first


def point_velocity(data: pin.Data, joint: int, point: np.ndarray) -> np.ndarray:
    """World velocity [m/s] of ``point`` [m] (in ``joint``'s frame) after
    ``pin.forwardKinematics(model, data, q, v)``: the joint's LOCAL twist moved to the point, in
    world axes, ``R (v + ω × p)``. The cross product written out: ``np.cross`` on one 3-vector
    costs ~85 µs (numpy 2), Pinocchio's ``SE3.actInv`` of the twist ~20 µs, and controllers
    call this at every step."""
    twist = data.v[joint]
    (wx, wy, wz), (px, py, pz) = twist.angular.tolist(), np.asarray(point, float).tolist()
    arm = np.array([wy * pz - wz * py, wz * px - wx * pz, wx * py - wy * px])
    return data.oMi[joint].rotation @ (twist.linear + arm)


class Crane:
    """A crane loaded into Pinocchio (see :func:`crane_pin.load`).

    Attributes
    ----------
    name : str
        URDF robot name.
    source : str
        Where the URDF came from (a path, or ``shipped:NAME``).
    urdf : str
        The URDF text.
    model : pinocchio.Model
        Rigid-body model; ``model.damping`` and ``model.friction`` hold the viscous [N·s/m or
        N·m·s/rad] and Coulomb [N or N·m] joint friction from the URDF ``<dynamics>`` tags.
    visual_model, collision_model : pinocchio.GeometryModel
    roles : Roles
    drag_bodies : tuple of DragBody
    hook_point : numpy.ndarray
        The hook link's centre of mass in its joint's frame [m] (the *hook position*).
    q0 : numpy.ndarray
        Default configuration: travel axes at 0 (clipped into their limits), rope hanging
        straight, hoist at the URDF's recorded initial length.
    closures : tuple of LoopClosure
        Loop closures of a multi-rope block (:mod:`crane_pin.model.closures`); empty for a tree.
    suspension_anchor : tuple or None
        ``(joint id, point in its frame)`` of the point the block hangs below, when it is not the
        top rope joint's origin (multi-rope blocks: the trolley centre).
    """

    def __init__(self, name: str, source: str, urdf: str, model: pin.Model,
                 visual_model: pin.GeometryModel, collision_model: pin.GeometryModel,
                 roles: Roles, drag_bodies: tuple[DragBody, ...], hook_point: np.ndarray,
                 q0: np.ndarray, closures: tuple[LoopClosure, ...] = (),
                 suspension_anchor: tuple[int, np.ndarray] | None = None) -> None:
        self.name = name
        self.source = source
        self.urdf = urdf
        self.model = model
        self.visual_model = visual_model
        self.collision_model = collision_model
        self.roles = roles
        self.drag_bodies = drag_bodies
        self.hook_point = np.asarray(hook_point, dtype=float)
        self.q0 = np.asarray(q0, dtype=float)
        self.closures = tuple(closures)
        self.suspension_anchor = suspension_anchor
        self._data = model.createData()

    # -- structure --------------------------------------------------------------------------------
    @property
    def label(self) -> str:
        """``crane 'NAME' (SOURCE)``, the crane as messages name it: its name and the URDF file
        (or ``shipped:NAME``) it came from."""
        return f"crane '{self.name}' ({self.source})"

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        """Names of the moving joints, in configuration order."""
        return list(self.model.names)[1:]

    @property
    def actuators(self) -> tuple[str, ...]:
        """Actuated roles in input order, e.g. ``("gantry", "trolley", "hoist")``."""
        return self.roles.actuators

    def v_index(self, joint: int | str) -> int:
        """Velocity index of a joint given by id or name."""
        jid = self.model.getJointId(joint) if isinstance(joint, str) else joint
        return self.model.joints[jid].idx_v

    def q_index(self, joint: int | str) -> int:
        """Configuration index of a joint given by id or name."""
        jid = self.model.getJointId(joint) if isinstance(joint, str) else joint
        return self.model.joints[jid].idx_q

    @property
    def actuator_v_indices(self) -> np.ndarray:
        """Velocity indices of the actuated joints, in :attr:`actuators` order."""
        return np.array([self.v_index(self.roles.joints[r]) for r in self.actuators], dtype=int)

    @property
    def force_limits(self) -> np.ndarray:
        """Motor force limits of the actuators [N] (URDF ``<limit effort>``)."""
        return self.model.effortLimit[self.actuator_v_indices].copy()

    @property
    def hook_joint(self) -> int:
        return self.model.frames[self.roles.hook_frame].parentJoint

    @property
    def suspension_joint(self) -> int:
        """The top rope joint: its origin is the rope's suspension point."""
        return self.roles.rope_joints[0]

    @property
    def total_mass(self) -> float:
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def mass_below(self, joint: int) -> float:
        """Mass of the subtree carried by ``joint`` [kg]."""
        subtree = set(self.model.subtrees[joint])
        return float(sum(self.model.inertias[j].mass for j in subtree))

    @property
    def suspended_mass(self) -> float:
        """Mass hanging from the suspension point (rope and hook) [kg]."""
        return self.mass_below(self.suspension_joint)

    @property
    def gravity(self) -> float:
        """Gravitational acceleration ``g = −model.gravity.linear[2]`` [m/s²]."""
        return -float(self.model.gravity.linear[2])

    def pendulum_moments(self) -> PendulumMoments:
        """Mass, first, inertia and drag moments of the bodies below the suspension joint about
        its origin, at :attr:`q0` (see :class:`PendulumMoments`). With a suspension anchor (a
        multi-rope block) about the anchor, over every body below the anchor's joint."""
        model, data = self.model, self._data
        pin.forwardKinematics(model, data, self.q0)
        if self.suspension_anchor is None:
            z_s = float(data.oMi[self.suspension_joint].translation[2])
            below = model.subtrees[self.suspension_joint]
        else:
            z_s = float(self._suspension_after_kinematics()[2])
            below = model.subtrees[self.suspension_anchor[0]][1:]
        mass = first = inertia = 0.0
        for j in below:
            body = model.inertias[j]
            place = data.oMi[j]
            d = z_s - place.act(body.lever)[2]
            # the body's own inertia about the world y axis (x–z sway plane)
            own = (place.rotation @ body.inertia @ place.rotation.T)[1, 1]
            mass += body.mass
            first += body.mass * d
            inertia += body.mass * d * d + own
        drag = sum(b.cda * (z_s - data.oMi[b.joint].act(np.asarray(b.point))[2])
                   for b in self.drag_bodies)
        return PendulumMoments(float(mass), float(first), float(inertia), float(drag), z_s)

    # -- kinematic quantities ---------------------------------------------------------------------
    def hook_position(self, q: np.ndarray) -> np.ndarray:
        """Hook centre of mass in the world frame [m]."""
        pin.forwardKinematics(self.model, self._data, np.asarray(q, dtype=float))
        return self._data.oMi[self.hook_joint].act(self.hook_point)

    def suspension_point(self, q: np.ndarray) -> np.ndarray:
        """World position of the rope's suspension point [m] (the suspension anchor if set)."""
        pin.forwardKinematics(self.model, self._data, np.asarray(q, dtype=float))
        return self._suspension_after_kinematics()

    def _suspension_after_kinematics(self) -> np.ndarray:
        if self.suspension_anchor is None:
            return self._data.oMi[self.suspension_joint].translation.copy()
        joint, point = self.suspension_anchor
        return self._data.oMi[joint].act(point)

    def hook_twist(self, q: np.ndarray) -> float:
        """Yaw of the hook link about the vertical, ``atan2(R₁₀, R₀₀)`` [rad]."""
        pin.forwardKinematics(self.model, self._data, np.asarray(q, dtype=float))
        r = self._data.oMi[self.hook_joint].rotation
        return float(np.arctan2(r[1, 0], r[0, 0]))

    def sway_angles(self, q: np.ndarray) -> np.ndarray:
        """Rope angles from vertical seen in the x–z and y–z planes [rad].

        ``sway_x = atan2(Δx, −Δz)``, ``sway_y = atan2(Δy, −Δz)`` with Δ the hook position minus
        the suspension point (:func:`crane_pin.laws.sway_angles`).
        """
        pin.forwardKinematics(self.model, self._data, np.asarray(q, dtype=float))
        d = (self._data.oMi[self.hook_joint].act(self.hook_point)
             - self._suspension_after_kinematics())
        return laws.sway_angles(d, laws.NUMPY)

    def chord_angles(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles of a single rigid rope along the chord suspension point → hook, and rates.

        With ``d`` the hook position minus the suspension point (:meth:`suspension_point`) and
        the single-link URDF convention ``d/|d| = (sin a cos c, sin c, −cos a cos c)``::

            a = atan2(d_x, −d_z),   ȧ = (d_x ḋ_z − d_z ḋ_x) / ρ²,   ρ = √(d_x² + d_z²)
            c = atan2(d_y, ρ),      ċ = (ρ ḋ_y − d_y ρ̇) / |d|²,    ρ̇ = (d_x ḋ_x + d_z ḋ_z) / ρ

        ``ḋ`` is the difference of the two points' world velocities from Pinocchio's joint
        velocities (:func:`crane_pin.laws.chord_angles`). ``a`` equals ``sway_angles(q)[0]``;
        ``tan c = tan(sway_y) cos a``.

        Returns
        -------
        angles : numpy.ndarray
            ``(a, c)`` [rad].
        rates : numpy.ndarray
            ``(ȧ, ċ)`` [rad/s].
        """
        pin.forwardKinematics(self.model, self._data, np.asarray(q, dtype=float),
                              np.asarray(v, dtype=float))
        joint, point = self.suspension_anchor or (self.suspension_joint, np.zeros(3))
        d = (self._data.oMi[self.hook_joint].act(self.hook_point)
             - self._data.oMi[joint].act(np.asarray(point, dtype=float)))
        dd = self._point_velocity(self.hook_joint, self.hook_point) - self._point_velocity(
            joint, point)
        return laws.chord_angles(d, dd)

    def _point_velocity(self, joint: int, point: np.ndarray) -> np.ndarray:
        return point_velocity(self._data, joint, point)

    def rope_length(self, q: np.ndarray) -> float:
        """Straight-line distance from the suspension point to the hook [m]."""
        return float(np.linalg.norm(self.hook_position(q) - self.suspension_point(q)))

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Total mechanical energy: kinetic plus gravitational potential [J]."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        kinetic = pin.computeKineticEnergy(self.model, self._data, q, v)
        potential = pin.computePotentialEnergy(self.model, self._data, q)
        return float(kinetic + potential)

    def __repr__(self) -> str:
        return (f"Crane(name={self.name!r}, nq={self.nq}, actuators={list(self.actuators)}, "
                f"rope_joints={len(self.roles.rope_joints)}, drag_bodies={len(self.drag_bodies)},"
                f" closures={len(self.closures)}, source={self.source!r})")
