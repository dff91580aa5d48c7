"""The sensors in the loop: what the controller reads instead of the true state.

:class:`SensorSuite` turns the true plant state and the wind field into one measurement vector
per controller sample (layout :attr:`SensorSuite.channels`):

* ``enc_<role>`` for every actuated axis (gantry, trolley, hoist) [m],
* ``sway_x``, ``sway_y`` [rad] (with bias and latency),
* ``anemo_x``, ``anemo_y`` [m/s] (at the suspension point, through the cup's lag).

Latency is applied to the sway history sampled at the controller instants (linear interpolation
between the two samples around ``t − latency``; before the first, the first sample).
"""

from __future__ import annotations

import math

import numpy as np

from crane_pin.exceptions import SensorError
from crane_pin.model.crane import Crane
from crane_pin.sensors.config import SensorConfig
from crane_pin.wind.base import WindField
from crane_pin.wind.constant import ConstantWind


class SensorSuite:
    """Measures a crane with the instruments of a :class:`SensorConfig`.

    Parameters
    ----------
    crane : Crane
    config : SensorConfig
    """

    def __init__(self, crane: Crane, config: SensorConfig) -> None:
        if not isinstance(config, SensorConfig):
            raise SensorError(f"expected a SensorConfig, got {config!r}")
        self.crane, self.config = crane, config
        self.axis_q = np.array([crane.q_index(crane.roles.joints[r]) for r in crane.actuators])
        self.channels = ([f"enc_{r}" for r in crane.actuators]
                         + ["sway_x", "sway_y", "anemo_x", "anemo_y"])
        self.reset()

    @property
    def noise_std(self) -> np.ndarray:
        """Standard deviation of each channel's error about its (biased, delayed) reading:
        white noise and, for the encoders, the quantisation ``resolution / √12``."""
        enc = self.config.encoders
        q = math.hypot(enc.noise, enc.resolution / math.sqrt(12.0))
        return np.array([q] * len(self.axis_q) + [self.config.sway.noise] * 2
                        + [self.config.anemometer.noise] * 2)

    def reset(self, wind: WindField | None = None) -> None:
        """Start a run in the field ``wind`` (still air if ``None``)."""
        self.wind = wind if wind is not None else ConstantWind(0.0)
        self._rng = np.random.default_rng(self.config.seed)
        self._sway_t: list[float] = []
        self._sway: list[np.ndarray] = []
        self._anemo: np.ndarray | None = None
        self._t_last = -math.inf

    def _delayed_sway(self, t: float) -> np.ndarray:
        at = t - self.config.sway.latency
        times = np.asarray(self._sway_t)
        values = np.asarray(self._sway)
        # keep what the latency still needs
        while len(self._sway_t) > 2 and self._sway_t[1] <= at:
            del self._sway_t[0], self._sway[0]
        return np.array([np.interp(at, times, values[:, 0]), np.interp(at, times, values[:, 1])])

    def measure(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The measurement vector at time ``t`` [s] for the true state ``(q, v)``."""
        cfg, rng = self.config, self._rng
        q = np.asarray(q, dtype=float)
        pos = q[self.axis_q]
        if cfg.encoders.resolution > 0.0:
            pos = np.round(pos / cfg.encoders.resolution) * cfg.encoders.resolution
        if cfg.encoders.noise > 0.0:
            pos = pos + cfg.encoders.noise * rng.standard_normal(pos.size)
        self._sway_t.append(float(t))
        self._sway.append(self.crane.sway_angles(q))
        sway = self._delayed_sway(float(t)) + np.asarray(cfg.sway.bias)
        if cfg.sway.noise > 0.0:
            sway = sway + cfg.sway.noise * rng.standard_normal(2)
        at = self.crane.suspension_point(q)
        w = np.asarray(self.wind.velocity_at(float(t), at[None, :]), dtype=float).reshape(2)
        if self._anemo is None or cfg.anemometer.distance_constant <= 0.0:
            self._anemo = w.copy()
        else:
            tau = cfg.anemometer.distance_constant / max(float(np.hypot(*self._anemo)), 0.5)
            self._anemo = self._anemo + (1.0 - math.exp(-(t - self._t_last) / tau)) * (
                w - self._anemo)
        anemo = self._anemo.copy()
        if cfg.anemometer.noise > 0.0:
            anemo = anemo + cfg.anemometer.noise * rng.standard_normal(2)
        self._t_last = float(t)
        return np.concatenate([pos, sway, anemo])

    def __repr__(self) -> str:
        return f"SensorSuite({self.crane.name!r}, {self.config.name!r})"
