"""The move-blocked path's expansion in C (mpc.nmpc.condensing.ExpandedStep, the default there)
against the CasADi ``post`` function it replaces (``StructuredSQP(expansion="casadi")``): the
same ``w+``, multipliers, KKT residual, max|Δw| and primal violation on the QPs of closed loops of
the shipyard gantry and the 8-link chain's full twin, also for answers that are not optimal
(violated bounds, a non-zero residual); a NaN answer fails.

The reference is CasADi's SX/MX evaluation of the expansion and KKT check (the code the C
replaces, built from the transcription), not the C under test.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from crane_pin.exceptions import ControllerError
from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.wind import ConstantWind
from mpc import NMPC, OCP
from mpc.crane import planar as crane2d
from mpc.crane.controller import CraneMPC
from mpc.nmpc.condensing import ExpandedStep
from mpc.nmpc.rti import StructuredSQP

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="the blocked condensing and its expansion are C")


def _compare_on_the_closed_loop(name: str, model: str, opts: dict, duration: float) -> int:
    """Run a closed loop; at each iteration put the C path's QP and answer (and a perturbed
    answer) through the CasADi post of the same problem; the number of comparisons."""
    crane = load(name)
    ctrl = CraneMPC(crane, (10.0, 0.0), forecast="persistence", model=model,
                    max_wall_ms=np.inf, nmpc_options=opts)
    b = ctrl.nmpc.backend
    rt = b._rt
    assert b.expansion == "c" and isinstance(rt._post, ExpandedStep)
    ref = StructuredSQP(b.tr, blocks=b.blocks, slack_blocks=b.slack_blocks,
                        linearize=b.linearize, expansion="casadi",
                        compile=opts.get("compile_stage"))._rt
    rng = np.random.default_rng(3)
    iterate, seen = rt.iterate, []

    def check() -> None:
        ref._post()
        scale = np.maximum(1.0, np.abs(ref.out))
        np.testing.assert_allclose(rt.out / scale, ref.out / scale, rtol=0, atol=1e-12)

    def spied() -> bool:
        ok = iterate()
        assert ok
        ref.z[:], ref.L[:] = rt.z, rt.L
        ref._data()
        assert ref._condense() == 0
        for key in ("H", "g", "A", "bu", "bl"):
            np.testing.assert_array_equal(getattr(ref, key), getattr(rt, key))
        ref.x[:], ref.lam[:] = rt.x, rt.lam
        check()
        # an answer that is not optimal: violated bounds and rows, a KKT residual
        saved = rt.out.copy(), rt.x.copy(), rt.lam.copy()
        rt.x[:] = ref.x[:] = rt.x + rng.standard_normal(rt.x.size)
        rt.lam[:] = ref.lam[:] = rt.lam + rng.standard_normal(rt.lam.size)
        rt._post()
        assert rt.out[-1] > 0 and rt.out[-3] > 1e-3
        check()
        rt.out[:], rt.x[:], rt.lam[:] = saved
        seen.append(1)
        return ok

    rt.iterate = spied
    simulate(crane, ctrl, ConstantWind(12.0), duration=duration, integrator="rk4")
    return len(seen)


def test_the_c_expansion_equals_the_casadi_post_on_the_shipyard_gantry():
    assert _compare_on_the_closed_loop("shipyard_gantry", "auto", {}, 1.0) >= 10


def test_the_c_expansion_equals_the_casadi_post_on_the_chain_twin():
    # uncompiled (no gcc in the test), a short cold start: the test is about the expansion
    n = _compare_on_the_closed_loop("shipyard_gantry_chain", "twin",
                                    {"compile_stage": False, "cold_iterations": 2}, 0.3)
    assert n >= 4


def test_a_nan_answer_fails_and_bad_expansion_options_are_refused():
    base = crane2d.problem()
    ocp = OCP(base.dynamics, N=10, dt=0.1, Q=np.diag(base.Q), Q_N=np.diag(base.Q_N), R=0.1,
              x_lb=base.x_lb, x_ub=base.x_ub, u_lb=-1.0, u_ub=1.0)
    ctl = NMPC(ocp, "sqp-rti", move_blocking=(1, 1, 2, 2, 4), compile_stage=False)
    rt = ctl.backend._rt
    ctl.solve(np.zeros(4), crane2d.forecast(0.0, 10), ref=crane2d.REFERENCE)
    rt.x[0] = np.nan
    rt._post()
    assert np.isnan(rt.out[-3]) and np.isnan(rt.out[-2])  # kkt, max|Δw|: the step fails
    tr = ctl.tr
    with pytest.raises(ControllerError, match="expansion must be"):
        StructuredSQP(tr, blocks=(1, 1, 2, 2, 4), expansion="numpy")
    with pytest.raises(ControllerError, match="needs move blocking"):
        StructuredSQP(tr, condensing="full", expansion="c")
