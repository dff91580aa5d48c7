"""Crane NMPC solve times and the issue's real-time targets, side by side in one run.

* RTI solve time per step (wall and CPU time, medians over the run's warm steps, p99, max) of the
  3-D shipyard gantry (1-link twin, on the default move-blocked path and, side by side, on the
  unblocked general-sparse qrqp path; reduced pendulum), the 2- and 4-rope blocks (rope-count-
  aware pendulum with twist), the 8-link chain (reduced pendulum, and the full twin) and the INTECO
  lab crane (twin with hoist);
* the stage linearisation of the 8-link chain's full twin, like for like: Pinocchio's analytical
  derivatives through the RK4 stages (:class:`crane_pin.dynamics.derivatives.RK4Linearisation`)
  against the CasADi SX Jacobian of the same RK4 map, per shooting interval and per horizon;
* fallbacks (late solves, backup QPs) of the shipyard gantry on the README gust run and on Kaimal
  turbulence under every forecaster;
* the hard cases on the realistic forecaster: the 2- and 4-rope blocks and the 8-link chain (and
  the one-rope gantry) in a gust, in turbulence and from a start that swings every mode;
* the closed-loop quality targets (residual sway cut, hold error cut, INTECO move).

Prints tables and writes benchmarks/results/crane_mpc.json.

Usage::

    python benchmarks/crane_mpc.py            # 20 s runs, 60 s gust / turbulence runs
    python benchmarks/crane_mpc.py --quick    # 10 s runs, 30 s gust / turbulence, no quality
                                              # runs
    python benchmarks/crane_mpc.py --chain-twin   # the same (the chain's full twin always runs)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

from crane_pin.dynamics import CraneDynamics
from crane_pin.dynamics.derivatives import RK4Linearisation
from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.simulation.metrics import closed_loop_stats, format_table
from crane_pin.symbolic.codegen import compile_function
from crane_pin.symbolic.integrators import rk4_step
from crane_pin.symbolic.twin import casadi_crane_dynamics
from crane_pin.wind import ConstantWind, TurbulentWind
from crane_pin.wind.forecast import FORECASTER_NAMES
from crane_pin.wind.spec import parse_wind_spec
from mpc.crane import scenarios
from mpc.crane.controller import CraneMPC
from mpc.crane.model import twin_model
from mpc.nmpc.integrators import rk4
from mpc.nmpc.rti import default_blocks

sys.path.insert(0, str(Path(__file__).parent))
from machine_speed import Probed, fast_mode, format_speed_split, speed_split  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "crane_mpc.json"
#: The forecasters of the fallback runs (``upwind`` needs its sensor distance [m]).
FORECAST_SPECS = tuple("upwind:150" if f == "upwind" else f for f in FORECASTER_NAMES)
#: The issue's targets [ms]: 3-D shipyard RTI median / p99 / max, chain full twin median,
#: 4-rope median.
TARGETS = {"shipyard_median": 0.5, "shipyard_p99": 2.0, "shipyard_max": 10.0,
           "chain_twin_median": 10.0, "four_rope_median": 2.0,
           # the same, on CPU time (a loaded machine inflates wall time more)
           "shipyard_cpu_median": 0.5, "shipyard_cpu_p99": 2.0, "shipyard_cpu_max": 10.0,
           "four_rope_cpu_median": 2.0, "chain_twin_cpu_median": 10.0,
           # the shipyard's CPU median over fresh processes (process_repeats)
           "shipyard_cpu_median_over_processes": 0.5,
           # the same over the steps at the machine's normal speed (machine_speed.py)
           "shipyard_cpu_median_at_normal_speed": 0.5}


def solve_times(crane_name: str, model: str, duration: float, target=(10.0, 0.0),
                wind: float = 12.0, nmpc_options: dict | None = None, label: str = "") -> dict:
    """Per-step wall and CPU time [ms] of the MPC moving the hook to ``target`` in steady wind,
    at the default deadline (half the control period); ``nmpc_options`` e.g. the unblocked path
    for a side-by-side row (``label`` names it)."""
    crane = load(crane_name)
    t0 = time.perf_counter()
    ctrl = CraneMPC(crane, list(target), forecast="persistence", model=model,
                    nmpc_options=nmpc_options)
    build = time.perf_counter() - t0
    probed = Probed(ctrl)
    traj = simulate(crane, probed, ConstantWind(wind), duration=duration)
    s = ctrl.summary()
    return {"crane": crane_name, "label": label, "model": ctrl.model.name,
            "reason": s["model_reason"], "qp": s["qp"], "qp_reason": s["qp_reason"],
            "linearisation": s["linearisation"], "nx": ctrl.model.nx, "nu": ctrl.model.nu,
            "N": ctrl.ocp.N, "dt": ctrl.ocp.dt, "substeps": ctrl.ocp.substeps,
            **s["solve_time_ms"], "cpu_median": s["solve_cpu_ms"]["median"],
            "cpu_p99": s["solve_cpu_ms"]["p99"], "cpu_max": s["solve_cpu_ms"]["max"],
            "cold_ms": s["nmpc"]["cold_ms"],
            # the NMPC's own step (NMPC.solve, wall) inside the controller call: without the
            # forecast, the reference rows and the map of the measured state
            "nmpc_median": s["nmpc"]["median_ms"], "nmpc_p99": s["nmpc"]["p99_ms"],
            "build_s": build, "solves": s["solves"], "fallbacks": s["fallbacks"],
            "late": s["late"],
            "violations": closed_loop_stats(traj, crane, list(target))["constraint_violations"],
            # each step's CPU time and the machine-speed probe before it (machine_speed.py;
            # main() sorts them by the whole benchmark's speed: "cpu_speed_split")
            "step_cpu_ms": list(ctrl.timer.cpu_times), "probe_ms": probed.probes}


#: Fresh processes of the shipyard row (:func:`process_repeats`).
PROCESS_REPEATS = 5


def process_repeats(runs: int = PROCESS_REPEATS, duration: float = 20.0) -> dict:
    """The shipyard twin's row (:func:`solve_times`) in ``runs`` fresh interpreters, one after
    the other: their CPU medians [ms], and the median of them. Why: this machine runs a process
    at one of two speeds (the same code 1.0x or ~1.6x, steady through the process, with or
    without load on the other core), so one process's median is a draw of that; the median over
    processes says what a run usually gets, the list how far it goes either way (not the best
    of them)."""
    code = ("import json, sys; sys.path.insert(0, sys.argv[1]); from crane_mpc import "
            "solve_times; r = solve_times('shipyard_gantry', 'twin', float(sys.argv[2])); "
            "print(json.dumps({k: r[k] for k in ('cpu_median', 'cpu_p99', 'median', "
            "'fallbacks', 'step_cpu_ms', 'probe_ms')}))")
    out = []
    for _ in range(runs):
        done = subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent),
                               str(duration)], capture_output=True, text=True, check=True)
        out.append(json.loads(done.stdout.strip().splitlines()[-1]))
    cpu = [r["cpu_median"] for r in out]
    # each run's steps and probes ("step_cpu_ms", "probe_ms"): main() sorts them by the speed
    # of the whole benchmark (machine_speed.py)
    return {"runs": out, "cpu_medians": cpu, "cpu_median_of_processes": float(np.median(cpu)),
            "fallbacks": sum(r["fallbacks"] for r in out)}


def chain_linearisation(passes: int = 5, N: int = 40, dt: float = 0.1,
                        substeps: int = 4) -> dict:
    """The chain twin's stage linearisation, Pinocchio derivatives (exact through the RK4
    stages, and the frozen Jacobian CraneMPC uses with the compiled RK4 map for the state) vs the
    CasADi SX Jacobian of the same RK4 map (uncompiled: too large for gcc), per interval [ms]:
    medians over ``passes`` passes of ``N`` intervals at the states of a swinging chain in
    wind."""
    crane = load("shipyard_gantry_chain")
    vs = 0.05
    scale = crane.force_limits.astype(float)
    # the drag and friction derivatives compiled, the RK4 map through zero-copy buffers: as
    # CraneMPC builds the chain twin (benchmarks/chain_linearisation.py has the other variants)
    lin = RK4Linearisation(CraneDynamics(crane, coulomb_velocity=vs), dt, substeps, scale,
                           compiled=True)
    F = compile_function(rk4(twin_model(crane, coulomb_velocity=vs).f, dt, substeps))
    frozen = RK4Linearisation(CraneDynamics(crane, coulomb_velocity=vs), dt, substeps, scale,
                              jacobian="frozen", step=F, compiled=True)
    # one frozen Jacobian per move block of the QP: what CraneMPC's chain twin uses
    by_block = RK4Linearisation(CraneDynamics(crane, coulomb_velocity=vs), dt, substeps, scale,
                                jacobian="frozen", step=F, compiled=True,
                                blocks=default_blocks(N))
    f = casadi_crane_dynamics(crane, coulomb_velocity=vs)
    x, u, w = ca.SX.sym("x", 2 * crane.nq), ca.SX.sym("u", 2), ca.SX.sym("w", 2)
    xn = x
    for _ in range(substeps):
        xn = rk4_step(f, xn, u * ca.DM(scale), w, dt / substeps)
    t0 = time.perf_counter()
    sx = ca.Function("stage", [x, u, w], [xn, ca.jacobian(xn, ca.vertcat(x, u))])
    build_sx = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    states = [np.concatenate([crane.q0 + 0.03 * rng.standard_normal(crane.nq),
                              0.05 * rng.standard_normal(crane.nv)]) for _ in range(N)]
    u0, w0 = np.array([0.2, -0.1]), np.array([12.0, 2.0])
    out = {}
    stacked = np.array(states), np.tile(u0, (N, 1)), np.tile(w0, (N, 1))
    # pinocchio_frozen_horizon: all N intervals in one call; _blocks_horizon: with one Jacobian
    # per move block, as CraneMPC's chain twin calls it
    for label, run in (("pinocchio", lambda: [lin(s, u0, w0) for s in states]),
                       ("pinocchio_frozen", lambda: [frozen(s, u0, w0) for s in states]),
                       ("pinocchio_frozen_horizon", lambda: frozen.horizon(*stacked)),
                       ("pinocchio_frozen_blocks_horizon", lambda: by_block.horizon(*stacked)),
                       ("casadi_sx", lambda: [sx(s, u0, w0) for s in states])):
        wall, cpu = [], []
        for _ in range(passes):
            t0, c0 = time.perf_counter(), time.process_time()
            run()
            wall.append((time.perf_counter() - t0) * 1e3 / N)
            cpu.append((time.process_time() - c0) * 1e3 / N)
        out[label] = {"interval_wall_ms": float(np.median(wall)),
                      "interval_cpu_ms": float(np.median(cpu)),
                      "horizon_wall_ms": float(np.median(wall)) * N}
    xa, Aa, _ = lin(states[0], u0, w0)
    xs, Js = sx(states[0], u0, w0)
    out |= {"N": N, "substeps": substeps, "sx_instructions": int(sx.n_instructions()),
            "sx_build_s": build_sx,
            "max_abs_difference_A": float(np.abs(Aa - Js.full()[:, :2 * crane.nq]).max()),
            "frozen_relative_difference_A": float(np.abs(frozen(states[0], u0, w0)[1] - Aa).max()
                                                  / np.abs(Aa).max()),
            "speedup": out["casadi_sx"]["interval_wall_ms"] / out["pinocchio"]["interval_wall_ms"]}
    return out


def forecast_fallbacks(kind: str, duration: float) -> list[dict]:
    """The shipyard gantry's 20 m move under each forecaster, on the README gust run
    (``const:12,gust:0:+6:t0=20:rise=8``) or Kaimal turbulence (12 m/s, I = 15 %, seed 3): late
    solves, backup QPs, fallbacks at the default deadline."""
    crane = load("shipyard_gantry")
    rows = []
    for spec in FORECAST_SPECS:
        wind = (parse_wind_spec("const:12,gust:0:+6:t0=20:rise=8") if kind == "gust" else
                TurbulentWind(12.0, 0.15, seed=3, duration=duration + 30.0))
        ctrl = CraneMPC(crane, [20.0, 0.0], forecast=spec, name=f"mpc[{spec}]")
        traj = simulate(crane, ctrl, wind, duration=duration)
        s = ctrl.summary()
        rows.append({"wind": kind, "forecast": spec, **s["solve_time_ms"],
                     "cpu_median": s["solve_cpu_ms"]["median"],
                     "cpu_p99": s["solve_cpu_ms"]["p99"], "cpu_max": s["solve_cpu_ms"]["max"],
                     "qp": s["qp"], "solves": s["solves"],
                     "fallbacks": s["fallbacks"], "late": s["late"],
                     "backup_qp_calls": s["backup_qp_calls"], "deadline_ms": s["max_wall_ms"],
                     # the simulation's work inside the call, left out of its times
                     "field_read_ms": s.get("field_read_ms"),
                     "violations": closed_loop_stats(traj, crane, [20.0, 0.0])
                     ["constraint_violations"]})
    return rows


#: The hard cases' gust: the README gust's step, early enough for a 30 s run.
HARD_GUST = "const:12,gust:0:+6:t0=5:rise=4"


def _all_modes_start(crane) -> tuple[dict[str, float], dict[str, float]]:
    """A start that swings every mode: a multi-rope block displaced in x and y and set
    twisting (a yaw rate: a finite yaw with a displaced block does not close rigid parallel
    ropes), every other rope joint at its own angle (both planes; the chain's link modes)."""
    names = [crane.joint_names[crane.q_index(j)] for j in crane.roles.rope_joints]
    if "block_yaw" in crane.joint_names:
        return {"block_x": 0.3, "block_y": -0.2}, {"block_x": 0.05, "block_yaw": -0.02}
    rng = np.random.default_rng(7)
    return {n: float(rng.uniform(-0.1, 0.1)) for n in names}, {}


def hard_cases(duration: float) -> list[dict]:
    """The cranes beyond the one-rope gantry on the realistic forecaster (persistence): the 2-
    and 4-rope blocks and the 8-link chain (its automatic model; the chain's full twin on the
    gust too) moving 10 m in a gust (:data:`HARD_GUST`), in Kaimal turbulence (12 m/s, I = 15 %,
    seed 3) and from a start that swings every mode (:func:`_all_modes_start`, steady 12 m/s):
    solve times, fallbacks, violations, the hook's distance from the target at the end."""
    rows = []
    cases = [(name, "auto", case) for name in ("shipyard_gantry", "shipyard_gantry_2rope",
                                               "shipyard_gantry_4rope", "shipyard_gantry_chain")
             for case in ("gust", "turbulence", "all-modes start")]
    cases.append(("shipyard_gantry_chain", "twin", "gust"))
    target = [10.0, 0.0]
    for name, model, case in cases:
        crane = load(name)
        q0 = v0 = None
        if case == "gust":
            wind = parse_wind_spec(HARD_GUST)
        elif case == "turbulence":
            wind = TurbulentWind(12.0, 0.15, seed=3, duration=duration + 30.0)
        else:
            wind = ConstantWind(12.0)
            q0, v0 = _all_modes_start(crane)
        ctrl = CraneMPC(crane, target, forecast="persistence", model=model)
        traj = simulate(crane, ctrl, wind, duration=duration, q0=q0, v0=v0)
        s = ctrl.summary()
        stats = closed_loop_stats(traj, crane, target)
        rows.append({"crane": name, "model": ctrl.model.name, "case": case,
                     **s["solve_time_ms"], "cpu_median": s["solve_cpu_ms"]["median"],
                     "cpu_p99": s["solve_cpu_ms"]["p99"], "cpu_max": s["solve_cpu_ms"]["max"],
                     "solves": s["solves"], "fallbacks": s["fallbacks"], "late": s["late"],
                     "violations": stats["constraint_violations"],
                     "arrival_time_s": stats["arrival_time_s"],
                     "final_hook_error_m": float(np.linalg.norm(traj.hook[-1, :2]
                                                                - np.asarray(target)))})
    return rows


def quality() -> tuple[dict, list[dict]]:
    """The closed-loop quality targets: residual sway cut vs the trapezoid on the transport,
    hold error cut vs LQR at resonance, and the INTECO point-to-point move."""
    rows = []
    tr = scenarios.transport()
    base, mpc = tr.run("trapezoid")[1], tr.run("mpc")[1]
    hold = scenarios.resonant_hold(duration=40.0)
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


def _print_solve_times(rows: list[dict]) -> None:
    print(f"{'crane':<24}{'model':<34}{'nx':>4}{'N':>4}{'M':>3}{'median':>9}{'p99':>9}"
          f"{'max':>9}{'cpu med':>9}{'nmpc med':>9}{'build s':>8}{'fallb':>6}{'viol':>5}")
    for r in rows:
        name = r["model"] + " " + (r["label"] or r["linearisation"][:3])
        print(f"{r['crane']:<24}{name:<34}{r['nx']:>4}"
              f"{r['N']:>4}{r['substeps']:>3}{r['median']:>9.2f}{r['p99']:>9.2f}{r['max']:>9.2f}"
              f"{r['cpu_median']:>9.2f}{r['nmpc_median']:>9.2f}{r['build_s']:>8.1f}"
              f"{r['fallbacks']:>6}{r['violations']:>5}")
    print("(median ... cpu med: the whole controller call; nmpc med: NMPC.solve inside it, wall)")


def _print_speed_split(label: str, split: dict) -> None:
    print(f"  {label}: {format_speed_split(split)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs, no quality runs")
    ap.add_argument("--chain-twin", action="store_true",
                    help="kept for scripts: the chain's full twin now always runs in closed loop "
                         "(its step is a few ms on the move-blocked path)")
    args = ap.parse_args()
    start = time.perf_counter()
    load_before = os.getloadavg()
    dur = 10.0 if args.quick else 20.0
    rows = [solve_times("shipyard_gantry", "twin", dur),
            # side by side: the unblocked path (general-sparse qrqp), as before move blocking
            solve_times("shipyard_gantry", "twin", dur, nmpc_options={"move_blocking": None},
                        label="unblocked qrqp"),
            solve_times("shipyard_gantry", "pendulum", dur),
            solve_times("shipyard_gantry_2rope", "auto", dur),
            solve_times("shipyard_gantry_4rope", "auto", dur),
            solve_times("shipyard_gantry_chain", "auto", dur),
            solve_times("inteco_3d_crane", "twin", 4.0, target=(0.2, 0.15), wind=0.0)]
    # the chain's full twin: Pinocchio linearisation (one Jacobian per move block), the
    # move-blocked C condensing of its 36 states
    rows.append(solve_times("shipyard_gantry_chain", "twin", dur))
    _print_solve_times(rows)
    procs = process_repeats(3 if args.quick else PROCESS_REPEATS, dur)
    print(f"\nshipyard twin in {len(procs['cpu_medians'])} fresh processes: CPU medians "
          + ", ".join(f"{v:.3f}" for v in procs["cpu_medians"])
          + f" ms; median of them {procs['cpu_median_of_processes']:.3f} ms")
    # the machine's speed judged by every probe of the timing rows and processes (minutes: both
    # speeds), each row's steps sorted by the probe before them
    fast = fast_mode([p for r in rows for p in r["probe_ms"]]
                     + [p for r in procs["runs"] for p in r["probe_ms"]])
    for r in rows:
        r["cpu_speed_split"] = speed_split(r["step_cpu_ms"], r["probe_ms"], fast_ms=fast)
    procs["cpu_speed_split"] = speed_split(
        [c for r in procs["runs"] for c in r["step_cpu_ms"][1:]],
        [p for r in procs["runs"] for p in r["probe_ms"][1:]], skip_first=False, fast_ms=fast)
    print(f"machine-speed probe: fast mode {fast:.3f} ms over the rows and processes")
    _print_speed_split("shipyard twin, its row", rows[0]["cpu_speed_split"])
    _print_speed_split("shipyard twin, the fresh processes", procs["cpu_speed_split"])
    lin = chain_linearisation()
    print(f"\nchain twin stage linearisation (N = {lin['N']}, {lin['substeps']} RK4 substeps; "
          f"SX Jacobian {lin['sx_instructions']} instructions, built in {lin['sx_build_s']:.1f} s)")
    for label in ("pinocchio", "pinocchio_frozen", "pinocchio_frozen_horizon",
                  "pinocchio_frozen_blocks_horizon", "casadi_sx"):
        r = lin[label]
        print(f"  {label:<24} {r['interval_wall_ms']:8.2f} ms per interval (CPU "
              f"{r['interval_cpu_ms']:.2f}), {r['horizon_wall_ms']:8.1f} ms per horizon")
    print(f"  speed-up {lin['speedup']:.1f}x, max |ΔA| {lin['max_abs_difference_A']:.2e}; "
          f"frozen vs exact max |ΔA| / max |A| {lin['frozen_relative_difference_A']:.2e}")
    fdur = 30.0 if args.quick else 60.0
    fallbacks = forecast_fallbacks("gust", fdur) + forecast_fallbacks("turbulence", fdur)
    print(f"\n{'wind':<12}{'forecast':<14}{'median':>9}{'p99':>9}{'max':>9}{'cpu med':>9}"
          f"{'late':>6}{'backup':>7}{'fallb':>6}{'viol':>5}{'field max':>10}")
    for r in fallbacks:
        field = r["field_read_ms"]["max"] if r["field_read_ms"] else 0.0
        print(f"{r['wind']:<12}{r['forecast']:<14}{r['median']:>9.2f}{r['p99']:>9.2f}"
              f"{r['max']:>9.2f}{r['cpu_median']:>9.2f}{r['late']:>6}{r['backup_qp_calls']:>7}"
              f"{r['fallbacks']:>6}{r['violations']:>5}{field:>10.2f}")
    print("(field max: the most one call spent reading the simulation's true field for the "
          "forecaster, left out of its times)")
    hard = hard_cases(30.0 if args.quick else 60.0)
    print(f"\n{'crane':<24}{'model':<32}{'case':<17}{'median':>8}{'p99':>8}{'max':>8}"
          f"{'cpu med':>8}{'late':>5}{'fallb':>6}{'viol':>5}{'arrive':>7}{'hook err':>9}")
    for r in hard:
        arrive = "never" if r["arrival_time_s"] is None else f"{r['arrival_time_s']:.1f}"
        print(f"{r['crane']:<24}{r['model']:<32}{r['case']:<17}{r['median']:>8.2f}"
              f"{r['p99']:>8.2f}{r['max']:>8.2f}{r['cpu_median']:>8.2f}{r['late']:>5}"
              f"{r['fallbacks']:>6}{r['violations']:>5}{arrive:>7}"
              f"{r['final_hook_error_m']:>9.3f}")
    print("(persistence forecast; arrive [s]; hook err: the hook's horizontal distance from the "
          "target at the end [m])")
    ship = rows[0]
    chain_twin = next((r for r in rows if r["crane"].endswith("chain")
                       and r["model"].startswith("twin")), None)
    four = next(r for r in rows if r["crane"].endswith("4rope"))
    # the chain twin's RTI step only from its closed loop; the Pinocchio linearisation of one
    # horizon as CraneMPC does it is a lower bound of that step (the QP comes on top), reported
    # apart
    measured = {"shipyard_median": ship["median"], "shipyard_p99": ship["p99"],
                "shipyard_max": ship["max"],
                "shipyard_cpu_median": ship["cpu_median"], "shipyard_cpu_p99": ship["cpu_p99"],
                "shipyard_cpu_max": ship["cpu_max"], "four_rope_cpu_median": four["cpu_median"],
                "chain_twin_median": chain_twin["median"] if chain_twin else None,
                "chain_twin_cpu_median": chain_twin["cpu_median"] if chain_twin else None,
                "four_rope_median": four["median"],
                "shipyard_cpu_median_over_processes": procs["cpu_median_of_processes"],
                # the steps of the fresh processes that ran at the machine's normal speed
                "shipyard_cpu_median_at_normal_speed": procs["cpu_speed_split"]["normal_median"]}
    met = {k: (v is not None and v <= TARGETS[k]) for k, v in measured.items()}
    measured["chain_twin_linearisation_lower_bound"] = (
        lin["pinocchio_frozen_blocks_horizon"]["horizon_wall_ms"])
    load_after = os.getloadavg()
    met["zero_fallbacks_every_forecaster"] = all(r["fallbacks"] == 0 for r in fallbacks)
    # the max target also on every forecaster's gust and turbulence run
    measured["shipyard_max_every_forecaster"] = max(r["max"] for r in fallbacks)
    met["shipyard_max_every_forecaster"] = (measured["shipyard_max_every_forecaster"]
                                            <= TARGETS["shipyard_max"])
    print("\nissue targets [ms]: " + ", ".join(
        f"{k} {'not run (--chain-twin)' if v is None else f'{v:.2f}'} (<= {TARGETS[k]:g}: "
        f"{'met' if met[k] else 'NOT met'})" for k, v in measured.items() if k in TARGETS))
    print(f"chain twin: linearisation of one horizon "
          f"{measured['chain_twin_linearisation_lower_bound']:.2f} ms, a lower bound of its RTI "
          "step")
    print(f"max on gusts and turbulence with every forecaster: "
          f"{measured['shipyard_max_every_forecaster']:.2f} ms (<= {TARGETS['shipyard_max']:g}: "
          f"{'met' if met['shipyard_max_every_forecaster'] else 'NOT met'})")
    print(f"zero fallbacks on gusts and turbulence with every forecaster: "
          f"{'met' if met['zero_fallbacks_every_forecaster'] else 'NOT met'}")
    print(f"load average before / after the timing runs: {load_before[0]:.2f} / "
          f"{load_after[0]:.2f} on {os.cpu_count()} cores")
    result = {"quick": args.quick, "load_average_before_after": [load_before[0], load_after[0]],
              "solve_times_ms": rows, "chain_linearisation": lin,
              "forecast_fallbacks": fallbacks, "hard_cases": hard, "targets_ms": TARGETS,
              "shipyard_processes": procs,
              "measured_ms": measured,
              "targets_met": met}
    if not args.quick:
        targets, qrows = quality()
        for scen in dict.fromkeys(r["scenario"] for r in qrows):
            print(f"\n{scen}")
            print(format_table([r for r in qrows if r["scenario"] == scen]))
        print(json.dumps(targets, indent=1))
        result |= {"quality_targets": targets, "quality": qrows}
    result["elapsed_s"] = time.perf_counter() - start
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2))
    print(f"done in {result['elapsed_s']:.0f} s; wrote {RESULTS}")


if __name__ == "__main__":
    main()
