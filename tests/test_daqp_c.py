"""DAQP through its C API (mpc.nmpc.condensing.DaqpWorkspace, the default of the NMPC's dense QPs)
against the Python daqp package (the earlier path, kept as the fallback): the same answers on the
2-D benchmark's and the shipyard gantry's QPs, the same closed loop, caps and failures counted on
both paths, the layout check's fallback, the settings it accepts and refuses.

The reference is the Python ``daqp`` package (another DAQP build, its own wrapper) and closed-form
answers, not the code under test.
"""

from __future__ import annotations

import shutil
import warnings

import daqp
import numpy as np
import pytest

from crane_pin.exceptions import ControllerError, SymbolicError
from mpc import NMPC, OCP
from mpc.crane import planar as crane2d
from mpc.nmpc import condensing, rti

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="DAQP's C path is compiled C")


def _crane_ocp(N: int) -> OCP:
    base = crane2d.problem()
    return OCP(base.dynamics, N=N, dt=0.1, Q=np.diag(base.Q), Q_N=np.diag(base.Q_N), R=0.1,
               x_lb=base.x_lb, x_ub=base.x_ub, u_lb=-1.0, u_ub=1.0)


def _closed_loop(ctl: NMPC, steps: int) -> np.ndarray:
    plant = crane2d.plant()
    x, us = np.zeros(4), []
    for k in range(steps):
        u = ctl.solve(x, crane2d.forecast(k * 0.1, ctl.problem.N), ref=crane2d.REFERENCE)
        us.append(u.copy())
        x = plant(x, u, k * 0.1).full().ravel()
    return np.array(us)


def _path_controller(monkeypatch, path: str, *args, **kw) -> NMPC:
    monkeypatch.setenv(condensing.DAQP_ENV, path)
    ctl = NMPC(*args, **kw)
    assert ctl.backend._rt.path == path
    return ctl


def _python_answer(rt, sense: np.ndarray):
    """The Python daqp package's answer to the QP in the runtime's buffers, warm started from
    ``sense``, on a fresh workspace and copies of the data."""
    model = daqp.Model()
    flag, _ = model.setup(rt.H.copy(), rt.g.copy(), rt.A.copy(), rt.bu.copy(), rt.bl.copy(),
                          sense.copy())
    assert flag >= 0
    x, _, flag, info = model.solve()
    return x, info["lam"], flag


def _compare_step(rt) -> None:
    """The C step on the runtime's QP (data already evaluated) against the Python package."""
    if rt._cqp is not None:
        assert rt._cqp() == 0  # the C step condenses again: the same numbers
    else:
        np.copyto(rt.sense, rt.sense_f, casting="unsafe")
    warm = rt.sense.copy()
    x_py, lam_py, flag_py = _python_answer(rt, warm)
    rt.new_qp()
    rt._new_model()
    assert rt.model.step() == 0
    assert rt.model.exitflag == flag_py == 1
    assert np.abs(rt.lam).max() > 0  # an active set: the multipliers are compared too
    np.testing.assert_allclose(rt.x, x_py, rtol=0, atol=1e-9 * (1 + np.abs(x_py).max()))
    np.testing.assert_allclose(rt.lam, lam_py, rtol=0, atol=1e-9 * (1 + np.abs(lam_py).max()))


def test_the_2d_benchmark_qp_and_closed_loop_equal_the_python_package(monkeypatch, daqp_lib):
    runs = {}
    for path in ("c", "python"):
        ctl = _path_controller(monkeypatch, path, _crane_ocp(20), "sqp-rti")
        runs[path] = _closed_loop(ctl, 25)
    np.testing.assert_allclose(runs["c"], runs["python"], rtol=0, atol=1e-9)
    rt = ctl.backend._rt  # the Python path's runtime, mid-move: its next QP
    monkeypatch.setenv(condensing.DAQP_ENV, "c")
    c_rt = rti._DaqpRuntime(ctl.backend)
    c_rt.z[:] = rt.z
    c_rt._data()
    _compare_step(c_rt)


def test_the_shipyard_gantry_qp_equals_the_python_package(monkeypatch, daqp_lib):
    from crane_pin.model import load
    from crane_pin.simulation import simulate
    from crane_pin.wind import ConstantWind
    from mpc.crane.controller import CraneMPC

    monkeypatch.setenv(condensing.DAQP_ENV, "c")
    crane = load("shipyard_gantry")
    ctrl = CraneMPC(crane, [10.0, 0.0], forecast="persistence", max_wall_ms=np.inf)
    simulate(crane, ctrl, ConstantWind(12.0), duration=3.0)
    rt = ctrl.nmpc.backend._rt
    assert rt.path == "c" and rt._cqp is not None and rt.nA > 100  # blocked, many state rows
    rt._data()
    _compare_step(rt)


@pytest.mark.parametrize("path", ["c", "python"])
def test_caps_and_injected_failures_are_counted_on_either_path(monkeypatch, daqp_lib, path):
    ctl = _path_controller(monkeypatch, path, _crane_ocp(20), "sqp-rti", qp_max_iter=2)
    us = _closed_loop(ctl, 20)
    assert np.all(np.abs(us) <= 1.0 + 1e-12)
    assert {r.status for r in ctl.stats.records} & {"qp_capped", "qp_failed"}
    assert ctl.stats.fallbacks == sum(ctl.fallback_reasons.values())
    before = ctl.fallback_reasons.get("qp_failed", 0)
    ctl.inject_fault("qp_failure", 2)
    for _ in range(2):
        ctl.solve(np.zeros(4), [8.0], ref=crane2d.REFERENCE)
    assert ctl.fallback_reasons["qp_failed"] == before + 2
    assert [r.status for r in ctl.stats.records[-2:]] == ["qp_failed", "qp_failed"]


def test_the_own_ldp_update_gives_daqps_answers(monkeypatch, daqp_lib):
    # the C path's own LDP update (factor, inverse, M product) and working-set factorisation
    # against DAQP's update_ldp and activate_constraints, on a mid-move 2-D QP with its warm start
    ctl = _path_controller(monkeypatch, "c", _crane_ocp(20), "sqp-rti", move_blocking=None)
    _closed_loop(ctl, 12)
    rt = ctl.backend._rt
    rt._data()
    answers = []
    for fast in (1, 0):
        daqp_lib.mpc_daqp_fast_update(fast)
        try:
            for _ in range(2):  # the setup, then an update of the same workspace
                np.copyto(rt.sense, rt.sense_f, casting="unsafe")
                assert rt.model.step() == 0 and rt.model.exitflag == 1
        finally:
            daqp_lib.mpc_daqp_fast_update(1)
        answers.append((rt.x.copy(), rt.lam.copy()))
        rt.new_qp()
        rt._new_model()
    assert daqp_lib.mpc_daqp_check_update() <= condensing.UPDATE_CHECK_TOL
    for a, b in zip(*answers, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * (1 + np.abs(b).max()))
    # where the own update disagreed with DAQP's, DAQP's own is used, said
    monkeypatch.setattr(condensing, "_DAQP", {})
    monkeypatch.setattr(condensing, "UPDATE_CHECK_TOL", -1.0)
    with pytest.warns(UserWarning, match="using DAQP's update"):
        assert condensing.daqp_library() is not None
    daqp_lib.mpc_daqp_fast_update(1)  # the same library: restore for the other tests


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6, 7, 8, 9, 13, 37])
def test_the_own_ldp_update_with_general_rows_and_warm_starts_solves_as_daqps(daqp_lib, n):
    # own_rinv's blocks of 1..8 vectors and partial last vector (n not a multiple of 4) and its
    # packed Rinv written in the inverse, gemm_upper's edges (n + 3 general rows: every row count
    # mod 4; 8- and 4-column blocks, a partial one), activate on the last answer's working set:
    # each update's answer, working set included, against DAQP's update_ldp on a twin workspace
    rng = np.random.default_rng(n)
    mA = n + 3
    m = n + mA
    H, f, A = np.zeros((n, n)), np.zeros(n), np.zeros((mA, n))
    bu, bl = np.r_[np.full(n, 0.4), np.full(mA, 0.5)], np.r_[np.full(n, -0.4), np.full(mA, -0.5)]
    work = []
    for _ in range(2):
        arrays = np.zeros(m, np.intc), np.zeros(n), np.zeros(m)
        work.append((condensing.DaqpWorkspace(daqp_lib, H, f, A, bu, bl, *arrays,
                                              condensing.daqp_settings({}), screen_reach=0.0),
                     *arrays))
    try:
        for _ in range(3):  # the setup, then two updates
            Mh = rng.standard_normal((n, n))
            np.copyto(H, Mh @ Mh.T + 0.5 * np.eye(n))
            np.copyto(f, 3 * rng.standard_normal(n))
            np.copyto(A, rng.standard_normal((mA, n)))
            out = []
            for fast, (ws, sense, x, lam) in zip((1, 0), work, strict=True):
                daqp_lib.mpc_daqp_fast_update(fast)
                out.append((ws.step(), ws.exitflag, x.copy(), lam.copy(), sense.copy()))
            (flag, exit_, x, lam, sense), (flag0, exit0, x0, lam0, sense0) = out
            assert (flag, exit_) == (flag0, exit0) == (0, 1)
            np.testing.assert_array_equal(sense, sense0)
            np.testing.assert_allclose(x, x0, rtol=0, atol=1e-10 * (1 + np.abs(x0).max()))
            np.testing.assert_allclose(lam, lam0, rtol=0, atol=1e-9 * (1 + np.abs(lam0).max()))
    finally:
        daqp_lib.mpc_daqp_fast_update(1)


def test_a_capped_c_answer_is_mapped_back_to_the_qp_and_feasibility_decides(daqp_lib):
    # DAQP maps only an optimal dual iterate back to x: the capped one goes through the same map
    rng = np.random.default_rng(3)
    n, mA = 6, 10
    Mh = rng.standard_normal((n, n))
    H, f = Mh @ Mh.T + np.eye(n), 5 * rng.standard_normal(n)
    A = rng.standard_normal((mA, n))
    bu, bl = np.r_[np.full(n, 0.3), np.full(mA, 0.2)], np.r_[np.full(n, -0.3), np.full(mA, -1e30)]
    sense, x, lam = np.zeros(n + mA, np.intc), np.zeros(n), np.zeros(n + mA)
    capped = condensing.DaqpWorkspace(daqp_lib, H, f, A, bu, bl, sense, x, lam,
                                      condensing.daqp_settings({"iter_limit": 2}))
    assert capped.step() == 0 and capped.exitflag == -4 and capped.iterations == 2
    # the mapped iterate is the QP's x of the working set DAQP stopped at (stationary with its
    # multipliers), not its LDP variable
    assert np.count_nonzero(lam) >= 1
    stat = H @ x + f + lam[:n] + A.T @ lam[n:]
    assert np.abs(stat).max() < 1e-9 * (1 + np.abs(f).max())
    ws = condensing.DaqpWorkspace(daqp_lib, H, f, A, bu, bl, np.zeros(n + mA, np.intc), x, lam,
                                  condensing.daqp_settings({}))
    assert ws.step() == 0 and ws.exitflag == 1
    x_ref, _, flag, _ = daqp.solve(H, f, A, bu, bl)
    assert flag == 1 and ws.iterations > 2
    np.testing.assert_allclose(x, x_ref, atol=1e-10)
    assert rti.DAQP_CAPPED[0] == condensing.DAQP_CONSTANTS[2]
    assert set(condensing.DAQP_CONSTANTS[:2]) == set(rti.DAQP_OPTIMAL)


def test_an_overdetermined_warm_start_starts_cold(daqp_lib):
    rng = np.random.default_rng(1)
    n, mA = 4, 8
    H, f = np.eye(n) + 0.1 * np.ones((n, n)), rng.standard_normal(n)
    A = rng.standard_normal((mA, n))
    bu, bl = np.r_[np.ones(n), np.ones(mA)], np.r_[-np.ones(n), np.full(mA, -1e30)]
    sense, x, lam = np.zeros(n + mA, np.intc), np.zeros(n), np.zeros(n + mA)
    ws = condensing.DaqpWorkspace(daqp_lib, H, f, A, bu, bl, sense, x, lam,
                                  condensing.daqp_settings({}))
    assert ws.step() == 0
    sense[:] = 1  # 12 constraints "active" on 4 variables: DAQP cannot factorise that set
    assert ws.step() == 0 and ws.exitflag == 1
    x_ref, _, flag, info = daqp.solve(H, f, A, bu, bl)
    np.testing.assert_allclose(x, x_ref, atol=1e-10)
    np.testing.assert_allclose(lam, info["lam"], atol=1e-10)


def test_a_failed_setup_or_update_is_reported_and_the_next_step_sets_up_again(daqp_lib):
    n = 3
    H, f = -np.eye(n), np.ones(n)  # not positive definite
    A = np.zeros((0, n))
    bu, bl = np.ones(n), -np.ones(n)
    sense, x, lam = np.zeros(n, np.intc), np.zeros(n), np.zeros(n)
    ws = condensing.DaqpWorkspace(daqp_lib, H, f, A, bu, bl, sense, x, lam,
                                  condensing.daqp_settings({}))
    assert ws.step() == -1 and ws.failed_part == "setup" and ws.exitflag < 0
    H[:] = np.eye(n) + 0.1  # dense: the C path's own factorisation on updates
    assert ws.step() == 0 and ws.failed_part == ""
    x_ref = daqp.solve(H.copy(), f, A, bu, bl)[0]
    np.testing.assert_allclose(x, x_ref, atol=1e-12)
    H[0, 0] = -1.0  # an update with a Hessian that is not positive definite: a new setup next
    assert ws.step() == -1 and ws.failed_part == "update" and ws.exitflag == -5
    H[0, 0] = 1.1
    assert ws.step() == 0 and ws.failed_part == ""
    np.testing.assert_allclose(x, x_ref, atol=1e-12)


def test_qp_options_are_checked_against_daqps_settings(monkeypatch, daqp_lib):
    monkeypatch.setenv(condensing.DAQP_ENV, "c")
    # a time limit is a setting of the Python daqp package only: it gets that path, and the
    # limit holds there
    timed = NMPC(_crane_ocp(10), "sqp-rti", solver_options={"time_limit": 0.01})
    assert timed.backend._rt.path == "python"
    _closed_loop(timed, 3)
    assert timed.stats.fallbacks == 0 and timed.backend._rt._settings["time_limit"] == 0.01
    with pytest.raises(ControllerError, match="'time_limit' is not a setting.*no time limit"):
        condensing.daqp_settings({"time_limit": 0.01})
    with pytest.raises(ControllerError, match="'bogus' is not a setting.*primal_tol"):
        NMPC(_crane_ocp(10), "sqp-rti", solver_options={"bogus": 1})
    with pytest.raises(ControllerError, match="'cycle_tol' must be an integer"):
        NMPC(_crane_ocp(10), "sqp-rti", solver_options={"cycle_tol": 2.5})
    ctl = NMPC(_crane_ocp(10), "sqp-rti", solver_options={"primal_tol": 1e-8, "max_iter": 50})
    settings = ctl.backend._rt._c_settings
    assert settings[condensing.DAQP_SETTINGS.index("primal_tol")] == 1e-8
    assert settings[condensing.DAQP_SETTINGS.index("iter_limit")] == 50
    assert np.isnan(settings[condensing.DAQP_SETTINGS.index("dual_tol")])  # DAQP's default
    monkeypatch.setenv(condensing.DAQP_ENV, "python")
    with pytest.raises(ControllerError, match="not settings of the Python daqp"):
        NMPC(_crane_ocp(10), "sqp-rti", solver_options={"bogus": 1})
    monkeypatch.setenv(condensing.DAQP_ENV, "fortran")
    with pytest.raises(ControllerError, match="CRANE_PIN_DAQP must be 'c' or 'python'"):
        NMPC(_crane_ocp(10), "sqp-rti")


@pytest.mark.parametrize("fault", ["layout", "constants", "build"])
def test_a_failed_layout_check_or_build_falls_back_to_the_python_package(monkeypatch, fault):
    monkeypatch.setattr(condensing, "_DAQP", {})  # as in a new process
    if fault == "layout":  # e.g. a libdaqp.so built with SOFT_WEIGHTS: another workspace layout
        monkeypatch.setattr(condensing, "DAQP_SELFTEST", (1000.0, 1e-6, 1.0, 0.3, 0.7, 0.6,
                                                          0.0, -1.8))
    elif fault == "constants":
        monkeypatch.setattr(condensing, "DAQP_CONSTANTS", (1, 2, -7, 1, 2, 4, 8, 16))
    else:
        def no_compiler(*args, **kw):
            raise SymbolicError("no C compiler found")
        monkeypatch.setattr("crane_pin.symbolic.codegen.compile_source", no_compiler)
    monkeypatch.setenv(condensing.DAQP_ENV, "c")
    with pytest.warns(UserWarning, match="Python daqp package") as caught:
        ctl = NMPC(_crane_ocp(10), "sqp-rti")
    why = {"layout": "layout check failed", "constants": "exit flags", "build": "no C compiler"}
    assert why[fault] in str(caught[0].message)
    assert ctl.backend._rt.path == "python"
    us = _closed_loop(ctl, 5)
    assert ctl.stats.fallbacks == 0 and np.all(np.abs(us) <= 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once per process, not at every controller
        NMPC(_crane_ocp(10), "sqp-rti")


def test_the_compile_key_follows_the_daqp_headers(monkeypatch, tmp_path):
    base = condensing.daqp_dir()
    sources = []

    def record(name, source, **kw):
        sources.append(source)
        raise SymbolicError("recorded")

    monkeypatch.setattr("crane_pin.symbolic.codegen.compile_source", record)
    for edit in ("", "/* another DAQP */\n"):
        root = tmp_path / f"casadi{len(sources)}"
        shutil.copytree(base / "include" / "daqp", root / "include" / "daqp")
        (root / "libdaqp.so").symlink_to(base / "libdaqp.so")
        types = root / "include" / "daqp" / "types.h"
        types.write_text(types.read_text() + edit)
        monkeypatch.setattr(condensing, "daqp_dir", lambda root=root: root)
        assert condensing._build_daqp()[0] is None
    assert len(sources) == 2 and sources[0] != sources[1]
    assert sources[0].split("\n", 1)[1] == sources[1].split("\n", 1)[1]  # only the head differs
    assert sources[0].startswith(f"/* casadi {condensing.ca.__version__}, DAQP headers sha256")


def test_settings_hold_from_the_setup_and_a_diagonal_hessian_is_updated(daqp_lib):
    # eps_prox (and the tolerances) enter DAQP's LDP transform at setup: set before it, the
    # first answer is the QP's; a diagonal Hessian (DAQP's RinvD: NMPC with N = 1) takes
    # further steps (casadi's DAQP cannot update that workspace: set up anew)
    n = 3
    H = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 1.5]])
    f, A = np.array([1.0, -3.0, 0.5]), np.zeros((0, n))
    bu, bl = np.full(n, 10.0), np.full(n, -10.0)
    sense, x, lam = np.zeros(n, np.intc), np.zeros(n), np.zeros(n)
    ws = condensing.DaqpWorkspace(daqp_lib, H, f, A, bu, bl, sense, x, lam,
                                  condensing.daqp_settings({"eps_prox": 0.5}))
    assert ws.step() == 0 and ws.exitflag == 1
    np.testing.assert_allclose(x, np.linalg.solve(H, -f), atol=1e-6)
    H[:] = np.diag([1.0, 2.0, 3.0])
    diag = condensing.DaqpWorkspace(daqp_lib, H, f, A, bu, bl, np.zeros(n, np.intc), x, lam,
                                    condensing.daqp_settings({}))
    for scale in (1.0, 2.0):
        H[:] = np.diag([1.0, 2.0, 3.0]) * scale
        assert diag.step() == 0 and diag.exitflag == 1
        np.testing.assert_allclose(x, -f / np.diag(H), atol=1e-12)
    ctl = NMPC(_crane_ocp(1), "sqp-rti")  # one QP variable: a 1 x 1 Hessian
    _closed_loop(ctl, 3)
    assert ctl.stats.fallbacks == 0


def test_the_layout_check_runs_in_a_child_and_its_answer_is_cached(monkeypatch, tmp_path, daqp_lib):
    import subprocess
    import sys

    import crane_pin.symbolic.codegen as codegen

    # a fresh cache: the library is built there and checked by a child process
    monkeypatch.setattr(codegen, "default_cache_dir", lambda: tmp_path)
    monkeypatch.setattr(condensing, "_DAQP", {})
    runs = []
    real_run = subprocess.run

    def counted(*args, **kw):  # the child's runs (gcc's go through subprocess.run too)
        if args[0][0] == sys.executable and "-c" in args[0]:
            runs.append(args[0])
        return real_run(*args, **kw)

    monkeypatch.setattr(condensing.subprocess, "run", counted)
    assert condensing.daqp_library() is not None
    assert len(runs) == 1
    cached = list(tmp_path.glob("mpc_daqp_*.check_*.json"))
    assert len(cached) == 1
    monkeypatch.setattr(condensing, "_DAQP", {})  # a new process: the answer from the cache
    assert condensing.daqp_library() is not None and len(runs) == 1
    good = cached[0].read_text()
    cached[0].write_text("[]")  # a damaged cache is checked again, not trusted
    monkeypatch.setattr(condensing, "_DAQP", {})
    assert condensing.daqp_library() is not None and len(runs) == 2
    assert cached[0].read_text() == good
    # a library whose structs crash the check: the child dies, the caller falls back and lives
    cached[0].unlink()
    monkeypatch.setattr(condensing, "_CHECK_CHILD", "import os; os.abort()")
    monkeypatch.setattr(condensing, "_DAQP", {})
    with pytest.warns(UserWarning, match="crashed its child process .signal 6"):
        assert condensing.daqp_library() is None
    assert not list(tmp_path.glob("mpc_daqp_*.check_*.json"))  # a failure is not cached


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 9, 13, 17, 40])
@pytest.mark.parametrize("rows", [0, 6])
def test_the_own_factorisation_solves_dense_hessians_of_every_size(daqp_lib, n, rows):
    # own_rinv's vector updates spill left of the diagonal and clean up after themselves, also
    # when a pivot fails half-way or at the last row (gemm_upper, for the general rows, reads
    # those entries as zeros): each factorisation is checked against numpy's solve, with bounds
    # that leave the answer unconstrained (x = -H^-1 f) and with a box that binds. The own update
    # on, whatever the library's load check said (that check would hide a broken one)
    daqp_lib.mpc_daqp_fast_update(1)
    rng = np.random.default_rng(n + 100 * rows)
    J = rng.standard_normal((n, n))
    H = J @ J.T + n * np.eye(n)
    f = rng.standard_normal(n)
    A = rng.standard_normal((rows, n))
    bu, bl = np.full(n + rows, 1e3), np.full(n + rows, -1e3)
    sense, x, lam = np.zeros(n + rows, np.intc), np.zeros(n), np.zeros(n + rows)
    ws = condensing.DaqpWorkspace(daqp_lib, H, f, A, bu, bl, sense, x, lam,
                                  condensing.daqp_settings({}))
    for scale in (1.0, 3.0):
        H[:] = scale * (J @ J.T + n * np.eye(n))
        assert ws.step() == 0
        np.testing.assert_allclose(x, -np.linalg.solve(H, f), rtol=0, atol=1e-10)
    for bad in sorted({n // 2, n - 1}) if n > 1 else []:
        H[bad, bad] = -1e3  # the pivot of row `bad` fails, the rows above it were factorised
        assert ws.step() == -1 and ws.exitflag == -5
        H[:] = J @ J.T + n * np.eye(n)
        assert ws.step() == 0  # a new setup
        H *= 2.0
        assert ws.step() == 0  # an update: the own factorisation on the scratch left behind
        np.testing.assert_allclose(x, -np.linalg.solve(H, f), rtol=0, atol=1e-10)
    bu[:], bl[:] = 0.01, -0.01  # a binding box (and binding rows): the Python package's answer
    assert ws.step() == 0
    ref = daqp.solve(H.copy(), f, A, bu, bl)[0]
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-10)
    daqp_lib.mpc_daqp_fast_update(1)


def test_the_c_kkt_check_of_a_casadi_condensed_qp_equals_the_casadi_one(monkeypatch, daqp_lib):
    # the unblocked path on DAQP's C path checks the answer in C (KKTCheck), the Python package's
    # path in CasADi's post: the same numbers, also for an answer that is off (kkt, prim > 0)
    import casadi as ca

    ctl = _path_controller(monkeypatch, "c", _crane_ocp(20), "sqp-rti", move_blocking=None)
    assert ctl.backend._c_kkt and ctl.backend._cspec is None
    _closed_loop(ctl, 8)
    rt = ctl.backend._rt
    nV = rt.nV
    rng = np.random.default_rng(3)
    for scale in (0.0, 1e-3, 0.3):
        rt.x += scale * rng.standard_normal(nV)
        rt.lam += scale * rng.standard_normal(rt.lam.size)
        rt._post()
        kkt, prim = rti._kkt_check(
            ca.DM(rt.H), ca.DM(rt.g), ca.DM(rt.A), ca.DM(rt.bl[nV:]), ca.DM(rt.bu[nV:]),
            ca.DM(rt.bl[:nV]), ca.DM(rt.bu[:nV]), ca.DM(rt.x), ca.DM(rt.lam[:nV]),
            ca.DM(rt.lam[nV:]))
        np.testing.assert_allclose(rt.out[[-3, -1]], [float(kkt), float(prim)], rtol=1e-12,
                                   atol=1e-15)
        if scale == 0.3:
            assert rt.out[-3] > 1e-3 and rt.out[-1] > 1e-3
    # a NaN anywhere in the answer, followed by finite entries, leaves the residual NaN: the
    # step rejects it (CasADi's norm_inf would skip it)
    rt.lam[1] = np.nan
    rt._post()
    assert np.isnan(rt.out[-3])
    rt.lam[1], rt.x[0] = 0.0, np.nan
    rt._post()
    assert np.isnan(rt.out[-3])
    monkeypatch.setenv(condensing.DAQP_ENV, "python")
    assert not NMPC(_crane_ocp(20), solver="sqp-rti", move_blocking=None).backend._c_kkt
