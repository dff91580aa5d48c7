"""Multiple-shooting transcription of an :class:`~mpc.nmpc.problem.OCP` into one parametric NLP.

Decision vector, stage-wise (the layout fatrop's structure detection and Riccati-type QP solvers
expect)::

    w = [x_0, u_0, s_0,  x_1, u_1, s_1,  ...,  x_{N-1}, u_{N-1}, s_{N-1},  x_N]

Parameter vector ``P = [p_0 .. p_N, r_0 .. r_N, u_{-1}]`` (stage parameters, output references,
last applied input).

With ``augment=True`` each state block carries the previous input as well,
``x̃_k = (x_k, ξ_k)`` with ``ξ_{k+1} = u_k`` and ``ξ_0 = u_{-1}`` (fixed through the bounds like
``x_0``): the input-rate term ``|u_k − ξ_k|_{R_du}`` is then local to stage k, so the Hessian is
block diagonal by stages and the QP keeps the banded structure that Riccati solvers (HPIPM) and
condensing need. Without it the rate term couples ``u_k`` with ``u_{k-1}``.

Constraints are ordered stage by stage, ``[gap_0, path_0, soft_0, gap_1, ...]`` (the order
HPIPM's structure needs), the gap written ``x_{k+1} - F(x_k, u_k, p_k) = 0``. The objective is
split as
``f(w, P) = r(w, P)^T r(w, P) + c^T w`` (least-squares residual plus the linear exact-penalty
term on the slacks), which gives the Gauss-Newton Hessian ``2 J_r^T J_r`` used by the SQP solvers.
The initial state is fixed through the bounds ``lbw = ubw = x(t)`` on ``x_0``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from mpc.nmpc.integrators import rk4, rk4_linearisation
from mpc.nmpc.problem import OCP


def _sqrtm(W: np.ndarray) -> np.ndarray:
    """``L^T`` with ``L L^T = W`` for PSD ``W`` (eigen-decomposition, works for singular W)."""
    lam, V = np.linalg.eigh(W)
    return (V * np.sqrt(np.clip(lam, 0.0, None))).T


class Transcription:
    """The NLP of an OCP: symbols, residual, constraints, bounds and index maps.

    Parameters
    ----------
    ocp
        The problem.
    augment
        Carry ``u_{k-1}`` in the state (see the module docstring); :attr:`nxa` is then
        ``nx + nu`` and every state slice, bound and the ``x0`` given to the solvers has that size.
    """

    def __init__(self, ocp: OCP, augment: bool = False) -> None:
        self.ocp, self.augment = ocp, bool(augment)
        N, nx, nu, ns, np_, ny = ocp.N, ocp.nx, ocp.nu, ocp.ns, ocp.np, ocp.ny
        self.nxa = nx + nu if self.augment else nx
        self.nz = self.nxa + nu + ns
        self.nw = N * self.nz + self.nxa
        self.nP = (N + 1) * (np_ + ny) + nu
        F = rk4(ocp.dynamics, ocp.dt, ocp.substeps)
        self.F = F
        w = ca.SX.sym("w", self.nw)
        P = ca.SX.sym("P", self.nP)
        pk = [P[k * np_:(k + 1) * np_] for k in range(N + 1)]
        off = (N + 1) * np_
        rk = [P[off + k * ny:off + (k + 1) * ny] for k in range(N + 1)]
        u_prev = P[self.nP - nu:]
        XA = [w[self.ix(k)] for k in range(N + 1)]
        X = [xa[:nx] for xa in XA]
        U = [w[self.iu(k)] for k in range(N)]
        S = [w[self.is_(k)] for k in range(N)]
        LQ, LQN, LR, LD = (_sqrtm(W) for W in (ocp.Q, ocp.Q_N, ocp.R, ocp.R_du))
        res, g, lbg, ubg, eq, gaps = [], [], [], [], [], []
        lbw = np.full(self.nw, -np.inf)
        ubw = np.full(self.nw, np.inf)
        c = np.zeros(self.nw)
        for k in range(N):
            res.append(LQ @ (ocp.output(X[k], pk[k]) - rk[k]))
            if ocp.R.any():
                res.append(LR @ U[k])
            if ocp.R_du.any():
                before = XA[k][nx:] if self.augment else (u_prev if k == 0 else U[k - 1])
                res.append(LD @ (U[k] - before))
            gaps.append(len(g))
            xnext = F(X[k], U[k], pk[k])
            g.append(XA[k + 1] - (ca.vertcat(xnext, U[k]) if self.augment else xnext))
            lbg.append(np.zeros(self.nxa))
            ubg.append(np.zeros(self.nxa))
            eq.extend([True] * self.nxa)
            for con in ocp.path:
                g.append(con.expr(X[k], U[k], pk[k]))
                lbg.append(con.lb)
                ubg.append(con.ub)
                eq.extend([False] * con.nc)
            j = 0
            for soft in ocp.soft:
                h = soft.expr(X[k], pk[k])
                s = S[k][j:j + soft.nh]
                res.append(np.sqrt(soft.l2) * s)
                c[self.is_(k).start + j:self.is_(k).start + j + soft.nh] = soft.l1
                # l - s <= h <= u + s as two one-sided rows; a missing side adds no row
                for i in range(soft.nh):
                    if np.isfinite(soft.ub[i]):
                        g.append(h[i] - s[i])
                        lbg.append([-np.inf])
                        ubg.append([soft.ub[i]])
                        eq.append(False)
                    if np.isfinite(soft.lb[i]):
                        g.append(h[i] + s[i])
                        lbg.append([soft.lb[i]])
                        ubg.append([np.inf])
                        eq.append(False)
                j += soft.nh
            lbw[self.iu(k)] = ocp.u_lb
            ubw[self.iu(k)] = ocp.u_ub
            lbw[self.is_(k)] = 0.0
            if k > 0:
                lbw[self.ix(k).start:self.ix(k).start + nx] = ocp.x_lb
                ubw[self.ix(k).start:self.ix(k).start + nx] = ocp.x_ub
        lbw[self.ix(N).start:self.ix(N).start + nx] = ocp.x_lb
        ubw[self.ix(N).start:self.ix(N).start + nx] = ocp.x_ub
        res.append(LQN @ (ocp.output(X[N], pk[N]) - rk[N]))
        self.w, self.P = w, P
        self.res = ca.vertcat(*res)
        self.g = ca.vertcat(*g)
        self._ng = int(self.g.numel())  # asked in every step: CasADi's numel costs ~15 us
        self.lbg = np.concatenate([np.ravel(a) for a in lbg])
        self.ubg = np.concatenate([np.ravel(a) for a in ubg])
        self.equality = eq
        self.lbw, self.ubw, self.c = lbw, ubw, c
        self.f = ca.dot(self.res, self.res) + ca.dot(ca.DM(c), w)
        self._g_parts, self._gaps = g, gaps
        self._stage_lin: ca.Function | None = None
        self._shift_w: np.ndarray | None = None
        self._P_views: tuple | None = None
        self._shift_c: np.ndarray | None = None

    def stage_linearisation(self) -> ca.Function:
        """``L(x, u, p) -> [F(x, u, p); nonzeros of ∂F/∂(x, u)]``: one interval's RK4 map and its
        Jacobian, the costly part of the QP data (built once, shared by all solvers), by
        :func:`~mpc.nmpc.integrators.rk4_linearisation` (half the instructions of the SX
        Jacobian of ``F``, the same values to ~1e-16)."""
        if self._stage_lin is None:
            ocp = self.ocp
            nx, nu, np_ = ocp.nx, ocp.nu, ocp.np
            x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", np_)
            xn, J = rk4_linearisation(ocp.dynamics, ocp.dt, ocp.substeps)(x, u, p)
            self._jac_sparsity = J.sparsity()
            self._stage_lin = ca.Function("stage_linearisation", [x, u, p],
                                          [ca.vertcat(xn, *J.nonzeros())])
        return self._stage_lin

    def linearised_constraints(self, sparsity: ca.Sparsity | None = None
                               ) -> tuple[ca.SX, ca.SX, ca.SX]:
        """Constraints with every gap replaced by its linearisation at ``w̄``.

        ``x_{k+1} − F_k − A_k (z_k − z̄_k)`` with ``z_k = (x_k, u_k)``, ``(F_k, A_k)`` the rows of
        :meth:`stage_linearisation` at ``z̄_k`` and the stage parameters. At ``w = w̄`` value and
        Jacobian equal those of :attr:`g`, but differentiating it costs nothing: the SQP
        evaluates the (compiled) stage linearisation once per stage instead.

        Returns ``(g_lin, w̄, L)`` with ``L`` the (nL, N) symbol of the stacked stage outputs;
        ``sparsity`` is that of ``∂F/∂(x, u)`` in ``L`` (default: the CasADi Jacobian's; an
        external linearisation gives it dense).
        """
        if sparsity is None:  # an external linearisation needs no symbolic Jacobian
            self.stage_linearisation()
        N, nx = self.ocp.N, self.ocp.nx
        sp = self._jac_sparsity if sparsity is None else sparsity
        wbar = ca.SX.sym("wbar", self.nw)
        L = ca.SX.sym("L", nx + sp.nnz(), N)
        parts = list(self._g_parts)
        for k, pos in enumerate(self._gaps):
            A = ca.SX(sp, L[nx:, k])
            z = ca.vertcat(self.w[self.ix(k)][:nx], self.w[self.iu(k)])
            zbar = ca.vertcat(wbar[self.ix(k)][:nx], wbar[self.iu(k)])
            xnext = L[:nx, k] + ca.mtimes(A, z - zbar)
            if self.augment:
                xnext = ca.vertcat(xnext, self.w[self.iu(k)])
            parts[pos] = self.w[self.ix(k + 1)] - xnext
        return ca.vertcat(*parts), wbar, L

    def stage_arguments(self, w, P) -> tuple:
        """``(X, U, Pk)`` of stages 0..N-1 as (n, N) matrices from ``w`` and ``P`` (SX or MX)."""
        N, nx, nu, np_ = self.ocp.N, self.ocp.nx, self.ocp.nu, self.ocp.np
        Z = ca.reshape(w[:N * self.nz], self.nz, N)
        Pk = ca.reshape(P[:N * np_], np_, N)
        return Z[:nx, :], Z[self.nxa:self.nxa + nu, :], Pk

    def ix(self, k: int) -> slice:
        """Slice of the state block ``x_k`` (``x̃_k`` when augmented) in ``w``."""
        return slice(k * self.nz, k * self.nz + self.nxa)

    def iu(self, k: int) -> slice:
        """Slice of ``u_k`` in ``w``."""
        s = k * self.nz + self.nxa
        return slice(s, s + self.ocp.nu)

    def is_(self, k: int) -> slice:
        """Slice of the slacks ``s_k`` in ``w``."""
        s = k * self.nz + self.nxa + self.ocp.nu
        return slice(s, s + self.ocp.ns)

    def state0(self, x0: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """The fixed first state block: ``x0``, or ``(x0, u_{-1})`` when augmented."""
        return np.concatenate([x0, u_prev]) if self.augment else x0

    @property
    def ng(self) -> int:
        """Number of constraint rows."""
        return self._ng

    def parameter_views(self, out: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views of the blocks of a parameter vector ``out`` (nP,): stage parameters
        (N+1, np), references (N+1, ny) and ``u_{-1}`` (nu,); assigning to them writes ``P``
        (a broadcast reference is taken as it is, without a copy of its own)."""
        N, np_, ny = self.ocp.N, self.ocp.np, self.ocp.ny
        off = (N + 1) * np_
        return (out[:off].reshape(N + 1, np_), out[off:off + (N + 1) * ny].reshape(N + 1, ny),
                out[off + (N + 1) * ny:])

    def pack_parameters(self, out: np.ndarray, p_stages: np.ndarray, ref: np.ndarray,
                        u_prev: np.ndarray) -> None:
        """Write ``P`` into the preallocated ``out`` (shapes already broadcast to (N+1, .))."""
        if self._P_views is None or self._P_views[0].base is not out:
            self._P_views = self.parameter_views(out)
        ps, rf, up = self._P_views
        ps[...] = p_stages
        rf[...] = ref
        up[...] = u_prev

    @property
    def shift_index(self) -> np.ndarray:
        """Gather index (nw,) of :meth:`shift`: ``shift(v) == v[shift_index]``."""
        if self._shift_w is None:
            nz, N, nx = self.nz, self.ocp.N, self.nxa
            idx = np.arange(self.nw)
            out = np.empty_like(idx)
            out[:(N - 1) * nz] = idx[nz:N * nz]
            out[(N - 1) * nz:N * nz] = idx[(N - 1) * nz:N * nz]
            out[(N - 1) * nz:(N - 1) * nz + nx] = idx[N * nz:]
            out[N * nz:] = idx[N * nz:]
            self._shift_w = out  # one gather per shift: it runs three times in every step
        return self._shift_w

    def shift(self, v: np.ndarray) -> np.ndarray:
        """Shift the primal vector (or its bound multipliers) one interval forward.

        Stage k takes stage k+1's values; the last interval keeps its control block and starts
        from the old terminal state, which also stays the terminal guess (the usual RTI warm start).
        """
        return v[self.shift_index]

    @property
    def shift_g_index(self) -> np.ndarray:
        """Gather index (ng,) of :meth:`shift_g`: ``shift_g(v) == v[shift_g_index]``."""
        if self._shift_c is None:
            m = self.ng // self.ocp.N
            idx = np.arange(self.ng)
            self._shift_c = np.concatenate([idx[m:], idx[-m:]])
        return self._shift_c

    def shift_g(self, v: np.ndarray) -> np.ndarray:
        """Shift the constraint multipliers one interval forward (equal rows per stage)."""
        return v[self.shift_g_index]

    def __repr__(self) -> str:
        return f"Transcription(nw={self.nw}, ng={self.ng}, nP={self.nP}, N={self.ocp.N})"
