"""``crane-pin demo``: MPC with wind preview against the baselines on the shipyard transport."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from crane_pin.cli.app import app, echo, user_errors

CONTROLLERS = ("none", "trapezoid", "shaper", "lqr", "mpc-nopreview", "mpc")


def _plot(runs: dict, path: Path) -> Path:
    """Hook x, sway about the drag equilibrium and forces of every run (matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from crane_pin.simulation.metrics import quasi_static_angles

    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for name, (traj, crane) in runs.items():
        ax[0].plot(traj.t, traj.hook[:, 0], label=name)
        ax[1].plot(traj.t, 1e3 * (traj.sway[:, 0] - quasi_static_angles(crane, traj)[:, 0]))
        ax[2].plot(traj.t, traj.u[:, 0] / 1e3)
    ax[0].set_ylabel("hook x [m]")
    ax[1].set_ylabel("sway about drag eq. [mrad]")
    ax[2].set_ylabel("gantry force [kN]")
    ax[2].set_xlabel("t [s]")
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@app.command("demo")
@user_errors
def demo(outdir: Path = typer.Option(Path("crane-pin-demo"), "-o", "--outdir",
                                     help="Directory for trajectories, stats and plots."),
         quick: bool = typer.Option(False, "--quick",
                                    help="Shorter run (40 s, 10 m move).")) -> None:
    """MPC with wind preview vs no control, trapezoid, ZVD shaper, LQR and MPC without preview:
    shipyard gantry, 20 m move, 12 m/s wind with a gust. Prints the table, writes CSV/JSON/PNG."""
    from crane_pin.simulation.metrics import format_table
    from mpc import scenarios

    sc = (scenarios.transport(distance=10.0, duration=40.0) if quick
          else scenarios.transport())
    outdir.mkdir(parents=True, exist_ok=True)
    rows, runs = [], {}
    for name in CONTROLLERS:
        traj, stats = sc.run(name)
        traj.to_csv(outdir / f"{name}.csv")
        rows.append(stats)
        runs[name] = (traj, sc.crane)
    (outdir / "stats.json").write_text(json.dumps(rows, indent=2))
    echo(f"{sc.name}: shipyard gantry, hook to {sc.target.tolist()} m, {sc.duration:.0f} s")
    echo(format_table(rows))
    echo(f"plot: {_plot(runs, outdir / 'demo.png')}")
    echo(f"trajectories, stats.json: {outdir}")
