"""Speed and accuracy of the default simulator (error-controlled, compiled) beside RK4 loops.

Every crane starts with a random angle on every rope joint (seed 1; ±0.1 rad on one and three
links, ±0.05 rad on the 8-link chains, ±0.3 rad on the INTECO lab crane), so every mode swings,
and runs 20 s in a 10 m/s wind at 30° (INTECO: still air). Besides the shipped cranes, a user's
crane: ``cad_crane`` and ``cad_crane_chain`` are the CAD-exporter-style URDFs of tests/cad_crane.py
(foreign joint and link names, STL meshes by ``package://`` and relative path, loaded with their
role map and ``--package-dir``) with the one-link and 8-link physics. Columns, side by side in
one run:

- default: ``crane_pin.simulate`` at its defaults (dopri5, rtol 1e-7, atol 1e-8, the compiled
  twin's C driver): real-time factor of the whole call (CPU and wall, medians of 7 runs; JSON
  also the integration's own wall time), accepted steps, and the largest hook [mm] and joint
  [mrad or mm] deviation from the same run at rtol = 1e-11;
- closed loop: the same with a PD law on the gantry and trolley at 10 Hz (every instant a step
  boundary, the controller called from Python between compiled intervals), CPU median, its
  steps and trials, and its hook and joint deviation from the same closed loop at rtol = 1e-11
  (on INTECO the law's gains, set for the shipyard cranes, saturate the lab crane's drives 98 % of
  the time: a bang-bang loop in which any rounding flips a sign, so its deviation, ~50 mm and the
  same between rtol 1e-9 and 1e-11, measures the loop's sensitivity, not the integrator);
- pinocchio: the same integrator and tolerances on the Pinocchio path (``engine="pinocchio"``,
  ``CraneDynamics.rhs`` in Python), one run;
- rk4@default: the old default, fixed-step RK4 at :func:`default_step`, its errors;
- rk4 for the bar: the longest RK4 step (the default step divided by 1, 1.5, 2, 3, …) whose run
  keeps the hook within 0.1 mm and every joint within 0.1 mrad (found with the compiled RK4 fast
  path, which is the same scheme), and the real-time factor of a bare Python RK4 loop over
  ``pin.aba`` (no friction, no drag: a lower bound on any Python RK4 loop) at that step, medians
  of 3 runs, and the default's speed-up over it (CPU time).

Targets (issue 13): ≥ 1000× real time for one link, ≥ 200× for the 8-link chain, and faster than
the bare RK4 loop; judged on CPU time (the machine is shared, wall time is inflated by the
load). Table 1 gives per-call costs [µs, CPU]: ``dopri step`` is one trial step through the C
driver (six twin evaluations, error, step control, dense output) called from Python. Compare the
ratios, which are measured side by side. Writes benchmarks/results/simulation.json.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import statistics
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

from crane_pin.description import shipped_spec, to_urdf
from crane_pin.dynamics import CraneDynamics
from crane_pin.model import load, load_urdf_string
from crane_pin.simulation import simulate
from crane_pin.simulation.compiled import CompiledStepper
from crane_pin.simulation.integrators import default_step
from crane_pin.simulation.simulate import ATOL, RTOL, initial_state
from crane_pin.sweep.fastpath import FastSimulator
from crane_pin.wind.constant import ConstantWind

RESULTS = Path(__file__).resolve().parent / "results" / "simulation.json"
DURATION = 20.0
WIND = ConstantWind(10.0, 30.0)
TIGHT = {"rtol": 1e-11, "atol": 1e-12}
BAR = 1e-4  # 0.1 mm and 0.1 mrad
RK4_DIVISORS = (1, 1.5, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64)
REPEAT, BARE_REPEAT = 7, 3


class HoldPosition:
    """PD law on the gantry and trolley at 10 Hz (a cheap closed loop)."""

    control_dt = 0.1

    def __init__(self, crane) -> None:
        self.iv = crane.actuator_v_indices

    def __call__(self, t, q, v, wind):
        return -2e4 * q[self.iv] - 6e4 * v[self.iv]


def _cad(crane: str):
    """The CAD-exporter-style URDF of tests/cad_crane.py with ``crane``'s physics, loaded as a
    user would (role map, package folder): the one place a user's crane is built for the tests."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from cad_crane import ROLES, write_cad_crane

    folder = Path(tempfile.mkdtemp(prefix="crane_cad_"))
    return load(write_cad_crane(folder, crane), roles=ROLES, package_dirs=[folder])


def _links(n: int):
    base = shipped_spec("shipyard_gantry")
    spec = dataclasses.replace(base, name=f"gantry_{n}_links",
                               rope=dataclasses.replace(base.rope, n_links=n))
    return load_urdf_string(to_urdf(spec), spec.name)


#: name → (crane factory, start amplitude [rad], wind, real-time target or None)
CASES = {
    "shipyard_gantry": (lambda: load("shipyard_gantry"), 0.1, WIND, 1000.0),
    "gantry_3_links": (lambda: _links(3), 0.1, WIND, None),
    "shipyard_gantry_chain": (lambda: load("shipyard_gantry_chain"), 0.05, WIND, 200.0),
    "inteco_3d_crane": (lambda: load("inteco_3d_crane"), 0.3, None, None),
    "cad_crane": (lambda: _cad("shipyard_gantry"), 0.1, WIND, 1000.0),
    "cad_crane_chain": (lambda: _cad("shipyard_gantry_chain"), 0.05, WIND, 200.0),
}


def _start(crane, amplitude: float) -> dict[str, float]:
    rng = np.random.default_rng(1)
    return {crane.joint_names[crane.q_index(j)]: float(rng.uniform(-amplitude, amplitude))
            for j in crane.roles.rope_joints}


def _errors(traj, ref) -> tuple[float, float]:
    """Largest hook [m] and joint [rad or m] deviation of ``traj`` from ``ref`` on ``traj``'s
    rows (``ref``'s rows are as fine or finer, on the same grid)."""
    step = round((traj.t[1] - traj.t[0]) / (ref.t[1] - ref.t[0]))
    r_hook, r_q = ref.hook[::step], ref.q[::step]
    assert len(r_hook) == len(traj) and np.allclose(ref.t[::step], traj.t)
    return (float(np.max(np.linalg.norm(traj.hook - r_hook, axis=1))),
            float(np.max(np.abs(traj.q - r_q))))


def _per_call_us(fn, number: int = 2000, repeat: int = 5) -> float:
    """Median CPU time per call [µs]."""
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat,
                                           timer=time.process_time)) / number * 1e6


def measure_calls(crane) -> dict:
    dyn = CraneDynamics(crane)
    rng = np.random.default_rng(1)
    q = crane.q0 + np.concatenate([[0, 0], rng.uniform(-0.1, 0.1, crane.nq - 2)])
    v = rng.uniform(-0.2, 0.2, crane.nv)
    x, u = np.concatenate([q, v]), np.array([1e4, -5e3])
    data = dyn.model.createData()
    tau = dyn.joint_torques(v, u)
    stepper = CompiledStepper(crane, WIND, RTOL, ATOL, dyn.drag.rho,
                              dyn.friction.coulomb_velocity)
    k1 = stepper.derivative(0.0, x, u)
    start = np.concatenate([x, k1, [0.0, 0.01, 1e-4, 0.0]])
    state = start.copy()  # one array, as in a run (the engine checks a new one's layout)

    def one_trial() -> None:  # one trial of h = 0.01 s, accepted or not
        state[:] = start
        stepper.segment(state, u, 1.0, 0.01, 1, True)

    return {"crane": crane.name, "nv": crane.nv, "drag_bodies": len(dyn.drag),
            "pin_aba_us": _per_call_us(lambda: pin.aba(dyn.model, data, q, v, tau)),
            "crane_dynamics_rhs_us": _per_call_us(lambda: dyn.rhs(0.0, x, u, WIND), 500),
            "compiled_twin_us": _per_call_us(lambda: stepper.derivative(0.0, x, u)),
            "compiled_dopri_step_us": _per_call_us(one_trial)}


def _bare_rk4(model: pin.Model, x0: np.ndarray, h: float, n: int) -> np.ndarray:
    """Classic RK4 over ``pin.aba`` with zero torque: the least a Python RK4 loop can do."""
    data, nq = model.createData(), model.nq
    tau = np.zeros(model.nv)

    def f(x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[nq:], pin.aba(model, data, x[:nq], x[nq:], tau)])

    x = x0.copy()
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def measure_case(name: str) -> dict:
    factory, amplitude, wind, target = CASES[name]
    crane = factory()
    q0 = _start(crane, amplitude)
    ref = simulate(crane, wind=wind, duration=DURATION, q0=q0, sample_dt=0.01, **TIGHT)
    loop_ref = simulate(crane, HoldPosition(crane), wind=wind, duration=DURATION, q0=q0,
                        sample_dt=0.01, **TIGHT)
    simulate(crane, wind=wind, duration=1.0, q0=q0)  # builds or loads the compiled twin

    walls, cpus, inner, loop_cpus = [], [], [], []
    for _ in range(REPEAT):
        wall, cpu = time.perf_counter(), time.process_time()
        traj = simulate(crane, wind=wind, duration=DURATION, q0=q0)
        cpus.append(time.process_time() - cpu)
        walls.append(time.perf_counter() - wall)
        inner.append(traj.info["wall_time_s"])
        cpu = time.process_time()
        closed = simulate(crane, HoldPosition(crane), wind=wind, duration=DURATION, q0=q0)
        loop_cpus.append(time.process_time() - cpu)
    hook, joints = _errors(traj, ref)
    loop_hook, loop_joints = _errors(closed, loop_ref)
    cpu = time.process_time()
    slow = simulate(crane, wind=wind, duration=DURATION, q0=q0, engine="pinocchio")
    slow_cpu = time.process_time() - cpu

    q, v = initial_state(crane, q0, None)
    dyn = CraneDynamics(crane)
    rest = np.concatenate([q, np.zeros(crane.nv)])
    rest[[crane.q_index(j) for j in crane.roles.rope_joints]] = 0.0
    h0 = default_step(lambda s: dyn.rhs(0.0, s, np.zeros(dyn.nu), None), rest)
    rk4_errors, needed = {}, None
    for div in RK4_DIVISORS:
        run = FastSimulator(crane, dt=h0 / div).simulate(wind, DURATION, q0=q0)
        # the converged run sampled on this run's rows (its dense output: no interpolation)
        err = _errors(run, simulate(crane, wind=wind, duration=DURATION, q0=q0,
                                    sample_dt=run.info["dt"], **TIGHT))
        rk4_errors[str(div)] = [e * 1e3 for e in err]
        if err[0] < BAR and err[1] < BAR:
            needed = run.info["dt"]
            break
    bare = None
    if needed is not None:
        n = round(DURATION / needed)
        x0 = np.concatenate([q, v])
        bw, bc = [], []
        for _ in range(BARE_REPEAT):
            w0, c0 = time.perf_counter(), time.process_time()
            _bare_rk4(crane.model, x0, needed, n)
            bw.append(time.perf_counter() - w0)
            bc.append(time.process_time() - c0)
        bare = {"step_s": needed, "rtf_wall": DURATION / statistics.median(bw),
                "rtf_cpu": DURATION / statistics.median(bc)}
    rtf_wall = DURATION / statistics.median(walls)
    rtf_cpu = DURATION / statistics.median(cpus)
    rtf_loop = DURATION / statistics.median(loop_cpus)
    return {
        "crane": name, "nv": crane.nv, "start_amplitude_rad": amplitude, "wind": repr(wind),
        "default": {"rtol": RTOL, "atol": ATOL, "engine": traj.info["engine"],
                    "steps": traj.info["steps"], "rejected": traj.info["rejected_steps"],
                    "rtf_wall": DURATION / statistics.median(inner),
                    "rtf_wall_whole_call": rtf_wall, "rtf_cpu_whole_call": rtf_cpu,
                    "hook_error_mm": hook * 1e3, "joint_error_mrad_or_mm": joints * 1e3},
        "closed_loop_10hz": {"steps": closed.info["steps"],
                             "trials": closed.info["steps"] + closed.info["rejected_steps"],
                             "rtf_cpu_whole_call": rtf_loop, "hook_error_mm": loop_hook * 1e3,
                             "joint_error_mrad_or_mm": loop_joints * 1e3},
        "pinocchio_path": {"rtf_wall": slow.info["real_time_factor"],
                           "rtf_cpu_whole_call": DURATION / slow_cpu,
                           "hook_error_mm": _errors(slow, ref)[0] * 1e3},
        "rk4_default_step": {"step_s": h0, "hook_error_mm": rk4_errors["1"][0],
                             "joint_error_mrad_or_mm": rk4_errors["1"][1]},
        "rk4_errors_by_divisor_mm_mrad": rk4_errors,
        "bare_rk4_pin_aba_at_the_bar": bare,
        "speedup_over_bare_rk4_cpu": None if bare is None else rtf_cpu / bare["rtf_cpu"],
        "target_rtf": target,
        "meets_target": None if target is None else bool(
            rtf_cpu >= target and rtf_loop >= target and max(hook, joints, loop_hook,
                                                              loop_joints) < BAR),
    }


def main() -> None:
    load_start = os.getloadavg()
    calls = [measure_calls(load("shipyard_gantry")), measure_calls(load("shipyard_gantry_chain"))]
    print(f"{'crane':<24} {'nv':>3} {'pin.aba':>8} {'rhs':>8} {'twin':>8} {'dopri step':>11}"
          "   [µs per call, CPU]")
    for r in calls:
        print(f"{r['crane']:<24} {r['nv']:3d} {r['pin_aba_us']:8.2f} "
              f"{r['crane_dynamics_rhs_us']:8.1f} {r['compiled_twin_us']:8.2f} "
              f"{r['compiled_dopri_step_us']:11.2f}")
    print()
    cases = [measure_case(name) for name in CASES]
    print(f"{'crane':<22} {'steps':>6} {'RTF cpu':>8} {'RTF wall':>9} {'loop cpu':>9} "
          f"{'loop steps':>10} {'loop mm':>8} {'target':>7} "
          f"{'hook mm':>9} {'joint':>9} {'pin cpu':>8} {'rk4 dt0':>8} {'hook mm':>8} "
          f"{'joint':>8} {'rk4 dt':>8} {'bare RTF':>9} {'speed-up':>9}")
    for r in cases:
        d, b = r["default"], r["bare_rk4_pin_aba_at_the_bar"] or {}
        print(f"{r['crane']:<22} {d['steps']:6d} {d['rtf_cpu_whole_call']:8.0f} "
              f"{d['rtf_wall_whole_call']:9.0f} "
              f"{r['closed_loop_10hz']['rtf_cpu_whole_call']:9.0f} "
              f"{r['closed_loop_10hz']['steps']:10d} {r['closed_loop_10hz']['hook_error_mm']:8.2g} "
              f"{r['target_rtf'] or 0:7.0f} "
              f"{d['hook_error_mm']:9.2g} {d['joint_error_mrad_or_mm']:9.2g} "
              f"{r['pinocchio_path']['rtf_cpu_whole_call']:8.1f} "
              f"{r['rk4_default_step']['step_s']:8.4f} "
              f"{r['rk4_default_step']['hook_error_mm']:8.2g} "
              f"{r['rk4_default_step']['joint_error_mrad_or_mm']:8.2g} "
              f"{b.get('step_s', float('nan')):8.5f} {b.get('rtf_cpu', float('nan')):9.0f} "
              f"{r['speedup_over_bare_rk4_cpu'] or float('nan'):9.1f}")
    load_end = os.getloadavg()
    print(f"\nload average (1, 5, 15 min): {load_start} at the start, {load_end} at the end")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}, "
                   f"pinocchio {pin.__version__}",
        "settings": {"duration_s": DURATION, "reference": TIGHT, "bar": BAR, "repeat": REPEAT},
        "load_average": {"start": load_start, "end": load_end},
        "calls": calls, "simulation": cases}, indent=2) + "\n")
    print(f"\nwrote {RESULTS}")


if __name__ == "__main__":
    main()
