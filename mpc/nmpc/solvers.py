"""Numerical back ends that solve the transcribed NLP from a warm start.

* :class:`GaussNewtonSQP` -- sequential quadratic programming with the Gauss-Newton Hessian
  ``H = 2 J_r^T J_r`` (exact for the cost's second derivative when the outputs are linear, and
  always positive semidefinite) and full steps. With ``max_iter=1`` it is the real-time
  iteration (RTI) of Diehl et al. (2005). Each iteration is one CasADi call: QP data, the QP
  solve (``casadi.conic``, default ``qrqp``, warm-started from the previous active set through
  the multipliers) and a KKT check of the QP solution, all built into one Function.
* :class:`NlpsolBackend` -- CasADi ``nlpsol`` (``ipopt``, ``fatrop``, ...) on the same NLP,
  ``expand=True`` to SX.

Every back end returns ``(w, lam_x, lam_g, status, success, iterations)``.
"""

from __future__ import annotations

import tempfile
import time
import warnings
from collections.abc import Callable

import casadi as ca
import numpy as np

from crane_pin.exceptions import SymbolicError
from crane_pin.symbolic.codegen import compile_function
from mpc.nmpc.transcription import Transcription

#: QP iteration cap per SQP iteration (active-set working-set changes / IPM iterations), the one
#: default of both QP paths (:class:`GaussNewtonSQP` and :class:`mpc.nmpc.rti.StructuredSQP`).
#: qrqp: an unforecast gust on a crane (persistence, or an AR forecast that falls back to it) moves
#: ~20 constraints in one step; 22 iterations at ~0.6 ms each were measured, and with a cap of 10
#: those steps ran the osqp backup instead at ~100 ms each, so 30 bounds the step and keeps them.
#: osqp (the general-sparse path's backup): at its default 4000 iterations a backup step on the
#: shipyard gantry took up to 374 ms (the demo's transport in a gust, perfect forecast: one late
#: step); 300 bound it to ~70 ms with the same fallbacks (1) and the in-time backup answer of
#: the run without preview still accepted.
QP_MAX_ITER = {"qpoases": 200, "daqp": 200, "qrqp": 30, "hpipm": 50, "osqp": 300}

#: Factor on the backup QP's time estimate [ms] at each step it is skipped for (see
#: :meth:`GaussNewtonSQP.solve`).
BACKUP_ESTIMATE_DECAY = 0.8
#: Relative stationarity residual above which a QP solution is rejected.
QP_KKT_TOL = 1e-5
#: Largest bound or constraint violation [units of the constraint row] of an accepted QP solution.
#: qrqp now and then returns "success" with a hard state bound of a later stage broken by 1e-4
#: to 3e-4 (a crane's speed bound, 0.98 × the drive's limit, ridden ~3 s ahead); rejecting that
#: answer ran the osqp backup for 100-350 ms, a late solve, while the applied input equalled the
#: exact QP solution to 8 digits. Only u_0 is applied and the next RTI step re-linearises.
QP_PRIMAL_TOL = 1e-3
#: Stage linearisations larger than this [SX instructions] are compiled by default ...
COMPILE_MIN_INSTRUCTIONS = 2000
#: ... and smaller than this one: gcc -O2 needs minutes and gigabytes beyond ~10^6 (the 8-link
#: chain twin with 4 RK4 substeps has 4·10^6 per stage).
COMPILE_MAX_INSTRUCTIONS = 300_000
#: Multipliers below this are treated as those of inactive constraints (interior-point QPs).
LAM_ACTIVE_TOL = 1e-6


#: gcc -O2: the stage linearisation is small enough that the slower build pays off at run time.
STAGE_FLAGS = ("-O2", "-fPIC", "-shared")


def _compiled(fn: ca.Function) -> ca.Function:
    """``fn`` compiled with gcc and cached by hash, or ``fn`` itself (with a warning) when no
    compiler works: the controller must run either way."""
    try:
        return compile_function(fn, flags=STAGE_FLAGS)
    except SymbolicError as exc:
        warnings.warn(f"evaluating '{fn.name()}' uncompiled: {exc}", stacklevel=3)
        return fn


def _jit_options(jit: bool) -> dict:
    """Function options that compile generated C with the system ``gcc`` when ``jit``."""
    if not jit:
        return {}
    return {"jit": True, "compiler": "shell", "jit_cleanup": True,
            "jit_options": {"compiler": "gcc", "flags": ["-O2"], "verbose": False,
                            "directory": tempfile.gettempdir()}}


class GaussNewtonSQP:
    """Gauss-Newton SQP with full steps; ``max_iter=1`` is the real-time iteration.

    Parameters
    ----------
    tr
        The transcribed NLP.
    qpsol
        ``casadi.conic`` plugin: ``qrqp`` (active set, warm-starts well), ``osqp``, ``hpipm`` ...
    max_iter
        SQP iterations per solve (1 = RTI).
    tol
        Converged when ``max|dw| <= tol`` (only with ``max_iter > 1``).
    max_wall_ms
        Stop iterating once this wall time [ms] has passed (checked between iterations).
    qp_options
        Extra options for the QP solver.
    backup_qpsol
        QP solver tried when the first one's answer fails the KKT check (qrqp occasionally
        reports success on degenerate active sets); ``None`` disables the retry.
    jit
        Compile the QP data's SX part with gcc (CasADi jit, at every construction).
    compile_stage
        Compile the per-stage linearisation (RK4 map and Jacobian) with gcc, cached on disk
        (:func:`crane_pin.symbolic.compile_function`); ``None``: when its size lies between
        :data:`COMPILE_MIN_INSTRUCTIONS` and :data:`COMPILE_MAX_INSTRUCTIONS`.
    """

    def __init__(self, tr: Transcription, qpsol: str = "qrqp", max_iter: int = 1,
                 tol: float = 1e-6, max_wall_ms: float = np.inf, qp_options: dict | None = None,
                 backup_qpsol: str | None = "hpipm", jit: bool = False,
                 compile_stage: bool | None = None) -> None:
        self.tr, self.qpsol, self.max_iter, self.tol = tr, qpsol, int(max_iter), float(tol)
        self.max_wall_ms = float(max_wall_ms)
        nx, nw, ng = tr.nxa, tr.nw, tr.ng
        w, P = tr.w, tr.P
        Jr = ca.jacobian(tr.res, w)
        H = 2 * ca.mtimes(Jr.T, Jr)
        grad = 2 * ca.mtimes(Jr.T, tr.res) + ca.DM(tr.c)
        # the gaps' Jacobian (RK4 of the dynamics, ~90 % of the work) comes from the stage
        # linearisation mapped over the horizon; the rest is cheap SX on top of it
        g_lin, wbar, L = tr.linearised_constraints()
        Jg = ca.jacobian(g_lin, w)
        # jit compiles the SX part only: the QP solvers are compiled already, and hpipm's
        # generated code needs blasfeo headers that the wheels do not ship
        qp_lin = ca.Function("qp_lin", [w, P, wbar, L], [H, grad, Jg, g_lin], _jit_options(jit))
        stage = tr.stage_linearisation()
        size = stage.n_instructions()
        if compile_stage or (compile_stage is None
                             and COMPILE_MIN_INSTRUCTIONS < size < COMPILE_MAX_INSTRUCTIONS):
            stage = _compiled(stage)
        wm, Pm = ca.MX.sym("w", nw), ca.MX.sym("P", tr.nP)
        Lm = stage.map(tr.ocp.N)(*tr.stage_arguments(wm, Pm))
        qp_data = ca.Function("qp_data", [wm, Pm], qp_lin(wm, Pm, wm, Lm))
        self._nw, self._ng = nw, ng
        self._z = np.zeros(2 * nw + ng + tr.nP + nx)
        self.qp_data = qp_data
        self._parts = (qp_data, H, Jg, qp_options, backup_qpsol)
        self._used = True
        self.reset()

    def reset(self) -> None:
        """Forget the QP solvers' memory: the steps are rebuilt with new solver instances (osqp
        keeps its adapted penalty ``rho`` and its last iterate from one call to the next, which
        made a reset controller differ from a fresh one after a backup-QP call)."""
        if not self._used:  # nothing solved since the last build: the memory is still fresh
            return
        qp_data, H, Jg, qp_options, backup_qpsol = self._parts
        self._step = self._buffered(self._build_step(qp_data, H, Jg, self.qpsol, qp_options))
        self._backup = (None if backup_qpsol in (None, self.qpsol) else
                        self._buffered(self._build_step(qp_data, H, Jg, backup_qpsol, None)))
        self.backup_calls = 0
        # QP answers the backup was not tried for, because it would have answered too late
        # (its last duration [ms] :attr:`backup_ms`, 0 until it has run once)
        self.backup_skips, self.backup_ms = 0, 0.0
        self._used = False

    def _buffered(self, step: ca.Function) -> Callable[[], np.ndarray]:
        """``step`` called on :attr:`_z` through a preallocated buffer (no argument conversion,
        ~0.3 ms a call on the crane problems); returns its output array."""
        buf, call = step.buffer()
        out = np.zeros(step.nnz_out(0))
        buf.set_arg(0, memoryview(self._z))
        buf.set_res(0, memoryview(out))
        name = step.name()

        def run() -> np.ndarray:
            call()
            if buf.ret() != 0:  # as a plain call would: CasADi raises for a failed evaluation
                raise RuntimeError(f"evaluation of '{name}' failed (flag {buf.ret()})")
            return out
        return run

    def _build_step(self, qp_data, H, Jg, qpsol, qp_options) -> ca.Function:
        """One SQP iteration as one MX Function.

        ``in = [w; lam_x; lam_g; P; x0]``, ``out = [w + dw; lam_x; lam_g; stat; prim; max|dw|]``
        with ``stat`` the QP's relative stationarity residual and ``prim`` its largest
        constraint violation (checked against :data:`QP_KKT_TOL` and :data:`QP_PRIMAL_TOL`),
        computed here because solver statistics are not available from inside a Function.
        Packing keeps the Python->CasADi overhead to one conversion each way.
        """
        tr = self.tr
        nx, nw, ng = tr.nxa, tr.nw, tr.ng
        opts = {"error_on_fail": False}
        if qpsol == "qrqp":
            # bounded active-set work per step; beyond it the backup solver takes over
            opts.update({"print_iter": False, "print_header": False, "print_info": False,
                         "max_iter": QP_MAX_ITER["qrqp"]})
        elif qpsol == "osqp":
            opts["osqp"] = {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "polish": True,
                            "max_iter": QP_MAX_ITER["osqp"]}
        elif qpsol == "hpipm":
            N = tr.ocp.N
            opts.update({"N": N, "nx": [nx] * (N + 1), "nu": [tr.nz - nx] * N + [0],
                         "ng": [(ng // N) - nx] * N + [0]})
        opts.update(qp_options or {})
        qp = ca.conic("qp", qpsol, {"h": H.sparsity(), "a": Jg.sparsity()}, opts)
        z = ca.MX.sym("z", self._z.size)
        wm, lxm, lgm = z[:nw], z[nw:2 * nw], z[2 * nw:2 * nw + ng]
        Pm, x0m = z[2 * nw + ng:2 * nw + ng + tr.nP], z[2 * nw + ng + tr.nP:]
        Hm, gm, Am, gv = qp_data(wm, Pm)
        lbw = ca.vertcat(x0m, ca.DM(tr.lbw[nx:]))
        ubw = ca.vertcat(x0m, ca.DM(tr.ubw[nx:]))
        lba, uba = ca.DM(tr.lbg) - gv, ca.DM(tr.ubg) - gv
        sol = qp(h=Hm, g=gm, a=Am, lba=lba, uba=uba, lbx=lbw - wm, ubx=ubw - wm,
                 lam_x0=lxm, lam_a0=lgm)
        dw, lx, la = sol["x"], sol["lam_x"], sol["lam_a"]
        if qpsol != "qrqp":
            # interior-point multipliers are never exactly zero; as an active-set warm start
            # they would mark every constraint active, so drop the ones of inactive constraints
            lx = lx * (ca.fabs(lx) > LAM_ACTIVE_TOL)
            la = la * (ca.fabs(la) > LAM_ACTIVE_TOL)
        Adw = ca.mtimes(Am, dw)
        stat = ca.norm_inf(ca.mtimes(Hm, dw) + gm + ca.mtimes(Am.T, la) + lx)
        prim = ca.fmax(ca.norm_inf(ca.fmax(0, ca.fmax(lba - Adw, Adw - uba))),
                       ca.norm_inf(ca.fmax(0, ca.fmax(lbw - wm - dw, dw - ubw + wm))))
        return ca.Function("sqp_step", [z], [ca.vertcat(wm + dw, lx, la,
                                                       stat / (1 + ca.norm_inf(gm)), prim,
                                                       ca.norm_inf(dw))])

    def solve(self, w0, lam_x0, lam_g0, P, x0):
        """Iterate from the warm start; see the module docstring for the return tuple."""
        nw, ng = self._nw, self._ng
        z = self._z
        z[:nw], z[nw:2 * nw], z[2 * nw:2 * nw + ng] = w0, lam_x0, lam_g0
        z[2 * nw + ng:2 * nw + ng + P.size], z[2 * nw + ng + P.size:] = P, x0
        t0 = time.perf_counter()
        status, it = "max_iter", 0
        self._used = True
        while it < self.max_iter:
            out = self._step()
            it += 1
            skipped = ""
            if not _qp_accepted(out) and self._backup is not None:
                # the backup only where it can answer in time: osqp on a 3-D crane takes
                # 100-400 ms against a 50 ms deadline, a late answer the loop rejects anyway,
                # so the step would have overrun for nothing (issue 12: no step past the
                # deadline); its last duration is the estimate
                elapsed = (time.perf_counter() - t0) * 1e3
                if elapsed + self.backup_ms <= self.max_wall_ms:
                    tb = time.perf_counter()
                    out = self._backup()
                    self.backup_ms = (time.perf_counter() - tb) * 1e3
                    self.backup_calls += 1
                else:
                    self.backup_skips += 1
                    skipped = (f": backup QP skipped, its last answer took {self.backup_ms:.0f} "
                               f"ms ({elapsed:.1f} of {self.max_wall_ms:.0f} ms spent)")
                    # forget a slow answer gradually, so that the backup is tried again after
                    # a few skips (a 300-ms one after 8 at a 50-ms deadline)
                    self.backup_ms *= BACKUP_ESTIMATE_DECAY
            if not (_qp_accepted(out) and np.isfinite(out[-1])):
                return w0, lam_x0, lam_g0, "qp_failed" + skipped, False, it
            z[:2 * nw + ng] = out[:2 * nw + ng]
            if self.max_iter > 1 and out[-1] <= self.tol:
                status = "converged"
                break
            if (time.perf_counter() - t0) * 1e3 > self.max_wall_ms:
                status = "wall_time"
                break
        if self.max_iter == 1:
            status = "rti"
        ok = status in ("converged", "rti")
        return z[:nw].copy(), z[nw:2 * nw].copy(), z[2 * nw:2 * nw + ng].copy(), status, ok, it

    def __repr__(self) -> str:
        return f"GaussNewtonSQP(qpsol={self.qpsol!r}, max_iter={self.max_iter}, tol={self.tol})"


def _qp_accepted(out: np.ndarray) -> bool:
    """Whether a step's QP answer (``out[-3:] = stat, prim, max|dw|``) passes the checks."""
    stat, prim = out[-3], out[-2]
    return bool(np.isfinite(stat) and np.isfinite(prim) and stat <= QP_KKT_TOL
                and prim <= QP_PRIMAL_TOL)


class NlpsolBackend:
    """CasADi ``nlpsol`` on the transcribed NLP (``ipopt``, ``fatrop``, ``sqpmethod`` ...).

    ``max_wall_ms`` is handed to the solver as its own wall-time limit where it has one
    (ipopt ``max_wall_time``).
    """

    def __init__(self, tr: Transcription, plugin: str = "ipopt", options: dict | None = None,
                 max_wall_ms: float = np.inf, jit: bool = False) -> None:
        self.tr, self.plugin = tr, plugin
        nlp = {"x": tr.w, "p": tr.P, "f": tr.f, "g": tr.g}
        opts: dict = {"expand": True, "print_time": False, "error_on_fail": False}
        if plugin == "ipopt":
            opts.update({"ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
                         "ipopt.warm_start_init_point": "yes",
                         "ipopt.warm_start_bound_push": 1e-8,
                         "ipopt.warm_start_mult_bound_push": 1e-8,
                         "ipopt.mu_init": 1e-3, "ipopt.mu_strategy": "adaptive"})
            if np.isfinite(max_wall_ms):
                opts["ipopt.max_wall_time"] = max_wall_ms / 1e3
        elif plugin == "fatrop":
            opts.update({"structure_detection": "auto", "equality": tr.equality,
                         "fatrop.print_level": 0, "debug": False})
        if jit:
            opts.update(_jit_options(True))
        opts.update(options or {})
        self.solver = ca.nlpsol("nlp", plugin, nlp, opts)
        self.lbw = tr.lbw.copy()
        self.ubw = tr.ubw.copy()
        self.nx = tr.nxa

    def solve(self, w0, lam_x0, lam_g0, P, x0):
        """One ``nlpsol`` call from the warm start."""
        self.lbw[:self.nx] = x0
        self.ubw[:self.nx] = x0
        sol = self.solver(x0=w0, p=P, lbx=self.lbw, ubx=self.ubw, lbg=self.tr.lbg,
                          ubg=self.tr.ubg, lam_x0=lam_x0, lam_g0=lam_g0)
        st = self.solver.stats()
        w = sol["x"].full().ravel()
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(w)))
        iters = int(st.get("iter_count", -1))
        if not 0 <= iters <= 10**6:  # uninitialised when the solver stopped before iterating
            iters = -1
        return (w, sol["lam_x"].full().ravel(), sol["lam_g"].full().ravel(),
                str(st.get("return_status", "unknown")), ok, iters)

    def __repr__(self) -> str:
        return f"NlpsolBackend(plugin={self.plugin!r})"
