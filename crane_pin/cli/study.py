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


@study_app.command("models")
@user_errors
def models_command(
    crane: str = typer.Argument(..., help="Shipped crane name, URDF or spec YAML path."),
    role: list[str] = typer.Option(None, "--role", help="ROLE=NAME for URDFs with other names "
                                   "(gantry, trolley, hoist: joints; hook: link), repeatable."),
    q0: list[str] = typer.Option(None, "--q0", help="Initial joint position JOINT=VALUE "
                                 "[m or rad], repeatable (free scenario: the swing)."),
    v0: list[str] = typer.Option(None, "--v0", help="Initial joint velocity JOINT=VALUE, "
                                 "repeatable."),
    wind: str = typer.Option(None, "--wind", help="Wind SPEC (crane-pin simulate --help); "
                             "default still air, gust scenario gust:8:+7:t0=5:rise=4."),
    scenario: str = typer.Option("transport", "--scenario", help="free (released from --q0, "
                                 "carriages held) | transport (rest-to-rest gantry move, "
                                 "hoisting if the crane hoists) | gust (held, in a gust)."),
    duration: float = typer.Option(60.0, "--duration", help="Simulated time [s]."),
    max_links: int = typer.Option(8, "--max-links", help="Largest rope link count of the "
                                  "chain<N> sequence 2, 4, 8, ..."),
    sweep: bool = typer.Option(False, "--sweep", help="Also the assumption-break sweep "
                               "(amplitude, rope/hook mass, wind, rope length, hoisting "
                               "speed): validity.csv and validity.md; minutes, not seconds."),
    out: Path = typer.Option(Path("model_study"), "-o", "--output", help="Output directory."),
) -> None:
    """Every model of the hierarchy (pendulum, linear pendulum, damped hook, 8-/10-state crane,
    linearisation, multibody, rope chains) on the same crane, start and inputs, against the
    finest: writes models.csv, models.md and three PNGs to the output directory."""
    from crane_pin.cli.app import load_crane, parse_floats
    from crane_pin.studies import models as study

    if max_links < 1:
        raise SimulationError(f"--max-links: must be >= 1, got {max_links}")
    the_crane = load_crane(crane, role)
    plan = study.make_scenario(the_crane, scenario, duration, parse_floats(q0, "--q0"),
                               parse_floats(v0, "--v0"), wind)
    result = study.model_study(the_crane, plan, max_links=max_links, progress=echo)
    written = study.write_study(result, out)
    for line in result.derivation:
        echo(line)
    echo(study.table(result.rows))
    echo(study.finding(result))
    if sweep:
        rows = study.validity_sweep(the_crane, progress=echo)
        written += study.write_validity(rows, out)
        echo((out / "validity.md").read_text())
    echo("wrote " + ", ".join(str(p) for p in written))
