"""``crane-pin demo``: MPC with wind preview against the baselines on the shipyard transport."""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer

from crane_pin.cli.app import app, echo, user_errors
from crane_pin.io import write_text


def demo_controllers() -> tuple[str, ...]:
    """Every registered controller (:data:`mpc.crane.baselines.CONTROLLERS`), the MPC with wind
    preview last: the order the demo compares them in."""
    from mpc.crane.baselines import CONTROLLERS

    return tuple(sorted(CONTROLLERS, key=lambda name: name == "mpc"))


def compare(scenario, outdir: Path, controllers: tuple[str, ...] | None = None,
            replay: bool = True) -> list[dict]:
    """Run ``scenario`` under every controller (default :func:`demo_controllers`); write CSVs,
    ``stats.json``, plots and a replay.

    Returns the closed-loop statistics, one dict per controller (the keys of
    :func:`crane_pin.simulation.metrics.closed_loop_stats`).
    """
    from crane_pin.simulation.metrics import format_table
    from crane_pin.view import write_replay_html, write_report_plots

    outdir.mkdir(parents=True, exist_ok=True)
    rows, trajs = [], {}
    for name in controllers or demo_controllers():
        traj, stats = scenario.run(name)
        traj.to_csv(outdir / f"{name}.csv")
        rows.append(stats)
        trajs[name] = traj
    write_text(outdir / "stats.json", json.dumps(rows, indent=2))
    target = scenario.target.tolist()
    echo(f"{scenario.name}: {scenario.crane.name}, hook to {target} m, "
         f"{scenario.duration:.0f} s")
    echo(format_table(rows))
    plots = write_report_plots(list(trajs.values()), outdir / "plots", labels=list(trajs),
                               target=target, formats=("png",), crane=scenario.crane)
    echo(f"plots: {', '.join(str(p[0]) for p in plots.values())}")
    if replay and "mpc" in trajs:
        ghost = trajs.get("none")
        path = write_replay_html(outdir / "replay.html", trajs["mpc"], crane=scenario.crane,
                                 ghost=ghost, target=target)
        echo(f"3-D replay (MPC, uncontrolled as ghost): {path}")
    return rows


@app.command("demo")
@user_errors
def demo(outdir: Path = typer.Option(Path("demo-output"), "-o", "--output", "--outdir",
                                     help="Output directory for trajectories, stats, plots, "
                                          "replay (--outdir: the same, its former name)."),
         quick: bool = typer.Option(False, "--quick",
                                    help="Only no control, the unshaped move and MPC.")) -> None:
    """MPC with wind preview vs no control, trapezoid, ZVD shaper, LQR and MPC without preview:
    shipyard gantry, 20 m move, 12 m/s wind with a gust. Prints the table, writes CSV, JSON,
    plots and an offline 3-D replay."""
    from mpc.crane import scenarios

    start = time.perf_counter()
    compare(scenarios.transport(), outdir,
            controllers=("none", "trapezoid", "mpc") if quick else demo_controllers())
    echo(f"done in {time.perf_counter() - start:.0f} s; files in {outdir}/")
