"""``crane-pin sweep`` (run a SWEEP.yaml on dask) and ``crane-pin envelope`` (operability)."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from crane_pin.cli.app import app, echo, user_errors
from crane_pin.exceptions import SweepError
from crane_pin.extras import require_extra
from crane_pin.sweep.design import SweepSpec
from crane_pin.sweep.runner import LOOPBACK_DASHBOARD, run_sweep


@app.command("sweep")
@user_errors
def sweep_command(
    sweep_file: Path = typer.Argument(..., help="SWEEP.yaml: base parameters and a grid or "
                                      "random design (see examples/sweep_wind.yaml)."),
    output: Path = typer.Option(None, "-o", "--output",
                                help="Results file, one row per run: .csv, or .parquet (typed "
                                     "columns); resumed if it exists [default: "
                                     "<SWEEP>.results.csv]."),
    scheduler: str = typer.Option(None, "--scheduler",
                                  help="Existing dask scheduler, tcp://HOST:PORT."),
    workers: int = typer.Option(None, "--workers", min=1,
                                help="Local cluster worker processes [default: one per core]."),
    serial: bool = typer.Option(False, "--serial", help="Run in this process, without dask."),
    max_runs: int = typer.Option(None, "--max-runs", min=0,
                                 help="Stop after this many new runs (resume later)."),
    dashboard: str = typer.Option(LOOPBACK_DASHBOARD, "--dashboard",
                                  help="Dashboard address of the local cluster, HOST:PORT "
                                       "(default loopback, free port; 0.0.0.0:8787 to share)."),
) -> None:
    """Run every closed-loop run of a sweep (skipping those already in the results file)."""
    if not serial:
        require_extra("sweep", "crane-pin sweep (without --serial)", ("distributed",))
    if output is not None and output.suffix.lower() == ".parquet":
        require_extra("sweep", "Parquet results", ("pandas", "pyarrow"))
    spec = SweepSpec.from_yaml(sweep_file)
    output = output or sweep_file.with_suffix(".results.csv")
    make, names = None, None
    if any(str(r.get("controller", "none")) not in ("none", "zero", "") for r in spec.runs()):
        # the CLI is where the physics core and mpc meet
        from mpc import make_controller
        from mpc.crane.baselines import CONTROLLERS

        make, names = make_controller, CONTROLLERS
    report = run_sweep(spec, output, serial=serial, scheduler=scheduler, workers=workers,
                       max_runs=max_runs, dashboard_address=dashboard, make_controller=make,
                       controllers=names)
    echo(f"{spec.name}: {report.ran} run(s) done ({report.failed} failed), {report.skipped} "
         f"already in {output}, {report.total - report.skipped - report.ran} left; "
         f"{report.throughput:.2f} runs/s")


def _weibull(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        k, c = (float(x) for x in text.split(","))
    except ValueError:
        raise SweepError(f"--weibull expects K,C (shape, scale [m/s]), got {text!r}") from None
    return k, c


@app.command("envelope")
@user_errors
def envelope_command(
    results: Path = typer.Argument(..., help="Results file (.csv or .parquet) written by "
                                   "crane-pin sweep."),
    tolerance: float = typer.Option(None, "--tolerance",
                                    help="Sway tolerance [rad] on P95 of the peak sway "
                                         "[default: the sweep file's envelope.tolerance]."),
    weibull: str = typer.Option(None, "--weibull",
                                help="Wind climate K,C: Weibull shape and scale [m/s] of the "
                                     "mean wind speed, for the operable time fraction."),
    sweep_file: Path = typer.Option(None, "--sweep",
                                    help="SWEEP.yaml whose 'envelope' section gives defaults."),
    metric: str = typer.Option("sway_peak_rad", "--metric", help="Peak-sway column."),
    speed: str = typer.Option("wind_speed", "--speed", help="Mean wind speed column [m/s]."),
    group: str = typer.Option(None, "--group",
                              help="Comma-separated group columns [default: controller, crane "
                                   "and the crane-spec columns]."),
    bin_width: float = typer.Option(None, "--bin", help="Speed bin width [m/s] (random "
                                                        "designs)."),
    out_dir: Path = typer.Option(Path("envelope"), "-o", "--output",
                                 help="Directory for envelope.csv, envelope_cells.csv, "
                                      "envelope.png."),
) -> None:
    """Largest mean wind speed whose P95 peak sway meets the tolerance, per group; a plot."""
    require_extra("sweep", "crane-pin envelope", ("pandas",))
    from crane_pin.sweep.envelope import operability_envelope

    defaults = SweepSpec.from_yaml(sweep_file).envelope if sweep_file else {}
    tol = tolerance if tolerance is not None else defaults.get("tolerance")
    if tol is None:
        raise SweepError("give --tolerance RAD (or --sweep SWEEP.yaml with envelope.tolerance)")
    climate = _weibull(weibull)
    if climate is None and "weibull" in defaults:
        w = defaults["weibull"]
        climate = (float(w["k"]), float(w["c"]))
    env = operability_envelope(results, float(tol), metric=metric, speed=speed,
                               group=group.split(",") if group else None,
                               bin_width=bin_width, weibull=climate)
    paths = env.save(out_dir)
    echo(f"operability envelope: P95 of {metric} < {env.tolerance:g}")
    echo(env.to_text())
    if climate is not None:
        fractions = env.summary["operable_fraction"]
        best = max((f for f in fractions if not math.isnan(f)), default=0.0)
        echo(f"Weibull climate k={climate[0]:g}, c={climate[1]:g} m/s: best operable "
             f"fraction {best:.1%}")
    echo("wrote " + ", ".join(str(p) for p in paths))
