"""Report plots of one or several runs on shared axes (matplotlib, PNG and SVG).

Figures: rope sway angles, hook path seen from above, travel-axis motion and motor inputs, wind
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
from crane_pin.model.roles import DEFAULT_ROLES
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

    Read from ``info["controller_stats"]["records"]`` (``mpc.stats.RunStats.to_list()``: dicts
    with ``wall_ms``; solve ``k`` ran at ``t0 + k·info["control_dt"]``) or ``info["solve_ms"]``.
    """
    stats = traj.info.get("controller_stats") or {}
    if isinstance(stats, dict) and stats.get("records"):
        ms = np.array([float(r["wall_ms"]) for r in stats["records"]])
    elif traj.info.get("solve_ms"):
        ms = np.asarray(traj.info["solve_ms"], dtype=float)
    else:
        return None
    step = float(traj.info.get("control_dt", traj.info.get("dt", 1.0)))
    return traj.t[0] + step * np.arange(len(ms)), ms


def sway_figure(runs: list[tuple[Trajectory, str]]) -> Figure:
    """Rope angles from vertical in the x–z and y–z planes [deg] against time [s]."""
    fig = Figure(figsize=(8, 5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for tr, label in runs:
        for i, ax in enumerate(axes):
            ax.plot(tr.t, np.degrees(tr.sway[:, i]), label=label)
    for ax, plane in zip(axes, ("x", "y")):
        ax.set_ylabel(f"sway_{plane} [deg]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(loc="upper right")
    fig.suptitle("Rope sway angles")
    return fig


def hook_path_figure(runs: list[tuple[Trajectory, str]], target=None) -> Figure:
    """Hook path seen from above, y [m] against x [m], equal axes; start ○, end ●, target ✕."""
    fig = Figure(figsize=(6, 6), layout="constrained")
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
    ax.legend()
    ax.set_title("Hook path from above")
    return fig


def motion_figure(runs: list[tuple[Trajectory, str]]) -> Figure:
    """Travel-axis positions [m] and motor forces [N] per actuator against time [s]."""
    roles = [r for r in ("gantry", "trolley", "hoist") if any(r in tr.actuators for tr, _ in runs)]
    fig = Figure(figsize=(4 * len(roles), 5), layout="constrained")
    axes = fig.subplots(2, len(roles), sharex=True, squeeze=False)
    for col, role in enumerate(roles):
        for tr, label in runs:
            if role not in tr.actuators:
                continue
            joint = DEFAULT_ROLES[role]
            if joint in tr.joint_names:
                axes[0, col].plot(tr.t, tr.joint(joint)[0], label=label)
            axes[1, col].step(tr.t, tr.u[:, tr.actuators.index(role)], where="post",
                              label=label)
        axes[0, col].set_title(role)
        axes[0, col].set_ylabel("position [m]")
        axes[1, col].set_ylabel("force [N]")
        axes[1, col].set_xlabel("t [s]")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    axes[0, 0].legend()
    fig.suptitle("Travel motion and motor inputs")
    return fig


def _forecast(tr: Trajectory, given) -> tuple[np.ndarray, np.ndarray] | None:
    if given is not None:
        return np.asarray(given[0], float), np.asarray(given[1], float).reshape(-1, 2)
    fc = tr.info.get("wind_forecast")
    if isinstance(fc, dict) and "t" in fc and "wind" in fc:
        return np.asarray(fc["t"], float), np.asarray(fc["wind"], float).reshape(-1, 2)
    return None


def wind_figure(runs: list[tuple[Trajectory, str]], forecasts=None) -> Figure:
    """Wind at the hook (solid) and its forecast (dashed), x and y components [m/s]."""
    forecasts = list(forecasts) if forecasts is not None else [None] * len(runs)
    fig = Figure(figsize=(8, 5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for (tr, label), given in zip(runs, forecasts):
        fc = _forecast(tr, given)
        for i, ax in enumerate(axes):
            (line,) = ax.plot(tr.t, tr.wind[:, i], label=f"{label} wind")
            if fc is not None:
                ax.plot(fc[0], fc[1][:, i], "--", color=line.get_color(),
                        label=f"{label} forecast")
    for ax, comp in zip(axes, ("x", "y")):
        ax.set_ylabel(f"wind_{comp} [m/s]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(loc="upper right", fontsize="small")
    fig.suptitle("Wind at the hook vs forecast")
    return fig


def solve_time_figure(runs: list[tuple[Trajectory, str]]) -> Figure | None:
    """Wall time per controller solve [ms] against time [s]; ``None`` if no run recorded it."""
    series = [(solve_times(tr), label) for tr, label in runs]
    series = [(s, label) for s, label in series if s is not None]
    if not series:
        return None
    fig = Figure(figsize=(8, 3.5), layout="constrained")
    ax = fig.subplots()
    for (t, ms), label in series:
        ax.plot(t, ms, ".", ms=3, label=f"{label} (median {np.median(ms):.3g} ms)")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("solve time [ms]")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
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
                       formats: Sequence[str] = FORMATS) -> dict[str, list[Path]]:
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

    Returns
    -------
    dict
        Figure name (``sway``, ``hook_path``, ``motion``, ``wind``, ``solve_time``) → files.
        ``solve_time`` is left out when no run recorded solve times.
    """
    runs = _runs(trajs, labels)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    figures = {"sway": sway_figure(runs), "hook_path": hook_path_figure(runs, target),
               "motion": motion_figure(runs), "wind": wind_figure(runs, forecasts),
               "solve_time": solve_time_figure(runs)}
    return {name: save_figure(fig, outdir / name, formats)
            for name, fig in figures.items() if fig is not None}


def overview_png(traj: Trajectory) -> bytes:
    """A small PNG of a run (sway angles and hook path), e.g. for a notebook."""
    fig = Figure(figsize=(9, 3.2), layout="constrained")
    a, b = fig.subplots(1, 2)
    a.plot(traj.t, np.degrees(traj.sway[:, 0]), label="sway_x")
    a.plot(traj.t, np.degrees(traj.sway[:, 1]), label="sway_y")
    a.set_xlabel("t [s]")
    a.set_ylabel("sway [deg]")
    a.legend()
    a.grid(alpha=0.3)
    b.plot(traj.hook[:, 0], traj.hook[:, 1])
    b.set_aspect("equal", adjustable="datalim")
    b.set_xlabel("hook x [m]")
    b.set_ylabel("hook y [m]")
    b.grid(alpha=0.3)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()
