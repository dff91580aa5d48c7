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

``closed_loop_stats`` returns the keys the ``crane-pin simulate --stats`` JSON holds:
``controller``, ``solve_time_ms`` (``median``, ``p99``, ``max``), ``solves``, ``fallbacks``
(of which ``late_solves`` missed the deadline), ``backup_qp_calls``, ``constraint_violations``,
``sway_about_equilibrium_peak_rad``, ``sway_about_equilibrium_rms_rad``,
``residual_sway_about_equilibrium_rad``, ``sway_angle_peak_rad``, ``sway_angle_rms_rad``,
``hook_error_rms_m``, ``arrival_time_s`` and a few more (see the function).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from crane_pin.dynamics.drag import AIR_DENSITY
from crane_pin.exceptions import TrajectoryError
from crane_pin.model.crane import Crane
from crane_pin.simulation.trajectory import Trajectory

#: Relative slack on the limits before a sample counts as a constraint violation.
LIMIT_SLACK = 1e-3


def drag_equilibrium_gain(crane: Crane, rho: float = AIR_DENSITY) -> float:
    """``k`` [s²/m²] of ``tan θ_qs = k |w_rel| w_rel`` for the crane hanging at ``crane.q0``.

    ``k = ρ/2 Σ_b (C_D A)_b d_b / (g Σ_i m_i d_i)`` over the drag bodies and the bodies below the
    suspension joint (rigid-pendulum moment balance about the suspension point,
    :meth:`crane_pin.model.Crane.pendulum_moments`).
    """
    moments = crane.pendulum_moments()
    if moments.first <= 0:
        raise TrajectoryError(f"crane '{crane.name}': no mass hangs below the suspension point")
    return 0.5 * rho * moments.drag / (crane.gravity * moments.first)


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


def closed_loop_stats(traj: Trajectory, crane: Crane, target: np.ndarray, *,
                      tolerance: float | None = None, settle_from: float | None = None,
                      rho: float = AIR_DENSITY, controller: str | None = None) -> dict:
    """Metrics of one closed-loop run, as a JSON-ready dict.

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
        Name to report; default ``traj.info["controller_stats"]["controller"]``.

    Returns
    -------
    dict
        ``controller``; ``solve_time_ms`` {``median``, ``p99``, ``max``}, ``solves``,
        ``fallbacks`` (from the controller's ``summary()``); ``constraint_violations`` (samples
        beyond travel/speed/force limits) and ``violations`` per kind;
        ``sway_about_equilibrium_peak_rad``, ``sway_about_equilibrium_rms_rad`` (|θ − θ_qs| over
        the run [rad]) and ``residual_sway_about_equilibrium_rad`` (max |θ − θ_qs| after
        arrival), also under their old names ``sway_peak_rad``, ``sway_rms_rad``,
        ``residual_sway_rad``; ``sway_angle_peak_rad``, ``sway_angle_rms_rad`` (raw angle |θ|
        from vertical over the run, also as ``sway_raw_peak_rad``, ``sway_raw_rms_rad``),
        ``residual_sway_about_mean_rad`` (max |θ − mean θ| after arrival, as in
        :meth:`Trajectory.metrics`) and ``residual_sway_raw_rad`` (max ||θ| − mean |θ|| after
        arrival); ``hook_error_rms_m``, ``hook_error_max_m`` (horizontal hook − target after
        arrival); ``arrival_time_s`` (``None`` if never); ``window_start_s``;
        ``drag_angle_mean_rad``; ``tolerance_m``.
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
    cstats = dict(traj.info.get("controller_stats") or {})
    times = cstats.get("solve_time_ms") or {"median": 0.0, "p99": 0.0, "max": 0.0}
    viol = constraint_violations(crane, traj)
    return {
        "controller": controller or cstats.get("controller", traj.info.get("controller", "?")),
        "solve_time_ms": {k: float(times.get(k, 0.0)) for k in ("median", "p99", "max")},
        "solves": int(cstats.get("solves", 0)),
        "fallbacks": int(cstats.get("fallbacks", 0)),
        "late_solves": int(cstats.get("late", 0)),
        "backup_qp_calls": int(cstats.get("backup_qp_calls", 0)),
        "constraint_violations": int(sum(viol.values())),
        "violations": viol,
        "sway_peak_rad": sway["sway_about_equilibrium_peak_rad"],
        "sway_rms_rad": sway["sway_about_equilibrium_rms_rad"],
        "residual_sway_rad": sway["residual_sway_about_equilibrium_rad"],
        "hook_error_rms_m": float(np.sqrt(np.mean(hook_err[window] ** 2))),
        "hook_error_max_m": float(hook_err[window].max()),
        "arrival_time_s": arrived if math.isfinite(arrived) else None,
        "window_start_s": window_start,
        "sway_raw_peak_rad": sway["sway_angle_peak_rad"],
        "sway_raw_rms_rad": sway["sway_angle_rms_rad"],
        "residual_sway_raw_rad": float(np.max(np.abs(raw[window] - raw[window].mean()))),
        "drag_angle_mean_rad": float(np.hypot(*qs.mean(axis=0))),
        "tolerance_m": float(tolerance),
        **{k: sway[k] for k in ("sway_about_equilibrium_peak_rad",
                                "sway_about_equilibrium_rms_rad",
                                "residual_sway_about_equilibrium_rad", "sway_angle_peak_rad",
                                "sway_angle_rms_rad", "residual_sway_about_mean_rad")},
    }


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
