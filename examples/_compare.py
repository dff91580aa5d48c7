"""Shared by the examples: run every controller on a scenario, print the table, save a plot."""

from __future__ import annotations

from pathlib import Path

from crane_pin.cli.demo import _plot
from crane_pin.simulation.metrics import format_table

CONTROLLERS = ("none", "trapezoid", "shaper", "lqr", "mpc-nopreview", "mpc")


def compare(sc, outdir: str = "example-output", **kw) -> list[dict]:
    out = Path(outdir)
    out.mkdir(exist_ok=True)
    rows, runs = [], {}
    for name in CONTROLLERS:
        traj, stats = sc.run(name, **kw)
        rows.append(stats)
        runs[name] = (traj, sc.crane)
    print(f"{sc.name}: {sc.crane.name}, hook target {sc.target.tolist()} m")
    print(format_table(rows))
    print("plot:", _plot(runs, out / f"{sc.name}.png"))
    return rows
