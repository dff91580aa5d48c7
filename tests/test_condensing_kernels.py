"""The C condensing (mpc.nmpc.condensing.CondensedQP, mpc_condense and its gemm_acc kernel)
against a plain numpy condensing of random stage data, for many shapes: state counts 1..13 and
36, dynamic states fewer than all (the augmented previous input) or all, one to three inputs,
slacks or none, path rows and bounded states or none, move blocks of several lengths. The random
data switches the structure the C code takes fast paths on (a Q_k that couples the augmented
states with the dynamic ones or not, an S_k that reaches the dynamic states or not, D_x with zero
columns at its ends or none, A_k and Q_k checkerboards or not), so both paths are compared; the
work buffers are filled with NaN before the call, so a read of an entry the condensing did not
write shows.

The reference builds the prediction matrices G_k = dx_k/dV explicitly and sums the stage costs'
Hessians and gradients over them (no recursion, no blocking of the C code), so it shares nothing
with the code under test but the data layout (:func:`mpc.nmpc.condensing.stage_layout`).
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from crane_pin.exceptions import ControllerError
from mpc.nmpc.condensing import CondensedQP, stage_layout

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the condensing is C")

INFB = 1e30


def _problem(rng, N, nx, nxd, nu, ns, nc, nf, blocks, couple_q, s_dyn, dx_edges, checker):
    """Random stage data in the packed layout, with the structure the condensing requires:
    A_k zero outside its leading nxd x nxd block, the slacks in neither B_k nor S_k; with
    ``checker`` A_k's and Q_k's leading blocks zero where row + column is odd (two decoupled
    axes, their states interleaved), with ``"almost"`` but for one entry (and its mirror)."""
    odd = np.add.outer(np.arange(nx), np.arange(nx)) % 2 == 1
    odd[nxd:] = odd[:, nxd:] = False
    nv = nu + ns
    stages = np.zeros((stage_layout(nx, nv, nc, nf), N), order="F")
    parts = []
    for k in range(N):
        A = np.zeros((nx, nx))
        A[:nxd, :nxd] = (rng.random((nxd, nxd)) < 0.7) * 0.5 * rng.standard_normal((nxd, nxd))
        B = np.zeros((nx, nv))
        B[:, :nu] = rng.standard_normal((nx, nu))
        b = rng.standard_normal(nx)
        C = rng.standard_normal((nx + 2, nx))
        Q = C.T @ C
        if not couple_q:
            Q[:nxd, nxd:] = Q[nxd:, :nxd] = 0.0
        if checker:
            A[odd], Q[odd] = 0.0, 0.0
            if checker == "almost" and odd.any():  # one coupling left: no checkerboard
                r, c = np.argwhere(odd)[rng.integers(odd.sum())]
                A[r, c], Q[r, c] = 0.1, 0.1
                Q[c, r] = 0.1
        S = np.zeros((nv, nx))
        S[:nu, nxd:] = rng.standard_normal((nu, nx - nxd))
        if s_dyn or nxd == nx:
            S[:nu, :nxd] = rng.standard_normal((nu, nxd))
        W = rng.standard_normal((nv + 1, nv))
        R = W.T @ W + np.eye(nv)
        q, r = rng.standard_normal(nx), rng.standard_normal(nv)
        Dx = rng.standard_normal((nc, nx))
        if dx_edges and nx > 2:
            Dx[:, :1] = Dx[:, -1:] = 0.0
            Dx[:, nx // 2] = 0.0
        Dv = rng.standard_normal((nc, nv))
        cst, xf = rng.standard_normal(nc), rng.standard_normal(nf)
        lv, uv = -1.0 - rng.random(nv), 1.0 + rng.random(nv)
        lv[rng.random(nv) < 0.2] = -np.inf
        col = np.concatenate([m.ravel(order="F") for m in (A, B, b, Q, S, R, q, r, Dx, Dv, cst, xf,
                                                           lv, uv)])
        stages[:, k] = col
        parts.append(dict(A=A, B=B, b=b, Q=Q, S=S, R=R, q=q, r=r, Dx=Dx, Dv=Dv, c=cst, xf=xf,
                          lv=lv, uv=uv))
    CN = rng.standard_normal((nx, nx))
    QN = CN.T @ CN
    if not couple_q:
        QN[:nxd, nxd:] = QN[nxd:, :nxd] = 0.0
    if checker:
        QN[odd] = 0.0
    qN = rng.standard_normal(nx)
    return stages, parts, QN, qN


def _reference(parts, QN, qN, e0, ublk, scol, nu, ns, nV, fin, bounds):
    """Dense numpy condensing: H, g, the general rows and all bounds."""
    nx = len(e0)
    nv = nu + ns
    G, e = np.zeros((nx, nV)), e0.copy()
    H, g = np.zeros((nV, nV)), np.zeros(nV)
    rows, lo, hi = [], [], []
    lbc, ubc, xlb, xub = bounds
    bl, bu = np.full(nV, -np.inf), np.full(nV, np.inf)
    for k, p in enumerate(parts):
        P = np.zeros((nv, nV))
        for a in range(nv):
            P[a, ublk[k] * nu + a if a < nu else scol[k] + a - nu] = 1.0
            col = np.flatnonzero(P[a])[0]
            bl[col], bu[col] = max(bl[col], p["lv"][a]), min(bu[col], p["uv"][a])
        T = np.vstack([G, P])
        W = np.block([[p["Q"], p["S"].T], [p["S"], p["R"]]])
        H += T.T @ W @ T
        g += T.T @ (W @ np.concatenate([e, np.zeros(nv)]) + np.concatenate([p["q"], p["r"]]))
        c0 = p["c"] + p["Dx"] @ e
        rows.append(p["Dx"] @ G + p["Dv"] @ P)
        lo.append(lbc - c0)
        hi.append(ubc - c0)
        G, e = p["A"] @ G + p["B"] @ P, p["A"] @ e + p["b"]
        rows.append(G[fin])
        lo.append(xlb - (p["xf"] + e[fin]))
        hi.append(xub - (p["xf"] + e[fin]))
    H += G.T @ QN @ G
    g += G.T @ (QN @ e + qN)
    clip = lambda v: np.clip(v, -INFB, INFB)  # noqa: E731
    return (H, g, np.vstack(rows), clip(np.concatenate([bl, np.concatenate(lo)])),
            clip(np.concatenate([bu, np.concatenate(hi)])))


# (N, nx, nxd, nu, ns, nc, nf, blocks): the odd leftovers of gemm_acc's row and column blocks
# (8, 4, 2, 1 rows; 4, 2, 1 columns) through the state and input counts, blocks of one stage
# and longer ones, no path rows or no bounded states, and the chain twin's size
SHAPES = [(3, 1, 1, 1, 0, 1, 1, (1, 2)), (4, 2, 1, 1, 1, 2, 1, (1, 1, 2)),
          (5, 3, 2, 1, 1, 0, 2, (2, 3)), (6, 4, 4, 1, 0, 2, 0, (1, 1, 1, 1, 2)),
          (6, 5, 4, 1, 1, 2, 2, (1, 1, 2, 2)), (7, 6, 5, 1, 2, 3, 2, (1, 2, 4)),
          (5, 7, 7, 2, 1, 1, 3, (1, 1, 1, 1, 1)), (8, 8, 6, 2, 2, 4, 4, (1, 1, 2, 4)),
          (9, 9, 7, 2, 1, 3, 2, (1, 2, 2, 4)), (10, 10, 8, 2, 2, 4, 4, (1, 1, 1, 1, 2, 4)),
          (6, 11, 9, 2, 0, 2, 3, (1, 1, 1, 1, 1, 1)), (7, 12, 10, 2, 1, 4, 4, (1, 2, 4)),
          (12, 13, 10, 3, 1, 5, 3, (1, 1, 1, 1, 2, 2, 4)), (5, 13, 13, 3, 0, 0, 0, (2, 3)),
          (6, 36, 34, 2, 1, 2, 4, (1, 1, 2, 2)),
          # the small-state path (nx <= 4, nu <= 4): several inputs, with and without the
          # augmented state, slacks and path rows, one input with slacks (H's slack means
          # alone), and the 2-D benchmark's layout (N = 40 unit blocks, one bounded state)
          (6, 4, 3, 2, 1, 2, 2, (1, 2, 3)), (5, 3, 3, 3, 0, 1, 1, (1, 1, 1, 2)),
          (7, 4, 3, 1, 1, 2, 2, (1, 2, 4)), (5, 3, 3, 1, 2, 0, 3, (1, 1, 1, 2)),
          (4, 2, 2, 4, 1, 0, 1, (1, 1, 2)), (40, 4, 4, 1, 0, 0, 1, (1,) * 40)]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: "N{}-nx{}-nxd{}-nu{}-ns{}-nc{}-nf{}".format(
    *s[:7]))
def test_the_c_condensing_equals_a_dense_numpy_condensing(shape):
    N, nx, nxd, nu, ns, nc, nf, blocks = shape
    rng = np.random.default_rng(nx * 100 + nxd)
    ublk = np.repeat(np.arange(len(blocks)), blocks)
    assert len(ublk) == N
    nv, n_in = nu + ns, len(blocks) * nu
    # slack blocks: two stages each (coarser than the input blocks where those are single)
    sblk = np.arange(N) // 2
    scol = n_in + sblk * ns
    nV = n_in + (sblk[-1] + 1) * ns
    fin = np.sort(rng.choice(nx, nf, replace=False)).astype(int)
    nrow = N * (nc + nf)
    bounds = (rng.standard_normal(nc) - 2.0, rng.standard_normal(nc) + 2.0,
              -3.0 - rng.random(nf), 3.0 + rng.random(nf))
    bounds[1][:1] = np.inf  # an unbounded row: clipped to 1e30
    for couple_q, s_dyn, dx_edges, checker in (
            (False, False, True, False), (True, True, False, False), (False, True, False, True),
            (True, False, True, True), (False, False, False, True),
            (False, False, True, "almost")):
        stages, parts, QN, qN = _problem(rng, N, nx, nxd, nu, ns, nc, nf, blocks, couple_q,
                                         s_dyn, dx_edges, checker)
        term = np.concatenate([QN.ravel(order="F"), qN])
        z = rng.standard_normal(2 * nx + 5)
        z[rng.random(z.size) < 0.3] = 0.0
        lamidx = rng.integers(-1, z.size, nV + nrow).astype(np.intc)
        H, g, A = np.zeros(nV * nV), np.zeros(nV), np.zeros(nrow * nV)
        bu, bl, sense = np.zeros(nV + nrow), np.zeros(nV + nrow), np.zeros(nV + nrow, np.intc)
        cq = CondensedQP((N, nx, nv, nu, nc, nf, nV, nrow), ublk, scol, fin, lamidx, stages,
                         term, z, bounds, nx + 5, 0, H, g, A, bu, bl, sense,
                         nx_dynamic=None if nxd == nx else nxd)
        for buf in cq._keep[11:17]:  # the work buffers: nothing unwritten may be read
            buf[:] = np.nan
        assert cq() == 0
        ref = _reference(parts, QN, qN, z[nx + 5:2 * nx + 5] - z[:nx], ublk, scol, nu, ns, nV,
                         fin, bounds)
        what = f"couple_q={couple_q} s_dyn={s_dyn} dx_edges={dx_edges} checker={checker}"
        Hm = H.reshape(nV, nV)
        np.testing.assert_array_equal(Hm, Hm.T, err_msg=what)
        for name, got, want in (("H", Hm, ref[0]), ("g", g, ref[1]),
                                ("A", A.reshape(nrow, nV), ref[2]), ("bl", bl, ref[3]),
                                ("bu", bu, ref[4])):
            scale = 1.0 + np.abs(want[np.abs(want) < INFB]).max(initial=0.0)
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * scale,
                                       err_msg=f"{name}, {what}")
        lam = np.where(lamidx >= 0, z[lamidx], 0.0)
        np.testing.assert_array_equal(sense, np.where(lam > 0, 1, np.where(lam < 0, 3, 0)))


def test_input_blocks_that_go_back_are_refused():
    N, nx, nu = 3, 2, 1
    stages = np.zeros((stage_layout(nx, nu, 0, 0), N), order="F")
    with pytest.raises(ControllerError, match="input_block must not decrease"):
        CondensedQP((N, nx, nu, nu, 0, 0, 2, 0), [0, 1, 0], [2, 2, 2], [], np.zeros(2, np.intc),
                    stages, np.zeros(nx * nx + nx), np.zeros(2 * nx), (np.zeros(0),) * 4, nx, 0,
                    np.zeros(4), np.zeros(2), np.zeros(0), np.zeros(2), np.zeros(2),
                    np.zeros(2, np.intc))
