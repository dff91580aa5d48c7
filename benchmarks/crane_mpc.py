"""Crane NMPC solve times (3-D 1-link twin, reduced pendulum, 8-link chain) and quality table.

Prints a table and writes benchmarks/results/crane_mpc.json.
"""

from __future__ import annotations

import json
from pathlib import Path

from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.simulation.metrics import closed_loop_stats
from crane_pin.wind import ConstantWind
from mpc import scenarios
from mpc.crane_nmpc import CraneMPC


def solve_times(crane_name: str, model: str, duration: float = 20.0) -> dict:
    crane = load(crane_name)
    ctrl = CraneMPC(crane, [10.0, 0.0], forecast="persistence", model=model)
    traj = simulate(crane, ctrl, ConstantWind(12.0), duration=duration)
    s = ctrl.summary()
    return {"crane": crane_name, "model": model, "nx": ctrl.model.nx, "N": ctrl.ocp.N,
            **s["solve_time_ms"], "cold_ms": s["nmpc"]["cold_ms"], "fallbacks": s["fallbacks"],
            "violations": closed_loop_stats(traj, crane, [10.0, 0.0])["constraint_violations"]}


def main() -> None:
    rows = [solve_times("shipyard_gantry", "twin"), solve_times("shipyard_gantry", "pendulum"),
            solve_times("shipyard_gantry_chain", "pendulum"),
            solve_times("shipyard_gantry_chain", "twin", duration=1.0)]
    print(f"{'crane':<24}{'model':<10}{'nx':>4}{'N':>4}{'median':>9}{'p99':>9}{'max':>9}"
          f"{'cold':>9}{'fallb':>6}")
    for r in rows:
        print(f"{r['crane']:<24}{r['model']:<10}{r['nx']:>4}{r['N']:>4}{r['median']:>9.2f}"
              f"{r['p99']:>9.2f}{r['max']:>9.2f}{r['cold_ms']:>9.1f}{r['fallbacks']:>6}")
    quality = {}
    tr = scenarios.transport()
    base, mpc = tr.run("trapezoid")[1], tr.run("mpc")[1]
    quality["residual_sway_cut"] = 1 - mpc["residual_sway_rad"] / base["residual_sway_rad"]
    hold = scenarios.resonant_hold()
    lqr, mpch = hold.run("lqr")[1], hold.run("mpc")[1]
    quality["hold_error_cut_vs_lqr"] = 1 - mpch["hook_error_rms_m"] / lqr["hook_error_rms_m"]
    print(json.dumps(quality, indent=1))
    out = Path(__file__).parent / "results" / "crane_mpc.json"
    out.write_text(json.dumps({"solve_times_ms": rows, "quality": quality}, indent=2))


if __name__ == "__main__":
    main()
