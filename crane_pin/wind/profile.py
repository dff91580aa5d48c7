"""Mean wind height profiles and a field that scales another field with height.

docs/physics.md §3.1:

* power law ``v(z) = v_ref (z / z_ref)^α`` (IEC 61400-1 normal profile α = 0.2; the crane-industry
  gust profile of the Grove manual uses α = 0.14),
* log law ``v(z) = (u*/κ) ln(z / z0)``, i.e. ``v(z) = v_ref ln(z/z0) / ln(z_ref/z0)``.

Heights at or below the ground (power law) or the roughness length (log law) get factor 0.
"""

from __future__ import annotations

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind.base import WindField, as_points, check_number


class PowerLawProfile:
    """``factor(z) = (max(z, 0) / z_ref)^α`` [-]."""

    def __init__(self, alpha: float = 0.14, z_ref: float = 10.0) -> None:
        self.alpha = check_number("power-law exponent alpha", alpha, minimum=0.0)
        self.z_ref = check_number("profile reference height zref [m]", z_ref, positive=True)

    def factor(self, z: float | np.ndarray) -> float | np.ndarray:
        return (np.maximum(z, 0.0) / self.z_ref) ** self.alpha

    def __repr__(self) -> str:
        return f"PowerLawProfile(alpha={self.alpha:g}, zref={self.z_ref:g} m)"


class LogProfile:
    """``factor(z) = ln(max(z, z0) / z0) / ln(z_ref / z0)`` [-]."""

    def __init__(self, z0: float = 0.03, z_ref: float = 10.0) -> None:
        self.z0 = check_number("roughness length z0 [m]", z0, positive=True)
        self.z_ref = check_number("profile reference height zref [m]", z_ref, positive=True)
        if self.z_ref <= self.z0:
            raise WindSpecError(
                f"profile zref={z_ref} m must exceed the roughness length z0={z0} m"
            )
        self._denominator = float(np.log(self.z_ref / self.z0))

    def factor(self, z: float | np.ndarray) -> float | np.ndarray:
        return np.log(np.maximum(z, self.z0) / self.z0) / self._denominator

    def __repr__(self) -> str:
        return f"LogProfile(z0={self.z0:g} m, zref={self.z_ref:g} m)"


class ProfiledWind(WindField):
    """``w(t, z) = w_base(t, z_ref) · factor(z)``: a base field read at ``z_ref``, scaled by height.

    The whole velocity (mean and fluctuation) is scaled, i.e. the turbulence intensity is the same
    at every height. In space (:meth:`velocity_at`) the base is evaluated at the point itself and
    scaled by the point's factor.
    """

    def __init__(self, base: WindField, profile: PowerLawProfile | LogProfile) -> None:
        self.base = base
        self.profile = profile

    def velocity(self, t: float, z: float | np.ndarray = 10.0) -> np.ndarray:
        w = self.base.velocity(t, self.profile.z_ref)
        if np.ndim(z) == 0:
            return w * self.profile.factor(float(z))
        return np.outer(self.profile.factor(np.asarray(z, dtype=float)), w)

    def sample(self, t: np.ndarray, z: float = 10.0) -> np.ndarray:
        return self.base.sample(t, self.profile.z_ref) * self.profile.factor(float(z))

    def mean_velocity(self) -> np.ndarray:
        """The base field's mean [m/s] (at ``z_ref``, where the factor is 1)."""
        return self.base.mean_velocity()

    @property
    def reference_point(self) -> np.ndarray:
        """The base field's reference point [m]; setting it sets the base's."""
        return self.base.reference_point

    @reference_point.setter
    def reference_point(self, point: np.ndarray) -> None:
        self.base.reference_point = point

    def lattice_bytes(self, points: np.ndarray) -> int:
        return self.base.lattice_bytes(points)

    def velocity_at(self, t: float, points: np.ndarray) -> np.ndarray:
        pts = as_points(points)
        return self.evaluate(np.full(len(pts), float(t)), pts, self.mean_velocity())

    def evaluate(self, times: np.ndarray, points: np.ndarray, drift: np.ndarray) -> np.ndarray:
        # the base at the point itself (spatial turbulence varies with height too), scaled
        factor = self.profile.factor(points[:, 2])
        return self.base.evaluate(times, points, drift) * factor[:, None]

    def __repr__(self) -> str:
        return f"ProfiledWind({self.base!r}, {self.profile!r})"
