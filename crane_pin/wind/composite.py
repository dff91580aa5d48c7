"""The sum of several wind fields, ``w(t, p) = Σ_i w_i(t, p)`` (e.g. turbulence plus a gust).

The sum travels with the mean of the sum: each term is advected with ``Σ_i U_i e_i``, so a pure
gust term (``gust:0:...``) on turbulence moves with the turbulence's mean wind.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind.base import WindField, as_points


class CompositeWind(WindField):
    """Sum of the velocities of ``fields`` (a nested sum is flattened)."""

    def __init__(self, fields: Sequence[WindField]) -> None:
        flat: list[WindField] = []
        for field in fields:
            if not isinstance(field, WindField):
                raise WindSpecError(f"CompositeWind terms must be WindField objects, got {field!r}")
            flat.extend(field.fields if isinstance(field, CompositeWind) else [field])
        if not flat:
            raise WindSpecError("CompositeWind needs at least one wind field")
        self.fields = tuple(flat)

    def velocity(self, t: float, z: float | np.ndarray = 10.0) -> np.ndarray:
        first, *rest = self.fields
        return sum((f.velocity(t, z) for f in rest), first.velocity(t, z))

    def sample(self, t: np.ndarray, z: float = 10.0) -> np.ndarray:
        first, *rest = self.fields
        return sum((f.sample(t, z) for f in rest), first.sample(t, z))

    def mean_velocity(self) -> np.ndarray:
        return sum((f.mean_velocity() for f in self.fields), np.zeros(2))

    @property
    def spatially_uniform(self) -> bool:
        return all(f.spatially_uniform for f in self.fields)

    @property
    def reference_point(self) -> np.ndarray:
        """The first term's reference point [m]; setting it sets every term's."""
        return self.fields[0].reference_point

    @reference_point.setter
    def reference_point(self, point: np.ndarray) -> None:
        for f in self.fields:
            f.reference_point = point

    def lattice_bytes(self, points: np.ndarray) -> int:
        return sum(f.lattice_bytes(points) for f in self.fields)

    def velocity_at(self, t: float, points: np.ndarray) -> np.ndarray:
        pts = as_points(points)
        return self.evaluate(np.full(len(pts), float(t)), pts, self.mean_velocity())

    def evaluate(self, times: np.ndarray, points: np.ndarray, drift: np.ndarray) -> np.ndarray:
        first, *rest = self.fields
        return sum((f.evaluate(times, points, drift) for f in rest),
                   first.evaluate(times, points, drift))

    def __repr__(self) -> str:
        return "CompositeWind(" + " + ".join(repr(f) for f in self.fields) + ")"
