"""Full condensing with move blocking in hand-written C (the dense QP of :mod:`mpc.nmpc.rti`).

The QP data of one Gauss-Newton iteration comes in two parts:

* per stage, a compiled CasADi function mapped over the horizon gives the stage's linearised
  dynamics ``A_k, B_k, b_k`` (augmented state; from the RK4 Jacobian, or from the ``L`` columns
  an external ``linearize`` callback filled), its Gauss-Newton cost blocks ``Q_k = 2 C_xᵀC_x``,
  ``S_k = 2 C_vᵀC_x``, ``R_k = 2 C_vᵀC_v``, gradients ``q_k, r_k`` (the slacks' l1 weight in
  ``r_k``), the linearised path / soft rows ``D_x, D_v, c`` and the bounds of ``v_k`` and of the
  bounded states of ``x̃_{k+1}``, packed in one column per stage;
* :data:`SOURCE`, compiled once for every problem size (:func:`crane_pin.symbolic.codegen.
  compile_source`, cached by its hash) and called through :mod:`ctypes` with one array of
  pointers, condenses them into DAQP's layout.

Condensing (``G_k = ∂Δx̃_k/∂V``, block ``b(k)`` of stage ``k``, ``E_k`` its selection)::

    G_{k+1} = A_k G_k + B_k E_k,          e_{k+1} = A_k e_k + b_k,    e_0 = x̃(t) − x̄_0
    Λ_N = Q_N G_N,  Λ_k = Q_k G_k + S_kᵀE_k + A_kᵀ Λ_{k+1}     (Λ_k = ∂μ_k/∂V, μ the costate)
    H  = Σ_k E_kᵀ (S_k G_k + R_k E_k + B_kᵀ Λ_{k+1}),
    g  = Σ_k E_kᵀ (S_k e_k + r_k + B_kᵀ μ_{k+1}),   μ_k = Q_k e_k + q_k + A_kᵀ μ_{k+1}

in O(N nx² nV) with ``nV = nb nu + nbs ns`` (input blocks, then slack blocks; the slacks
enter neither the dynamics nor ``S_k``, so ``G_k`` and ``Λ_k`` have input columns only, and
``G_k`` only those of the blocks up to ``b(k−1)``; zeros are skipped). The generated code of the
same recursion as SX is straight-line: ~3·10⁵ instructions for a 3-D crane's 11 blocks, past
what gcc compiles in reasonable time, and new for every change of a weight; this source is
~150 lines and serves every problem.
"""

from __future__ import annotations

import ctypes
import threading

import numpy as np

from crane_pin.exceptions import ControllerError, SymbolicError

SOURCE = r"""
#include <string.h>
#define INFB 1e30
static double clipb(double v) { return v > INFB ? INFB : (v < -INFB ? -INFB : v); }

/* O[:, j] += M X[:, j], j < n: M (m, k) column-major, X (k, n) with leading dimension ldx,
   O (m, n) with leading dimension ldo; zeros of X skipped; the inner loop runs down a column
   of M (independent sums: vectorised, where dot products would chain their additions) */
static void gemm_acc(int m, int n, int k, const double *M, const double *X, int ldx,
                     double *O, int ldo)
{
    int j, c, r;
    for (j = 0; j < n; j++) {
        const double *Xj = X + (size_t)j * ldx;
        double *Oj = O + (size_t)j * ldo;
        for (c = 0; c < k; c++) {
            const double xc = Xj[c];
            if (xc == 0.0) continue;
            const double *Mc = M + (size_t)c * m;
            for (r = 0; r < m; r++) Oj[r] += Mc[r] * xc;
        }
    }
}

/* p: pointers, see mpc/nmpc/condensing.py (CondensedQP._pointers) */
int mpc_condense(void **p)
{
    const int *d = (const int *)p[0];
    const int N = d[0], nx = d[1], nv = d[2], nc = d[4], nf = d[5], nV = d[6], ns = d[8];
    const int nrow = d[7], nu = d[11], nUc = d[12]; /* inputs of v_k, input columns of V */
    const int *ublk = (const int *)p[1], *fin = (const int *)p[2], *lamidx = (const int *)p[3];
    const int *scol = (const int *)p[24]; /* column of stage k's first slack */
    const double *st = (const double *)p[4], *term = (const double *)p[5];
    const double *z = (const double *)p[6];
    const double *lbc = (const double *)p[7], *ubc = (const double *)p[8];
    const double *xlb = (const double *)p[9], *xub = (const double *)p[10];
    double *G = (double *)p[11], *E = (double *)p[12], *Lam = (double *)p[13];
    double *Lam2 = (double *)p[14], *mu = (double *)p[15], *mu2 = (double *)p[16];
    double *H = (double *)p[17], *g = (double *)p[18], *A = (double *)p[19];
    double *bu = (double *)p[20], *bl = (double *)p[21];
    int *sense = (int *)p[22];
    const int ix0 = d[9], iw0 = d[10];
    const int oB = nx * nx, ob = oB + nx * nv, oQ = ob + nx, oS = oQ + nx * nx;
    const int oR = oS + nv * nx, oq = oR + nv * nv, orr = oq + nx, oDx = orr + nv;
    const int oDv = oDx + nc * nx, oc = oDv + nc * nv, oxf = oc + nc, olv = oxf + nf;
    const int ouv = olv + nv;
    const int gs = nx * nUc; /* one G_k: the slacks do not enter the dynamics */
    double *Ta = (double *)p[23], *Tb = Ta + nx * nx, *Ts = Tb + nx * nu; /* A_kᵀ, B_kᵀ, S_k */
    int k, i, j, r, c, a;
#define COL(k, a) ((a) < nu ? ublk[k] * nu + (a) : scol[k] + (a) - nu)
    /* forward: e_k and G_k */
    for (r = 0; r < nx; r++) E[r] = z[ix0 + r] - z[iw0 + r];
    memset(G, 0, sizeof(double) * (size_t)gs);
    int ncol = 0; /* nonzero columns of G_k */
    for (k = 0; k < N; k++) {
        const double *Ak = st + (size_t)k * ns, *Bk = Ak + oB, *bk = Ak + ob;
        const double *Gk = G + (size_t)k * gs, *ek = E + (size_t)k * nx;
        double *Gn = G + (size_t)(k + 1) * gs, *en = E + (size_t)(k + 1) * nx;
        memset(Gn, 0, sizeof(double) * (size_t)gs);
        for (r = 0; r < nx; r++) en[r] = bk[r];
        gemm_acc(nx, ncol, nx, Ak, Gk, nx, Gn, nx);
        gemm_acc(nx, 1, nx, Ak, ek, nx, en, nx);
        for (a = 0; a < nu; a++)
            for (r = 0; r < nx; r++) Gn[r + (ublk[k] * nu + a) * nx] += Bk[r + a * nx];
        ncol = (ublk[k] + 1) * nu;
    }
    /* backward: Λ, μ, H, g */
    const double *QN = term, *qN = term + nx * nx;
    const double *GN = G + (size_t)N * gs, *eN = E + (size_t)N * nx;
    memset(Lam, 0, sizeof(double) * (size_t)gs);
    for (r = 0; r < nx; r++) mu[r] = qN[r];
    gemm_acc(nx, nUc, nx, QN, GN, nx, Lam, nx);
    gemm_acc(nx, 1, nx, QN, eN, nx, mu, nx);
    memset(H, 0, sizeof(double) * (size_t)nV * nV);
    memset(g, 0, sizeof(double) * (size_t)nV);
    for (k = N - 1; k >= 0; k--) {
        const double *Ak = st + (size_t)k * ns, *Bk = Ak + oB, *Qk = Ak + oQ, *Sk = Ak + oS;
        const double *Rk = Ak + oR, *qk = Ak + oq, *rk = Ak + orr;
        const double *Gk = G + (size_t)k * gs, *ek = E + (size_t)k * nx;
        /* only the input columns of the blocks up to b(k) are needed from here on: H's lower
           triangle (its upper one is mirrored below), and Λ for the earlier stages */
        const int off = ublk[k] * nu, nck = k ? (ublk[k - 1] + 1) * nu : 0, nl = off + nu;
        for (a = 0; a < nv; a++) {
            const double *Ba = Bk + a * nx;
            double ga = rk[a];
            for (r = 0; r < nx; r++) ga += Ba[r] * mu[r] + Sk[a + r * nv] * ek[r];
            g[COL(k, a)] += ga;
            for (c = 0; c < nv; c++) H[COL(k, a) + (size_t)COL(k, c) * nV] += Rk[a + c * nv];
        }
        /* H's input rows of b(k): += B_kᵀ Λ_{k+1} + S_k G_k (transposes made once a stage) */
        for (a = 0; a < nu; a++)
            for (r = 0; r < nx; r++) {
                Tb[a + r * nu] = Bk[r + a * nx];
                Ts[a + r * nu] = Sk[a + r * nv];
            }
        gemm_acc(nu, nl, nx, Tb, Lam, nx, H + off, nV);
        gemm_acc(nu, nck, nx, Ts, Gk, nx, H + off, nV);
        /* Λ_k = A_kᵀ Λ_{k+1} + Q_k G_k + S_kᵀ E_k;  μ_k = A_kᵀ μ_{k+1} + Q_k e_k + q_k */
        for (r = 0; r < nx; r++) mu2[r] = qk[r];
        for (c = 0; c < nx; c++)
            for (r = 0; r < nx; r++) Ta[c + r * nx] = Ak[r + c * nx];
        memset(Lam2, 0, sizeof(double) * (size_t)nx * nl);
        gemm_acc(nx, nl, nx, Ta, Lam, nx, Lam2, nx);
        gemm_acc(nx, 1, nx, Ta, mu, nx, mu2, nx);
        /* + Q_k [G_k, e_k] */
        gemm_acc(nx, nck, nx, Qk, Gk, nx, Lam2, nx);
        gemm_acc(nx, 1, nx, Qk, ek, nx, mu2, nx);
        for (a = 0; a < nu; a++)
            for (r = 0; r < nx; r++) Lam2[r + (off + a) * nx] += Sk[a + r * nv];
        double *t = Lam; Lam = Lam2; Lam2 = t;
        t = mu; mu = mu2; mu2 = t;
    }
    /* the input part's upper triangle from its lower one; inside a diagonal block, and where
       slacks are involved (their entries are summed in both triangles), the mean of both */
    for (j = 0; j < nV; j++)
        for (i = j + 1; i < nV; i++) {
            double *lo = H + i + (size_t)j * nV, *up = H + j + (size_t)i * nV;
            *up = i < nUc && i / nu != j / nu ? *lo : (*lo = 0.5 * (*lo + *up));
        }
    /* simple bounds: per column the tightest of its stages */
    for (i = 0; i < nV; i++) { bl[i] = -INFB; bu[i] = INFB; }
    for (k = 0; k < N; k++) {
        const double *lv = st + (size_t)k * ns + olv, *uv = st + (size_t)k * ns + ouv;
        for (a = 0; a < nv; a++) {
            const int col = COL(k, a);
            if (lv[a] > bl[col]) bl[col] = lv[a];
            if (uv[a] < bu[col]) bu[col] = uv[a];
        }
    }
    for (i = 0; i < nV; i++) { bl[i] = clipb(bl[i]); bu[i] = clipb(bu[i]); }
    /* general rows, row-major: [path and soft rows of k, bounded states of k+1] */
    int row = 0;
    for (k = 0; k < N; k++) {
        const double *sk = st + (size_t)k * ns, *Dx = sk + oDx, *Dv = sk + oDv, *ck = sk + oc;
        const double *xf = sk + oxf;
        const double *Gk = G + (size_t)k * gs, *ek = E + (size_t)k * nx;
        const double *Gn = G + (size_t)(k + 1) * gs, *en = E + (size_t)(k + 1) * nx;
        const int nck = k ? (ublk[k - 1] + 1) * nu : 0, ncn = (ublk[k] + 1) * nu;
        for (r = 0; r < nc; r++, row++) {
            double *Ar = A + (size_t)row * nV;
            double c0 = ck[r];
            memset(Ar, 0, sizeof(double) * (size_t)nV);
            for (c = 0; c < nx; c++) {
                const double dxc = Dx[r + c * nc];
                if (dxc == 0.0) continue;
                c0 += dxc * ek[c];
                for (j = 0; j < nck; j++) Ar[j] += dxc * Gk[c + j * nx];
            }
            for (a = 0; a < nv; a++) Ar[COL(k, a)] += Dv[r + a * nc];
            bl[nV + row] = clipb(lbc[r] - c0);
            bu[nV + row] = clipb(ubc[r] - c0);
        }
        for (i = 0; i < nf; i++, row++) {
            double *Ar = A + (size_t)row * nV;
            const int s = fin[i];
            for (j = 0; j < ncn; j++) Ar[j] = Gn[s + j * nx];
            for (; j < nV; j++) Ar[j] = 0.0;
            const double c0 = xf[i] + en[s];
            bl[nV + row] = clipb(xlb[i] - c0);
            bu[nV + row] = clipb(xub[i] - c0);
        }
    }
#undef COL
    /* DAQP's working set from the (shifted) multipliers: 1 upper, 3 lower, 0 inactive */
    for (i = 0; i < nV + nrow; i++) {
        const double l = lamidx[i] >= 0 ? z[lamidx[i]] : 0.0;
        sense[i] = l != 0.0 ? (l < 0.0 ? 3 : 1) : 0;
    }
    return row == nrow ? 0 : -1;
}
"""

_LIB: ctypes.CDLL | None = None
_LOCK = threading.Lock()


def library() -> ctypes.CDLL:
    """The compiled :data:`SOURCE` (built once per machine, then loaded from the cache); a
    :class:`ControllerError` without a working C compiler."""
    global _LIB
    with _LOCK:
        if _LIB is None:
            from crane_pin.symbolic.codegen import compile_source
            try:
                lib = ctypes.CDLL(str(compile_source("mpc_condense", SOURCE,
                                                     flags=("-O3", "-fPIC", "-shared"))))
            except (SymbolicError, OSError) as exc:
                raise ControllerError(f"the condensing C code could not be built: {exc}; "
                                      "turn move blocking off (move_blocking: none in "
                                      "--mpc-config, NMPC(move_blocking=None)) or use "
                                      "condensing='sparse' or qpsol='qrqp'") from exc
            lib.mpc_condense.restype = ctypes.c_int
            lib.mpc_condense.argtypes = [ctypes.c_void_p]
            _LIB = lib
    return _LIB


def stage_layout(nx: int, nv: int, nc: int, nf: int) -> int:
    """Length of one stage's packed column (see :data:`SOURCE`)."""
    return 2 * nx * nx + nx * nv + nx + nv * nx + nv * nv + nx + nv + nc * nx + nc * nv + nc \
        + nf + 2 * nv


class CondensedQP:
    """One call of the C condensing on preallocated arrays.

    Parameters
    ----------
    dims
        ``(N, nx, nv, nu, nc, nf, nV, nrow)``: ``nx`` the augmented state, ``v = (u, s)`` of
        ``nu`` inputs and ``nv - nu`` slacks, ``nV`` QP variables (the input blocks' first,
        then the slack blocks'), ``nrow`` general rows.
    input_block, slack_column
        Per stage (N,): its input block, and the column of its first slack in ``V``.
    fin
        Bounded state indices (nf,).
    lamidx
        Per QP constraint (``nV`` simple then ``nrow`` general), the index in ``z`` of the NLP
        multiplier that warm-starts it, -1 for none.
    stages, term, z
        The packed stage columns (ns, N), the terminal ``[Q_N; q_N]``, the iteration input.
    bounds
        ``(lbc, ubc, x_lb[fin], x_ub[fin])``, constant.
    x0_offset, w0_offset
        Where ``x̃(t)`` and ``x̄_0`` start in ``z``.
    H, g, A, bu, bl, sense
        Outputs in DAQP's layout (``A`` row-major (nrow, nV), bounds ``[simple; general]``).

    The slacks must not enter the dynamics nor couple with the state in the cost (``B_k``'s
    slack columns, ``S_k``'s slack rows zero), as in :class:`mpc.nmpc.transcription.
    Transcription`: ``G_k`` and ``Λ_k`` then have input columns only.
    """

    def __init__(self, dims: tuple[int, ...], input_block, slack_column, fin, lamidx,
                 stages: np.ndarray, term: np.ndarray, z: np.ndarray, bounds: tuple,
                 x0_offset: int, w0_offset: int, H: np.ndarray, g: np.ndarray, A: np.ndarray,
                 bu: np.ndarray, bl: np.ndarray, sense: np.ndarray) -> None:
        self._lib = library()
        N, nx, nv, nu, nc, nf, nV, nrow = dims
        n_in = (int(np.max(input_block)) + 1) * nu
        ns = stage_layout(nx, nv, nc, nf)
        if stages.shape != (ns, N) or not stages.flags.f_contiguous:
            raise ControllerError(f"condensing: stage data must be ({ns}, {N}) column-major")
        self._keep = [
            np.array([N, nx, nv, 0, nc, nf, nV, nrow, ns, x0_offset, w0_offset, nu, n_in],
                     dtype=np.intc),
            np.ascontiguousarray(input_block, dtype=np.intc),
            np.ascontiguousarray(fin if len(fin) else [0], dtype=np.intc),
            np.ascontiguousarray(lamidx, dtype=np.intc),
            stages, term, z, *(np.ascontiguousarray(b, float) if len(b) else np.zeros(1)
                               for b in bounds),
            np.zeros((N + 1) * nx * n_in), np.zeros((N + 1) * nx), np.zeros(nx * n_in),
            np.zeros(nx * n_in), np.zeros(nx), np.zeros(nx), H, g, A, bu, bl, sense,
            np.zeros(nx * nx + 2 * nx * nu),
            np.ascontiguousarray(slack_column, dtype=np.intc)]
        for a in self._keep:
            if not a.flags.c_contiguous and not a.flags.f_contiguous:
                raise ControllerError("condensing: arrays must be contiguous")
        self._ptrs = (ctypes.c_void_p * len(self._keep))(*[a.ctypes.data for a in self._keep])
        self._call = self._lib.mpc_condense

    def __call__(self) -> int:
        """Condense; 0 on success."""
        return self._call(self._ptrs)
