"""Wind benchmark: FFT synthesis of 1 h of turbulence at 10 Hz, per-call field cost, forecasters.

Target (issue 4): synthesising a 1-hour turbulent series at 10 Hz takes well under a second.
Run ``python benchmarks/wind_synthesis.py``; prints a table and writes
``benchmarks/results/wind_synthesis.json``.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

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


def main() -> None:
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

    width = max(len(r["case"]) for r in rows)
    print(f"{'case':<{width}}  time")
    for r in rows:
        s = r["seconds"]
        shown = f"{s * 1e3:9.3f} ms" if s >= 1e-3 else f"{s * 1e6:9.2f} us"
        print(f"{r['case']:<{width}}  {shown}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(
        json.dumps(
            {
                "benchmark": "wind_synthesis",
                "target": "1 h turbulent series at 10 Hz well under 1 s",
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
