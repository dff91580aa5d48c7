r"""Model-hierarchy study: how many independent variables does a crane model need?

The same crane, start and inputs are fed to every model of the hierarchy that applies, and each
model's hook path is compared with the finest model's:

=====================  ==========================================================================
``pendulum``           1-DOF pendulum per sway plane (physics reference eq 5),
                       ``θ̈ = −(a cosθ + g sinθ)/l``, :func:`crane_pin.reference.pendulum_rhs`
``linear_pendulum``    its small-angle form (eq 7), :func:`crane_pin.reference.linear_pendulum_rhs`
``damped_hook``        the damped wind-loaded hook (eq 10 with the drag ``F_D`` of eq 11 in the
                       horizontal wind *relative* to the moving hook), with the crane's moments:
                       ``I θ̈ = −S (g sinθ + a cosθ) − k θ̇ + d_D cosθ F_D``
``aksjonov8``          the complete 8-state crane with a constant rope,
                       :func:`crane_pin.reference.rhs8`
``ma10``               the 10-state crane with the rope length a state (cranes with a hoist),
                       :func:`crane_pin.reference.rhs10`
``linear_statespace``  the Pinocchio model linearised at the drag equilibrium (eq 2),
                       :func:`crane_pin.analysis.linearize` with acceleration inputs
``multibody``          Pinocchio, the rope as one rigid rod with its mass and drag
``chain<N>``           Pinocchio, the rope as ``N`` rigid links (``N`` doubled until the hook path
                       stops changing by more than ``CONVERGED_M``)
``multirope``          Pinocchio constraint dynamics of a multi-rope crane (then the finest; the
                       reduced models take the equivalent length of its sway mode; still air)
=====================  ==========================================================================

Inputs. The carriages are *driven kinematically* (a :class:`Drive`: piecewise-constant
accelerations of gantry, trolley and hoist that switch on a grid of ``control_dt``): that is the
input eq 5 and eq 7 take, what a speed-controlled drive does, and it makes the inputs identical
for every model (the Pinocchio models run :class:`~crane_pin.analysis.DrivenDynamics` through
:func:`crane_pin.simulate`; the 8- and 10-state models get the net inputs ``N`` that realise
the same accelerations). The wind is the same field; the analytic models read it at the hook's
starting height.

Parameters of every reduced model come from the crane's ``pin.Model``
(:meth:`~crane_pin.model.Crane.pendulum_moments` at the start, :func:`derive`): the equivalent
length ``l = I/S`` (same small-sway period as the rigid rope and hook), the lumped mass
``m = S²/I`` (so ``m l² = I`` and ``m l = S``), the drag area and its centre, the pivot damping.
The multi-link ropes are built from a :class:`~crane_pin.description.CraneSpec` re-derived from
the same model (:func:`spec_from_crane`) → URDF → :func:`crane_pin.load`.

Errors: ``hook_error_*`` is the distance of the model's hook from the finest model's on a common
time grid [m], ``sway_error_rms_rad`` the RMS of the sway-angle difference (both planes).
``period_s`` is measured from each model's own run (upward zero crossings of the sway in the
plane that swings most, after the inputs end, about a fitted trend). ``cost_s_per_sim_s`` is the
wall time of the model's integration per simulated second.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from crane_pin import laws
from crane_pin.description import AxisSpec, CraneSpec, HoistSpec, HookSpec, RopeSpec, to_urdf
from crane_pin.exceptions import SimulationError
from crane_pin.io import atomic_path, atomic_write, write_text
from crane_pin.model import Crane, load_urdf_string
from crane_pin.reference import (
    IntecoParams,
    drag_force,
    inteco_from_joint,
    linear_pendulum_rhs,
    payload_offset,
    pendulum_rhs,
    rhs8,
    rhs10,
)
from crane_pin.simulation import simulate
from crane_pin.wind.base import WindField
from crane_pin.wind.spec import parse_wind_spec

#: Columns of ``models.csv``.
COLUMNS = ("model", "states", "period_s", "hook_error_rms_m", "hook_error_peak_m",
           "sway_error_rms_rad", "cost_s_per_sim_s", "assumption")
SCENARIOS = ("free", "transport", "gust")
#: Chain refinement stops when the hook path moves less than this between N/2 and N links [m].
CONVERGED_M = 1e-3
#: Default largest number of rope links of the chain sequence.
MAX_LINKS = 8
#: Hook distance from the finest model that the validity map calls "agrees" [m].
TOLERANCE_M = 0.01
#: Drive inertia of the driven joints per kg of crane (:func:`driven_crane`) [-].
DRIVE_ARMATURE = 1e9
#: Default start sway angle of the ``free`` scenario [rad].
FREE_ANGLE = 0.1
#: Default wind of the ``gust`` scenario (mean 8 m/s, +7 m/s gust at 5–13 s, along x).
GUST_SPEC = "gust:8:+7:t0=5:rise=4"

ASSUMPTIONS = {
    "pendulum": "planar point mass on a massless rigid rope of the equivalent length; "
                "no drag, no damping, constant rope, sway planes independent",
    "linear_pendulum": "as pendulum, and small angles (sin θ ≈ θ, cos θ ≈ 1)",
    "damped_hook": "planar point pendulum (equivalent length) with pivot damping and quadratic "
                   "drag of the horizontal relative wind at the drag centre; constant rope",
    "aksjonov8": "3-D point mass on a massless rigid rope (equivalent length), coupled planes; "
                 "no drag, no damping, constant rope",
    "ma10": "as aksjonov8 with the rope length a state (hoisting)",
    "linear_statespace": "the multibody model linearised at the drag equilibrium of the "
                         "starting wind: small deviations",
    "multibody": "rigid bodies (Pinocchio): rope one rigid rod with its mass, inertia and drag",
    "chain": "rigid bodies (Pinocchio): rope as {n} rigid links with its mass and drag",
    "multirope": "rigid bodies (Pinocchio): the block on its ropes, each a rigid rod closed by a "
                 "loop constraint",
}


# ---------------------------------------------------------------- inputs

@dataclass(frozen=True)
class Drive:
    """Piecewise-constant carriage accelerations, also a controller for :func:`simulate`.

    Segment ``i`` holds ``accel[i]`` over ``[breaks[i], breaks[i+1])``; after the last break the
    carriages coast at zero acceleration. ``breaks`` lie on the ``control_dt`` grid, so the
    simulator's zero-order hold reproduces the profile exactly.

    Attributes
    ----------
    axes : tuple of str
        Actuated roles in the crane's order (``gantry``, ``trolley``[, ``hoist``]).
    breaks : numpy.ndarray, shape (k + 1,)
        Switching times [s].
    accel : numpy.ndarray, shape (k, n_axes)
        Accelerations [m/s²] (hoist: positive pays rope out).
    control_dt : float
        Sample time [s] the simulator calls the drive at.
    """

    axes: tuple[str, ...]
    breaks: np.ndarray
    accel: np.ndarray
    control_dt: float

    @classmethod
    def hold(cls, axes: Sequence[str], control_dt: float) -> Drive:
        """Carriages (and hoist) held still."""
        return cls(tuple(axes), np.array([0.0, control_dt]), np.zeros((1, len(axes))),
                   control_dt)

    def _segment(self, t: float) -> int:
        # right-continuous, robust to the simulator's k·dt round-off at a switching time
        return int(np.searchsorted(self.breaks, t + 1e-9 * self.control_dt, side="right")) - 1

    def acceleration(self, t: float) -> np.ndarray:
        """Accelerations at ``t`` [m/s²] in :attr:`axes` order."""
        i = self._segment(t)
        if i < 0 or i >= len(self.accel):
            return np.zeros(len(self.axes))
        return self.accel[i].copy()

    def velocity(self, t: float) -> np.ndarray:
        """Velocity change since ``t = 0`` [m/s] (exact integral of the profile)."""
        return self._integrals(t)[0]

    def displacement(self, t: float) -> np.ndarray:
        """Displacement since ``t = 0`` at zero starting velocity [m]."""
        return self._integrals(t)[1]

    def _integrals(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        v = np.zeros(len(self.axes))
        x = np.zeros(len(self.axes))
        for i, a in enumerate(self.accel):
            t0, t1 = self.breaks[i], min(self.breaks[i + 1], t)
            if t1 <= t0:
                break
            h = t1 - t0
            x += v * h + 0.5 * a * h * h
            v += a * h
        if t > self.breaks[-1]:
            x += v * (t - self.breaks[-1])
        return v, x

    @property
    def end(self) -> float:
        """Time after which every acceleration is zero [s]."""
        moving = np.flatnonzero(np.any(self.accel != 0.0, axis=1))
        return float(self.breaks[moving[-1] + 1]) if len(moving) else 0.0

    def axis(self, role: str) -> int | None:
        """Index of ``role`` in :attr:`axes`, ``None`` if the crane has no such axis."""
        return self.axes.index(role) if role in self.axes else None

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, wind: np.ndarray) -> np.ndarray:
        return self.acceleration(t)

    def __repr__(self) -> str:
        return f"Drive(axes={list(self.axes)}, until {self.end:g} s)"


def _move(duration: float, distance: float, speed: float, ramp: float, start: float,
          dt: float) -> list[tuple[float, float, float]]:
    """Rest-to-rest trapezoidal move as ``(t0, t1, a)`` segments on the ``dt`` grid."""
    ramp = max(dt, round(ramp / dt) * dt)
    speed = min(speed, abs(distance) / ramp)
    coast = max(0.0, round((abs(distance) / speed - ramp) / dt) * dt)
    a = math.copysign(speed / ramp, distance)
    t1 = start + ramp
    segments = [(start, t1, a), (t1 + coast, t1 + coast + ramp, -a)]
    return [s for s in segments if s[1] <= duration + 1e-9]


def _drive_from_segments(axes: tuple[str, ...], moves: dict[str, list], dt: float) -> Drive:
    times = sorted({0.0} | {round(t / dt) * dt for segs in moves.values()
                            for s in segs for t in s[:2]})
    breaks = np.array(times + [times[-1] + dt])
    accel = np.zeros((len(breaks) - 1, len(axes)))
    for role, segs in moves.items():
        j = axes.index(role)
        for t0, t1, a in segs:
            mid = 0.5 * (breaks[:-1] + breaks[1:])
            accel[(mid > t0) & (mid < t1), j] = a
    return Drive(axes, breaks, accel, dt)


@dataclass
class Scenario:
    """Start, inputs and wind shared by every model.

    Attributes
    ----------
    kind : str
        ``free`` (released from ``q0``/``v0``, carriages held), ``transport`` (a rest-to-rest
        gantry move, with the rope lowered when the crane hoists), ``gust`` (carriages held,
        wind gust).
    duration : float
        Simulated time [s].
    drive : Drive
    wind : WindField or None
    wind_spec : str
        The wind as given (for the report).
    q0, v0 : dict
        Joint values of the start over the crane's default (names of the crane's own URDF).
    at_rest : bool
        Start each model at rest at its *own* drag equilibrium of the wind at ``t = 0``
        (``transport`` and ``gust``), instead of at ``q0``/``v0``'s sway.
    """

    kind: str
    duration: float
    drive: Drive
    wind: WindField | None
    wind_spec: str
    q0: dict[str, float] = field(default_factory=dict)
    v0: dict[str, float] = field(default_factory=dict)
    at_rest: bool = False

    @property
    def grid(self) -> np.ndarray:
        """Common comparison times [s]: every ``control_dt``."""
        n = max(1, int(round(self.duration / self.drive.control_dt)))
        return np.linspace(0.0, self.duration, n + 1)

    def wind_at(self, t: float, z: float) -> np.ndarray:
        """Horizontal wind at height ``z`` [m/s]."""
        return np.zeros(2) if self.wind is None else np.asarray(self.wind.velocity(t, z))[:2]


def make_scenario(crane: Crane, kind: str = "transport", duration: float = 60.0,
                  q0: dict[str, float] | None = None, v0: dict[str, float] | None = None,
                  wind: str | WindField | None = None) -> Scenario:
    """The inputs of a study on ``crane``, scaled to its period, travel and drive limits.

    Parameters
    ----------
    crane : Crane
    kind : {"free", "transport", "gust"}
        ``free``: start at ``q0`` (default: top rope joint at ``FREE_ANGLE`` rad), carriages
        held. ``transport``: at rest, the gantry travels ``min(20 m, 40 % of its range)`` at up to
        80 % of its speed limit with ramps of half a period starting at 1 s (a hoist lowers the
        rope by up to half its remaining travel meanwhile). ``gust``: at rest in the wind
        (default :data:`GUST_SPEC`), carriages held.
    duration : float
        Simulated time [s].
    q0, v0 : dict, optional
        ``{joint: value}`` of the start [m, rad, m/s, rad/s].
    wind : str or WindField, optional
        Wind SPEC or field; ``None`` is still air (``gust``: :data:`GUST_SPEC`).
    """
    if kind not in SCENARIOS:
        raise SimulationError(f"scenario {kind!r}: choose one of {', '.join(SCENARIOS)}")
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise SimulationError(f"duration must be finite and > 0, got {duration!r}")
    if crane.closures and (kind == "gust" or wind is not None):
        raise SimulationError(f"crane '{crane.name}' has {len(crane.closures)} ropes: the model "
                              "study runs multi-rope cranes in still air only (scenarios free, "
                              "transport; their drag equilibrium is not solved)")
    period = derive(crane).period
    dt = 10.0 ** round(math.log10(period / 100.0))
    spec = "" if wind is None else (wind if isinstance(wind, str) else repr(wind))
    if kind == "gust" and wind is None:
        wind = spec = GUST_SPEC
    field_ = parse_wind_spec(wind) if isinstance(wind, str) else wind
    axes = tuple(crane.actuators)
    q0 = dict(q0 or {})
    if kind == "free" and not any(j in q0 for j in _swing_joints(crane)):
        q0[_swing_joints(crane)[0]] = FREE_ANGLE
    if kind != "transport":
        return Scenario(kind, float(duration), Drive.hold(axes, dt), field_, spec, q0,
                        dict(v0 or {}), at_rest=kind == "gust")
    model = crane.model
    gantry = crane.roles.joints["gantry"]
    lo, hi = model.lowerPositionLimit[crane.q_index(gantry)], model.upperPositionLimit[
        crane.q_index(gantry)]
    distance = min(20.0, 0.4 * (hi - lo))
    speed = 0.8 * float(model.velocityLimit[crane.v_index(gantry)])
    moves = {"gantry": _move(duration, distance, speed, period / 2, 1.0, dt)}
    if "hoist" in crane.roles.joints:
        hoist = crane.roles.joints["hoist"]
        r0 = (q0 or {}).get(crane.roles.names["hoist"], crane.q0[crane.q_index(hoist)])
        room = 0.5 * (model.upperPositionLimit[crane.q_index(hoist)] - r0)
        moves["hoist"] = _move(duration, room, 0.8 * float(model.velocityLimit[
            crane.v_index(hoist)]), period / 4, 1.0, dt)
    return Scenario(kind, float(duration), _drive_from_segments(axes, moves, dt), field_, spec,
                    q0, dict(v0 or {}), at_rest=True)


def _rope_names(crane: Crane) -> list[str]:
    return [crane.model.names[j] for j in crane.roles.rope_joints]


def _sheave_joints(crane: Crane) -> list[int]:
    """Top sway joint of each rope of a multi-rope crane (the joint below the trolley on the
    path to each closure's rope link)."""
    out = []
    trolley = crane.roles.joints["trolley"]
    for closure in crane.closures:
        j = closure.parent_joint
        while crane.model.parents[j] not in (trolley, 0):
            j = crane.model.parents[j]
        out.append(j)
    return out


def _swing_joints(crane: Crane) -> list[str]:
    """Joints a ``free`` start swings: the rope's, or the first rope's of a multi-rope crane."""
    if crane.closures:
        return [crane.model.names[j] for j in _sheave_joints(crane)]
    return _rope_names(crane)


# ---------------------------------------------------------------- parameters from the pin.Model

@dataclass(frozen=True)
class Derivation:
    """Reduced-model parameters read off a crane's ``pin.Model`` at its start configuration.

    Attributes
    ----------
    g : float
        Gravity [m/s²].
    hook_mass, rope_mass : float
        Hook (link of the ``hook`` role) and rope (everything else below the suspension) [kg].
    hook_distance : float
        Suspension point to hook centre of mass [m].
    first, inertia : float
        ``S = Σ m_i d_i`` [kg·m] and ``I = Σ (m_i d_i² + I_i)`` [kg·m²] about the suspension.
    cda : float
        Total drag area ``Σ C_D A`` [m²].
    drag_moment : float
        ``D = Σ C_D A d`` [m³].
    pivot_damping : float
        Viscous damping of the top sway joint [N·m·s/rad].
    height : float
        Suspension height [m].
    hoist_length : float or None
        The hoist joint's value at the start [m] (``None``: no hoist).
    """

    g: float
    hook_mass: float
    rope_mass: float
    hook_distance: float
    first: float
    inertia: float
    cda: float
    drag_moment: float
    pivot_damping: float
    height: float
    hoist_length: float | None

    @property
    def length(self) -> float:
        """Equivalent pendulum length ``l = I/S`` [m]."""
        return self.inertia / self.first

    @property
    def lumped_mass(self) -> float:
        """Lumped mass ``m = S²/I`` [kg] (``m l² = I``, ``m l = S``)."""
        return self.first ** 2 / self.inertia

    @property
    def drag_centre(self) -> float:
        """Depth of the drag centre ``d_D = D / Σ C_D A`` [m] (the hook's depth without drag)."""
        return self.drag_moment / self.cda if self.cda > 0 else self.hook_distance

    @property
    def period(self) -> float:
        """Small-sway period ``2π √(l/g)`` [s]."""
        return 2 * math.pi * math.sqrt(self.length / self.g)

    def lines(self) -> list[str]:
        """The derivation in words, one line per parameter."""
        out = [
            f"hook mass m_h = {self.hook_mass:.6g} kg, rope mass m_r = {self.rope_mass:.6g} kg "
            f"(m_r/m_h = {self.rope_mass / self.hook_mass:.4g}), hook {self.hook_distance:.6g} m "
            "below the suspension point",
            f"S = Σ m_i d_i = {self.first:.6g} kg·m, I = Σ (m_i d_i² + I_i) = "
            f"{self.inertia:.6g} kg·m² (pin.Model inertias at the start)",
            f"equivalent length l = I/S = {self.length:.6g} m, lumped mass m = S²/I = "
            f"{self.lumped_mass:.6g} kg, period 2π√(l/g) = {self.period:.6g} s",
            f"drag Σ C_D·A = {self.cda:.6g} m², centre d_D = Σ C_D·A·d / Σ C_D·A = "
            f"{self.drag_centre:.6g} m; pivot damping k = {self.pivot_damping:.6g} N·m·s/rad",
        ]
        if self.hoist_length is not None:
            out.append(f"hoist at {self.hoist_length:.6g} m: ma10's rope R = l + (hoist − "
                       f"{self.hoist_length:.6g} m)")
        return out


def _hook_inertia(crane: Crane):
    """The hook link's own ``pin.Inertia`` (fixed-mounted links keep it on their joint frame)."""
    model = crane.model
    frame = model.frames[crane.roles.hook_frame]
    parent = model.frames[frame.parentFrame]
    if parent.type == pin.FrameType.FIXED_JOINT and parent.inertia.mass > 0:
        return parent.inertia
    if frame.inertia.mass > 0:
        return frame.inertia
    return model.inertias[crane.hook_joint]


def derive(crane: Crane, q: np.ndarray | None = None) -> Derivation:
    """Reduced-model parameters of ``crane`` (see :class:`Derivation`) at ``q`` (default q0)."""
    if q is not None:
        crane = _at(crane, q)
    moments = crane.pendulum_moments()
    hook = _hook_inertia(crane).mass
    cda = sum(b.cda for b in crane.drag_bodies)
    top = crane.roles.rope_joints[0]
    hoist = crane.roles.joints.get("hoist")
    first, inertia = moments.first, moments.inertia
    damping = float(crane.model.damping[crane.v_index(top)])
    if crane.closures:
        # ropes in parallel or inclined: the block's swing is not a rigid pendulum about the
        # suspension point; the length is the one of the model's own slowest sway mode
        length = crane.gravity / _slowest_sway(crane) ** 2
        first, inertia = moments.mass * length, moments.mass * length ** 2
        damping = float(sum(crane.model.damping[crane.v_index(j)] for j in _sheave_joints(crane)))
    return Derivation(
        g=crane.gravity, hook_mass=float(hook), rope_mass=float(moments.mass - hook),
        hook_distance=crane.rope_length(crane.q0), first=first, inertia=inertia,
        cda=float(cda), drag_moment=moments.drag, pivot_damping=damping, height=moments.height,
        hoist_length=None if hoist is None else float(crane.q0[crane.q_index(hoist)]))


def _slowest_sway(crane: Crane) -> float:
    """Frequency [rad/s] of the sway mode of a multi-rope crane hanging at rest, carriages
    driven (:func:`driven_crane`): of the oscillating eigenvectors of the constraint dynamics'
    Jacobian, the one that moves the hook along x most per unit of state."""
    from crane_pin.dynamics.constrained import dynamics_for

    driven, _ = driven_crane(crane)
    dyn = dynamics_for(driven)
    zero = np.zeros(dyn.nu)
    x0 = np.concatenate([crane.q0, np.zeros(crane.nv)])
    n, eps = len(x0), 1e-6
    jac = np.empty((n, n))
    hook_x = np.empty(crane.nq)
    for i in range(n):
        dx = np.zeros(n)
        dx[i] = eps
        jac[:, i] = (dyn.rhs(0.0, x0 + dx, zero, None) - dyn.rhs(0.0, x0 - dx, zero, None)) / (
            2 * eps)
        if i < crane.nq:
            hook_x[i] = (crane.hook_position(x0[: crane.nq] + dx[: crane.nq])[0]
                         - crane.hook_position(x0[: crane.nq] - dx[: crane.nq])[0]) / (2 * eps)
    lam, vec = np.linalg.eig(jac)
    best, score = None, 0.0
    for k in np.flatnonzero(np.abs(lam.imag) > 1e-6):
        moves = abs(hook_x @ vec[: crane.nq, k]) / np.linalg.norm(vec[: crane.nq, k])
        if moves > score:
            best, score = abs(lam[k]), moves
    if best is None:
        raise SimulationError(f"crane '{crane.name}': no sway mode found at rest")
    return float(best)


def _at(crane: Crane, q: np.ndarray) -> Crane:
    """``crane`` with its default configuration moved to ``q`` (shares the pin.Model)."""
    other = Crane(crane.name, crane.source, crane.urdf, crane.model, crane.visual_model,
                  crane.collision_model, crane.roles, crane.drag_bodies, crane.hook_point,
                  np.asarray(q, dtype=float), crane.closures, crane.suspension_anchor)
    return other


def spec_from_crane(crane: Crane, n_links: int | None = None) -> CraneSpec:
    """A :class:`CraneSpec` with the same physics as a single-rope ``crane``'s ``pin.Model``.

    Read off the model: carriage masses, travel and drive limits and friction (URDF
    ``<limit>``/``<dynamics>``), the suspension height, the rope length (suspension point → hook
    centre of mass), the rope mass per metre (mass below the suspension minus the hook's), its
    diameter from the rope links' drag area at ``C_D`` = 1.2, pivot and internal damping, the hook
    mass, the box with its principal inertias (a point mass if they vanish) and its drag area.

    Parameters
    ----------
    crane : Crane
    n_links : int, optional
        Rope links of the spec; default: as many as the crane has.
    """
    model = crane.model
    d = derive(crane)

    def axis(role: str) -> AxisSpec:
        j = crane.roles.joints[role]
        iq, iv = crane.q_index(j), crane.v_index(j)
        return AxisSpec(mass=float(model.inertias[j].mass),
                        lower=float(model.lowerPositionLimit[iq]),
                        upper=float(model.upperPositionLimit[iq]),
                        force_limit=float(model.effortLimit[iv]),
                        speed_limit=float(model.velocityLimit[iv]),
                        viscous=float(model.damping[iv]), coulomb=float(model.friction[iv]))

    rope_joints = crane.roles.rope_joints
    hook_name = crane.roles.names["hook"]
    rope_cda = sum(b.cda for b in crane.drag_bodies if b.name != hook_name)
    hook_cda = sum(b.cda for b in crane.drag_bodies if b.name == hook_name)
    inner = rope_joints[2:]
    rope = RopeSpec(
        length=d.hook_distance, n_links=n_links or max(1, len(rope_joints) // 2),
        mass_per_length=d.rope_mass / d.hook_distance,
        diameter=rope_cda / (1.2 * d.hook_distance), drag_coefficient=1.2,
        pivot_damping=d.pivot_damping,
        internal_damping=float(model.damping[crane.v_index(inner[0])]) if inner else 0.0,
        swing_limit=float(model.upperPositionLimit[crane.q_index(rope_joints[0])]))
    inertia = _hook_inertia(crane)
    principal = np.sort(np.linalg.eigvalsh(inertia.inertia))
    point = principal[-1] <= 1e-12 * max(inertia.mass * d.hook_distance ** 2, 1.0)
    if point:
        size = (0.05, 0.05, 0.05)
    else:
        # box with I = m(b² + c²)/12 …: squares of the sides from sums of the principal moments
        ixx, iyy, izz = np.diag(inertia.inertia)
        m = inertia.mass
        size = tuple(math.sqrt(max(6.0 * (s - 2.0 * own) / m, 1e-12))
                     for own, s in ((ixx, ixx + iyy + izz), (iyy, ixx + iyy + izz),
                                    (izz, ixx + iyy + izz)))
    hoist = None
    if "hoist" in crane.roles.joints:
        j = crane.roles.joints["hoist"]
        iq, iv = crane.q_index(j), crane.v_index(j)
        hoist = HoistSpec(min_length=float(model.lowerPositionLimit[iq]),
                          max_length=float(model.upperPositionLimit[iq]),
                          force_limit=float(model.effortLimit[iv]),
                          speed_limit=float(model.velocityLimit[iv]),
                          viscous=float(model.damping[iv]), coulomb=float(model.friction[iv]))
    return CraneSpec(name=f"{crane.name}_derived", height=d.height, gantry=axis("gantry"),
                     trolley=axis("trolley"), rope=rope,
                     hook=HookSpec(mass=float(inertia.mass), size=size, cda=float(hook_cda),
                                   point_mass=bool(point)),
                     hoist=hoist, source=f"derived from {crane.source}")


def chain_crane(crane: Crane, n_links: int, spec: CraneSpec | None = None) -> Crane:
    """``crane`` with its rope as ``n_links`` rigid links: spec → URDF → :func:`load`."""
    spec = spec or spec_from_crane(crane)
    chained = dataclasses.replace(spec, name=f"{spec.name}_chain{n_links}",
                                  rope=dataclasses.replace(spec.rope, n_links=n_links))
    return load_urdf_string(to_urdf(chained), f"chain{n_links} of {crane.source}")


# ---------------------------------------------------------------- runs

@dataclass
class ModelRun:
    """One model's run on the common time grid.

    Attributes
    ----------
    name : str
    states : int
        Number of state variables.
    t : numpy.ndarray, shape (n,)
    hook : numpy.ndarray, shape (n, 3)
        Hook position, world frame [m].
    sway : numpy.ndarray, shape (n, 2)
        Sway angles seen in the x–z and y–z planes [rad].
    wall_s : float
        Wall time of the integration [s].
    assumption : str
    """

    name: str
    states: int
    t: np.ndarray
    hook: np.ndarray
    sway: np.ndarray
    wall_s: float
    assumption: str


@dataclass
class _Start:
    """The start as the analytic models see it."""

    suspension: np.ndarray  # world suspension point [m]
    angles: np.ndarray      # sway_x, sway_y [rad]
    rates: np.ndarray       # their rates [rad/s]
    chord: np.ndarray       # joint-convention chord angles (a, c) [rad]
    chord_rates: np.ndarray
    carriage_v: np.ndarray  # gantry, trolley velocity [m/s]
    hoist: float | None
    hoist_v: float


def _start_state(crane: Crane, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    from crane_pin.simulation.simulate import assembled_start, initial_state

    if crane.closures:  # the start is put on the rope loops; still air (make_scenario)
        q, v, _ = assembled_start(crane, scenario.q0, scenario.v0)
        return q, (np.zeros_like(v) if scenario.at_rest else v)
    q, v = initial_state(crane, scenario.q0, scenario.v0)
    if scenario.at_rest:
        from crane_pin.analysis import equilibrium

        v = np.zeros_like(v)
        w = scenario.wind_at(0.0, crane.hook_position(q)[2])
        q = equilibrium(crane, wind=w, q=q).q if np.any(w) else _hang(crane, q)
    return q, v


def _hang(crane: Crane, q: np.ndarray) -> np.ndarray:
    out = q.copy()
    out[[crane.q_index(j) for j in crane.roles.rope_joints]] = 0.0
    return out


def _analytic_start(crane: Crane, q: np.ndarray, v: np.ndarray) -> _Start:
    eps = 1e-7
    angles = crane.sway_angles(q)
    rates = (crane.sway_angles(q + eps * v) - crane.sway_angles(q - eps * v)) / (2 * eps)
    chord, chord_rates = crane.chord_angles(q, v)
    cv = np.array([v[crane.v_index(crane.roles.joints[r])] for r in ("gantry", "trolley")])
    hoist = crane.roles.joints.get("hoist")
    return _Start(crane.suspension_point(q), angles, rates, chord, chord_rates, cv,
                  None if hoist is None else float(q[crane.q_index(hoist)]),
                  0.0 if hoist is None else float(v[crane.v_index(hoist)]))


def _pinocchio_start(model_crane: Crane, source: Crane, q: np.ndarray, v: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Start of a re-built crane: same carriages and hoist, the rope straight along the chord."""
    chord, rates = source.chord_angles(q, v)
    qm, vm = model_crane.q0.copy(), np.zeros(model_crane.nv)
    for role, j in source.roles.joints.items():
        jm = model_crane.roles.joints[role]
        qm[model_crane.q_index(jm)] = q[source.q_index(j)]
        vm[model_crane.v_index(jm)] = v[source.v_index(j)]
    top_x, top_y = model_crane.roles.rope_joints[:2]
    qm[model_crane.q_index(top_x)], qm[model_crane.q_index(top_y)] = chord
    vm[model_crane.v_index(top_x)], vm[model_crane.v_index(top_y)] = rates
    return qm, vm


def _resample(t: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    if len(t) == len(grid) and np.allclose(t, grid, rtol=0, atol=1e-9):
        return values.copy()
    return CubicSpline(t, values, axis=0)(grid)


def driven_crane(crane: Crane) -> tuple[Crane, float]:
    """A copy of ``crane`` whose drives follow commanded accelerations: ``(crane, J)``.

    Each actuated joint gets the armature (drive inertia) ``J = DRIVE_ARMATURE ·`` the crane's
    mass and loses its friction, so the motor force ``u = J a`` makes it accelerate at
    ``a (1 + O(1/DRIVE_ARMATURE))`` whatever the rope does: the kinematic drive of
    :class:`~crane_pin.analysis.DrivenDynamics`, as a plain :class:`CraneDynamics` that
    :func:`simulate` can run in its compiled twin.
    """
    model = pin.Model(crane.model)
    armature = DRIVE_ARMATURE * crane.total_mass
    for iv in crane.actuator_v_indices:
        model.armature[iv] = armature
        model.damping[iv] = model.friction[iv] = 0.0
        model.effortLimit[iv] = np.inf
    return Crane(f"{crane.name}_driven", crane.source, crane.urdf, model, crane.visual_model,
                 crane.collision_model, crane.roles, crane.drag_bodies, crane.hook_point,
                 crane.q0, crane.closures, crane.suspension_anchor), armature


class _ArmatureForces:
    """Motor forces ``J a(t)`` of a :func:`driven_crane` following a :class:`Drive`."""

    def __init__(self, drive: Drive, armature: float) -> None:
        self.drive, self.armature = drive, armature
        self.control_dt = drive.control_dt

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, wind: np.ndarray) -> np.ndarray:
        return self.armature * self.drive.acceleration(t)


def run_pinocchio(name: str, model_crane: Crane, scenario: Scenario, q: np.ndarray,
                  v: np.ndarray, assumption: str, engine: str = "auto") -> ModelRun:
    """Run a Pinocchio model driven by the scenario's accelerations through :func:`simulate`
    (:func:`driven_crane`); the cost is the integration's wall time (a compiled twin's one-off
    build, cached on disk, is left out)."""
    if scenario.at_rest:
        q, v = _start_state(model_crane, dataclasses.replace(
            scenario, q0=dict(zip(model_crane.joint_names, q)), v0={}))
    driven, armature = driven_crane(model_crane)
    traj = simulate(driven, controller=_ArmatureForces(scenario.drive, armature),
                    wind=scenario.wind, duration=scenario.duration, q0=q, v0=v, engine=engine)
    grid = scenario.grid
    return ModelRun(name, 2 * model_crane.nv, grid, _resample(traj.t, traj.hook, grid),
                    _resample(traj.t, traj.sway, grid), float(traj.info["wall_time_s"]),
                    assumption)


def _integrate(f: Callable[[float, np.ndarray], np.ndarray], x0: np.ndarray,
               scenario: Scenario) -> tuple[np.ndarray, float]:
    """States on the scenario grid, integrated (DOP853, tight) segment by segment of the drive."""
    grid = scenario.grid
    cuts = [b for b in scenario.drive.breaks if 0.0 < b < scenario.duration]
    edges = [0.0, *cuts, scenario.duration]
    out = np.empty((len(grid), len(x0)))
    out[0] = x0
    x = np.asarray(x0, dtype=float)
    wall = time.perf_counter()
    for a, b in zip(edges[:-1], edges[1:]):
        inside = np.flatnonzero((grid > a + 1e-12) & (grid <= b + 1e-12))
        # the segment's end is always evaluated: it starts the next segment
        times = np.clip(grid[inside], a, b)
        if not len(times) or times[-1] < b:
            times = np.append(times, b)
        sol = solve_ivp(f, (a, b), x, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=times)
        if not sol.success:
            raise SimulationError(f"reference model integration failed at t = {a} s: "
                                  f"{sol.message}")
        out[inside] = sol.y[:, : len(inside)].T
        x = sol.y[:, -1]
    return out, time.perf_counter() - wall


def _hook_from_angles(start: _Start, scenario: Scenario, sway: np.ndarray, length: np.ndarray,
                      linear: bool = False) -> np.ndarray:
    """Hook positions from sway angles per plane at distance ``length`` below the suspension."""
    drive = scenario.drive
    shift = np.array([_carriage_shift(drive, start, t) for t in scenario.grid])
    tx, ty = np.tan(sway[:, 0]), np.tan(sway[:, 1])
    if linear:
        d = np.column_stack([length * sway[:, 0], length * sway[:, 1], -length])
    else:
        dz = -length / np.sqrt(1.0 + tx * tx + ty * ty)
        d = np.column_stack([-dz * tx, -dz * ty, dz])
    return start.suspension + shift + d


def _carriage_shift(drive: Drive, start: _Start, t: float) -> np.ndarray:
    disp = drive.displacement(t)
    out = np.zeros(3)
    for k, role in enumerate(("gantry", "trolley")):
        i = drive.axis(role)
        out[k] = start.carriage_v[k] * t + (disp[i] if i is not None else 0.0)
    return out


def _accel(drive: Drive, role: str, t: float) -> float:
    i = drive.axis(role)
    return 0.0 if i is None else float(drive.acceleration(t)[i])


def run_planar(name: str, d: Derivation, start: _Start, scenario: Scenario,
               wind_z: float) -> ModelRun:
    """``pendulum``, ``linear_pendulum`` or ``damped_hook``: one planar model per sway plane
    that moves (start, carriage input or wind in that plane)."""
    drive, g, grid = scenario.drive, d.g, scenario.grid
    sway = np.zeros((len(grid), 2))
    wall, planes = 0.0, 0
    k, S, inertia, dd, cda = d.pivot_damping, d.first, d.inertia, d.drag_centre, d.cda
    for p, role in enumerate(("gantry", "trolley")):
        moves = drive.axis(role) is not None and np.any(drive.accel[:, drive.axis(role)] != 0)
        windy = name == "damped_hook" and scenario.wind is not None and max(
            abs(scenario.wind_at(t, wind_z)[p]) for t in grid) > 1e-12
        swings = not scenario.at_rest and (abs(start.angles[p]) > 1e-12
                                           or abs(start.rates[p]) > 1e-12)
        if not (moves or windy or swings):
            continue
        planes += 1
        if name == "pendulum":
            def f(t, x, role=role):
                return pendulum_rhs(t, x, d.length, g, _accel(drive, role, t))
        elif name == "linear_pendulum":
            def f(t, x, role=role):
                return linear_pendulum_rhs(t, x, d.length, g, _accel(drive, role, t))
        else:
            def f(t, x, role=role, p=p):
                theta, dtheta = x
                c = math.cos(theta)
                pivot = start.carriage_v[p] + drive.velocity(t)[drive.axis(role)] \
                    if drive.axis(role) is not None else start.carriage_v[p]
                u = scenario.wind_at(t, wind_z)[p] - (pivot + dd * c * dtheta)
                torque = (-S * (g * math.sin(theta) + _accel(drive, role, t) * c)
                          - k * dtheta + dd * c * drag_force(u, cda))
                return np.array([dtheta, torque / inertia])
        theta0 = start.angles[p]
        if scenario.at_rest:
            w0 = scenario.wind_at(0.0, wind_z)[p] - start.carriage_v[p]
            theta0 = (math.atan2(dd * drag_force(w0, cda), S * g)
                      if name == "damped_hook" else 0.0)
        xs, w = _integrate(f, np.array([theta0, 0.0 if scenario.at_rest else start.rates[p]]),
                           scenario)
        sway[:, p] = xs[:, 0]
        wall += w
    hook = _hook_from_angles(start, scenario, sway, np.full(len(grid), d.hook_distance),
                             linear=name == "linear_pendulum")
    return ModelRun(name, 2 * max(planes, 1), grid, hook, sway, wall, ASSUMPTIONS[name])


def _inteco(d: Derivation, crane: Crane, R: float) -> IntecoParams:
    mass = {role: float(crane.model.inertias[j].mass) for role, j in crane.roles.joints.items()}
    return IntecoParams(m_c=d.lumped_mass, m_w=mass["trolley"], m_s=mass["gantry"], g=d.g, R=R)


def _driven_inputs(rhs: Callable[[np.ndarray], np.ndarray], rows: list[int],
                   targets: np.ndarray, n: int) -> np.ndarray:
    """Net inputs ``N`` making ``rhs(N)[rows] = targets``; ``rhs`` is affine in ``N``."""
    base = rhs(np.zeros(n))
    gain = np.column_stack([rhs(e)[rows] - base[rows] for e in np.eye(n)])
    return np.linalg.solve(gain, targets - base[rows])


def run_inteco(name: str, d: Derivation, crane: Crane, start: _Start,
               scenario: Scenario) -> ModelRun:
    """``aksjonov8`` (constant rope) or ``ma10`` (rope length a state, R̈ = hoist input)."""
    drive = scenario.drive
    ten = name == "ma10"
    r0 = d.length
    p = _inteco(d, crane, r0)
    alpha, dalpha, beta, dbeta = inteco_from_joint(start.chord[0], start.chord[1],
                                                   start.chord_rates[0], start.chord_rates[1])
    if scenario.at_rest:
        alpha, dalpha, beta, dbeta = 0.5 * math.pi, 0.0, 0.0, 0.0
    x0 = [0.0, start.carriage_v[1], 0.0, start.carriage_v[0], alpha, dalpha, beta, dbeta]
    if ten:
        x0 += [r0, start.hoist_v]

    def f(t, x):
        a = [_accel(drive, "trolley", t), _accel(drive, "gantry", t)]
        if ten:
            a.append(_accel(drive, "hoist", t))
            n = _driven_inputs(lambda N: rhs10(x, N[0], N[1], N[2], p), [1, 3, 9],
                               np.array(a), 3)
            return rhs10(x, *n, p)
        n = _driven_inputs(lambda N: rhs8(x, N[0], N[1], p), [1, 3], np.array(a), 2)
        return rhs8(x, *n, p)

    xs, wall = _integrate(f, np.array(x0), scenario)
    rope = xs[:, 8] if ten else np.full(len(xs), r0)
    hook_r = rope + (d.hook_distance - r0)
    offsets = np.array([payload_offset(a, b, r) for a, b, r in zip(xs[:, 4], xs[:, 6], hook_r)])
    hook = start.suspension + np.column_stack([xs[:, 2], xs[:, 0], np.zeros(len(xs))]) + offsets
    sway = laws.sway_angles(offsets, laws.NUMPY)
    return ModelRun(name, 10 if ten else 8, scenario.grid, hook, sway, wall, ASSUMPTIONS[name])


def run_linear(crane: Crane, scenario: Scenario, q: np.ndarray, v: np.ndarray) -> ModelRun:
    """``linear_statespace``: :func:`linearize` (acceleration inputs) at the drag equilibrium of
    the wind at ``t = 0``, driven by the same accelerations and the wind's deviation."""
    from crane_pin.analysis import equilibrium, linearize

    z = crane.hook_position(q)[2]
    w0 = scenario.wind_at(0.0, z)
    eq = equilibrium(crane, wind=w0, q=q)
    outputs = ("sway_x", "sway_y", "hook_x", "hook_y", "hook_z")
    sys = linearize(crane, at=eq, inputs="acceleration", outputs=outputs)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    if scenario.at_rest:
        q, v = eq.q, np.zeros_like(v)
    x0 = np.concatenate([q, v]) - eq.x
    nu = len(crane.actuators)
    drive = scenario.drive

    def f(t, x):
        u = np.concatenate([drive.acceleration(t), scenario.wind_at(t, z) - w0])
        return A @ x + B[:, : nu + 2] @ u

    xs, wall = _integrate(f, x0, scenario)
    y0 = np.concatenate([eq.sway, eq.hook])
    ys = y0 + xs @ C.T
    return ModelRun("linear_statespace", A.shape[0], scenario.grid, ys[:, 2:5], ys[:, 0:2], wall,
                    ASSUMPTIONS["linear_statespace"])


# ---------------------------------------------------------------- study

@dataclass
class ModelStudy:
    """Result of :func:`model_study`.

    Attributes
    ----------
    crane : str
    scenario : Scenario
    runs : list of ModelRun
        In hierarchy order; the last one is the finest.
    rows : list of dict
        One per model, keys :data:`COLUMNS`.
    derivation : list of str
        How the reduced models' parameters came from the ``pin.Model``.
    convergence : list of str
        The chain sequence and its changes.
    """

    crane: str
    scenario: Scenario
    runs: list[ModelRun]
    rows: list[dict]
    derivation: list[str]
    convergence: list[str]

    @property
    def finest(self) -> str:
        return self.runs[-1].name


def measure_period(t: np.ndarray, sway: np.ndarray, after: float = 0.0,
                   nominal: float | None = None) -> float:
    """Sway period [s] from the spacing of the swing's extremes after ``after`` [s].

    The plane that swings most; its maxima and minima, each the largest (smallest) sample within
    ``±nominal/4`` (default a tenth of the window) refined by a parabola through three samples;
    the period is the mean spacing of successive maxima and of successive minima. Extremes need
    no centre line, so a drifting mean (a gust) does not bias them. NaN with fewer than two of
    each.
    """
    keep = t >= after
    tt, s = t[keep], sway[keep]
    if len(tt) < 5:
        return math.nan
    y = s[:, int(np.argmax(np.std(s, axis=0)))]
    if np.ptp(y) < 1e-9:  # a model that does not swing (round-off only) has no period
        return math.nan
    h = float(tt[1] - tt[0])
    half = max(1, int(round((nominal or 0.4 * (tt[-1] - tt[0])) / 4 / h)))
    periods = []
    for sign in (1.0, -1.0):
        z = sign * y
        times = []
        for i in range(1, len(z) - 1):
            lo, hi = max(0, i - half), min(len(z), i + half + 1)
            if z[i] < z[lo:hi].max() or lo == 0 or hi == len(z) or z[i] <= z[i - 1]:
                continue
            curv = z[i - 1] - 2 * z[i] + z[i + 1]
            shift = 0.5 * (z[i - 1] - z[i + 1]) / curv if curv < 0 else 0.0
            times.append(tt[i] + shift * h)
        if len(times) >= 2:
            periods.append((times[-1] - times[0]) / (len(times) - 1))
    if not periods:
        return math.nan
    return _fitted_period(tt, y, float(np.mean(periods)))


def _fitted_period(t: np.ndarray, y: np.ndarray, guess: float) -> float:
    """Refine a period [s] by least squares over a whole number of periods.

    ``y ≈ c₀ + c₁ t + e^{−σt} (a cos ωt + b sin ωt)`` with the linear coefficients solved for
    each ``(ω, σ)``: over whole periods the harmonics of a large swing and faster rope modes are
    (nearly) orthogonal to the fundamental, so they leave ``ω`` alone, where they shift the
    extremes the first estimate comes from.
    """
    from scipy.optimize import least_squares

    whole = math.floor((t[-1] - t[0]) / guess)
    if whole < 1:
        return guess
    keep = t <= t[0] + whole * guess + 1e-9
    tt, yy = t[keep] - t[0], y[keep]

    def residual(p: np.ndarray) -> np.ndarray:
        decay = np.exp(-p[1] * tt)
        basis = np.column_stack([np.ones_like(tt), tt, decay * np.cos(p[0] * tt),
                                 decay * np.sin(p[0] * tt)])
        coef = np.linalg.lstsq(basis, yy, rcond=None)[0]
        return basis @ coef - yy

    omega = 2 * math.pi / guess
    fit = least_squares(residual, [omega, 0.0], x_scale=[omega, omega], xtol=1e-14,
                        ftol=1e-14, gtol=1e-14)
    refined = 2 * math.pi / float(fit.x[0])
    # a fit that wandered off to another mode is not the swing's period
    return refined if abs(refined / guess - 1.0) < 0.05 else guess


def compare(runs: list[ModelRun], scenario: Scenario, nominal: float | None = None
            ) -> list[dict]:
    """Rows of :data:`COLUMNS`, every run against the last (finest) one; ``nominal`` is the
    expected period [s] (:func:`measure_period`)."""
    ref = runs[-1]
    rows = []
    for run in runs:
        err = np.linalg.norm(run.hook - ref.hook, axis=1)
        sway = np.linalg.norm(run.sway - ref.sway, axis=1)
        rows.append({"model": run.name, "states": run.states,
                     "period_s": measure_period(run.t, run.sway, scenario.drive.end, nominal),
                     "hook_error_rms_m": float(np.sqrt(np.mean(err ** 2))),
                     "hook_error_peak_m": float(err.max()),
                     "sway_error_rms_rad": float(np.sqrt(np.mean(sway ** 2))),
                     "cost_s_per_sim_s": run.wall_s / scenario.duration,
                     "assumption": run.assumption})
    return rows


def applicable_models(crane: Crane, max_links: int = MAX_LINKS) -> list[str]:
    """Names of the models the study runs on ``crane`` (chains: the largest allowed)."""
    names = ["pendulum", "linear_pendulum", "damped_hook", "aksjonov8"]
    if crane.closures:
        return [*names, "multirope"]
    if "hoist" in crane.roles.joints:
        names.append("ma10")
    names += ["linear_statespace", "multibody"]
    if _chains_apply(crane):
        n = 2
        while n <= max_links:
            names.append(f"chain{n}")
            n *= 2
    return names


def _chains_apply(crane: Crane) -> bool:
    # a massless multi-link rope has a singular mass matrix; a hoisted chain's top link would
    # change length (see the README): the chain sequence needs a rope with mass and no hoist
    return derive(crane).rope_mass > 1e-9 * derive(crane).hook_mass and \
        "hoist" not in crane.roles.joints


def model_study(crane: Crane, scenario: Scenario | None = None,
                models: Sequence[str] | None = None, max_links: int = MAX_LINKS,
                progress: Callable[[str], None] | None = None, engine: str = "auto"
                ) -> ModelStudy:
    """Run the model hierarchy on one crane and scenario and compare with the finest model.

    Parameters
    ----------
    crane : Crane
        Single-rope crane (any URDF with its roles).
    scenario : Scenario, optional
        Default :func:`make_scenario` ``(crane, "transport")``.
    models : sequence of str, optional
        Subset of :func:`applicable_models` (the finest Pinocchio model always runs).
    max_links : int
        Largest chain ``N``; the sequence 2, 4, 8, … stops earlier once the hook path changes
        by less than :data:`CONVERGED_M` (RMS) between ``N/2`` and ``N`` links.
    progress : callable, optional
        Receives one line per model.
    engine : str
        :func:`simulate`'s engine for the Pinocchio models (``auto``: the compiled twin).
    """
    scenario = scenario or make_scenario(crane)
    say = progress or (lambda _line: None)
    allowed = applicable_models(crane, max_links)
    wanted = list(allowed if models is None else models)
    unknown = [m for m in wanted if m not in allowed]
    if unknown:
        raise SimulationError(f"models {unknown} do not apply to crane '{crane.name}'; "
                              f"applicable: {', '.join(allowed)}")
    q, v = _start_state(crane, scenario)
    start = _analytic_start(crane, q, v)
    # moments of the rope hanging straight
    d = derive(crane) if crane.closures else derive(crane, _hang(crane, q))
    wind_z = float(crane.hook_position(q)[2])
    derivation = [f"{crane.label}, roles "
                  + ", ".join(f"{k}={n}" for k, n in crane.roles.names.items()), *d.lines()]
    runs: list[ModelRun] = []

    def add(run: ModelRun) -> None:
        runs.append(run)
        say(f"{run.name:<18} {run.states:>4} states  {run.wall_s:7.2f} s")

    for name in ("pendulum", "linear_pendulum", "damped_hook"):
        if name in wanted:
            add(run_planar(name, d, start, scenario, wind_z))
    for name in ("aksjonov8", "ma10"):
        if name in wanted:
            add(run_inteco(name, d, crane, start, scenario))
    if crane.closures:
        add(run_pinocchio("multirope", crane, scenario, q, v, ASSUMPTIONS["multirope"], engine))
        derivation.append("finest model: multirope")
        return ModelStudy(crane.name, scenario, runs, compare(runs, scenario, d.period),
                          derivation, [])
    single = len(crane.roles.rope_joints) <= 2
    spec = spec_from_crane(crane) if (_chains_apply(crane) or not single) else None
    multibody = crane if single else chain_crane(crane, 1, spec)
    mq, mv = (q, v) if single else _pinocchio_start(multibody, crane, q, v)
    if "linear_statespace" in wanted:
        add(run_linear(multibody, scenario, mq, mv))
    chains = [m for m in allowed if m.startswith("chain")]
    finest_name = chains[-1] if chains else "multibody"
    if "multibody" in wanted or finest_name == "multibody" or chains:
        add(run_pinocchio("multibody", multibody, scenario, mq, mv, ASSUMPTIONS["multibody"],
                          engine))
    convergence: list[str] = []
    previous = runs[-1] if runs and runs[-1].name == "multibody" else None
    for name in chains:
        n = int(name[len("chain"):])
        model_crane = crane if len(crane.roles.rope_joints) == 2 * n else chain_crane(crane, n,
                                                                                     spec)
        cq, cv = _pinocchio_start(model_crane, crane, q, v)
        run = run_pinocchio(name, model_crane, scenario, cq, cv,
                            ASSUMPTIONS["chain"].format(n=n), engine)
        add(run)
        if previous is not None:
            change = float(np.sqrt(np.mean(np.sum((run.hook - previous.hook) ** 2, axis=1))))
            convergence.append(f"{previous.name} → {name}: hook path RMS change {change:.3g} m")
            if change < CONVERGED_M and n >= 4:
                convergence.append(f"converged (< {CONVERGED_M:g} m) at N = {n}")
                break
        previous = run
    if chains and not any(c.startswith("converged") for c in convergence):
        convergence.append(f"not converged to {CONVERGED_M:g} m by N = {max_links} (the "
                           "finest chain's own error is about its last change)")
    finest = runs[-1]
    kept = [r for r in runs if r.name in wanted or r is finest]
    kept = [r for r in kept if r is not finest] + [finest]
    derivation.append(f"finest model: {finest.name}")
    return ModelStudy(crane.name, scenario, kept, compare(kept, scenario, d.period), derivation,
                      convergence)


# ---------------------------------------------------------------- outputs

def _fmt(value: object) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.4g}"
    return str(value)


def table(rows: list[dict]) -> str:
    """Markdown table of :data:`COLUMNS`."""
    head = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS) + "\n"
    return head + "".join("| " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |\n" for r in rows)


def finding(study: ModelStudy, tolerance: float = TOLERANCE_M) -> str:
    """The result in words: which models stay within ``tolerance`` of the finest, and costs."""
    rows = study.rows
    finest = rows[-1]
    within = [r for r in rows[:-1] if r["hook_error_peak_m"] <= tolerance]
    outside = [r for r in rows[:-1] if r["hook_error_peak_m"] > tolerance]
    fewest = min(within, key=lambda r: r["states"]) if within else None
    text = [f"Against the finest model `{finest['model']}` ({finest['states']} states, "
            f"{finest['cost_s_per_sim_s']:.3g} s per simulated s) over {study.scenario.duration:g}"
            f" s of the `{study.scenario.kind}` scenario:"]
    if fewest is not None:
        text.append(f"the fewest states that keep the hook within {tolerance * 100:g} cm is "
                    f"`{fewest['model']}` ({fewest['states']} states, peak "
                    f"{fewest['hook_error_peak_m'] * 1000:.3g} mm).")
    else:
        text.append(f"no coarser model keeps the hook within {tolerance * 100:g} cm.")
    if outside:
        worst = max(outside, key=lambda r: r["hook_error_peak_m"])
        text.append("Outside it: " + ", ".join(
            f"`{r['model']}` {r['hook_error_peak_m']:.3g} m" for r in outside)
            + f" (worst `{worst['model']}`: {worst['assumption']}).")
    return " ".join(text)


def plot_study(study: ModelStudy, out) -> list:
    """Hook paths overlaid, hook error over time, error against states: three PNGs in ``out``."""
    from pathlib import Path

    from matplotlib.figure import Figure  # no pyplot: works without a display

    out = Path(out)
    runs, rows = study.runs, study.rows
    ref = runs[-1]
    paths = []
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    for run in runs:
        style = "-" if run is ref else "--"
        ax1.plot(run.t, run.hook[:, 0], style, lw=1.2 if run is ref else 0.9, label=run.name)
        ax2.plot(run.hook[:, 0], run.hook[:, 2], style, lw=0.9, label=run.name)
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("hook x [m]")
    ax2.set_xlabel("hook x [m]")
    ax2.set_ylabel("hook z [m]")
    ax2.legend(fontsize=7)
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{study.crane}: hook paths ({study.scenario.kind})")
    paths.append(out / "models_hook_paths.png")
    with atomic_path(paths[-1]) as tmp:
        fig.savefig(tmp, dpi=110)

    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    for run in runs[:-1]:
        ax.semilogy(run.t, np.maximum(np.linalg.norm(run.hook - ref.hook, axis=1), 1e-9),
                    lw=0.9, label=run.name)
    ax.axhline(TOLERANCE_M, color="k", lw=0.8, ls=":")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"|hook − hook of {ref.name}| [m]")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=7)
    paths.append(out / "models_error_time.png")
    with atomic_path(paths[-1]) as tmp:
        fig.savefig(tmp, dpi=110)

    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    for r in rows[:-1]:
        ax.loglog(r["states"], max(r["hook_error_rms_m"], 1e-9), "o")
        ax.annotate(r["model"], (r["states"], max(r["hook_error_rms_m"], 1e-9)), fontsize=7,
                    xytext=(4, 3), textcoords="offset points")
    ax.axhline(TOLERANCE_M, color="k", lw=0.8, ls=":")
    ax.set_xlabel("number of states")
    ax.set_ylabel(f"hook error RMS against {ref.name} [m]")
    ax.grid(True, alpha=0.3, which="both")
    paths.append(out / "models_error_states.png")
    with atomic_path(paths[-1]) as tmp:
        fig.savefig(tmp, dpi=110)
    return paths


def write_study(study: ModelStudy, out) -> list:
    """``models.csv``, ``models.md`` and the plots in the folder ``out``; returns the paths."""
    import csv
    from pathlib import Path

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "models.csv", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        writer.writeheader()
        writer.writerows(study.rows)
    sc = study.scenario
    md = [f"# Model hierarchy: {study.crane}, scenario `{sc.kind}`, {sc.duration:g} s",
          "", f"Wind: {sc.wind_spec or 'still air'}; drive: {sc.drive!r}.", "",
          table(study.rows), "## Finding", "", finding(study), "",
          "## Parameters derived from the pin.Model", "",
          *[f"- {line}" for line in study.derivation], ""]
    if study.convergence:
        md += ["## Chain convergence", "", *[f"- {line}" for line in study.convergence], ""]
    write_text(out / "models.md", "\n".join(md))
    return [out / "models.csv", out / "models.md", *plot_study(study, out)]


# ---------------------------------------------------------------- where each assumption breaks

#: Columns of ``validity.csv``.
VALIDITY_COLUMNS = ("axis", "value", "unit", "model", "finest", "hook_error_peak_m",
                    "hook_error_rms_m", "within_tolerance")
#: Sweep values: start amplitude [rad], rope/hook mass [-], mean wind [m/s], rope length as a
#: fraction of the crane's, hoisting speed in rope lengths per period [-].
SWEEP = {"amplitude": (0.02, 0.05, 0.1, 0.2, 0.4, 0.7),
         "mass_ratio": (0.01, 0.1, 0.3, 1.0, 3.0),
         "wind_speed": (2.0, 5.0, 10.0, 15.0, 20.0),
         "rope_length": (0.2, 0.5, 1.0, 1.5),
         "hoist_speed": (0.01, 0.03, 0.1, 0.3)}
_UNITS = {"amplitude": "rad", "mass_ratio": "-", "wind_speed": "m/s", "rope_length": "m",
          "hoist_speed": "m/s"}
#: Small start swing of the sweeps that are not about amplitude [rad].
SWEEP_ANGLE = 0.05


def isolated_spec(spec: CraneSpec, drag: bool = False) -> CraneSpec:
    """``spec`` without pivot and internal damping and, unless ``drag``, without wind area: the
    crane on which a sweep breaks one assumption at a time."""
    rope = dataclasses.replace(spec.rope, pivot_damping=0.0, internal_damping=0.0,
                               diameter=spec.rope.diameter if drag else 0.0)
    hook = dataclasses.replace(spec.hook, cda=spec.hook.cda if drag else 0.0)
    return dataclasses.replace(spec, name=f"{spec.name}_isolated", rope=rope, hook=hook)


def _variant(spec: CraneSpec, **rope: float) -> Crane:
    changed = dataclasses.replace(spec, rope=dataclasses.replace(spec.rope, **rope))
    return load_urdf_string(to_urdf(changed), f"{spec.name} with {rope}")


def _hoisting_crane(spec: CraneSpec) -> Crane:
    """The single-link crane with a hoist (the whole rope is the hoisted segment)."""
    length = spec.rope.length
    hoist = spec.hoist or HoistSpec(min_length=0.3 * length,
                                    max_length=min(1.2 * length, 0.95 * spec.height),
                                    force_limit=10.0 * spec.hook.mass * 9.81,
                                    speed_limit=length)
    one = dataclasses.replace(spec, hoist=hoist, rope=dataclasses.replace(spec.rope, n_links=1))
    return load_urdf_string(to_urdf(one), f"{spec.name} with a hoist")


def validity_sweep(crane: Crane, duration: float = 30.0, max_links: int = 4,
                   axes: Sequence[str] | None = None, tolerance: float = TOLERANCE_M,
                   progress: Callable[[str], None] | None = None) -> list[dict]:
    """Where each model's assumption breaks: one study per value of each :data:`SWEEP` axis.

    Every axis runs on the crane re-derived from its ``pin.Model`` (:func:`spec_from_crane`)
    with damping and drag taken off (:func:`isolated_spec`; drag stays on the wind axis), so
    only the swept assumption breaks. ``amplitude``: free swing from that angle, still air.
    ``mass_ratio``: that rope/hook mass, free swing from :data:`SWEEP_ANGLE`. ``wind_speed``:
    ``gust`` scenario, mean ``V`` with a ``+V/2`` gust.
    ``rope_length``: re-derived with that fraction of the rope length (same mass per metre).
    ``hoist_speed``: the crane with a hoist (added if it has none) hauling the rope in by up to
    40 % at that many rope lengths per period, from :data:`SWEEP_ANGLE`.

    Returns
    -------
    list of dict
        Keys :data:`VALIDITY_COLUMNS`, one row per axis value and model (the finest included).
    """
    say = progress or (lambda _line: None)
    full = spec_from_crane(crane)
    spec = isolated_spec(full)
    still = load_urdf_string(to_urdf(spec), f"{crane.name} without damping and drag")
    windy = load_urdf_string(to_urdf(isolated_spec(full, drag=True)),
                             f"{crane.name} without damping")
    top = _rope_names(still)[0]
    d = derive(still)
    limit = float(crane.model.upperPositionLimit[crane.q_index(crane.roles.rope_joints[0])])
    rows: list[dict] = []
    for axis in axes or SWEEP:
        if axis not in SWEEP:
            raise SimulationError(f"sweep axis {axis!r}: choose from {', '.join(SWEEP)}")
        for value in SWEEP[axis]:
            if axis == "amplitude":
                if value >= 0.95 * limit:
                    continue
                target, shown = still, value
                plan = make_scenario(target, "free", duration, {top: value})
            elif axis == "mass_ratio":
                target = _variant(spec, mass_per_length=value * spec.hook.mass / spec.rope.length)
                shown = value
                plan = make_scenario(target, "free", duration, {_rope_names(target)[0]:
                                                                SWEEP_ANGLE})
            elif axis == "wind_speed":
                target, shown = windy, value
                plan = make_scenario(target, "gust", duration,
                                     wind=f"gust:{value:g}:+{value / 2:g}:t0=5:rise=4")
            elif axis == "rope_length":
                length = value * spec.rope.length
                if length >= 0.95 * spec.height:
                    continue
                variant = spec if spec.hoist is None else dataclasses.replace(
                    spec, hoist=dataclasses.replace(spec.hoist, min_length=0.2 * length,
                                                    max_length=min(1.5 * length,
                                                                   0.95 * spec.height)))
                target, shown = _variant(variant, length=length), length
                plan = make_scenario(target, "free", duration, {_rope_names(target)[0]:
                                                                SWEEP_ANGLE})
            else:
                target = _hoisting_crane(spec)
                shown = value * d.hook_distance / d.period
                plan = _hoist_scenario(target, duration, shown)
            result = model_study(target, plan, max_links=max_links)
            finest = result.finest
            for r in result.rows:
                rows.append({"axis": axis, "value": float(shown), "unit": _UNITS[axis],
                             "model": r["model"], "finest": finest,
                             "hook_error_peak_m": r["hook_error_peak_m"],
                             "hook_error_rms_m": r["hook_error_rms_m"],
                             "within_tolerance": bool(r["hook_error_peak_m"] <= tolerance)})
            say(f"{axis:<12} {shown:8.4g} {_UNITS[axis]:<4} finest {finest}: " + ", ".join(
                f"{r['model']} {r['hook_error_peak_m']:.3g}" for r in result.rows[:-1]))
    return rows


def _hoist_scenario(crane: Crane, duration: float, speed: float) -> Scenario:
    """Free swing from :data:`SWEEP_ANGLE` while hauling in at ``speed`` [m/s] (≤ 40 %)."""
    plan = make_scenario(crane, "free", duration, {_rope_names(crane)[0]: SWEEP_ANGLE})
    hoist = crane.roles.joints["hoist"]
    r0 = float(crane.q0[crane.q_index(hoist)])
    dt = plan.drive.control_dt
    travel = -min(0.4 * r0, r0 - 1.05 * float(crane.model.lowerPositionLimit[
        crane.q_index(hoist)]))
    ramp = max(dt, min(1.0, 0.1 * duration))
    moves = {"hoist": _move(duration, travel, speed, ramp, dt, dt)}
    plan.drive = _drive_from_segments(plan.drive.axes, moves, dt)
    return plan


def validity_map(rows: list[dict], tolerance: float = TOLERANCE_M) -> list[str]:
    """Sentences "model X is within 1 cm of the finest model for …", one per model."""
    models = [m for m in dict.fromkeys(r["model"] for r in rows)
              if any(r["model"] == m and r["model"] != r["finest"] for r in rows)]
    out = []
    for model in models:
        parts = []
        for axis in dict.fromkeys(r["axis"] for r in rows):
            sel = [r for r in rows if r["axis"] == axis and r["model"] == model]
            if not sel:
                continue
            values = [r["value"] for r in sel]
            ok = [r["within_tolerance"] for r in sel]
            unit = sel[0]["unit"]
            unit = "" if unit == "-" else f" {unit}"
            name = axis.replace("_", " ")
            if all(ok):
                parts.append(f"{name} ≤ {max(values):.3g}{unit} (all tested)")
            elif not any(ok):
                parts.append(f"no tested {name} (from {min(values):.3g}{unit})")
            elif ok == sorted(ok, reverse=True):
                parts.append(f"{name} ≤ {values[sum(ok) - 1]:.3g}{unit}")
            elif ok == sorted(ok):
                parts.append(f"{name} ≥ {values[len(ok) - sum(ok)]:.3g}{unit}")
            else:
                parts.append(f"{name} in {{" + ", ".join(
                    f"{v:.3g}" for v, k in zip(values, ok) if k) + f"}}{unit}")
        out.append(f"`{model}` is within {tolerance * 100:g} cm of the finest model for "
                   + "; ".join(parts) + ".")
    return out


def write_validity(rows: list[dict], out) -> list:
    """``validity.csv`` and ``validity.md`` (the map and the table) in ``out``."""
    import csv
    from pathlib import Path

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "validity.csv", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(VALIDITY_COLUMNS))
        writer.writeheader()
        writer.writerows(rows)
    lines = ["# Where each model's assumption breaks", "",
             f"Peak hook distance from the finest model ≤ {TOLERANCE_M * 100:g} cm:", "",
             *[f"- {s}" for s in validity_map(rows)], "",
             "| axis | value | model | finest | hook error peak [m] | within |",
             "|---|---|---|---|---|---|",
             *[f"| {r['axis']} | {r['value']:.4g} {r['unit']} | {r['model']} | {r['finest']} | "
               f"{r['hook_error_peak_m']:.3g} | {'yes' if r['within_tolerance'] else 'no'} |"
               for r in rows], ""]
    write_text(out / "validity.md", "\n".join(lines))
    return [out / "validity.csv", out / "validity.md"]
