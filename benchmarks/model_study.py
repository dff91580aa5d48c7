"""Cost of the model-hierarchy study (``crane-pin study models``, issue 14).

The default study: ``shipyard_gantry``, ``transport`` scenario, 60 s, every model (chains up to
8 links, stopping at convergence). Measured in one run, side by side:

- cold: the first study with an empty compiled-twin cache (``$CRANE_PIN_CACHE`` pointed at a
  fresh folder), so it includes building and compiling the driven Pinocchio models;
- warm: the same study again, median of 3 (wall and CPU time), the compiled models cached;
- per model: the study's ``cost_s_per_sim_s`` (integration wall time per simulated second),
  medians over the warm passes.

Target (issue 14): the default study under a minute on this machine. The machine is shared by
other jobs: CPU time beside wall time. Writes benchmarks/results/model_study.json.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from crane_pin.model import load
from crane_pin.studies import models as ms

PASSES = 3


def one_study() -> tuple[float, float, list[dict]]:
    crane = load("shipyard_gantry")
    wall, cpu = time.perf_counter(), time.process_time()
    study = ms.model_study(crane, ms.make_scenario(crane, "transport", 60.0))
    return time.perf_counter() - wall, time.process_time() - cpu, study.rows


def main() -> None:
    previous = os.environ.get("CRANE_PIN_CACHE")
    with tempfile.TemporaryDirectory() as cache:
        os.environ["CRANE_PIN_CACHE"] = cache
        cold_wall, cold_cpu, _ = one_study()
        warm = [one_study() for _ in range(PASSES)]
    if previous is None:
        os.environ.pop("CRANE_PIN_CACHE")
    else:
        os.environ["CRANE_PIN_CACHE"] = previous
    names = [r["model"] for r in warm[0][2]]
    per_model = {n: statistics.median(rows[i]["cost_s_per_sim_s"] for _, _, rows in warm)
                 for i, n in enumerate(names)}
    result = {
        "case": "shipyard_gantry, transport, 60 s, all models",
        "cold_wall_s": cold_wall, "cold_cpu_s": cold_cpu,
        "warm_wall_s_median": statistics.median(w for w, _, _ in warm),
        "warm_cpu_s_median": statistics.median(c for _, c, _ in warm),
        "passes": PASSES, "cost_s_per_sim_s_median": per_model,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, load "
                   f"{os.getloadavg()[0]:.1f}",
    }
    print(f"default study ({result['case']}):")
    print(f"  cold cache: {cold_wall:.1f} s wall, {cold_cpu:.1f} s CPU")
    print(f"  warm cache: {result['warm_wall_s_median']:.1f} s wall, "
          f"{result['warm_cpu_s_median']:.1f} s CPU (median of {PASSES})")
    print("| model | cost [s per simulated s] |\n|---|---|")
    for name, cost in per_model.items():
        print(f"| {name} | {cost:.4f} |")
    out = Path(__file__).parent / "results" / "model_study.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
