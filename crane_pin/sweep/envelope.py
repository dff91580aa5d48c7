"""The operability envelope: the highest mean wind speed at which the hook meets a sway tolerance.

For each group (controller, crane and rope/payload configuration) and each tested mean wind speed
``V`` the successful runs (turbulence seeds, other replicates) give a sample of the peak sway;
its 95th percentile ``P95(V)`` (``numpy.percentile``, linear interpolation between order
statistics) is compared with the tolerance. The envelope speed of the group is

    V_env = max { V_i : P95(V_j) < tolerance for every tested V_j <= V_i },

the highest tested speed reached from below without a failing speed (a speed whose runs all
failed counts as failing). It is ``NaN`` when the lowest tested speed already fails, and is only a
lower bound (``limited_by = "tested range"``) when every tested speed passes.

Given a wind climate in which the mean wind speed follows a Weibull distribution with shape ``k``
and scale ``c`` [m/s], the expected fraction of operable time is
``P(V <= V_env) = 1 − exp(−(V_env / c)^k)`` (``scipy.stats.weibull_min.cdf``; 0 if ``V_env`` is
NaN).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from scipy.stats import weibull_min

from crane_pin.exceptions import SweepError
from crane_pin.io import atomic_path, atomic_write
from crane_pin.sweep.results import read_results
from crane_pin.sweep.task import SPEC_SECTIONS, STATUS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_GROUP_COLUMNS = ("controller", "crane")


def default_group(table: pd.DataFrame) -> list[str]:
    """``controller``, ``crane`` and every crane-spec override column present in ``table``."""
    spec = [c for c in table.columns
            if c.partition(".")[0] in SPEC_SECTIONS or c.startswith("spec.")]
    return [c for c in _GROUP_COLUMNS if c in table.columns] + spec


def operable_fraction(speed: float, k: float, c: float) -> float:
    """``P(V <= speed)`` for a Weibull mean-wind climate of shape ``k`` [-] and scale ``c``
    [m/s]; 0 for a NaN speed (not operable at any tested speed)."""
    if not (k > 0 and c > 0 and math.isfinite(k) and math.isfinite(c)):
        raise SweepError(f"Weibull climate needs k > 0 and c > 0, got k={k!r}, c={c!r}")
    return 0.0 if math.isnan(speed) else float(weibull_min.cdf(speed, k, scale=c))


@dataclass
class Envelope:
    """Result of :func:`operability_envelope`.

    Attributes
    ----------
    cells : DataFrame
        One row per group and tested speed: group columns, ``speed`` [m/s], ``n_ok``,
        ``n_failed``, ``p95`` (of the metric), ``operable``.
    summary : DataFrame
        One row per group: group columns, ``envelope_speed`` [m/s], ``first_failing_speed``
        [m/s], ``limited_by``, ``n_runs``, ``n_failed`` and ``operable_fraction`` with a climate.
    tolerance : float
        Sway tolerance [rad] (in the metric's unit).
    metric, speed : str
        Columns of the results used as the peak sway and the mean wind speed.
    group : list of str
    weibull : tuple (k, c) or None
    """

    cells: pd.DataFrame
    summary: pd.DataFrame
    tolerance: float
    metric: str
    speed: str
    group: list[str]
    weibull: tuple[float, float] | None = None

    def to_text(self) -> str:
        """The summary as an aligned text table."""
        return self.summary.to_string(index=False, float_format=lambda x: f"{x:.4g}")

    def save(self, directory: str | Path) -> list[Path]:
        """Write ``envelope.csv`` (summary), ``envelope_cells.csv`` and ``envelope.png``."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        paths = [out / "envelope.csv", out / "envelope_cells.csv", out / "envelope.png"]
        for table, path in ((self.summary, paths[0]), (self.cells, paths[1])):
            with atomic_write(path, newline="") as fh:
                table.to_csv(fh, index=False)
        with atomic_path(paths[2]) as tmp:
            plot_envelope(self).savefig(tmp, dpi=120)
        return paths

    def __repr__(self) -> str:
        return (f"Envelope({len(self.summary)} groups, tolerance={self.tolerance:g}, "
                f"metric={self.metric!r}, speed={self.speed!r})")


def _label(group: list[str], key: tuple) -> str:
    return ", ".join(f"{g}={v}" for g, v in zip(group, key, strict=True)) or "all runs"


def operability_envelope(results: pd.DataFrame | str | Path, tolerance: float,
                         metric: str = "sway_peak_rad", speed: str = "wind_speed",
                         group: list[str] | None = None, quantile: float = 95.0,
                         bin_width: float | None = None,
                         weibull: tuple[float, float] | None = None) -> Envelope:
    """The envelope of a results table (see the module docstring).

    Parameters
    ----------
    results : DataFrame or path
        Sweep results (one row per run, with ``status``).
    tolerance : float
        Sway tolerance [rad]: a speed is operable if ``P95 < tolerance``.
    metric, speed : str
        Peak-sway and mean-wind-speed columns.
    group : list of str, optional
        Columns that define a group; default :func:`default_group`.
    quantile : float
        Percentile [%] of the metric over a cell (95).
    bin_width : float, optional
        For random designs: speeds are put in bins ``[i w, (i+1) w)`` labelled by their lower
        edge ``i w`` (conservative: a bin is judged by runs at speeds at or above its label).
    weibull : (k, c), optional
        Wind climate: Weibull shape [-] and scale [m/s] of the mean wind speed.
    """
    table = results if isinstance(results, pd.DataFrame) else read_results(results)
    if not (isinstance(tolerance, (int, float)) and tolerance > 0 and math.isfinite(tolerance)):
        raise SweepError(f"tolerance must be a finite number > 0, got {tolerance!r}")
    if not 0 < quantile <= 100:
        raise SweepError(f"quantile must be in (0, 100], got {quantile!r}")
    group = default_group(table) if group is None else list(group)
    for col in [speed, STATUS, *group]:
        if col not in table.columns:
            raise SweepError(f"results have no column {col!r} (columns: "
                             f"{', '.join(map(str, table.columns))})")
    ok = table[STATUS] == "ok"
    if ok.any() and metric not in table.columns:
        raise SweepError(f"results have no metric column {metric!r}")
    speeds = pd.to_numeric(table[speed], errors="coerce")
    if speeds.isna().any():
        raise SweepError(f"column {speed!r} holds non-numeric speeds")
    if bin_width is not None:
        if not bin_width > 0:
            raise SweepError(f"bin_width must be > 0, got {bin_width!r}")
        speeds = np.floor(speeds / bin_width) * bin_width
    work = table.assign(_speed=speeds, _ok=ok,
                        _metric=pd.to_numeric(table.get(metric), errors="coerce")
                        if metric in table.columns else np.nan)

    cells, summary = [], []
    grouped = work.groupby(group, sort=True, dropna=False) if group else [((), work)]
    for key, sub in grouped:
        key = key if isinstance(key, tuple) else (key,)
        head = dict(zip(group, key, strict=True))
        env, first_fail, failing_seen = math.nan, math.nan, False
        for v, cell in sub.groupby("_speed", sort=True):
            values = cell.loc[cell["_ok"], "_metric"].to_numpy(dtype=float)
            values = values[np.isfinite(values)]
            p = float(np.percentile(values, quantile)) if len(values) else math.nan
            passed = bool(len(values)) and p < tolerance
            cells.append({**head, "speed": float(v), "n_ok": len(values),
                          "n_failed": int((~cell["_ok"]).sum()), "p95": p, "operable": passed})
            if not failing_seen:
                if passed:
                    env = float(v)
                else:
                    failing_seen, first_fail = True, float(v)
        row = {**head, "envelope_speed": env, "first_failing_speed": first_fail,
               "limited_by": "tolerance" if failing_seen else "tested range",
               "n_runs": len(sub), "n_failed": int((~sub["_ok"]).sum())}
        if weibull is not None:
            row["operable_fraction"] = operable_fraction(env, *weibull)
        summary.append(row)
    return Envelope(pd.DataFrame(cells), pd.DataFrame(summary), float(tolerance), metric, speed,
                    group, None if weibull is None else (float(weibull[0]), float(weibull[1])))


def plot_envelope(envelope: Envelope) -> Figure:
    """``P95`` of the peak sway against the mean wind speed per group, the tolerance and each
    group's envelope speed; with a climate, the Weibull density on a second axis."""
    from matplotlib.figure import Figure  # no pyplot: works without a display

    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    ax = fig.add_subplot()
    cells, group = envelope.cells, envelope.group
    parts = cells.groupby(group, sort=True, dropna=False) if group else [((), cells)]
    for key, sub in parts:
        key = key if isinstance(key, tuple) else (key,)
        summary = envelope.summary
        for g, k in zip(group, key, strict=True):
            summary = summary[summary[g] == k]
        env = float(summary["envelope_speed"].iloc[0])
        line, = ax.plot(sub["speed"], sub["p95"], "o-", label=f"{_label(group, key)}: "
                        f"V_env = {env:.3g} m/s")
        if math.isfinite(env):
            ax.axvline(env, color=line.get_color(), ls=":", lw=1)
    ax.axhline(envelope.tolerance, color="k", ls="--", lw=1,
               label=f"tolerance {envelope.tolerance:g}")
    ax.set_xlabel(f"mean wind speed ({envelope.speed}) [m/s]")
    ax.set_ylabel(f"P95 of {envelope.metric}")
    ax.set_title("Operability envelope")
    if envelope.weibull is not None:
        k, c = envelope.weibull
        lo, hi = ax.get_xlim()
        v = np.linspace(max(lo, 0.0), hi, 200)
        ax2 = ax.twinx()
        ax2.fill_between(v, weibull_min.pdf(v, k, scale=c), color="0.5", alpha=0.2)
        ax2.set_ylabel(f"Weibull density (k={k:g}, c={c:g} m/s) [s/m]")
        ax2.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig
