"""The sum of several wind fields, ``w(t, z) = Σ_i w_i(t, z)`` (e.g. turbulence plus a gust)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind.base import WindField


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

    def __repr__(self) -> str:
        return "CompositeWind(" + " + ".join(repr(f) for f in self.fields) + ")"
