"""Wind benchmark: FFT synthesis of 1 h of turbulence at 10 Hz, per-call field cost, forecasters,
the spatial field and what evaluating it along the hook path costs a simulation.

Targets: synthesising a 1-hour turbulent series at 10 Hz takes well under a second (issue 4);
the spatial field for a 1 h run at 10 Hz at a few hundred points in <= 1 s, and evaluating it at
the drag bodies slows ``simulate`` by at most 20 % (issue 11). The simulation rows compare, side
by side in one run, the spatial field with the same run in uniform wind: the spatial field's own
series at the hook read at every body (the like-with-like baseline: the hook meets the same wind,
so the integrator takes about as many steps) and the reference point series at every body (the
pre-spatial behaviour, another realisation), medians of repeated alternating passes, CPU time
(what to judge by on a shared machine) and wall time; "fresh field" includes synthesising the
nodes the run meets. The accuracy rows are issue 13's bar in this wind: the hook's largest
deviation over 20 s at the default tolerances from a run at rtol 1e-11 (<= 0.1 mm).
Run ``python benchmarks/wind_synthesis.py [--quick]``; prints a table and writes
``benchmarks/results/wind_synthesis.json``.
"""

from __future__ import annotations

import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from crane_pin import load
from crane_pin.simulation.simulate import simulate
from crane_pin.wind import (
    ConstantWind,
    RecordedWind,
    TurbulentWind,
    make_forecaster,
    parse_wind_spec,
)
from crane_pin.wind.base import advection_lead

RESULTS = Path(__file__).parent / "results" / "wind_synthesis.json"


def best_time(fn, repeat: int = 5, number: int = 1) -> float:
    """Best of ``repeat`` runs of ``number`` calls, per call [s]."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return min(times)


def median_times(fn, repeat: int) -> tuple[float, float]:
    """Median wall and CPU time [s] of ``repeat`` calls."""
    wall, cpu = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


class UniformTurbulence(TurbulentWind):
    """Turbulence read as one series at every point, a field the simulator treats as uniform
    (one lookup per stage for all bodies): the baseline of the overhead rows.

    With ``spatial`` and ``hook`` it is that spatial field's own series at the hook's start
    (sampled at the frozen field's own sample instants, so it is exact there), so the hook meets the
    same wind in both runs and the step counts compare like with like; without, it is the
    reference point series (what the simulator did before the field was spatial)."""

    def __init__(self, *args, spatial: TurbulentWind | None = None,
                 hook: np.ndarray | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._lead = 0.0
        if spatial is not None:
            self._lead = float(advection_lead(hook[None, :], spatial.reference_point,
                                              spatial.mean_velocity())[0])
            t = spatial.times + self._lead
            w = spatial.velocity_along(t, np.tile(hook, (len(t), 1)))
            self.u, self.v = w @ self._e, w @ self._n
            self._fit_spline()

    @property
    def spatially_uniform(self) -> bool:
        return True

    def components(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return super().components(np.asarray(t, dtype=float) - self._lead)

    def velocity_at(self, t: float, points: np.ndarray) -> np.ndarray:
        return np.tile(self.velocity(t), (len(points), 1))

    def evaluate(self, times: np.ndarray, points: np.ndarray, drift: np.ndarray) -> np.ndarray:
        return self.series(times)


def spatial_rows(quick: bool) -> list[dict]:
    rows = []
    # 300 points: 10 along the wind (45 m upwind), 6 across, 5 heights at the 5 m spacing, on
    # the lattice's nodes and (the general case) between them, where the C2 spatial
    # interpolation reads the cell's 8 corners
    on_nodes = np.array([[-5.0 * i, 5.0 * j, 10.0 + 5.0 * k]
                         for i in range(10) for j in range(6) for k in range(5)])
    for where, grid in (("on lattice nodes", on_nodes),
                        ("between nodes", on_nodes + [-2.5, 2.5, 2.5])):
        def build(grid=grid):
            field = TurbulentWind(12.0, 0.15, seed=1)
            field.velocity_at(0.0, grid)
            return field

        wall, cpu = median_times(build, 1 if quick else 5)
        n_nodes = len(build().lattice)
        rows.append({"case": f"spatial field 1 h @ 10 Hz, u+v, {len(grid)} points {where}: "
                             f"{n_nodes} lattice nodes, median", "seconds": wall,
                     "cpu_seconds": cpu, "points": len(grid), "nodes": n_nodes,
                     "cpu_seconds_per_node": cpu / n_nodes, "target_seconds": 1.0})

    field = build(on_nodes)
    hook = np.array([[1.3, 2.1, 37.5], [1.3, 2.1, 25.0]])  # two drag bodies of a rope
    stages = np.tile(hook, (6, 1))  # ... at the six stages of a dopri5 step
    for name, f in (("spatial", field), ("uniform", UniformTurbulence(12.0, 0.15, seed=1))):
        f.velocity_at(0.0, hook)
        sec = best_time(lambda f=f: f.velocity_at(1234.56, hook), number=2000)
        rows.append({"case": f"velocity_at(t, 2 drag bodies) kaimal, {name}", "seconds": sec})
        sec = best_time(lambda f=f: f.velocity_along(np.full(12, 1234.56), stages), number=2000)
        rows.append({"case": f"velocity_along(6 stages x 2 bodies) kaimal, {name}",
                     "seconds": sec})
    return rows + simulate_rows(quick)


def simulate_rows(quick: bool) -> list[dict]:
    """``simulate`` in the spatial field against the same run in uniform wind, side by side:
    the passes alternate, so drifts of the machine's load hit all cases alike; medians."""
    rows = []
    crane = load("shipyard_gantry")
    q0 = {"rope_1_sway_x": 0.05}
    direction = 60.0
    probe = simulate(crane, None, None, duration=0.1, q0=q0)
    hook = probe.hook[0]

    def run(wind, kw):
        w0, c0 = time.perf_counter(), time.process_time()
        traj = simulate(crane, None, wind, duration=duration, q0=q0, **kw)
        return time.perf_counter() - w0, time.process_time() - c0, traj.info.get("steps")

    # (the Pinocchio RK4 path costs ~100 times more per simulated second: shorter, fewer passes)
    for engine, kw, duration, passes in (
        ("dopri5 compiled (default)", {}, 20.0, 3 if quick else 7),
        *(() if quick else (("dopri5 compiled (default)", {}, 60.0, 7),)),
        ("rk4 Pinocchio dt=0.01", {"dt": 0.01}, 10.0 if quick else 20.0, 3 if quick else 5),
    ):
        built = TurbulentWind(12.0, 0.15, seed=1, direction_deg=direction)
        uniform = {
            "uniform: the spatial field's series at the hook": UniformTurbulence(
                12.0, 0.15, seed=1, direction_deg=direction, spatial=built, hook=hook),
            "uniform: the reference point series": UniformTurbulence(
                12.0, 0.15, seed=1, direction_deg=direction),
        }
        run(built, kw)  # builds the nodes along the path (and the compiled kernels)
        cases = (*uniform, "spatial, lattice built", "spatial, fresh field")
        times: dict[str, list[tuple]] = {c: [] for c in cases}
        for _ in range(passes):
            for name, wind in uniform.items():
                times[name].append(run(wind, kw))
            times["spatial, lattice built"].append(run(built, kw))
            fresh = TurbulentWind(12.0, 0.15, seed=1, direction_deg=direction)
            times["spatial, fresh field"].append(run(fresh, kw))  # + synthesis of the nodes
        med = {k: tuple(statistics.median(r[i] for r in v) for i in range(2))
               for k, v in times.items()}
        steps = {k: v[0][2] for k, v in times.items()}
        for name in cases:
            rows.append({"case": f"simulate {duration:g} s shipyard_gantry kaimal, {engine}, "
                                 f"{name}, median of {passes}",
                         "seconds": med[name][0], "cpu_seconds": med[name][1],
                         "steps": steps[name]})
        base = cases[0]
        for name in cases[2:]:
            for i, clock in ((1, "cpu"), (0, "wall")):
                rows.append({"case": f"  -> {name} / {base.split(':')[0]} ({engine}), {clock}",
                             "ratio": med[name][i] / med[base][i],
                             "target_ratio": 1.2 if "built" in name else None})
    return rows + accuracy_rows(crane, q0, direction)


def accuracy_rows(crane, q0: dict, direction: float) -> list[dict]:
    """Issue 13's accuracy bar in spatial Kaimal wind: the default tolerances against rtol 1e-11
    over 20 s, on the compiled and the Pinocchio dopri5 paths (one field, its nodes built once;
    the nodes do not depend on the order they are asked for)."""
    rows = []
    field = TurbulentWind(12.0, 0.15, seed=1, direction_deg=direction)
    for engine in ("compiled", "pinocchio"):
        runs = {}
        for name, tol in (("default", {}), ("tight", {"rtol": 1e-11, "atol": 1e-12})):
            runs[name] = simulate(crane, None, field, duration=20.0, q0=q0, sample_dt=0.02,
                                  engine=engine, **tol)
        hook = np.linalg.norm(runs["default"].hook - runs["tight"].hook, axis=1).max()
        joints = np.abs(runs["default"].q - runs["tight"].q).max()
        rows.append({"case": f"accuracy 20 s shipyard_gantry kaimal spatial, dopri5 {engine} "
                             "default tolerances vs rtol 1e-11: hook max deviation [m]",
                     "deviation": float(hook), "joint_deviation": float(joints),
                     "steps": runs["default"].info.get("steps"),
                     "rejected_steps": runs["default"].info.get("rejected_steps"),
                     "target_deviation": 1e-4})
    return rows


def main() -> None:
    quick = "--quick" in sys.argv[1:]
    rows: list[dict] = []
    for kind in ("kaimal", "davenport", "vonkarman"):
        sec = best_time(lambda k=kind: TurbulentWind(12.0, 0.15, spectrum=k, seed=1))
        rows.append({"case": f"synthesis 1 h @ 10 Hz, u+v, {kind}", "seconds": sec})
    sec = best_time(lambda: TurbulentWind(12.0, 0.15, seed=1, duration=6 * 3600.0, dt=0.05))
    rows.append({"case": "synthesis 6 h @ 20 Hz, u+v, kaimal", "seconds": sec})

    z = np.linspace(2.0, 40.0, 50)  # 50 drag bodies along a rope
    turb = TurbulentWind(12.0, 0.15, seed=1)
    fields = {
        "const": ConstantWind(12.0, 30.0),
        "kaimal": turb,
        "kaimal+profile": parse_wind_spec("kaimal:12:ti=0.15:seed=1:profile=power:0.14"),
        "kaimal+gust+profile": parse_wind_spec(
            "kaimal:12:ti=0.15:seed=1:profile=power:0.14,gust:0:+7:t0=20:profile=power:0.14"
        ),
        "recorded 36000 samples": RecordedWind(turb.times, turb.sample(turb.times)),
    }
    for name, field in fields.items():
        sec = best_time(lambda f=field: f.velocity(1234.56, z), number=2000)
        rows.append({"case": f"velocity(t, z[50]) {name}", "seconds": sec})

    grid = np.arange(0.0, 600.0, 0.1)
    measured = turb.sample(grid)
    leads = np.linspace(0.1, 5.0, 50)
    for name in ("persistence", "smoothing", "ar"):
        f = make_forecaster(name)

        def run(f=f):
            f.reset()
            for t, w in zip(grid, measured, strict=True):
                f.observe(t, w)
            for t in grid[::10]:
                f.predict(t, leads)

        total = best_time(run, repeat=1)
        rows.append(
            {
                "case": f"forecaster {name}: observe+predict/10 per step",
                "seconds": total / grid.size,
            }
        )

    rows += spatial_rows(quick)

    width = max(len(r["case"]) for r in rows)
    print(f"{'case':<{width}}  time")
    for r in rows:
        if "deviation" in r:
            print(f"{r['case']:<{width}}  {r['deviation'] * 1e3:9.4f} mm  (joints "
                  f"{r['joint_deviation']:.2g}; target <= 0.1 mm; {r['steps']} steps, "
                  f"{r['rejected_steps']} rejected)")
            continue
        if "ratio" in r:
            target = "" if r["target_ratio"] is None else f"  (target <= {r['target_ratio']})"
            print(f"{r['case']:<{width}}  {r['ratio']:9.3f} x{target}")
            continue
        s = r["seconds"]
        shown = f"{s * 1e3:9.3f} ms" if s >= 1e-3 else f"{s * 1e6:9.2f} us"
        if "cpu_seconds" in r:
            shown += f"  (cpu {r['cpu_seconds'] * 1e3:.1f} ms)"
        if r.get("steps") is not None:
            shown += f"  {r['steps']} steps"
        print(f"{r['case']:<{width}}  {shown}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {
                "benchmark": "wind_synthesis",
                "target": "1 h turbulent series at 10 Hz well under 1 s; the spatial field at a "
                "few hundred points in <= 1 s; spatial evaluation slows simulate <= 20 %; "
                "hook within 0.1 mm of a tight run at the default tolerances (issue 13)",
                "quick": quick,
                "python": platform.python_version(),
                "numpy": np.__version__,
                "machine": platform.machine(),
                "rows": rows,
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
