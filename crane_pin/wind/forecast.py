"""Short-term wind forecasts: what a model-predictive controller sees of the future wind.

A :class:`Forecaster` is fed the wind measured at the hook (an anemometer on the trolley or the
block) with :meth:`~Forecaster.observe`, together with the hook position, and predicts the wind at
the hook at lead times ``τ`` ahead with :meth:`~Forecaster.predict`. Forecasters that read the
wind field itself — the oracle, or a sensor placed upwind in it — receive the field with
:meth:`~Forecaster.reset`. docs/physics.md §3.5–3.6 lists the options
implemented here:

* ``perfect``: the true future at the hook from the :class:`~crane_pin.wind.base.WindField` (an
  oracle, the upper bound a controller with ideal preview could reach),
* ``persistence``: the last measured value held (the standard baseline, Burton et al., *Wind
  Energy Handbook*, §2.9.1); ``none`` is the same, named for an MPC without preview,
* ``smoothing``: exponential smoothing of the measurements, held,
* ``ar``: an AR(p) model with intercept, fitted online by recursive least squares with
  exponential forgetting (Zhang et al. 2011), on samples ``Δ`` seconds apart and iterated forward;
  it contains the Gauss-Markov conditional mean ``ū + (u − ū) e^{−τ/T}`` as the case p = 1,
* ``upwind``: an anemometer or lidar beam ``D`` metres upwind of the hook; under Taylor's frozen
  turbulence the hook sees its record ``D/U`` seconds later (:class:`UpwindForecaster`),
* ``kalman``: a Kalman filter on a two-mode shaping filter fitted to the Kaimal spectrum plus a
  random-walk mean, forecasting the conditional mean (:class:`KalmanForecaster`).

:data:`FORECASTERS` is the one registry of forecaster names (the CLI derives its choices from
it); :func:`make_forecaster` builds one from a spec such as ``"upwind:150:noise=0.3"``.
:func:`forecast_skill` and :func:`forecast_error` replay a wind field through a forecaster and
return the RMS error per lead time or over a horizon.
"""

from __future__ import annotations

import abc
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from crane_pin.exceptions import ControllerError
from crane_pin.wind.base import WindField


def wind_at(wind: WindField, times: np.ndarray, point: np.ndarray | None, z: float) -> np.ndarray:
    """Wind [m/s] at the times ``times`` [s] at one point ``(x, y, z)`` [m], shape ``(n, 2)``.

    Without ``point`` (or for a field that depends on the height only) this is
    ``wind.sample(times, z)``; a spatial field is asked with its vectorised ``velocity_along``
    (times and points pairwise) where it has one, else point by point with
    :meth:`~crane_pin.wind.base.WindField.velocity_at`.
    """
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if point is None:
        return wind.sample(times, z)
    p = np.asarray(point, dtype=float).reshape(1, 3)
    if type(wind).velocity_at is WindField.velocity_at:  # height-only: the vectorised path
        return wind.sample(times, float(p[0, 2]))
    along = getattr(wind, "velocity_along", None)
    if along is not None:
        return np.asarray(along(times, np.repeat(p, times.size, axis=0)), dtype=float)
    return np.array([wind.velocity_at(float(t), p)[0] for t in times]).reshape(-1, 2)


class Forecaster(abc.ABC):
    """Predicts the horizontal wind ``(w_x, w_y)`` [m/s] at the hook from past measurements.

    Protocol: :meth:`reset` (optionally with the wind field, which only :attr:`needs_field`
    forecasters read), then :meth:`observe` at non-decreasing times and :meth:`predict`.
    """

    name: str = "forecaster"
    #: True for forecasters that read the wind field (the oracle, a sensor placed in the field):
    #: they must be given it with :meth:`reset`.
    needs_field: bool = False
    #: Time [s] spent reading the simulation's true wind field so far (the oracle's forecast,
    #: the simulated upwind sensor's samples; :meth:`read_field`). That is the plant's work -- a
    #: real sensor hands over a number -- so a controller's timer leaves it out of its own call
    #: time (e.g. :class:`mpc.crane.controller.CraneMPC`). It includes the lattice a spatial
    #: field builds on demand (~0.1 s when a sensor enters new cells).
    field_seconds: float = 0.0
    #: The same as this process' CPU time [s].
    field_cpu_seconds: float = 0.0
    #: False for forecasters whose :meth:`observe` ignores ``hook_position``: a caller may pass
    #: ``None`` instead of working it out (:class:`mpc.crane.controller.CraneMPC` then skips its
    #: hook position, a compiled call and two copies per step).
    reads_hook: bool = True

    def __init__(self) -> None:
        self.reset()

    def read_field(self, read: Callable[..., np.ndarray], *args) -> np.ndarray:
        """``read(*args)`` -- a reading of the true field, e.g. ``wind.velocity_at``, as
        ``float`` array -- with the time it takes added to :attr:`field_seconds` (wall) and
        :attr:`field_cpu_seconds`."""
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            return np.asarray(read(*args), dtype=float)
        finally:
            self.field_seconds += time.perf_counter() - t0
            self.field_cpu_seconds += time.process_time() - c0

    @abc.abstractmethod
    def reset(self, wind: WindField | None = None) -> None:
        """Forget every observation; ``wind`` is the field of the coming run (read only by the
        forecasters with :attr:`needs_field`)."""

    @abc.abstractmethod
    def observe(self, t: float, w_xy: np.ndarray, hook_position: np.ndarray | None = None) -> None:
        """Feed the wind ``w_xy`` (2,) [m/s] measured at the hook at time ``t`` [s]
        (non-decreasing) and the hook position ``(x, y, z)`` [m] at that time (used by the
        forecasters that place a sensor relative to the hook)."""

    @abc.abstractmethod
    def predict(self, t: float, times_ahead: np.ndarray) -> np.ndarray:
        """Forecast at ``t + τ`` for the lead times ``τ = times_ahead`` [s], shape ``(n, 2)``."""

    def error(
        self, wind: WindField, t_grid: np.ndarray, horizon: float | np.ndarray, z: float = 10.0
    ) -> float:
        """This forecaster's RMS error on ``wind`` (see :func:`forecast_error`) [m/s]."""
        return forecast_error(self, wind, t_grid, horizon, z=z)


class PerfectForecaster(Forecaster):
    """The true future wind at the hook (an oracle; ignores the measurements).

    It forecasts the field at the last observed hook position (held over the horizon), or at
    height ``z`` [m] above the origin before any hook position was given.
    """

    name = "perfect"
    needs_field = True

    def __init__(self, wind: WindField | None = None, z: float = 10.0) -> None:
        if wind is not None and not isinstance(wind, WindField):
            raise ControllerError(f"perfect forecaster needs a WindField, got {wind!r}")
        self.wind = wind
        self.z = float(z)
        super().__init__()

    def reset(self, wind: WindField | None = None) -> None:
        """Take the field of the coming run, if given; the oracle does not learn."""
        if wind is not None:
            if not isinstance(wind, WindField):
                raise ControllerError(f"perfect forecaster needs a WindField, got {wind!r}")
            self.wind = wind
        self._point: np.ndarray | None = None

    def observe(self, t: float, w_xy: np.ndarray, hook_position: np.ndarray | None = None) -> None:
        """Only the hook position is used: the oracle reads the wind field directly."""
        if hook_position is not None:
            self._point = np.asarray(hook_position, dtype=float).reshape(3)

    def predict(self, t: float, times_ahead: np.ndarray) -> np.ndarray:
        if self.wind is None:
            raise ControllerError("the perfect forecaster needs the wind field: reset(wind)")
        return self.read_field(wind_at, self.wind, t + np.asarray(times_ahead, dtype=float),
                               self._point, self.z)

    def __repr__(self) -> str:
        return f"PerfectForecaster({self.wind!r}, z={self.z:g} m)"


class _HeldForecaster(Forecaster):
    """Forecasters that hold one level ``self._level`` over the whole horizon."""

    reads_hook = False

    def reset(self, wind: WindField | None = None) -> None:
        self._level: np.ndarray | None = None
        self._t_last = -math.inf

    def predict(self, t: float, times_ahead: np.ndarray) -> np.ndarray:
        if self._level is None:
            raise ControllerError(f"{self.name} forecaster: predict() called before observe()")
        n = times_ahead.size if type(times_ahead) is np.ndarray else np.size(times_ahead)
        # a fresh array, the level's row repeated (np.tile: 6x the time, a broadcast assignment
        # into np.empty: 2x)
        return self._level[None].repeat(n, 0)


class PersistenceForecaster(_HeldForecaster):
    """``ŵ(t + τ) = w(t_last)``: the last measurement held."""

    name = "persistence"

    def observe(self, t: float, w_xy: np.ndarray, hook_position: np.ndarray | None = None) -> None:
        self._level = np.array(w_xy, dtype=float)
        self._t_last = float(t)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class NoPreviewForecaster(PersistenceForecaster):
    """``none``: no preview — the wind measured now is assumed to stay (persistence)."""

    name = "none"


class SmoothingForecaster(_HeldForecaster):
    """Exponential smoothing, held: ``s ← s + (1 − e^{−Δt/T_s}) (w − s)``, ``ŵ(t + τ) = s``.

    Parameters
    ----------
    time_constant : float
        Smoothing time constant ``T_s`` [s]; the gain uses the actual sample spacing ``Δt`` so
        irregular sampling is handled.
    """

    name = "smoothing"

    def __init__(self, time_constant: float = 2.0) -> None:
        if not (math.isfinite(time_constant) and time_constant > 0.0):
            raise ControllerError(f"smoothing time_constant must be > 0 s, got {time_constant!r}")
        self.time_constant = float(time_constant)
        super().__init__()

    def observe(self, t: float, w_xy: np.ndarray, hook_position: np.ndarray | None = None) -> None:
        w = np.asarray(w_xy, dtype=float)
        if self._level is None:
            self._level = w.copy()
        else:
            gain = 1.0 - math.exp(-max(t - self._t_last, 0.0) / self.time_constant)
            self._level += gain * (w - self._level)
        self._t_last = float(t)

    def __repr__(self) -> str:
        return f"SmoothingForecaster(time_constant={self.time_constant:g} s)"


class ARForecaster(Forecaster):
    """AR(p) forecaster fitted online by recursive least squares, one model per wind component.

    Model, for each component ``w`` (x and y) and lag spacing ``Δ``:
    ``w(t) = c + Σ_{i=1}^{p} a_i w(t − iΔ) + e(t)``. Every observation is one RLS update
    (``θ ← θ + k (w − φᵀθ)``, ``k = Pφ / (λ + φᵀPφ)``, ``P ← (P − k φᵀP) / λ``) with the regressor
    ``φ = [1, w(t − Δ), ..., w(t − pΔ)]`` interpolated from the measurement history and the
    forgetting factor ``λ = e^{−Δt/T_mem}``. Forecasts iterate the model forward in steps of ``Δ``
    from the latest measurement and interpolate linearly to the requested lead times. Until
    ``warmup`` seconds of history have been fitted, or if the fitted model is not stable (companion
    matrix spectral radius >= 1), it forecasts persistence.

    Parameters
    ----------
    order : int
        ``p``.
    lag : float
        Lag spacing ``Δ`` [s].
    memory : float
        Forgetting time constant ``T_mem`` [s].
    warmup : float
        Seconds of fitted data before the model is used [s].
    """

    name = "ar"
    reads_hook = False

    def __init__(
        self, order: int = 4, lag: float = 0.5, memory: float = 600.0, warmup: float = 30.0
    ) -> None:
        if int(order) < 1:
            raise ControllerError(f"ar order must be >= 1, got {order!r}")
        for label, value in (("lag", lag), ("memory", memory)):
            if not (math.isfinite(value) and value > 0.0):
                raise ControllerError(f"ar {label} must be > 0 s, got {value!r}")
        self.order = int(order)
        self.lag = float(lag)
        self.memory = float(memory)
        self.warmup = float(warmup)
        super().__init__()

    def reset(self, wind: WindField | None = None) -> None:
        n = self.order + 1
        # prior: persistence (a_1 = 1), weakly held so the data take over quickly
        self.theta = np.zeros((2, n))
        self.theta[:, 1] = 1.0
        self.P = np.tile(np.eye(n) * 10.0, (2, 1, 1))
        self._times: list[float] = []
        self._values: list[np.ndarray] = []
        self._t_first_fit: float | None = None
        self._t_last = -math.inf

    def _history(self, at: np.ndarray) -> np.ndarray:
        """Measured wind interpolated at the times ``at`` [s], shape ``(len(at), 2)``."""
        times = np.asarray(self._times)
        values = np.asarray(self._values)
        return np.column_stack(
            [np.interp(at, times, values[:, 0]), np.interp(at, times, values[:, 1])]
        )

    def observe(self, t: float, w_xy: np.ndarray, hook_position: np.ndarray | None = None) -> None:
        t = float(t)
        w = np.asarray(w_xy, dtype=float)
        if t <= self._t_last:  # a repeated time carries no new information for the fit
            if self._values:
                self._values[-1] = w
            return
        dt = t - self._t_last
        self._times.append(t)
        self._values.append(w)
        span = self.order * self.lag
        # keep just enough history for the regressors (plus one sample before the oldest lag)
        while len(self._times) > 2 and self._times[1] <= t - span:
            del self._times[0], self._values[0]
        self._t_last = t
        if self._times[0] > t - span:
            return  # not enough history for a full regressor yet
        lags = self._history(t - self.lag * np.arange(1, self.order + 1))  # (p, 2)
        forget = math.exp(-dt / self.memory)
        # both components at once: phi (2, p+1), P (2, p+1, p+1)
        phi = np.column_stack([np.ones(2), lags.T])
        p_phi = np.einsum("cij,cj->ci", self.P, phi)
        gain = p_phi / (forget + np.sum(phi * p_phi, axis=1))[:, None]
        self.theta += gain * (w - np.sum(phi * self.theta, axis=1))[:, None]
        p_new = (self.P - gain[:, :, None] * p_phi[:, None, :]) / forget
        self.P = 0.5 * (p_new + p_new.transpose(0, 2, 1))  # keep P symmetric against round-off
        if self._t_first_fit is None:
            self._t_first_fit = t

    def _stable(self, c: int) -> bool:
        a = self.theta[c, 1:]
        companion = np.zeros((self.order, self.order))
        companion[0] = a
        companion[1:, :-1] = np.eye(self.order - 1)
        return bool(np.max(np.abs(np.linalg.eigvals(companion))) < 1.0)

    def predict(self, t: float, times_ahead: np.ndarray) -> np.ndarray:
        if not self._times:
            raise ControllerError("ar forecaster: predict() called before observe()")
        tau = np.asarray(times_ahead, dtype=float)
        w_last = self._values[-1]
        ready = self._t_first_fit is not None and self._t_last - self._t_first_fit >= self.warmup
        if not ready or tau.size == 0:
            return np.tile(w_last, (tau.size, 1))
        t_ref = self._t_last
        steps = max(int(math.ceil((t - t_ref + float(np.max(tau))) / self.lag)), 1)
        # window [w(t_ref), w(t_ref − Δ), ...] then extended forward with model predictions
        window = self._history(t_ref - self.lag * np.arange(self.order)).T  # (2, p)
        out = np.empty((tau.size, 2))
        grid = t_ref + self.lag * np.arange(steps + 1)
        for c in range(2):
            if not self._stable(c):
                out[:, c] = w_last[c]
                continue
            c0, a = self.theta[c, 0], self.theta[c, 1:]
            hist = list(window[c])
            path = [w_last[c]]
            for _ in range(steps):
                nxt = c0 + a @ np.asarray(hist)
                path.append(nxt)
                hist = [nxt, *hist[:-1]]
            out[:, c] = np.interp(t + tau, grid, path)
        return out

    def __repr__(self) -> str:
        return (
            f"ARForecaster(order={self.order}, lag={self.lag:g} s, memory={self.memory:g} s, "
            f"warmup={self.warmup:g} s)"
        )


class _Series:
    """A time series of 2-vectors in preallocated arrays: appends and drops of old samples in
    amortised O(1), the live part a view (no list-to-array conversion per observation)."""

    def __init__(self, capacity: int = 256) -> None:
        self._t = np.empty(capacity)
        self._v = np.empty((capacity, 2))
        self._lo = self._hi = 0

    def __len__(self) -> int:
        return self._hi - self._lo

    @property
    def times(self) -> np.ndarray:
        """Sample times [s] (a view)."""
        return self._t[self._lo:self._hi]

    @property
    def values(self) -> np.ndarray:
        """Samples ``(n, 2)`` (a view)."""
        return self._v[self._lo:self._hi]

    def append(self, t: float, v: np.ndarray) -> None:
        """Add one sample at the end."""
        if self._hi == self._t.size:
            n = len(self)
            if 2 * n > self._t.size:  # more than half live: grow, else compact in place
                self._t = np.concatenate([self._t, np.empty(self._t.size)])
                self._v = np.concatenate([self._v, np.empty_like(self._v)])
            self._t[:n] = self._t[self._lo:self._hi]
            self._v[:n] = self._v[self._lo:self._hi]
            self._lo, self._hi = 0, n
        self._t[self._hi] = t
        self._v[self._hi] = v
        self._hi += 1

    def drop_before(self, t: float) -> None:
        """Forget the samples before ``t`` but the last of them (and never the last two)."""
        before = int(np.searchsorted(self.times, t))
        self._lo += max(0, min(before - 1, len(self) - 2))


#: Lag search range of the upwind lead estimate, in units of ``D/U`` [-].
XCORR_RANGE = (0.5, 1.5)
#: Shortest span of hook measurements [s] the lag is estimated from.
XCORR_MIN_SPAN = 15.0
#: Peak correlation [-] below which the lag estimate is not trusted (``D/U`` is used): 150 m
#: apart in Kaimal turbulence (12 m/s, 15 %, coherence ``exp(−a f D/U)``) the peak is ~0.5 and
#: broad, its lag scattering by ±2 s even over 10 min, while a record advected frozen (or with
#: 0.5 m/s sensor noise) peaks at 0.76–1.0 within a few hundredths of a second of ``D/U``.
XCORR_MIN_CORR = 0.6
#: Period of the lag re-estimation [s].
XCORR_EVERY = 1.0


class UpwindForecaster(Forecaster):
    """An anemometer (or a lidar beam) ``distance`` metres upwind of the hook.

    The sensor sits at hook height, ``D = distance`` upwind of the hook along the current mean
    wind direction ``ê = w̄/|w̄|``, i.e. at ``hook − D ê``, and is sampled at ``rate`` [Hz] with
    white noise of standard deviation ``noise`` [m/s] on each component. Under Taylor's frozen
    turbulence (docs/physics.md §3.6: ``u(x, t) ≈ u(x − U τ ê, t − τ)``) the hook sees the sensor's
    record ``r`` ``L = D / U`` seconds later. The forecast at lead ``τ`` is the linear estimate

        ŵ(t + τ) = w̄ + a(τ) (w(t) − w̄) + b(τ) (r(t + min(τ − L, 0)) − w̄)

    from the hook's own measurement ``w(t)`` and the upwind record advected to the hook (beyond
    the lead, its latest sample). The weights ``a, b`` per lead (on a grid of ``step`` up to
    ``horizon`` seconds, interpolated between) are fitted online by recursive least squares
    with exponential forgetting ``memory`` on the pairs the past already resolves, starting from
    the frozen-field prior ``a = 0, b = 1``. They learn the coherence: on a frozen field they stay
    at the prior (the forecast is the advected record, exact over the lead); in turbulence that
    decorrelates over ``D`` (coherence ``exp(−a f D/U)``) they shift weight to the hook's own
    measurement, so the sensor never costs skill. ``adapt=0`` keeps the prior (the pure advected
    record).

    The mean wind ``w̄`` (direction and speed ``U``) is estimated online: started from the first
    hook measurement, then exponentially averaged over the sensor's samples with the time
    constant ``memory``. The lead ``L`` is the lag that maximises the cross-correlation of the
    hook's measurements with the upwind record over the last ``window`` seconds (searched over
    :data:`XCORR_RANGE` × ``D/U`` on the sensor's sample grid, refined between the neighbours of
    the peak, re-estimated every :data:`XCORR_EVERY` s once :data:`XCORR_MIN_SPAN` s of hook
    measurements are in), and ``D/U`` while there is no estimate or the peak correlation is
    below :data:`XCORR_MIN_CORR`: a record's advection speed is its own mean, which the running
    mean of a few minutes misses by several per cent in a gusty record (a 1 s lead error on
    150 m), while the cross-correlation peak sits at the travel time itself (Taylor's
    hypothesis as a measurement). At the first observation the record is back-filled over
    ``XCORR_RANGE[1]`` leads (the sensor has been running before the controller starts).

    Parameters
    ----------
    distance : float
        ``D`` [m], > 0.
    noise : float
        Sensor noise standard deviation [m/s] per component, >= 0.
    rate : float
        Sample rate [Hz], > 0.
    memory : float
        Time constant of the running mean and of the weights' forgetting [s].
    adapt : int
        1: fit the weights online; 0: keep the frozen-field prior.
    horizon, step : float
        Lead grid of the weights [s].
    min_speed : float
        Speed [m/s] below which the lead is taken as ``D / min_speed``.
    window : float
        Cross-correlation window of the lead estimate [s]; 0: the lead is ``D/U`` only.
    seed : int
        Seed of the sensor noise.
    """

    name = "upwind"
    needs_field = True

    def __init__(self, distance: float, noise: float = 0.0, rate: float = 10.0,
                 memory: float = 600.0, adapt: int = 1, horizon: float = 10.0,
                 step: float = 0.5, min_speed: float = 1.0, window: float = 120.0,
                 seed: int = 0) -> None:
        for label, value in (("distance", distance), ("rate", rate), ("memory", memory),
                             ("horizon", horizon), ("step", step), ("min_speed", min_speed)):
            if not (math.isfinite(float(value)) and float(value) > 0.0):
                raise ControllerError(f"upwind {label} must be finite and > 0, got {value!r}")
        if not (math.isfinite(float(window)) and (float(window) == 0.0
                                                  or float(window) >= XCORR_MIN_SPAN)):
            raise ControllerError(f"upwind window must be 0 (off) or >= {XCORR_MIN_SPAN:g} s, "
                                  f"got {window!r}")
        self.window = float(window)
        if not (math.isfinite(float(noise)) and float(noise) >= 0.0):
            raise ControllerError(f"upwind noise must be finite and >= 0 m/s, got {noise!r}")
        if adapt not in (0, 1):
            raise ControllerError(f"upwind adapt must be 0 or 1, got {adapt!r}")
        self.distance, self.noise, self.rate = float(distance), float(noise), float(rate)
        self.memory, self.min_speed, self.seed = float(memory), float(min_speed), int(seed)
        self.adapt = bool(adapt)
        self.grid = float(step) * np.arange(int(math.floor(horizon / step + 1e-9)) + 1)
        self.wind: WindField | None = None
        super().__init__()

    def reset(self, wind: WindField | None = None) -> None:
        if wind is not None:
            if not isinstance(wind, WindField):
                raise ControllerError(f"upwind forecaster needs a WindField, got {wind!r}")
            self.wind = wind
        self._rng = np.random.default_rng(self.seed)
        self._record = _Series()  # the upwind sensor's samples
        self._hook = _Series()  # the hook's measurements
        self._mean: np.ndarray | None = None
        self._next = -math.inf
        n = self.grid.size
        # weights per (component, lead): θ = [a, b], prior the frozen field
        self.theta = np.zeros((2, n, 2))
        self.theta[:, :, 1] = 1.0
        self._P = np.tile(np.eye(2) * 0.1, (2, n, 1, 1))
        self._t_fit = -math.inf
        self._lag: float | None = None
        self._t_lag = -math.inf
        #: peak cross-correlation of the last lead estimate (``nan`` before one) [-]
        self.correlation = math.nan

    @property
    def nominal_lead(self) -> float:
        """``D / max(U, min_speed)`` [s] from the running mean (``nan`` before the first
        observation)."""
        if self._mean is None:
            return math.nan
        return self.distance / max(float(np.hypot(*self._mean)), self.min_speed)

    @property
    def lead(self) -> float:
        """Current preview [s]: the cross-correlation lag, or :attr:`nominal_lead` without one."""
        return self.nominal_lead if self._lag is None else self._lag

    def _estimate_lag(self, t: float) -> None:
        """Lead from the peak of the normalised cross-correlation (both components) of the
        hook's measurements in the window with the upwind record lagged by the candidates."""
        from scipy.optimize import minimize_scalar  # deferred: scipy.optimize is slow to import

        ht, hw, rt, rw = self._arrays()
        j_lo = int(math.ceil(XCORR_RANGE[0] * self.nominal_lead * self.rate))
        j_hi = int(math.floor(XCORR_RANGE[1] * self.nominal_lead * self.rate))
        # the window on the sensor's sample grid (uniform at ``rate``), late enough that every
        # candidate lag finds its record
        first = max(int(np.searchsorted(rt, max(t - self.window, ht[0]) - 1e-9)), j_hi)
        last = int(np.searchsorted(rt, t + 1e-9))
        n = last - first
        if j_hi - j_lo < 2 or n < 3 or rt[last - 1] - rt[first] < XCORR_MIN_SPAN:
            return
        self._t_lag = t
        tk = rt[first:last]
        a = np.column_stack([np.interp(tk, ht, hw[:, c]) for c in range(2)])
        a -= a.mean(axis=0)
        a_norm = float(np.sum(a * a))
        if a_norm <= 0.0:
            return  # a steady wind at the hook says nothing about the lag
        # integer lags j_hi .. j_lo: sliding sums over the record segment
        seg = rw[first - j_hi:last - j_lo]
        num = sum(np.correlate(seg[:, c], a[:, c], mode="valid") for c in range(2))
        csum = np.vstack([np.zeros(2), np.cumsum(seg, axis=0)])
        csq = np.concatenate([[0.0], np.cumsum(np.sum(seg * seg, axis=1))])
        s1 = csum[n:] - csum[:-n]
        var = (csq[n:] - csq[:-n]) - np.sum(s1 * s1, axis=1) / n
        rho = num / np.sqrt(np.maximum(var, 1e-300) * a_norm)  # [m] is lag (j_hi − m) / rate
        m = int(np.argmax(rho))
        self.correlation = float(rho[m])
        if rho[m] < XCORR_MIN_CORR or m in (0, rho.size - 1):
            self._lag = None  # no clear peak inside the range: the nominal lead
            return

        def corr(lag: float) -> float:
            b = np.column_stack([np.interp(tk - lag, rt, rw[:, c]) for c in range(2)])
            b -= b.mean(axis=0)
            return float(np.sum(a * b) / math.sqrt(max(float(np.sum(b * b)), 1e-300) * a_norm))

        # between the grid neighbours of the peak the record is interpolated linearly, so the
        # correlation is smooth there: a bounded scalar search finds the peak to 1 µs
        peak = (j_hi - m) / self.rate
        best = minimize_scalar(lambda lag: -corr(lag), method="bounded",
                               bounds=(peak - 1.0 / self.rate, peak + 1.0 / self.rate),
                               options={"xatol": 1e-6})
        self._lag = float(best.x)
        self.correlation = float(-best.fun)

    def sensor_position(self, hook_position: np.ndarray) -> np.ndarray:
        """Where the sensor is now: ``hook − D ê`` at hook height [m]."""
        e = self._mean / max(float(np.hypot(*self._mean)), 1e-9)
        p = np.asarray(hook_position, dtype=float).reshape(3).copy()
        p[:2] -= self.distance * e
        return p

    def _sample(self, t: float, point: np.ndarray) -> np.ndarray:
        w = self.read_field(self.wind.velocity_at, t, point.reshape(1, 3)).reshape(2)
        if self.noise > 0.0:
            w = w + self.noise * self._rng.standard_normal(2)
        return w

    def _arrays(self) -> tuple[np.ndarray, ...]:
        """The histories as arrays (converted once per observation)."""
        return self._hook.times, self._hook.values, self._record.times, self._record.values

    def _features(self, t_issue: np.ndarray, leads: np.ndarray) -> np.ndarray:
        """Per issue time and component ``[w(t) − w̄, r(t + min(τ − L, 0)) − w̄]``, ``(n, 2, 2)``."""
        ht, hw, rt, rw = self._arrays()
        at = t_issue + np.minimum(leads - self.lead, 0.0)
        x = np.empty((np.size(t_issue), 2, 2))
        for c in range(2):
            x[:, c, 0] = np.interp(t_issue, ht, hw[:, c]) - self._mean[c]
            x[:, c, 1] = np.interp(at, rt, rw[:, c]) - self._mean[c]
        return x

    def _fit(self, t: float) -> None:
        """One RLS update per (component, lead) on the pair that ends now: target ``w(t)``,
        features at the issue time ``t − τ``."""
        ok = t - self.grid >= self._hook.times[0]
        if not np.any(ok):
            return
        x = self._features(t - self.grid[ok], self.grid[ok])  # (m, 2 components, 2)
        y = self._hook.values[-1] - self._mean  # (2,)
        forget = math.exp(-max(t - self._t_fit, 0.0) / self.memory)
        for c in range(2):
            th, P, phi = self.theta[c, ok], self._P[c, ok], x[:, c, :]
            p_phi = np.einsum("nij,nj->ni", P, phi)
            gain = p_phi / (forget + np.sum(phi * p_phi, axis=1))[:, None]
            th = th + gain * (y[c] - np.sum(phi * th, axis=1))[:, None]
            P = (P - gain[:, :, None] * p_phi[:, None, :]) / forget
            self.theta[c, ok] = th
            self._P[c, ok] = 0.5 * (P + P.transpose(0, 2, 1))
        self._t_fit = t

    def observe(self, t: float, w_xy: np.ndarray, hook_position: np.ndarray | None = None) -> None:
        if self.wind is None:
            raise ControllerError("the upwind forecaster needs the wind field: reset(wind) "
                                  "(the MPC passes the simulator's field)")
        if hook_position is None:
            raise ControllerError("the upwind forecaster needs the hook position: "
                                  "observe(t, w_xy, hook_position=...)")
        t = float(t)
        w_hook = np.array(w_xy, dtype=float).reshape(2)
        step = 1.0 / self.rate
        if self._mean is None:
            self._mean = w_hook.copy()
            self._t_fit = t
            # back-fill: the sensor has been recording for the lag search range already
            back = XCORR_RANGE[1] * self.lead if self.window > 0.0 else self.lead
            self._next = math.ceil((t - back - step) * self.rate - 1e-9) / self.rate
        gain = 1.0 - math.exp(-step / self.memory)
        while self._next <= t + 1e-9:
            ts = self._next
            w = self._sample(ts, self.sensor_position(hook_position))
            self._record.append(ts, w)
            self._mean += gain * (w - self._mean)
            self._next = round((ts + step) * self.rate) / self.rate
        if len(self._hook) and t <= self._hook.times[-1]:
            self._hook.values[-1] = w_hook
        else:
            self._hook.append(t, w_hook)
        if self.window > 0.0 and t >= self._t_lag + XCORR_EVERY - 1e-9:
            self._estimate_lag(t)
        if self.adapt and len(self._hook) > 1:
            self._fit(t)
        # keep the histories the lead, the lag search and the lead grid need
        keep = max(2.0 * max(self.lead, XCORR_RANGE[1] * self.nominal_lead) + self.window,
                   float(self.grid[-1])) + 2.0 * step + 1.0
        self._record.drop_before(t - keep)
        self._hook.drop_before(t - keep)

    def predict(self, t: float, times_ahead: np.ndarray) -> np.ndarray:
        if not len(self._record):
            raise ControllerError("upwind forecaster: predict() called before observe()")
        tau = np.asarray(times_ahead, dtype=float).reshape(-1)
        t_issue = float(self._hook.times[-1])
        leads = float(t) + tau - t_issue  # from the last hook measurement
        x = self._features(np.full(tau.size, t_issue), leads)  # (n, 2, 2)
        out = np.empty((tau.size, 2))
        for c in range(2):
            a = np.interp(leads, self.grid, self.theta[c, :, 0])
            b = np.interp(leads, self.grid, self.theta[c, :, 1])
            out[:, c] = self._mean[c] + a * x[:, c, 0] + b * x[:, c, 1]
        return out

    def __repr__(self) -> str:
        return (f"UpwindForecaster(distance={self.distance:g} m, noise={self.noise:g} m/s, "
                f"rate={self.rate:g} Hz, memory={self.memory:g} s, adapt={int(self.adapt)}, "
                f"window={self.window:g} s)")


@dataclass(frozen=True)
class ShapingFilter:
    """Two first-order modes whose sum has the Kaimal spectrum's shape, in time units ``T = L/V``.

    ``u'(t) = r_1 ξ_1 + r_2 ξ_2``, ``dξ_i = −λ_i ξ_i dt + λ_i dW`` with ``λ_i = 1 / (a_i T)``: the
    transfer function ``H(s) = r_1/(1 + a_1 T s) + r_2/(1 + a_2 T s)`` from the white noise.
    ``a_1, a_2, r_2/r_1`` are fitted (least squares on ``log |H|²``, normalised at ``f = 0``) to
    ``(1 + 6 n)^{−5/3}`` over ``n = f T`` in ``[1e−3, 10]`` (docs/physics.md §3.2 and §3.4 item 2
    suggest such a low-order fit); ``rms_log_error`` is the fit's RMS error of ``ln S``.
    """

    a: tuple[float, float]
    r: tuple[float, float]
    rms_log_error: float


@functools.lru_cache(maxsize=1)
def kaimal_shaping_filter() -> ShapingFilter:
    """The two-mode fit of the Kaimal spectrum shape (see :class:`ShapingFilter`), cached."""
    from scipy.optimize import least_squares  # deferred: scipy.optimize is slow to import

    n = np.logspace(-3.0, 1.0, 200)
    target = -5.0 / 3.0 * np.log1p(6.0 * n)
    s = 2j * np.pi * n

    def residual(p: np.ndarray) -> np.ndarray:
        a1, a2, r2 = math.exp(p[0]), math.exp(p[1]), p[2]
        h = 1.0 / (1.0 + a1 * s) + r2 / (1.0 + a2 * s)
        return np.log(np.abs(h) ** 2 / (1.0 + r2) ** 2) - target

    sol = least_squares(residual, [0.0, -2.0, 0.3])
    a1, a2 = math.exp(sol.x[0]), math.exp(sol.x[1])
    return ShapingFilter(a=(a1, a2), r=(1.0, float(sol.x[2])),
                         rms_log_error=float(np.sqrt(np.mean(sol.fun ** 2))))


class KalmanForecaster(Forecaster):
    """Kalman filter on a state-space wind model; forecasts its conditional mean.

    Per horizontal component the state is ``[m, ξ_1, ξ_2]``: the mean wind ``m`` as a random walk
    (intensity ``σ_m² = (mean_drift σ)² / T`` with ``T = L/V``) and the turbulence
    ``u' = r·ξ`` as the two-mode shaping filter fitted to the Kaimal spectrum
    (:func:`kaimal_shaping_filter`) with time scale ``T = L/V``, scaled to the variance ``σ²``
    (``σ = ti · V``). ``V = |m̂|`` is the estimated mean speed (the model is rebuilt after an
    update that moves ``L/V`` by more than 2 %); ``L`` is the IEC Kaimal length scale
    ``8.1 · 0.7 min(z, 60 m)`` at the hook height ``z`` unless ``length`` is given. The
    measurement is ``w = m + u' + v`` with white noise ``v`` of standard deviation ``noise``.
    Each :meth:`observe` is one exact discrete prediction over the time since the last
    observation (the modes' transition
    ``e^{−λΔ}`` and their covariance in closed form) and one update; :attr:`innovation` is
    ``w − ŵ⁻``, the error of the forecast made at the previous observation for this one.

    :meth:`predict` returns the conditional mean ``m̂ + Σ r_i ξ̂_i e^{−λ_i (t + τ − t_k)}`` from
    the last update at ``t_k``.

    Not :mod:`filterpy`: its ``KalmanFilter`` runs the same four matrix equations in numpy; the
    modal model here needs its transition and noise re-discretised at every irregular step, so
    the filter is written out (and the project gains no dependency for twenty lines).

    Parameters
    ----------
    ti : float
        Turbulence intensity ``σ/V`` assumed for both components [-].
    length : float, optional
        Turbulence length scale ``L`` [m] (default: IEC Kaimal at the hook height).
    noise : float
        Measurement noise [m/s].
    mean_drift : float
        Random-walk intensity of the mean as a fraction of ``σ`` per ``√T`` [-].
    z : float
        Hook height [m] used until :meth:`observe` gives the hook position.
    """

    name = "kalman"

    def __init__(self, ti: float = 0.15, length: float | None = None, noise: float = 0.05,
                 mean_drift: float = 0.1, z: float = 10.0) -> None:
        for label, value in (("ti", ti), ("noise", noise), ("mean_drift", mean_drift),
                             ("z", z), ("length", 1.0 if length is None else length)):
            if not (math.isfinite(float(value)) and float(value) > 0.0):
                raise ControllerError(f"kalman {label} must be finite and > 0, got {value!r}")
        self.ti, self.noise, self.mean_drift = float(ti), float(noise), float(mean_drift)
        self.length = None if length is None else float(length)
        self.z = float(z)
        shaping = kaimal_shaping_filter()
        self._a = np.array(shaping.a)
        self._r = np.array([0.0, *shaping.r])  # output row over [m, ξ1, ξ2]
        self._c = np.array([1.0, *shaping.r])
        super().__init__()

    def reset(self, wind: WindField | None = None) -> None:
        self._x: np.ndarray | None = None  # (2, 3): one state per component
        self._P: np.ndarray | None = None  # (2, 3, 3)
        self._t_last = -math.inf
        self._T_used = math.nan
        self.innovation = np.full(2, np.nan)

    def _length(self) -> float:
        if self.length is not None:
            return self.length
        return 8.1 * 0.7 * min(max(self.z, 1e-3), 60.0)

    def _model(self, speed: float) -> None:
        """Rates ``λ_i``, unit-noise intensity ``q`` and mean-drift intensity at speed ``V``."""
        T = self._length() / max(speed, 0.5)
        lam = 1.0 / (self._a * T)
        self._lam = lam
        sigma = self.ti * max(speed, 0.5)
        # stationary covariance of the modes for unit white-noise intensity: λ_i λ_j/(λ_i + λ_j)
        p_unit = np.outer(lam, lam) / np.add.outer(lam, lam)
        r = self._r[1:]
        self._q = sigma ** 2 / float(r @ p_unit @ r)
        self._q_mean = (self.mean_drift * sigma) ** 2 / T
        self._P_stationary = self._q * p_unit
        self._T_used = T

    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        lam = self._lam
        F = np.diag([1.0, *np.exp(-lam * dt)])
        lsum = np.add.outer(lam, lam)
        Q = np.zeros((3, 3))
        Q[0, 0] = self._q_mean * dt
        Q[1:, 1:] = self._q * np.outer(lam, lam) * -np.expm1(-lsum * dt) / lsum
        return F, Q

    def observe(self, t: float, w_xy: np.ndarray, hook_position: np.ndarray | None = None) -> None:
        t = float(t)
        w = np.asarray(w_xy, dtype=float).reshape(2)
        if hook_position is not None:
            self.z = float(np.asarray(hook_position, dtype=float).reshape(3)[2])
        R = self.noise ** 2
        if self._x is None:
            self._model(float(np.hypot(*w)))
            self._x = np.zeros((2, 3))
            self._x[:, 0] = w
            self._P = np.zeros((2, 3, 3))
            self._P[:, 1:, 1:] = self._P_stationary
            self._P[:, 0, 0] = self._P_stationary.sum()  # the mean is as uncertain as u'
        elif t > self._t_last:
            F, Q = self._transition(t - self._t_last)
            self._x = self._x @ F.T
            self._P = F @ self._P @ F.T + Q
        c = self._c
        prior = self._x @ c
        self.innovation = w - prior
        pc = self._P @ c  # (2, 3)
        s = pc @ c + R  # (2,)
        gain = pc / s[:, None]
        self._x = self._x + gain * self.innovation[:, None]
        P = self._P - gain[:, :, None] * pc[:, None, :]
        self._P = 0.5 * (P + P.transpose(0, 2, 1))
        self._t_last = t
        # re-fit the time scale to the mean speed for the next step (after the update, so that
        # predict() and the next prediction step use the same model)
        speed = float(np.hypot(*self._x[:, 0]))
        if abs(self._length() / max(speed, 0.5) - self._T_used) > 0.02 * self._T_used:
            self._model(speed)

    def predict(self, t: float, times_ahead: np.ndarray) -> np.ndarray:
        if self._x is None:
            raise ControllerError("kalman forecaster: predict() called before observe()")
        h = np.maximum(float(t) + np.asarray(times_ahead, dtype=float).reshape(-1)
                       - self._t_last, 0.0)
        decay = np.exp(-np.outer(h, self._lam)) * self._r[1:]  # (n, 2)
        return self._x[:, 0][None, :] + decay @ self._x[:, 1:].T

    def __repr__(self) -> str:
        length = "IEC" if self.length is None else f"{self.length:g} m"
        return (f"KalmanForecaster(ti={self.ti:g}, L={length}, noise={self.noise:g} m/s, "
                f"mean_drift={self.mean_drift:g})")


@dataclass(frozen=True)
class ForecasterKind:
    """One registry entry: the class, its positional arguments (after ``NAME:``) and a help line."""

    cls: type
    positional: tuple[str, ...]
    help: str


#: The one registry of forecaster names: ``name → ForecasterKind``.
FORECASTERS: dict[str, ForecasterKind] = {
    "perfect": ForecasterKind(PerfectForecaster, (), "the true future at the hook (an oracle)"),
    "persistence": ForecasterKind(PersistenceForecaster, (), "the last measurement held"),
    "smoothing": ForecasterKind(SmoothingForecaster, (),
                                "exponential smoothing, held [:time_constant=2]"),
    "ar": ForecasterKind(ARForecaster, (),
                         "AR(p) by recursive least squares [:order=4][:lag=0.5][:memory=600]"),
    "upwind": ForecasterKind(UpwindForecaster, ("distance",),
                             "upwind:DIST[:noise=SIGMA][:rate=HZ][:adapt=1][:window=120] sensor "
                             "DIST m upwind of the hook"),
    "kalman": ForecasterKind(KalmanForecaster, (),
                             "Kalman filter on a Kaimal shaping filter [:ti=0.15][:length=L]"
                             "[:noise=0.05]"),
    "none": ForecasterKind(NoPreviewForecaster, (), "no preview: the wind now is held"),
}
#: Forecaster names, in registry order.
FORECASTER_NAMES: tuple[str, ...] = tuple(FORECASTERS)
#: Help text for ``--forecast``.
FORECAST_HELP = "Wind forecast the MPC uses: " + "; ".join(
    f"{name}: {kind.help}" for name, kind in FORECASTERS.items())


def _option_value(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(text)
    return int(value) if value.is_integer() and "." not in text and "e" not in text.lower() \
        else value


def parse_forecast_spec(spec: str) -> tuple[str, dict[str, float]]:
    """``"NAME[:ARG...][:KEY=VALUE...]"`` → ``(name, keyword arguments)``.

    Raises :class:`ControllerError` naming the spec and the bad part.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ControllerError(f"forecast spec must be a non-empty string, got {spec!r}")
    name, *parts = spec.strip().split(":")
    if name not in FORECASTERS:
        raise ControllerError(f"unknown forecaster {name!r} in {spec!r}; expected one of "
                              f"{', '.join(FORECASTER_NAMES)}")
    kind = FORECASTERS[name]
    kw: dict[str, float] = {}
    positional = list(kind.positional)
    for part in parts:
        key, eq, text = part.partition("=")
        if not eq:
            if not positional:
                raise ControllerError(f"forecast {spec!r}: unexpected argument {part!r}")
            key, text = positional.pop(0), part
        try:
            kw[key.strip()] = _option_value(text.strip())
        except ValueError:
            raise ControllerError(f"forecast {spec!r}: {key.strip()}={text!r} is not a finite "
                                  "number") from None
    if positional:
        raise ControllerError(f"forecast {spec!r}: missing {', '.join(positional)} "
                              f"({kind.help})")
    return name, kw


def make_forecaster(name: str, wind: WindField | None = None, **kw: float) -> Forecaster:
    """Forecaster from a name or spec (:data:`FORECASTERS`), e.g. ``"ar"``, ``"upwind:150"``.

    ``wind`` is the field for the forecasters that read it (``perfect`` needs it now;
    ``upwind`` can also receive it later with :meth:`Forecaster.reset`). Keyword arguments go to
    the class on top of those in the spec (``z`` for perfect and kalman; ``time_constant`` for
    smoothing; ``order``, ``lag``, ``memory``, ``warmup`` for ar; ``distance``, ``noise``,
    ``rate``, ``memory``, ``adapt``, ``horizon``, ``step``, ``window``, ``seed`` for upwind; ``ti``,
    ``length``, ``noise``, ``mean_drift`` for kalman).
    """
    kind_name, spec_kw = parse_forecast_spec(name)
    kind = FORECASTERS[kind_name]
    if kind_name == "perfect" and wind is None:
        raise ControllerError("the perfect forecaster needs the wind field (wind=...)")
    try:
        forecaster = kind.cls(**{**spec_kw, **kw})
    except TypeError as err:
        raise ControllerError(f"forecaster {name!r}: bad option: {err}") from None
    if wind is not None and forecaster.needs_field:
        forecaster.reset(wind)
    return forecaster


def forecast_skill(
    forecaster: Forecaster,
    wind: WindField,
    t_grid: np.ndarray,
    leads: np.ndarray,
    *,
    z: float = 10.0,
    point: np.ndarray | None = None,
    warmup: float = 0.0,
    every: int = 1,
) -> np.ndarray:
    """RMS forecast error [m/s] per lead time of ``forecaster`` replaying ``wind``.

    The forecaster is reset with the field, then fed the wind at the hook — at ``point``
    ``(x, y, z)`` [m] if given (and that position as the hook position), else at height ``z`` —
    at every time of ``t_grid`` [s]. At every ``every``-th time after ``t_grid[0] + warmup`` it
    forecasts the lead times ``leads`` [s], compared with the true wind at the hook at ``t + τ``:

        RMSE(τ) = √( mean over issue times of |ŵ(t + τ) − w(t + τ)|² ).
    """
    t_grid = np.asarray(t_grid, dtype=float)
    leads = np.atleast_1d(np.asarray(leads, dtype=float))
    if leads.size == 0 or t_grid.size < 2:
        raise ControllerError("forecast skill needs >= 2 grid times and at least one lead time")
    hook = None if point is None else np.asarray(point, dtype=float).reshape(3)
    measured = wind_at(wind, t_grid, hook, z)
    forecaster.reset(wind)
    squared = np.zeros(leads.size)
    count = 0
    t_start = t_grid[0] + warmup
    for i, t in enumerate(t_grid):
        forecaster.observe(t, measured[i], hook_position=hook)
        if t >= t_start and i % every == 0:
            err = forecaster.predict(t, leads) - wind_at(wind, t + leads, hook, z)
            squared += np.sum(err * err, axis=1)
            count += 1
    if count == 0:
        raise ControllerError(f"forecast skill: warmup {warmup} s leaves no issue times")
    return np.sqrt(squared / count)


def forecast_error(
    forecaster: Forecaster,
    wind: WindField,
    t_grid: np.ndarray,
    horizon: float | np.ndarray,
    *,
    z: float = 10.0,
    point: np.ndarray | None = None,
    warmup: float = 0.0,
    every: int = 1,
) -> float:
    """RMS forecast error [m/s] over a horizon of ``forecaster`` replaying ``wind``.

    As :func:`forecast_skill`, with ``horizon`` an array of leads [s] or a float ``H`` for the
    grid steps in ``(0, H]``:

        RMS = √( mean over issue times and leads of |ŵ(t + τ) − w(t + τ)|² ).
    """
    t_grid = np.asarray(t_grid, dtype=float)
    if np.ndim(horizon) == 0:
        step = float(np.median(np.diff(t_grid))) if t_grid.size > 1 else 0.0
        n = int(math.floor(float(horizon) / step + 1e-9)) if step > 0 else 0
        leads = step * np.arange(1, n + 1)
    else:
        leads = np.asarray(horizon, dtype=float)
    if leads.size == 0 or t_grid.size < 2:
        raise ControllerError("forecast_error needs >= 2 grid times and at least one lead time")
    per_lead = forecast_skill(forecaster, wind, t_grid, leads, z=z, point=point, warmup=warmup,
                              every=every)
    return float(np.sqrt(np.mean(per_lead ** 2)))
