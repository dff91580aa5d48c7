"""What holds the travel carriages (gantry, trolley) when no controller moves them, and their
rail-end buffers.

Modes, per actuated travel axis:

``free``
    Nothing but the motor force ``u`` and the URDF friction (today's behaviour, the default:
    the physics checks keep their meaning, since inside the travel limits the buffers below
    exert no force and the dynamics are exactly the URDF's).
``braked``
    The brakes hold the carriage where it was engaged: a stiff spring–damper to that position,
    ``F_b = sat(−k (x − x_b) − c ẋ, F_hold)``, with ``k = m ω_b²``, ``c = 2 m ω_b`` (critically
    damped at :data:`BRAKE_BANDWIDTH` on the mass ``m`` the axis carries) and the holding force
    ``F_hold`` the axis' force limit (URDF ``<limit effort>``: a brake is sized to hold what its
    drive can pull). A brake at its holding force slips; the run says so.
``driven``
    The drive holds position, as a crane's drive does when no move is commanded: a
    position loop ``F_d = sat(k (x_d − x) − c ẋ, F_max)`` at :data:`DRIVE_BANDWIDTH`, which
    pushes no further in the direction of travel once the axis runs at its speed limit (URDF
    ``<limit velocity>``). Its force adds to the motor force ``u`` of a controller.

In every mode, free included (a real rail has its end stops whatever holds the carriage), each
travel axis has **rail-end buffers** at its URDF travel limits (:func:`rail_buffers`): a
compression-only spring–damper ``F_s = −k_s δ − c_s min(δ/δ_e, 1) ẋ`` at the compression
``δ = x − x_lim > 0`` past the limit (pushing back only), with ``k_s = m ω_s²`` at
:data:`BUFFER_BANDWIDTH`, damping ratio :data:`BUFFER_DAMPING` (a hydraulic buffer absorbs the
run-in energy) and the damper engaging over ``δ_e`` = :data:`BUFFER_ENGAGE`, so that the force
has no jump at contact. A carriage that reaches
1.9 m/s stops within about ``v/ω_s`` ≈ 0.2 m of the rail end. The CasADi twin has the same
buffers (:func:`crane_pin.symbolic.twin.crane_acceleration_sx`), so the compiled engine and the
identification rollout see them too, and, given the carriages, the same brakes and drives
(:func:`crane_pin.laws.hold_force` through :meth:`Axis.hold_force`, the hold positions an input
of the twin). :func:`carriage_events` tells a run that reached a buffer,
exceeded a speed limit or slipped a brake.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from crane_pin import laws
from crane_pin.exceptions import SimulationError
from crane_pin.model.crane import Crane

CARRIAGE_MODES = ("free", "braked", "driven")
#: Travel axes the modes apply to (a hoist is neither braked nor held here).
TRAVEL_ROLES = ("gantry", "trolley")
#: Brake spring bandwidth ``ω_b`` [rad/s].
BRAKE_BANDWIDTH = 20.0
#: Position-hold bandwidth ``ω_d`` of a driven axis [rad/s].
DRIVE_BANDWIDTH = 1.0
#: Buffer bandwidth ``ω_s`` [rad/s] and damping ratio.
BUFFER_BANDWIDTH = 10.0
BUFFER_DAMPING = 0.5
#: Compression [m] over which a buffer's damper builds up its force: no force jump at contact,
#: which a fixed-step integrator crosses with an O(h) error (the RK4 replay of ``identify``:
#: 6 mm of trolley on the README's Kaimal run with an abrupt damper).
BUFFER_ENGAGE = 0.02


@dataclass(frozen=True)
class Buffer:
    """The rail-end buffers of one travel axis.

    Attributes
    ----------
    role : str
    q_index, v_index : int
        Configuration and velocity index of the axis' joint.
    lower, upper : float
        URDF travel limits [m], where the buffers start.
    stiffness : float
        ``k_s = m ω_s²`` [N/m] on the mass ``m`` the axis carries.
    damping : float
        ``c_s = 2 ζ m ω_s`` [N·s/m].
    """

    role: str
    q_index: int
    v_index: int
    lower: float
    upper: float
    stiffness: float
    damping: float

    def force(self, x: float, xd: float) -> float:
        """Buffer force [N] at position ``x`` [m] and speed ``xd`` [m/s]
        (:func:`crane_pin.laws.buffer_force` with this axis' limits and constants)."""
        if self.lower <= x <= self.upper:  # the law's zero, without numpy's per-call cost
            return 0.0
        return float(laws.buffer_force(x, xd, self.lower, self.upper, self.stiffness,
                                       self.damping, BUFFER_ENGAGE, laws.NUMPY))

    def forces(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """:meth:`force` of arrays of positions and speeds, elementwise [N]."""
        return laws.buffer_force(x, xd, self.lower, self.upper, self.stiffness, self.damping,
                                 BUFFER_ENGAGE, laws.NUMPY)

    def force_sx(self, x: Any, xd: Any) -> Any:
        """:meth:`force` as a CasADi expression of ``x``, ``xd`` (the twin's buffers)."""
        return laws.buffer_force(x, xd, self.lower, self.upper, self.stiffness, self.damping,
                                 BUFFER_ENGAGE, laws.casadi_namespace())


def rail_buffers(crane: Crane) -> tuple[Buffer, ...]:
    """The rail-end buffers of the crane's travel axes (:data:`TRAVEL_ROLES` it actuates), at
    their URDF travel limits; an axis without finite limits has none."""
    model, out = crane.model, []
    for role in (r for r in TRAVEL_ROLES if r in crane.actuators):
        joint = crane.roles.joints[role]
        qi, vi = crane.q_index(joint), crane.v_index(joint)
        lower, upper = float(model.lowerPositionLimit[qi]), float(model.upperPositionLimit[qi])
        if not (np.isfinite(lower) and np.isfinite(upper)) or max(abs(lower), abs(upper)) > 1e12:
            continue  # an unlimited joint (Pinocchio's ±max double): no rail end
        mass = crane.mass_below(joint)
        out.append(Buffer(role, qi, vi, lower, upper, mass * BUFFER_BANDWIDTH ** 2,
                          2 * BUFFER_DAMPING * mass * BUFFER_BANDWIDTH))
    return tuple(out)


@dataclass(frozen=True)
class Axis:
    """One travel axis: role, velocity index, carried mass [kg], limits and mode."""

    role: str
    index: int
    mass: float
    lower: float
    upper: float
    force_limit: float
    speed_limit: float
    mode: str

    def hold_force(self, x: Any, xd: Any, hold: Any, xp: laws.Namespace | None = None) -> Any:
        """Brake or drive force [N] at position ``x`` [m] and speed ``xd`` [m/s] holding
        ``hold`` [m] (:func:`crane_pin.laws.hold_force` with this axis' mode, mass and limits;
        0 for a free axis): numpy or CasADi (the twin's brakes and drives)."""
        if self.mode == "braked":
            return laws.hold_force(x, xd, hold, self.mass, BRAKE_BANDWIDTH, self.force_limit,
                                   None, xp)
        if self.mode == "driven":
            return laws.hold_force(x, xd, hold, self.mass, DRIVE_BANDWIDTH, self.force_limit,
                                   self.speed_limit, xp)
        return 0.0


class Carriages:
    """Brakes, drives and buffers of a crane's travel axes (module docstring); the buffers act
    on every travel axis in every mode.

    Parameters
    ----------
    crane : Crane
    mode : str or dict
        One of :data:`CARRIAGE_MODES` for every travel axis, or ``{role: mode}``.
    hold : dict, optional
        ``{role: position}`` [m] the brakes or drives hold; default the start of the run
        (:meth:`engage`).
    """

    def __init__(self, crane: Crane, mode: str | dict[str, str] = "free",
                 hold: dict[str, float] | None = None) -> None:
        modes = ({r: mode for r in TRAVEL_ROLES if r in crane.actuators}
                 if isinstance(mode, str) else dict(mode))
        axes = [r for r in TRAVEL_ROLES if r in crane.actuators]
        for role, m in modes.items():
            if m not in CARRIAGE_MODES:
                raise SimulationError(f"carriages: mode {m!r} for '{role}': choose one of "
                                      f"{', '.join(CARRIAGE_MODES)}")
            if role not in axes:
                raise SimulationError(f"carriages: '{role}' is not a travel axis of crane "
                                      f"'{crane.name}' (axes: {', '.join(axes)})")
        model = crane.model
        self.crane = crane
        self.axes = []
        for role, m in modes.items():
            joint = crane.roles.joints[role]
            i = crane.v_index(joint)
            self.axes.append(Axis(role, i, crane.mass_below(joint),
                                  float(model.lowerPositionLimit[i]),
                                  float(model.upperPositionLimit[i]),
                                  float(model.effortLimit[i]), float(model.velocityLimit[i]), m))
        self.actuator_column = {r: list(crane.actuators).index(r) for r in modes}
        self.hold = {a.role: float(crane.q0[a.index]) for a in self.axes}
        self.hold.update(hold or {})
        self.buffers = rail_buffers(crane)
        self._buffer_of = {b.role: b for b in self.buffers}

    @property
    def modes(self) -> dict[str, str]:
        """``{role: mode}``."""
        return {a.role: a.mode for a in self.axes}

    @property
    def active(self) -> bool:
        """Whether brakes or drives are modelled (the buffers act in every mode, and only past
        the travel limits)."""
        return any(a.mode != "free" for a in self.axes)

    @property
    def held(self) -> tuple[Axis, ...]:
        """The braked or driven axes, in :attr:`axes` order (the compiled twin takes their
        hold positions as inputs, :meth:`hold_positions`)."""
        return tuple(a for a in self.axes if a.mode != "free")

    def hold_positions(self) -> np.ndarray:
        """The positions [m] the :attr:`held` axes hold, in their order."""
        return np.array([self.hold[a.role] for a in self.held], dtype=float)

    def engage(self, q: np.ndarray) -> None:
        """Brakes and drives hold the axes where they are in ``q`` (the run's start)."""
        self.hold = {a.role: float(q[a.index]) for a in self.axes}

    def forces(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Brake or drive force plus buffer force on each axis, ``(n_axes,)`` [N]."""
        # :meth:`forces_along` on one state, in floats: this runs inside every evaluation of the
        # Pinocchio dynamics, where numpy's per-call cost on 1-element arrays would show
        out = np.zeros(len(self.axes))
        for k, a in enumerate(self.axes):
            x, xd = float(q[a.index]), float(v[a.index])
            buffer = self._buffer_of.get(a.role)
            f_buffer = buffer.force(x, xd) if buffer is not None else 0.0
            if a.mode == "free":
                out[k] = f_buffer
                continue
            out[k] = float(a.hold_force(x, xd, self.hold[a.role], laws.NUMPY)) + f_buffer
        return out

    def forces_along(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """:meth:`forces` of each row of ``q`` ``(n, nq)`` and ``v`` ``(n, nv)``, ``(n, n_axes)``
        [N], evaluated along the rows at once (a run's every state)."""
        out = np.zeros((len(q), len(self.axes)))
        for k, a in enumerate(self.axes):
            x, xd = q[:, a.index], v[:, a.index]
            buffer = self._buffer_of.get(a.role)
            if buffer is not None:
                out[:, k] = buffer.forces(x, xd)
            if a.mode != "free":
                out[:, k] = a.hold_force(x, xd, self.hold[a.role], laws.NUMPY) + out[:, k]
        return out

    def add_torque(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        """Add the brake, drive and buffer forces to the generalised force ``tau`` [N] in place
        (called at every evaluation of the dynamics: inside the travel of free carriages it
        only compares two positions with their limits)."""
        if self.active:
            for a, f in zip(self.axes, self.forces(q, v)):
                tau[a.index] += f
            for b in self.buffers:  # the axes without a mode of their own
                if b.role not in self.modes:
                    tau[b.v_index] += b.force(float(q[b.q_index]), float(v[b.v_index]))
            return
        for b in self.buffers:
            x = q[b.q_index]
            if not b.lower <= x <= b.upper:
                tau[b.v_index] += b.force(float(x), float(v[b.v_index]))

    def torque(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The forces as a generalised force over all joints [N]."""
        tau = np.zeros(self.crane.nv)
        self.add_torque(q, v, tau)
        return tau

    def __repr__(self) -> str:
        return f"Carriages({self.modes}, hold={self.hold})"


def carriage_events(crane: Crane, t: np.ndarray, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                    carriages: Carriages | None = None) -> list[str]:
    """What a run did at the rail ends and the speed limits, one sentence each.

    A travel axis past its URDF travel limit (on its rail-end buffer, which every mode has),
    faster than its URDF speed limit, or a brake at its holding force.
    """
    out = []
    model = crane.model
    for role in (r for r in TRAVEL_ROLES if r in crane.actuators):
        i = crane.v_index(crane.roles.joints[role])
        lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
        past = np.flatnonzero((q[:, i] > hi) | (q[:, i] < lo))
        if len(past):
            k = int(past[0])
            depth = float(np.max(np.maximum(q[:, i] - hi, lo - q[:, i])))
            out.append(f"{role} reached its travel limit [{lo:g}, {hi:g}] m at t = {t[k]:.2f} s"
                       f" at {abs(v[k, i]):.2f} m/s and went {depth:.3g} m on its rail-end "
                       "buffer")
        fast = np.flatnonzero(np.abs(v[:, i]) > model.velocityLimit[i] * (1 + 1e-6))
        if len(fast):
            k = int(fast[0])
            out.append(f"{role} exceeded its speed limit {model.velocityLimit[i]:g} m/s from "
                       f"t = {t[k]:.2f} s (peak {np.max(np.abs(v[:, i])):.2f} m/s)")
    if carriages is not None and any(a.mode == "braked" for a in carriages.axes):
        forces = carriages.forces_along(q, v)  # every row at once, only where a brake can slip
        for k, a in enumerate(carriages.axes):
            if a.mode == "braked" and np.any(np.abs(forces[:, k]) >= a.force_limit * (1 - 1e-9)):
                first = int(np.flatnonzero(np.abs(forces[:, k]) >= a.force_limit * (1 - 1e-9))[0])
                out.append(f"{a.role} brake reached its holding force {a.force_limit:g} N at "
                           f"t = {t[first]:.2f} s and slips")
    return out
