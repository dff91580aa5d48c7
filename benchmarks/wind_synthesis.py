"""Wind benchmark: FFT synthesis of 1 h of turbulence at 10 Hz, per-call field cost, forecasters,
the spatial field and what evaluating it along the hook path costs a simulation.

Targets: synthesising a 1-hour turbulent series at 10 Hz takes well under a second (issue 4);
the spatial field for a 1 h run at 10 Hz at a few hundred points in <= 1 s, and evaluating it at
the drag bodies slows ``simulate`` by at most 20 % (issue 11). The simulation rows compare, side
by side in one run, the spatial field with the same field read as its reference point series at
every body (the pre-spatial behaviour), medians of repeated alternating passes, wall and CPU time.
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


class PointSeriesWind(TurbulentWind):
    """The same turbulence read as its reference point series at every point (what the
    simulator did before the field was spatial): the baseline of the overhead rows."""

    def velocity_at(self, t: float, points: np.ndarray) -> np.ndarray:
        return np.tile(self.velocity(t), (len(points), 1))

    def evaluate(self, times: np.ndarray, points: np.ndarray, drift: np.ndarray) -> np.ndarray:
        return self.series(times)  # velocity_along's path


def spatial_rows(quick: bool) -> list[dict]:
    rows = []
    # 300 nodes: 10 along the wind (45 m upwind), 6 across, 5 heights at the 5 m spacing
    grid = np.array([[-5.0 * i, 5.0 * j, 10.0 + 5.0 * k]
                     for i in range(10) for j in range(6) for k in range(5)])

    def build():
        field = TurbulentWind(12.0, 0.15, seed=1)
        field.velocity_at(0.0, grid)
        return field

    wall, cpu = median_times(build, 1 if quick else 3)
    n_nodes = len(build().lattice)
    rows.append({"case": f"spatial field 1 h @ 10 Hz, u+v, {n_nodes} points (lattice nodes)",
                 "seconds": wall, "cpu_seconds": cpu, "points": n_nodes, "target_seconds": 1.0})

    field = build()
    hook = np.array([[1.3, 2.1, 37.5], [1.3, 2.1, 25.0]])  # two drag bodies of a rope
    for name, f in (("spatial", field), ("point series", PointSeriesWind(12.0, 0.15, seed=1))):
        f.velocity_at(0.0, hook)
        sec = best_time(lambda f=f: f.velocity_at(1234.56, hook), number=2000)
        rows.append({"case": f"velocity_at(t, 2 drag bodies) kaimal, {name}", "seconds": sec})

    crane = load("shipyard_gantry")
    duration = 20.0 if quick else 60.0
    passes = 3

    def run(wind, kw):
        w0, c0 = time.perf_counter(), time.process_time()
        simulate(crane, None, wind, duration=duration, q0={"rope_1_sway_x": 0.05}, **kw)
        return time.perf_counter() - w0, time.process_time() - c0

    for engine, kw in (("dopri5 compiled (default)", {}), ("rk4 Pinocchio dt=0.01", {"dt": 0.01})):
        cases = ("point series", "spatial, fresh field", "spatial, lattice built")
        times: dict[str, list[tuple[float, float]]] = {c: [] for c in cases}
        for _ in range(passes):  # alternating, so drifts of the machine's load hit all alike
            times["point series"].append(run(PointSeriesWind(12.0, 0.15, seed=1,
                                                             direction_deg=60.0), kw))
            field = TurbulentWind(12.0, 0.15, seed=1, direction_deg=60.0)
            times["spatial, fresh field"].append(run(field, kw))  # includes the synthesis
            times["spatial, lattice built"].append(run(field, kw))  # the same path again
        med = {k: (statistics.median(a for a, _ in v), statistics.median(b for _, b in v))
               for k, v in times.items()}
        for name in cases:
            rows.append({"case": f"simulate {duration:g} s shipyard_gantry kaimal, {engine}, "
                                 f"wind {name}",
                         "seconds": med[name][0], "cpu_seconds": med[name][1]})
        for name in cases[1:]:
            for i, clock in ((0, "wall"), (1, "cpu")):
                rows.append({"case": f"  -> {name} / point series ({engine}), {clock}",
                             "ratio": med[name][i] / med["point series"][i],
                             "target_ratio": 1.2})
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
        if "ratio" in r:
            print(f"{r['case']:<{width}}  {r['ratio']:9.3f} x  (target <= {r['target_ratio']})")
            continue
        s = r["seconds"]
        shown = f"{s * 1e3:9.3f} ms" if s >= 1e-3 else f"{s * 1e6:9.2f} us"
        if "cpu_seconds" in r:
            shown += f"  (cpu {r['cpu_seconds'] * 1e3:.1f} ms)"
        print(f"{r['case']:<{width}}  {shown}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {
                "benchmark": "wind_synthesis",
                "target": "1 h turbulent series at 10 Hz well under 1 s; the spatial field at a "
                "few hundred points in <= 1 s; spatial evaluation slows simulate <= 20 %",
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
