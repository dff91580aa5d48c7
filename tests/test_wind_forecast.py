"""Wind forecasters: closed-form errors on simple signals; AR beats persistence on turbulence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from crane_pin.exceptions import ControllerError
from crane_pin.wind import (
    ARForecaster,
    ConstantWind,
    HarmonicWind,
    PerfectForecaster,
    PersistenceForecaster,
    RecordedWind,
    SmoothingForecaster,
    TurbulentWind,
    forecast_error,
    make_forecaster,
)


def _gauss_markov(n, a, seed):
    """Unit-variance AR(1) series u_{k+1} = a u_k + √(1 − a²) e_k (physics.md §3.4 item 2)."""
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


def test_ar_fits_gauss_markov_and_reaches_optimal_error():
    # AR(1) with a = e^{-Δ/T}, Δ = 0.5 s, T = 5 s. Optimal m-step error variance σ²(1 − a^{2m});
    # persistence's is 2σ²(1 − a^m) (physics.md §3.5). σ_x = 1, σ_y = 0.5.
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


def test_ar2_predicts_a_sinusoid():
    # a pure tone obeys x_{k+1} = 2 cos(ωΔ) x_k − x_{k−1} (plus an intercept for the mean)
    wind = HarmonicWind(6.0, 2.0, 0.1)
    ar = ARForecaster(order=2, lag=0.5, warmup=20.0)
    err = forecast_error(ar, wind, np.arange(0.0, 200.0, 0.1), np.arange(0.5, 5.01, 0.5), warmup=60)
    assert ar.theta[0, 1] == pytest.approx(2.0 * math.cos(2 * math.pi * 0.1 * 0.5), abs=1e-2)
    assert ar.theta[0, 2] == pytest.approx(-1.0, abs=1e-2)
    assert err < 0.01 * 2.0


@pytest.mark.parametrize("seed", [1, 5])
def test_ar_beats_persistence_on_turbulence_over_2_to_5_s(seed):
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
