"""Lane-parallel maps (crane_pin.symbolic.lanes): equal to CasADi's map on every operation,
every count of columns and absent arguments; refused where there is no lane form."""

from __future__ import annotations

import ctypes
import shutil

import casadi as ca
import numpy as np
import pytest

from crane_pin.exceptions import SymbolicError
from crane_pin.symbolic.codegen import compile_function
from crane_pin.symbolic.lanes import compile_lane_map, lane_map_source
from mpc.nmpc.rti import FLAGS

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

#: Without fused multiply-adds the compiled lanes do the virtual machine's IEEE operations in its
#: order: the results must be equal bit for bit.
PLAIN = tuple(f for f in FLAGS if f != "-mfma")


def _every_operation() -> ca.Function:
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    a, b, c = x[0], x[1], x[2]
    d, e = y[0], y[1]
    out = [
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
    X, Y = rng.normal(size=(3, N)), rng.normal(size=(2, N))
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
    want = [np.array(v) for v in compile_function(f.map(N), flags=PLAIN)(X, np.zeros((2, N)))]
    from crane_pin.symbolic.codegen import compile_source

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
