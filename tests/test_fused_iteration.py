"""The blocked path's RTI iteration as one C call (mpc.nmpc.condensing.FusedIteration) against the
same compiled functions called one by one from Python (the runtime's other path): bit-identical
closed loops on the 2-D benchmark and on the shipyard gantry (lane-mapped linearisation, stage
QP blocks, slacks, the augmented previous input), failures inside the call counted as the
one-by-one path counts them, and the bindings' checks (mpc.nmpc.condensing.CompiledCall,
crane_pin.symbolic.codegen.library_of)."""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest

from crane_pin.exceptions import ControllerError
from crane_pin.symbolic.codegen import compile_function, library_of
from mpc import NMPC
from mpc.crane import planar as crane2d
from mpc.nmpc.condensing import CompiledCall

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the fused call is C")


def _controller(fused: bool) -> NMPC:
    ctl = NMPC(crane2d.problem(), ref=crane2d.REFERENCE)
    rt = ctl.backend._rt
    assert rt.path == "c" and rt._cqp is not None  # the C condensing, DAQP's C API
    assert rt._fused_calls is not None  # every function of the iteration compiled
    if not fused:
        rt._fused_calls = None
    return ctl


def _closed_loop(ctl: NMPC, steps: int, nan_at: int | None = None) -> np.ndarray:
    plant = crane2d.plant()
    x, out = np.zeros(4), []
    for k in range(steps):
        forecast = crane2d.forecast(k * 0.1)
        if k == nan_at:
            forecast = np.full_like(forecast, np.nan)
        u = ctl.solve(x, forecast)
        x = plant(x, u, k * 0.1).full().ravel()
        out.append(np.r_[u, x])
    return np.array(out)


def test_the_fused_iteration_repeats_the_calls_one_by_one_bit_for_bit():
    fused, apart = _controller(True), _controller(False)
    a, b = _closed_loop(fused, 60), _closed_loop(apart, 60)
    assert fused.backend._rt._fused is not None and apart.backend._rt._fused is None
    np.testing.assert_array_equal(a, b)
    assert fused.stats.fallbacks == apart.stats.fallbacks == 0
    assert a[-1, 1] > 7.0  # the trolley most of the way to its target at 10 m: a real run


def test_a_failed_qp_inside_the_fused_call_is_a_counted_fallback_as_one_by_one():
    # a NaN wind forecast makes the stage data NaN: the Hessian's factorisation fails in the
    # C step, the iteration returns False and the NMPC applies its previous plan
    runs = {}
    for fused in (True, False):
        ctl = _controller(fused)
        runs[fused] = _closed_loop(ctl, 12, nan_at=8)
        assert ctl.stats.fallbacks == 1 and ctl.fallback_reasons == {"qp_failed": 1}
        statuses = [r.status for r in ctl.stats.records]
        assert statuses[8] == "qp_failed" and set(statuses[9:]) == {"rti"}  # and recovers
    np.testing.assert_array_equal(runs[True], runs[False])


def test_the_shipyard_gantry_fused_iteration_equals_the_calls_one_by_one():
    from crane_pin.model import load
    from crane_pin.simulation import simulate
    from crane_pin.wind import ConstantWind
    from mpc.crane.controller import CraneMPC

    crane = load("shipyard_gantry")
    runs = []
    for fused in (True, False):
        ctrl = CraneMPC(crane, [10.0, 0.0], forecast="persistence", max_wall_ms=np.inf)
        rt = ctrl.nmpc.backend._rt
        assert rt._fused_calls is not None and len(rt._fused_calls[0]) == 1  # linearisation
        if not fused:
            rt._fused_calls = None
        res = simulate(crane, ctrl, ConstantWind(12.0), duration=2.0)
        assert ctrl.nmpc.stats.fallbacks == 0
        runs.append(np.c_[res.q, res.v, res.u])
        assert np.abs(res.u).max() > 1e3  # drive forces [N] of a real move, not a standstill
    np.testing.assert_array_equal(runs[0], runs[1])


def test_compiled_call_binds_only_known_libraries_and_fitting_arrays():
    x = ca.SX.sym("x", 3)
    f = ca.Function("fused_test_double", [x], [2 * x])
    assert library_of(f) is None  # CasADi's virtual machine: no C entry to call
    with pytest.raises(ControllerError, match="not a compiled function"):
        CompiledCall(f, [np.zeros(3)], [np.zeros(3)])
    g = compile_function(f)
    assert library_of(g) is not None and library_of(g).exists()
    with pytest.raises(ControllerError, match="output 0: 3 contiguous float64"):
        CompiledCall(g, [np.zeros(3)], [np.zeros(4)])
    with pytest.raises(ControllerError, match="1 inputs and 1 outputs"):
        CompiledCall(g, [], [np.zeros(3)])
    CompiledCall(g, [np.arange(3.0)], [np.zeros(3)])  # fits
