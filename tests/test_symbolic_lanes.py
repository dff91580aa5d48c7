"""Lane-parallel maps (crane_pin.symbolic.lanes): equal to CasADi's map on every operation,
every count of columns and absent arguments; refused where there is no lane form."""

from __future__ import annotations

import ctypes
import logging
import mmap
import shutil

import casadi as ca
import numpy as np
import pytest

from crane_pin.exceptions import SymbolicError
from crane_pin.symbolic.codegen import compile_function, compile_source
from crane_pin.symbolic.lanes import compile_lane_map, lane_map_source, vector_math_available
from mpc.nmpc.rti import FLAGS

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

#: Without fused multiply-adds the compiled lanes do the virtual machine's IEEE operations in its
#: order: the results must be equal bit for bit.
PLAIN = tuple(f for f in FLAGS if f != "-mfma")


def _every_operation() -> ca.Function:
    # inputs of 6 and 5 numbers: moved four at a time and one by one
    x, y = ca.SX.sym("x", 6), ca.SX.sym("y", 5)
    a, b, c = x[0], x[1], x[2]
    d, e = y[0], y[1]
    out = [x[3] * y[2] + x[4] - y[3] / x[5] + y[4],
        a + b, a - d, a * b, a / d, -c, 2 * a, a ** 2, 1 / b, ca.logic_not(c), ca.sign(c),
        ca.if_else(a < b, c, 0), ca.logic_and(a, d), ca.logic_or(c, e),
        a < b, a <= d, a == c, a != e,
        ca.sin(a), ca.cos(b), ca.tan(a), ca.asin(ca.tanh(a)), ca.acos(ca.tanh(b)),
        ca.atan(c), ca.sinh(a), ca.cosh(b), ca.tanh(c), ca.asinh(a), ca.acosh(1 + b ** 2),
        ca.atanh(ca.tanh(d)), ca.exp(a), ca.log(ca.fabs(b) + 1), ca.expm1(c), ca.log1p(b ** 2),
        ca.erf(a), ca.floor(3 * a), ca.ceil(3 * b), ca.fabs(c), ca.sqrt(ca.fabs(a)),
        ca.power(ca.fabs(a) + 1, b), ca.constpow(ca.fabs(b) + 1, 2.5), ca.atan2(a, b),
        ca.fmin(a, d), ca.fmax(b, e), ca.fmod(a, d), ca.hypot(a, b), ca.copysign(a, e),
        a + np.inf, b * np.nan, a * 0.1 + 1e-300, ca.fmin(a, -a), ca.fmax(-a, a),
        ca.fmin(a, b), ca.fmax(b, a),
    ]
    return ca.Function("every_op", [x, y], [ca.vertcat(*out[:25]), ca.vertcat(*out[25:])],
                       ["x", "y"], ["first", "rest"])


def _columns(N: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Random columns, the first ones with signed zeros, NaN, infinities and equal arguments
    (x = (a, b, c)): where fmin / fmax, comparisons and the functions' edges differ."""
    rng = np.random.default_rng(seed)
    X, Y = rng.normal(size=(6, N)), rng.normal(size=(5, N))
    edges = [{0: -0.0, 1: 0.0}, {0: np.nan}, {1: np.nan}, {0: np.inf, 1: np.inf},
             {0: 0.0, 1: -0.0, 2: np.nan}, {1: "a"}, {2: -np.inf}, {0: -np.inf, 1: -0.0}]
    for k, edge in zip(range(N), edges):
        for row, value in edge.items():
            X[row, k] = X[0, k] if value == "a" else value
    return X, Y


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit (the sign of a zero included), NaN where NaN (of any payload)."""
    nan = np.isnan(a)
    return np.array_equal(nan, np.isnan(b)) and np.array_equal(
        a[~nan].view(np.int64), b[~nan].view(np.int64))


@pytest.mark.parametrize("N", [1, 3, 4, 5, 9])
def test_every_operation_equals_casadis_compiled_map_bit_for_bit(N):
    # the code the lanes replace: CasADi's map compiled with the same flags (its virtual machine
    # differs in the sign of fmin(-0, +0), which C leaves open; glibc's fmin gives +0)
    f = _every_operation()
    X, Y = _columns(N)
    lanes = compile_lane_map(f, N, PLAIN)
    want = compile_function(f.map(N), flags=PLAIN)(X, Y)
    got = lanes(X, Y)
    for w, g in zip(want, got):
        w, g = np.array(w), np.array(g)
        assert w.shape == g.shape
        assert _same(w, g), np.argwhere(~((w == g) | (np.isnan(w) & np.isnan(g))))


def test_with_fused_multiply_adds_within_rounding():
    f = _every_operation()
    X, Y = _columns(7, seed=1)
    X, Y = np.nan_to_num(X, posinf=2.0, neginf=-2.0), Y
    for w, g in zip(f.map(7)(X, Y), compile_lane_map(f, 7, FLAGS)(X, Y)):
        w, g = np.array(w), np.array(g)
        finite = np.isfinite(w)
        assert np.array_equal(finite, np.isfinite(g))
        assert np.allclose(g[finite], w[finite], rtol=1e-14, atol=1e-300)


@pytest.mark.skipif(not vector_math_available(PLAIN),
                    reason="needs AVX2 and glibc's vector math library (glibc >= 2.35)")
@pytest.mark.parametrize("N", [3, 8])
def test_with_the_vector_math_library_within_rounding(N):
    f = _every_operation()
    X, Y = _columns(N, seed=2)
    got = compile_lane_map(f, N, PLAIN, vector_math=True)(X, Y)
    for w, g in zip(f.map(N)(X, Y), got):
        w, g = np.array(w), np.array(g)
        assert np.array_equal(np.isnan(w), np.isnan(g))
        finite = np.isfinite(w)
        assert np.array_equal(g[~finite & ~np.isnan(w)], w[~finite & ~np.isnan(w)])
        # a few units in the last place per function; atanh(tanh(d)) at |d| ~ 1.7 magnifies
        # tanh's ~8x
        assert np.allclose(g[finite], w[finite], rtol=1e-14, atol=1e-300)


def test_absent_arguments_are_zero_and_absent_results_are_not_written():
    f = _every_operation()
    N = 6
    lanes = compile_lane_map(f, N, PLAIN)
    X, _ = _columns(N)
    want = [np.array(v) for v in compile_function(f.map(N), flags=PLAIN)(X, np.zeros((5, N)))]

    name = f"lanes{N}_{f.name()}"
    lib = ctypes.CDLL(str(compile_source(name, lane_map_source(f, N, name),
                                         flags=(*PLAIN, "-fno-math-errno"))))
    call = getattr(lib, name)
    dp = ctypes.POINTER(ctypes.c_double)
    x = np.asfortranarray(X).ravel(order="F")
    rest = np.full(want[1].size, -7.0)
    arg = (dp * 2)(x.ctypes.data_as(dp), None)
    res = (dp * 2)(None, rest.ctypes.data_as(dp))
    assert call(arg, res, None, None, 0) == 0
    assert _same(rest.reshape(want[1].shape, order="F"), want[1])
    assert lanes.size_out(0) == (25, N) and lanes.name_in(1) == "y"


def test_the_last_columns_are_read_and_written_within_their_arrays():
    """The arrays end right before a page that must not be touched: a read or write past the
    last column (the unused lanes of the last group of N = 5, a four-wide move at a column's
    end) kills the forked child, and the test fails."""
    from forked import fork_map

    f, N = _every_operation(), 5
    X, Y = _columns(N, seed=4)
    name = f"lanes{N}_{f.name()}"
    source = lane_map_source(f, N, name)

    def case(_: int) -> list[np.ndarray]:
        libc, page = ctypes.CDLL(None), mmap.PAGESIZE
        keep = []

        def guarded(n: int) -> np.ndarray:  # n doubles ending where a PROT_NONE page starts
            total = (n * 8 // page + 2) * page
            buf = mmap.mmap(-1, total)
            base = ctypes.addressof(ctypes.c_char.from_buffer(buf))
            assert libc.mprotect(ctypes.c_void_p(base + total - page), page, 0) == 0
            keep.append(buf)
            return np.ctypeslib.as_array(
                (ctypes.c_double * n).from_address(base + total - page - 8 * n))

        lib = ctypes.CDLL(str(compile_source(name, source, flags=(*PLAIN, "-fno-math-errno"))))
        args = [guarded(M.size) for M in (X, Y)]
        for a, M in zip(args, (X, Y)):
            a[:] = M.ravel(order="F")
        res = [guarded(f.nnz_out(i) * N) for i in range(f.n_out())]
        dp = ctypes.POINTER(ctypes.c_double)
        assert getattr(lib, name)((dp * 2)(*(a.ctypes.data_as(dp) for a in args)),
                                  (dp * 2)(*(r.ctypes.data_as(dp) for r in res)),
                                  None, None, 0) == 0
        return [r.copy() for r in res]

    [got] = fork_map(case, [0], workers=1)
    want = compile_function(f.map(N), flags=PLAIN)(X, Y)
    for w, g in zip(want, got):
        w = np.array(w)
        assert _same(g.reshape(w.shape, order="F"), w)


def test_a_stage_without_a_lane_form_falls_back_to_casadis_map(caplog):
    from mpc.nmpc import rti

    x = ca.SX.sym("x", 2)
    y = ca.remainder(x, 0.3)
    for _ in range(20):  # enough work per number for lanes to pay (lanes_pay)
        y = ca.sin(y) * y + x
    stage = ca.Function("odd_stage", [x], [y])
    with caplog.at_level(logging.INFO, logger="mpc.nmpc.rti"):
        fn = rti._compiled_map(stage.map(8), True, stage.n_instructions(), 8, stage=stage)
    assert not fn.name().startswith("lanes")
    assert "REMAINDER" in caplog.text and "one stage at a time" in caplog.text
    X = np.linspace(-1, 1, 16).reshape(2, 8)
    assert np.allclose(np.array(fn(X)), np.array(stage.map(8)(X)), rtol=1e-15, atol=0)


def test_lanes_pay_for_much_work_per_number_only():
    from crane_pin.symbolic.lanes import LANE_MIN_INSTRUCTIONS_PER_NUMBER, lanes_pay

    x = ca.SX.sym("x", 4)
    copy = ca.Function("copy", [x], [2 * x])
    y = x
    for _ in range(LANE_MIN_INSTRUCTIONS_PER_NUMBER * 8):
        y = ca.sin(y) * y + 1
    work = ca.Function("work", [x], [y])
    assert not lanes_pay(copy) and lanes_pay(work)


def test_a_cranes_stage_maps_equal_casadis_map():
    """The 4-rope block's NMPC (reduced model with twist): its stage linearisation and stage QP
    blocks, compiled in lanes, against CasADi's map of the same stage in its virtual machine."""
    from crane_pin.model import load
    from mpc.crane.controller import CraneMPC
    from mpc.nmpc.rti import LANE_MAP

    mpc = CraneMPC(load("shipyard_gantry_4rope"), [10.0, 0.0], forecast="persistence")
    sqp, ocp = mpc.nmpc.backend, mpc.ocp
    tr, N = sqp.tr, ocp.N
    lin = sqp._lin_direct[0]
    if LANE_MAP:
        assert lin.name().startswith("lanes")
    z, p = ca.SX.sym("z", tr.nz), ca.SX.sym("p", ocp.np)
    stage = ca.Function("stage", [z, p], [tr.stage_linearisation()(
        z[:ocp.nx], z[tr.nxa:tr.nxa + ocp.nu], p)])
    rng = np.random.default_rng(3)
    Z = rng.normal(size=(tr.nz, N)) * 0.2
    P = rng.normal(size=(ocp.np, N)) * 10
    want, got = np.array(stage.map(N)(Z, P)), np.array(lin(Z, P))
    assert np.isfinite(got).all()
    # fused multiply-adds (CasADi's own compiled map is 8e-15 off its virtual machine here)
    assert np.allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())


def test_what_has_no_lane_form_is_refused_with_its_name():
    x = ca.SX.sym("x", 2)
    with pytest.raises(SymbolicError, match="ERFINV"):
        lane_map_source(ca.Function("g", [x], [ca.erfinv(x)]), 4, "g4")
    with pytest.raises(SymbolicError, match="dense column"):
        m = ca.SX.sym("m", 2, 2)
        lane_map_source(ca.Function("g", [m], [2 * m[0, 1]]), 4, "g4")
    xm = ca.MX.sym("x", 2)
    with pytest.raises(SymbolicError, match="SX function"):
        lane_map_source(ca.Function("g", [xm], [2 * xm]), 4, "g4")
    with pytest.raises(SymbolicError, match="N must be"):
        lane_map_source(ca.Function("g", [x], [2 * x]), 0, "g0")
