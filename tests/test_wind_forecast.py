"""Wind forecasters: closed-form errors on simple signals; AR beats persistence on turbulence;
the upwind sensor equals the oracle over its lead on a frozen field; the Kalman filter."""

from __future__ import annotations

import math

import numpy as np
import pytest
from forked import case_key, fork_tests, outcome
from scipy.signal import lfilter

from crane_pin.exceptions import ControllerError
from crane_pin.studies.forecast import gust_record
from crane_pin.wind import (
    FORECASTER_NAMES,
    ARForecaster,
    ConstantWind,
    GustWind,
    HarmonicWind,
    KalmanForecaster,
    NoPreviewForecaster,
    PerfectForecaster,
    PersistenceForecaster,
    RecordedWind,
    SmoothingForecaster,
    TurbulentWind,
    UpwindForecaster,
    WindField,
    forecast_error,
    forecast_skill,
    make_forecaster,
)
from crane_pin.wind.forecast import kaimal_shaping_filter, parse_forecast_spec


def _gauss_markov(n, a, seed):
    """Unit-variance AR(1) series u_{k+1} = a u_k + √(1 − a²) e_k (docs/physics.md §3.4 item 2)."""
    e = np.random.default_rng(seed).standard_normal(n)
    return lfilter([math.sqrt(1.0 - a * a)], [1.0, -a], e)


def test_perfect_forecaster_has_zero_error():
    wind = TurbulentWind(12.0, 0.15, seed=2, duration=300.0)
    f = make_forecaster("perfect", wind=wind)
    assert isinstance(f, PerfectForecaster)
    assert f.error(wind, np.arange(0.0, 100.0, 0.1), 5.0) == 0.0


def test_persistence_on_a_ramp_has_closed_form_error():
    # w_x = 0.5 t: persistence misses by 0.5 τ; leads τ = 1..4 s -> RMS = 0.5 √(mean τ²) = 0.5 √7.5
    ramp = RecordedWind([0.0, 1000.0], [[0.0, 0.0], [500.0, 0.0]])
    err = forecast_error(PersistenceForecaster(), ramp, np.arange(0.0, 100.0, 0.5), [1, 2, 3, 4])
    assert err == pytest.approx(0.5 * math.sqrt(7.5))


def test_held_forecasters_are_exact_on_constant_wind():
    wind = ConstantWind(9.0, 30.0)
    for name in ("persistence", "smoothing", "ar"):
        f = make_forecaster(name)
        assert f.error(wind, np.arange(0.0, 60.0, 0.1), 5.0) == pytest.approx(0.0, abs=1e-9)


def test_smoothing_step_response_uses_time_constant():
    f = SmoothingForecaster(time_constant=2.0)
    f.observe(0.0, [0.0, 0.0])
    for t in np.arange(0.01, 2.0 + 1e-9, 0.01):
        f.observe(t, [1.0, -2.0])
    level = f.predict(2.0, np.array([0.0, 3.0]))
    assert level == pytest.approx(np.array([[1.0, -2.0]] * 2) * (1.0 - math.exp(-1.0)))


def _ar_fits_gauss_markov_and_reaches_optimal_error() -> None:
    # AR(1) with a = e^{-Δ/T}, Δ = 0.5 s, T = 5 s. Optimal m-step error variance σ²(1 − a^{2m});
    # persistence's is 2σ²(1 − a^m) (docs/physics.md §3.5). σ_x = 1, σ_y = 0.5.
    a, n, dt = math.exp(-0.5 / 5.0), 20000, 0.5
    u = _gauss_markov(n, a, seed=0)
    wind = RecordedWind(np.arange(n) * dt, np.column_stack([10.0 + u, 0.5 * u]))
    grid = np.arange(n) * dt
    leads = np.array([0.5, 1.0, 2.0])
    m = leads / dt
    ar = ARForecaster(order=1, lag=dt, memory=1e6)
    err_ar = forecast_error(ar, wind, grid, leads, warmup=200.0, every=10)
    assert ar.theta[:, 1] == pytest.approx([a, a], abs=0.02)
    assert ar.theta[0, 0] == pytest.approx(10.0 * (1.0 - a), abs=0.2)  # intercept c = ū (1 − a)
    optimal = math.sqrt(1.25 * np.mean(1.0 - a ** (2 * m)))
    persistence = math.sqrt(1.25 * np.mean(2.0 * (1.0 - a**m)))
    assert err_ar == pytest.approx(optimal, rel=0.05)
    err_p = forecast_error(PersistenceForecaster(), wind, grid, leads, warmup=200.0, every=10)
    assert err_p == pytest.approx(persistence, rel=0.05)


def _ar2_predicts_a_sinusoid() -> None:
    # a pure tone obeys x_{k+1} = 2 cos(ωΔ) x_k − x_{k−1} (plus an intercept for the mean)
    wind = HarmonicWind(6.0, 2.0, 0.1)
    ar = ARForecaster(order=2, lag=0.5, warmup=20.0)
    err = forecast_error(ar, wind, np.arange(0.0, 200.0, 0.1), np.arange(0.5, 5.01, 0.5), warmup=60)
    assert ar.theta[0, 1] == pytest.approx(2.0 * math.cos(2 * math.pi * 0.1 * 0.5), abs=1e-2)
    assert ar.theta[0, 2] == pytest.approx(-1.0, abs=1e-2)
    assert err < 0.01 * 2.0


def _ar_beats_persistence_on_turbulence_over_2_to_5_s(seed: int) -> None:
    wind = TurbulentWind(12.0, 0.15, seed=seed, duration=900.0)
    grid = np.arange(0.0, 900.0, 0.1)
    leads = np.arange(2.0, 5.01, 0.5)
    kw = {"warmup": 120.0, "every": 5}
    err_ar = forecast_error(make_forecaster("ar"), wind, grid, leads, **kw)
    err_p = forecast_error(make_forecaster("persistence"), wind, grid, leads, **kw)
    err_s = forecast_error(make_forecaster("smoothing"), wind, grid, leads, **kw)
    # Kaimal at z = 10 m has T_u = L_u/V = 4.7 s, so the gain over persistence is large
    assert err_ar < 0.9 * err_p
    assert err_ar < err_s


def test_forecaster_errors():
    with pytest.raises(ControllerError, match="unknown forecaster"):
        make_forecaster("oracle")
    with pytest.raises(ControllerError, match="needs the wind"):
        make_forecaster("perfect")
    with pytest.raises(ControllerError, match="bad option"):
        make_forecaster("ar", lagg=1.0)
    for name in ("persistence", "smoothing", "ar"):
        with pytest.raises(ControllerError, match="before observe"):
            make_forecaster(name).predict(0.0, np.array([1.0]))
    with pytest.raises(ControllerError, match="order"):
        ARForecaster(order=0)


def test_predict_shape_and_reset():
    f = ARForecaster()
    f.observe(0.0, [1.0, 2.0])
    assert f.predict(0.0, np.linspace(0, 5, 11)).shape == (11, 2)
    f.reset()
    with pytest.raises(ControllerError):
        f.predict(0.0, np.array([1.0]))


# -- forecasters a crane can have: upwind sensor, Kalman filter; the registry --------------------


class _Frozen(WindField):
    """``base`` advected frozen along +x at ``speed``: ``w(t, p) = base(t − p_x / speed)``."""

    def __init__(self, base, speed):
        self.base, self.speed = base, speed

    def velocity(self, t, z=10.0):
        return self.base.velocity(t, z)

    def velocity_at(self, t, points):
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        return self.base.sample(t - pts[:, 0] / self.speed, 10.0)

    def velocity_along(self, times, points):
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        return self.base.sample(np.asarray(times) - pts[:, 0] / self.speed, 10.0)


HOOK = np.array([0.0, 0.0, 25.0])


def _frozen_gust():
    return _Frozen(GustWind(12.0, 6.0, t0=25.0, rise=6.0, hold=4.0), 12.0)


def _upwind_without_noise_on_a_frozen_field_equals_perfect_over_its_lead() -> None:
    # D = 150 m at U = 12 m/s: 12.5 s of preview; the advection speed is the long-run mean
    # (memory long against the gust), so the lead is exact
    wind = _frozen_gust()
    leads = np.arange(0.0, 12.5 + 1e-9, 0.5)
    up = make_forecaster("upwind:150:memory=1e9", wind=wind)
    assert isinstance(up, UpwindForecaster)
    err = forecast_skill(up, wind, np.arange(0.0, 60.0, 0.1), leads, point=HOOK)
    assert up.lead == pytest.approx(12.5)
    assert np.max(err) < 1e-6  # the mean still moves by 1e-10 of the gust per sample
    # the gust is unforeseeable for persistence over the same leads
    err_p = forecast_skill(PersistenceForecaster(), wind, np.arange(0.0, 60.0, 0.1), leads,
                           point=HOOK)
    assert np.max(err_p) > 2.0
    # with the running mean over the default memory the lead drifts by < 1 %
    err_default = forecast_skill(make_forecaster("upwind:150", wind=wind), wind,
                                 np.arange(0.0, 60.0, 0.1), leads, point=HOOK)
    assert np.max(err_default) < 0.05 * 6.0


def test_upwind_noise_degrades_its_skill_by_the_noise():
    # leads and issue times on the sensor's 10 Hz grid and the nominal lead D/U of 125 samples
    # (window=0: no cross-correlation lag between the samples): each forecast inside the lead is
    # one noisy sample, so RMSE(τ) = √(2 σ²) (two components)
    wind = _frozen_gust()
    sigma = 0.5
    leads = np.arange(0.5, 12.5 + 1e-9, 0.5)
    up = make_forecaster(f"upwind:150:noise={sigma}:memory=1e9:adapt=0:window=0:seed=4",
                         wind=wind)
    err = forecast_skill(up, wind, np.arange(0.0, 200.0, 0.1), leads, point=HOOK, every=2)
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(math.sqrt(2.0) * sigma, rel=0.05)
    assert np.all(err > 0.8 * math.sqrt(2.0) * sigma)


def _upwind_lead_from_the_cross_correlation_is_the_records_travel_time() -> None:
    # a gusty record travels at its own mean speed (the gust included), which the running mean
    # of the sensor misses: D/U is off by ~1 %, the cross-correlation lag is not
    wind = gust_record(seed=3, duration=200.0, t0=70.0)
    mean = wind.mean_velocity()
    grid, leads = np.arange(0.0, 110.0, 0.1), np.array([2.0, 5.0, 10.0])
    kw = {"point": HOOK, "warmup": 30.0, "every": 5}
    nominal = make_forecaster("upwind:150:window=0", wind=wind)
    err_nominal = forecast_skill(nominal, wind, grid, leads, **kw)
    up = make_forecaster("upwind:150", wind=wind)
    err = forecast_skill(up, wind, grid, leads, **kw)
    # the travel time from where the sensor is (upwind along the running mean's direction)
    travel = float((HOOK - up.sensor_position(HOOK))[:2] @ mean) / float(mean @ mean)
    assert abs(nominal.lead - travel) > 0.005 * travel
    assert up.lead == pytest.approx(travel, rel=2e-3)
    assert up.correlation > 0.95
    assert np.all(err < 0.5 * err_nominal)
    with pytest.raises(ControllerError, match="window must be 0"):
        make_forecaster("upwind:150:window=5")


def _upwind_on_decorrelated_turbulence_is_no_worse_than_persistence() -> None:
    # an upwind record that shares nothing with the hook's wind (another seed): the weights
    # learn to trust the hook's own measurement
    hook_wind = TurbulentWind(12.0, 0.15, seed=31, duration=600.0, z=25.0)
    other = TurbulentWind(12.0, 0.15, seed=32, duration=600.0, z=25.0)

    class Decorrelated(WindField):
        def velocity(self, t, z=10.0):
            return hook_wind.velocity(t, z)

        def velocity_at(self, t, points):
            pts = np.asarray(points, dtype=float).reshape(-1, 3)
            at_hook = np.abs(pts[:, 1]) < 1.0
            return np.where(at_hook[:, None], hook_wind.sample(np.full(len(pts), t), 25.0),
                            other.sample(np.full(len(pts), t), 25.0))

    wind = Decorrelated()
    grid, leads = np.arange(0.0, 600.0, 0.1), np.array([1.0, 2.0, 5.0, 10.0])
    kw = {"point": HOOK, "warmup": 200.0, "every": 5}
    err_u = forecast_skill(make_forecaster("upwind:150", wind=wind), wind, grid, leads, **kw)
    err_p = forecast_skill(PersistenceForecaster(), wind, grid, leads, **kw)
    assert np.all(err_u <= 1.02 * err_p)


def test_upwind_needs_the_field_and_the_hook():
    up = UpwindForecaster(100.0)
    with pytest.raises(ControllerError, match="wind field"):
        up.observe(0.0, [10.0, 0.0], hook_position=HOOK)
    up.reset(ConstantWind(10.0))
    with pytest.raises(ControllerError, match="hook position"):
        up.observe(0.0, [10.0, 0.0])
    with pytest.raises(ControllerError, match="distance"):
        UpwindForecaster(-5.0)


def test_kalman_zero_lead_forecast_error_is_its_innovation():
    wind = TurbulentWind(12.0, 0.15, seed=3, duration=300.0, z=25.0)
    f = KalmanForecaster()
    f.reset()
    grid = np.arange(0.0, 60.0, 0.1)
    w = wind.sample(grid, 25.0)
    f.observe(grid[0], w[0], hook_position=HOOK)
    for t, wk in zip(grid[1:], w[1:]):
        before = f.predict(t, np.array([0.0]))[0]
        f.observe(t, wk, hook_position=HOOK)
        assert f.innovation == pytest.approx(wk - before, abs=1e-12)


def test_kaimal_shaping_filter_fits_the_spectrum_shape():
    fit = kaimal_shaping_filter()
    assert fit.rms_log_error < 0.2  # |H|² within ~20 % of (1 + 6n)^(-5/3) over 4 decades


def _kalman_is_never_worse_than_persistence_on_held_out_turbulence(seed: int) -> None:
    wind = TurbulentWind(12.0, 0.15, seed=seed, duration=600.0, z=25.0)
    grid = np.arange(0.0, 600.0, 0.1)
    leads = np.array([0.1, 0.5, 1.0, 2.0, 5.0, 10.0])
    kw = {"warmup": 60.0, "every": 10, "z": 25.0}
    err_k = forecast_skill(make_forecaster("kalman"), wind, grid, leads, **kw)
    err_p = forecast_skill(make_forecaster("persistence"), wind, grid, leads, **kw)
    assert np.all(err_k <= err_p * 1.001)
    assert err_k[-1] < 0.85 * err_p[-1]  # at 10 s the conditional mean is clearly better


def test_forecast_specs_and_the_one_registry():
    from crane_pin.cli.simulate import FORECASTS
    from mpc.crane.controller import FORECASTS as MPC_FORECASTS

    assert FORECASTS == FORECASTER_NAMES == MPC_FORECASTS
    assert {"perfect", "persistence", "smoothing", "ar", "upwind", "kalman", "none"} == set(
        FORECASTER_NAMES)
    assert parse_forecast_spec("upwind:150:noise=0.3:rate=5") == (
        "upwind", {"distance": 150, "noise": 0.3, "rate": 5})
    assert parse_forecast_spec("kalman:ti=0.1") == ("kalman", {"ti": 0.1})
    f = make_forecaster("upwind:80:rate=2", wind=ConstantWind(8.0))
    assert (f.distance, f.rate) == (80.0, 2.0)
    for bad, why in (("upwind", "missing distance"), ("upwind:x", "not a finite number"),
                     ("ar:1", "unexpected argument"), ("oracle:3", "unknown forecaster"),
                     ("kalman:foo=1", "bad option"), ("upwind:100:noise=-1", "noise")):
        with pytest.raises(ControllerError, match=why):
            make_forecaster(bad, wind=ConstantWind(8.0))


def test_none_is_no_preview():
    f = make_forecaster("none")
    assert isinstance(f, NoPreviewForecaster) and isinstance(f, PersistenceForecaster)
    f.observe(0.0, [3.0, 1.0])
    assert f.predict(0.0, np.array([0.0, 5.0])) == pytest.approx(np.array([[3.0, 1.0]] * 2))


def test_time_reading_the_true_field_is_counted_apart():
    # the oracle's forecast and the simulated upwind sensor read the simulation's field: that
    # time is the plant's, and field_seconds holds it for the controller's timer to leave out
    import time

    class Slow(WindField):
        """A constant 10 m/s along x that takes 2 ms per reading."""

        def velocity(self, t, z=10.0):
            return np.array([10.0, 0.0])

        def velocity_at(self, t, points):
            time.sleep(0.002)
            return np.tile([10.0, 0.0], (len(np.asarray(points).reshape(-1, 3)), 1))

    wind = Slow()
    up = UpwindForecaster(50.0, window=0.0)
    up.reset(wind)
    t0 = time.perf_counter()
    up.observe(0.0, np.array([10.0, 0.0]), hook_position=HOOK)
    spent = time.perf_counter() - t0
    samples = len(up._record)  # back-filled over the lead: 5 s at 10 Hz
    assert samples >= 50
    assert 0.002 * samples <= up.field_seconds <= spent
    persistence = PersistenceForecaster()
    persistence.observe(0.0, np.array([10.0, 0.0]), hook_position=HOOK)
    persistence.predict(0.0, np.arange(3) * 0.1)
    assert persistence.field_seconds == 0.0  # it never reads the field
    oracle = PerfectForecaster(wind)
    oracle.observe(0.0, np.array([10.0, 0.0]), hook_position=HOOK)
    t0 = time.perf_counter()
    np.testing.assert_allclose(oracle.predict(0.0, np.arange(3) * 0.1), [[10.0, 0.0]] * 3)
    assert 0.0 < oracle.field_seconds <= time.perf_counter() - t0


@pytest.mark.parametrize("name", ["persistence", "none", "smoothing", "ar", "kalman"])
def test_reads_hook_is_false_only_where_the_hook_position_changes_nothing(name):
    # CraneMPC hands a forecaster with reads_hook False None for the hook position (it skips
    # working it out): observed with and without it, such a forecaster forecasts the same. The
    # Kalman filter takes the hook height for its length scale: it reads it
    with_hook, without = make_forecaster(name), make_forecaster(name)
    times = np.arange(0.0, 40.0, 0.5)
    for k, t in enumerate(times):
        w = np.array([10.0 + math.sin(0.7 * t), 2.0 * math.cos(0.3 * t)])
        with_hook.observe(t, w, hook_position=np.array([0.1 * k, -0.2 * k, 5.0 + 0.01 * k]))
        without.observe(t, w, hook_position=None)
    leads = np.arange(6) * 0.5
    same = np.array_equal(with_hook.predict(times[-1], leads), without.predict(times[-1], leads))
    assert same == (not with_hook.reads_hook)


@pytest.fixture(scope="module")
def skills(request: pytest.FixtureRequest) -> dict:
    """The selected tests below, two at a time in forked children (:func:`forked.fork_tests`:
    CPU-bound replays of long records, independent), longest first (at load ~4.5: 7.1, 5.2,
    3.4, 3.2, 2.2, 1.6, 1.3, 1.1, 1.1 s)."""
    return fork_tests(request, {
        "test_upwind_on_decorrelated_turbulence_is_no_worse_than_persistence":
        _upwind_on_decorrelated_turbulence_is_no_worse_than_persistence,
        "test_ar_fits_gauss_markov_and_reaches_optimal_error":
        _ar_fits_gauss_markov_and_reaches_optimal_error,
        "test_ar_beats_persistence_on_turbulence_over_2_to_5_s":
        _ar_beats_persistence_on_turbulence_over_2_to_5_s,
        "test_upwind_lead_from_the_cross_correlation_is_the_records_travel_time":
        _upwind_lead_from_the_cross_correlation_is_the_records_travel_time,
        "test_upwind_without_noise_on_a_frozen_field_equals_perfect_over_its_lead":
        _upwind_without_noise_on_a_frozen_field_equals_perfect_over_its_lead,
        "test_ar2_predicts_a_sinusoid": _ar2_predicts_a_sinusoid,
        "test_kalman_is_never_worse_than_persistence_on_held_out_turbulence":
        _kalman_is_never_worse_than_persistence_on_held_out_turbulence,
    })


def test_upwind_on_decorrelated_turbulence_is_no_worse_than_persistence(skills, request):
    outcome(skills[case_key(request.node)])


def test_ar_fits_gauss_markov_and_reaches_optimal_error(skills, request):
    outcome(skills[case_key(request.node)])


@pytest.mark.parametrize("seed", [1, 5])
def test_ar_beats_persistence_on_turbulence_over_2_to_5_s(seed, skills, request):
    outcome(skills[case_key(request.node)])


def test_upwind_lead_from_the_cross_correlation_is_the_records_travel_time(skills, request):
    outcome(skills[case_key(request.node)])


def test_upwind_without_noise_on_a_frozen_field_equals_perfect_over_its_lead(skills, request):
    outcome(skills[case_key(request.node)])


def test_ar2_predicts_a_sinusoid(skills, request):
    outcome(skills[case_key(request.node)])


@pytest.mark.parametrize("seed", [21, 22])
def test_kalman_is_never_worse_than_persistence_on_held_out_turbulence(seed, skills, request):
    outcome(skills[case_key(request.node)])
