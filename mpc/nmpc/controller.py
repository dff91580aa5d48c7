"""Nonlinear model predictive controller over an :class:`~mpc.nmpc.problem.OCP`.

Each step: fix ``x_0`` to the measured state, load the stage parameters (wind forecast), the
references and the last applied input, solve from the shifted previous solution, apply ``u_0``.
The NLP and its solver are built once, in the constructor; one step costs one solver call (RTI)
plus the Python around it: checking ``x0``, packing the parameters, shifting the warm start,
clipping the applied input and recording the step: 35 us CPU (a fast process) to 70 us (a slow
one) on the 2-D benchmark, 85-110 us on the 3-D cranes (2-core machine, load 1.8-3).

The SQP variants run the bounded-time structured path (:mod:`mpc.nmpc.rti`) by default when the
problem is small enough for full condensing, or becomes so with move blocking (the 3-D cranes:
:mod:`mpc.nmpc.condensing`): the QP is kept in its stage structure (the previous
input carried in the state when there is an input-rate weight), condensed and solved by the
dense dual active-set solver DAQP warm-started from the shifted previous working set (qpOASES hot
start on request), linearisation and QP assembly in one compiled C function. Its sparse form
(HPIPM) is used for an external linearisation or on request (``condensing="sparse"``); larger
problems otherwise keep the general-sparse path (:class:`mpc.nmpc.solvers.GaussNewtonSQP`,
``qrqp``), also selected by ``qpsol="qrqp"`` or ``"osqp"``.

A failed or late solve never stops the loop. The controller then applies the previous accepted
plan shifted by the number of steps since it was computed (``u_{age}``), or, once that plan is used
up, the backup law ``fallback(x)`` (e.g. LQR); the step is recorded with ``fallback=True``,
counted in :attr:`NMPC.stats` and :attr:`NMPC.fallback_reasons`, and logged (logger
``mpc.nmpc.controller``, level WARNING) with its reason.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from crane_pin.exceptions import ControllerError
from mpc.nmpc import condensing as blocked_condensing
from mpc.nmpc.problem import OCP
from mpc.nmpc.rti import (
    BLOCKED_MAX_STATES,
    CONDENSE_MAX_STATES,
    CONDENSE_MAX_VARIABLES,
    CONDENSINGS,
    StructuredSQP,
    check_blocks,
    default_blocks,
    default_slack_blocks,
)
from mpc.nmpc.solvers import GaussNewtonSQP, NlpsolBackend
from mpc.nmpc.stats import RunStats, SolveStats
from mpc.nmpc.transcription import Transcription

SOLVERS = ("sqp-rti", "sqp", "ipopt", "fatrop")
#: QP solvers of the structured path; ``None`` lets the condensing choose.
STRUCTURED_QPSOLS = (None, "qpoases", "daqp", "hpipm")
#: QP solvers of the general-sparse path (:class:`mpc.nmpc.solvers.GaussNewtonSQP`).
LEGACY_QPSOLS = ("qrqp", "osqp")
#: Faults :meth:`NMPC.inject_fault` can inject.
FAULTS = ("qp_failure", "timeout")
_F64 = np.dtype(np.float64)

log = logging.getLogger("mpc.nmpc.controller")


class NMPC:
    """Multiple-shooting NMPC with warm start, bounded-time QP, fallback and per-solve statistics.

    Parameters
    ----------
    problem
        The optimal control problem.
    solver
        ``"sqp-rti"`` (one Gauss-Newton SQP iteration per step), ``"sqp"`` (Gauss-Newton SQP to
        convergence), ``"ipopt"`` or ``"fatrop"`` (CasADi ``nlpsol``).
    qpsol
        QP solver of the SQP variants. ``None`` (default): the structured path with full
        condensing and ``daqp`` when the problem is small enough for it (``N (nu + ns)`` <=
        :data:`mpc.nmpc.rti.CONDENSE_MAX_VARIABLES`,
        ``nx`` <= :data:`mpc.nmpc.rti.CONDENSE_MAX_STATES`) or becomes so with move blocking
        (``move_blocking``), or when ``linearize`` is given or ``condensing`` is not ``"auto"``
        (then sparse ``hpipm`` for a large problem); otherwise the general-sparse path with
        ``qrqp``.
        ``"qpoases"``, ``"daqp"`` or ``"hpipm"`` force that solver on the structured path
        (``daqp`` and ``qpoases`` are dense: full condensing); ``"qrqp"`` or ``"osqp"`` select
        the general-sparse path. DAQP is the default of full condensing because its RTI step was
        measured faster than qpOASES' on the 2-D benchmark (docs/benchmarks.md) in the median
        and, more so, in the tail; converged SQP is level (``benchmarks/crane2d_nmpc.py``).
    backup_qpsol
        General-sparse path only: QP solver retried when the first one's answer fails the KKT
        check (default ``hpipm``, replaced by ``osqp`` when the problem has an input-rate weight;
        ``None`` for no retry). The structured path has no backup QP:
        a failed QP goes straight to the fallback.
    condensing
        Structured path: ``"full"``, ``"sparse"`` or ``"auto"`` (full for small ``N (nu + ns)``
        and ``nx``, see :mod:`mpc.nmpc.rti`).
    linearize
        Structured path: optional external stage linearisation, used instead of the CasADi RK4
        Jacobian. Called once per shooting interval and SQP iteration as
        ``linearize(x_k, u_k, p_k) -> (x_next, A_k, B_k)`` with numpy arrays ``x_k`` (nx,),
        ``u_k`` (nu,), ``p_k`` (np,) (the stage parameters, e.g. the wind forecast [m/s]) and
        returning the discrete-time map over one interval ``dt`` of the OCP:
        ``x_next = F(x_k, u_k, p_k)`` (nx,), ``A_k = ∂F/∂x`` (nx, nx), ``B_k = ∂F/∂u`` (nx, nu),
        all finite floats in the OCP's units. ``x_k`` is the original state (never the
        augmented one). The OCP's own ``dynamics`` still define the cost, bounds and the
        ipopt / fatrop solvers; the callback must describe the same model (its discretisation
        may differ, e.g. another integrator). It is called from Python N times per SQP
        iteration, at the current linearisation point (the shifted previous plan), so its cost
        adds to every step. Non-finite values make that step a counted fallback (``qp_failed``);
        wrong shapes raise :class:`ControllerError`.
    max_iter
        SQP iteration cap; default 1 for ``sqp-rti``, 50 for ``sqp``, solver default otherwise.
    move_blocking
        Structured full-condensing path (DAQP): hold each QP input (and slack) over blocks of
        intervals, given as their lengths summing to ``N``, so that the dense QP has ``nb (nu +
        ns)`` variables whatever ``N``; the prediction keeps every interval's linearisation and
        the state bounds every stage (:mod:`mpc.nmpc.condensing`, condensed in C). ``"auto"``
        (default): :func:`mpc.nmpc.rti.default_blocks` when the unblocked dense QP is too
        large for full condensing (more than :data:`mpc.nmpc.rti.CONDENSE_MAX_VARIABLES`
        inputs or :data:`mpc.nmpc.rti.CONDENSE_MAX_STATES` states) and the blocked one is not
        (at most :data:`mpc.nmpc.rti.BLOCKED_MAX_STATES` states, or any number with an
        external ``linearize``: no symbolic stage Jacobian is built then), e.g. the 3-D cranes
        and the 8-link chain's full twin (40 x 4
        inputs and slacks -> inputs over 11 blocks, slacks over 2: 26 variables); never on a
        problem small enough unblocked (the 2-D benchmark keeps its problem), which ``"auto"``
        gives one block per interval (inputs and slacks): the unblocked QP, condensed by the
        same C; nor without a C compiler, which the C condensing needs (a small problem is
        then condensed by CasADi). ``None`` or ``"none"``: no blocking, the small problem's
        QP condensed by CasADi's SX recursion (the path is then chosen as before: the
        general-sparse qrqp one for a large problem).
        The choice and its reason are :attr:`qp_path` and :attr:`qp_reason`.
    slack_blocking
        With move blocking: the soft constraints' slacks held over these blocks (lengths
        summing to ``N``); ``None``: :func:`mpc.nmpc.rti.default_slack_blocks` with ``"auto"``
        blocking, else the inputs' blocks.
    qp_max_iter
        Structured path: QP iteration cap per SQP iteration (default
        :data:`mpc.nmpc.solvers.QP_MAX_ITER`); ``solver_options["max_iter"]`` means the same there.
    max_wall_ms
        Deadline [ms] (a closed loop uses half its control period): the structured path starts
        no SQP iteration predicted to end past it and gives qpOASES it as its CPU-time cap (and
        the Python daqp package, when that path runs, its time limit; DAQP's C API has none: its
        iteration cap bounds the time); a warm step still answering later is rejected (status
        ``timeout``) and the
        fallback is applied. The cold first solve after :meth:`reset` is exempt: it is the
        start-up solve, made before the loop runs.
    tol
        Step tolerance of ``sqp``.
    ref
        Default output reference, ``(ny,)`` or ``(N + 1, ny)``.
    fallback
        Backup law ``u = fallback(x)`` (e.g. LQR or braking) used when no previous plan is left;
        default: the input closest to zero within the bounds.
    cold_iterations
        SQP iterations of the first solve after :meth:`reset` (RTI needs a good first guess).
    solver_options, jit
        Extra back-end options (QP plugin options on the SQP paths); general-sparse and nlpsol
        paths: compile the generated code with gcc.
    compile_stage
        SQP variants: compile the stage linearisation with gcc, cached on disk (default: when it
        is large, see :class:`mpc.nmpc.solvers.GaussNewtonSQP`); on the structured path it also
        applies to the QP assembly (:mod:`mpc.nmpc.rti`).

    Attributes
    ----------
    stats : RunStats
        Per-solve records since :meth:`reset` (``stats.fallbacks``, ``stats.late``).
    qp_reason : str
        Why the QP path has (or has not) move blocking, one phrase for the console.
    fallback_reasons : dict
        Fallback steps since :meth:`reset` by reason (``qp_failed``, ``timeout``,
        ``exception``); :attr:`fallback_counts` splits them by what was applied.
    """

    def __init__(self, problem: OCP, solver: str = "sqp-rti", *, qpsol: str | None = None,
                 backup_qpsol: str | None = "hpipm",
                 max_iter: int | None = None, max_wall_ms: float = np.inf, tol: float = 1e-6,
                 ref=None, fallback: Callable[[np.ndarray], np.ndarray] | None = None,
                 cold_iterations: int = 30, solver_options: dict | None = None,
                 jit: bool = False, compile_stage: bool | None = None,
                 condensing: str = "auto", linearize: Callable | None = None,
                 qp_max_iter: int | None = None,
                 move_blocking: str | Sequence[int] | None = "auto",
                 slack_blocking: Sequence[int] | None = None) -> None:
        if solver not in SOLVERS:
            raise ControllerError(f"NMPC solver must be one of {SOLVERS}, got {solver!r}")
        if qpsol not in STRUCTURED_QPSOLS + LEGACY_QPSOLS:
            raise ControllerError(f"NMPC qpsol must be one of "
                                  f"{STRUCTURED_QPSOLS + LEGACY_QPSOLS}, got {qpsol!r}")
        if condensing not in CONDENSINGS:
            raise ControllerError(f"NMPC condensing must be one of {CONDENSINGS}, "
                                  f"got {condensing!r}")
        sqp = solver in ("sqp-rti", "sqp")
        nv = problem.nu + problem.ns
        small = (problem.N * nv <= CONDENSE_MAX_VARIABLES
                 and problem.nx <= CONDENSE_MAX_STATES)
        blocks, self.qp_reason = self._blocking(problem, sqp and qpsol in (None, "daqp")
                                                and condensing != "sparse", small, move_blocking,
                                                external=linearize is not None)
        # auto on a small problem: one block per interval, the unblocked QP condensed in C
        self._unblocked_c = blocks is not None and small and move_blocking == "auto"
        if (slack_blocking is None and blocks is not None and move_blocking == "auto"
                and not small):  # blocked inputs, blocked slacks
            slack_blocking = default_slack_blocks(problem.N)
        if slack_blocking is not None and (blocks is None or self._unblocked_c):
            raise ControllerError("NMPC slack_blocking needs move blocking (given as block "
                                  "lengths, or 'auto' on a problem too large unblocked)")
        # default: the structured path where full condensing applies (measured, tested on the
        # 2-D benchmark), with move blocking where the unblocked dense QP is too large (the
        # 3-D cranes), or for an external linearisation; else the general-sparse qrqp path
        self.structured = sqp and (qpsol in STRUCTURED_QPSOLS[1:] or (qpsol is None and (
            small or blocks is not None or linearize is not None or condensing != "auto")))
        if sqp and not self.structured and qpsol is None:
            qpsol = "qrqp"
        if not self.structured and backup_qpsol == "hpipm" and problem.R_du.any():
            # on the general-sparse path the rate term couples u_k and u_{k-1}: HPIPM's stage
            # structure cannot take that Hessian, osqp can
            backup_qpsol = "osqp"
        if linearize is not None and not self.structured:
            raise ControllerError("NMPC linearize needs solver 'sqp-rti' or 'sqp' with a "
                                  f"structured qpsol {STRUCTURED_QPSOLS}, got solver={solver!r}, "
                                  f"qpsol={qpsol!r}")
        self.problem, self.solver_name = problem, solver
        self.max_wall_ms = float(max_wall_ms)
        self.tr = Transcription(problem, augment=self.structured and bool(problem.R_du.any()))
        if self.structured:
            n = max_iter if max_iter is not None else (1 if solver == "sqp-rti" else 50)
            qp_opts = dict(solver_options or {})
            if "max_iter" in qp_opts:  # the QP iteration cap, as for qrqp on the sparse path
                cap = qp_opts.pop("max_iter")
                qp_max_iter = cap if qp_max_iter is None else qp_max_iter
            self.backend = StructuredSQP(self.tr, condensing, qpsol, max_iter=n, tol=tol,
                                         qp_max_iter=qp_max_iter, max_wall_ms=max_wall_ms,
                                         linearize=linearize, qp_options=qp_opts or None,
                                         compile=compile_stage, blocks=blocks,
                                         slack_blocks=slack_blocking)
            self._cold = self.backend.with_iterations(cold_iterations) if n < cold_iterations \
                else None
        elif sqp:
            n = max_iter if max_iter is not None else (1 if solver == "sqp-rti" else 50)
            kw = {"qpsol": qpsol, "tol": tol, "qp_options": solver_options,
                  "backup_qpsol": backup_qpsol, "jit": jit, "compile_stage": compile_stage}
            self.backend = GaussNewtonSQP(self.tr, max_iter=n, max_wall_ms=max_wall_ms, **kw)
            # the first solve after a reset has no warm start: iterate it to convergence
            self._cold = (GaussNewtonSQP(self.tr, max_iter=cold_iterations, **kw)
                          if n < cold_iterations else None)
        else:
            opts = dict(solver_options or {})
            if max_iter is not None:
                opts[f"{solver}.max_iter"] = int(max_iter)
            self.backend = NlpsolBackend(self.tr, solver, opts, max_wall_ms, jit)
            self._cold = None
        self._fallback = fallback
        # sizes as ints: the OCP's properties ask CasADi each time, in every step
        self._dims = (problem.nx, problem.nu, problem.np, problem.ny, problem.N)
        # the structured path's iteration input, filled in place: the parameters, x̃0 and the
        # warm start are written where the solver reads them, one copy of each less per step
        # (the solver leaves them as they were: StructuredSQP.solve)
        inputs = self.backend.inputs if self.structured else None
        self._P = np.zeros(self.tr.nP) if inputs is None else inputs[1]
        self._P_blocks = self.tr.parameter_views(self._P)
        self._wl_in = None if inputs is None else inputs[0]
        # per-step constants: on arrays this small a numpy call costs more than its arithmetic
        # (more so right after the solver's C code has evicted numpy from the caches), and a
        # broadcasting one several times a plain one
        nz, nxa, nu, N = self.tr.nz, self.tr.nxa, problem.nu, problem.N
        # the warm start is one packed vector [w, lam_x, lam_g] (the structured solvers copy it
        # in with one call); one gather of it shifts all three (tr.shift, tr.shift_g), and of an
        # accepted answer also takes the inputs u_0 .. u_{N-1} behind them
        nw = self.tr.nw
        self._shift_wl = np.concatenate([self.tr.shift_index, nw + self.tr.shift_index,
                                         2 * nw + self.tr.shift_g_index])
        self._plan_index = (np.arange(N)[:, None] * nz + nxa + np.arange(nu)).ravel()
        self._gather = np.concatenate([self._shift_wl, self._plan_index])
        self._nwl = 2 * nw + self.tr.ng
        self._u_lb, self._u_ub = problem.u_lb.copy(), problem.u_ub.copy()
        self._u_bounds = tuple(zip(problem.u_lb.tolist(), problem.u_ub.tolist()))
        # (x_0, u_{-1}) of the augmented state, and its two parts
        self._x0a = np.zeros(nxa) if inputs is None else inputs[2]
        self._x0a_parts = (self._x0a[:problem.nx], self._x0a[problem.nx:])
        self._p_shape, self._ref_shape = (N + 1, problem.np), (N + 1, problem.ny)
        self._no_p = np.zeros((N + 1, problem.np))
        self.ref = self._broadcast("ref", np.zeros(problem.ny) if ref is None else ref,
                                   problem.ny)
        self._faults: list[str] = []
        self.stats = RunStats()
        self.reset()

    @staticmethod
    def _blocking(problem: OCP, dense: bool, small: bool,
                  move_blocking: str | Sequence[int] | None, external: bool = False
                  ) -> tuple[tuple[int, ...] | None, str]:
        """The move blocking of the structured full-condensing path (``None``: none) and why,
        one phrase for the console (:attr:`qp_reason`).

        ``auto`` blocks up to :data:`mpc.nmpc.rti.BLOCKED_MAX_STATES` states, and at any size
        with an ``external`` linearisation: then no symbolic Jacobian of the stage is built and
        the C condensing's O(N nx² nV) beats the sparse Riccati QP's O(N nx³) (8-link chain
        twin, 38 states with the previous input, N = 40: the condensing 2.3 ms and the DAQP
        solve ~1 ms of a 24 ms RTI step, against 45 ms for sparse HPIPM alone in a 62 ms one;
        load 1.8, 2 cores)."""
        N, nv = problem.N, problem.nu + problem.ns
        if move_blocking is None or move_blocking == "none":
            return None, "move blocking off"
        if not isinstance(move_blocking, str):
            if not dense:
                raise ControllerError("move blocking needs the structured full-condensing path "
                                      "(solver 'sqp-rti' or 'sqp', qpsol None or 'daqp', "
                                      "condensing not 'sparse')")
            blocks = check_blocks(move_blocking, N)
            return blocks, f"move blocking {','.join(map(str, blocks))} (given)"
        if move_blocking != "auto":
            raise ControllerError(f"NMPC move_blocking must be 'auto', 'none', None or block "
                                  f"lengths summing to N, got {move_blocking!r}")
        if small:
            # the same QP, condensed by the C loops instead of the SX recursion's straight-line
            # code, whose ~57k instructions for the 2-D benchmark's 40 stages run from beyond
            # the instruction cache: per RTI step 0.239 -> 0.228 ms CPU in the machine's slow
            # phase, level at its normal speed (0.142 / 0.143; paired passes, load 0.6)
            if not dense:
                return None, f"{N} x {nv} QP inputs: full condensing without blocking"
            try:
                blocked_condensing.library()
            except ControllerError as exc:
                log.info("NMPC: %s; the condensing is CasADi's", exc)
                return None, f"{N} x {nv} QP inputs: full condensing without blocking (SX)"
            return (1,) * N, f"{N} x {nv} QP inputs: full condensing without blocking, in C"
        blocks = default_blocks(N)
        n_var = len(blocks) * problem.nu + len(default_slack_blocks(N)) * problem.ns
        if not dense:
            return None, "move blocking only on the full-condensing daqp path"
        if n_var > CONDENSE_MAX_VARIABLES or (problem.nx > BLOCKED_MAX_STATES and not external):
            return None, (f"too large for full condensing even with move blocking "
                          f"({n_var} variables, {problem.nx} states)")
        try:  # the blocked condensing is C: without a compiler, the general-sparse path
            blocked_condensing.library()
        except ControllerError as exc:
            log.warning("NMPC: %s", exc)
            return None, "move blocking off: no C compiler for its condensing"
        slacks = (f", slacks over {len(default_slack_blocks(N))}" if problem.ns else "")
        large = (f"; at {problem.nx} states condensed in C on the external linearisation, "
                 "cheaper than the sparse Riccati QP" if problem.nx > BLOCKED_MAX_STATES else "")
        return blocks, (f"{N} x {nv} QP inputs{' and slacks' if problem.ns else ''} are too "
                        f"many for a dense QP: inputs held over {len(blocks)} blocks{slacks} "
                        f"({n_var} variables), every interval predicted{large}")

    # -- Controller protocol -------------------------------------------------------------------
    def reset(self, u_prev=None) -> None:
        """Forget the warm start, the plan and the statistics; ``u_prev`` is ``u_{-1}``."""
        nu = self.problem.nu
        self._u_prev = np.zeros(nu) if u_prev is None else np.asarray(u_prev, float).ravel()
        # _w, _lam_x, _lam_g: views of the packed warm start _wl (None before the first solve)
        self._wl: np.ndarray | None = None
        self._w: np.ndarray | None = None
        self._lam_x = np.zeros(self.tr.nw)
        self._lam_g = np.zeros(self.tr.ng)
        self._plan: np.ndarray | None = None  # the accepted inputs (N nu,), not yet clipped
        self._age = 0
        self.stats = RunStats()
        self.fallback_reasons: dict[str, int] = {}
        self.fallback_counts = {"plan": 0, "law": 0}
        self.injected_faults = 0
        self._faults = []
        # the QP solvers' own memory (hot-start working sets, osqp's rho) goes too: a reset
        # controller must repeat the run of a fresh one
        for backend in (self.backend, self._cold):
            if isinstance(backend, (GaussNewtonSQP, StructuredSQP)):
                backend.reset()

    @property
    def backup_qp_calls(self) -> int:
        """QP solves since :meth:`reset` that fell to the backup QP solver (general-sparse path;
        always 0 on the structured path, which has no backup QP)."""
        return sum(b.backup_calls for b in (self.backend, self._cold)
                   if isinstance(b, (GaussNewtonSQP, StructuredSQP)))

    def inject_fault(self, kind: str, count: int = 1) -> None:
        """Make the next ``count`` solves fail as ``kind`` (fault injection for tests).

        ``"qp_failure"``: the QP answer is treated as failed; ``"timeout"``: the answer is
        treated as arriving after the deadline. Both take the fallback path exactly as real
        faults do (counted in :attr:`stats` and :attr:`fallback_reasons`, and
        :attr:`injected_faults`).
        """
        if kind not in FAULTS:
            raise ControllerError(f"NMPC fault must be one of {FAULTS}, got {kind!r}")
        self._faults.extend([kind] * int(count))

    def fallback_summary(self) -> dict:
        """Fallback statistics since :meth:`reset`.

        Keys: ``fallbacks`` (steps), ``reasons`` (count per reason), ``plan`` (steps that applied
        the shifted previous plan), ``law`` (steps that applied the backup law), ``injected``
        (of them, injected by :meth:`inject_fault`), ``late`` (rejected for the deadline).
        """
        return {"fallbacks": self.stats.fallbacks, "reasons": dict(self.fallback_reasons),
                **self.fallback_counts, "injected": self.injected_faults,
                "late": self.stats.late}

    def __call__(self, t: float, x: np.ndarray, forecast: np.ndarray | None = None) -> np.ndarray:
        """Controller protocol: ``solve(x, forecast)`` with the default reference."""
        return self.solve(x, forecast)

    # -- solving -------------------------------------------------------------------------------
    def _broadcast(self, name: str, value, n: int) -> np.ndarray:
        N = self._dims[4]
        arr = np.asarray(value, dtype=float)
        if arr.shape == (N + 1, n):  # the usual case: a full forecast
            return arr
        if n == 0:
            return np.zeros((N + 1, 0))
        if arr.ndim <= 1 and arr.size == n:
            return np.broadcast_to(arr.ravel(), (N + 1, n))
        if arr.ndim == 2 and arr.shape[1] == n and arr.shape[0] in (N, N + 1):
            return arr if arr.shape[0] == N + 1 else np.vstack([arr, arr[-1:]])
        raise ControllerError(
            f"NMPC {name} must have shape ({n},), ({N}, {n}) or ({N + 1}, {n}), got {arr.shape}"
        )

    def _initial_guess(self, x0a: np.ndarray) -> np.ndarray:
        tr, ocp = self.tr, self.problem
        w = np.zeros(tr.nw)
        u0 = np.clip(0.0, ocp.u_lb, ocp.u_ub)
        for k in range(ocp.N + 1):
            w[tr.ix(k)] = x0a
            if k < ocp.N:
                w[tr.iu(k)] = u0
        return w

    def _plan_input(self, k: int) -> np.ndarray:
        """Input ``k`` (nu,) of the accepted plan, clipped to the bounds: interior-point answers
        may sit a few 1e-9 outside them, DAQP's up to its primal tolerance (1e-6); never command
        that, neither now nor from the plan later."""
        nu = self._dims[1]
        row = self._plan[k * nu:(k + 1) * nu]
        # strictly inside the bounds (the usual case) the clip returns the row as it is: tested
        # in Python, a copy instead of two numpy calls. On a bound (a signed zero there) or nan:
        # numpy's own maximum and minimum
        for v, (lo, hi) in zip(row.tolist(), self._u_bounds):
            if not lo < v < hi:
                return np.minimum(np.maximum(row, self._u_lb), self._u_ub)
        return row.copy()

    def _brake(self, x0: np.ndarray) -> np.ndarray:
        if self._fallback is not None:
            return np.asarray(self._fallback(x0), float).ravel()
        return np.clip(0.0, self.problem.u_lb, self.problem.u_ub)

    def solve(self, x0: np.ndarray, p_stages: np.ndarray | None = None, ref=None) -> np.ndarray:
        """Input ``u_0`` (nu,) for the measured state ``x0`` (nx,).

        Parameters
        ----------
        x0
            Measured state.
        p_stages
            Stage parameters (wind forecast): ``(np,)``, ``(N, np)`` or ``(N + 1, np)``;
            ``None`` means zeros.
        ref
            Output reference, ``(ny,)`` or ``(N + 1, ny)``; ``None`` uses :attr:`ref`.
        """
        t0 = time.perf_counter()
        tr = self.tr
        nx, nu, np_, ny, N = self._dims
        if type(x0) is not np.ndarray or x0.ndim != 1 or x0.dtype is not _F64:
            x0 = np.asarray(x0, dtype=float).ravel()
        # in Python: a numpy reduction costs more than the whole test for nx <= 40. A sum of
        # floats is finite if every term is (an inf or a nan makes it inf or nan); only a sum
        # that overflowed needs the entry-by-entry test
        if x0.size != nx or not (math.isfinite(sum(xs := x0.tolist()))
                                 or all(map(math.isfinite, xs))):
            raise ControllerError(f"NMPC x0 must be {nx} finite values, got {x0}")
        # a full (N + 1, .) float array, the usual case, is taken as it is (_broadcast's first
        # test, without the call)
        if p_stages is None:
            ps = self._no_p
        elif (type(p_stages) is np.ndarray and p_stages.dtype is _F64
              and p_stages.shape == self._p_shape):
            ps = p_stages
        else:
            ps = self._broadcast("p_stages", p_stages, np_)
        if ref is None:
            rf = self.ref
        elif type(ref) is np.ndarray and ref.dtype is _F64 and ref.shape == self._ref_shape:
            rf = ref
        else:
            rf = self._broadcast("ref", ref, ny)
        P_p, P_r, P_u = self._P_blocks  # tr.pack_parameters
        P_p[...] = ps
        P_r[...] = rf
        u_prev = self._u_prev
        P_u[...] = u_prev
        if tr.augment:  # tr.state0 into a buffer (the structured solver's own input)
            x0a = self._x0a
            x0a_x, x0a_u = self._x0a_parts
            x0a_x[...] = x0
            x0a_u[...] = u_prev
        else:
            x0a = x0
        cold = self._wl is None
        if cold:
            w0 = self._initial_guess(x0a)
            wl0 = np.concatenate((w0, self._lam_x, self._lam_g))
        else:
            w0, wl0 = self._w, self._wl
        fault = self._faults.pop(0) if self._faults else None
        backend = self._cold if (cold and self._cold is not None) else self.backend
        if self.structured:
            backend.inject = fault if fault == "qp_failure" else None
            if backend is self.backend:
                backend.max_wall_ms = self.max_wall_ms
        try:
            if self.structured:  # packed in and out: wl is a view of the solver's buffer
                wl, _, _, status, ok, iters = backend.solve(wl0, None, None, self._P, x0a)
            else:
                w, lam_x, lam_g, status, ok, iters = backend.solve(w0, self._lam_x, self._lam_g,
                                                                   self._P, x0a)
                wl = None  # packed below if accepted
                if fault == "qp_failure":
                    ok, status = False, "qp_failed"
        except RuntimeError as err:  # CasADi raises for errors inside a solver: still go on
            wl, ok, iters = wl0, False, 0
            status = f"exception: {str(err).strip().splitlines()[-1][:120]}"
        if ok and (fault == "timeout" or
                   (not cold and (time.perf_counter() - t0) * 1e3 > self.max_wall_ms)):
            ok, status = False, "timeout"
        if ok:
            # the plan's rows are clipped to the bounds when used (this one now, the others only
            # for a fallback)
            if wl is None:
                wl = np.concatenate((w, lam_x, lam_g))
            # the solver's buffer behind wl is overwritten by the next solve, while the warm
            # start (and the plan, for a fallback) must outlive it
            if self._wl_in is not None:  # the warm start into the solver's input, the plan new
                wl.take(self._shift_wl, out=self._wl_in, mode="clip")  # indices in range
                self._plan = wl[self._plan_index]
                if self._wl is not self._wl_in:
                    self._wl = self._wl_in
                    self._set_warm_views()
            else:  # new arrays
                gathered = wl[self._gather]
                nwl = self._nwl
                self._wl, self._plan = gathered[:nwl], gathered[nwl:]
                self._set_warm_views()
            self._age = 0
            u = self._plan_input(0)
        else:
            self._age += 1
            if self._plan is not None and self._age < N:
                u = self._plan_input(self._age)
                source = "plan"
            else:
                u = self._brake(x0)
                source = "law"
            self.fallback_counts[source] += 1
            reason = status.split(":")[0]
            self.fallback_reasons[reason] = self.fallback_reasons.get(reason, 0) + 1
            self.injected_faults += fault is not None
            log.warning("NMPC fallback at solve %d: %s%s; applied the %s", self.stats.solves,
                        status, " (injected)" if fault else "",
                        f"previous plan shifted by {self._age}" if source == "plan"
                        else "backup law")
            # keep warm-starting from the last good plan, moved along with time
            # (wl0 is ours or the solver's input, which it left as it was; never the answer
            # buffer: a late answer has overwritten that)
            if self._wl_in is not None:
                self._wl_in[:] = wl0[self._shift_wl]
                if self._wl is not self._wl_in:
                    self._wl = self._wl_in
                    self._set_warm_views()
            else:
                self._wl = wl0[self._shift_wl]
                self._set_warm_views()
        self._u_prev = u
        self.stats.add(status, ok, iters, (time.perf_counter() - t0) * 1e3, not ok)
        return u

    def _set_warm_views(self) -> None:
        """Point ``_w``, ``_lam_x``, ``_lam_g`` into the packed warm start ``_wl``."""
        wl, nw = self._wl, self.tr.nw
        self._w, self._lam_x, self._lam_g = wl[:nw], wl[nw:2 * nw], wl[2 * nw:]

    # -- inspection ----------------------------------------------------------------------------
    @property
    def last(self) -> SolveStats | None:
        """The record of the latest solve (``None`` before the first since :meth:`reset`)."""
        return self.stats.last

    @property
    def plan(self) -> np.ndarray | None:
        """Inputs ``(N, nu)`` of the last accepted solution (``None`` before the first)."""
        if self._plan is None:
            return None
        return np.minimum(np.maximum(self._plan.reshape(-1, self._dims[1]), self._u_lb),
                          self._u_ub)

    @property
    def qp_path(self) -> str:
        """The SQP variants' QP path as a phrase: ``"full condensing, daqp"``, ``"sparse,
        hpipm"`` (structured) or ``"general sparse, qrqp"``; ``""`` for the nlpsol solvers;
        ``"full condensing in C, daqp"`` for a small problem's unblocked QP condensed in C."""
        b = self.backend
        if isinstance(b, StructuredSQP):
            blocked = "" if b._cspec is None else " in C" if self._unblocked_c else (
                f" with move blocking {','.join(map(str, b.blocks))}"
                + ("" if b.slack_blocks == b.blocks or not self.problem.ns else
                   f" (slacks {','.join(map(str, b.slack_blocks))})"))
            return (f"{'full condensing' if b.condensing == 'full' else 'sparse'}{blocked}, "
                    f"{b.qpsol}")
        if isinstance(b, GaussNewtonSQP):
            return f"general sparse, {b.qpsol}"
        return ""

    @property
    def plan_age(self) -> int:
        """Steps since the last accepted solution."""
        return self._age

    def __repr__(self) -> str:
        return f"NMPC({self.problem!r}, solver={self.solver_name!r}, backend={self.backend!r})"
