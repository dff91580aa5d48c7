"""2-D gantry-crane NMPC benchmark (docs/benchmarks.md), ours against do-mpc.

Runs the fixed problem through ``mpc.NMPC`` with each solver and QP path -- RTI and converged SQP
on the structured path (full condensing + DAQP warm-started from the shifted working set, the
default; full condensing + qpOASES hot start; sparse HPIPM) and on the general-sparse qrqp path,
ipopt, fatrop -- and through do-mpc 5.1.2 (IPOPT + MUMPS, orthogonal
collocation, its defaults) in the same process on the same plant. The stacks are run in
interleaved passes (every stack once per pass, ``--passes`` passes) so that a change of machine
load hits them alike; per-solve wall and CPU time [ms] of the whole controller call are measured
around the call. The table prints the median over the passes of each pass's median (and p99 /
max over all solves) and the closed-loop figures, then the issue's targets (CPU time, like the
machine's load makes fair: RTI median <= 0.2 ms and p99 <= 0.5 ms, converged SQP median <= 0.6
ms); ``benchmarks/results/crane2d_nmpc.json`` gets all of it, with the load average before and
after.

Usage::

    python benchmarks/crane2d_nmpc.py            # 30 s closed loop (300 solves), 3 passes
    python benchmarks/crane2d_nmpc.py --quick    # 10 s, 100 solves per stack and pass
    python benchmarks/crane2d_nmpc.py --jit      # also the general-sparse RTI with gcc-jit QP data

do-mpc is optional (``pip install do-mpc==5.1.2``); without it its rows are skipped.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from mpc import NMPC
from mpc.crane import planar as bench

sys.path.insert(0, str(Path(__file__).parent))
from machine_speed import fast_mode, format_speed_split, probe_ms, speed_split  # noqa: E402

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


class Timed:
    """Wall and CPU time [ms] of every call of a controller, measured around the call, and the
    machine-speed probe before it (machine_speed.py; outside the call's time)."""

    def __init__(self, ctl) -> None:
        self.ctl = ctl
        self.wall_ms: list[float] = []
        self.cpu_ms: list[float] = []
        self.probe_ms: list[float] = []

    def reset(self) -> None:
        self.ctl.reset()
        self.wall_ms, self.cpu_ms, self.probe_ms = [], [], []

    def __call__(self, t, x, forecast=None):
        self.probe_ms.append(probe_ms())
        c0, w0 = time.process_time(), time.perf_counter()
        u = self.ctl(t, x, forecast)
        self.wall_ms.append((time.perf_counter() - w0) * 1e3)
        self.cpu_ms.append((time.process_time() - c0) * 1e3)
        return u


#: Our stacks: row name -> NMPC keyword arguments. The first of each group is the default.
OURS = {
    "crane-pin sqp-rti": {"solver": "sqp-rti"},
    "crane-pin sqp-rti qpoases": {"solver": "sqp-rti", "qpsol": "qpoases"},
    "crane-pin sqp-rti sparse hpipm": {"solver": "sqp-rti", "condensing": "sparse"},
    "crane-pin sqp-rti qrqp (general sparse)": {"solver": "sqp-rti", "qpsol": "qrqp"},
    "crane-pin sqp": {"solver": "sqp"},
    "crane-pin sqp qpoases": {"solver": "sqp", "qpsol": "qpoases"},
    "crane-pin sqp sparse hpipm": {"solver": "sqp", "condensing": "sparse"},
    "crane-pin sqp qrqp (general sparse)": {"solver": "sqp", "qpsol": "qrqp"},
    "crane-pin ipopt": {"solver": "ipopt"},
    "crane-pin fatrop": {"solver": "fatrop"},
}
#: Like-for-like groups for the ratios: RTI with RTI, converged with converged.
GROUPS = {"rti": ["crane-pin sqp-rti", "crane-pin sqp-rti qpoases",
                  "crane-pin sqp-rti sparse hpipm",
                  "crane-pin sqp-rti qrqp (general sparse)", "crane-pin sqp-rti jit"],
          "converged": ["crane-pin sqp", "crane-pin sqp qpoases", "crane-pin sqp sparse hpipm",
                        "crane-pin sqp qrqp (general sparse)", "crane-pin ipopt",
                        "crane-pin fatrop", "do-mpc 5.1.2 defaults",
                        "do-mpc 5.1.2 ipopt warm"]}
#: Issue 12's targets [ms, CPU time of the controller call]: (row, summary key, bound).
TARGETS = {"rti_median": ("crane-pin sqp-rti", "cpu_median_ms", 0.2),
           "rti_p99": ("crane-pin sqp-rti", "cpu_p99_ms", 0.5),
           "sqp_median": ("crane-pin sqp", "cpu_median_ms", 0.6)}


def _summary(passes: list[dict], build_s: float) -> dict:
    """Medians over the passes of the per-pass medians; tails over all warm solves."""
    wall = np.concatenate([np.asarray(p["wall_ms"][1:]) for p in passes])
    cpu = np.concatenate([np.asarray(p["cpu_ms"][1:]) for p in passes])
    last = passes[-1]
    return {
        "build_s": build_s, "passes": len(passes), "solves": len(last["wall_ms"]),
        "fallbacks": int(sum(p["fallbacks"] for p in passes)),
        "cold_ms": float(np.median([p["wall_ms"][0] for p in passes])),
        "median_ms": float(np.median([np.median(p["wall_ms"][1:]) for p in passes])),
        "pass_medians_ms": [float(np.median(p["wall_ms"][1:])) for p in passes],
        "p90_ms": float(np.percentile(wall, 90)), "p99_ms": float(np.percentile(wall, 99)),
        "max_ms": float(wall.max()),
        "cpu_median_ms": float(np.median([np.median(p["cpu_ms"][1:]) for p in passes])),
        "cpu_p99_ms": float(np.percentile(cpu, 99)), "cpu_max_ms": float(cpu.max()),
        "mean_iterations": float(np.mean(last["iterations"][1:])),
        "max_sway_late_rad": last["cl"].max_sway_late, "final_error_m": last["cl"].final_error,
        "statuses": last["statuses"],
    }


def _make(name: str, jit: bool):
    if name.startswith("do-mpc"):
        return DoMPC(ipopt_warm_start="warm" in name)
    kw = dict(OURS[name]) if name in OURS else {"solver": "sqp-rti", "qpsol": "qrqp", "jit": jit}
    return NMPC(bench.problem(), ref=bench.REFERENCE, **kw)


def _one_pass(ctl, t_end: float, plant) -> dict:
    timed = Timed(ctl)
    cl = bench.run(timed, t_end, plant)
    if isinstance(ctl, NMPC):
        recs = ctl.stats.records
        iters, fallbacks = [r.iterations for r in recs], ctl.stats.fallbacks
        statuses = ctl.stats.summary()["statuses"]
    else:
        iters, fallbacks = ctl.iterations, 0
        statuses = {}
        for s in ctl.statuses:
            statuses[s] = statuses.get(s, 0) + 1
    return {"wall_ms": timed.wall_ms, "cpu_ms": timed.cpu_ms, "probe_ms": timed.probe_ms,
            "iterations": iters,
            "fallbacks": fallbacks, "statuses": statuses, "cl": cl}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 s closed loop instead of 30 s")
    ap.add_argument("--passes", type=int, default=3, help="interleaved passes (default 3)")
    ap.add_argument("--jit", action="store_true",
                    help="add the general-sparse RTI with gcc-jit QP data")
    ap.add_argument("--no-dompc", action="store_true", help="skip the do-mpc rows")
    ap.add_argument("--no-nlpsol", action="store_true", help="skip the ipopt and fatrop rows")
    args = ap.parse_args()
    t_end = 10.0 if args.quick else bench.T_END
    plant = bench.plant()
    load_before = os.getloadavg()
    names = [n for n in OURS if not (args.no_nlpsol and n.split()[-1] in ("ipopt", "fatrop"))]
    if args.jit:
        names.append("crane-pin sqp-rti jit")
    if not args.no_dompc:
        names += ["do-mpc 5.1.2 defaults", "do-mpc 5.1.2 ipopt warm"]
    ctls, build = {}, {}
    for name in names:
        t0 = time.perf_counter()
        try:
            ctls[name] = _make(name, args.jit)
        except ImportError:  # do-mpc not installed
            continue
        build[name] = time.perf_counter() - t0
    runs: dict[str, list] = {name: [] for name in ctls}
    for _ in range(args.passes):
        for name, ctl in ctls.items():
            runs[name].append(_one_pass(ctl, t_end, plant))
    rows = {name: _summary(runs[name], build[name]) for name in ctls}
    # each warm step sorted by the machine-speed probe before it, against the fast mode of
    # every probe of the run (all stacks, all passes)
    fast = fast_mode([p for name in runs for r in runs[name] for p in r["probe_ms"]])
    for name, r in rows.items():
        r["cpu_speed_split"] = speed_split(
            [c for p in runs[name] for c in p["cpu_ms"][1:]],
            [q for p in runs[name] for q in p["probe_ms"][1:]], skip_first=False, fast_ms=fast)
    head = (f"{'stack':<40}{'median':>8}{'cpu':>8}{'p99':>8}{'cpu p99':>8}{'max':>8}"
            f"{'cold':>8}{'iter':>6}{'fallb':>6}{'max|th| late':>13}{'|p-10|':>9}")
    print(f"2-D crane NMPC benchmark, {t_end:.0f} s closed loop, {args.passes} interleaved passes, "
          "per-solve wall and CPU time [ms] of the controller call")
    print(head)
    print("-" * len(head))
    for name, r in rows.items():
        print(f"{name:<40}{r['median_ms']:8.3f}{r['cpu_median_ms']:8.3f}{r['p99_ms']:8.3f}"
              f"{r['cpu_p99_ms']:8.3f}{r['max_ms']:8.2f}{r['cold_ms']:8.1f}"
              f"{r['mean_iterations']:6.1f}{r['fallbacks']:6d}{r['max_sway_late_rad']:13.4f}"
              f"{r['final_error_m']:9.4f}")
    ratios: dict[str, dict[str, float]] = {}
    for group, members in GROUPS.items():
        members = [m for m in members if m in rows]
        base = members[0]
        ratios[group] = {m: rows[m]["median_ms"] / rows[base]["median_ms"] for m in members[1:]}
        for m, r in ratios[group].items():
            print(f"{group}: {m} / {base} (median wall): {r:.2f}x")
    targets = {k: {"row": row, "measured_ms": rows[row][key], "bound_ms": bound,
                   "met": rows[row][key] <= bound}
               for k, (row, key, bound) in TARGETS.items() if row in rows}
    print("issue 12 targets (CPU time [ms]): " + ", ".join(
        f"{k} {t['measured_ms']:.3f} (<= {t['bound_ms']:g}: {'met' if t['met'] else 'NOT met'})"
        for k, t in targets.items()))
    # the same medians over the steps at the machine's normal speed (machine_speed.py)
    for k, (row, key, bound) in TARGETS.items():
        if row in rows and key == "cpu_median_ms":
            sp = rows[row]["cpu_speed_split"]
            v = sp["normal_median"]
            targets[f"{k}_at_normal_speed"] = {"row": row, "measured_ms": v, "bound_ms": bound,
                                               "met": v is not None and v <= bound}
            print(f"  {k}: {format_speed_split(sp)}")
    print(f"machine-speed probe: fast mode {fast:.3f} ms")
    load_after = os.getloadavg()
    print(f"load average before / after: {load_before[0]:.2f} / {load_after[0]:.2f} "
          f"on {os.cpu_count()} cores")
    print("reference (other stacks): max|theta| after 15 s ~ 0.033 rad, final |p-10| ~ 0.006 m"
          + ("" if t_end >= 30 else "  [--quick: figures are over a shorter run]"))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({
        "problem": "docs/benchmarks.md", "t_end_s": t_end,
        "passes": args.passes, "casadi": ca.__version__, "python": platform.python_version(),
        "machine": platform.machine(), "cores": os.cpu_count(),
        "load_average_before_after": [load_before[0], load_after[0]],
        "rows": rows,
        # earlier runs: do-mpc / our RTI; now also our other RTI paths / the default RTI
        "speed_ratio_vs_rti": {**ratios.get("rti", {}), **{
            m: rows[m]["median_ms"] / rows["crane-pin sqp-rti"]["median_ms"]
            for m in rows if m.startswith("do-mpc")}},
        "speed_ratio_vs_sqp": ratios.get("converged", {}),
        "targets": targets,
    }, indent=2))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
