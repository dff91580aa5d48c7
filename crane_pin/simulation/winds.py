"""How the simulator reads a wind field: once per time for all points when it is uniform."""

from __future__ import annotations

import numpy as np

from crane_pin.wind.base import UniformWind, WindField
from crane_pin.wind.composite import CompositeWind
from crane_pin.wind.constant import ConstantWind


def is_height_independent(wind: WindField | None) -> bool:
    """True if ``wind`` is the same at every point (a function of time only).

    The field's own ``spatially_uniform`` flag where it has one; otherwise a field counts only
    if it keeps the height-only spatial interface of :class:`WindField` (a field varying along x
    or y overrides :meth:`WindField.velocity_at`), and a sum if every term does.
    """
    if wind is None:
        return True
    flag = getattr(wind, "spatially_uniform", None)
    if flag is not None:
        return bool(flag)
    if isinstance(wind, CompositeWind):
        return all(is_height_independent(f) for f in wind.fields)
    return (isinstance(wind, (UniformWind, ConstantWind))
            and type(wind).velocity_at is WindField.velocity_at)


def wind_along(wind: WindField, t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Horizontal wind [m/s] at times ``t`` (m,) [s], each at its own point ``points[k]`` (m, 3)
    [m] → ``(m, 2)``; one vectorised call for a uniform field."""
    t = np.asarray(t, dtype=float)
    if is_height_independent(wind):
        return np.asarray(wind.sample(t), dtype=float).reshape(len(t), 2)
    if hasattr(wind, "velocity_along"):
        return np.asarray(wind.velocity_along(t, points), dtype=float).reshape(len(t), 2)
    return np.array([np.asarray(wind.velocity_at(float(tk), p[None, :]), dtype=float)[0]
                     for tk, p in zip(t, np.asarray(points, dtype=float))]).reshape(len(t), 2)
