"""Speed of the state estimator: one EKF step (target ≤ 0.2 ms) and the sensor model.

On ``shipyard_gantry`` (8 model states + hook wind + anemometer wind + bias = 14; on a chain's
twin the EKF would be a symbolic covariance algebra too large to compile in reasonable time, so
the chain and multi-rope cranes' filter runs on the MPC's reduced pendulum), the per-call time of

* ``ekf step compiled`` -- :meth:`mpc.crane.estimator.CraneEKF.step` (RK4 transition over 0.1 s, its
  Jacobian, covariance prediction, the update in Joseph form, the wind force), compiled with gcc;
* ``ekf step vm`` -- the same Function run by the CasADi virtual machine (what runs without a
  compiler), side by side in the same process, so their ratio is fair;
* ``bank step`` -- :meth:`mpc.crane.estimator.WindModelBank.step`: the two hook-wind models'
  compiled filter steps and their weighing, what the closed loop runs per sample (the target
  applies to it);
* ``sensors`` -- :meth:`crane_pin.sensors.SensorSuite.measure` with the realistic set.

Medians over ``REPEAT`` passes of ``NUMBER`` calls each, wall time and process CPU time (the
machine is shared: CPU time is disturbed less). Writes benchmarks/results/estimation.json.

    python benchmarks/estimation.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from crane_pin.model import load
from crane_pin.sensors import SensorSuite, preset
from crane_pin.wind import ConstantWind
from mpc.crane.estimator import CraneEKF, WindModelBank

RESULTS = Path(__file__).resolve().parent / "results" / "estimation.json"
CRANES = ("shipyard_gantry",)
TARGET_MS = 0.2


def _timed(fn, number: int, repeat: int) -> dict:
    """Median [ms per call] of wall and CPU time over ``repeat`` passes of ``number`` calls."""
    wall, cpu = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(number):
            fn()
        wall.append((time.perf_counter() - w0) / number * 1e3)
        cpu.append((time.process_time() - c0) / number * 1e3)
    return {"wall_ms": statistics.median(wall), "cpu_ms": statistics.median(cpu)}


def measure(name: str, number: int, repeat: int) -> dict:
    crane = load(name)
    suite = SensorSuite(crane, preset("realistic"))
    suite.reset(ConstantWind(10.0))
    out = {"crane": name}
    for label, compiled in (("compiled", True), ("vm", False)):
        ekf = CraneEKF(crane, 0.1, suite.noise_std, latency=0.05, compiled=compiled)
        if compiled and not ekf.compiled:
            out["note"] = "no C compiler: the compiled row ran in the VM"
        x0 = np.concatenate([crane.q0, np.zeros(crane.nv)])
        ekf.initialize(x0, np.array([10.0, 0.0]))
        y = suite.measure(0.0, crane.q0, np.zeros(crane.nv))
        u = np.zeros(len(crane.actuators))
        n = number if compiled else max(1, number // 10)
        out[f"ekf_step_{label}"] = _timed(lambda e=ekf, u=u, y=y: e.step(u, y), n, repeat)
        out["states"] = ekf.nz
        out["substeps"] = ekf.substeps
        if compiled:
            bank = WindModelBank(ekf)
            bank.initialize(x0, np.array([10.0, 0.0]))
            out["bank_models"] = len(bank.filters)
            out["bank_step_compiled"] = _timed(lambda b=bank, u=u, y=y: b.step(u, y), n, repeat)
    out["vm_over_compiled_cpu"] = (out["ekf_step_vm"]["cpu_ms"]
                                   / out["ekf_step_compiled"]["cpu_ms"])
    # the clock advances as in a run (at one repeated time the latency buffer is never trimmed
    # and grows with every call)
    clock = iter(np.arange(1.0, 1.0 + 0.1 * (number * repeat + 1), 0.1))
    out["sensors"] = _timed(lambda: suite.measure(float(next(clock)), crane.q0,
                                                  np.zeros(crane.nv)), number, repeat)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer calls per pass")
    args = parser.parse_args()
    number, repeat = (200, 5) if args.quick else (2000, 7)
    rows = [measure(name, number, repeat) for name in CRANES]
    print(f"{'crane':24s} {'states':>6s} {'ekf compiled wall/cpu [ms]':>28s} "
          f"{'bank wall/cpu [ms]':>20s} {'ekf vm cpu [ms]':>16s} {'vm/compiled':>12s} "
          f"{'sensors cpu [ms]':>17s}")
    for r in rows:
        c, v, b = r["ekf_step_compiled"], r["ekf_step_vm"], r["bank_step_compiled"]
        print(f"{r['crane']:24s} {r['states']:6d} {c['wall_ms']:13.4f} / {c['cpu_ms']:.4f}"
              f"{b['wall_ms']:11.4f} / {b['cpu_ms']:.4f}"
              f"{v['cpu_ms']:17.4f} {r['vm_over_compiled_cpu']:12.1f} "
              f"{r['sensors']['cpu_ms']:17.4f}")
    bank = rows[0]["bank_step_compiled"]["cpu_ms"]
    print(f"target: estimator step (the {rows[0]['bank_models']}-model bank) <= {TARGET_MS} ms "
          f"on shipyard_gantry: {bank:.4f} ms CPU ({'met' if bank <= TARGET_MS else 'NOT met'}; "
          f"one filter {rows[0]['ekf_step_compiled']['cpu_ms']:.4f} ms)")
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps({"rows": rows, "target_ms": TARGET_MS,
                                   "number": number, "repeat": repeat,
                                   "machine": platform.platform(),
                                   "python": platform.python_version()}, indent=2))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
