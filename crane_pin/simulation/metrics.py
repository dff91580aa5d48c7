"""Closed-loop metrics of a crane run: sway about the drag equilibrium, arrival, hook error.

Under wind the hook hangs at a drag angle; that angle is not sway. The quasi-static equilibrium of
the suspended body (rope and hook, taken as rigid) in the horizontal relative wind
``w_rel = w - v_s`` (``v_s`` the suspension point's velocity) balances the moments about the
suspension point::

    tan θ_qs = k |w_rel| w_rel,     k = ρ/2 Σ_b (C_D A)_b d_b / (g Σ_i m_i d_i)        (per plane)

with ``d`` the depth of a drag point or centre of mass below the suspension point in the hanging
configuration. The two quantities get two names: ``sway_angle_*`` is the raw rope angle ``θ`` from
vertical, ``sway_about_equilibrium_*`` is ``θ - θ_qs``, the oscillation about that equilibrium. The
older keys stay, with the meaning they had here: ``sway_peak_rad``, ``sway_rms_rad`` and
``residual_sway_rad`` are the sway about the equilibrium, ``sway_raw_*`` the raw angle (in
:meth:`Trajectory.metrics` the old ``sway_peak_rad``, ``sway_rms_rad`` are the raw angle).

:func:`closed_loop_metrics` returns them typed (:class:`ClosedLoopStats`, the controller's own
figures as a :class:`ControllerSummary`); ``closed_loop_stats`` returns the keys the
``crane-pin simulate --stats`` JSON holds (:meth:`ClosedLoopStats.to_dict`):
``controller``, ``solve_time_ms`` (``median``, ``p99``, ``max``), ``solves``, ``fallbacks``
(of which ``late_solves`` missed the deadline), ``backup_qp_calls``, ``constraint_violations``,
``sway_about_equilibrium_peak_rad``, ``sway_about_equilibrium_rms_rad``,
``residual_sway_about_equilibrium_rad``, ``sway_angle_peak_rad``, ``sway_angle_rms_rad``,
``hook_error_rms_m``, ``arrival_time_s`` and a few more (see the function).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from crane_pin import laws
from crane_pin.dynamics.drag import AIR_DENSITY
from crane_pin.exceptions import ControllerError, TrajectoryError
from crane_pin.model.crane import Crane
from crane_pin.simulation.trajectory import Trajectory

#: Relative slack on the limits before a sample counts as a constraint violation.
LIMIT_SLACK = 1e-3


def drag_equilibrium_gain(crane: Crane, rho: float = AIR_DENSITY) -> float:
    """``k`` [s²/m²] of ``tan θ_qs = k |w_rel| w_rel`` for the crane hanging at ``crane.q0``.

    ``k = ρ/2 Σ_b (C_D A)_b d_b / (g Σ_i m_i d_i)`` over the drag bodies and the bodies below the
    suspension joint (rigid-pendulum moment balance about the suspension point,
    :meth:`crane_pin.model.Crane.pendulum_moments`): the drag moment of the law
    (:func:`crane_pin.laws.drag_force`) at a relative speed of 1 m/s over the gravity moment.
    """
    moments = crane.pendulum_moments()
    if moments.first <= 0:
        raise TrajectoryError(f"crane '{crane.name}': no mass hangs below the suspension point")
    unit_moment = float(laws.drag_force(moments.drag, np.ones(1), rho, laws.NUMPY)[0])
    return unit_moment / (crane.gravity * moments.first)


def quasi_static_angles(crane: Crane, traj: Trajectory, rho: float = AIR_DENSITY) -> np.ndarray:
    """Drag equilibrium angles ``θ_qs`` (n, 2) [rad] at the recorded wind and axis speeds.

    ``w_rel = wind - (v_gantry, v_trolley)``; ``θ_qs = atan(k |w_rel| w_rel)`` per plane.
    """
    k = drag_equilibrium_gain(crane, rho)
    v_s = np.zeros((len(traj), 2))
    for col, role in enumerate(("gantry", "trolley")):
        if role in crane.roles.joints:
            v_s[:, col] = traj.v[:, crane.v_index(crane.roles.joints[role])]
    rel = traj.wind - v_s
    return np.arctan(k * np.linalg.norm(rel, axis=1, keepdims=True) * rel)


def arrival_time(t: np.ndarray, error: np.ndarray, tolerance: float) -> float:
    """First time after which ``error`` stays ``<= tolerance``; ``inf`` if it never does."""
    outside = np.flatnonzero(error > tolerance)
    if len(outside) == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return math.inf
    return float(t[outside[-1] + 1])


def constraint_violations(crane: Crane, traj: Trajectory) -> dict[str, int]:
    """Samples beyond the travel, speed (URDF velocity limits) and force limits of the axes."""
    model = crane.model
    axes = [crane.v_index(j) for j in crane.roles.joints.values()]
    qi = [crane.q_index(j) for j in crane.roles.joints.values()]
    lo, hi = model.lowerPositionLimit[qi], model.upperPositionLimit[qi]
    span = np.maximum(hi - lo, 1e-9)
    vmax = model.velocityLimit[axes]
    fmax = crane.force_limits
    q, v, u = traj.q[:, qi], traj.v[:, axes], traj.u
    return {
        "travel": int(np.sum(np.any((q < lo - LIMIT_SLACK * span) | (q > hi + LIMIT_SLACK * span),
                                    axis=1))),
        "speed": int(np.sum(np.any(np.abs(v) > vmax * (1 + LIMIT_SLACK), axis=1))),
        "force": int(np.sum(np.any(np.abs(u) > fmax * (1 + 1e-9), axis=1))),
    }


@dataclass(frozen=True)
class SolveTimes:
    """Percentiles [ms] of a controller's warm solves (:func:`solve_time_percentiles`)."""

    median: float
    p99: float
    max: float

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str) -> SolveTimes:
        """Read ``{"median", "p99", "max"}``; a missing or non-numeric entry raises
        :class:`ControllerError` naming ``where``."""
        if not isinstance(data, Mapping):
            raise ControllerError(f"{where}: expected {{median, p99, max}} [ms], got {data!r}")
        values = {}
        for key in ("median", "p99", "max"):
            value = data.get(key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ControllerError(f"{where}.{key}: expected a number [ms], got {value!r}")
            values[key] = float(value)
        return cls(**values)

    def to_dict(self) -> dict[str, float]:
        return {"median": self.median, "p99": self.p99, "max": self.max}


#: Keys of a controller summary that :class:`ControllerSummary` reads into fields.
_SUMMARY_FIELDS = ("controller", "solves", "fallbacks", "solve_time_ms", "solve_cpu_ms", "late",
                   "backup_qp_calls")


@dataclass(frozen=True)
class ControllerSummary:
    """A controller's ``summary()`` (the ``Trajectory.info["controller_stats"]`` dict), typed.

    Attributes
    ----------
    controller : str
        The controller's name.
    solves : int
        Control laws evaluated (solves of an MPC).
    fallbacks : int
        Steps that applied a fallback instead of a fresh solve.
    solve_time_ms, solve_cpu_ms : SolveTimes or None
        Wall and CPU percentiles [ms] of the warm solves; ``None`` if not timed.
    late : int or None
        Solves rejected for missing the deadline (counted in ``fallbacks`` too); ``None`` for a
        controller without a deadline.
    backup_qp_calls : int or None
        Steps whose QP went to the backup solver; ``None`` for a controller without a QP.
    extra : dict
        Every other key of the summary (the MPC's ``records``, ``nmpc``, ``wind_forecast``...).
    """

    controller: str
    solves: int
    fallbacks: int = 0
    solve_time_ms: SolveTimes | None = None
    solve_cpu_ms: SolveTimes | None = None
    late: int | None = None
    backup_qp_calls: int | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ControllerSummary:
        """Read a ``summary()`` dict; a missing ``controller`` or ``solves``, or a count that is
        not an integer >= 0, raises :class:`ControllerError` naming the key (no silent 0)."""
        if not isinstance(data, Mapping):
            raise ControllerError(f"controller summary: expected a dict, got {data!r}")
        name = data.get("controller")
        if not isinstance(name, str):
            raise ControllerError(f"controller summary: 'controller' must be a name, got "
                                  f"{name!r}")
        counts: dict[str, int | None] = {}
        for key in ("solves", "fallbacks", "late", "backup_qp_calls"):
            value = data.get(key)
            if value is None and key != "solves":
                counts[key] = None
                continue
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise ControllerError(f"controller summary of {name!r}: {key!r} must be an "
                                      f"integer >= 0, got {value!r}")
            counts[key] = int(value)
        times = {key: None if data.get(key) is None else SolveTimes.from_dict(
            data[key], f"controller summary of {name!r}: {key}")
            for key in ("solve_time_ms", "solve_cpu_ms")}
        return cls(controller=name, solves=counts["solves"], fallbacks=counts["fallbacks"] or 0,
                   late=counts["late"], backup_qp_calls=counts["backup_qp_calls"], **times,
                   extra={k: v for k, v in data.items() if k not in _SUMMARY_FIELDS})

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: ``controller, solves, fallbacks, solve_time_ms, solve_cpu_ms``, then
        ``late`` and ``backup_qp_calls`` where the controller has them, then :attr:`extra`."""
        out: dict[str, Any] = {"controller": self.controller, "solves": self.solves,
                               "fallbacks": self.fallbacks}
        for key in ("solve_time_ms", "solve_cpu_ms"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value.to_dict()
        for key in ("late", "backup_qp_calls"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return {**out, **self.extra}


@dataclass(frozen=True)
class ClosedLoopStats:
    """Metrics of one closed-loop run (:func:`closed_loop_stats` gives them as its JSON dict).

    Attributes
    ----------
    controller : str
    summary : ControllerSummary or None
        The controller's own statistics; ``None`` if it has no ``summary()`` (then it reports
        no solves, fallbacks or solve times).
    violations : dict
        Samples beyond the ``travel``, ``speed`` and ``force`` limits.
    sway_about_equilibrium_peak_rad, sway_about_equilibrium_rms_rad : float
        ``|θ − θ_qs|`` over the run [rad].
    residual_sway_about_equilibrium_rad : float
        max ``|θ − θ_qs|`` after arrival [rad].
    sway_angle_peak_rad, sway_angle_rms_rad : float
        Raw angle ``|θ|`` from vertical over the run [rad].
    residual_sway_about_mean_rad : float
        max ``|θ − mean θ|`` after arrival [rad] (as in :meth:`Trajectory.metrics`).
    residual_sway_raw_rad : float
        max ``||θ| − mean |θ||`` after arrival [rad].
    hook_error_rms_m, hook_error_max_m : float
        Horizontal hook − target after arrival [m].
    arrival_time_s : float or None
        ``None`` if the hook never arrives.
    window_start_s : float
        Start of the after-arrival window [s].
    drag_angle_mean_rad : float
        Mean drag equilibrium angle ``|θ_qs|`` [rad].
    tolerance_m : float
        Arrival tolerance [m].
    """

    controller: str
    summary: ControllerSummary | None
    violations: dict[str, int]
    sway_about_equilibrium_peak_rad: float
    sway_about_equilibrium_rms_rad: float
    residual_sway_about_equilibrium_rad: float
    sway_angle_peak_rad: float
    sway_angle_rms_rad: float
    residual_sway_about_mean_rad: float
    residual_sway_raw_rad: float
    hook_error_rms_m: float
    hook_error_max_m: float
    arrival_time_s: float | None
    window_start_s: float
    drag_angle_mean_rad: float
    tolerance_m: float

    @property
    def constraint_violations(self) -> int:
        """Samples beyond any limit."""
        return int(sum(self.violations.values()))

    def to_dict(self) -> dict[str, Any]:
        """The ``crane-pin simulate --stats`` JSON: every key it ever had, in its order, with the
        old names (``sway_peak_rad``, ``sway_rms_rad``, ``residual_sway_rad`` = about the
        equilibrium; ``sway_raw_*`` = the raw angle) beside the new ones. A controller without
        a summary reports 0 solves, fallbacks and solve times; one without a deadline or a QP
        0 ``late_solves`` and ``backup_qp_calls``."""
        s = self.summary
        times = s.solve_time_ms if s is not None and s.solve_time_ms is not None else SolveTimes(
            0.0, 0.0, 0.0)
        return {
            "controller": self.controller,
            "solve_time_ms": times.to_dict(),
            "solves": s.solves if s is not None else 0,
            "fallbacks": s.fallbacks if s is not None else 0,
            "late_solves": s.late or 0 if s is not None else 0,
            "backup_qp_calls": s.backup_qp_calls or 0 if s is not None else 0,
            "constraint_violations": self.constraint_violations,
            "violations": dict(self.violations),
            "sway_peak_rad": self.sway_about_equilibrium_peak_rad,
            "sway_rms_rad": self.sway_about_equilibrium_rms_rad,
            "residual_sway_rad": self.residual_sway_about_equilibrium_rad,
            "hook_error_rms_m": self.hook_error_rms_m,
            "hook_error_max_m": self.hook_error_max_m,
            "arrival_time_s": self.arrival_time_s,
            "window_start_s": self.window_start_s,
            "sway_raw_peak_rad": self.sway_angle_peak_rad,
            "sway_raw_rms_rad": self.sway_angle_rms_rad,
            "residual_sway_raw_rad": self.residual_sway_raw_rad,
            "drag_angle_mean_rad": self.drag_angle_mean_rad,
            "tolerance_m": self.tolerance_m,
            "sway_about_equilibrium_peak_rad": self.sway_about_equilibrium_peak_rad,
            "sway_about_equilibrium_rms_rad": self.sway_about_equilibrium_rms_rad,
            "residual_sway_about_equilibrium_rad": self.residual_sway_about_equilibrium_rad,
            "sway_angle_peak_rad": self.sway_angle_peak_rad,
            "sway_angle_rms_rad": self.sway_angle_rms_rad,
            "residual_sway_about_mean_rad": self.residual_sway_about_mean_rad,
        }


def closed_loop_stats(traj: Trajectory, crane: Crane, target: np.ndarray, *,
                      tolerance: float | None = None, settle_from: float | None = None,
                      rho: float = AIR_DENSITY, controller: str | None = None) -> dict:
    """Metrics of one closed-loop run, as a JSON-ready dict: ``closed_loop_metrics(...).to_dict()``
    (:meth:`ClosedLoopStats.to_dict` lists the keys; the parameters are those of
    :func:`closed_loop_metrics`)."""
    return closed_loop_metrics(traj, crane, target, tolerance=tolerance, settle_from=settle_from,
                               rho=rho, controller=controller).to_dict()


def closed_loop_metrics(traj: Trajectory, crane: Crane, target: np.ndarray, *,
                        tolerance: float | None = None, settle_from: float | None = None,
                        rho: float = AIR_DENSITY,
                        controller: str | None = None) -> ClosedLoopStats:
    """Metrics of one closed-loop run.

    Parameters
    ----------
    traj : Trajectory
    crane : Crane
    target : array_like
        Hook target ``(x, y)`` [m] in the world frame.
    tolerance : float, optional
        Arrival tolerance on the horizontal hook error [m]; default
        ``max(0.02 × move distance, 0.01 × rope length)``.
    settle_from : float, optional
        Start [s] of the "after arrival" window when the hook never arrives (e.g. the planned end
        of the move); default the last quarter of the run.
    rho : float
        Air density [kg/m³] of the equilibrium angle.
    controller : str, optional
        Name to report; default the name in the controller's summary
        (``traj.info["controller_stats"]``), else ``traj.info["controller"]``.

    Raises
    ------
    TrajectoryError
        A target that is not two finite numbers.
    ControllerError
        A controller summary without ``controller`` or ``solves`` or with a malformed count.
    """
    target = np.asarray(target, dtype=float).ravel()
    if target.size != 2 or not np.all(np.isfinite(target)):
        raise TrajectoryError(f"target must be two finite numbers (x, y) [m], got {target}")
    hook_err = np.linalg.norm(traj.hook[:, :2] - target, axis=1)
    if tolerance is None:
        move = float(np.linalg.norm(traj.hook[0, :2] - target))
        tolerance = max(0.02 * move, 0.01 * crane.rope_length(crane.q0))
    arrived = arrival_time(traj.t, hook_err, tolerance)
    if math.isfinite(arrived):
        start = arrived
    elif settle_from is not None:
        start = float(settle_from)
    else:
        start = float(traj.t[0] + 0.75 * traj.duration)
    window = traj.t >= start - 1e-9
    if not window.any():
        window = traj.t >= traj.t[-1]
    qs = quasi_static_angles(crane, traj, rho)
    window_start = float(traj.t[window][0])
    sway = traj.metrics(window_start, equilibrium=qs)
    raw = np.hypot(*traj.sway.T)
    info = traj.info.get("controller_stats")
    summary = ControllerSummary.from_dict(info) if info else None
    name = controller or (summary.controller if summary is not None
                          else str(traj.info.get("controller", "?")))
    return ClosedLoopStats(
        controller=name, summary=summary, violations=constraint_violations(crane, traj),
        **{k: sway[k] for k in ("sway_about_equilibrium_peak_rad",
                                "sway_about_equilibrium_rms_rad",
                                "residual_sway_about_equilibrium_rad", "sway_angle_peak_rad",
                                "sway_angle_rms_rad", "residual_sway_about_mean_rad")},
        residual_sway_raw_rad=float(np.max(np.abs(raw[window] - raw[window].mean()))),
        hook_error_rms_m=float(np.sqrt(np.mean(hook_err[window] ** 2))),
        hook_error_max_m=float(hook_err[window].max()),
        arrival_time_s=arrived if math.isfinite(arrived) else None,
        window_start_s=window_start, drag_angle_mean_rad=float(np.hypot(*qs.mean(axis=0))),
        tolerance_m=float(tolerance))


def solve_time_percentiles(values_ms: ArrayLike) -> dict[str, float]:
    """``median``, ``p99``, ``max`` [ms] of the warm solves: all but the cold first one.

    The rule of the controllers' ``solve_time_ms`` summaries (the ``--stats`` JSON and the
    tables); the solve-time plot takes its median from here, so the two agree.
    """
    ms = np.asarray(values_ms, dtype=float).ravel()
    warm = ms[1:] if len(ms) > 1 else (ms if len(ms) else np.zeros(1))
    return {"median": float(np.median(warm)), "p99": float(np.percentile(warm, 99)),
            "max": float(warm.max())}


def format_table(rows: list[dict]) -> str:
    """Plain-text comparison table of :func:`closed_loop_stats` dicts (one row per run); the
    sway columns are the sway about the drag equilibrium (``sway_about_equilibrium_*``), as
    the last line says."""
    head = (f"{'controller':<16}{'sway pk':>9}{'sway rms':>9}{'resid':>8}{'hook rms':>9}"
            f"{'arrive':>8}{'med ms':>8}{'p99 ms':>8}{'max ms':>8}{'fallb':>6}{'viol':>5}")
    units = (f"{'':<16}{'[mrad]':>9}{'[mrad]':>9}{'[mrad]':>8}{'[m]':>9}{'[s]':>8}"
             f"{'':>8}{'':>8}{'':>8}{'':>6}{'':>5}")
    lines = [head, units]
    for r in rows:
        arr = "never" if r["arrival_time_s"] is None else f"{r['arrival_time_s']:.1f}"
        st = r["solve_time_ms"]
        lines.append(
            f"{r['controller']:<16}{1e3 * r['sway_peak_rad']:>9.1f}{1e3 * r['sway_rms_rad']:>9.1f}"
            f"{1e3 * r['residual_sway_rad']:>8.1f}{r['hook_error_rms_m']:>9.3f}{arr:>8}"
            f"{st['median']:>8.2f}{st['p99']:>8.2f}{st['max']:>8.2f}{r['fallbacks']:>6d}"
            f"{r['constraint_violations']:>5d}")
    lines.append("sway: about the drag equilibrium (sway_about_equilibrium_*), not the raw angle "
                 "from vertical; solve times: warm solves")
    return "\n".join(lines)
