"""``crane-pin wind SPEC --points "X,Y,Z;..." --duration T --dt DT -o wind.csv``: the wind field
at fixed points, as CSV (``t``, then ``p<i>_wind_x``, ``p<i>_wind_y`` for point ``i``), and
optionally a plot of the series and of their coherence with point 0 against the model."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import typer

from crane_pin.cli.app import app, check_image_name, echo, user_errors
from crane_pin.exceptions import WindSpecError
from crane_pin.io import atomic_path, atomic_write
from crane_pin.wind import WIND_SPEC_HELP, parse_wind_spec
from crane_pin.wind.base import WindField
from crane_pin.wind.composite import CompositeWind
from crane_pin.wind.profile import ProfiledWind
from crane_pin.wind.turbulence import TurbulentWind

#: Largest number of values (samples × columns) the command writes; a CSV value takes ~12 bytes.
MAX_VALUES = 20_000_000
_BYTES_PER_VALUE = 12
#: Time span [s] of the series panel of the plot (the coherence uses the whole run).
PLOT_SPAN = 300.0


def parse_points(text: str) -> np.ndarray:
    """``"X,Y,Z;X,Y,Z"`` [m] → ``(n, 3)``; a malformed or non-finite point raises
    :class:`WindSpecError` naming it."""
    points = []
    for i, item in enumerate(text.split(";")):
        if not item.strip():
            raise WindSpecError(f"--points {text!r}: point {i} is empty (stray ';'?)")
        parts = item.split(",")
        try:
            values = [float(v) for v in parts]
        except ValueError:
            raise WindSpecError(f"--points {text!r}: point {i} {item.strip()!r} is not three "
                                f"numbers X,Y,Z [m]") from None
        if len(values) != 3:
            raise WindSpecError(f"--points {text!r}: point {i} {item.strip()!r} has {len(values)} "
                                f"coordinates; expected X,Y,Z [m]")
        if not all(math.isfinite(v) for v in values):
            raise WindSpecError(f"--points {text!r}: point {i} {item.strip()!r} is not finite")
        points.append(values)
    return np.array(points)


def sample_times(duration: float, dt: float, n_points: int) -> np.ndarray:
    """``0, dt, …, duration`` [s]; refuses bad values or an output larger than
    :data:`MAX_VALUES`, with its estimated size."""
    for name, value in (("--duration", duration), ("--dt", dt)):
        if not math.isfinite(value) or value <= 0.0:
            raise WindSpecError(f"{name} must be a finite number > 0 s, got {value!r}")
    n = math.floor(duration / dt + 1e-9) + 1
    values = n * (1 + 2 * n_points)
    if values > MAX_VALUES:
        raise WindSpecError(
            f"--duration {duration:g} s at --dt {dt:g} s for {n_points} points is {n} samples, "
            f"{values:,} values (~{values * _BYTES_PER_VALUE / 1e6:,.0f} MB of CSV); the limit "
            f"is {MAX_VALUES:,} values: shorten the run, lengthen the step or use fewer points")
    return np.arange(n) * dt


def field_at_points(field: WindField, times: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(len(times), n_points, 2)`` [m/s]: the field at every time at every point."""
    out = np.empty((len(times), len(points), 2))
    for i, p in enumerate(points):
        out[:, i] = field.velocity_along(times, np.tile(p, (len(times), 1)))
    return out


def _turbulence_term(field: WindField) -> TurbulentWind | None:
    """The (first) turbulence term of a field, whose coherence model the plot shows."""
    if isinstance(field, TurbulentWind):
        return field
    if isinstance(field, ProfiledWind):
        return _turbulence_term(field.base)
    if isinstance(field, CompositeWind):
        return next((t for t in map(_turbulence_term, field.fields) if t is not None), None)
    return None


def write_plot(path: Path, field: WindField, times: np.ndarray, points: np.ndarray,
               wind: np.ndarray) -> None:
    """Along-wind component at each point over time, and the magnitude-squared coherence of each
    point with point 0 (``scipy.signal.coherence``) beside the model's."""
    from matplotlib.figure import Figure  # no pyplot: works without a display
    from scipy import signal

    _, e = field.mean_speed_and_direction
    along = wind @ e
    fig = Figure(figsize=(9, 7), layout="constrained")
    ax_t, ax_f = fig.subplots(2, 1)
    shown = times <= times[0] + PLOT_SPAN  # an hour of 10 Hz lines would be a solid band
    for i, (x, y, z) in enumerate(points):
        ax_t.plot(times[shown], along[shown, i], lw=0.8, label=f"p{i} ({x:g}, {y:g}, {z:g}) m")
    ax_t.set(xlabel="t [s]", ylabel="along-wind component [m/s]",
             title=f"{field!r}"[:110])
    ax_t.legend(fontsize="small", loc="upper right")
    turbulence = _turbulence_term(field)
    nperseg = min(1024, len(times) // 8)
    if len(points) > 1 and nperseg >= 16:
        dt = float(times[1] - times[0])
        for i in range(1, len(points)):
            f, c = signal.coherence(along[:, 0], along[:, i], fs=1.0 / dt, nperseg=nperseg)
            line, = ax_f.plot(f[1:], c[1:], lw=0.9, label=f"p0-p{i} sampled")
            if turbulence is not None:
                model = turbulence.coherence_between(points[0], points[i], f[1:]) ** 2
                ax_f.plot(f[1:], model, "--", color=line.get_color(), label=f"p0-p{i} model")
        ax_f.set_xscale("log")
        ax_f.legend(fontsize="small")
    else:
        ax_f.text(0.5, 0.5, "coherence needs two points and >= 128 samples", ha="center",
                  transform=ax_f.transAxes)
    ax_f.set(xlabel="f [Hz]", ylabel="coherence² with p0 [-]", ylim=(0.0, 1.05))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)


@app.command("wind", epilog="\b\n" + WIND_SPEC_HELP)
@user_errors
def wind_command(
    spec: str = typer.Argument(..., help="Wind SPEC (see below), e.g. kaimal:12:ti=0.15:seed=3."),
    points: str = typer.Option(..., "--points",
                               help='World points "X,Y,Z;X,Y,Z;..." [m] (x rails, y bridge, '
                                    'z up).'),
    duration: float = typer.Option(600.0, "--duration", help="Length of the series [s]."),
    dt: float = typer.Option(0.1, "--dt", help="Sample spacing [s]."),
    output: Path = typer.Option(..., "-o", "--output", help="CSV file to write."),
    plot: Path = typer.Option(None, "--plot",
                              help="Also write a PNG of the series and their coherence."),
) -> None:
    """Write the wind field at fixed points: columns t [s], then p<i>_wind_x, p<i>_wind_y [m/s]
    for point i = 0, 1, ... (the field is horizontal: no z columns)."""
    if plot is not None:
        check_image_name(plot, "--plot")
    pts = parse_points(points)
    times = sample_times(duration, dt, len(pts))
    field = parse_wind_spec(spec)
    wind = field_at_points(field, times, pts)
    header = ",".join(["t"] + [f"p{i}_wind_{c}" for i in range(len(pts)) for c in "xy"])
    table = np.column_stack([times, wind.reshape(len(times), -1)])
    with atomic_write(output) as fh:
        np.savetxt(fh, table, delimiter=",", header=header, comments="", fmt="%.9g")
    echo(f"wrote {output}: {len(times)} samples at {len(pts)} points")
    if plot is not None:
        write_plot(plot, field, times, pts, wind)
        echo(f"wrote {plot}")
