"""Row screening of DAQP's C path (mpc.nmpc.condensing.DaqpWorkspace.screen_reach): DAQP solves
on the general rows that could be active and checks the others at the answer, so the answers are
those of the full QP. The references are the Python ``daqp`` package on the full QP and a
workspace that screens nothing, not the code under test.
"""

from __future__ import annotations

import shutil

import daqp
import numpy as np
import pytest

from crane_pin.exceptions import ControllerError
from mpc import NMPC, OCP
from mpc.crane import planar as crane2d
from mpc.nmpc import condensing

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="DAQP's C path is compiled C")


class _Sequence:
    """A workspace on its own copies of a QP ``min 1/2 x'Hx + f'x, bl <= [x; Ax] <= bu`` whose
    gradient drifts from step to step, posed as the RTI poses it: in the step ``V = x - x_lin``
    from the last answer (the bounds shifted, infinite ones kept), warm started from the last
    answer's multipliers (as the condensing's shifted ones)."""

    def __init__(self, daqp_lib, H, A, bu, bl, reach: float, settings: dict | None = None) -> None:
        n, m = H.shape[0], bu.size
        self.H, self.A, self.bu0, self.bl0 = H, A, bu, bl
        self.f, self.bu, self.bl = np.zeros(n), bu.copy(), bl.copy()
        self.sense = np.zeros(m, np.intc)
        self.v, self.lam, self.x = np.zeros(n), np.zeros(m), np.zeros(n)
        self.ws = condensing.DaqpWorkspace(daqp_lib, H.copy(), self.f, A.copy(), self.bu, self.bl,
                                           self.sense, self.v, self.lam,
                                           condensing.daqp_settings(settings or {}),
                                           screen_reach=reach)

    def step(self, f: np.ndarray, optimal: bool = True) -> None:
        self.sense[:] = np.where(self.lam > 0, 1, np.where(self.lam < 0, 3, 0))
        at = np.r_[self.x, self.A @ self.x]
        self.f[:] = f + self.H @ self.x
        self.bu[:] = np.where(self.bu0 < 1e20, self.bu0 - at, self.bu0)
        self.bl[:] = np.where(self.bl0 > -1e20, self.bl0 - at, self.bl0)
        assert self.ws.step() == 0 and (self.ws.exitflag == 1 or not optimal)
        self.x = self.x + self.v


def _random_qp(seed: int, n: int = 10, mA: int = 60, equality: bool = True):
    rng = np.random.default_rng(seed)
    Mh = rng.standard_normal((n, n))
    H = Mh @ Mh.T + n * np.eye(n)
    A = rng.standard_normal((mA, n))
    upper = rng.uniform(0.5, 3.0, mA)
    lower = np.where(rng.random(mA) < 0.5, -rng.uniform(0.5, 3.0, mA), -1e30)  # some one-sided
    if equality:
        lower[7] = upper[7] = 0.4  # an equality row
    bu = np.r_[np.full(n, 2.0), upper]
    bl = np.r_[np.full(n, -2.0), lower]
    return rng, H, A, bu, bl


def test_screened_answers_are_the_full_qps_and_violated_rows_join(daqp_lib):
    rng, H, A, bu, bl = _random_qp(5)
    n, m = H.shape[0], bu.size
    screened = _Sequence(daqp_lib, H, A, bu, bl, condensing.SCREEN_REACH)
    full = _Sequence(daqp_lib, H, A, bu, bl, 0.0)
    f = np.zeros(n)
    kept, rounds, active = [], [], []
    for k in range(60):
        # a slow drift with jumps: rows far from their bounds at one step are active at another
        f = 0.8 * f + (25.0 if k % 10 == 0 else 2.0) * rng.standard_normal(n)
        screened.step(f)
        full.step(f)
        x_ref, _, flag, info = daqp.solve(H.copy(), f.copy(), A.copy(), bu.copy(), bl.copy())
        assert flag == 1
        for run in (screened, full):
            np.testing.assert_allclose(run.x, x_ref, rtol=0, atol=1e-9)
            np.testing.assert_allclose(run.lam, info["lam"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(screened.v, full.v, rtol=0, atol=1e-12)
        assert full.ws.kept_rows == m - n and full.ws.rounds == 1
        assert abs(A[7] @ screened.x - 0.4) < 1e-9  # the equality holds, kept on every step
        kept.append(screened.ws.kept_rows)
        rounds.append(screened.ws.rounds)
        active.append(np.count_nonzero(screened.lam[n:]))
    assert kept[0] == m - n  # the first step sets DAQP up on the full QP
    assert min(kept[1:]) < (m - n) / 2  # screening drops most rows on most steps ...
    assert max(rounds) >= 2  # ... and a dropped row that the answer violated joined
    assert max(active) >= 3
    assert max(rounds) <= condensing.SCREEN_ROUNDS + 1


def test_after_a_zero_step_only_violated_rows_join(daqp_lib):
    # a zero step (V = 0 with every bound slack) screens out every row without a warm start:
    # the next, large step's first solve has none, the violated ones join in later rounds
    rng, H, A, bu, bl = _random_qp(11, n=6, mA=40, equality=False)
    n = H.shape[0]
    run = _Sequence(daqp_lib, H, A, bu, bl, condensing.SCREEN_REACH)
    run.step(np.zeros(n))  # the setup, answer x = 0 (all bounds slack): |V_prev| = 0
    assert np.abs(run.x).max() < 1e-12
    f = 40.0 * rng.standard_normal(n)
    run.step(f)
    x_ref, _, flag, _ = daqp.solve(H.copy(), f, A.copy(), bu.copy(), bl.copy())
    np.testing.assert_allclose(run.x, x_ref, rtol=0, atol=1e-9)
    assert run.ws.rounds >= 2 and 0 < run.ws.kept_rows < A.shape[0]


def test_the_rounds_share_daqps_iteration_cap(daqp_lib):
    # a screened step stops where an unscreened one would: at iter_limit iterations in all
    rng, H, A, bu, bl = _random_qp(5)
    n = H.shape[0]
    for cap in (3, 6):
        run = _Sequence(daqp_lib, H, A, bu, bl, condensing.SCREEN_REACH, {"iter_limit": cap})
        f, capped = np.zeros(n), 0
        for k in range(60):
            f = 0.8 * f + (25.0 if k % 10 == 0 else 2.0) * rng.standard_normal(n)
            run.step(f, optimal=False)
            assert run.ws.iterations <= cap
            capped += run.ws.exitflag == -4
        assert capped >= 1  # the cap was reached, and said so


def test_screening_reads_the_callers_working_set_and_leaves_it(daqp_lib):
    # DAQP's own flags (an equality's IMMUTABLE) must not come back into the caller's sense:
    # a caller that keeps its sense for the next step would pin a row that has opened up
    rng = np.random.default_rng(1)
    n, mA = 4, 6
    Mh = rng.standard_normal((n, n))
    H, A = Mh @ Mh.T + n * np.eye(n), rng.standard_normal((mA, n))
    f = np.zeros(n)
    bu = np.r_[np.full(n, 5.0), np.full(mA, 3.0)]
    bl = -bu.copy()
    bu[n + 2] = bl[n + 2] = 0.4  # row 2 an equality, at first
    sense, x, lam = np.zeros(n + mA, np.intc), np.zeros(n), np.zeros(n + mA)
    ws = condensing.DaqpWorkspace(daqp_lib, H.copy(), f, A.copy(), bu, bl, sense, x, lam,
                                  condensing.daqp_settings({}))
    f[:] = rng.standard_normal(n)
    assert ws.step() == 0 and ws.step() == 0  # the setup, then a screened update
    assert not sense.any()
    bu[n + 2], bl[n + 2] = 3.0, -3.0  # the row opens up; the caller leaves its sense
    f[:] = [0.3, -0.2, 0.1, 0.0]
    assert ws.step() == 0
    x_ref = daqp.solve(H.copy(), f.copy(), A.copy(), bu.copy(), bl.copy())[0]
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12)


def test_reach_is_checked(daqp_lib, monkeypatch):
    rng, H, A, bu, bl = _random_qp(2, n=4, mA=8)
    run = _Sequence(daqp_lib, H, A, bu, bl, 1.0)
    for bad in (-1.0, np.inf, np.nan):
        with pytest.raises(ControllerError, match="screen_reach"):
            run.ws.screen_reach = bad
    base = crane2d.problem()
    ocp = OCP(base.dynamics, N=10, dt=0.1, Q=np.diag(base.Q), Q_N=np.diag(base.Q_N), R=0.1,
              x_lb=base.x_lb, x_ub=base.x_ub, u_lb=-1.0, u_ub=1.0)
    monkeypatch.setenv(condensing.DAQP_ENV, "c")
    with pytest.raises(ControllerError, match="screen_reach"):
        NMPC(ocp, "sqp-rti", solver_options={"screen_reach": "far"})
    # the Python daqp package ignores it (it gets every row), and refuses no screen_reach
    monkeypatch.setenv(condensing.DAQP_ENV, "python")
    NMPC(ocp, "sqp-rti", solver_options={"screen_reach": 0.0})


def test_the_2d_closed_loop_is_the_same_with_and_without_screening(monkeypatch, daqp_lib):
    base = crane2d.problem()
    ocp = OCP(base.dynamics, N=20, dt=0.1, Q=np.diag(base.Q), Q_N=np.diag(base.Q_N), R=0.1,
              x_lb=base.x_lb, x_ub=base.x_ub, u_lb=-1.0, u_ub=1.0)
    monkeypatch.setenv(condensing.DAQP_ENV, "c")
    runs, kept = {}, []
    for reach in (condensing.SCREEN_REACH, 0.0):
        ctl = NMPC(ocp, "sqp-rti", solver_options={"screen_reach": reach})
        plant = crane2d.plant()
        x, us = np.zeros(4), []
        for k in range(70):
            us.append(ctl.solve(x, crane2d.forecast(k * 0.1, 20), ref=crane2d.REFERENCE).copy())
            x = plant(x, us[-1], k * 0.1).full().ravel()
            if reach:
                kept.append(ctl.backend._rt.model.kept_rows)
        runs[reach] = np.array(us)
    # the speed rows are active through the move (kept from the warm start), dropped after it
    assert max(kept) == ctl.backend._rt.nA and min(kept) == 0
    np.testing.assert_allclose(runs[condensing.SCREEN_REACH], runs[0.0], rtol=0, atol=1e-12)
