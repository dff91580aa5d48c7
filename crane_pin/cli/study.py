"""``crane-pin study ropes``: hook sway and twist in turbulent wind for 1, 2 and 4 ropes."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import typer

from crane_pin.cli.app import app, echo, user_errors
from crane_pin.exceptions import SimulationError

study_app = typer.Typer(help="Parameter studies.", no_args_is_help=True)
app.add_typer(study_app, name="study")


@study_app.command("ropes")
@user_errors
def ropes_command(
    speeds: str = typer.Option("10,15,20", "--speeds", help="Mean wind speeds [m/s], comma-"
                               "separated."),
    duration: float = typer.Option(600.0, "--duration", help="Simulated time per run [s]."),
    controllers: str = typer.Option("none,mpc", "--controllers",
                                    help="Comma-separated: none, mpc."),
    seed: int = typer.Option(0, "--seed", help="Turbulence seed."),
    out: Path = typer.Option(Path("rope_study"), "-o", "--output", help="Output directory."),
) -> None:
    """Sway/twist RMS and peak for 1, 2 and 4 ropes (parallel and inclined reeving) in
    turbulence; writes ropes.csv, ropes.md and ropes.png to the output directory."""
    from crane_pin.studies.ropes import plot_study, rope_study, table
    from mpc import make_controller  # the CLI is where the physics core and mpc meet

    try:
        values = [float(s) for s in speeds.split(",") if s.strip()]
    except ValueError:
        raise SimulationError(f"--speeds: expected numbers, got {speeds!r}") from None
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise SimulationError(f"--speeds: every speed must be finite and > 0, got {speeds!r}")
    if not (math.isfinite(duration) and duration > 0):
        raise SimulationError(f"--duration: must be finite and > 0, got {duration!r}")
    kinds = [k.strip() for k in controllers.split(",") if k.strip()]
    bad = [k for k in kinds if k not in ("none", "mpc")]
    if bad or not kinds:
        raise SimulationError(f"--controllers: unknown {bad or kinds}; choose none, mpc")
    rows = rope_study(values, duration, kinds, seed, progress=echo,
                      controller_factory=make_controller)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "ropes.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    (out / "ropes.md").write_text(table(rows))
    plot_study(rows, out / "ropes.png")
    echo(table(rows))
    echo(f"wrote {out / 'ropes.csv'}, {out / 'ropes.md'}, {out / 'ropes.png'}")
