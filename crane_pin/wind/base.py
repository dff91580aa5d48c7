"""The interface every wind field implements, and two helper bases for height-independent fields.

A wind field gives the horizontal wind velocity ``w(t, z) = (w_x, w_y)`` [m/s] in the world frame
(x along the rails, y along the bridge, z up). The simulator asks for it once per integration stage
for all drag bodies at once, so :meth:`WindField.velocity` is vectorised over heights.

Directions follow one convention everywhere in :mod:`crane_pin.wind`: the direction a wind
*blows towards*, in degrees from the +x axis towards +y (0 = along +x, 90 = along +y).
"""

from __future__ import annotations

import abc
import math

import numpy as np

from crane_pin.exceptions import WindSpecError


def check_number(
    name: str, value: float, *, minimum: float | None = None, positive: bool = False
) -> float:
    """Return ``float(value)`` or raise :class:`WindSpecError` naming ``name`` and the value.

    The value must be finite, ``> 0`` if ``positive`` and ``>= minimum`` if given.
    """
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise WindSpecError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise WindSpecError(f"{name} must be finite, got {value!r}")
    if positive and x <= 0.0:
        raise WindSpecError(f"{name} must be > 0, got {value!r}")
    if minimum is not None and x < minimum:
        raise WindSpecError(f"{name} must be >= {minimum}, got {value!r}")
    return x


class WindField(abc.ABC):
    """Horizontal wind velocity field ``w(t, z)`` [m/s]."""

    @abc.abstractmethod
    def velocity(self, t: float, z: float | np.ndarray = 10.0) -> np.ndarray:
        """Wind velocity at time ``t`` [s] and height(s) ``z`` [m] above ground.

        Returns shape ``(2,)`` for a scalar ``z`` and ``(len(z), 2)`` for an array of heights.
        """

    def sample(self, t: np.ndarray, z: float = 10.0) -> np.ndarray:
        """Wind velocity at the times ``t`` [s] and one height ``z`` [m], shape ``(len(t), 2)``."""
        return np.array([self.velocity(float(ti), z) for ti in np.asarray(t, dtype=float)])

    def velocity_at(self, t: float, points: np.ndarray) -> np.ndarray:
        """Wind velocity at time ``t`` [s] at world points ``points`` ``(n, 3)`` [m] → ``(n, 2)``.

        The spatial form every consumer (simulator drag, forecasters, sensors) calls. This default
        depends on the height only; fields that vary along x and y (frozen turbulence advected
        with the mean wind, travelling gusts) override it.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        return np.asarray(self.velocity(t, pts[:, 2]), dtype=float).reshape(len(pts), 2)

    def __add__(self, other: WindField) -> WindField:
        """``a + b`` is the field whose velocity is the sum of both (a :class:`CompositeWind`)."""
        if not isinstance(other, WindField):
            return NotImplemented
        # imported here because composite.py subclasses WindField
        from crane_pin.wind.composite import CompositeWind

        return CompositeWind([self, other])


class UniformWind(WindField):
    """A field that is the same at every height, ``w(t, z) = w(t)``.

    Subclasses implement the vectorised :meth:`series`; ``velocity`` and ``sample`` derive from it.
    Put such a field inside :class:`~crane_pin.wind.profile.ProfiledWind` to give it a height
    profile.
    """

    @abc.abstractmethod
    def series(self, t: np.ndarray) -> np.ndarray:
        """Wind velocity at the times ``t`` [s] (1-D array), shape ``(len(t), 2)`` [m/s]."""

    def velocity(self, t: float, z: float | np.ndarray = 10.0) -> np.ndarray:
        w = self.series(np.array([t], dtype=float))[0]
        if np.ndim(z) == 0:
            return w
        return np.tile(w, (np.shape(z)[0], 1))

    def sample(self, t: np.ndarray, z: float = 10.0) -> np.ndarray:
        return self.series(np.atleast_1d(np.asarray(t, dtype=float)))


class DirectionalWind(UniformWind):
    """A uniform field given by along-wind and cross-wind components and a mean direction.

    ``w(t) = u(t) e + v(t) n`` with ``e = (cos d, sin d)`` and ``n = (-sin d, cos d)``, where ``d``
    is the direction the wind blows towards [deg from +x towards +y]. Subclasses implement
    :meth:`components`.
    """

    def __init__(self, direction_deg: float = 0.0) -> None:
        self.direction_deg = check_number("wind direction [deg]", direction_deg)
        rad = math.radians(self.direction_deg)
        self._e = np.array([math.cos(rad), math.sin(rad)])
        self._n = np.array([-math.sin(rad), math.cos(rad)])

    @abc.abstractmethod
    def components(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Along-wind ``u`` and cross-wind ``v`` [m/s] at the times ``t``; ``v`` may be None (0)."""

    def series(self, t: np.ndarray) -> np.ndarray:
        u, v = self.components(t)
        w = u[:, None] * self._e
        if v is not None:
            w += v[:, None] * self._n
        return w
