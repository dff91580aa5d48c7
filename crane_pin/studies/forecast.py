"""Forecast study: what a wind forecast is worth to the crane MPC (``crane-pin study forecast``).

Two parts:

* **Skill** (:func:`skill_study`): the RMS error of every forecaster's prediction of the wind at
  the hook against the lead time (0–10 s), replayed (:func:`crane_pin.wind.forecast.
  forecast_skill`) on held-out Kaimal turbulence seeds (12 m/s, intensity 15 %, at the hook
  height, blowing along the bridge) and on gust records (:func:`gust_record`).
* **Closed loop** (:func:`closed_loop_study`): the shipyard gantry under the MPC with each
  forecaster, with ideal and realistic sensors (:mod:`crane_pin.sensors`; the EKF of
  :mod:`mpc.crane.estimator` in the loop), on two scenarios (:func:`scenarios`):

  - ``transport-in-gust``: the block moved 15 m along the bridge in the gust record — 11 m/s with
    light turbulence and an unforecast 9 m/s 1-cos gust after the move;
  - ``hold-in-turbulence``: the hook held at its start in Kaimal turbulence (12 m/s, 15 %).

  Each row: hook error RMS over the last ``window`` seconds [m], residual sway after arrival
  (:func:`crane_pin.simulation.metrics.closed_loop_stats`) [rad], solves, fallbacks and late
  solves.

The physics core does not import :mod:`mpc`: the CLI passes ``controller_factory``
(:func:`mpc.make_controller`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from crane_pin.exceptions import SimulationError
from crane_pin.io import atomic_path
from crane_pin.model import load
from crane_pin.simulation.metrics import closed_loop_stats
from crane_pin.simulation.scenario import Scenario
from crane_pin.wind.base import WindField
from crane_pin.wind.forecast import forecast_skill, make_forecaster
from crane_pin.wind.gust import GustWind
from crane_pin.wind.recorded import RecordedWind
from crane_pin.wind.turbulence import TurbulentWind

CRANE = "shipyard_gantry"
#: Forecasters of the study (specs of :func:`crane_pin.wind.forecast.make_forecaster`).
FORECASTS = ("perfect", "upwind:150", "upwind:150:noise=0.5", "kalman", "ar", "smoothing",
             "persistence", "none")
#: Lead times of the skill curves [s].
LEADS = tuple(float(x) for x in np.arange(0.0, 10.0 + 1e-9, 0.5))
#: Held-out turbulence seeds of the skill study (the tests use others).
SKILL_SEEDS = (101, 102, 103)
#: Wind direction of the study [deg]: along the bridge (+y), the direction of the move.
DIRECTION_DEG = 90.0
#: NMPC options of the study's MPC (``nmpc_options`` of :class:`mpc.crane.controller.CraneMPC`,
#: unless the caller gives its own): the structured RTI path with sparse HPIPM. The default
#: general-sparse path (qrqp) answers in ~6 ms CPU, but when the plan rides the hard speed
#: bound qrqp reports success with that bound violated by ~1e-4 (a degenerate active set), the
#: KKT check rejects it and the osqp backup takes 100–350 ms CPU: the late solves at the 50 ms
#: deadline. HPIPM's interior point has no active set to degenerate: 8 ms median, 14–24 ms
#: worst step on the gusty transport (measured CPU; same hook error).
NMPC_OPTIONS = {"qpsol": "hpipm", "condensing": "sparse"}
#: ``controller_factory(name, crane, target, forecast=..., sensors=...) -> controller``.
ControllerFactory = Callable[..., object]


def gust_record(seed: int = 7, duration: float = 150.0, mean: float = 11.0, gust: float = 9.0,
                t0: float = 40.0, rise: float = 4.0, hold: float = 6.0,
                intensity: float = 0.05, z: float = 25.0) -> RecordedWind:
    """A gusty wind record at the hook: ``mean`` [m/s] with light Kaimal turbulence (intensity
    ``intensity``) and a 1-cos gust of ``gust`` [m/s] rising from ``t0`` in ``rise`` s, held
    ``hold`` s, blowing along the bridge; sampled at 10 Hz into a :class:`RecordedWind` (a
    record is taken as measured at the hook and travels frozen at its mean speed)."""
    t = np.arange(0.0, duration + 1e-9, 0.1)
    base = GustWind(mean, gust, t0=t0, rise=rise, hold=hold, direction_deg=DIRECTION_DEG)
    turb = TurbulentWind(mean, intensity, seed=seed, duration=duration + 60.0, z=z,
                         direction_deg=DIRECTION_DEG)
    values = base.sample(t) + turb.sample(t, z) - turb.mean_speed * np.array(
        [math.cos(math.radians(DIRECTION_DEG)), math.sin(math.radians(DIRECTION_DEG))])
    return RecordedWind(t, values)


def turbulence(seed: int, duration: float = 900.0, z: float = 25.0) -> TurbulentWind:
    """Kaimal turbulence of the study: 12 m/s, intensity 15 %, at height ``z`` [m]."""
    return TurbulentWind(12.0, 0.15, seed=seed, duration=duration, z=z,
                         direction_deg=DIRECTION_DEG)


def skill_study(forecasts: Sequence[str] = FORECASTS, seeds: Sequence[int] = SKILL_SEEDS,
                leads: Sequence[float] = LEADS, duration: float = 600.0,
                progress: Callable[[str], None] | None = None) -> list[dict]:
    """RMSE [m/s] per lead time of every forecaster, on turbulence seeds and gust records.

    Rows: ``case`` (``turbulence`` or ``gust``), ``forecast``, then ``rmse_<lead>`` per lead,
    averaged (root mean square) over the seeds. The hook is at the start of the shipped gantry's
    hook, 10 Hz issue times, 60 s warm-up.
    """
    crane = load(CRANE)
    hook = crane.hook_position(crane.q0)
    leads_arr = np.asarray(leads, dtype=float)
    cases: dict[str, list[WindField]] = {
        "turbulence": [turbulence(s, duration + 60.0, float(hook[2])) for s in seeds],
        "gust": [gust_record(seed=s, duration=duration) for s in seeds],
    }
    rows = []
    for case, winds in cases.items():
        for spec in forecasts:
            squared = np.zeros(leads_arr.size)
            for wind in winds:
                grid = np.arange(0.0, duration, 0.1)
                f = make_forecaster(spec, wind=wind)
                err = forecast_skill(f, wind, grid, leads_arr, point=hook, warmup=60.0,
                                     every=5)
                squared += err ** 2
            rmse = np.sqrt(squared / len(winds))
            rows.append({"case": case, "forecast": spec,
                         **{f"rmse_{lead:g}": float(e) for lead, e in zip(leads, rmse)}})
            if progress:
                progress(f"skill {case:10s} {spec:22s} RMSE at 0/5/10 s: {rmse[0]:.3f} / "
                         f"{np.interp(5.0, leads_arr, rmse):.3f} / {rmse[-1]:.3f} m/s")
    return rows


#: Closed-loop scenarios of the study.
SCENARIOS = ("transport-in-gust", "hold-in-turbulence")


def scenarios(duration: float = 100.0, window: float = 50.0) -> list[Scenario]:
    """``transport-in-gust`` (15 m along the bridge in :func:`gust_record`) and
    ``hold-in-turbulence`` (hold at the start in Kaimal turbulence)."""
    crane = load(CRANE)
    hook = crane.hook_position(crane.q0)
    move = hook[:2] + np.array([0.0, 15.0])
    return [Scenario("transport-in-gust", crane, gust_record(duration=duration + 30.0), move,
                     duration, dt=None, window=window),
            Scenario("hold-in-turbulence", crane, turbulence(5, duration + 60.0, float(hook[2])),
                     hook[:2].copy(), duration, dt=None, window=window)]


def run_closed_loop(scenario: Scenario, forecast: str, sensors: str,
                    controller_factory: ControllerFactory, **kw) -> dict:
    """One MPC run (:data:`NMPC_OPTIONS` unless ``kw`` gives ``nmpc_options``); the row of the
    closed-loop table (see the module docstring)."""
    kw.setdefault("nmpc_options", dict(NMPC_OPTIONS))
    ctrl = controller_factory("mpc", scenario.crane, scenario.target, forecast=forecast,
                              sensors=sensors, **kw)
    traj = scenario.simulate(ctrl)
    stats = closed_loop_stats(traj, scenario.crane, scenario.target,
                              controller=f"mpc[{forecast}]")
    last = traj.t >= scenario.duration - scenario.window
    err = np.linalg.norm(traj.hook[last, :2] - scenario.target, axis=1)
    est = traj.info["controller_stats"].get("estimator", {})
    return {"scenario": scenario.name, "forecast": forecast, "sensors": sensors,
            "hook_error_rms_m": float(np.sqrt(np.mean(err ** 2))),
            "hook_error_max_m": float(np.max(err)),
            "residual_sway_rad": stats["residual_sway_rad"],
            "solves": stats.get("solves"), "fallbacks": stats.get("fallbacks"),
            "late_solves": stats.get("late_solves"),
            "ekf_step_ms": est.get("step_ms_median")}


def closed_loop_study(controller_factory: ControllerFactory,
                      forecasts: Sequence[str] = FORECASTS,
                      sensors: Sequence[str] = ("ideal", "realistic"),
                      realistic_forecasts: Sequence[str] | None = None,
                      duration: float = 100.0, window: float = 50.0,
                      progress: Callable[[str], None] | None = None,
                      scenario_names: Sequence[str] = SCENARIOS, **kw) -> list[dict]:
    """The closed-loop table: every scenario (of ``scenario_names``) × forecaster × sensor set.

    ``realistic_forecasts`` limits the non-ideal sensor sets to those forecasters (default all);
    ``kw`` go to the controller factory (e.g. ``max_wall_ms``).
    """
    if not forecasts:
        raise SimulationError("forecast study: no forecasters given")
    rows = []
    for scenario in scenarios(duration, window):
        if scenario.name not in scenario_names:
            continue
        for sens in sensors:
            chosen = forecasts if sens == "ideal" or realistic_forecasts is None \
                else [f for f in forecasts if f in realistic_forecasts]
            for spec in chosen:
                row = run_closed_loop(scenario, spec, sens, controller_factory, **kw)
                rows.append(row)
                if progress:
                    progress(f"closed loop {scenario.name:18s} {sens:9s} {spec:22s} hook error "
                             f"{row['hook_error_rms_m']:.3f} m, residual sway "
                             f"{row['residual_sway_rad']:.4f} rad, fallbacks {row['fallbacks']}")
    return rows


def skill_table(rows: list[dict], leads: Sequence[float] = (0.0, 1.0, 2.0, 5.0, 10.0)) -> str:
    """Markdown table of the skill rows at a few lead times."""
    head = "| case | forecast | " + " | ".join(f"{lead:g} s" for lead in leads) + " |"
    lines = [head, "|" + "---|" * (len(leads) + 2)]
    for r in rows:
        lines.append(f"| {r['case']} | `{r['forecast']}` | "
                     + " | ".join(f"{r[f'rmse_{lead:g}']:.2f}" for lead in leads) + " |")
    return "\n".join(lines) + "\n"


def closed_loop_table(rows: list[dict]) -> str:
    """Markdown table of the closed-loop rows."""
    lines = ["| scenario | sensors | forecast | hook error RMS [m] | residual sway [rad] | "
             "fallbacks (late) |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['sensors']} | `{r['forecast']}` | "
                     f"{r['hook_error_rms_m']:.3f} | {r['residual_sway_rad']:.4f} | "
                     f"{r['fallbacks']} ({r['late_solves']}) |")
    return "\n".join(lines) + "\n"


def plot_skill(rows: list[dict], path) -> None:
    """RMSE against lead time, one panel per case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, axes = plt.subplots(1, len(cases), figsize=(5.5 * len(cases), 4), squeeze=False)
    for ax, case in zip(axes[0], cases):
        for r in rows:
            if r["case"] != case:
                continue
            keys = [k for k in r if k.startswith("rmse_")]
            ax.plot([float(k[5:]) for k in keys], [r[k] for k in keys], label=r["forecast"])
        ax.set(title=case, xlabel="lead [s]", ylabel="RMSE of the hook wind [m/s]")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def plot_closed_loop(rows: list[dict], path) -> None:
    """Hook error RMS per forecaster, grouped by scenario and sensor set."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = list(dict.fromkeys((r["scenario"], r["sensors"]) for r in rows))
    fig, axes = plt.subplots(1, len(groups), figsize=(4.5 * len(groups), 4), squeeze=False)
    for ax, (scen, sens) in zip(axes[0], groups):
        sel = [r for r in rows if (r["scenario"], r["sensors"]) == (scen, sens)]
        ax.barh([r["forecast"] for r in sel], [r["hook_error_rms_m"] for r in sel])
        ax.set(title=f"{scen}, {sens}", xlabel="hook error RMS [m]")
        ax.invert_yaxis()
        ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
