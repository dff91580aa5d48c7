"""Sweep throughput (2 local dask workers vs serial) and the fast path's real-time factor.

1. The same sweep (shipyard gantry, Kaimal wind, ``N_RUNS`` runs of ``RUN_S`` simulated seconds)
   run serially in this process and on a ``LocalCluster`` of 2 single-threaded worker processes.
   The dask throughput is measured with the cluster up and crane-pin imported on the workers
   (what a long sweep amortises), best of 3 alternating serial/dask repeats, and once end to
   end (cluster start-up included).
   Target: dask throughput >= 1.7 x serial on this 2-core machine.
2. One 60 s open-loop run of the one-link crane in Kaimal turbulence by the Pinocchio path
   (:func:`crane_pin.simulation.simulate`) and by the fast path (compiled twin, ``mapaccum`` of
   RK4 steps, :class:`crane_pin.sweep.FastSimulator`): wall time of the whole call (wind sampling
   and outputs included), real-time factor and the largest hook difference.
   Target: fast path >= 10 000 x real time, hook difference <= 1 mm.

Writes benchmarks/results/sweep.json.
"""

from __future__ import annotations

import os

# Dask's nanny starts every worker with one BLAS/OpenMP thread; give the serial run and the
# plain-process ceiling the same, before numpy loads, so all three do the same work.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import json
import multiprocessing
import tempfile
import time
from pathlib import Path

import numpy as np

from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.sweep import FastSimulator, SweepSpec, run_sweep
from crane_pin.sweep.runner import dask_client
from crane_pin.wind import parse_wind_spec

N_RUNS = 24
RUN_S = 120.0
WIND = "kaimal:{wind_speed}:ti=0.15:seed={seed}:duration=600"


def sweep_spec() -> SweepSpec:
    return SweepSpec.from_dict({"name": "bench", "base": {
        "crane": "shipyard_gantry", "duration": RUN_S, "wind": WIND, "controller": "none"},
        "grid": {"wind_speed": [4.0, 8.0, 12.0], "seed": {"range": N_RUNS // 3}}})


def _warm() -> None:
    # what every worker does once in a long sweep: import the physics and build the crane
    from crane_pin.sweep.task import build_crane

    build_crane({"crane": "shipyard_gantry"})


def _serial_rate(spec: SweepSpec, path: Path) -> float:
    _warm()
    return run_sweep(spec, path, serial=True, progress=None).throughput


def measure_hardware_ceiling(workdir: Path) -> float:
    """Throughput of two plain processes each running the whole serial sweep at once, over one
    such process: what two cores of this machine give for this work with no dask at all."""
    spec = sweep_spec()
    one = _serial_rate(spec, workdir / "alone.csv")
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        rates = pool.starmap(_serial_rate, [(spec, workdir / f"pair{i}.csv") for i in (0, 1)])
    return sum(rates) / one


def measure_throughput(workdir: Path, repeats: int = 3) -> dict:
    """Best of ``repeats`` alternating serial / dask sweeps (the machine is shared: other jobs
    only ever slow a measurement down), each into a new results file."""
    spec = sweep_spec()
    _warm()
    serial, warm = [], []
    t0 = time.perf_counter()
    with dask_client(workers=2) as client:
        up = time.perf_counter() - t0
        client.run(_warm)
        for i in range(repeats):
            serial.append(run_sweep(spec, workdir / f"serial{i}.csv", serial=True,
                                    progress=None).throughput)
            warm.append(run_sweep(spec, workdir / f"dask{i}.csv", client=client,
                                  progress=None).throughput)
    cold_t0 = time.perf_counter()
    cold = run_sweep(spec, workdir / "dask_cold.csv", workers=2, progress=None, log=None)
    cold_rate = cold.ran / (time.perf_counter() - cold_t0)
    return {"runs": cold.ran, "simulated_s_per_run": RUN_S, "repeats": repeats,
            "serial_runs_per_s": max(serial), "serial_all": serial,
            "dask2_runs_per_s": max(warm), "dask2_all": warm,
            "speedup": max(warm) / max(serial),
            "dask2_end_to_end_runs_per_s": cold_rate,
            "end_to_end_speedup": cold_rate / max(serial),
            "cluster_start_s": up}


def measure_fast_path(workdir: Path, repeats: int = 20) -> dict:
    crane = load("shipyard_gantry")
    wind = parse_wind_spec("kaimal:12:ti=0.15:seed=3:duration=600")
    t0 = time.perf_counter()
    fast = FastSimulator(crane, cache_dir=workdir)
    build = time.perf_counter() - t0
    q0 = {"rope_1_sway_x": 0.05}
    fast.simulate(wind, 60.0, q0=q0)

    def wall(fn, repeats: int = repeats) -> float:
        # the minimum: the machine is shared, and other load only ever adds time
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return min(times)

    ref = simulate(crane, wind=wind, duration=60.0, q0=q0)
    got = fast.simulate(wind, 60.0, q0=q0)
    pin_wall = wall(lambda: simulate(crane, wind=wind, duration=60.0, q0=q0), 3)
    fast_wall = wall(lambda: fast.simulate(wind, 60.0, q0=q0))
    return {"crane": crane.name, "duration_s": 60.0, "dt_s": got.info["dt"], "steps": len(got) - 1,
            "build_and_compile_s": build,
            "pinocchio_wall_s": pin_wall, "pinocchio_real_time_factor": 60.0 / pin_wall,
            "fast_wall_s": fast_wall, "fast_real_time_factor": 60.0 / fast_wall,
            "fast_loop_real_time_factor": got.info["real_time_factor"],
            "speedup": pin_wall / fast_wall,
            "max_hook_difference_m": float(np.max(np.linalg.norm(got.hook - ref.hook, axis=1)))}


def main() -> None:
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        fast = measure_fast_path(Path(tmp))
        sweep = measure_throughput(Path(tmp))
        sweep["two_process_ceiling"] = measure_hardware_ceiling(Path(tmp))
    print(f"Sweep: {sweep['runs']} runs x {RUN_S:g} s simulated (shipyard_gantry, Kaimal)")
    print(f"  {'mode':28s} {'runs/s':>8s} {'x serial':>9s}")
    print(f"  {'serial':28s} {sweep['serial_runs_per_s']:8.2f} {1.0:9.2f}")
    print(f"  {'dask, 2 workers (warm)':28s} {sweep['dask2_runs_per_s']:8.2f} "
          f"{sweep['speedup']:9.2f}   (target >= 1.7)")
    print(f"  {'dask, 2 workers (end to end)':28s} {sweep['dask2_end_to_end_runs_per_s']:8.2f} "
          f"{sweep['end_to_end_speedup']:9.2f}   (cluster start {sweep['cluster_start_s']:.1f} s)")
    print(f"  {'2 plain processes (ceiling)':28s} {'':8s} {sweep['two_process_ceiling']:9.2f}"
          "   (no dask: what this machine's two cores give)")
    print(f"Fast path: {fast['crane']}, 60 s run, dt = {fast['dt_s']:g} s, "
          f"{fast['steps']} steps (build + compile {fast['build_and_compile_s']:.2f} s)")
    print(f"  {'engine':28s} {'wall [ms]':>10s} {'x real time':>12s}")
    print(f"  {'pinocchio (Python RK4)':28s} {1e3 * fast['pinocchio_wall_s']:10.2f} "
          f"{fast['pinocchio_real_time_factor']:12.0f}")
    print(f"  {'fast (compiled mapaccum)':28s} {1e3 * fast['fast_wall_s']:10.3f} "
          f"{fast['fast_real_time_factor']:12.0f}   (target >= 10000; loop alone "
          f"{fast['fast_loop_real_time_factor']:.0f})")
    print(f"  speed-up {fast['speedup']:.0f}x, max hook difference "
          f"{fast['max_hook_difference_m']:.2e} m (target <= 1e-3)")
    out = Path(__file__).parent / "results" / "sweep.json"
    out.parent.mkdir(exist_ok=True)
    # other jobs on the shared machine steal the second core: record the load seen
    out.write_text(json.dumps({"sweep": sweep, "fast_path": fast,
                               "load_average_1min": [load_before, os.getloadavg()[0]]},
                              indent=2) + "\n")
    print(f"load average (1 min) before/after: {load_before:.2f} / {os.getloadavg()[0]:.2f}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
