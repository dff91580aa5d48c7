"""Speed of the numeric crane dynamics and of the simulator, and the default step's accuracy.

Table 1, per rope link count (1, 8, 20; the ``shipyard_gantry`` spec with ``n_links`` changed):
``pin.aba`` from Python with external forces, and ``CraneDynamics.acceleration`` (friction, drag
on every rope link and the hook, a constant wind field), µs per call.

Table 2, per shipped crane (``shipyard_gantry``, ``shipyard_gantry_chain``): a 20 s run at the
default settings with a 10 m/s wind at 30° and 0.1 rad / −0.05 rad initial sway. Real-time
factor = simulated seconds per wall second of the integration loop (``info["real_time_factor"]``)
and of the whole ``simulate`` call (including the Trajectory post-processing); accuracy = largest
hook position error over the run against the same run at a 10× finer step. Targets: ≥ 300× for
one link, ≥ 30× for the 8-link chain, at ≤ 1 mm. "RTF cpu" divides by the process CPU time
instead, which a loaded machine disturbs less. The last columns give the hook error at 1.5, 2 and
2.5 times the default step (each against its own 10× finer run), to show the headroom.

Timings take the best of several repeats (the machine is shared). Writes
benchmarks/results/simulation.json.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import time
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

from crane_pin.description import shipped_spec, to_urdf
from crane_pin.dynamics import CraneDynamics
from crane_pin.exceptions import SimulationError
from crane_pin.model import load, load_urdf_string
from crane_pin.simulation import simulate
from crane_pin.wind.constant import ConstantWind

RESULTS = Path(__file__).resolve().parent / "results" / "simulation.json"
LINKS = (1, 8, 20)
CRANES = {"shipyard_gantry": 300.0, "shipyard_gantry_chain": 30.0}
WIND = ConstantWind(10.0, 30.0)
SWAY = {"rope_1_sway_x": 0.1, "rope_1_sway_y": -0.05}
DURATION = 20.0
STEP_STUDY = (1.5, 2.0, 2.5)


def _per_call_us(fn, number: int = 2000, repeat: int = 5) -> float:
    """Best CPU time per call [µs] (process time: robust to other jobs on a shared machine)."""
    best = min(timeit.repeat(fn, number=number, repeat=repeat, timer=time.process_time))
    return best / number * 1e6


def measure_dynamics(n_links: int) -> dict:
    base = shipped_spec("shipyard_gantry")
    spec = dataclasses.replace(base, name=f"gantry_{n_links}",
                               rope=dataclasses.replace(base.rope, n_links=n_links))
    crane = load_urdf_string(to_urdf(spec), spec.name)
    dyn = CraneDynamics(crane)
    rng = np.random.default_rng(1)
    q = crane.q0 + np.concatenate([[0, 0], rng.uniform(-0.1, 0.1, crane.nq - 2)])
    v = rng.uniform(-0.2, 0.2, crane.nv)
    u = np.array([1e4, -5e3])
    tau = dyn.joint_torques(v, u)
    pin.forwardKinematics(dyn.model, dyn.data, q, v)
    fext, _ = dyn.drag.external_forces(dyn.data, np.tile([8.0, 4.0], (len(dyn.drag), 1)))
    data = dyn.model.createData()
    return {
        "rope_links": n_links, "nv": crane.nv, "drag_bodies": len(dyn.drag),
        "pin_aba_us": _per_call_us(lambda: pin.aba(dyn.model, data, q, v, tau, fext)),
        "acceleration_us": _per_call_us(lambda: dyn.acceleration(q, v, u, WIND, 0.0), 500),
    }


def measure_simulation(name: str, target: float, repeat: int = 3) -> dict:
    crane = load(name)
    runs = []
    for _ in range(repeat):
        start, cpu = time.perf_counter(), time.process_time()
        traj = simulate(crane, wind=WIND, duration=DURATION, q0=SWAY)
        runs.append((traj.info["real_time_factor"], DURATION / (time.perf_counter() - start),
                     DURATION / (time.process_time() - cpu)))
    loop_rtf, call_rtf, cpu_rtf = (max(r[i] for r in runs) for i in range(3))
    dt = traj.info["dt"]
    fine = simulate(crane, wind=WIND, duration=DURATION, q0=SWAY, dt=dt / 10)
    error = float(np.max(np.linalg.norm(traj.hook - fine.hook[::10], axis=1)))
    # how much larger a step would still hold 1 mm (for tuning the default)
    larger = {}
    for factor in STEP_STUDY:
        step = DURATION / round(DURATION / (factor * dt))  # a whole number of steps
        try:
            coarse = simulate(crane, wind=WIND, duration=DURATION, q0=SWAY, dt=step)
        except SimulationError:  # past RK4's stability limit on the fastest mode
            larger[f"{factor}x"] = math.inf
            continue
        ref = simulate(crane, wind=WIND, duration=DURATION, q0=SWAY, dt=step / 10)
        larger[f"{factor}x"] = float(np.max(np.linalg.norm(coarse.hook - ref.hook[::10],
                                                           axis=1))) * 1e3
    return {"crane": name, "dt_s": dt, "steps": len(traj) - 1, "rtf_loop": loop_rtf,
            "rtf_call": call_rtf, "rtf_call_cpu": cpu_rtf, "rtf_target": target,
            "hook_error_mm": error * 1e3, "hook_error_mm_at_larger_steps": larger,
            "meets_target": bool(loop_rtf >= target and error <= 1e-3)}


def main() -> None:
    dynamics = [measure_dynamics(n) for n in LINKS]
    print(f"{'links':>5} {'nv':>4} {'drag':>4} {'pin.aba [µs]':>13} {'acceleration [µs]':>18}")
    for r in dynamics:
        print(f"{r['rope_links']:5d} {r['nv']:4d} {r['drag_bodies']:4d} {r['pin_aba_us']:13.2f} "
              f"{r['acceleration_us']:18.2f}")
    print()
    sims = [measure_simulation(name, target) for name, target in CRANES.items()]
    print(f"{'crane':<24} {'dt [s]':>9} {'steps':>6} {'RTF loop':>9} {'RTF call':>9} "
          f"{'RTF cpu':>8} {'target':>7} {'hook err [mm]':>14} {'ok':>3}   "
          + " ".join(f"{'err@' + str(f) + 'dt':>10}" for f in STEP_STUDY))
    for r in sims:
        print(f"{r['crane']:<24} {r['dt_s']:9.4g} {r['steps']:6d} {r['rtf_loop']:9.1f} "
              f"{r['rtf_call']:9.1f} {r['rtf_call_cpu']:8.1f} {r['rtf_target']:7.0f} "
              f"{r['hook_error_mm']:14.4g} {'yes' if r['meets_target'] else 'NO':>3}   "
              + " ".join(f"{v:10.3g}" for v in r["hook_error_mm_at_larger_steps"].values()))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}, "
                   f"pinocchio {pin.__version__}",
        "settings": {"duration_s": DURATION, "wind": repr(WIND), "q0": SWAY},
        "dynamics": dynamics, "simulation": sims}, indent=2) + "\n")
    print(f"\nwrote {RESULTS}")


if __name__ == "__main__":
    main()
