"""The interface every wind field implements, and two helper bases for height-independent fields.

A wind field gives the horizontal wind velocity ``w(t, p) = (w_x, w_y)`` [m/s] in the world frame
(x along the rails, y along the bridge, z up) at time ``t`` and point ``p = (x, y, z)``.

* :meth:`WindField.velocity_at` ``(t, points (n, 3)) -> (n, 2)`` is the spatial form the simulator
  (one call per integration stage for all drag bodies), the forecasters and the sensors call;
  :meth:`WindField.velocity_along` ``(times (n,), points (n, 3))`` evaluates one time per point
  (the wind along a predicted hook path, e.g. an MPC horizon).
* :meth:`WindField.velocity` ``(t, z)`` and :meth:`WindField.sample` are the *reference series*:
  the wind at the field's :attr:`~WindField.reference_point` (their height argument only matters
  for height profiles).

Travelling fields (Taylor's frozen turbulence): every field that is a function of time (a gust, a
sine, a recorded series, the reference series of turbulence) travels with the field's mean wind
``U e`` (:meth:`WindField.mean_velocity`), so that

    w(t, p) = w_ref(t − (p − p_ref)·e / U)

with ``p_ref`` the :attr:`~WindField.reference_point` (horizontal components only): a gust reaches
a point a distance ``D`` upwind ``D / U`` earlier. A sum of fields travels with the mean of the sum
(a ``gust:0:...`` term on turbulence moves with the turbulence's mean speed). A field whose mean
speed is below :data:`MIN_ADVECTION_SPEED` does not travel (it is the same at every point).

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


#: Mean speeds below this [m/s] do not advect a field (it is then the same at every point).
MIN_ADVECTION_SPEED = 0.1


def as_points(points: np.ndarray) -> np.ndarray:
    """``points`` as a float ``(n, 3)`` array [m]; raise :class:`WindSpecError` if malformed."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim == 1 and pts.size == 3:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise WindSpecError(f"wind points must have shape (n, 3) [m], got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise WindSpecError("wind points must be finite")
    return pts


def advection_lead(points: np.ndarray, reference: np.ndarray, drift: np.ndarray) -> np.ndarray:
    """Time ``(p − p_ref)·e / U`` [s] by which the frozen field reaches each point *later* than
    the reference point, for the mean wind ``drift = U e`` [m/s]; zeros if ``U`` is below
    :data:`MIN_ADVECTION_SPEED` (a point upwind has a negative lead: it sees the wind earlier)."""
    u2 = float(drift @ drift)
    if u2 < MIN_ADVECTION_SPEED**2:
        return np.zeros(len(points))
    return ((points[:, :2] - reference[:2]) @ drift) / u2


class WindField(abc.ABC):
    """Horizontal wind velocity field ``w(t, p)`` [m/s] (see the module docstring).

    Attributes
    ----------
    reference_point : numpy.ndarray, shape (3,)
        ``p_ref`` [m]: where the field equals its reference series :meth:`velocity` (a recorded
        series was measured here; the synthesised turbulence's reference node is here). Default
        ``(0, 0, 0)`` (turbulence: ``(0, 0, z)``, its spec height); settable. A shipped crane's
        hook starts above the world origin, so the default is the hook's start in plan.
    """

    _reference = np.zeros(3)

    @property
    def reference_point(self) -> np.ndarray:
        return self._reference.copy()

    @reference_point.setter
    def reference_point(self, point: np.ndarray) -> None:
        self._reference = as_points(point)[0].copy()
        self._reference_moved()

    def _reference_moved(self) -> None:  # noqa: B027 (a hook: most fields keep nothing)
        """Called after :attr:`reference_point` is set: a field that keeps anything laid out
        around the old point (the turbulence lattice) drops or updates it here."""

    @abc.abstractmethod
    def velocity(self, t: float, z: float | np.ndarray = 10.0) -> np.ndarray:
        """Reference-series wind velocity at time ``t`` [s] and height(s) ``z`` [m].

        Returns shape ``(2,)`` for a scalar ``z`` and ``(len(z), 2)`` for an array of heights.
        """

    def sample(self, t: np.ndarray, z: float = 10.0) -> np.ndarray:
        """Wind velocity at the times ``t`` [s] and one height ``z`` [m], shape ``(len(t), 2)``."""
        return np.array([self.velocity(float(ti), z) for ti in np.asarray(t, dtype=float)])

    def mean_velocity(self) -> np.ndarray:
        """Mean wind ``U e`` [m/s], shape ``(2,)``, with which the field travels.

        Zero here (a field that does not travel); every shipped field overrides it.
        """
        return np.zeros(2)

    @property
    def mean_speed_and_direction(self) -> tuple[float, np.ndarray]:
        """``(U [m/s], e)``: the advection speed and the unit mean direction (``(1, 0)`` if
        ``U = 0``)."""
        m = self.mean_velocity()
        speed = float(np.hypot(*m))
        return speed, (m / speed if speed > 0.0 else np.array([1.0, 0.0]))

    @property
    def spatially_uniform(self) -> bool:
        """True if the field is the same at every point (a function of time only), so a caller
        may evaluate it once for all its points."""
        return False

    def velocity_at(self, t: float, points: np.ndarray) -> np.ndarray:
        """Wind velocity at time ``t`` [s] at world points ``points`` ``(n, 3)`` [m] → ``(n, 2)``.

        The spatial form every consumer (simulator drag, forecasters, sensors) calls.
        """
        pts = as_points(points)
        return self.evaluate(np.full(len(pts), float(t)), pts, self.mean_velocity())

    def velocity_along(self, times: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Wind velocity at ``times[i]`` [s] at ``points[i]`` [m], ``(n,)`` and ``(n, 3)`` →
        ``(n, 2)``: e.g. the wind a predicted hook path meets over an MPC horizon."""
        pts = as_points(points)
        times = np.asarray(times, dtype=float).reshape(-1)
        if times.size != len(pts):
            raise WindSpecError(
                f"velocity_along needs one time per point, got {times.size} times and "
                f"{len(pts)} points"
            )
        return self.evaluate(times, pts, self.mean_velocity())

    def evaluate(self, times: np.ndarray, points: np.ndarray, drift: np.ndarray) -> np.ndarray:
        """The field at ``times[i]`` [s], ``points[i]`` [m] (validated ``(n,)``, ``(n, 3)``) when
        it travels with the mean wind ``drift`` [m/s] → ``(n, 2)``.

        :meth:`velocity_at` passes the field's own :meth:`mean_velocity`; a sum of fields passes
        the mean of the sum to each term. This default depends on the height only (a field that
        does not travel).
        """
        out = np.empty((len(points), 2))
        for i, (t, z) in enumerate(zip(times, points[:, 2], strict=True)):
            out[i] = self.velocity(float(t), float(z))
        return out

    def lattice_bytes(self, points: np.ndarray) -> int:
        """Memory [bytes] the field would hold to be evaluated at ``points`` ``(n, 3)`` [m] at
        any times: 0 here (nothing per point); the turbulence's lattice of node series
        overrides it, so a run can be refused before it starts."""
        return 0

    def __add__(self, other: WindField) -> WindField:
        """``a + b`` is the field whose velocity is the sum of both (a :class:`CompositeWind`)."""
        if not isinstance(other, WindField):
            return NotImplemented
        # imported here because composite.py subclasses WindField
        from crane_pin.wind.composite import CompositeWind

        return CompositeWind([self, other])


class UniformWind(WindField):
    """A field that is a function of time only at the reference point, ``w_ref(t)``, and travels
    frozen with its mean wind (module docstring).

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

    def velocity_at(self, t: float, points: np.ndarray) -> np.ndarray:
        pts = as_points(points)
        lead = advection_lead(pts, self._reference, self.mean_velocity())
        return self.series(float(t) - lead)

    def evaluate(self, times: np.ndarray, points: np.ndarray, drift: np.ndarray) -> np.ndarray:
        # frozen: the reference series, delayed by the travel time from the reference point
        return self.series(times - advection_lead(points, self._reference, drift))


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

    def mean_velocity(self) -> np.ndarray:
        """``mean_speed · e`` [m/s]; every subclass sets ``mean_speed`` [m/s]."""
        return self.mean_speed * self._e

    def series(self, t: np.ndarray) -> np.ndarray:
        u, v = self.components(t)
        w = u[:, None] * self._e
        if v is not None:
            w += v[:, None] * self._n
        return w
