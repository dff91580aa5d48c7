"""The 8-link chain twin's stage linearisation ``(x⁺, A_k, B_k)``: CPU time per shooting interval
and per horizon, and how far the frozen Jacobian is from the exact one.

Variants of :class:`crane_pin.dynamics.derivatives.RK4Linearisation` (N = 40 intervals of 0.1 s,
4 RK4 substeps, as ``CraneMPC`` builds the chain twin):

* ``stages``: exact, Pinocchio's ABA derivatives at all 16 RK4 stages, drag and friction
  derivatives in numpy (``compiled=False``);
* ``stages_compiled``: the same with the drag and friction part compiled
  (:func:`~crane_pin.dynamics.derivatives.drag_friction_function`);
* ``frozen_numpy``: one ABA derivative per interval, numpy drag part, the compiled RK4 map called
  as an ordinary CasADi call (``F(x, u, w).full()``): the configuration before the buffers;
* ``frozen``: one ABA derivative per interval (at the midpoint of its step), compiled drag part,
  the compiled RK4 map through zero-copy buffers, one call per interval;
* ``frozen_horizon``: the same, all N intervals in one call
  (:meth:`~crane_pin.dynamics.derivatives.RK4Linearisation.horizon`: the RK4 map mapped over
  the intervals, the matrix algebra as stacked numpy operations);
* ``frozen_blocks``: the horizon with one frozen Jacobian per move block of the QP
  (``blocks=default_blocks(N)``, 11 for N = 40; the states still from every interval's
  nonlinear step): what ``CraneMPC``'s RTI runs for the chain twin
  (:data:`mpc.crane.controller.CHAIN_JACOBIAN_BLOCKS`).

Each figure is the median over ``--passes`` passes of the N intervals at the states of a swinging
chain in wind (``process_time``, CPU; wall beside it). Accuracy: ``max |A_frozen − A_exact| /
max |A_exact|`` at those states and at a hanging chain (small kinks) in 12 m/s wind; and
(``horizons``) on the horizons the chain twin's MPC linearises in closed loop (the first
``--loop-seconds`` of a 10 m move in 12 m/s wind, every 10th step), per interval for ``A`` and
``B`` and for the horizon's sensitivities ``∂x_k/∂V`` to the blocked QP inputs (what the
condensed QP sees), frozen per interval and per block against the exact Jacobian through the
RK4 stages.

Usage::

    python benchmarks/chain_linearisation.py [--passes 7] [--loop-seconds 10]

Prints a table and writes benchmarks/results/chain_linearisation.json.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from crane_pin.dynamics import CraneDynamics
from crane_pin.dynamics.derivatives import RK4Linearisation
from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.symbolic.codegen import compile_function
from crane_pin.wind import ConstantWind
from mpc.crane.controller import STATE_MAP_FLAGS, CraneMPC
from mpc.crane.model import PREDICTION_COULOMB_VELOCITY, twin_model
from mpc.nmpc.integrators import rk4
from mpc.nmpc.rti import default_blocks

RESULTS = Path(__file__).parent / "results" / "chain_linearisation.json"


def _states(crane, n: int, kink: float, rate: float, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [np.concatenate([crane.q0 + kink * rng.standard_normal(crane.nq),
                            rate * rng.standard_normal(crane.nv)]) for _ in range(n)]


def _loop_horizons(crane, seconds: float, every: int = 10) -> list[tuple[np.ndarray, ...]]:
    """``(X, U, P)`` of every ``every``-th horizon the chain twin's MPC linearises (its RTI
    steps, not the cold start) moving the hook 10 m in 12 m/s wind."""
    ctrl = CraneMPC(crane, [10.0, 0.0], forecast="persistence", model="twin",
                    max_wall_ms=np.inf)
    lin, seen = ctrl.nmpc.backend.linearize, []
    horizon = lin.horizon

    def record(X, U, P):
        if ctrl.nmpc.stats.solves:  # not the iterations of the cold start
            seen.append((X.copy(), U.copy(), P.copy()))
        return horizon(X, U, P)

    lin.horizon = record
    simulate(crane, ctrl, ConstantWind(12.0), duration=seconds, integrator="rk4")
    return seen[::every]


def _sensitivities(A: np.ndarray, B: np.ndarray, blocks: tuple[int, ...]) -> np.ndarray:
    """``∂x_k/∂V`` (N, nx, nb nu) of the states of a horizon ``x_{k+1} = A_k x_k + B_k v_k``
    (``x_0`` fixed) to the inputs held over ``blocks``."""
    held = np.repeat(np.arange(len(blocks)), blocks)
    nu = B.shape[2]
    G, out = np.zeros((A.shape[1], len(blocks) * nu)), []
    for k in range(len(A)):
        G = A[k] @ G
        G[:, held[k] * nu:(held[k] + 1) * nu] += B[k]
        out.append(G.copy())
    return np.array(out)


def _horizon_accuracy(horizons, exact, variants, blocks) -> dict:
    """Per variant: the medians and maxima over the horizons' intervals of ``max|ΔA| / max|A|``
    and ``max|ΔB| / max|B|``, and of ``max|ΔG| / max|G|`` of the sensitivities per horizon."""
    rel = {name: {"A": [], "B": [], "G": []} for name in variants}
    for X, U, P in horizons:
        xe, Ae, Be = exact.horizon(X, U, P)
        Ge = _sensitivities(Ae, Be, blocks)
        for name, lin in variants.items():
            _, A, B = lin.horizon(X, U, P)
            rel[name]["A"] += list(np.abs(A - Ae).max(axis=(1, 2)) / np.abs(Ae).max(axis=(1, 2)))
            rel[name]["B"] += list(np.abs(B - Be).max(axis=(1, 2)) / np.abs(Be).max(axis=(1, 2)))
            G = _sensitivities(A, B, blocks)
            rel[name]["G"].append(np.abs(G - Ge).max() / np.abs(Ge).max())
    return {name: {f"{k}_relative_{stat}": float(fn(v)) for k, v in parts.items()
                   for stat, fn in (("median", np.median), ("max", np.max))}
            for name, parts in rel.items()} | {"horizons": len(horizons)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--passes", type=int, default=7)
    ap.add_argument("--N", type=int, default=40)
    ap.add_argument("--loop-seconds", type=float, default=10.0,
                    help="closed-loop time whose MPC horizons the accuracy is measured on [s]")
    args = ap.parse_args()
    crane = load("shipyard_gantry_chain")
    dt, substeps, vs = 0.1, 4, PREDICTION_COULOMB_VELOCITY
    scale = crane.force_limits.astype(float)
    F = compile_function(rk4(twin_model(crane, coulomb_velocity=vs).f, dt, substeps),
                         flags=STATE_MAP_FLAGS)  # as CraneMPC compiles it

    def make(jacobian: str, compiled: bool, step=None, blocks=None) -> RK4Linearisation:
        return RK4Linearisation(CraneDynamics(crane, coulomb_velocity=vs), dt, substeps, scale,
                                jacobian=jacobian, step=step, compiled=compiled, blocks=blocks)

    variants = {"stages": make("stages", False), "stages_compiled": make("stages", True),
                "frozen_numpy": make("frozen", False,
                                     lambda x, u, w: F(x, u, w).full().ravel()),
                "frozen": make("frozen", True, F)}
    states = _states(crane, args.N, 0.03, 0.05)
    u0, w0 = np.array([0.2, -0.1]), np.array([12.0, 2.0])
    us, ws = np.tile(u0, (args.N, 1)), np.tile(w0, (args.N, 1))
    runs = {label: (lambda lin=lin: [lin(s, u0, w0) for s in states])
            for label, lin in variants.items()}
    blocks = default_blocks(args.N)
    by_block = make("frozen", True, F, blocks)
    runs["frozen_horizon"] = lambda: variants["frozen"].horizon(np.array(states), us, ws)
    runs["frozen_blocks"] = lambda: by_block.horizon(np.array(states), us, ws)
    rows = {}
    for label, run in runs.items():
        wall, cpu = [], []
        for _ in range(args.passes):
            t0, c0 = time.perf_counter(), time.process_time()
            run()
            wall.append((time.perf_counter() - t0) * 1e3 / args.N)
            cpu.append((time.process_time() - c0) * 1e3 / args.N)
        rows[label] = {"interval_cpu_ms": float(np.median(cpu)),
                       "interval_wall_ms": float(np.median(wall)),
                       "horizon_cpu_ms": float(np.median(cpu)) * args.N,
                       "horizon_wall_ms": float(np.median(wall)) * args.N}
    exact, frozen = variants["stages_compiled"], variants["frozen"]
    reference = variants["stages"]
    accuracy = {}
    for label, pts in (("swinging", states[:8]), ("hanging", _states(crane, 8, 0.002, 0.002))):
        rel, same = [], []
        for s in pts:
            xe, Ae, Be = exact(s, u0, w0)
            xf, Af, _ = frozen(s, u0, w0)
            xr, Ar, Br = reference(s, u0, w0)
            rel.append(np.abs(Af - Ae).max() / np.abs(Ae).max())
            same.append(max(np.abs(Ae - Ar).max(), np.abs(Be - Br).max(), np.abs(xf - xe).max()))
        accuracy[label] = {"frozen_relative_difference_A_median": float(np.median(rel)),
                           "frozen_relative_difference_A_max": float(np.max(rel)),
                           "compiled_vs_numpy_max_abs": float(np.max(same))}
    if args.loop_seconds > 0:
        accuracy["horizons"] = _horizon_accuracy(
            _loop_horizons(crane, args.loop_seconds), exact,
            {"frozen": frozen, "frozen_blocks": by_block}, blocks)
    load_avg = os.getloadavg()
    out = {"N": args.N, "dt": dt, "substeps": substeps, "passes": args.passes,
           "blocks": list(blocks), "loop_seconds": args.loop_seconds,
           "load_average_1min": load_avg[0], "variants": rows, "accuracy": accuracy}
    print(f"8-link chain twin, N = {args.N}, {substeps} RK4 substeps, medians of {args.passes} "
          f"passes, load {load_avg[0]:.2f}")
    print(f"{'variant':<18}{'CPU/interval ms':>16}{'CPU/horizon ms':>16}{'wall/horizon ms':>17}")
    for label, r in rows.items():
        print(f"{label:<18}{r['interval_cpu_ms']:>16.3f}{r['horizon_cpu_ms']:>16.1f}"
              f"{r['horizon_wall_ms']:>17.1f}")
    for label, a in accuracy.items():
        if label == "horizons":
            for name, r in a.items():
                if name != "horizons":
                    print(f"closed-loop horizons ({a['horizons']}), {name} vs exact: "
                          + ", ".join(f"{k} {v:.1e}" for k, v in r.items()))
            continue
        print(f"{label}: frozen vs exact max|ΔA|/max|A| median "
              f"{a['frozen_relative_difference_A_median']:.2e}, max "
              f"{a['frozen_relative_difference_A_max']:.2e}; compiled vs numpy exact "
              f"{a['compiled_vs_numpy_max_abs']:.1e}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
