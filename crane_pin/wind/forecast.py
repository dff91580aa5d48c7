"""Short-term wind forecasts: what a model-predictive controller sees of the future wind.

A :class:`Forecaster` is fed the wind measured at one height (an anemometer) with
:meth:`~Forecaster.observe` and predicts it at lead times ``τ`` ahead with
:meth:`~Forecaster.predict`. physics.md §3.5 lists the options implemented here:

* ``perfect``: the true future from the :class:`~crane_pin.wind.base.WindField` (an oracle, the
  upper bound a controller with ideal preview could reach),
* ``persistence``: the last measured value held (the standard baseline, Burton et al. §2.9.1),
* ``smoothing``: exponential smoothing of the measurements, held,
* ``ar``: an AR(p) model with intercept, fitted online by recursive least squares with
  exponential forgetting (Zhang et al. 2011), on samples ``Δ`` seconds apart and iterated forward;
  it contains the Gauss-Markov conditional mean ``ū + (u − ū) e^{−τ/T}`` of §3.5 as the case
  p = 1. It is what a real crane can run from an anemometer.

:func:`forecast_error` replays a wind field through a forecaster and returns the RMS error over a
horizon.
"""

from __future__ import annotations

import abc
import math

import numpy as np

from crane_pin.exceptions import ControllerError
from crane_pin.wind.base import WindField


class Forecaster(abc.ABC):
    """Predicts the horizontal wind ``(w_x, w_y)`` [m/s] at one height from past measurements."""

    name: str = "forecaster"

    def __init__(self) -> None:
        self.reset()

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget every observation."""

    @abc.abstractmethod
    def observe(self, t: float, w_xy: np.ndarray) -> None:
        """Feed the wind ``w_xy`` (2,) [m/s] measured at time ``t`` [s] (non-decreasing)."""

    @abc.abstractmethod
    def predict(self, t: float, times_ahead: np.ndarray) -> np.ndarray:
        """Forecast at ``t + τ`` for the lead times ``τ = times_ahead`` [s], shape ``(n, 2)``."""

    def error(
        self, wind: WindField, t_grid: np.ndarray, horizon: float | np.ndarray, z: float = 10.0
    ) -> float:
        """This forecaster's RMS error on ``wind`` (see :func:`forecast_error`) [m/s]."""
        return forecast_error(self, wind, t_grid, horizon, z=z)


class PerfectForecaster(Forecaster):
    """The true future wind at height ``z`` [m] (needs the wind field; ignores observations)."""

    name = "perfect"

    def __init__(self, wind: WindField, z: float = 10.0) -> None:
        if not isinstance(wind, WindField):
            raise ControllerError(f"perfect forecaster needs a WindField, got {wind!r}")
        self.wind = wind
        self.z = float(z)
        super().__init__()

    def reset(self) -> None:
        """Nothing to forget: the oracle does not learn."""

    def observe(self, t: float, w_xy: np.ndarray) -> None:
        """Ignored: the oracle reads the wind field directly."""

    def predict(self, t: float, times_ahead: np.ndarray) -> np.ndarray:
        return self.wind.sample(t + np.asarray(times_ahead, dtype=float), self.z)

    def __repr__(self) -> str:
        return f"PerfectForecaster({self.wind!r}, z={self.z:g} m)"


class _HeldForecaster(Forecaster):
    """Forecasters that hold one level ``self._level`` over the whole horizon."""

    def reset(self) -> None:
        self._level: np.ndarray | None = None
        self._t_last = -math.inf

    def predict(self, t: float, times_ahead: np.ndarray) -> np.ndarray:
        if self._level is None:
            raise ControllerError(f"{self.name} forecaster: predict() called before observe()")
        return np.tile(self._level, (np.size(times_ahead), 1))


class PersistenceForecaster(_HeldForecaster):
    """``ŵ(t + τ) = w(t_last)``: the last measurement held."""

    name = "persistence"

    def observe(self, t: float, w_xy: np.ndarray) -> None:
        self._level = np.array(w_xy, dtype=float)
        self._t_last = float(t)

    def __repr__(self) -> str:
        return "PersistenceForecaster()"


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

    def observe(self, t: float, w_xy: np.ndarray) -> None:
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

    def reset(self) -> None:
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

    def observe(self, t: float, w_xy: np.ndarray) -> None:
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


FORECASTERS = {
    "perfect": PerfectForecaster,
    "persistence": PersistenceForecaster,
    "smoothing": SmoothingForecaster,
    "ar": ARForecaster,
}


def make_forecaster(name: str, wind: WindField | None = None, **kw: float) -> Forecaster:
    """Forecaster by name: "perfect" (needs ``wind``), "persistence", "smoothing", "ar".

    Keyword arguments go to the class (``z`` for perfect; ``time_constant`` for smoothing;
    ``order``, ``lag``, ``memory``, ``warmup`` for ar).
    """
    if name not in FORECASTERS:
        raise ControllerError(f"unknown forecaster {name!r}; expected one of {sorted(FORECASTERS)}")
    try:
        if name == "perfect":
            if wind is None:
                raise ControllerError("the perfect forecaster needs the wind field (wind=...)")
            return PerfectForecaster(wind, **kw)
        return FORECASTERS[name](**kw)
    except TypeError as err:
        raise ControllerError(f"forecaster {name!r}: bad option: {err}") from None


def forecast_error(
    forecaster: Forecaster,
    wind: WindField,
    t_grid: np.ndarray,
    horizon: float | np.ndarray,
    *,
    z: float = 10.0,
    warmup: float = 0.0,
    every: int = 1,
) -> float:
    """RMS forecast error [m/s] of ``forecaster`` replaying ``wind`` measured at height ``z`` [m].

    The forecaster is reset, then fed ``wind`` at every time of ``t_grid`` [s]. At every
    ``every``-th time after ``t_grid[0] + warmup`` it forecasts the lead times ``τ`` (``horizon``:
    an array of leads [s], or a float ``H`` for the grid steps in ``(0, H]``), which are compared
    with the true ``wind`` at ``t + τ``:

        RMS = √( mean over issue times and leads of |ŵ(t + τ) − w(t + τ)|² ).
    """
    t_grid = np.asarray(t_grid, dtype=float)
    if np.ndim(horizon) == 0:
        step = float(np.median(np.diff(t_grid)))
        leads = step * np.arange(1, int(math.floor(float(horizon) / step + 1e-9)) + 1)
    else:
        leads = np.asarray(horizon, dtype=float)
    if leads.size == 0 or t_grid.size < 2:
        raise ControllerError("forecast_error needs >= 2 grid times and at least one lead time")
    measured = wind.sample(t_grid, z)
    forecaster.reset()
    squared = 0.0
    count = 0
    t_start = t_grid[0] + warmup
    for i, t in enumerate(t_grid):
        forecaster.observe(t, measured[i])
        if t >= t_start and i % every == 0:
            err = forecaster.predict(t, leads) - wind.sample(t + leads, z)
            squared += float(np.sum(err * err))
            count += leads.size
    if count == 0:
        raise ControllerError(f"forecast_error: warmup {warmup} s leaves no issue times")
    return math.sqrt(squared / count)
