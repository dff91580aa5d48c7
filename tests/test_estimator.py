"""The EKF of mpc.crane.estimator: consistent on its own model (NEES within χ² bounds), and with
noise-free sensors it reproduces the true state of the Pinocchio plant in closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

import crane_pin
from crane_pin.exceptions import ControllerError
from crane_pin.sensors import SensorConfig, preset
from crane_pin.wind import GustWind
from mpc.crane.baselines import LQRController, make_controller
from mpc.crane.estimator import CraneEKF, EstimatingController


@pytest.fixture(scope="module")
def crane():
    return crane_pin.load("shipyard_gantry")


def test_ekf_is_consistent_on_its_own_model(crane):
    """Monte Carlo NEES (Bar-Shalom, Li & Kirubarajan 2001, §5.4): the truth follows the filter's
    model with its process and measurement noise; the run-averaged NEES at each step lies in the
    two-sided 95 % interval of χ²(M n)/M at (about) 95 % of the steps, and its mean over the run
    is n within 10 % (the steps are correlated, so the iid χ² band of the time average would be
    too narrow)."""
    std = np.array([1e-3, 1e-3, 5e-3, 5e-3, 0.3, 0.3])
    ekf = CraneEKF(crane, 0.1, std, latency=0.05, wind_walk=0.2, bias_std=3e-3)
    nz = ekf.nz
    chol_q = np.linalg.cholesky(ekf.Q + 1e-30 * np.eye(nz))
    chol_r = np.linalg.cholesky(ekf.R)
    runs, steps = 8, 150
    nees = np.zeros((runs, steps))
    for m in range(runs):
        rng = np.random.default_rng(m)
        z = np.concatenate([crane.q0, np.zeros(crane.nv), [10.0, 0.0], [3e-3, -3e-3]])
        ekf.initialize(z[:8], z[8:10])
        ekf.x = z + np.linalg.cholesky(ekf.P) @ rng.standard_normal(nz)
        for k in range(steps):
            us = np.clip(-0.1 * np.array([0.5 * z[0] + 2.0 * z[4], 2.0 * z[1] + 4.0 * z[5]]),
                         -1, 1)
            z = ekf.transition(z, us).full().ravel() + chol_q @ rng.standard_normal(nz)
            y = ekf.measure(z, 0.05)[0].full().ravel() + chol_r @ rng.standard_normal(6)
            ekf.step(us, y)
            e = z - ekf.x
            nees[m, k] = e @ np.linalg.solve(ekf.P, e)
    avg = nees.mean(axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], runs * nz) / runs
    inside = np.mean((avg > lo) & (avg < hi))
    assert inside >= 0.9
    assert nees.mean() == pytest.approx(nz, rel=0.1)


def test_noise_free_sensors_reproduce_the_true_state(crane):
    wind = GustWind(10.0, 4.0, t0=5.0, rise=4.0)
    inner = LQRController(crane, [5.0, 0.0])
    ctrl = EstimatingController(inner, crane, SensorConfig(name="exact"))
    traj = crane_pin.simulate(crane, ctrl, wind, duration=20.0)
    est = traj.info["controller_stats"]["estimate"]
    values, t_est = np.asarray(est["values"]), np.asarray(est["t"])
    nq = crane.nq
    q = np.array([np.interp(t_est, traj.t, traj.q[:, i]) for i in range(nq)]).T
    v = np.array([np.interp(t_est, traj.t, traj.v[:, i]) for i in range(nq)]).T
    w = np.array([np.interp(t_est, traj.t, traj.wind[:, i]) for i in range(2)]).T
    assert np.max(np.abs(values[:, :nq] - q)) < 1e-4  # [m], [rad]
    assert np.max(np.abs(values[5:, nq:2 * nq] - v[5:])) < 2e-3  # [m/s], [rad/s] after 0.5 s
    assert np.sqrt(np.mean((values[:, 2 * nq:2 * nq + 2] - w) ** 2)) < 0.1  # [m/s]
    assert np.max(np.abs(values[:, -2:])) < 1e-4  # no bias invented


def test_trajectory_file_gains_the_estimated_columns(crane, tmp_path):
    ctrl = make_controller("lqr", crane, [2.0, 0.0], sensors="realistic")
    assert isinstance(ctrl, EstimatingController)
    traj = crane_pin.simulate(crane, ctrl, "const:8", duration=3.0)
    path = traj.save(tmp_path / "run.csv")
    header = path.read_text().splitlines()[0].split(",")
    for j in crane.joint_names:
        assert f"q_{j}" in header and f"est_q_{j}" in header and f"est_v_{j}" in header
    assert {"est_wind_x", "est_wind_y", "est_wind_force_x", "est_sway_bias_y"} <= set(header)
    back = crane_pin.Trajectory.load(path)  # extra columns do not disturb the reader
    assert back.q.shape == traj.q.shape
    stats = traj.info["controller_stats"]
    assert stats["estimator"]["sensors"]["name"] == "realistic"
    assert make_controller("lqr", crane, [2.0, 0.0], sensors="ideal").__class__ is LQRController


def test_estimator_needs_a_sampled_controller(crane):
    with pytest.raises(ControllerError, match="control_dt"):
        EstimatingController(lambda t, q, v, w: np.zeros(2), crane, preset("realistic"))


@pytest.mark.parametrize("name, what", [("shipyard_gantry_4rope", "hangs its block from 4 ropes"),
                                        ("shipyard_gantry_chain", "8-link rope")])
def test_the_estimator_refuses_cranes_off_the_one_link_twin_with_a_clear_message(name, what):
    # the MPC of these cranes predicts with the reduced pendulum; the EKF's state maps to (q, v)
    # on the one-link twin only, so realistic sensors are refused before anything is compiled
    crane = crane_pin.load(name)
    target = crane.hook_position(crane.q0)[:2] + np.array([0.0, 2.0])
    with pytest.raises(ControllerError, match=f"{what}; the EKF runs on the one-link twin"):
        make_controller("mpc", crane, target, forecast="persistence", sensors="realistic")
