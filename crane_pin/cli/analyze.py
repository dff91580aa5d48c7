"""``crane-pin analyze``: linear analysis of a crane (poles, modes, wind gains, LQR margins)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from crane_pin.cli.app import PACKAGE_DIR_HELP, ROLE_HELP, app, echo, load_crane, user_errors
from crane_pin.exceptions import AnalysisError
from crane_pin.wind.spec import parse_wind_spec


@app.command("analyze")
@user_errors
def analyze(
    crane: str = typer.Argument(..., help="Shipped crane name or URDF path."),
    wind: str = typer.Option("0", "--wind", help="Wind SPEC as for simulate (e.g. const:12@90, "
                             "or just 12@90); the crane is linearised about its mean wind [m/s]."),
    role: list[str] = typer.Option(None, "--role", help=ROLE_HELP),
    package_dir: list[Path] = typer.Option(None, "--package-dir", help=PACKAGE_DIR_HELP),
    input_mode: str = typer.Option("force", "--input", help="force | acceleration"),
    dt: float = typer.Option(None, "--dt", help="Sample time [s] of a zero-order-hold model."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    plots: Path = typer.Option(None, "-o", "--output", "--plots",
                               help="Output directory: write bode/nichols/pole_zero/step PNGs "
                                    "there (--plots: the same)."),
) -> None:
    """Equilibrium in steady wind, linearisation, modes, sway/wind gains and an LQR baseline."""
    if input_mode not in ("force", "acceleration"):
        raise AnalysisError(f"--input must be force or acceleration, got {input_mode!r}")
    field = parse_wind_spec(wind)
    model = load_crane(crane, role, package_dir)
    from crane_pin.analysis.report import analyze as run_analysis  # python-control: slow import

    report = run_analysis(model, wind=field.mean_velocity(), inputs=input_mode, dt=dt)
    written = []
    if plots is not None:
        from crane_pin.analysis.figures import write_figures  # matplotlib only when asked

        written = write_figures(report, plots)
    if as_json:
        data = report.to_dict()
        if written:
            data["plots"] = [str(p) for p in written]
        echo(json.dumps(data))
        return
    echo(report.summary())
    for path in written:
        echo(f"  wrote {path}")
