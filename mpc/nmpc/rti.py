"""Bounded-time Gauss-Newton SQP step on the stage structure of the OCP (the NMPC's fast path).

The QP of one Gauss-Newton iteration at the linearisation point ``w̄`` is, stage by stage
(``Δx̃_k`` the state block, ``v_k = (Δu_k, Δs_k)`` inputs and slacks; the previous input is in the
state when the problem has an input-rate weight,
see :class:`mpc.nmpc.transcription.Transcription`)::

    min  Σ_k ½|C_k Δx̃_k + D_k v_k + r̄_k|²·2 + c_k·v_k + ½|C_N Δx̃_N + r̄_N|²·2
    s.t. Δx̃_{k+1} = A_k Δx̃_k + B_k v_k + b_k,   Δx̃_0 = x̃(t) − x̄_0
         bounds on v_k, state bounds and linearised path / soft rows on every stage

with ``(A_k, B_k)`` the interval map's Jacobians (the compiled RK4 linearisation, or an external
``linearize`` callback) and ``C_k, D_k`` the residual Jacobians of the least-squares cost.

Two ways to solve it, chosen by the problem size (``condensing="auto"``):

* ``"full"`` -- full condensing: the states are eliminated by the forward recursion, leaving a
  dense QP in the ``N (nu + ns)`` inputs and slacks, solved by a dense active-set solver warm
  started from the previous active set: ``daqp`` by default (its own workspace, see
  :class:`_DaqpRuntime`; the working set is that of the shifted multipliers), or ``qpoases``
  (hot start from its own last working set).
  The condensed Hessian is built in O(N² nx²) by the backward recursion
  ``Λ_{k,j} = Q_k G_{k,j} + A_k^T Λ_{k+1,j}`` (``G_{k,j} = ∂Δx̃_k/∂v_j``), never as the O(N³)
  product ``Gᵀ Q G``. Pays when ``nx·N`` is small (the 2-D benchmark: 40 inputs).
* ``"full"`` with move blocking (``blocks``, :func:`default_blocks`; the slacks over
  ``slack_blocks``, :func:`default_slack_blocks`) -- the inputs held over blocks of intervals
  that lengthen along the horizon, so the dense QP has ``nb nu + nbs ns`` variables whatever
  ``N`` (a 3-D crane: 26), every interval's ``A_k, B_k`` still in the prediction and the state
  bounds on every stage as general rows; condensed by hand-written C
  (:mod:`mpc.nmpc.condensing`) on per-stage blocks from compiled CasADi functions, solved by
  DAQP as above.
* ``"sparse"`` -- the banded OCP QP as it stands, solved by HPIPM's Riccati interior point
  (``casadi.conic('hpipm')`` with the stage dimensions). Pays for many states (the chain twin).

QP assembly and the expansion of the solution back to the full trajectory are SX, compiled to C
through the project's compile cache (:func:`crane_pin.symbolic.compile_function`) when that pays.
On the SX-condensed path an iteration is three calls through preallocated buffers
(``Function.buffer``, no argument conversion): linearisation and QP assembly (one compiled
function), the QP solver, and the expansion with the KKT check (one compiled function). On the
C-condensed path (move blocking, or one block per interval for a small problem) the expansion is
hand-written C too (:class:`mpc.nmpc.condensing.ExpandedStep`), and with every function compiled
the whole iteration is one C call (:class:`mpc.nmpc.condensing.FusedIteration`). With an
external ``linearize`` callback no symbolic Jacobian of the dynamics is built and the QP
assembly is not compiled by default, but for the move-blocked path's stage QP blocks (compiled
by their size, at most :data:`STAGE_QP_COMPILE_MAX_INSTRUCTIONS` per stage: gcc's time stays
bounded).

Bounded time: the QP solver has an iteration cap (qpOASES also a CPU-time cap; DAQP through its
C API, the default, has none: its iteration cap bounds the time; the Python daqp fallback also
gets the budget as its time limit).
A capped QP whose answer is primal feasible (within :data:`FEAS_TOL`) is accepted as the best
feasible step (status ``qp_capped``; HPIPM, DAQP, qrqp; DAQP's dual iterates are rarely primal
feasible before the end); only an infeasible or non-finite answer fails (``qp_failed``), which
the NMPC turns into its fallback. qpOASES returns no answer at its cap (the CasADi call fails):
that step is ``qp_failed`` on the first SQP iteration, and on later ones the last accepted
iterate is returned (``capped``). The SQP loop starts no iteration predicted to end past the time
budget and then returns the iterate it has (``capped``).
"""

from __future__ import annotations

import contextlib
import copy
import logging
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence

import casadi as ca
import numpy as np

from crane_pin.exceptions import ControllerError, SymbolicError
from crane_pin.simulation.compiled import DRIVER_FLAGS
from crane_pin.symbolic.codegen import compile_function, library_of
from crane_pin.symbolic.lanes import compile_lane_map, lanes_pay, vector_math_available
from mpc.nmpc.condensing import (
    DAQP_ENV,
    SCREEN_REACH,
    CompiledCall,
    CondensedQP,
    DaqpWorkspace,
    ExpandedStep,
    FusedIteration,
    KKTCheck,
    checked_screen_reach,
    daqp_library,
    daqp_settings,
    stage_layout,
)
from mpc.nmpc.integrators import rk4_linearisation
from mpc.nmpc.solvers import QP_MAX_ITER
from mpc.nmpc.transcription import Transcription

log = logging.getLogger("mpc.nmpc.rti")

#: Full condensing pays while the dense QP stays small: at most this many condensed variables
#: N·(nu + ns) and states nx (the dense Hessian costs O(N² nx²) to build, O((N nu)³) to factor,
#: and its C code grows as fast: the 2-D benchmark's 40 inputs and 4 states give ~55k
#: instructions, a crane's 100 inputs and slacks with 8 states took gcc over ten minutes).
CONDENSE_MAX_VARIABLES = 60
CONDENSE_MAX_STATES = 6
#: With move blocking (:func:`default_blocks`) full condensing is done in C
#: (:mod:`mpc.nmpc.condensing`, O(N nx² nV)) and pays up to this many states.
BLOCKED_MAX_STATES = 12
#: Accept a capped QP answer whose constraint violation is below this (absolute, QP units).
FEAS_TOL = 1e-6
#: Relative KKT residual above which an "optimal" QP answer is still rejected.
KKT_TOL = 1e-5
#: Compile the QP assembly when its SX is at least this large [instructions] ...
COMPILE_MIN_INSTRUCTIONS = 500
#: ... and at most this large (gcc time and memory grow quickly beyond it).
COMPILE_MAX_INSTRUCTIONS = 150_000
#: ... and the stage linearisation mapped over the horizon (its loop holds one stage) at most
#: this large (as :data:`mpc.nmpc.solvers.COMPILE_MAX_INSTRUCTIONS`).
STAGE_COMPILE_MAX_INSTRUCTIONS = 300_000
#: The move-blocked path's stage QP blocks (one stage in the map's loop) are compiled up to this
#: size [SX instructions per stage], also with an external linearisation: gcc -O2 takes ~0.7 ms
#: per instruction (the 8-link chain twin's 24.5k: ~18 s once, cached, at load 2), and the
#: compiled map is ~5x faster than CasADi's virtual machine (chain twin: the data call 6.0 ->
#: 1.2 ms CPU per horizon).
STAGE_QP_COMPILE_MAX_INSTRUCTIONS = 50_000
#: gcc flags of the compiled linearisation, QP assembly and expansion: the simulation engine's
#: (-O2, with AVX2 and FMA where this CPU has them; the flags are in the cache key). Fused
#: multiply-adds change the last bits (~1e-16 relative) and make the shipyard gantry's stage
#: linearisation ~1.25x faster.
FLAGS = DRIVER_FLAGS
#: Compile stage maps four stages per pass (:func:`_compiled_map`) where the CPU has the 256-bit
#: vector registers (AVX2; without them GCC splits the vectors and nothing is gained), with
#: glibc's vector sin, cos, tanh where it links. The shipyard gantry's stage linearisation (40
#: stages of 8282 SX instructions): 0.41M -> 0.12M instructions per call beside the math
#: library; 241 -> 134 us CPU per call with the scalar sin, cos, tanh lane by lane, 81 us with
#: the vector ones (random states, load 5.6); results within 2.8e-16 of CasADi's virtual
#: machine (its compiled map: 1.1e-16), 1.6e-14 on the 4-rope block (random states, its
#: compiled map 8e-15): fused multiply-adds taken elsewhere, a few ulp in the vector functions.
LANE_MAP = "-mavx2" in FLAGS
CONDENSINGS = ("auto", "full", "sparse")
#: :func:`default_blocks`: single intervals at the head of the horizon, and the longest block.
BLOCK_HEAD = 4
BLOCK_LONGEST = 8
#: DAQP's infinity: bounds beyond it are absent.
DAQP_INF = 1e30
#: DAQP exit flags: optimal (also with soft constraints), and the iteration and time caps, whose
#: answer is kept when it is primal feasible (see :data:`FEAS_TOL`). casadi's DAQP (the C path)
#: has EXIT_OPTIMAL 1, EXIT_SOFT_OPTIMAL 2 and EXIT_ITERLIMIT -4 (checked against its
#: ``constants.h`` when :func:`mpc.nmpc.condensing.daqp_library` loads); -7 is the Python daqp
#: package's time limit.
DAQP_OPTIMAL = (1, 2)
DAQP_CAPPED = (-4, -7)


def default_blocks(N: int, head: int = BLOCK_HEAD, longest: int = BLOCK_LONGEST
                   ) -> tuple[int, ...]:
    """Move blocking for ``N`` intervals: ``head`` single intervals, then blocks that double
    in length every two blocks up to ``longest`` intervals, the last one cut to fill ``N``
    (40 -> 1,1,1,1,2,2,4,4,8,8,8: 11 blocks).

    Why this shape: the RTI applies ``u_0`` and re-plans at every step, so only the first
    inputs need the control period's resolution (the first four, 0.4 s at 10 Hz, carry the
    sway damping of the next step); the tail only has to shape where the hook goes and keep the
    terminal stage reachable, for which a held input over 8 intervals (0.8 s, an eighth of the
    shipyard gantry's 7-s sway period, a sixth of INTECO's 1.5 s at 30 ms) is fine enough.
    The state is still predicted at every interval, so the bounds hold at every stage.
    """
    blocks, length = [1] * min(head, N), 1
    while sum(blocks) < N:
        if (len(blocks) - head) % 2 == 0:
            length = min(2 * length, longest)
        blocks.append(min(length, N - sum(blocks)))
    return tuple(blocks)


def default_slack_blocks(N: int, head: int = BLOCK_HEAD) -> tuple[int, ...]:
    """Slack blocking for ``N`` intervals: one slack per soft constraint for the first
    ``head`` intervals, one for the rest (``(N,)`` when ``N <= head``).

    Why: the l1 penalty is exact, so a soft bound that can be met is met whatever the slacks'
    blocking; a shared slack only sets how a violation that cannot be avoided is spread over
    its intervals (up to the largest one, which it pays for on every interval). Two per soft
    expression instead of one per input block halve a 3-D crane's dense QP (44 -> 26
    variables), and DAQP's factorisation goes with its square.
    """
    return (head, N - head) if N > head else (N,)


def check_blocks(blocks: Sequence[int] | None, N: int) -> tuple[int, ...]:
    """``blocks`` as a tuple of positive ints summing to ``N`` (``None``: ``N`` ones), or a
    :class:`ControllerError`."""
    if blocks is None:
        return (1,) * N
    try:
        out = tuple(int(b) for b in blocks)
        ok = all(b == v and b >= 1 for b, v in zip(out, blocks, strict=True))
    except (TypeError, ValueError, OverflowError):  # OverflowError: int(inf)
        ok = False
    if not ok or sum(out) != N:
        raise ControllerError(f"move blocking must be positive integers summing to N = {N} "
                              f"(intervals per held input), got {blocks!r}")
    return out


def _kkt_check(H, g, A, lba, uba, lbx, ubx, x, lam_x, lam_a):
    """``(kkt, prim)`` of a QP answer ``x, lam_x, lam_a`` (SX or MX): the relative stationarity
    residual and the largest bound or constraint violation."""
    stat = ca.mtimes(H, x) + g + lam_x
    prim = ca.norm_inf(ca.fmax(0, ca.fmax(lbx - x, x - ubx)))
    if A.size1():
        Ax = ca.mtimes(A, x)
        stat += ca.mtimes(A.T, lam_a)
        prim = ca.fmax(prim, ca.norm_inf(ca.fmax(0, ca.fmax(lba - Ax, Ax - uba))))
    return ca.norm_inf(stat) / (1 + ca.norm_inf(g)), prim


def _gram(C: ca.SX) -> ca.SX:
    """``2 CᵀC`` with its strict upper triangle taken from the lower one: the same numbers (each
    entry's products are the same, in the same order), but no second product for the mirrored
    entries (8-link chain twin: 12.8k -> 9.7k SX instructions per stage)."""
    low = ca.tril(2 * ca.mtimes(C.T, C))
    return low + ca.tril(low, False).T


def _maybe_compiled(fn: ca.Function, compile_: bool | None, size: int | None = None
                    ) -> ca.Function:
    """``fn`` compiled (cached) when ``compile_``, or when ``None`` and its size [SX
    instructions; ``size`` for an MX function] lies in the compile window."""
    size = fn.n_instructions() if size is None else size
    if compile_ is False or (compile_ is None and not
                             COMPILE_MIN_INSTRUCTIONS <= size <= COMPILE_MAX_INSTRUCTIONS):
        return fn
    return _compiled(fn)


def _compiled(fn: ca.Function) -> ca.Function:
    """``fn`` compiled (cached), or itself with a warning without a C compiler (then CasADi's
    virtual machine runs it, slower but correct)."""
    try:
        return compile_function(fn, flags=FLAGS)
    except SymbolicError as exc:
        warnings.warn(f"evaluating '{fn.name()}' uncompiled: {exc}", stacklevel=4)
        return fn


def _compiled_map(fn: ca.Function, compile_: bool | None, size: int, N: int,
                  largest: int = COMPILE_MAX_INSTRUCTIONS, stage: ca.Function | None = None
                  ) -> ca.Function:
    """``fn``, a map over the ``N`` stages of a function of ``size`` SX instructions, compiled
    (cached) when ``compile_``, or when ``None`` and its code (``size``: the loop holds the
    stage once) is at most ``largest`` while its work (``N·size``) makes a C call pay: one
    call instead of N evaluations of the stage, each through CasADi's virtual machine or an
    external function's interface (for the 2-D benchmark's 40 stages 0.18 -> 0.0x ms).

    With ``stage`` (the SX function ``fn`` maps) and :data:`LANE_MAP`, the compiled map
    evaluates four stages at once in the lanes of the vector registers
    (:func:`crane_pin.symbolic.lanes.compile_lane_map`) where that pays
    (:func:`~crane_pin.symbolic.lanes.lanes_pay`: much work per number in and out); a stage
    with an operation that has no lane form is compiled as CasADi writes it."""
    if compile_ is False or (compile_ is None and not
                             COMPILE_MIN_INSTRUCTIONS <= N * size and size <= largest):
        return fn
    if stage is not None and LANE_MAP and stage.is_a("SXFunction") and lanes_pay(stage):
        try:
            return compile_lane_map(stage, N, FLAGS,
                                    vector_math=vector_math_available(FLAGS))
        except (SymbolicError, RuntimeError) as exc:  # RuntimeError: casadi.external's load
            log.info("%s compiled one stage at a time: %s", fn.name(), exc)
    return _compiled(fn)


def _chained_linearisation(tr: Transcription) -> tuple[ca.Function, int]:
    """The stage linearisation ``[F; vec(∂F/∂(x, u))]`` of an interval of ``M > 1`` RK4
    substeps as the chain rule over the substeps (MX: one substep's SX map and Jacobian,
    called ``M`` times, and the products of the ``nx x (nx + nu)`` Jacobians) instead of the
    SX Jacobian of the whole interval: the same values (to ~1e-15), a ``M`` times smaller
    compiled function that stays in the instruction cache; INTECO's 5 substeps: 5.3 -> 2.9 ms
    CPU per horizon, 109k -> 17k SX instructions to compile; the substep by
    :func:`~mpc.nmpc.integrators.rk4_linearisation`, 16.3k -> 9.5k instructions, 1.95 -> 1.36 ms
    CPU per horizon. Returns the function and the SX instructions of one interval's work (for the
    compile rule)."""
    ocp = tr.ocp
    nx, nu, np_, M = ocp.nx, ocp.nu, ocp.np, ocp.substeps
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", np_)
    x1, J1 = rk4_linearisation(ocp.dynamics, ocp.dt / M, 1)(x, u, p)
    J1 = ca.densify(J1)
    sub = ca.Function("rk4_substep_linearisation", [x, u, p], [x1, J1[:, :nx], J1[:, nx:]],
                      {"cse": True})
    xm, um, pm = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("p", np_)
    xk, Jx, Ju = xm, ca.MX.eye(nx), ca.MX.zeros(nx, nu)
    for _ in range(M):
        xk, A, B = sub(xk, um, pm)
        Jx, Ju = ca.mtimes(A, Jx), ca.mtimes(A, Ju) + B
    fn = ca.Function("stage_linearisation_chained", [xm, um, pm],
                     [ca.vertcat(xk, ca.vec(ca.horzcat(Jx, Ju)))])
    return fn, sub.n_instructions() * M


def _daqp():
    """The ``daqp`` module, or a :class:`ControllerError` that says how to get it."""
    try:
        import daqp
    except ImportError as exc:
        raise ControllerError("qpsol 'daqp' (the default QP solver of full condensing) needs "
                              "the daqp package: pip install daqp, or choose qpsol='qpoases'"
                              ) from exc
    return daqp


@contextlib.contextmanager
def _quiet_stdout(active: bool) -> Iterator[None]:
    """Silence file descriptor 1 while ``active``: qpOASES prints its licence banner from C each
    time a solver instance is set up, which would interleave with a closed loop's console."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class StructuredSQP:
    """Gauss-Newton SQP on the stage structure; ``max_iter=1`` is the real-time iteration.

    Parameters
    ----------
    tr
        The transcription; must be augmented when the problem has an input-rate weight.
    condensing
        ``"full"``, ``"sparse"`` or ``"auto"`` (full while ``N (nu + ns)`` <=
        :data:`CONDENSE_MAX_VARIABLES` and ``nx`` <= :data:`CONDENSE_MAX_STATES`).
    qpsol
        QP solver; default ``daqp`` (full) or ``hpipm`` (sparse); ``qpoases`` (full).
    max_iter, tol
        SQP iterations per solve and step tolerance ``max|Δw|`` of the converged variant.
    qp_max_iter
        QP iteration cap (default :data:`mpc.nmpc.solvers.QP_MAX_ITER`).
    max_wall_ms
        Time budget [ms] of one solve: no SQP iteration is started that is predicted (from the
        previous one) to end past it; qpOASES (the Python daqp fallback) also gets it as its
        CPU-time (time) cap.
    linearize
        Optional external stage linearisation ``linearize(x_k, u_k, p_k) -> (x_next, A_k, B_k)``
        (see :class:`mpc.nmpc.controller.NMPC`); ``None`` uses the compiled CasADi RK4 Jacobian.
        If it also has ``horizon(X, U, P) -> (X⁺, A, B)`` (stages as rows, stacked results,
        e.g. :meth:`crane_pin.dynamics.derivatives.RK4Linearisation.horizon`), every stage is
        linearised in that one call.
    qp_options
        Extra options of the QP solver plugin.
    compile
        Compile the QP assembly with gcc (cached); ``None``: when its size makes it pay.
    blocks
        Move blocking of full condensing: the number of intervals each QP input (and slack)
        is held over, summing to ``N`` (e.g. :func:`default_blocks`); ``None``: one per
        interval. Implies ``condensing="full"``.
    slack_blocks
        With ``blocks``: the slacks' own blocking (e.g. :func:`default_slack_blocks`);
        ``None``: that of the inputs.
    expansion
        With ``blocks``: the expansion of the QP's answer and its KKT check by ``"c"``
        (:class:`mpc.nmpc.condensing.ExpandedStep`, the default: CPU per call 1.35 ms (CasADi,
        uncompiled: too large for gcc) -> 0.12-0.15 ms on the 8-link chain twin, 91 -> 39 us
        (CasADi compiled) on the shipyard gantry, load 2) or by the CasADi ``post`` function
        (``"casadi"``, the reference); without blocking always CasADi's.
    """

    def __init__(self, tr: Transcription, condensing: str = "auto", qpsol: str | None = None,
                 max_iter: int = 1, tol: float = 1e-6, qp_max_iter: int | None = None,
                 max_wall_ms: float = np.inf,
                 linearize: Callable | None = None, qp_options: dict | None = None,
                 compile: bool | None = None, blocks: Sequence[int] | None = None,
                 slack_blocks: Sequence[int] | None = None, expansion: str | None = None
                 ) -> None:
        ocp = tr.ocp
        if ocp.R_du.any() and not tr.augment:
            raise ControllerError("StructuredSQP needs an augmented transcription when the "
                                  "problem has an input-rate weight R_du")
        if condensing not in CONDENSINGS:
            raise ControllerError(f"condensing must be one of {CONDENSINGS}, got {condensing!r}")
        nv = ocp.nu + ocp.ns
        self.blocks = check_blocks(blocks, ocp.N)
        self.slack_blocks = self.blocks if slack_blocks is None else check_blocks(slack_blocks,
                                                                                  ocp.N)
        if slack_blocks is not None and blocks is None:
            raise ControllerError("slack blocking needs move blocking (blocks)")
        if blocks is not None:
            if condensing == "sparse":
                raise ControllerError("move blocking needs condensing='full' (or 'auto'), got "
                                      "'sparse'")
            condensing = "full"
        if condensing == "auto":
            small = ocp.N * nv <= CONDENSE_MAX_VARIABLES and ocp.nx <= CONDENSE_MAX_STATES
            condensing = "full" if small else "sparse"
        self.block_of = np.repeat(np.arange(len(self.blocks)), self.blocks).tolist()
        self.tr, self.condensing = tr, condensing
        self.qpsol = qpsol or ("daqp" if condensing == "full" else "hpipm")
        if self.qpsol == "daqp":
            if condensing != "full":
                raise ControllerError("qpsol 'daqp' is a dense QP solver: it needs "
                                      f"condensing='full', got {condensing!r}")
            _daqp()  # a clear error now when the package is missing, not at the first step
        self.max_iter, self.tol = int(max_iter), float(tol)
        self.max_wall_ms = float(max_wall_ms)
        self.qp_max_iter = int(qp_max_iter if qp_max_iter is not None
                               else QP_MAX_ITER.get(self.qpsol, 200))
        self.linearize = linearize
        self.backup_calls = 0  # no backup QP solver on this path; kept for NMPC statistics
        self.inject: str | None = None
        self.last_iter_ms = 0.0
        self._qp_options = qp_options
        nx, nu = ocp.nx, ocp.nu
        if linearize is None and blocks is not None and ocp.substeps > 1:
            stage, self._stage_size = _chained_linearisation(tr)
            self._jsp = ca.Sparsity.dense(nx, nx + nu)
        elif linearize is None:
            stage = tr.stage_linearisation()
            self._jsp = tr._jac_sparsity
            self._stage_size = stage.n_instructions()
        else:
            # the callback gives A_k, B_k: no symbolic Jacobian of the dynamics is built (for
            # the 8-link chain twin it has 4·10^6 SX instructions per stage)
            stage = None
            self._jsp = ca.Sparsity.dense(nx, nx + nu)
        self.nL = nx + self._jsp.nnz()
        compile_ = False if linearize is not None and compile is None else compile
        if expansion not in (None, "c", "casadi"):
            raise ControllerError(f"expansion must be 'c' or 'casadi', got {expansion!r}")
        if expansion == "c" and blocks is None:
            raise ControllerError("expansion 'c' needs move blocking (blocks): the C expansion "
                                  "reads the blocked condensing's stage columns")
        self.expansion = "casadi" if blocks is None else expansion or "c"
        self._cspec: dict | None = None
        self._c_kkt = False
        if blocks is not None:
            if self.qpsol != "daqp":
                raise ControllerError(f"move blocking is implemented for qpsol 'daqp', got "
                                      f"{self.qpsol!r}")
            self.qp_fn = None
            # the stage QP blocks under the size rule also with an external linearisation:
            # one stage in the map's loop, so gcc's time is bounded by their size
            self._data, self._post = self._blocked(stage, compile_, compile)
        else:
            # DAQP's C path checks the answer's KKT conditions in C (mpc.nmpc.condensing.KKTCheck)
            # and the post only expands; the Python daqp package (asked for, by a time limit in
            # qp_options, or where the library cannot be built) and the other solvers get the
            # check in the post
            self._c_kkt = (self.qpsol == "daqp" and "time_limit" not in (qp_options or {})
                           and _daqp_c_library() is not None)
            if condensing == "full":
                qp_fn, expand_fn, self._dual_map = self._condensed()
            else:
                qp_fn, expand_fn, self._dual_map = self._sparse()
            self.qp_fn = qp_fn
            self._sp = (qp_fn.sparsity_out(0), qp_fn.sparsity_out(2))
            self._data, self._post = self._pipeline(qp_fn, expand_fn, stage, compile_)
        self._rt = _DaqpRuntime(self) if self.qpsol == "daqp" else _Runtime(self)
        # where w, lam_x, lam_g, P and x̃0 start in the iteration's input z
        self._z_offsets = (tr.nw, 2 * tr.nw, 2 * tr.nw + tr.ng, 2 * tr.nw + tr.ng + tr.nP)

    def reset(self) -> None:
        """Forget the QP solver's memory (its hot-start working set): a new solver instance, so
        that a reset controller repeats the run of a fresh one."""
        self._rt.new_qp()
        self.backup_calls = 0

    # -- one SQP iteration: QP data, QP solve, KKT check and expansion -----------------------------
    def _pipeline(self, qp_fn: ca.Function, expand_fn: ca.Function, stage: ca.Function | None,
                  compile_: bool | None) -> tuple[ca.Function, ca.Function]:
        """The two compiled halves of an iteration around the QP solver call.

        ``data(z[, L]) -> [h, g, a, lba, uba, lbx, ubx, lam_x0, lam_a0(, L)]`` with ``z = [w;
        lam_x; lam_g; P; x̃0]``: linearisation (unless ``L`` comes from the external callback)
        and QP assembly, one C call when the stage is small enough to inline.
        ``post(z, L, h, g, a, lba, uba, lbx, ubx, x, lam_x, lam_a) -> [w+; lam_x+; lam_g+; kkt;
        max|Δw|; prim]``: the expansion to the full trajectory and multipliers, ``kkt`` the
        relative KKT residual of the QP answer and ``prim`` its largest constraint violation
        (solver statistics do not leave a Function); on DAQP's C path (``_c_kkt``) ``post``
        gives ``[w+; lam_x+; lam_g+]`` and ``max|Δw|`` only, and the runtime checks the answer in
        C (:class:`mpc.nmpc.condensing.KKTCheck`). Both are called through preallocated
        buffers, so the Python side of a step is a few array copies (:class:`_Runtime`).
        """
        tr = self.tr
        nw, ng, nP, nxa, N = tr.nw, tr.ng, tr.nP, tr.nxa, tr.ocp.N
        z = ca.SX.sym("z", 2 * nw + ng + nP + nxa)
        w, lx, lg = z[:nw], z[nw:2 * nw], z[2 * nw:2 * nw + ng]
        P, x0 = z[2 * nw + ng:2 * nw + ng + nP], z[2 * nw + ng + nP:]
        sp_h, sp_a = qp_fn.sparsity_out(0), qp_fn.sparsity_out(2)
        nA = sp_a.size1()
        daqp_ = self.qpsol == "daqp"
        if self.condensing == "full":
            iv, gpos, gidx, xpos, xidx, iv_all, lam_src = self._dual_map
            lam_v0 = lx[iv.tolist()]
            lam_a0 = ca.SX.zeros(nA)
            if gpos:
                lam_a0[gpos] = lg[gidx]
            if xpos:
                lam_a0[xpos] = lx[xidx]
        else:
            lam_v0, lam_a0 = lx, lg
        Ls = ca.SX.sym("L", self.nL, N)

        def outputs(L):
            qp = qp_fn(w, P, x0, L)
            if not daqp_:
                return [*qp, lam_v0, lam_a0]
            # DAQP's layout: A row-major (the column-major A^T), bounds [simple; general] with
            # DAQP's infinity, and the working set of the warm start as its constraint sense
            # (1 = active at the upper bound, 3 = at the lower one) from the shifted multipliers
            lam = ca.vertcat(lam_v0, lam_a0)
            sense = (lam != 0) * (1 + 2 * (lam < 0))
            return [qp[0], qp[1], qp[2].T, ca.fmin(ca.vertcat(qp[6], qp[4]), DAQP_INF),
                    ca.fmax(ca.vertcat(qp[5], qp[3]), -DAQP_INF), sense]

        inline = stage is not None and (stage.n_instructions() * N + qp_fn.n_instructions()
                                        <= COMPILE_MAX_INSTRUCTIONS)
        if inline:
            # linearisation and QP assembly as one SX function: one compiled C call
            L = stage.map(N)(*tr.stage_arguments(w, P))
            data = _maybe_compiled(ca.Function(
                f"{qp_fn.name()}_lin", [z], [*outputs(L), L], {"cse": True}), compile_)
        else:
            data = _maybe_compiled(ca.Function(
                f"{qp_fn.name()}_data", [z, Ls], outputs(Ls), {"cse": True}), compile_)
            if stage is not None:
                if compile_ is not False and stage.n_instructions() >= COMPILE_MIN_INSTRUCTIONS:
                    stage = _maybe_compiled(stage, compile_)
                zm = ca.MX.sym("z", z.numel())
                Lm = stage.map(N)(*tr.stage_arguments(zm[:nw], zm[2 * nw + ng:2 * nw + ng + nP]))
                data = ca.Function(f"{qp_fn.name()}_lin", [zm], [*data(zm, Lm), Lm])
        return data, self._post_function(sp_h, sp_a, expand_fn, compile_)

    def _post_function(self, sp_h: ca.Sparsity, sp_a: ca.Sparsity, expand_fn: ca.Function,
                       compile_: bool | None) -> ca.Function:
        """``post`` of :meth:`_pipeline`: expansion, multipliers and (unless ``_c_kkt``) the KKT
        check."""
        tr = self.tr
        nw, ng, nP, nxa, N = tr.nw, tr.ng, tr.nP, tr.nxa, tr.ocp.N
        z = ca.SX.sym("z", 2 * nw + ng + nP + nxa)
        w = z[:nw]
        x0 = z[2 * nw + ng + nP:]
        Ls = ca.SX.sym("L", self.nL, N)
        nA = sp_a.size1()
        daqp_ = self.qpsol == "daqp"
        if self.condensing == "full":
            iv, gpos, gidx, xpos, xidx, iv_all, lam_src = self._dual_map
        Hs, As = ca.SX.sym("h", sp_h), ca.SX.sym("a", sp_a)
        nV = sp_h.size1()
        gs, lbxs, ubxs, dv, lv = (ca.SX.sym(n, nV) for n in ("g", "lbx", "ubx", "x", "lam_x"))
        lbas, ubas, la = (ca.SX.sym(n, nA) for n in ("lba", "uba", "lam_a"))
        if daqp_:
            Ats = ca.SX.sym("at", sp_a.T)
            bus, bls, lams = (ca.SX.sym(n, nV + nA) for n in ("bu", "bl", "lam"))
            As, lv, la = Ats.T, lams[:nV], lams[nV:]
            ubxs, ubas, lbxs, lbas = bus[:nV], bus[nV:], bls[:nV], bls[nV:]
            post_in = [z, Ls, Hs, gs, Ats, bus, bls, dv, lams]
        else:
            post_in = [z, Ls, Hs, gs, As, lbas, ubas, lbxs, ubxs, dv, lv, la]
        wn = expand_fn(w, x0, Ls, dv)
        if self.condensing == "full":
            lxn = ca.SX.zeros(nw)
            lxn[iv_all.tolist()] = lv[lam_src.tolist()]
            if xpos:
                lxn[xidx] = la[xpos]
            lgn = ca.SX.zeros(ng)
            if gpos:
                lgn[gidx] = la[gpos]
        else:
            lxn, lgn = lv, la
        name = "rti_post_daqp" if daqp_ else "rti_post"
        # the KKT check on MX, whose products are loops over the nonzeros in the generated C (as
        # SX they were straight-line code of every entry: for the 2-D benchmark's dense H and A
        # most of this function's ~0.3 MB, read from memory again in every step; for a 3-D
        # crane's sparse QP minutes of gcc); the expansion stays SX
        expand = ca.Function(f"{name}_expand", post_in, [wn, lxn, lgn, ca.norm_inf(wn - w)],
                             {"cse": True})
        mx = [ca.MX.sym(f"i{i}", a.sparsity()) for i, a in enumerate(post_in)]
        wn_, lxn_, lgn_, dmax = expand(*mx)
        if self._c_kkt:  # [w+; lam_x+; lam_g+] and max|Δw|: the runtime places them
            post = ca.Function(name, mx, [ca.vertcat(wn_, lxn_, lgn_), dmax])
        else:
            if daqp_:
                H, g, At, bu, bl, x, lam = mx[2:]
                args = (H, g, At.T, bl[nV:], bu[nV:], bl[:nV], bu[:nV], x, lam[:nV], lam[nV:])
            else:
                args = tuple(mx[2:])
            kkt, prim = _kkt_check(*args)
            post = ca.Function(name, mx, [ca.vertcat(wn_, lxn_, lgn_, kkt, dmax, prim)])
        return _maybe_compiled(post, compile_,
                               expand.n_instructions()
                               + (0 if self._c_kkt else 4 * (sp_h.nnz() + sp_a.nnz())))

    # -- QP assembly -----------------------------------------------------------------------------
    def _stage_blocks(self, only: tuple[int, ...] | None = None):
        """Per-stage residual rows and constraint rows of the transcription, with their
        Jacobians w.r.t. the stage's state block and ``v_k`` at ``w`` (= the linearisation
        point w̄), plus the A_k, B̃_k, b_k of the linearised gaps from the symbol ``L``;
        ``only``: just these stages (the others ``None``)."""
        tr, ocp = self.tr, self.tr.ocp
        N, nxa = ocp.N, tr.nxa
        w = tr.w
        nr = (tr.res.numel() - ocp.ny) // N
        m = tr.ng // N
        L = ca.SX.sym("L", self.nL, N)
        stages = []
        for k in range(N + 1):
            xa = w[tr.ix(k)]
            if only is not None and k not in only:
                stages.append(None)
            elif k < N:
                v = ca.vertcat(w[tr.iu(k)], w[tr.is_(k)])
                r = tr.res[k * nr:(k + 1) * nr]
                c = tr.g[k * m + nxa:(k + 1) * m]
                A, B, b = self._gap_blocks(L, k)
                cl = np.concatenate([tr.c[tr.iu(k)], tr.c[tr.is_(k)]])
                stages.append(dict(
                    xa=xa, v=v, r=r, Cx=ca.jacobian(r, xa), Cv=ca.jacobian(r, v),
                    c=c, Dx=ca.jacobian(c, xa), Dv=ca.jacobian(c, v),
                    lbc=tr.lbg[k * m + nxa:(k + 1) * m], ubc=tr.ubg[k * m + nxa:(k + 1) * m],
                    A=A, B=B, b=b, cl=cl))
            else:
                r = tr.res[N * nr:]
                stages.append(dict(xa=xa, r=r, Cx=ca.jacobian(r, xa)))
        return stages, L

    def _gap_blocks(self, L: ca.SX, k: int) -> tuple[ca.SX, ca.SX, ca.SX]:
        """``A_k, B_k, b_k`` of the linearised gap of interval ``k`` (augmented state, ``v_k``
        with the slacks) from the stage linearisation ``L[:, k]`` and ``w``."""
        tr, ocp = self.tr, self.tr.ocp
        nx, nxa, nu = ocp.nx, tr.nxa, ocp.nu
        w = tr.w
        J = ca.SX(self._jsp, L[nx:, k])
        A = ca.SX.zeros(nxa, nxa)
        A[:nx, :nx] = J[:, :nx]
        B = ca.SX.zeros(nxa, nu + ocp.ns)
        B[:nx, :nu] = J[:, nx:]
        xnext = L[:nx, k]
        if tr.augment:
            B[nx:, :nu] = ca.SX.eye(nu)
            xnext = ca.vertcat(xnext, w[tr.iu(k)])
        return A, B, xnext - w[tr.ix(k + 1)]

    def _bounded_states(self) -> np.ndarray:
        """Indices into the state block of the finite state bounds (stages 1..N)."""
        ocp = self.tr.ocp
        return np.flatnonzero(np.isfinite(ocp.x_lb) | np.isfinite(ocp.x_ub))

    def _blocked(self, stage: ca.Function | None, compile_: bool | None,
                 compile_blocks: bool | None):
        """Full condensing with move blocking in C (:mod:`mpc.nmpc.condensing`): ``(None,
        post)`` with ``post`` as on the SX path (``None`` with the C expansion:
        :meth:`_expansion_pairs`); the runtime calls the compiled stage linearisation
        (:attr:`_lin_direct`, ``None`` with an external linearisation, which writes ``L``
        itself) and the stage QP blocks (:attr:`_blocks_direct`) through their own buffers on
        slices of ``z`` and ``L`` (each: the function and its arguments' slices), into the C
        condensing's layout (:attr:`_cspec`). ``compile_blocks`` decides the stage QP blocks'
        compilation, ``compile_`` the linearisation's.

        The stages ``k`` of block ``b`` share one QP variable, ``Δv_k = Δv_b``: a blocked
        correction of the linearisation point's inputs (the shifted plan, whose inputs need not
        be equal within a block). The state recursion keeps every interval's ``A_k, B_k``, so
        the prediction is that of the unblocked problem and the state bounds hold at every
        stage; a block's input and slack bounds are the tightest of its stages.
        """
        tr, ocp = self.tr, self.tr.ocp
        N, nxa, nu, ns, np_, ny = ocp.N, tr.nxa, ocp.nu, ocp.ns, ocp.np, ocp.ny
        nv, nz, nw, ng, nP = nu + ns, tr.nz, tr.nw, tr.ng, tr.nP
        nb = len(self.blocks)
        nV = nb * nu + len(self.slack_blocks) * ns
        fin = self._bounded_states()
        m = ng // N
        nc, nf = m - nxa, fin.size
        st, L = self._stage_blocks(only=(0, N))
        s0, sN = st[0], st[N]
        w, P = tr.w, tr.P

        def vec(M):  # column-major, structural zeros included: the C side's layout
            return ca.vec(ca.densify(M))

        iv0 = np.r_[tr.iu(0), tr.is_(0)]
        Q = _gram(s0["Cx"])
        S = 2 * ca.mtimes(s0["Cv"].T, s0["Cx"])
        if S[nu:, :].nnz():  # the transcription's slack residuals do not depend on the state
            raise ControllerError("condensing: a slack couples with the state in the cost")
        R = 2 * ca.mtimes(s0["Cv"].T, s0["Cv"])
        q = 2 * ca.mtimes(s0["Cx"].T, s0["r"])
        rv = 2 * ca.mtimes(s0["Cv"].T, s0["r"]) + ca.DM(s0["cl"])
        packed = ca.vertcat(vec(s0["A"]), vec(s0["B"]), vec(s0["b"]), vec(Q), vec(S), vec(R),
                            vec(q), vec(rv), vec(s0["Dx"]), vec(s0["Dv"]), vec(s0["c"]),
                            w[tr.ix(1)][fin.tolist()],
                            ca.DM(tr.lbw[iv0]) - w[iv0.tolist()],
                            ca.DM(tr.ubw[iv0]) - w[iv0.tolist()])
        off = (N + 1) * np_
        zk, xn, pk, rk = w[:nz], w[nz:nz + nxa], P[:np_], P[off:off + ny]
        f_stage = ca.Function("rti_stage_qp", [zk, xn, pk, rk, L[:, 0]], [packed],
                              {"cse": True})
        QN = _gram(sN["Cx"])
        qN = 2 * ca.mtimes(sN["Cx"].T, sN["r"])
        f_term = ca.Function("rti_terminal_qp", [w[tr.ix(N)], P[N * np_:off],
                                                 P[off + N * ny:off + (N + 1) * ny]],
                             [ca.vertcat(vec(QN), vec(qN))], {"cse": True})
        # the stage QP blocks of all stages (a map: its columns are the stages' arguments, its
        # output the stage columns) and the terminal ones, compiled apart (they hold the
        # weights) and from the stage linearisation (cached on its own: it depends on the
        # dynamics only, so a change of weights does not build it again). Two functions, not an
        # MX function of both: that one's code copies the map's output (the shipyard gantry's
        # 15.7k numbers, ~0.08M of its 1.6M instructions per step) from a work vector
        # one rule for both (the stage's and the terminal's size, N): compiled together or not
        stage_map, term_fn = (_compiled_map(fn, compile_blocks, f_stage.n_instructions()
                                            + f_term.n_instructions(), N,
                                            STAGE_QP_COMPILE_MAX_INSTRUCTIONS, stage=one)
                              for fn, one in ((f_stage.map(N), f_stage), (f_term, None)))
        # the runtime calls both through their own buffers on views of z, L and the stage
        # columns (an MX wrapper copied L in and the stage columns out: 0.24 of the chain
        # twin's 0.84 ms CPU, ~30 of the shipyard gantry's 220 us); x̃_{k+1} of every stage is
        # gathered from z (_DaqpRuntime)
        iP = 2 * nw + ng
        self._blocks_direct = (
            (stage_map, [(0, N * nz), None, (iP, iP + N * np_), (iP + off, iP + off + N * ny),
                         "L"]),
            (term_fn, [(N * nz, nw), (iP + N * np_, iP + off),
                       (iP + off + N * ny, iP + off + (N + 1) * ny)]))
        self._lin_direct = None
        if stage is not None:
            # the compiled linearisation likewise, on the stages' columns of w (x_k and u_k
            # sliced inside) and their parameters, into the runtime's L: an SX stage sliced in
            # its own graph and mapped (an MX function of the map copied the slices in and the
            # map's output out, ~0.02M instructions per shipyard step); the chained (MX) one so
            lin_stage = None
            if stage.is_a("SXFunction"):
                zk, pk = ca.SX.sym("z", nz), ca.SX.sym("p", np_)
                out = stage(zk[:ocp.nx], zk[nxa:nxa + nu], pk)
                lin_stage = ca.Function("rti_stage_lin_z", [zk, pk],
                                        list(out) if isinstance(out, tuple) else [out])
                lin_fn = lin_stage.map(N)
            else:
                Zs, Ps = ca.MX.sym("Z", nz, N), ca.MX.sym("P", np_, N)
                lin_fn = ca.Function("rti_stage_lin_z", [Zs, Ps],
                                     [stage.map(N)(Zs[:ocp.nx, :], Zs[nxa:nxa + nu, :], Ps)])
            lin = _compiled_map(lin_fn, compile_, self._stage_size, N,
                                STAGE_COMPILE_MAX_INSTRUCTIONS, stage=lin_stage)
            self._lin_direct = (lin, [(0, N * nz), (iP, iP + N * np_)])
        # V = [input blocks; slack blocks]: the columns of v_k = (u_k, s_k)
        blk = self.block_of
        sblk = np.repeat(np.arange(len(self.slack_blocks)), self.slack_blocks)
        n_in = nb * nu
        slack_col = n_in + sblk * ns
        cols = [np.r_[blk[k] * nu + np.arange(nu), slack_col[k] + np.arange(ns)].astype(int)
                for k in range(N)]
        order = np.concatenate([np.r_[tr.ix(k), tr.iu(k), tr.is_(k)] for k in range(N)]
                               + [np.r_[tr.ix(N)]])
        # rows: per stage its path and soft rows, then the bounded states of the next stage
        first = np.cumsum((0, *self.blocks))[:-1]
        stage_v = [np.r_[tr.iu(k), tr.is_(k)] for k in range(N)]
        gpos, gidx, xpos, xidx = [], [], [], []
        row = 0
        for k in range(N):
            gpos += range(row, row + nc)
            gidx += range(k * m + nxa, (k + 1) * m)
            row += nc
            xpos += range(row, row + nf)
            xidx += (tr.ix(k + 1).start + fin).tolist()
            row += nf
        # a column's multipliers: read from the first stage of its block (warm start), written
        # back to all its stages, so that the shifted multipliers of the next step find them
        first_s = np.cumsum((0, *self.slack_blocks))[:-1]
        iv = np.concatenate([np.r_[tr.iu(k)] for k in first]
                            + [np.r_[tr.is_(k)] for k in first_s]).astype(int)
        self._dual_map = (iv, gpos, gidx, xpos, xidx, np.concatenate(stage_v),
                          np.concatenate(cols))
        lamidx = np.full(nV + row, -1, dtype=np.intc)
        lamidx[:nV] = nw + iv
        lamidx[nV + np.asarray(gpos, int)] = 2 * nw + np.asarray(gidx, int)
        lamidx[nV + np.asarray(xpos, int)] = nw + np.asarray(xidx, int)
        lbc, ubc = tr.lbg[nxa:m], tr.ubg[nxa:m]
        self._cspec = dict(
            dims=(N, nxa, nv, nu, nc, nf, nV, row), input_block=blk, slack_column=slack_col,
            fin=fin, lamidx=lamidx,
            bounds=(lbc, ubc, ocp.x_lb[fin], ocp.x_ub[fin]), x0_offset=2 * nw + ng + nP,
            w0_offset=0, n_stage=stage_layout(nxa, nv, nc, nf), n_term=nxa * nxa + nxa,
            order=order)
        sp_h, sp_a = ca.Sparsity.dense(nV, nV), ca.Sparsity.dense(row, nV)
        self._sp = (sp_h, sp_a)
        if self.expansion == "c":  # ExpandedStep on the runtime's buffers: no CasADi post
            return None, None
        # expansion: Δx̃ by the forward recursion from the solved V, every interval's A_k, B_k
        x0 = ca.SX.sym("x0", nxa)
        dV = ca.SX.sym("dV", nV)
        dx = x0 - w[tr.ix(0)]
        dw = []
        for k in range(N):
            vk = dV[cols[k].tolist()]
            dw += [dx, vk]
            A, B, b = self._gap_blocks(L, k)
            dx = ca.mtimes(A, dx) + ca.mtimes(B, vk) + b
        dw.append(dx)
        wn = ca.SX(w)
        wn[order.tolist()] = w[order.tolist()] + ca.vertcat(*dw)
        expand_fn = ca.Function("rti_blocked_expand", [w, x0, L, dV], [wn], {"cse": True})
        return None, self._post_function(sp_h, sp_a, expand_fn, compile_)

    def _expansion_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """The C expansion's multiplier map (as :meth:`_post_function`'s): indices into its
        ``out`` (``lam_x`` at ``nw``, ``lam_g`` at ``2 nw``) and into DAQP's ``lam``."""
        iv, gpos, gidx, xpos, xidx, iv_all, lam_src = self._dual_map
        nw, nV = self.tr.nw, self._sp[0].size1()
        dst = np.concatenate([nw + np.asarray(iv_all, int), nw + np.asarray(xidx, int),
                              2 * nw + np.asarray(gidx, int)])
        src = np.concatenate([np.asarray(lam_src, int), nV + np.asarray(xpos, int),
                              nV + np.asarray(gpos, int)])
        return dst, src

    def _condensed(self):
        """Dense QP in ``V = (v_0 .. v_{N-1})``; see the module docstring."""
        tr, ocp = self.tr, self.tr.ocp
        N, nxa = ocp.N, tr.nxa
        nv = ocp.nu + ocp.ns
        st, L = self._stage_blocks()
        x0 = ca.SX.sym("x0", nxa)
        w, P = tr.w, tr.P
        fin = self._bounded_states()
        # forward: e_k (free response) and G[k][j] = ∂Δx̃_k/∂v_j (j < k)
        e = [x0 - w[tr.ix(0)]]
        G: list[list] = [[]]
        for k in range(N):
            A, B = st[k]["A"], st[k]["B"]
            e.append(ca.mtimes(A, e[k]) + st[k]["b"])
            G.append([ca.mtimes(A, G[k][j]) for j in range(k)] + [B])
        Q = [2 * ca.mtimes(s["Cx"].T, s["Cx"]) for s in st]
        q = [2 * ca.mtimes(s["Cx"].T, s["r"]) for s in st]
        S = [2 * ca.mtimes(s["Cv"].T, s["Cx"]) for s in st[:N]]
        Bt = [s["B"].T for s in st[:N]]
        At = [s["A"].T for s in st[:N]]
        zero = ca.SX.zeros(nv, nv)
        Hb = [[zero] * N for _ in range(N)]
        for j in range(N):
            # Λ_{k,j} = Σ_{l>=k} Φ(l,k)^T Q_l G_{l,j}, backward from N to j+1
            lam = ca.mtimes(Q[N], G[N][j])
            for k in range(N - 1, j, -1):
                Hb[k][j] = ca.mtimes(Bt[k], lam) + ca.mtimes(S[k], G[k][j])
                Hb[j][k] = Hb[k][j].T
                lam = ca.mtimes(Q[k], G[k][j]) + ca.mtimes(At[k], lam)
            Hb[j][j] = ca.mtimes(Bt[j], lam) + 2 * ca.mtimes(st[j]["Cv"].T, st[j]["Cv"])
        mu = ca.mtimes(Q[N], e[N]) + q[N]
        h = [None] * N
        for k in range(N - 1, -1, -1):
            s = st[k]
            h[k] = (ca.mtimes(Bt[k], mu) + ca.mtimes(S[k], e[k])
                    + 2 * ca.mtimes(s["Cv"].T, s["r"]) + ca.DM(s["cl"]))
            mu = ca.mtimes(Q[k], e[k]) + q[k] + ca.mtimes(At[k], mu)
        H = ca.blockcat(Hb)
        # constraint rows, stage by stage: [path and soft rows of stage k, state bounds of k+1]
        rows, lo, hi = [], [], []
        gpos, gidx, xpos, xidx = [], [], [], []  # row -> multiplier of the NLP (warm start)
        nrow = 0
        nV = N * nv
        m = tr.ng // N
        for k in range(N):
            s = st[k]
            nc = s["c"].numel()
            if nc:
                Ak = ca.horzcat(*[ca.mtimes(s["Dx"], G[k][j]) for j in range(k)], s["Dv"],
                                ca.SX.zeros(nc, (N - k - 1) * nv))
                c0 = s["c"] + ca.mtimes(s["Dx"], e[k])
                rows.append((Ak, c0))
                lo.append(s["lbc"])
                hi.append(s["ubc"])
                gpos.extend(range(nrow, nrow + nc))
                gidx.extend(range(k * m + nxa, (k + 1) * m))
                nrow += nc
            if fin.size:
                Ak = ca.horzcat(*[G[k + 1][j][fin.tolist(), :] for j in range(k + 1)],
                                ca.SX.zeros(fin.size, (N - k - 1) * nv))
                c0 = w[tr.ix(k + 1)][fin.tolist()] + e[k + 1][fin.tolist()]
                rows.append((Ak, c0))
                lo.append(ocp.x_lb[fin])
                hi.append(ocp.x_ub[fin])
                xpos.extend(range(nrow, nrow + fin.size))
                xidx.extend(tr.ix(k + 1).start + fin)
                nrow += fin.size
        Ac = ca.vertcat(*[r[0] for r in rows]) if rows else ca.SX(0, nV)
        a0 = ca.vertcat(*[r[1] for r in rows]) if rows else ca.SX(0, 1)
        lbA = ca.DM(np.concatenate(lo)) - a0 if rows else ca.SX(0, 1)
        ubA = ca.DM(np.concatenate(hi)) - a0 if rows else ca.SX(0, 1)
        iv = np.concatenate([np.r_[tr.iu(k), tr.is_(k)] for k in range(N)])
        lbV = ca.DM(tr.lbw[iv]) - w[iv.tolist()]
        ubV = ca.DM(tr.ubw[iv]) - w[iv.tolist()]
        Hv, Av = ca.densify(H), ca.densify(Ac)  # dense: what the dense QP solvers take
        qp_fn = ca.Function("rti_condensed_qp", [w, P, x0, L],
                            [Hv, ca.vertcat(*h), Av, lbA, ubA, lbV, ubV], {"cse": True})
        # expansion: Δx̃ by the forward recursion from the solved V
        dV = ca.SX.sym("dV", nV)
        dx = e[0]
        dw = []
        for k in range(N):
            vk = dV[k * nv:(k + 1) * nv]
            dw += [dx, vk]
            dx = ca.mtimes(st[k]["A"], dx) + ca.mtimes(st[k]["B"], vk) + st[k]["b"]
        dw.append(dx)
        order = np.concatenate([np.r_[tr.ix(k), tr.iu(k), tr.is_(k)] for k in range(N)]
                               + [np.r_[tr.ix(N)]])
        dwv = ca.vertcat(*dw)
        wn = ca.SX(w)
        wn[order.tolist()] = w[order.tolist()] + dwv
        expand_fn = ca.Function("rti_condensed_expand", [w, x0, L, dV], [wn], {"cse": True})
        lam_src = np.arange(iv.size)  # no blocking: v_k's multipliers are those of stage k
        return qp_fn, expand_fn, (iv, gpos, gidx, xpos, [int(i) for i in xidx], iv, lam_src)

    def _sparse(self):
        """The banded QP in ``Δw`` (HPIPM layout: stage blocks, [gap_k; rows_k] per stage)."""
        tr = self.tr
        nxa = tr.nxa
        g_lin, wbar, L = tr.linearised_constraints(self._jsp)
        w, P = tr.w, tr.P
        Jg = ca.substitute(ca.jacobian(g_lin, w), wbar, w)
        # the linearised gaps are affine in w: their value at w̄ = w is the QP's offset
        g_lin = ca.substitute(g_lin, wbar, w)
        Jr = ca.jacobian(tr.res, w)
        H = 2 * ca.mtimes(Jr.T, Jr)
        grad = 2 * ca.mtimes(Jr.T, tr.res) + ca.DM(tr.c)
        x0 = ca.SX.sym("x0", nxa)
        lbx = ca.vertcat(x0, ca.DM(tr.lbw[nxa:])) - w
        ubx = ca.vertcat(x0, ca.DM(tr.ubw[nxa:])) - w
        qp_fn = ca.Function("rti_sparse_qp", [w, P, x0, L],
                            [H, grad, Jg, ca.DM(tr.lbg) - g_lin, ca.DM(tr.ubg) - g_lin, lbx, ubx],
                            {"cse": True})
        dw = ca.SX.sym("dw", tr.nw)
        expand_fn = ca.Function("rti_sparse_expand", [w, x0, L, dw], [w + dw])
        return qp_fn, expand_fn, None

    def make_qp(self) -> ca.Function:
        """A new instance of the QP solver (``casadi.conic``) with this path's options and caps:
        the one inside the step, or a fresh one (no hot-start memory) for diagnostics."""
        tr, nxa, ng = self.tr, self.tr.nxa, self.tr.ng
        sp_h, sp_a = self._sp
        opts: dict = {"error_on_fail": False}
        cap = self.qp_max_iter
        if self.qpsol == "qpoases":
            opts.update({"printLevel": "none", "nWSR": cap, "sparse": False,
                         "hessian_type": "posdef"})
            if np.isfinite(self.max_wall_ms):
                opts["CPUtime"] = self.max_wall_ms / 1e3
        elif self.qpsol == "daqp":
            opts["daqp"] = {"iter_limit": cap}
        elif self.qpsol == "qrqp":
            opts.update({"print_iter": False, "print_header": False, "print_info": False,
                         "max_iter": cap})
        elif self.qpsol == "hpipm":
            N = tr.ocp.N
            nv = tr.nz - nxa
            opts.update({"N": N, "nx": [nxa] * (N + 1), "nu": [nv] * N + [0],
                         "ng": [(ng // N) - nxa] * N + [0],
                         "hpipm": {"iter_max": cap, "mode": "speed", "warm_start": 1}})
        elif self.qpsol == "osqp":
            opts["osqp"] = {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7,
                            "max_iter": cap, "polish": True}
        opts.update(self._qp_options or {})
        with _quiet_stdout(self.qpsol == "qpoases"):
            return ca.conic("rti_qp", self.qpsol, {"h": sp_h, "a": sp_a}, opts)

    def qp_data(self, w: np.ndarray, P: np.ndarray, x0: np.ndarray) -> dict:
        """The QP of one iteration at ``w`` as conic arguments (``h, g, a, lba, uba, lbx,
        ubx``), numeric; for diagnostics and tests (the step itself uses preallocated
        buffers)."""
        tr = self.tr
        z = np.concatenate([w, np.zeros(tr.nw + tr.ng), P, x0])
        if self._cspec is not None:  # the C condensing, on buffers of its own
            rt = _DaqpRuntime(self)
            rt.z[:] = z
            if self.linearize is not None:
                self._linearisation(np.asarray(w, float), np.asarray(P, float), rt.L)
            rt._data()
            if rt._condense() != 0:
                raise ControllerError("condensing: row count mismatch")
            nV = rt.nV
            return {"h": rt.H.copy(), "g": rt.g.copy(), "a": rt.A.copy(), "lba": rt.bl[nV:].copy(),
                    "uba": rt.bu[nV:].copy(), "lbx": rt.bl[:nV].copy(), "ubx": rt.bu[:nV].copy()}
        if self.linearize is None:
            out = self._data(z)
        else:
            out = self._data(z, self._linearisation(np.asarray(w, float), np.asarray(P, float),
                                                    np.zeros((self.nL, tr.ocp.N))))
        names = ("h", "g", "a", "lba", "uba", "lbx", "ubx")
        if self.qpsol != "daqp":
            return dict(zip(names, [o.full() for o in out[:7]], strict=True))
        h, g, at, bu, bl = (o.full() for o in out[:5])
        nV = h.shape[0]
        return dict(zip(names, (h, g, at.T, bl[nV:], bu[nV:], bl[:nV], bu[:nV]), strict=True))

    # -- solving -----------------------------------------------------------------------------------
    def _linearisation(self, w: np.ndarray, P: np.ndarray, L: np.ndarray) -> np.ndarray:
        """``L`` (nL, N) from the external callback at the stages of ``w``, written into ``L``."""
        tr, ocp = self.tr, self.tr.ocp
        nx, nu, np_, N = ocp.nx, ocp.nu, ocp.np, ocp.N
        horizon = getattr(self.linearize, "horizon", None)
        if horizon is not None:  # one call: its per-stage matrix algebra runs stacked
            # the stages' states and inputs as rows of views of w (w = [x̃_0, u_0, s_0, x̃_1,
            # ..]); np.stack of 2N slices took ~0.6 ms on the chain twin
            Z = w[:N * tr.nz].reshape(N, tr.nz)
            X, U = Z[:, :nx], Z[:, tr.nxa:tr.nxa + nu]
            x_next, A, B = (np.asarray(a, float)
                            for a in horizon(X, U, P[:N * np_].reshape(N, np_)))
            if x_next.shape != (N, nx) or A.shape != (N, nx, nx) or B.shape != (N, nx, nu):
                raise ControllerError(
                    f"linearize.horizon(X, U, P) must return X_next ({N}, {nx}), A ({N}, {nx}, "
                    f"{nx}), B ({N}, {nx}, {nu}); got {x_next.shape}, {A.shape}, {B.shape}")
            # L's columns as (N, ..) views (splitting an axis is always a view), each A_k, B_k
            # column-major: one strided copy each, no temporary (0.33 -> 0.1-0.17 ms)
            np.copyto(L[:nx].T, x_next)
            np.copyto(L[nx:nx + nx * nx].T.reshape(N, nx, nx), A.transpose(0, 2, 1))
            np.copyto(L[nx + nx * nx:].T.reshape(N, nu, nx), B.transpose(0, 2, 1))
            return L
        for k in range(N):
            xk = w[tr.ix(k)][:nx]
            uk = w[tr.iu(k)]
            pk = P[k * np_:(k + 1) * np_]
            x_next, A, B = (np.asarray(a, float) for a in self.linearize(xk, uk, pk))
            if x_next.size != nx or A.shape != (nx, nx) or B.shape != (nx, nu):
                raise ControllerError(
                    f"linearize(x, u, p) must return x_next ({nx},), A ({nx}, {nx}), "
                    f"B ({nx}, {nu}); got {x_next.shape}, {A.shape}, {B.shape} at stage {k}")
            L[:nx, k] = x_next.ravel()
            L[nx:nx + nx * nx, k] = A.ravel(order="F")
            L[nx + nx * nx:, k] = B.ravel(order="F")
        return L

    @property
    def inputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views of the iteration input that :meth:`solve` reads: the packed warm start ``[w,
        lam_x, lam_g]``, the parameters ``P`` and ``x̃0``. A caller that fills them in place and
        passes them back saves the copies (:class:`~mpc.nmpc.controller.NMPC` does)."""
        return self._rt.inputs

    def with_iterations(self, max_iter: int) -> StructuredSQP:
        """A view of this solver with another SQP iteration cap and no time budget (the NMPC's
        cold start); it shares the compiled functions and the QP solver's memory."""
        view = copy.copy(self)
        view.max_iter, view.max_wall_ms = int(max_iter), np.inf
        return view

    def solve(self, w0, lam_x0, lam_g0, P, x0):
        """Iterate from the warm start: ``(w, lam_x, lam_g, status, success, iterations)``.

        Setting :attr:`inject` to ``"qp_failure"`` makes the next solve's first QP answer count
        as failed (fault injection for tests of the fallback path; reset after use).

        With ``lam_x0 = lam_g0 = None``, ``w0`` is the packed primal-dual warm start
        ``[w, lam_x, lam_g]`` (nw + nw + ng,), copied in with one call, and the answer is packed
        the same way: ``(wl, None, None, status, success, iterations)``. That ``wl`` is a view
        of this solver's answer buffer ``_rt.out`` (shared with its :meth:`with_iterations`
        views), overwritten by the next solve: a caller that keeps it copies it (:class:`NMPC`
        gathers its shifted warm start from it into the input's own view, the one copy it
        needs). The unpacked answer is a copy.

        The packed ``w0``, ``P`` and ``x0`` may be the iteration input's own views
        (``_rt.inputs``), filled in place by the caller: they are not copied then, and the solve
        leaves them as they were (an iteration that starts from an accepted iterate saves the
        warm start first and puts it back at the end).
        """
        n_iter, budget = self.max_iter, self.max_wall_ms
        inject, self.inject = self.inject, None
        rt = self._rt
        nw, i_g, i_P, i_x = self._z_offsets
        z, out = rt.z, rt.out
        z_wl, z_P, z_x0 = rt.inputs
        packed = lam_x0 is None
        in_place = packed and w0 is z_wl
        if packed:
            # an input given as the input's own view is there already (one call less each)
            if not in_place:
                z_wl[...] = w0
            if P is not z_P:
                z_P[...] = P
            if x0 is not z_x0:
                z_x0[...] = x0
        else:
            z[:nw], z[nw:i_g], z[i_g:i_P], z[i_P:i_x], z[i_x:] = w0, lam_x0, lam_g0, P, x0
        t0 = time.perf_counter()
        status, it, capped = "max_iter", 0, False
        # the accepted iterate: `out` (the last iteration's answer), or `z` when the next
        # iteration was started from it (only then is out copied to z) and then rejected
        res, saved = None, None
        ti = t0  # the first iteration starts now
        try:
            while it < n_iter:
                if self.linearize is not None:
                    self._linearisation(z[:nw], P, rt.L)
                it += 1
                # qpOASES reports its iteration / CPU-time cap as a failed evaluation
                if not rt.iterate() or (inject == "qp_failure" and it == 1):
                    finite = False
                else:
                    kkt, dmax, prim = rt.checks.tolist()
                    finite = math.isfinite(kkt) and math.isfinite(dmax) and math.isfinite(prim)
                if not finite or prim > FEAS_TOL:
                    if it == 1:
                        return w0, lam_x0, lam_g0, "qp_failed", False, it
                    status = "capped"  # keep the last accepted iterate: the best feasible step
                    break
                capped = capped or kkt > KKT_TOL
                res = out
                now = time.perf_counter()
                self.last_iter_ms = (now - ti) * 1e3
                if n_iter > 1 and dmax <= self.tol:
                    status = "converged"
                    break
                # do not start an iteration predicted to end past the budget (there is none to
                # skip after the last: an RTI step that took long stays "rti")
                if it < n_iter and (now - t0) * 1e3 + self.last_iter_ms > budget:
                    status = "capped"
                    break
                if it < n_iter:  # the next iteration starts from this one
                    if in_place and saved is None:
                        saved = z[:i_P].copy()
                    z[:i_P] = out[:i_P]
                    res = z
                    ti = time.perf_counter()
        finally:
            if res is z:  # the answer is handed over in out
                out[:i_P] = z[:i_P]
                res = out
            if saved is not None:  # and the caller's warm start is back in place
                z[:i_P] = saved
        if res is None:  # no iteration (max_iter 0): the input as it is
            res = z
        if n_iter == 1 and status == "max_iter":
            status = "rti"
        if capped and status in ("rti", "converged"):
            status = "qp_capped"
        ok = status in ("converged", "rti", "capped", "qp_capped", "max_iter")
        if packed:
            return res[:i_P], None, None, status, ok, it
        return res[:nw].copy(), res[nw:i_g].copy(), res[i_g:i_P].copy(), status, ok, it

    def __repr__(self) -> str:
        return (f"StructuredSQP(condensing={self.condensing!r}, qpsol={self.qpsol!r}, "
                f"max_iter={self.max_iter}, external_linearisation={self.linearize is not None})")


class _Runtime:
    """The buffers of one :class:`StructuredSQP`'s iteration: ``data``, the QP solver and
    ``post`` read and write preallocated numpy arrays (CasADi ``Function.buffer``), the outputs
    of one being the inputs of the next, so a step crosses from Python to C three times with no
    conversion (a plain ``Function`` call converts every argument: ~0.3 ms of the 2-D RTI step).
    Shared by the views of :meth:`StructuredSQP.with_iterations`.

    :attr:`inputs` are the views ``(wl, P, x̃0)`` of the iteration input ``z``
    (``[w, lam_x, lam_g]``, the parameters, the initial state) that a caller may fill in place
    (see :meth:`StructuredSQP.solve`).
    """

    def __init__(self, sqp: StructuredSQP) -> None:
        self.sqp = sqp
        data, post = sqp._data, sqp._post
        tr = sqp.tr
        self.z = np.zeros(data.nnz_in(0))
        self.inputs = self.input_views(self.z, tr)
        self.L = np.zeros((sqp.nL, tr.ocp.N), order="F")  # column-major, as CasADi stores it
        self.qp_args = [np.zeros(data.nnz_out(i)) for i in range(9)]  # h g a lba uba lbx ubx ..
        self._data_buf, self._data = data.buffer()
        self._data_buf.set_arg(0, memoryview(self.z))
        if data.n_in() == 2:
            self._data_buf.set_arg(1, memoryview(self.L.reshape(-1, order="F")))
        else:
            self._data_buf.set_res(9, memoryview(self.L.reshape(-1, order="F")))
        for i, a in enumerate(self.qp_args):
            self._data_buf.set_res(i, memoryview(a))
        self.qp_res = None
        self.out = np.zeros(post.nnz_out(0))
        self.checks = self.out[-3:]  # kkt, max|Δw|, prim: the view each iteration reads
        self.new_qp()
        self._post_buf, self._post = post.buffer()
        for i, a in enumerate([self.z, self.L.reshape(-1, order="F"), *self.qp_args[:7],
                               *self.qp_res]):
            self._post_buf.set_arg(i, memoryview(a))
        self._post_buf.set_res(0, memoryview(self.out))

    @staticmethod
    def input_views(z: np.ndarray, tr: Transcription) -> tuple[np.ndarray, ...]:
        """The views ``(wl, P, x̃0)`` of the iteration input ``z``."""
        i_P = 2 * tr.nw + tr.ng
        return z[:i_P], z[i_P:i_P + tr.nP], z[i_P + tr.nP:]

    def new_qp(self) -> None:
        """A fresh QP solver instance (no hot-start memory) on the same buffers; nothing to do
        while the current one has not solved yet."""
        if self.qp_res is not None and not self.used:
            return
        self.used = False
        sqp = self.sqp
        qp = sqp.make_qp()
        names = ("h", "g", "a", "lba", "uba", "lbx", "ubx", "lam_x0", "lam_a0")
        # called inside an MX Function: a plugin called through a buffer of its own does not
        # always see new data (HPIPM returned its previous answer), and the wrapper passes on
        # the solver's failure flag
        ins = [ca.MX.sym(n, qp.sparsity_in(n)) for n in names]
        sol = qp(**dict(zip(names, ins, strict=True)), x0=ca.MX.zeros(qp.sparsity_in("x0")))
        qp = ca.Function("rti_qp_call", ins, [sol["x"], sol["lam_x"], sol["lam_a"]])
        with _quiet_stdout(sqp.qpsol == "qpoases"):  # its banner, when its memory is set up
            buf, call = qp.buffer()
        for i, a in enumerate(self.qp_args):
            buf.set_arg(i, memoryview(a))
        if self.qp_res is None:
            self.qp_res = [np.zeros(qp.nnz_out(i)) for i in range(3)]
        for i, a in enumerate(self.qp_res):
            buf.set_res(i, memoryview(a))
        self._qp_buf, self._qp_call, self._qp = buf, call, qp
        self.quiet_first = sqp.qpsol == "qpoases"

    def iterate(self) -> bool:
        """One iteration on the arrays (``z`` and, for an external linearisation, ``L`` set by
        the caller): ``out`` holds its result; ``False`` when the QP solver reported failure."""
        self._data()
        self.used = True
        if self.quiet_first:  # qpOASES prints its banner when its memory is first set up
            with _quiet_stdout(True):
                self._qp_call()
            self.quiet_first = False
        else:
            self._qp_call()
        if self._qp_buf.ret() != 0:
            self.out[-3:] = np.nan
            return False
        self._post()
        return True


class _DaqpRuntime:
    """The buffers of one :class:`StructuredSQP`'s iteration with DAQP (Arnström, Bemporad and
    Axehill, "A dual active-set solver for embedded quadratic programming using recursive LDL^T
    updates", IEEE TAC 67(8), 2022) on the condensed QP.

    ``data`` writes ``H``, ``g``, ``A`` (row-major), the stacked bounds and the working set of the
    warm start (the shifted multipliers of the previous step as DAQP's constraint sense: the
    active set moves with the stages, as the plan does), or the per-stage blocks that the C
    condensing turns into them; DAQP solves; ``post`` expands and checks the answer (on the
    blocked path by C, :class:`mpc.nmpc.condensing.ExpandedStep`, unless
    ``expansion="casadi"``). A capped answer goes to the primal feasibility check like any
    other.

    DAQP is called through its C API (:class:`mpc.nmpc.condensing.DaqpWorkspace`): the
    condensing and DAQP's update and solve are one C call on these buffers, so an iteration is
    three calls (``data``, that one, ``post``) with no conversion; on the blocked path with
    every function compiled it is one (:class:`mpc.nmpc.condensing.FusedIteration`: the 2-D
    benchmark's RTI step 0.147 -> 0.136 ms CPU at the machine's normal speed, paired passes,
    load 0.9). Its iteration cap is the
    path's; casadi's DAQP has no time limit (the cap bounds the time). Where that library cannot
    be built, or with ``CRANE_PIN_DAQP=python``, the Python ``daqp`` package's workspace
    (``daqp.Model``) takes the same buffers, with the path's time budget as its time limit too.
    """

    def __init__(self, sqp: StructuredSQP) -> None:
        self.sqp = sqp
        data, post = sqp._data, sqp._post
        tr = sqp.tr
        nV, nA = sqp._sp[0].size1(), sqp._sp[1].size1()
        self.nV, self.nA = nV, nA
        self.z = np.zeros(2 * tr.nw + tr.ng + tr.nP + tr.nxa)
        self.inputs = _Runtime.input_views(self.z, tr)
        self.L = np.zeros((sqp.nL, tr.ocp.N), order="F")
        cspec = sqp._cspec
        if cspec is None:
            self.args = [np.zeros(data.nnz_out(i)) for i in range(6)]  # h g at bu bl sense
        else:
            self.args = [np.zeros(n) for n in (nV * nV, nV, nA * nV, nV + nA, nV + nA, 0)]
        h, g, at, bu, bl, sense = self.args
        # views in DAQP's layout: H symmetric, the column-major A^T is the row-major A
        self.H, self.g = h.reshape(nV, nV), g
        self.A = at.reshape(nA, nV)
        self.bu, self.bl, self.sense_f = bu, bl, sense
        self.sense = np.zeros(nV + nA, dtype=np.intc)
        self.x, self.lam = np.zeros(nV), np.zeros(nV + nA)
        Lf = self.L.reshape(-1, order="F")
        if data is not None:
            self._data_buf, self._data = data.buffer()
            self._data_buf.set_arg(0, memoryview(self.z))
        if cspec is None:
            if data.n_in() == 2:
                self._data_buf.set_arg(1, memoryview(Lf))
            else:
                self._data_buf.set_res(6, memoryview(Lf))
            for i, a in enumerate(self.args):
                self._data_buf.set_res(i, memoryview(a))
            self._condense = None
        else:
            # the compiled stage data, then the C condensing on it (mpc.nmpc.condensing)
            stages = np.zeros((cspec["n_stage"], tr.ocp.N), order="F")
            term = np.zeros(cspec["n_term"])
            outs = [stages.reshape(-1, order="F"), term]
            self._direct_data(Lf, outs)
            self._condense = CondensedQP(
                cspec["dims"], cspec["input_block"], cspec["slack_column"], cspec["fin"],
                cspec["lamidx"], stages, term,
                self.z, cspec["bounds"], cspec["x0_offset"], cspec["w0_offset"], h, g, at, bu,
                bl, self.sense, nx_dynamic=tr.ocp.nx)
        self._cqp = self._condense  # the C step condenses on its pointers
        if post is None:  # the C expansion on the condensing's stage columns
            self.out = np.zeros(2 * tr.nw + tr.ng + 3)
            N, nxa, nv, nu = cspec["dims"][:4]
            self._post = ExpandedStep(
                (N, nxa, nv, nu, nV, nA), cspec["input_block"], cspec["slack_column"],
                cspec["order"], *sqp._expansion_pairs(), tr.nw, tr.nw + tr.ng, stages, self.z,
                cspec["x0_offset"], h, g, at, bu, bl, self.x, self.lam, self.out)
        # a time limit asked for in qp_options is one only the Python daqp package has:
        # it gets that path (casadi's DAQP is bounded by its iteration cap alone)
        wants_time_limit = "time_limit" in (sqp._qp_options or {})
        self.c_lib = None if wants_time_limit else _daqp_c_library()
        if post is not None:
            n_post = post.nnz_out(0)
            self.out = np.zeros(n_post + (3 if sqp._c_kkt else 0))
            self._post_buf, post_call = post.buffer()
            for i, a in enumerate([self.z, Lf, *self.args[:5], self.x, self.lam]):
                self._post_buf.set_arg(i, memoryview(a))
            if sqp._c_kkt:
                if self.c_lib is None:
                    raise ControllerError("DAQP's C library is gone since the solver was set "
                                          f"up ({DAQP_ENV} changed?): build the solver again")
                # out = [w+; lam_x+; lam_g+ | kkt, max|Δw|, prim]: the post writes the first
                # part and max|Δw|, the C check kkt and prim
                self._post_buf.set_res(0, memoryview(self.out[:n_post]))
                self._post_buf.set_res(1, memoryview(self.out[n_post + 1:n_post + 2]))
                kkt = KKTCheck(self.c_lib, self.H.reshape(-1), self.g, self.A.reshape(-1),
                               self.bu, self.bl, self.x, self.lam, self.out[n_post:])

                def post_and_check() -> None:
                    post_call()
                    kkt()

                self._post = post_and_check
            else:
                self._post_buf.set_res(0, memoryview(self.out))
                self._post = post_call
        self.checks = self.out[-3:]  # kkt, max|Δw|, prim: the view each iteration reads
        settings = {"iter_limit": int(sqp.qp_max_iter)}
        if self.c_lib is None and np.isfinite(sqp.max_wall_ms):
            settings["time_limit"] = sqp.max_wall_ms / 1e3
        settings.update(sqp._qp_options or {})
        # row screening is the C path's (the Python daqp package gets every row)
        self.screen_reach = checked_screen_reach(settings.pop("screen_reach", SCREEN_REACH))
        if self.c_lib is not None:
            self._c_settings = daqp_settings(settings)  # unknown names refused here
        else:
            known = self._python_settings()
            unknown = sorted(set(settings) - set(known))
            if unknown:
                raise ControllerError(f"qp_options {unknown} are not settings of the Python "
                                      f"daqp package; it has {', '.join(known)}")
        self._settings = settings
        # the blocked path's iteration as one C call (FusedIteration) where every function in it
        # is compiled: built with each workspace
        self._fused_calls = (self._compiled_calls()
                             if post is None and cspec is not None and self.c_lib is not None
                             else None)
        self._fused: FusedIteration | None = None
        self.model = None
        self.used = False
        # the last step's DAQP iterations and exit flag: the C workspace that made it (read
        # when asked, two conversions less per step), or the Python package's numbers
        self._stepped: DaqpWorkspace | None = None
        self._iterations = self._exitflag = 0

    def _direct_data(self, Lf: np.ndarray, outs: list[np.ndarray]) -> None:
        """``_data`` as buffer calls on slices of ``z`` and ``L``: the compiled stage
        linearisation into ``L`` (unless an external one wrote it), the gather of every stage's
        next state ``x̃_{k+1}`` (a strided view of ``z``: the rows of a C-order (N, nxa) array are
        the columns of the function's (nxa, N) input), the stage QP blocks."""
        tr = self.sqp.tr
        N, nz, nxa = tr.ocp.N, tr.nz, tr.nxa
        (fn, slices), (term_fn, term_slices) = self.sqp._blocks_direct
        xn = np.zeros((N, nxa))
        src = self.z[nz:(N + 1) * nz].reshape(N, nz)[:, :nxa]  # ends at nw: inside w

        bound: list[tuple[ca.Function, list[np.ndarray], np.ndarray]] = []

        def bind(f: ca.Function, slices: list, res: np.ndarray) -> tuple:
            buf, call = f.buffer()
            args = []
            for i, sl in enumerate(slices):
                arg = (xn if sl is None else Lf if sl == "L" else self.z[sl[0]:sl[1]]).reshape(-1)
                if arg.size != f.nnz_in(i):
                    raise ControllerError(f"condensing: argument {i} of {f.name()} has "
                                          f"{f.nnz_in(i)} entries, its slice {arg.size}")
                buf.set_arg(i, memoryview(arg))
                args.append(arg)
            buf.set_res(0, memoryview(res))
            bound.append((f, args, res))
            return buf, call

        self._data_buf, call = bind(fn, slices, outs[0])
        self._term_buf, term = bind(term_fn, term_slices, outs[1])
        # the same calls for FusedIteration: (linearisation,) (stage blocks, terminal), gather
        self._bound = ([], bound, (src, xn))
        if self.sqp._lin_direct is None:  # an external linearisation wrote L
            def data() -> None:
                np.copyto(xn, src)
                call()
                term()
        else:
            self._lin_buf, lin = bind(*self.sqp._lin_direct, Lf)
            self._bound = ([bound.pop()], bound, (src, xn))

            def data() -> None:
                lin()
                np.copyto(xn, src)
                call()
                term()

        self._data = data

    def _compiled_calls(self) -> tuple[list[CompiledCall], list[CompiledCall]] | None:
        """The calls of :meth:`_direct_data` for :class:`~mpc.nmpc.condensing.FusedIteration`,
        or ``None`` when one of the functions is not compiled here (CasADi's virtual machine,
        without a compiler or by the size rules): then the runtime calls them one by one."""
        before, after, _ = self._bound
        calls: tuple[list[CompiledCall], list[CompiledCall]] = ([], [])
        for out, group in zip(calls, (before, after)):
            for f, args, res in group:
                if library_of(f) is None:
                    return None
                out.append(CompiledCall(f, args, [res] + [None] * (f.n_out() - 1)))
        return calls

    def _python_settings(self) -> dict:
        return _daqp().Model().settings

    @property
    def path(self) -> str:
        """``"c"`` (DAQP's C API) or ``"python"`` (the daqp package)."""
        return "python" if self.c_lib is None else "c"

    @property
    def iterations(self) -> int:
        """DAQP's iterations in the last step (0 before the first)."""
        ws = self._stepped
        return self._iterations if ws is None else ws.iterations

    @property
    def exitflag(self) -> int:
        """DAQP's exit flag of the last step (0 before the first)."""
        ws = self._stepped
        return self._exitflag if ws is None else ws.exitflag

    def new_qp(self) -> None:
        """Forget the workspace (a new one is set up at the next solve)."""
        self.model = self._fused = None
        self.used = False

    def _new_model(self) -> None:
        if self.c_lib is not None:
            self.model = DaqpWorkspace(self.c_lib, self.H, self.g, self.A, self.bu, self.bl,
                                       self.sense, self.x, self.lam, self._c_settings,
                                       self.sense_f if self._cqp is None else None,
                                       self._cqp, self.screen_reach)
            if self._fused_calls is not None:
                self._fused = FusedIteration(self.c_lib, *self._fused_calls, *self._bound[2],
                                             self.model, self._post)
            return
        model = _daqp().Model()
        flag, _ = model.setup(self.H, self.g, self.A, self.bu, self.bl, self.sense)
        model.settings = self._settings
        self.model = model if flag >= 0 else None

    def iterate(self) -> bool:
        """One iteration on the arrays (``z`` and, for an external linearisation, ``L`` set by
        the caller): ``out`` holds its result; ``False`` when DAQP found no answer (infeasible,
        cycling, a failed factorisation) or an uncapped failure."""
        if self._fused_calls is not None:  # all of it in one C call
            if self.model is None:
                self._new_model()
            self.used = True
            self._stepped = self.model
            if self._fused() != 0:
                self.out[-3:] = np.nan
                return False
            return True
        self._data()
        self.used = True
        if self.c_lib is not None:
            if self.model is None:
                self._new_model()
            # condensing (blocked), DAQP's setup or update, and its solve: one C call
            ok = self.model.step() == 0
            self._stepped = self.model
            if not ok:
                self.out[-3:] = np.nan
                return False
            self._post()
            return True
        if self._condense is None:
            np.copyto(self.sense, self.sense_f, casting="unsafe")
        elif self._condense() != 0:
            self.out[-3:] = np.nan
            return False
        if self.model is None:
            self._new_model()
            if self.model is None:  # the Hessian could not be factorised
                self.out[-3:] = np.nan
                return False
        else:
            kw = {"A": self.A} if self.nA else {}  # DAQP refuses an update of an empty A
            if self.model.update(H=self.H, f=self.g, bupper=self.bu, blower=self.bl,
                                 sense=self.sense, **kw) < 0:
                self.model = None  # a failed factorisation: a new workspace next time
                self.out[-3:] = np.nan
                return False
        x, _, flag, info = self.model.solve()
        self._stepped = None
        self._iterations, self._exitflag = int(info["iterations"]), int(flag)
        if flag not in DAQP_OPTIMAL and flag not in DAQP_CAPPED:
            self.out[-3:] = np.nan
            return False
        self.x[:] = x
        self.lam[:] = info["lam"]
        self._post()
        return True


def _daqp_c_library():
    """:func:`mpc.nmpc.condensing.daqp_library`, or ``None`` with ``CRANE_PIN_DAQP=python``
    (the A/B against the Python daqp package); another value is a :class:`ControllerError`."""
    choice = os.environ.get(DAQP_ENV, "c")
    if choice not in ("c", "python"):
        raise ControllerError(f"{DAQP_ENV} must be 'c' or 'python', got {choice!r}")
    return daqp_library() if choice == "c" else None
