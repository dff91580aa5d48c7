"""Constant wind: ``w = speed · (cos dir, sin dir)``, the same at every point and time."""

from __future__ import annotations

import math

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind.base import WindField


class ConstantWind(WindField):
    """Steady horizontal wind.

    Parameters
    ----------
    speed : float
        Wind speed [m/s], >= 0.
    direction_deg : float
        Direction the wind blows *towards*, measured from the +x axis (rails) towards +y
        (bridge) [deg]. 0 blows along +x, 90 along +y.
    """

    def __init__(self, speed: float, direction_deg: float = 0.0) -> None:
        if not (math.isfinite(speed) and speed >= 0.0):
            raise WindSpecError(f"wind speed must be finite and >= 0, got {speed!r}")
        if not math.isfinite(direction_deg):
            raise WindSpecError(f"wind direction must be finite, got {direction_deg!r}")
        self.speed = float(speed)
        self.direction_deg = float(direction_deg)
        rad = math.radians(direction_deg)
        self._w = np.array([speed * math.cos(rad), speed * math.sin(rad)])

    def velocity(self, t: float, z: float | np.ndarray = 10.0) -> np.ndarray:
        if np.ndim(z) == 0:
            return self._w.copy()
        return np.tile(self._w, (len(z), 1))

    def sample(self, t: np.ndarray, z: float = 10.0) -> np.ndarray:
        return np.tile(self._w, (len(np.atleast_1d(t)), 1))

    def mean_velocity(self) -> np.ndarray:
        return self._w.copy()

    @property
    def spatially_uniform(self) -> bool:
        return True

    def evaluate(self, times: np.ndarray, points: np.ndarray, drift: np.ndarray) -> np.ndarray:
        return np.tile(self._w, (len(points), 1))

    def __repr__(self) -> str:
        return f"ConstantWind(speed={self.speed} m/s, direction={self.direction_deg} deg)"
