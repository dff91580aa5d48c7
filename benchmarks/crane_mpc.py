"""Crane NMPC solve times (3-D 1-link twin, reduced pendulum, 8-link chain, INTECO lab crane), the
README gust run under each wind forecast (late solves, backup QPs) and the closed-loop quality
targets.

Prints two tables and writes benchmarks/results/crane_mpc.json.

Usage::

    python benchmarks/crane_mpc.py            # 20 s runs, 60 s transport, 40 s resonant hold
    python benchmarks/crane_mpc.py --quick    # 10 s runs, 30 s hold, 30 s gust, no chain twin
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.simulation.metrics import closed_loop_stats, format_table
from crane_pin.wind import ConstantWind
from mpc import scenarios
from mpc.crane_nmpc import CraneMPC

RESULTS = Path(__file__).parent / "results" / "crane_mpc.json"


def solve_times(crane_name: str, model: str, duration: float, target=(10.0, 0.0),
                wind: float = 12.0) -> dict:
    """Per-step wall time [ms] of the MPC moving the hook to ``target`` in steady wind."""
    crane = load(crane_name)
    t0 = time.perf_counter()
    ctrl = CraneMPC(crane, list(target), forecast="persistence", model=model)
    build = time.perf_counter() - t0
    traj = simulate(crane, ctrl, ConstantWind(wind), duration=duration)
    s = ctrl.summary()
    return {"crane": crane_name, "model": model, "nx": ctrl.model.nx, "nu": ctrl.model.nu,
            "N": ctrl.ocp.N, "dt": ctrl.ocp.dt, "substeps": ctrl.ocp.substeps,
            **s["solve_time_ms"], "cold_ms": s["nmpc"]["cold_ms"], "build_s": build,
            "fallbacks": s["fallbacks"],
            "violations": closed_loop_stats(traj, crane, list(target))["constraint_violations"]}


def gust_forecasts(duration: float = 60.0) -> list[dict]:
    """The README gust run (``--wind "const:12,gust:0:+6:t0=20:rise=8" --target 20,0``) under each
    forecast: late solves and backup-QP calls at the default deadline (half the control period).
    """
    from crane_pin.wind.spec import parse_wind_spec

    crane = load("shipyard_gantry")
    rows = []
    for forecast in ("perfect", "persistence", "ar"):
        ctrl = CraneMPC(crane, [20.0, 0.0], forecast=forecast, name=f"mpc[{forecast}]")
        wind = parse_wind_spec("const:12,gust:0:+6:t0=20:rise=8")
        traj = simulate(crane, ctrl, wind, duration=duration)
        s = ctrl.summary()
        rows.append({"forecast": forecast, **s["solve_time_ms"], "solves": s["solves"],
                     "fallbacks": s["fallbacks"], "late": s["late"],
                     "backup_qp_calls": s["backup_qp_calls"], "deadline_ms": s["max_wall_ms"],
                     "violations": closed_loop_stats(traj, crane, [20.0, 0.0])
                     ["constraint_violations"]})
    return rows


def quality(quick: bool) -> tuple[dict, list[dict]]:
    """The issue's quality targets: residual sway cut vs the trapezoid on the transport, hold
    error cut vs LQR at resonance, and the INTECO point-to-point move."""
    rows = []
    tr = scenarios.transport()
    base, mpc = tr.run("trapezoid")[1], tr.run("mpc")[1]
    hold = scenarios.resonant_hold(duration=30.0 if quick else 40.0)
    lqr, mpch = hold.run("lqr")[1], hold.run("mpc")[1]
    inteco = scenarios.inteco()
    i_trap, i_mpc = inteco.run("trapezoid")[1], inteco.run("mpc")[1]
    for scen, r in (("transport", base), ("transport", mpc), ("resonant-hold", lqr),
                    ("resonant-hold", mpch), ("inteco", i_trap), ("inteco", i_mpc)):
        rows.append({"scenario": scen, **r})
    targets = {
        "transport_residual_sway_cut": 1 - mpc["residual_sway_rad"] / base["residual_sway_rad"],
        "hold_error_cut_vs_lqr": 1 - mpch["hook_error_rms_m"] / lqr["hook_error_rms_m"],
        "mpc_violations": mpc["constraint_violations"] + mpch["constraint_violations"]
        + i_mpc["constraint_violations"],
        "mpc_fallbacks": mpc["fallbacks"] + mpch["fallbacks"] + i_mpc["fallbacks"],
    }
    return targets, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs, no chain twin")
    args = ap.parse_args()
    start = time.perf_counter()
    dur = 10.0 if args.quick else 20.0
    rows = [solve_times("shipyard_gantry", "twin", dur),
            solve_times("shipyard_gantry", "pendulum", dur),
            solve_times("shipyard_gantry_chain", "pendulum", dur),
            solve_times("inteco_3d_crane", "twin", 4.0, target=(0.2, 0.15), wind=0.0)]
    if not args.quick:
        rows.append(solve_times("shipyard_gantry_chain", "twin", 0.5))
    print(f"{'crane':<24}{'model':<10}{'nx':>4}{'nu':>3}{'N':>4}{'M':>3}{'median':>9}{'p99':>9}"
          f"{'max':>9}{'cold':>9}{'build s':>8}{'fallb':>6}{'viol':>5}")
    for r in rows:
        print(f"{r['crane']:<24}{r['model']:<10}{r['nx']:>4}{r['nu']:>3}{r['N']:>4}"
              f"{r['substeps']:>3}{r['median']:>9.2f}{r['p99']:>9.2f}{r['max']:>9.2f}"
              f"{r['cold_ms']:>9.1f}{r['build_s']:>8.1f}{r['fallbacks']:>6}{r['violations']:>5}")
    gust = gust_forecasts(30.0 if args.quick else 60.0)
    print(f"\ngust run  {'forecast':<12}{'median':>9}{'p99':>9}{'max':>9}{'late':>6}"
          f"{'backup':>7}{'fallb':>6}{'viol':>5}")
    for r in gust:
        print(f"{'':<10}{r['forecast']:<12}{r['median']:>9.2f}{r['p99']:>9.2f}{r['max']:>9.2f}"
              f"{r['late']:>6}{r['backup_qp_calls']:>7}{r['fallbacks']:>6}{r['violations']:>5}")
    targets, qrows = quality(args.quick)
    for scen in dict.fromkeys(r["scenario"] for r in qrows):
        print(f"\n{scen}")
        print(format_table([r for r in qrows if r["scenario"] == scen]))
    print(json.dumps(targets, indent=1))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"quick": args.quick, "solve_times_ms": rows,
                                   "gust_forecasts": gust, "quality_targets": targets,
                                   "quality": qrows}, indent=2))
    print(f"done in {time.perf_counter() - start:.0f} s; wrote {RESULTS}")


if __name__ == "__main__":
    main()
