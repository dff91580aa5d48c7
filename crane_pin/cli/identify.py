"""``crane-pin identify CRANE RUN.csv``: fit rail friction and pivot damping to a recorded run."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from crane_pin.cli.app import (
    PACKAGE_DIR_HELP,
    ROLE_HELP,
    app,
    echo,
    load_crane,
    parse_floats,
    user_errors,
)
from crane_pin.identify import PARAMETERS, identify_friction
from crane_pin.io import write_text
from crane_pin.simulation.trajectory import Trajectory


@app.command("identify")
@user_errors
def identify_command(
    crane: str = typer.Argument(..., help="Shipped crane name or URDF path."),
    run: Path = typer.Argument(..., help="Recorded run: CSV as written by 'crane-pin simulate'."),
    fit: str = typer.Option(",".join(PARAMETERS), "--fit",
                            help="Comma-separated parameters to fit."),
    initial: list[str] = typer.Option(None, "--initial",
                                      help="Starting guess NAME=VALUE (default: the URDF's)."),
    fixed_start: bool = typer.Option(False, "--fixed-start",
                                     help="Use the first sample as the initial state."),
    output: Path = typer.Option(None, "--json", help="Also write the estimates as JSON."),
    wind: str = typer.Option(None, "--wind", help="Wind SPEC of the run (as given to "
                             "'crane-pin simulate'), replayed at every drag body; default the "
                             "spec a .npz run keeps, else the record's wind at the hook for "
                             "every body."),
    role: list[str] = typer.Option(None, "--role", help=ROLE_HELP),
    package_dir: list[Path] = typer.Option(None, "--package-dir", help=PACKAGE_DIR_HELP),
) -> None:
    """Fit viscous + Coulomb rail friction and rope-pivot damping by nonlinear least squares on
    the simulated response, with 95 % confidence intervals."""
    model = load_crane(crane, role, package_dir)
    record = Trajectory.load(run)
    names = tuple(n.strip() for n in fit.split(",") if n.strip())
    result = identify_friction(model, record, names, parse_floats(initial, "--initial"),
                               fit_initial=not fixed_start, wind=wind)
    echo(result.table())
    if output is not None:
        write_text(output, json.dumps(result.as_dict(), indent=2) + "\n")
