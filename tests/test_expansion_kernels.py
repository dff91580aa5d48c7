"""The C expansion and KKT check (``mpc_expand``, ``mpc_kkt`` of :mod:`mpc.nmpc.condensing`)
against a NumPy reference on random problems whose sizes reach every block of the vector
kernels: state rows in blocks of 8, 4, 2 and 1 (nx = 1 .. 13 and 38), general rows four at a
time and the rest one by one (nrow = 0 .. 11), dot products with 0 .. 3 tail entries (nV mod 4),
and a NaN anywhere in the answer, the iterate or a multiplier (it must make the check fail)."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.nmpc.condensing import ExpandedStep, KKTCheck, daqp_library


def _problem(rng: np.random.Generator, N: int, nx: int, nu: int, ns: int, nrow: int,
             extra: int, order_kind: str = "permuted") -> dict:
    """A random expansion problem: N stages, nx states, nu inputs and ns slacks per stage,
    every second stage sharing its input block with the one before (move blocking); the
    trajectory's indices in w permuted, one run from w's third entry, or all of w in order
    (``order_kind``: the C's scattered loop, its run loop with w's other entries copied, and
    without)."""
    nv = nu + ns
    ublk = np.arange(N) // 2
    nV = (ublk[-1] + 1) * nu + N * ns + extra
    scol = (ublk[-1] + 1) * nu + ns * np.arange(N)
    n_order = N * (nx + nv) + nx
    nw = n_order + (0 if order_kind == "whole" else 3)  # entries the expansion leaves alone
    order = {"permuted": rng.permutation(nw)[:n_order], "run": 2 + np.arange(n_order),
             "whole": np.arange(n_order)}[order_kind]
    nlam = nw + nrow + 5
    npair = nV + nrow
    dst = nw + rng.permutation(nlam)[:npair]
    src = rng.permutation(nV + nrow)
    lay = nx * nx + nx * nv + nx
    stages = np.asfortranarray(rng.normal(size=(lay + 2, N)))
    z = rng.normal(size=nw + nx + 4)
    M = rng.normal(size=(nV, nV))
    lam = rng.normal(size=nV + nrow) * (rng.random(nV + nrow) < 0.4)
    x = rng.normal(size=nV)
    return dict(dims=(N, nx, nv, nu, nV, nrow), ublk=ublk, scol=scol, order=order, dst=dst,
                src=src, nw=nw, nlam=nlam, stages=stages, z=z, x0=nw + 2, H=M @ M.T,
                g=rng.normal(size=nV), A=rng.normal(size=(nrow, nV)),
                bu=rng.normal(size=nV + nrow) + 0.5, bl=rng.normal(size=nV + nrow) - 0.5,
                x=x, lam=lam)


def _reference(p: dict) -> np.ndarray:
    """[w+; lam; kkt; max|Δw|; prim] as ExpandedStep documents them."""
    N, nx, nv, nu, nV, nrow = p["dims"]
    z, order, st, x = p["z"], p["order"], p["stages"], p["x"]
    nw = p["nw"]
    out = np.zeros(nw + p["nlam"] + 3)
    out[:nw] = z[:nw]
    dx = z[p["x0"]:p["x0"] + nx] - z[order[:nx]]
    j = 0
    for k in range(N):
        A = st[:nx * nx, k].reshape(nx, nx, order="F")
        B = st[nx * nx:nx * nx + nx * nv, k].reshape(nx, nv, order="F")
        b = st[nx * nx + nx * nv:nx * nx + nx * nv + nx, k]
        v = np.concatenate([x[p["ublk"][k] * nu + np.arange(nu)],
                            x[p["scol"][k] + np.arange(nv - nu)]])
        out[order[j:j + nx]] = z[order[j:j + nx]] + dx
        out[order[j + nx:j + nx + nv]] = z[order[j + nx:j + nx + nv]] + v
        j += nx + nv
        dx = b + A @ dx + B @ v
    out[order[j:j + nx]] = z[order[j:j + nx]] + dx
    out[p["dst"]] = p["lam"][p["src"]]
    out[nw + p["nlam"]:] = _kkt(p)
    out[nw + p["nlam"] + 1] = np.max(np.abs(out[:nw] - z[:nw]))
    return out


def _kkt(p: dict) -> np.ndarray:
    """(kkt, 0, prim) of the QP answer."""
    nV = p["x"].size
    H, g, A, x, lam = p["H"], p["g"], p["A"], p["x"], p["lam"]
    stat = H @ x + g + lam[:nV] + A.T @ lam[nV:]
    ax = np.concatenate([x, A @ x])
    prim = max(0.0, np.max(p["bl"] - ax), np.max(ax - p["bu"]))
    return np.array([np.max(np.abs(stat)) / (1 + np.max(np.abs(g))), 0.0, prim])


def _expand(p: dict) -> np.ndarray:
    out = np.full(p["nw"] + p["nlam"] + 3, 7.0)
    step = ExpandedStep(p["dims"], p["ublk"], p["scol"], p["order"], p["dst"], p["src"],
                        p["nw"], p["nlam"], p["stages"], p["z"], p["x0"], p["H"].reshape(-1),
                        p["g"], p["A"].reshape(-1), p["bu"], p["bl"], p["x"], p["lam"], out)
    assert step() == 0
    return out


SIZES = [(nx, nrow, extra) for nx in (1, 2, 3, 4, 5, 7, 8, 10, 12, 13, 38)
         for nrow, extra in ((0, 0), (1, 1), (3, 2), (4, 3), (5, 0), (8, 1), (11, 2))]


@pytest.mark.parametrize("nx, nrow, extra", SIZES)
def test_expansion_matches_reference(nx: int, nrow: int, extra: int) -> None:
    rng = np.random.default_rng(1000 * nx + 10 * nrow + extra)
    p = _problem(rng, N=5, nx=nx, nu=2, ns=2, nrow=nrow, extra=extra)
    got, want = _expand(p), _reference(p)
    nw, nlam = p["nw"], p["nlam"]
    # the recursion's entries grow over the stages: relative to the largest of them
    np.testing.assert_allclose(got[:nw], want[:nw], rtol=0, atol=1e-12 * np.max(np.abs(want)))
    np.testing.assert_array_equal(got[nw:nw + nlam], want[nw:nw + nlam])
    np.testing.assert_allclose(got[nw + nlam:], want[nw + nlam:], rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("order_kind", ["run", "whole"])
@pytest.mark.parametrize("nx, nu, ns", [(4, 1, 0), (4, 2, 1), (10, 2, 2), (3, 1, 1)])
def test_expansion_run_matches_reference(order_kind: str, nx: int, nu: int, ns: int) -> None:
    """The C's loop for a trajectory stored in order in w (the transcriptions'), the 2-D
    crane's nx = 4, nu = 1 unrolled among them, bound violations on both sides."""
    rng = np.random.default_rng(10 * nx + nu + 100 * ns)
    p = _problem(rng, N=6, nx=nx, nu=nu, ns=ns, nrow=5, extra=1, order_kind=order_kind)
    p["bl"][0], p["bu"][1] = p["x"][0] + 2.0, p["x"][1] - 3.0
    got, want = _expand(p), _reference(p)
    nw, nlam = p["nw"], p["nlam"]
    assert want[nw + nlam + 2] >= 3.0
    np.testing.assert_allclose(got[:nw], want[:nw], rtol=0, atol=1e-12 * np.max(np.abs(want)))
    np.testing.assert_array_equal(got[nw:nw + nlam], want[nw:nw + nlam])
    np.testing.assert_allclose(got[nw + nlam:], want[nw + nlam:], rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("where", ["x", "lam_row", "lam_bound", "z"])
@pytest.mark.parametrize("nx, nrow, extra", [(10, 11, 2), (12, 8, 1), (5, 3, 3)])
def test_nan_fails_the_check(where: str, nx: int, nrow: int, extra: int) -> None:
    rng = np.random.default_rng(7)
    p = _problem(rng, N=4, nx=nx, nu=2, ns=2, nrow=nrow, extra=extra)
    nV = p["x"].size
    if where == "x":
        p["x"][nV // 2] = np.nan
    elif where == "lam_row":
        p["lam"][nV + nrow // 2] = np.nan
    elif where == "lam_bound":
        p["lam"][nV - 1] = np.nan
    else:
        p["z"][p["order"][len(p["order"]) // 2]] = np.nan
    out = _expand(p)
    kkt, dmax = out[p["nw"] + p["nlam"]:][:2]
    if where == "z":
        assert np.isnan(dmax) and np.isfinite(kkt)
    else:
        assert np.isnan(kkt)
        assert np.isnan(dmax) == (where == "x")


@pytest.mark.parametrize("nrow, extra", [(0, 0), (3, 1), (4, 2), (9, 3), (16, 0)])
def test_kkt_check_matches_reference(nrow: int, extra: int) -> None:
    lib = daqp_library()
    if lib is None:
        pytest.skip("no DAQP C library")
    rng = np.random.default_rng(nrow + 100 * extra)
    p = _problem(rng, N=3, nx=2, nu=2, ns=1, nrow=nrow, extra=extra)
    out = np.full(3, 5.0)
    assert KKTCheck(lib, p["H"].reshape(-1), p["g"], p["A"].reshape(-1), p["bu"], p["bl"],
                    p["x"], p["lam"], out)() == 0
    want = _kkt(p)
    np.testing.assert_allclose(out[[0, 2]], want[[0, 2]], rtol=1e-11, atol=1e-13)
    assert out[1] == 5.0
    p["x"][1] = np.nan
    KKTCheck(lib, p["H"].reshape(-1), p["g"], p["A"].reshape(-1), p["bu"], p["bl"], p["x"],
             p["lam"], out)()
    assert np.isnan(out[0])


def test_a_single_nan_in_any_lane_fails_the_check() -> None:
    """A NaN in one entry of the stationarity residual (a bound's multiplier) or of Δw (an entry
    of w) whichever vector lane or tail it falls in."""
    rng = np.random.default_rng(11)
    p = _problem(rng, N=3, nx=5, nu=2, ns=2, nrow=4, extra=3)
    nV, nw, nlam = p["x"].size, p["nw"], p["nlam"]
    for i in range(nV):
        q = dict(p, lam=p["lam"].copy())
        q["lam"][i] = np.nan
        kkt, dmax = _expand(q)[nw + nlam:][:2]
        assert np.isnan(kkt) and np.isfinite(dmax), i
    for i in range(nw):
        q = dict(p, z=p["z"].copy())
        q["z"][i] = np.nan
        kkt, dmax = _expand(q)[nw + nlam:][:2]
        assert np.isnan(dmax) and np.isfinite(kkt), i
