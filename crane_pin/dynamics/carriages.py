"""What holds the travel carriages (gantry, trolley) when no controller moves them, and their
rail-end buffers.

Modes, per actuated travel axis:

``free``
    Nothing but the motor force ``u`` and the URDF friction (today's behaviour, the default:
    the physics checks keep their meaning).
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

In every mode other than free each axis also has **rail-end buffers** at its URDF travel limits:
a compression-only spring–damper ``F_s = −k_s (x − x_lim) − c_s ẋ`` past the limit (pushing
back only), with ``k_s = m ω_s²`` at :data:`BUFFER_BANDWIDTH` and damping ratio
:data:`BUFFER_DAMPING` (a hydraulic buffer absorbs the run-in energy). A carriage that reaches
1.9 m/s stops within about ``v/ω_s`` ≈ 0.2 m of the rail end. :func:`carriage_events` tells a run
that reached a buffer, exceeded a speed limit or slipped a brake.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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


class Carriages:
    """Brakes, drives and buffers of a crane's travel axes (module docstring).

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

    @property
    def modes(self) -> dict[str, str]:
        """``{role: mode}``."""
        return {a.role: a.mode for a in self.axes}

    @property
    def active(self) -> bool:
        """Whether anything but free carriages is modelled (else the dynamics are unchanged)."""
        return any(a.mode != "free" for a in self.axes)

    def engage(self, q: np.ndarray) -> None:
        """Brakes and drives hold the axes where they are in ``q`` (the run's start)."""
        self.hold = {a.role: float(q[a.index]) for a in self.axes}

    def forces(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Brake or drive force plus buffer force on each axis, ``(n_axes,)`` [N]."""
        out = np.zeros(len(self.axes))
        for k, a in enumerate(self.axes):
            if a.mode == "free":
                continue
            x, xd = q[a.index], v[a.index]
            if a.mode == "braked":
                w = BRAKE_BANDWIDTH
                f = -a.mass * w * w * (x - self.hold[a.role]) - 2 * a.mass * w * xd
                f = float(np.clip(f, -a.force_limit, a.force_limit))
            else:
                w = DRIVE_BANDWIDTH
                f = a.mass * w * w * (self.hold[a.role] - x) - 2 * a.mass * w * xd
                f = float(np.clip(f, -a.force_limit, a.force_limit))
                if abs(xd) >= a.speed_limit and f * xd > 0:  # at its speed limit: no more push
                    f = 0.0
            out[k] = f + self._buffer(a, x, xd)
        return out

    @staticmethod
    def _buffer(a: Axis, x: float, xd: float) -> float:
        k = a.mass * BUFFER_BANDWIDTH ** 2
        c = 2 * BUFFER_DAMPING * a.mass * BUFFER_BANDWIDTH
        if x > a.upper:
            return min(0.0, -k * (x - a.upper) - c * xd)
        if x < a.lower:
            return max(0.0, -k * (x - a.lower) - c * xd)
        return 0.0

    def torque(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The forces as a generalised force over all joints [N]."""
        tau = np.zeros(self.crane.nv)
        if self.active:
            for a, f in zip(self.axes, self.forces(q, v)):
                tau[a.index] += f
        return tau

    def __repr__(self) -> str:
        return f"Carriages({self.modes}, hold={self.hold})"


def carriage_events(crane: Crane, t: np.ndarray, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                    carriages: Carriages | None = None) -> list[str]:
    """What a run did at the rail ends and the speed limits, one sentence each.

    A travel axis past its URDF travel limit (on its buffer when they are modelled, else
    through the rail end), faster than its URDF speed limit, or a brake at its holding force.
    """
    out = []
    model = crane.model
    buffers = carriages is not None and carriages.active
    for role in (r for r in TRAVEL_ROLES if r in crane.actuators):
        i = crane.v_index(crane.roles.joints[role])
        lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
        past = np.flatnonzero((q[:, i] > hi) | (q[:, i] < lo))
        if len(past):
            k = int(past[0])
            depth = float(np.max(np.maximum(q[:, i] - hi, lo - q[:, i])))
            what = ("on its rail-end buffer" if buffers else
                    "past its rail end (free carriages have no buffers: --carriages braked|"
                    "driven models them)")
            out.append(f"{role} reached its travel limit [{lo:g}, {hi:g}] m at t = {t[k]:.2f} s"
                       f" at {abs(v[k, i]):.2f} m/s and went {depth:.3g} m {what}")
        fast = np.flatnonzero(np.abs(v[:, i]) > model.velocityLimit[i] * (1 + 1e-6))
        if len(fast):
            k = int(fast[0])
            out.append(f"{role} exceeded its speed limit {model.velocityLimit[i]:g} m/s from "
                       f"t = {t[k]:.2f} s (peak {np.max(np.abs(v[:, i])):.2f} m/s)")
    if carriages is not None:
        forces = np.array([carriages.forces(qq, vv) for qq, vv in zip(q, v)])
        for k, a in enumerate(carriages.axes):
            if a.mode == "braked" and np.any(np.abs(forces[:, k]) >= a.force_limit * (1 - 1e-9)):
                first = int(np.flatnonzero(np.abs(forces[:, k]) >= a.force_limit * (1 - 1e-9))[0])
                out.append(f"{a.role} brake reached its holding force {a.force_limit:g} N at "
                           f"t = {t[first]:.2f} s and slips")
    return out
