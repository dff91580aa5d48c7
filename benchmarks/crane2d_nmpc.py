"""2-D gantry-crane NMPC benchmark (shared/benchmarks/crane2d-nmpc.md), ours against do-mpc.

Runs the fixed problem through ``mpc.NMPC`` with each solver (RTI, converged Gauss-Newton SQP,
ipopt, fatrop) and through do-mpc 5.1.2 (IPOPT + MUMPS, orthogonal collocation, its defaults) in
the same process on the same plant, prints per-solve wall times [ms] and the closed-loop figures,
and writes ``benchmarks/results/crane2d_nmpc.json``.

Usage::

    python benchmarks/crane2d_nmpc.py            # 30 s closed loop, 300 solves per stack
    python benchmarks/crane2d_nmpc.py --quick    # 10 s, 100 solves per stack
    python benchmarks/crane2d_nmpc.py --jit      # also ours with gcc-compiled QP data

do-mpc is optional (``pip install do-mpc==5.1.2``); without it its rows are skipped.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from mpc import NMPC
from mpc import crane2d as bench

RESULTS = Path(__file__).resolve().parent / "results" / "crane2d_nmpc.json"


class DoMPC:
    """The benchmark in do-mpc 5.1.2, behind the ``reset()`` / ``__call__`` controller protocol.

    Same model, cost, bounds, horizon and wind forecast; do-mpc's own discretisation (orthogonal
    collocation, degree 2 Radau) and its own warm start (previous solution as initial guess).
    """

    def __init__(self, ipopt_warm_start: bool = False) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc
        self._do_mpc = do_mpc
        self.ipopt_warm_start = ipopt_warm_start
        self.times_ms: list[float] = []
        self.iterations: list[int] = []
        self.statuses: list[str] = []
        self.reset()

    def reset(self) -> None:
        do_mpc = self._do_mpc
        model = do_mpc.model.Model("continuous")
        p = model.set_variable("_x", "p")
        th = model.set_variable("_x", "th")
        dp = model.set_variable("_x", "dp")
        dth = model.set_variable("_x", "dth")
        u = model.set_variable("_u", "u")
        w = model.set_variable("_tvp", "w")
        xdot = bench.dynamics()(ca.vertcat(p, th, dp, dth), u, w)
        for i, name in enumerate(("p", "th", "dp", "dth")):
            model.set_rhs(name, xdot[i])
        model.setup()
        ctl = do_mpc.controller.MPC(model)
        opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0}
        if self.ipopt_warm_start:
            opts.update({"ipopt.warm_start_init_point": "yes"})
        ctl.settings.n_horizon = bench.N
        ctl.settings.t_step = bench.DT
        ctl.settings.store_full_solution = False
        ctl.settings.nlpsol_opts = opts
        stage = 100 * (p - bench.P_REF) ** 2 + 1000 * th**2 + dp**2 + 10 * dth**2
        ctl.set_objective(lterm=stage + 0.1 * u**2, mterm=10 * stage)
        ctl.set_rterm(u=0.0)
        ctl.bounds["lower", "_u", "u"] = -1.0
        ctl.bounds["upper", "_u", "u"] = 1.0
        ctl.bounds["lower", "_x", "dp"] = -1.5
        ctl.bounds["upper", "_x", "dp"] = 1.5
        tvp = ctl.get_tvp_template()
        self._t = 0.0

        def tvp_fun(t_now):
            t_now = float(np.ravel(t_now)[0])
            for k in range(bench.N + 1):
                tvp["_tvp", k, "w"] = float(bench.wind(t_now + k * bench.DT))
            return tvp

        ctl.set_tvp_fun(tvp_fun)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ctl.setup()
        ctl.x0 = np.zeros(4)
        ctl.set_initial_guess()
        self.ctl = ctl
        self.times_ms, self.iterations, self.statuses = [], [], []

    def __call__(self, t, x, forecast=None):
        self.ctl.t0 = t  # do-mpc evaluates its tvp function at its own clock
        t0 = time.perf_counter()
        u = self.ctl.make_step(np.asarray(x, float).reshape(-1, 1))
        self.times_ms.append((time.perf_counter() - t0) * 1e3)
        st = self.ctl.solver_stats
        self.iterations.append(int(st.get("iter_count", -1)))
        self.statuses.append(str(st.get("return_status", "")))
        return np.asarray(u).ravel()


def _summary(times_ms, iterations, cl, build_s, fallbacks=0, statuses=None) -> dict:
    warm = np.asarray(times_ms[1:])
    return {
        "build_s": build_s, "solves": len(times_ms), "fallbacks": fallbacks,
        "cold_ms": float(times_ms[0]), "median_ms": float(np.median(warm)),
        "p90_ms": float(np.percentile(warm, 90)), "p99_ms": float(np.percentile(warm, 99)),
        "max_ms": float(warm.max()), "mean_iterations": float(np.mean(iterations[1:])),
        "max_sway_late_rad": cl.max_sway_late, "final_error_m": cl.final_error,
        "statuses": statuses or {},
    }


def run_ours(solver: str, t_end: float, plant, jit: bool = False) -> dict:
    t0 = time.perf_counter()
    ctl = NMPC(bench.problem(), solver, ref=bench.REFERENCE, jit=jit)
    build = time.perf_counter() - t0
    cl = bench.run(ctl, t_end, plant)
    recs = ctl.stats.records
    return _summary([r.wall_ms for r in recs], [r.iterations for r in recs], cl, build,
                    ctl.stats.fallbacks, ctl.stats.summary()["statuses"])


def run_dompc(t_end: float, plant, warm: bool) -> dict | None:
    try:
        t0 = time.perf_counter()
        ctl = DoMPC(ipopt_warm_start=warm)
    except ImportError:
        return None
    build = time.perf_counter() - t0
    cl = bench.run(ctl, t_end, plant)
    statuses: dict[str, int] = {}
    for s in ctl.statuses:
        statuses[s] = statuses.get(s, 0) + 1
    return _summary(ctl.times_ms, ctl.iterations, cl, build, 0, statuses)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 s closed loop instead of 30 s")
    ap.add_argument("--jit", action="store_true", help="add RTI with gcc-compiled QP data")
    ap.add_argument("--no-dompc", action="store_true", help="skip the do-mpc rows")
    args = ap.parse_args()
    t_end = 10.0 if args.quick else bench.T_END
    plant = bench.plant()
    rows: dict[str, dict] = {}
    for solver in ("sqp-rti", "sqp", "ipopt", "fatrop"):
        rows[f"crane-pin {solver}"] = run_ours(solver, t_end, plant)
    if args.jit:
        rows["crane-pin sqp-rti jit"] = run_ours("sqp-rti", t_end, plant, jit=True)
    if not args.no_dompc:
        for warm, name in ((False, "do-mpc 5.1.2 defaults"), (True, "do-mpc 5.1.2 ipopt warm")):
            r = run_dompc(t_end, plant, warm)
            if r is not None:
                rows[name] = r
    head = (f"{'stack':<26}{'median':>8}{'p90':>8}{'p99':>8}{'max':>8}{'cold':>8}{'iter':>6}"
            f"{'fallb':>6}{'max|th| late':>13}{'|p-10|':>9}")
    print(f"2-D crane NMPC benchmark, {t_end:.0f} s closed loop, per-solve wall time [ms]")
    print(head)
    print("-" * len(head))
    for name, r in rows.items():
        print(f"{name:<26}{r['median_ms']:8.3f}{r['p90_ms']:8.3f}{r['p99_ms']:8.3f}"
              f"{r['max_ms']:8.2f}{r['cold_ms']:8.1f}{r['mean_iterations']:6.1f}"
              f"{r['fallbacks']:6d}{r['max_sway_late_rad']:13.4f}{r['final_error_m']:9.4f}")
    ratios = {}
    ours = rows["crane-pin sqp-rti"]["median_ms"]
    for name, r in rows.items():
        if name.startswith("do-mpc"):
            ratios[name] = r["median_ms"] / ours
            print(f"speed ratio {name} / crane-pin sqp-rti (median): {ratios[name]:.1f}x")
    print("reference (other stacks): max|theta| after 15 s ~ 0.033 rad, final |p-10| ~ 0.006 m"
          + ("" if t_end >= 30 else "  [--quick: figures are over a shorter run]"))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({
        "problem": "shared/benchmarks/crane2d-nmpc.md", "t_end_s": t_end,
        "casadi": ca.__version__, "python": platform.python_version(),
        "machine": platform.machine(), "rows": rows, "speed_ratio_vs_rti": ratios,
    }, indent=2))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
