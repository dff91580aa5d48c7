"""Start-up of the command line and of the packages, in fresh interpreters.

Each case runs 5 times in a new interpreter (the one running this script, without a shell or a
pyenv shim in front), after one warm-up run that is not counted; the table gives the median wall
time and the median CPU time (user + system of the child) [s]. ``python -c pass`` is measured
beside them: the cost of the interpreter itself, which no change to crane-pin can remove.

Like a user's installed copy, the children may write and then read bytecode caches
(``PYTHONDONTWRITEBYTECODE`` is dropped from their environment; the warm-up run writes the
caches and the compiled-twin library of the shipyard gantry), so a module edited a minute ago is
not timed as a fresh compile.

Targets (issue 15): ``crane-pin --help`` and ``--version`` ≤ 0.25 s, ``crane-pin simulate``
start-up ≤ 0.8 s (measured as a 0.01-s run of the shipyard gantry written to a temporary CSV, so it
includes loading the crane and writing the file). On a shared machine the wall time follows the
load; CPU time is the figure to compare. Writes benchmarks/results/startup.json.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUNS = 5
CLI = "from crane_pin.cli import main; main()"


def measure(args: list[str]) -> tuple[float, float]:
    """Median wall and CPU time [s] of ``python args`` over :data:`RUNS` runs after a warm-up."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run([sys.executable, *args], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, env=env)
    walls, cpus = [], []
    for _ in range(RUNS):
        before = os.times()
        start = time.perf_counter()
        subprocess.run([sys.executable, *args], check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, env=env)
        walls.append(time.perf_counter() - start)
        after = os.times()
        cpus.append((after.children_user - before.children_user)
                    + (after.children_system - before.children_system))
    return statistics.median(walls), statistics.median(cpus)


def main() -> None:
    out = Path(tempfile.mkdtemp()) / "run.csv"
    cases = {
        "python -c pass": ["-c", "pass"],
        "crane-pin --help": ["-c", CLI, "--help"],
        "crane-pin --version": ["-c", CLI, "--version"],
        "crane-pin simulate --help": ["-c", CLI, "simulate", "--help"],
        "crane-pin simulate (0.01 s run)": ["-c", CLI, "simulate", "shipyard_gantry",
                                            "--duration", "0.01", "-o", str(out)],
        "import crane_pin": ["-c", "import crane_pin"],
        "import mpc": ["-c", "import mpc"],
    }
    rows = {}
    print(f"{'case':34s} {'wall [s]':>9s} {'CPU [s]':>8s}")
    for name, args in cases.items():
        wall, cpu = measure(args)
        rows[name] = {"wall_s": wall, "cpu_s": cpu}
        print(f"{name:34s} {wall:9.3f} {cpu:8.3f}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    result = {"benchmark": "startup", "runs": RUNS, "python": platform.python_version(),
              "machine": platform.machine(), "load_average_1min": load, "cases": rows}
    path = Path(__file__).parent / "results" / "startup.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"load average {load}; wrote {path}")


if __name__ == "__main__":
    main()
