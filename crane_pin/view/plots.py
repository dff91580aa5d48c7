"""Report plots of one or several runs on shared axes (matplotlib, PNG and SVG).

Figures: rope angles from vertical (with each run's drag equilibrium when the crane is given:
the sway is about it), hook path seen from above, travel-axis motion and motor inputs, wind
at the hook against its forecast, and controller solve time per step. They are plain
``matplotlib.figure.Figure`` objects (no pyplot), so writing them never touches the caller's
backend or open windows.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from crane_pin.exceptions import TrajectoryError
from crane_pin.io import atomic_path
from crane_pin.model.crane import Crane
from crane_pin.model.roles import DEFAULT_ROLES
from crane_pin.simulation.metrics import quasi_static_angles, solve_time_percentiles
from crane_pin.simulation.trajectory import Trajectory

FORMATS = ("png", "svg")


def _runs(trajs: Trajectory | Sequence[Trajectory],
          labels: Sequence[str] | None) -> list[tuple[Trajectory, str]]:
    trajs = [trajs] if isinstance(trajs, Trajectory) else list(trajs)
    if not trajs:
        raise TrajectoryError("no trajectories to plot")
    if labels is None:
        labels = [str(tr.info.get("controller", f"run {i + 1}")).split("(")[0]
                  for i, tr in enumerate(trajs)]
    if len(labels) != len(trajs):
        raise TrajectoryError(f"{len(labels)} labels for {len(trajs)} trajectories")
    return list(zip(trajs, labels))


def solve_times(traj: Trajectory) -> tuple[np.ndarray, np.ndarray] | None:
    """Controller step times [s] and wall time per solve [ms], if the run recorded them.

    Read from ``info["controller_stats"]["records"]`` (``mpc.nmpc.stats.RunStats.to_list()``: dicts
    with ``wall_ms``; solve ``k`` ran at ``t0 + k·info["control_dt"]``) or ``info["solve_ms"]``.
    """
    stats = traj.info.get("controller_stats") or {}
    if isinstance(stats, dict) and stats.get("records"):
        ms = np.array([float(r["wall_ms"]) for r in stats["records"]])
    elif traj.info.get("solve_ms"):
        ms = np.asarray(traj.info["solve_ms"], dtype=float)
    else:
        return None
    # a run without a controller records control_dt = None: its rows are its steps
    step = float(traj.info.get("control_dt") or traj.info.get("dt") or 1.0)
    return traj.t[0] + step * np.arange(len(ms)), ms


#: Smallest data range [unit of the axis] a panel shows as a trend; below it the panel is drawn
#: flat (round-off like 1e-12 rad is not a signal). Relative part: of the largest value.
FLAT_TOLERANCE = {"deg": 1e-4, "m": 1e-6, "N": 1e-3, "m/s": 1e-6}
FLAT_RELATIVE = 1e-9


def _legend_outside(ax, **kw) -> None:
    """Legend to the right of the axes, never over the data."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
                  fontsize="small", **kw)


def flatten_negligible(ax, values: Sequence[np.ndarray], unit: str) -> bool:
    """Draw ``ax`` flat when its data range is below :data:`FLAT_TOLERANCE` of ``unit``.

    The y range becomes ± the tolerance about the (rounded) mean, with no offset notation and a
    note "constant within …", so round-off is not magnified into a trend. Returns whether the
    panel was flattened.
    """
    data = np.concatenate([np.ravel(v) for v in values]) if values else np.zeros(0)
    data = data[np.isfinite(data)]
    if not len(data):
        return False
    tol = max(FLAT_TOLERANCE[unit], FLAT_RELATIVE * float(np.max(np.abs(data))))
    if float(np.ptp(data)) >= tol:
        return False
    centre = round(float(np.mean(data)) / tol) * tol
    ax.set_ylim(centre - 10 * tol, centre + 10 * tol)
    ax.ticklabel_format(axis="y", style="plain", useOffset=False)
    ax.text(0.5, 0.9, f"constant within {tol:g} {unit}", transform=ax.transAxes,
            ha="center", va="top", color="0.4", fontsize="small")
    return True


def sway_figure(runs: list[tuple[Trajectory, str]],
                equilibria: Sequence[np.ndarray | None] | None = None) -> Figure:
    """Rope angles from vertical in the x–z and y–z planes [deg] against time [s].

    ``equilibria`` (one ``(n, 2)`` array [rad] or ``None`` per run, e.g.
    :func:`crane_pin.simulation.metrics.quasi_static_angles`) adds each run's drag equilibrium
    dashed in its colour: the sway about the equilibrium is the distance between the two lines.
    """
    equilibria = list(equilibria) if equilibria is not None else [None] * len(runs)
    fig = Figure(figsize=(9, 5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for (tr, label), eq in zip(runs, equilibria):
        for i, ax in enumerate(axes):
            (line,) = ax.plot(tr.t, np.degrees(tr.sway[:, i]), label=label)
            if eq is not None:
                ax.plot(tr.t, np.degrees(np.asarray(eq)[:, i]), "--", lw=0.9,
                        color=line.get_color(), label=f"{label} drag equilibrium")
    for i, (ax, plane) in enumerate(zip(axes, ("x", "y"))):
        ax.set_ylabel(f"angle from vertical θ_{plane} [deg]")
        ax.grid(alpha=0.3)
        flatten_negligible(ax, [np.degrees(tr.sway[:, i]) for tr, _ in runs]
                           + [np.degrees(np.asarray(e)[:, i]) for e in equilibria
                              if e is not None], "deg")
    axes[-1].set_xlabel("t [s]")
    _legend_outside(axes[0])
    fig.suptitle("Rope angle from vertical" + (" (dashed: drag equilibrium)"
                                               if any(e is not None for e in equilibria) else ""))
    return fig


def hook_path_figure(runs: list[tuple[Trajectory, str]], target=None) -> Figure:
    """Hook path seen from above, y [m] against x [m], equal axes; start ○, end ●, target ✕."""
    fig = Figure(figsize=(7.5, 6), layout="constrained")
    ax = fig.subplots()
    for tr, label in runs:
        (line,) = ax.plot(tr.hook[:, 0], tr.hook[:, 1], label=label)
        ax.plot(*tr.hook[0, :2], "o", mfc="none", color=line.get_color())
        ax.plot(*tr.hook[-1, :2], "o", color=line.get_color())
    if target is not None:
        ax.plot(target[0], target[1], "x", color="k", ms=10, label="target")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (rails) [m]")
    ax.set_ylabel("y (bridge) [m]")
    ax.grid(alpha=0.3)
    _legend_outside(ax)
    ax.set_title("Hook path from above")
    return fig


def motion_figure(runs: list[tuple[Trajectory, str]]) -> Figure:
    """Travel-axis positions [m] and motor forces [N] per actuator against time [s]."""
    roles = [r for r in ("gantry", "trolley", "hoist") if any(r in tr.actuators for tr, _ in runs)]
    fig = Figure(figsize=(4 * len(roles) + 1.5, 5), layout="constrained")
    axes = fig.subplots(2, len(roles), sharex=True, squeeze=False)
    for col, role in enumerate(roles):
        positions, forces = [], []
        for tr, label in runs:
            if role not in tr.actuators:
                continue
            joint = DEFAULT_ROLES[role]
            if joint in tr.joint_names:
                positions.append(tr.joint(joint)[0])
                axes[0, col].plot(tr.t, positions[-1], label=label)
            forces.append(tr.u[:, tr.actuators.index(role)])
            axes[1, col].step(tr.t, forces[-1], where="post", label=label)
        axes[0, col].set_title(role)
        axes[0, col].set_ylabel("position [m]")
        axes[1, col].set_ylabel("force [N]")
        axes[1, col].set_xlabel("t [s]")
        flatten_negligible(axes[0, col], positions, "m")
        flatten_negligible(axes[1, col], forces, "N")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    _legend_outside(axes[0, -1])
    fig.suptitle("Travel motion and motor inputs")
    return fig


def _forecast(tr: Trajectory, given) -> tuple[np.ndarray, np.ndarray] | None:
    if given is not None:
        return np.asarray(given[0], float), np.asarray(given[1], float).reshape(-1, 2)
    fc = tr.info.get("wind_forecast")
    if isinstance(fc, dict) and fc.get("t") and "wind" in fc:
        return np.asarray(fc["t"], float), np.asarray(fc["wind"], float).reshape(-1, 2)
    return None


def wind_figure(runs: list[tuple[Trajectory, str]], forecasts=None) -> Figure:
    """Wind at the hook (solid) and its forecast (dashed), x and y components [m/s].

    One line per distinct series: runs that felt the same wind (the same samples within
    :data:`FLAT_TOLERANCE`) share one solid line, labelled with all their names.
    """
    forecasts = list(forecasts) if forecasts is not None else [None] * len(runs)
    winds: list[tuple[np.ndarray, np.ndarray, list[str]]] = []
    for tr, label in runs:
        for t, w, names in winds:
            if (len(t) == len(tr.t) and np.allclose(t, tr.t)
                    and np.allclose(w, tr.wind, rtol=0.0, atol=FLAT_TOLERANCE["m/s"])):
                names.append(label)
                break
        else:
            winds.append((tr.t, tr.wind, [label]))
    fig = Figure(figsize=(9, 5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for i, ax in enumerate(axes):
        for t, w, names in winds:
            ax.plot(t, w[:, i], color="k" if len(winds) == 1 else None,
                    label=f"wind at the hook ({', '.join(names)})")
        for (tr, label), given in zip(runs, forecasts):
            fc = _forecast(tr, given)
            if fc is not None:
                ax.plot(fc[0], fc[1][:, i], "--", lw=0.9, label=f"{label} forecast")
        ax.set_ylabel(f"wind_{'xy'[i]} [m/s]")
        ax.grid(alpha=0.3)
        flatten_negligible(ax, [w[:, i] for _, w, _ in winds], "m/s")
    axes[-1].set_xlabel("t [s]")
    _legend_outside(axes[0])
    fig.suptitle("Wind at the hook vs forecast")
    return fig


def deadline_ms(traj: Trajectory) -> tuple[float, str] | None:
    """The solve deadline [ms] of a run and how it was set, if the run says.

    The deadline the controller enforced (``max_wall_ms`` of its summary), else half its control
    period (``dt`` of the summary or ``info["control_dt"]`` [s]).
    """
    stats = traj.info.get("controller_stats") or {}
    period = stats.get("dt") or traj.info.get("control_dt")
    if stats.get("max_wall_ms"):
        note = f" (control period {float(period):g} s)" if period else ""
        return float(stats["max_wall_ms"]), f"deadline {float(stats['max_wall_ms']):.3g} ms{note}"
    if period:
        return 500.0 * float(period), f"deadline: half the {float(period):g} s control period"
    return None


def solve_time_figure(runs: list[tuple[Trajectory, str]]) -> Figure | None:
    """Wall time per controller solve [ms] against time [s]; ``None`` if no run recorded it.

    The legend's median is the one of the controller's summary (``solve_time_ms``, what the
    stats tables print) when the run has it, else :func:`solve_time_percentiles` of the plotted
    solves (the same warm-solve rule); each run's deadline is a dashed line in its colour.
    """
    series = [(solve_times(tr), tr, label) for tr, label in runs]
    series = [(s, tr, label) for s, tr, label in series if s is not None]
    if not series:
        return None
    fig = Figure(figsize=(9, 3.5), layout="constrained")
    ax = fig.subplots()
    for (t, ms), tr, label in series:
        table = ((tr.info.get("controller_stats") or {}).get("solve_time_ms") or {})
        median = table.get("median", solve_time_percentiles(ms)["median"])
        (dots,) = ax.plot(t, ms, ".", ms=3, label=f"{label} (median {median:.3g} ms)")
        limit = deadline_ms(tr)
        if limit is not None:
            ax.axhline(limit[0], ls="--", lw=1.0, color=dots.get_color(),
                       label=f"{label} {limit[1]}")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("solve time [ms]")
    ax.grid(alpha=0.3, which="both")
    _legend_outside(ax)
    ax.set_title("Controller solve time per step")
    return fig


def save_figure(fig: Figure, stem: Path, formats: Sequence[str] = FORMATS) -> list[Path]:
    """Save ``fig`` as ``stem.<fmt>`` for each format and close it."""
    paths = []
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        with atomic_path(path) as tmp:  # a cut run leaves no half-written image
            fig.savefig(tmp, dpi=120, format=fmt)
        paths.append(path)
    return paths


def write_report_plots(trajs: Trajectory | Sequence[Trajectory], outdir: str | Path,
                       labels: Sequence[str] | None = None, target=None, forecasts=None,
                       formats: Sequence[str] = FORMATS,
                       crane: Crane | None = None) -> dict[str, list[Path]]:
    """Write the report figures of one or several runs (same axes) into ``outdir``.

    Parameters
    ----------
    trajs : Trajectory or sequence of Trajectory
    outdir : path
        Created if missing.
    labels : sequence of str, optional
        Legend entries, one per run (default: the controller name recorded in the run).
    target : sequence of float, optional
        Target hook position ``(x, y)`` [m] marked on the hook-path plot.
    forecasts : sequence, optional
        Per run ``None`` or ``(t [s], wind (n, 2) [m/s])`` of the wind the controller predicted;
        by default ``info["wind_forecast"] = {"t": ..., "wind": ...}`` when a run has it.
    formats : sequence of str
        File formats, ``("png", "svg")`` by default.
    crane : Crane, optional
        The crane of the runs: the sway plot then shows each run's drag equilibrium
        (:func:`crane_pin.simulation.metrics.quasi_static_angles`).

    Returns
    -------
    dict
        Figure name (``sway``, ``hook_path``, ``motion``, ``wind``, ``solve_time``) → files.
        ``solve_time`` is left out when no run recorded solve times.
    """
    runs = _runs(trajs, labels)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    equilibria = ([quasi_static_angles(crane, tr) for tr, _ in runs] if crane is not None
                  else None)
    figures = {"sway": sway_figure(runs, equilibria), "hook_path": hook_path_figure(runs, target),
               "motion": motion_figure(runs), "wind": wind_figure(runs, forecasts),
               "solve_time": solve_time_figure(runs)}
    return {name: save_figure(fig, outdir / name, formats)
            for name, fig in figures.items() if fig is not None}


def overview_png(traj: Trajectory) -> bytes:
    """A small PNG of a run (sway angles and hook path), e.g. for a notebook."""
    fig = Figure(figsize=(9, 3.2), layout="constrained")
    a, b = fig.subplots(1, 2)
    a.plot(traj.t, np.degrees(traj.sway[:, 0]), label="θ_x")
    a.plot(traj.t, np.degrees(traj.sway[:, 1]), label="θ_y")
    a.set_xlabel("t [s]")
    a.set_ylabel("angle from vertical [deg]")
    _legend_outside(a)
    a.grid(alpha=0.3)
    b.plot(traj.hook[:, 0], traj.hook[:, 1])
    b.set_aspect("equal", adjustable="datalim")
    b.set_xlabel("hook x [m]")
    b.set_ylabel("hook y [m]")
    b.grid(alpha=0.3)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()
