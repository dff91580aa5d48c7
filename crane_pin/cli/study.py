"""``crane-pin study ropes``: hook sway and twist in turbulent wind for 1, 2 and 4 ropes."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import typer

from crane_pin.cli.app import SubCommands, app, echo, user_errors
from crane_pin.exceptions import SimulationError
from crane_pin.io import atomic_write, write_text
from crane_pin.studies.forecast import FORECASTS as FORECAST_STUDY_DEFAULT

study_app = SubCommands(help="Parameter studies.", no_args_is_help=True)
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
    with atomic_write(out / "ropes.csv", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    write_text(out / "ropes.md", table(rows))
    plot_study(rows, out / "ropes.png")
    echo(table(rows))
    echo(f"wrote {out / 'ropes.csv'}, {out / 'ropes.md'}, {out / 'ropes.png'}")


@study_app.command("forecast")
@user_errors
def forecast_command(
    forecasts: str = typer.Option(",".join(FORECAST_STUDY_DEFAULT), "--forecasts",
                                  help="Comma-separated forecast specs (see crane-pin simulate "
                                       "--help)."),
    sensors: str = typer.Option("ideal,realistic", "--sensors",
                                help="Comma-separated sensor sets: ideal, realistic, FILE.yaml."),
    realistic_forecasts: str = typer.Option(None, "--realistic-forecasts",
                                            help="Only these forecasts with non-ideal sensors "
                                                 "(default: all)."),
    duration: float = typer.Option(100.0, "--duration", help="Closed-loop run length [s]."),
    window: float = typer.Option(50.0, "--window", help="Hook error RMS over the last "
                                 "WINDOW seconds [s]."),
    skill_duration: float = typer.Option(600.0, "--skill-duration",
                                         help="Replayed wind per seed in the skill part [s]."),
    skip_closed_loop: bool = typer.Option(False, "--skip-closed-loop",
                                          help="Only the forecast skill."),
    skip_skill: bool = typer.Option(False, "--skip-skill", help="Only the closed loop."),
    seeds: str = typer.Option("101,102,103", "--seeds", help="Held-out turbulence and gust "
                              "seeds of the skill part, comma-separated."),
    scenario_names: str = typer.Option("transport-in-gust,hold-in-turbulence", "--scenarios",
                                       help="Comma-separated closed-loop scenarios."),
    deadline_ms: float = typer.Option(None, "--deadline-ms",
                                      help="MPC solve deadline [ms] (default: half the "
                                           "control period; inf = off, for a loaded machine: "
                                           "then fallbacks count solver failures only)."),
    out: Path = typer.Option(Path("forecast_study"), "-o", "--output", help="Output directory."),
) -> None:
    """Forecast skill (RMSE vs lead 0-10 s) of every forecaster on held-out turbulence and gust
    records, and the MPC's closed-loop table per forecaster and sensor set on transport-in-gust
    and hold-in-turbulence; writes skill.csv, closed_loop.csv, forecast.md and PNGs."""
    from crane_pin.sensors import load_sensor_config
    from crane_pin.studies import forecast as study
    from crane_pin.wind.forecast import parse_forecast_spec
    from mpc import make_controller  # the CLI is where the physics core and mpc meet

    specs = [s.strip() for s in forecasts.split(",") if s.strip()]
    for spec in specs:
        parse_forecast_spec(spec)
    sets = [s.strip() for s in sensors.split(",") if s.strip()]
    for s in sets:
        load_sensor_config(s)
    for label, value in (("--duration", duration), ("--window", window),
                         ("--skill-duration", skill_duration)):
        if not (math.isfinite(value) and value > 0):
            raise SimulationError(f"{label}: must be finite and > 0, got {value!r}")
    if window > duration:
        raise SimulationError(f"--window {window} s is longer than --duration {duration} s")
    names = [s.strip() for s in scenario_names.split(",") if s.strip()]
    unknown = [n for n in names if n not in study.SCENARIOS]
    if unknown or not names:
        raise SimulationError(f"--scenarios: unknown {unknown or names}; choose "
                              f"{', '.join(study.SCENARIOS)}")
    out.mkdir(parents=True, exist_ok=True)
    text = ""
    if not skip_skill:
        try:
            seed_list = [int(x) for x in seeds.split(",") if x.strip()]
        except ValueError:
            raise SimulationError(f"--seeds: expected integers, got {seeds!r}") from None
        if not seed_list:
            raise SimulationError("--seeds: give at least one seed")
        skill = study.skill_study(specs, seeds=seed_list, duration=skill_duration,
                                  progress=echo)
        _write_csv(out / "skill.csv", skill)
        study.plot_skill(skill, out / "skill.png")
        text += "## Forecast skill: RMSE of the hook wind [m/s] at lead\n\n"
        text += study.skill_table(skill)
    if not skip_closed_loop:
        only = None if realistic_forecasts is None else [
            s.strip() for s in realistic_forecasts.split(",") if s.strip()]
        kw = {} if deadline_ms is None else {"max_wall_ms": deadline_ms}
        loop = study.closed_loop_study(make_controller, specs, sets, only, duration, window,
                                       progress=echo, scenario_names=names, **kw)
        _write_csv(out / "closed_loop.csv", loop)
        study.plot_closed_loop(loop, out / "closed_loop.png")
        text += "\n## Closed loop (MPC)\n\n" + study.closed_loop_table(loop)
    write_text(out / "forecast.md", text)
    echo(text)
    echo(f"wrote {out}/forecast.md" + ("" if skip_skill else ", skill.csv, skill.png")
         + ("" if skip_closed_loop else ", closed_loop.csv, closed_loop.png"))


def _write_csv(path: Path, rows: list[dict]) -> None:
    with atomic_write(path, newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


@study_app.command("models")
@user_errors
def models_command(
    crane: str = typer.Argument(..., help="Shipped crane name, URDF or spec YAML path."),
    role: list[str] = typer.Option(None, "--role", help="ROLE=NAME for URDFs with other names "
                                   "(gantry, trolley, hoist: joints; hook: link), repeatable."),
    package_dir: list[Path] = typer.Option(None, "--package-dir", help="Folder searched for "
                                           "package:// meshes, before ROS_PACKAGE_PATH; "
                                           "repeatable."),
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
    the_crane = load_crane(crane, role, package_dir)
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
