"""The EKF of mpc.crane.estimator: consistent on its own model (NEES within χ² bounds), with
noise-free sensors it reproduces the true state of the Pinocchio plant in closed loop, and in a
steady wind its hook estimate has no bias."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from forked import case_key, fork_tests, outcome
from scipy.stats import chi2

import crane_pin
from crane_pin.analysis.equilibrium import equilibrium
from crane_pin.exceptions import ControllerError
from crane_pin.sensors import SensorConfig, preset
from crane_pin.wind import ConstantWind, GustWind
from mpc.crane.baselines import LQRController, TrapezoidalMove, make_controller
from mpc.crane.estimator import CraneEKF, EstimatingController
from mpc.crane.model import PREDICTION_COULOMB_VELOCITY, make_model

#: Control period [s] of every estimating loop here, the MPC's: the filter step's C has the
#: period's RK4 substeps in it, so one period per model shares one compiled library (gcc takes
#: ~10 s CPU per 14-state step) among these tests, the MPC's loops and the NEES check.
CONTROL_DT = 0.1


@pytest.fixture(scope="module")
def crane():
    return crane_pin.load("shipyard_gantry")


def _ekf_is_consistent_on_its_own_model(crane, decay: float) -> None:
    """Monte Carlo NEES (Bar-Shalom, Li & Kirubarajan 2001, §5.4): the truth follows the filter's
    model with its process and measurement noise; the run-averaged NEES at each step lies in the
    two-sided 95 % interval of χ²(M n)/M at (about) 95 % of the steps, and its mean over the run
    is n within 10 % (the steps are correlated, so the iid χ² band of the time average would be
    too narrow). Both hook-wind models: the coherent one (decay 0: the hook's wind is the
    anemometer's) and the Davenport lag with the hook wind's own walk."""
    std = np.array([1e-3, 1e-3, 5e-3, 5e-3, 0.3, 0.3])
    ekf = CraneEKF(crane, CONTROL_DT, std, latency=0.05, wind_walk=0.2, hook_wind_walk=0.3,
                   bias_std=3e-3).variant(decay)
    assert (ekf.lag_length > 0) == (decay > 0)
    nz = ekf.nz
    assert nz == 14
    chol_r = np.linalg.cholesky(ekf.R)
    runs, steps = 8, 150
    nees = np.zeros((runs, steps))
    for m in range(runs):
        rng = np.random.default_rng(m)
        z = np.concatenate([crane.q0, np.zeros(crane.nv), [10.0, 0.0], [10.5, 0.3],
                            [3e-3, -3e-3]])
        ekf.initialize(z[:8], z[10:12])
        ekf.x = z + np.linalg.cholesky(ekf.P) @ rng.standard_normal(nz)
        for k in range(steps):
            us = np.clip(-0.1 * np.array([0.5 * z[0] + 2.0 * z[4], 2.0 * z[1] + 4.0 * z[5]]),
                         -1, 1)
            # the transition's noise G Q Gᵀ (rank deficient: no noise on the positions)
            lam, vec = np.linalg.eigh(ekf.process_noise(z, ekf.Q, ekf.lag_length).full())
            noise = vec @ (np.sqrt(np.maximum(lam, 0.0)) * rng.standard_normal(nz))
            z = ekf.transition(z, us, ekf.lag_length).full().ravel() + noise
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
    inner = LQRController(crane, [5.0, 0.0], control_dt=CONTROL_DT)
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
    cols = est["columns"]
    bias = values[:, [cols.index("sway_bias_x"), cols.index("sway_bias_y")]]
    assert np.max(np.abs(bias)) < 1e-4  # no bias invented
    # a gust uniform in height: the anemometer's wind is the hook's, and the bank says so
    assert values[-1, cols.index("wind_model_probability")] > 0.9


def test_trajectory_file_gains_the_estimated_columns(crane, tmp_path):
    ctrl = make_controller("lqr", crane, [2.0, 0.0], sensors="realistic", control_dt=CONTROL_DT)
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


def _off_the_one_link_twin_the_estimator_needs_a_reduced_model(name: str, what: str) -> None:
    """A controller that reads the joints' (q, v), which a reduced state does not give, is
    refused before anything is compiled, naming the crane and why; ``make_controller`` gives a
    baseline the reduced model, and on the 4-rope block the trapezoid then tracks on the
    estimated axes (the same code on the chain)."""
    crane = crane_pin.load(name)
    target = crane.hook_position(crane.q0)[:2] + np.array([0.0, 2.0])
    with pytest.raises(ControllerError, match=f"{what}; the EKF runs on the one-link twin .* "
                                              "reduced model, which TrapezoidalMove has none"):
        EstimatingController(TrapezoidalMove(crane, target), crane, preset("realistic"))
    if not crane.closures:
        return
    # the LQR of a multi-rope block has no design on the joints
    with pytest.raises(ControllerError, match="close loops the tree linearisation"):
        LQRController(crane, target, model="twin")
    ctrl = make_controller("trapezoid", crane, target, sensors="realistic", control_dt=CONTROL_DT)
    assert ctrl.reduced and ctrl.ekf.model is ctrl.inner.model
    traj = crane_pin.simulate(crane, ctrl, "const:8@90", duration=1.0)
    est = traj.info["controller_stats"]["estimate"]
    trolley = crane.q_index(crane.roles.joints["trolley"])
    truth = np.interp(est["t"], traj.t, traj.q[:, trolley])
    got = np.asarray(est["values"])[:, est["columns"].index("q_axis_trolley")]
    assert np.max(np.abs(got - truth)) < 2e-3  # [m]
    assert traj.q[-1, trolley] > traj.q[0, trolley] + 1e-3  # [m] on its way


@pytest.mark.parametrize("name", ["shipyard_gantry_chain", "shipyard_gantry_4rope"])
def test_lqr_under_the_ekf_off_the_one_link_twin(name, tmp_path):
    """With sensors the LQR of a chain or a multi-rope block is designed on the reduced model
    the EKF runs on, and fed its state. A 2 m move along the bridge with a 4 m/s gust across
    it: the hook error over the last 5 s is within the issue's 1.5× of the same LQR with ideal
    sensors, the hook's path within 0.1 m of that run's (against ~1.7 m of drag deflection that
    neither compensates), the axes estimated within 2 mm."""
    crane = crane_pin.load(name)
    target = crane.hook_position(crane.q0)[:2] + np.array([0.0, 2.0])
    wind = GustWind(8.0, 4.0, t0=4.0, rise=4.0, direction_deg=90)
    ctrl = make_controller("lqr", crane, target, sensors="realistic", control_dt=CONTROL_DT)
    assert isinstance(ctrl, EstimatingController) and ctrl.reduced
    assert ctrl.ekf.model is ctrl.inner.model and ctrl.ekf.model.name == f"pendulum:{name}"
    ideal = make_controller("lqr", crane, target, sensors="ideal", model="pendulum",
                            control_dt=CONTROL_DT)
    runs = [crane_pin.simulate(crane, c, wind, duration=12.0) for c in (ideal, ctrl)]
    late = runs[0].t >= 7.0
    hooks = [traj.hook[late, :2] for traj in runs]
    err = [np.sqrt(np.mean(np.sum((h - target) ** 2, axis=1))) for h in hooks]
    assert err[1] < 1.5 * err[0], err
    assert np.sqrt(np.mean(np.sum((hooks[1] - hooks[0]) ** 2, axis=1))) < 0.1  # [m]
    traj = runs[1]
    est = traj.info["controller_stats"]["estimate"]
    values, t_est, cols = np.asarray(est["values"]), np.asarray(est["t"]), est["columns"]
    for role in crane.actuators:
        truth = np.interp(t_est, traj.t, traj.q[:, crane.q_index(crane.roles.joints[role])])
        assert np.max(np.abs(values[:, cols.index(f"q_axis_{role}")] - truth)) < 2e-3  # [m]
    header = traj.save(tmp_path / "run.csv").read_text().splitlines()[0].split(",")
    assert {"est_q_axis_gantry", "est_q_pendulum_x", "est_v_pendulum_y", "est_wind_y"} \
        <= set(header)


def test_the_estimator_runs_on_the_mpcs_reduced_model_of_a_4rope_block(tmp_path):
    """The MPC of a block on 4 ropes predicts with the reduced pendulum (axes, two pendulum
    angles, the block's twist); the EKF runs on that model and hands the MPC its state
    (``control_state``). A 2 m move in a steady 10 m/s wind across the bridge: the axes are
    estimated to the encoders' millimetre, the wind to a few tenths of a m/s, the coherent model
    (a uniform wind) carries the weight, no fallback."""
    crane = crane_pin.load("shipyard_gantry_4rope")
    target = crane.hook_position(crane.q0)[:2] + np.array([0.0, 2.0])
    ctrl = make_controller("mpc", crane, target, forecast="persistence", sensors="realistic")
    assert isinstance(ctrl, EstimatingController) and ctrl.reduced
    traj = crane_pin.simulate(crane, ctrl, "const:10@90", duration=12.0)
    stats = traj.info["controller_stats"]
    assert stats["fallbacks"] == 0
    assert stats["estimator"]["model"] == "pendulum:shipyard_gantry_4rope"
    est = stats["estimate"]
    values, t_est, cols = np.asarray(est["values"]), np.asarray(est["t"]), est["columns"]
    assert {"q_axis_gantry", "q_pendulum_x", "q_twist", "v_twist"} <= set(cols)
    for role in crane.actuators:
        truth = np.interp(t_est, traj.t, traj.q[:, crane.q_index(crane.roles.joints[role])])
        assert np.max(np.abs(values[:, cols.index(f"q_axis_{role}")] - truth)) < 2e-3  # [m]
    late = t_est >= 6.0
    wind = values[late][:, [cols.index("wind_x"), cols.index("wind_y")]]
    rms = np.sqrt(np.mean(np.sum((wind - [0.0, 10.0]) ** 2, axis=1)))
    assert rms < 0.5, rms  # [m/s] (the anemometer's noise is 0.3 m/s per component)
    assert values[-1, cols.index("wind_model_probability")] > 0.9
    header = traj.save(tmp_path / "run.csv").read_text().splitlines()[0].split(",")
    assert {"est_q_axis_trolley", "est_q_pendulum_y", "est_v_twist"} <= set(header)


def _in_turbulence_the_hook_wind_comes_from_the_sway_not_the_anemometer(crane) -> None:
    """Kaimal turbulence (12 m/s, 15 %) with its Davenport coherence across the 25 m between the
    trolley's anemometer and the hook: the two winds differ by ~2 m/s RMS, the bank's
    decorrelated model wins, and the EKF's hook wind (from the sway dynamics) is closer to the
    hook's wind than the anemometer is (the filter that took the anemometer for the hook's wind
    was off by the whole difference)."""
    from crane_pin.wind import TurbulentWind

    hook = crane.hook_position(crane.q0)
    wind = TurbulentWind(12.0, 0.15, seed=5, duration=120.0, z=float(hook[2]), direction_deg=90)
    ctrl = make_controller("lqr", crane, hook[:2], sensors="realistic", control_dt=CONTROL_DT)
    traj = crane_pin.simulate(crane, ctrl, wind, duration=60.0)
    est = traj.info["controller_stats"]["estimate"]
    values, t_est, cols = np.asarray(est["values"]), np.asarray(est["t"]), est["columns"]
    late = t_est >= 20.0
    w = np.array([np.interp(t_est, traj.t, traj.wind[:, i]) for i in range(2)]).T[late]
    hook_est = values[late][:, [cols.index("wind_x"), cols.index("wind_y")]]
    anemo = values[late][:, [cols.index("anemometer_wind_x"), cols.index("anemometer_wind_y")]]
    err_hook = np.sqrt(np.mean(np.sum((hook_est - w) ** 2, axis=1)))
    err_anemo = np.sqrt(np.mean(np.sum((anemo - w) ** 2, axis=1)))
    assert err_anemo > 1.5  # [m/s] the anemometer does not read the hook's wind
    assert err_hook < 0.85 * err_anemo, (err_hook, err_anemo)
    assert np.mean(values[late, cols.index("wind_model_probability")]) < 0.2


def test_profile_ratio_and_lag_of_the_hook_wind_model(crane):
    """``r = (z_hook / z_anemometer)^α``; the Davenport lag τ = c a Δz / U (c = 0.40) and the
    coherent model's hook wind is ``r s`` with none of its own walk."""
    from mpc.crane.estimator import LAG_FACTOR

    std = np.array([1e-3, 1e-3, 5e-3, 5e-3, 0.3, 0.3])
    ekf = CraneEKF(crane, 0.1, std, profile_exponent=0.14, compiled=False)
    dz = ekf.anemometer_height - crane.hook_position(crane.q0)[2]
    assert dz == pytest.approx(25.0)
    assert ekf.lag_length == pytest.approx(LAG_FACTOR * 12.0 * dz)
    x0 = np.concatenate([crane.q0, np.zeros(crane.nv)])
    ekf.initialize(x0, np.array([0.0, 12.0]))
    r = (25.0 / 50.0) ** 0.14
    np.testing.assert_allclose(ekf.wind, [0.0, 12.0 * r], rtol=1e-12)
    ratio, a, own = (float(v) for v in ekf.wind_relation(ekf.x, ekf.lag_length))
    tau = ekf.lag_length / np.hypot(12.0, 1.0)
    assert ratio == pytest.approx(r) and a == pytest.approx(1 - np.exp(-0.1 / tau))
    assert own == pytest.approx(tau * a * (2 - a) / 0.2)
    coherent = ekf.variant(0.0)
    ratio, a, own = (float(v) for v in coherent.wind_relation(ekf.x, 0.0))
    assert a == pytest.approx(1.0) and own < 1e-9
    with pytest.raises(ControllerError, match="profile_exponent"):
        CraneEKF(crane, 0.1, std, profile_exponent=-1.0, compiled=False)


def test_the_bank_keeps_its_weights_when_no_likelihood_is_finite(crane):
    """A singular innovation covariance gives a log-likelihood of ±inf or nan: that filter
    gets no weight; if no filter has a finite one, the weights stay (counted) instead of nan."""
    from mpc.crane.estimator import WindModelBank

    std = np.array([1e-3, 1e-3, 5e-3, 5e-3, 0.3, 0.3])
    bank = WindModelBank(CraneEKF(crane, 0.1, std))
    bank.initialize(np.concatenate([crane.q0, np.zeros(crane.nv)]), np.array([10.0, 0.0]))
    y = bank.filters[0].measure(bank.filters[0].x, 0.0)[0].full().ravel()
    coherent, lagged = bank.filters
    steps = {f: f.step for f in bank.filters}

    def with_loglik(f, value):
        def step(u, y):
            steps[f](u, y)
            f.loglik = value
        return step

    coherent.step, lagged.step = with_loglik(coherent, float("nan")), with_loglik(lagged, -3.0)
    bank.step(np.zeros(2), y)
    np.testing.assert_array_equal(bank.probabilities, [0.0, 1.0])
    assert np.all(np.isfinite(bank.x)) and bank.degenerate_steps == 0
    before = bank.probabilities.copy()
    lagged.step = with_loglik(lagged, float("inf"))
    bank.step(np.zeros(2), y)
    np.testing.assert_array_equal(bank.probabilities, before)
    assert bank.degenerate_steps == 1 and np.all(np.isfinite(bank.x))


class _Hold:
    """A sampled controller that applies one force, the drag equilibrium's holding force: the
    plant then stays at rest, and what the estimate differs from it by is the estimator's own
    error (``control_state``: on a multi-rope block it is handed the reduced model's state)."""

    control_dt = CONTROL_DT

    def __init__(self, u: np.ndarray, model=None) -> None:
        self.u, self.model = u, model

    def __call__(self, t, q, v, wind):
        return self.u

    def control_state(self, t, x, wind):
        return self.u


def _held_in_steady_wind(crane, sensors, direction_deg, model=None, duration=30.0):
    """The estimator on ``crane`` held at rest in its drag equilibrium in a steady 12 m/s wind
    blowing towards ``direction_deg``: the hook estimate's error (estimate − plant) [m] in x, y
    averaged over the last 10 s, and the controller."""
    speed = 12.0
    wind = speed * np.array([np.cos(np.radians(direction_deg)), np.sin(np.radians(direction_deg))])
    eq = equilibrium(crane, wind=wind)
    hook = crane.hook_position(eq.q)[:2]
    ctrl = EstimatingController(_Hold(eq.u, model), crane, sensors)
    ctrl.reset(crane, ConstantWind(speed, direction_deg=direction_deg))
    m = ctrl.ekf.model
    steps, last = round(duration / CONTROL_DT), round(10.0 / CONTROL_DT)
    errors = []
    for k in range(steps):
        ctrl(CONTROL_DT * k, eq.q, np.zeros(crane.nv), wind)
        if k >= steps - last:
            errors.append(m.hook(ctrl.ekf.x[:m.nx]).full().ravel()[:2] - hook)
    return np.mean(errors, axis=0), ctrl


def _in_steady_wind_the_hook_estimate_has_no_bias(name: str) -> None:
    """Held at rest in its drag equilibrium in a steady 12 m/s wind across the bridge (the
    gantry also along the rails: no axis is favoured), measured by the realistic set's biased
    (0.2°), late (50 ms) sway sensor, 1 mm encoders and lagging anemometer, without their white
    noise: after 30 s the hook estimate is within 1 mm of the plant's hook in x and in y and the
    sway bias is learnt to 0.05 mrad (1.25 mm at the hook 25 m down). 1 mm is the encoders'
    resolution, below which the axes and so the hook are not known; the bound matters because
    the MPC holds the *estimated* hook on its target, so a bias of the estimate is an offset of
    the closed loop one for one (with the sway bias left unestimated the gantry's hook estimate
    is 87 mm off; assuming a wind profile of exponent 0.14 the uniform wind does not have,
    81 mm). On the one-link twin and on the 4-rope block's reduced model, whose sway sensor sees
    the plant's hook from the plant's suspension point."""
    crane = crane_pin.load(name)
    model = (make_model("pendulum", crane, coulomb_velocity=PREDICTION_COULOMB_VELOCITY)
             if crane.closures else None)
    base = preset("realistic")
    sensors = dataclasses.replace(base, sway=dataclasses.replace(base.sway, noise=0.0),
                                  anemometer=dataclasses.replace(base.anemometer, noise=0.0))
    for direction in (90.0,) if crane.closures else (90.0, 0.0):
        error, ctrl = _held_in_steady_wind(crane, sensors, direction, model)
        assert ctrl.reduced == bool(crane.closures)
        assert np.all(np.abs(error) < 1e-3), (direction, error)  # [m]
        assert np.all(np.abs(ctrl.ekf.bias - np.asarray(base.sway.bias)) < 5e-5)  # [rad]


@pytest.fixture(scope="module")
def runs(request: pytest.FixtureRequest, crane) -> dict:
    """The selected tests below, two at a time in forked children (:func:`forked.fork_tests`:
    closed loops without a deadline and Monte Carlo runs, CPU-bound and independent), longest
    first (at load ~4: 5.7, 4.8, 4.0, 3.3, 2.9, 1.5 s)."""
    return fork_tests(request, {
        "test_in_turbulence_the_hook_wind_comes_from_the_sway_not_the_anemometer":
        lambda: _in_turbulence_the_hook_wind_comes_from_the_sway_not_the_anemometer(crane),
        "test_in_steady_wind_the_hook_estimate_has_no_bias":
        _in_steady_wind_the_hook_estimate_has_no_bias,
        "test_ekf_is_consistent_on_its_own_model":
        lambda decay: _ekf_is_consistent_on_its_own_model(crane, decay),
        "test_off_the_one_link_twin_the_estimator_needs_a_reduced_model":
        _off_the_one_link_twin_the_estimator_needs_a_reduced_model})


@pytest.mark.parametrize("decay", [0.0, 12.0])
def test_ekf_is_consistent_on_its_own_model(decay, runs, request):
    outcome(runs[case_key(request.node)])


@pytest.mark.parametrize("name, what", [("shipyard_gantry_4rope", "hangs its block from 4 ropes"),
                                        ("shipyard_gantry_chain", "8-link rope")])
def test_off_the_one_link_twin_the_estimator_needs_a_reduced_model(name, what, runs, request):
    outcome(runs[case_key(request.node)])


def test_in_turbulence_the_hook_wind_comes_from_the_sway_not_the_anemometer(runs, request):
    outcome(runs[case_key(request.node)])


@pytest.mark.parametrize("name", ["shipyard_gantry", "shipyard_gantry_4rope"])
def test_in_steady_wind_the_hook_estimate_has_no_bias(name, runs, request):
    outcome(runs[case_key(request.node)])
