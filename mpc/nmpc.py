"""Nonlinear model predictive controller over an :class:`~mpc.problem.OCP`.

Each step: fix ``x_0`` to the measured state, load the stage parameters (wind forecast), the
references and the last applied input, solve from the shifted previous solution, apply ``u_0``.
The NLP and its solver are built once, in the constructor; one step costs one solver call (RTI)
plus a few microseconds of numpy packing.

A failed or late solve never stops the loop. The controller then applies the previous accepted
plan shifted by the number of steps since it was computed (``u_{age}``), or, once that plan is used
up, the braking law ``fallback(x)``; the step is recorded with ``fallback=True`` and counted in
:attr:`NMPC.stats`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from crane_pin.exceptions import ControllerError
from mpc.problem import OCP
from mpc.solvers import GaussNewtonSQP, NlpsolBackend
from mpc.stats import RunStats, SolveStats
from mpc.transcription import Transcription

SOLVERS = ("sqp-rti", "sqp", "ipopt", "fatrop")


class NMPC:
    """Multiple-shooting NMPC with warm start, fallback and per-solve statistics.

    Parameters
    ----------
    problem
        The optimal control problem.
    solver
        ``"sqp-rti"`` (one Gauss-Newton SQP iteration per step), ``"sqp"`` (Gauss-Newton SQP to
        convergence), ``"ipopt"`` or ``"fatrop"`` (CasADi ``nlpsol``).
    qpsol, backup_qpsol
        QP solver of the SQP variants (``casadi.conic`` plugin, default ``qrqp``) and the one
        retried when its answer fails the KKT check (default ``hpipm``, ``None`` for no retry).
    max_iter
        Iteration cap; default 1 for ``sqp-rti``, 50 for ``sqp``, solver default otherwise.
    max_wall_ms
        Deadline [ms]: a warm step whose solve takes longer is rejected (status ``timeout``) and
        the fallback is applied. The cold first solve after :meth:`reset` is exempt: it is the
        start-up solve, made before the loop runs.
    tol
        Step tolerance of ``sqp``.
    ref
        Default output reference, ``(ny,)`` or ``(N + 1, ny)``.
    fallback
        Braking law ``u = fallback(x)`` used when no previous plan is left; default: the input
        closest to zero within the bounds.
    cold_iterations
        SQP iterations of the first solve after :meth:`reset` (RTI needs a good first guess).
    solver_options, jit
        Extra back-end options; compile the generated code with gcc.
    compile_stage
        SQP variants: compile the stage linearisation with gcc, cached on disk (default: when it
        is large, see :class:`mpc.solvers.GaussNewtonSQP`).
    """

    def __init__(self, problem: OCP, solver: str = "sqp-rti", *, qpsol: str = "qrqp",
                 backup_qpsol: str | None = "hpipm",
                 max_iter: int | None = None, max_wall_ms: float = np.inf, tol: float = 1e-6,
                 ref=None, fallback: Callable[[np.ndarray], np.ndarray] | None = None,
                 cold_iterations: int = 30, solver_options: dict | None = None,
                 jit: bool = False, compile_stage: bool | None = None) -> None:
        if solver not in SOLVERS:
            raise ControllerError(f"NMPC solver must be one of {SOLVERS}, got {solver!r}")
        self.problem, self.solver_name = problem, solver
        self.max_wall_ms = float(max_wall_ms)
        self.tr = Transcription(problem)
        if solver in ("sqp-rti", "sqp"):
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
        self._P = np.zeros(self.tr.nP)
        self.ref = self._broadcast("ref", np.zeros(problem.ny) if ref is None else ref,
                                   problem.ny)
        self.stats = RunStats()
        self.last: SolveStats | None = None
        self.reset()

    # -- Controller protocol -------------------------------------------------------------------
    def reset(self, u_prev=None) -> None:
        """Forget the warm start, the plan and the statistics; ``u_prev`` is ``u_{-1}``."""
        nu = self.problem.nu
        self._u_prev = np.zeros(nu) if u_prev is None else np.asarray(u_prev, float).ravel()
        self._w: np.ndarray | None = None
        self._lam_x = np.zeros(self.tr.nw)
        self._lam_g = np.zeros(self.tr.ng)
        self._plan: np.ndarray | None = None
        self._age = 0
        self.stats = RunStats()
        self.last = None
        for backend in (self.backend, self._cold):
            if isinstance(backend, GaussNewtonSQP):
                backend.backup_calls = 0

    @property
    def backup_qp_calls(self) -> int:
        """QP solves since :meth:`reset` that fell to the backup QP solver (SQP variants)."""
        return sum(b.backup_calls for b in (self.backend, self._cold)
                   if isinstance(b, GaussNewtonSQP))

    def __call__(self, t: float, x: np.ndarray, forecast: np.ndarray | None = None) -> np.ndarray:
        """Controller protocol: ``solve(x, forecast)`` with the default reference."""
        return self.solve(x, forecast)

    # -- solving -------------------------------------------------------------------------------
    def _broadcast(self, name: str, value, n: int) -> np.ndarray:
        N = self.problem.N
        arr = np.asarray(value, dtype=float)
        if n == 0:
            return np.zeros((N + 1, 0))
        if arr.ndim <= 1 and arr.size == n:
            return np.broadcast_to(arr.ravel(), (N + 1, n))
        if arr.ndim == 2 and arr.shape[1] == n and arr.shape[0] in (N, N + 1):
            return arr if arr.shape[0] == N + 1 else np.vstack([arr, arr[-1:]])
        raise ControllerError(
            f"NMPC {name} must have shape ({n},), ({N}, {n}) or ({N + 1}, {n}), got {arr.shape}"
        )

    def _initial_guess(self, x0: np.ndarray) -> np.ndarray:
        tr, ocp = self.tr, self.problem
        w = np.zeros(tr.nw)
        u0 = np.clip(0.0, ocp.u_lb, ocp.u_ub)
        for k in range(ocp.N + 1):
            w[tr.ix(k)] = x0
            if k < ocp.N:
                w[tr.iu(k)] = u0
        return w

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
        ocp, tr = self.problem, self.tr
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != ocp.nx or not np.all(np.isfinite(x0)):
            raise ControllerError(f"NMPC x0 must be {ocp.nx} finite values, got {x0}")
        ps = self._broadcast("p_stages", np.zeros(ocp.np) if p_stages is None else p_stages,
                             ocp.np)
        rf = self.ref if ref is None else self._broadcast("ref", ref, ocp.ny)
        tr.pack_parameters(self._P, ps, rf, self._u_prev)
        cold = self._w is None
        w0 = self._initial_guess(x0) if cold else self._w
        backend = self._cold if (cold and self._cold is not None) else self.backend
        try:
            w, lam_x, lam_g, status, ok, iters = backend.solve(w0, self._lam_x, self._lam_g,
                                                               self._P, x0)
        except RuntimeError as err:  # CasADi raises for errors inside a solver: still go on
            w, lam_x, lam_g, ok, iters = w0, self._lam_x, self._lam_g, False, 0
            status = f"exception: {str(err).strip().splitlines()[-1][:120]}"
        if ok and not cold and (time.perf_counter() - t0) * 1e3 > self.max_wall_ms:
            ok, status = False, "timeout"
        if ok:
            self._plan = w[: ocp.N * tr.nz].reshape(ocp.N, tr.nz)[:, ocp.nx:ocp.nx + ocp.nu]
            self._age = 0
            # interior-point answers may sit a few 1e-9 outside the bounds: never command that
            u = np.clip(self._plan[0], ocp.u_lb, ocp.u_ub)
            self._w, self._lam_x, self._lam_g = tr.shift(w), tr.shift(lam_x), tr.shift_g(lam_g)
        else:
            self._age += 1
            if self._plan is not None and self._age < ocp.N:
                u = self._plan[self._age].copy()
            else:
                u = self._brake(x0)
            # keep warm-starting from the last good plan, moved along with time
            self._w = tr.shift(w0)
            self._lam_x, self._lam_g = tr.shift(self._lam_x), tr.shift_g(self._lam_g)
        self._u_prev = u
        self.last = SolveStats(status, ok, iters, (time.perf_counter() - t0) * 1e3, not ok)
        self.stats.append(self.last)
        return u

    # -- inspection ----------------------------------------------------------------------------
    @property
    def plan(self) -> np.ndarray | None:
        """Inputs ``(N, nu)`` of the last accepted solution (``None`` before the first)."""
        return None if self._plan is None else self._plan.copy()

    @property
    def plan_age(self) -> int:
        """Steps since the last accepted solution."""
        return self._age

    def __repr__(self) -> str:
        return f"NMPC({self.problem!r}, solver={self.solver_name!r}, backend={self.backend!r})"
