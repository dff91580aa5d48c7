"""Multi-rope reeving of the hook block: how many ropes, and where they start and end.

The optional ``ropes`` section of a crane spec::

    ropes: {count: 4, top_spread: [6.0, 6.0], block_spread: [2.0, 2.0],
            wind_eccentricity: [0.5, 0.0]}

``count`` ropes (1, 2 or 4) run from sheave points on the trolley to attachment points on the top
face of the block. A spread ``[dx, dy]`` is the full spacing of the rope points along x and y
[m]; the points are the corners ``(±dx/2, ±dy/2)`` for four ropes and the diagonal pair
``±(dx/2, dy/2)`` for two. Equal spreads give parallel vertical ropes; a wider top spread gives
inclined (trapezoidal) reeving, and ``block_spread = 0`` in one direction a V.

``wind_eccentricity`` [m] is the horizontal offset of the block's centre of wind pressure from its
centre of mass (an asymmetric load): wind on the block then also twists it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from crane_pin.exceptions import DescriptionError

#: Rope counts the description supports.
ROPE_COUNTS = (1, 2, 4)


def _pair(where: str, name: str, value: object) -> tuple[float, float]:
    try:
        out = tuple(float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise DescriptionError(f"{where}: field '{name}' must be two numbers [x, y], "
                               f"got {value!r}") from None
    if len(out) != 2 or not all(math.isfinite(v) for v in out):
        raise DescriptionError(f"{where}: field '{name}' must be two finite numbers [x, y], "
                               f"got {value!r}")
    return out  # type: ignore[return-value]


@dataclass
class ReevingSpec:
    """Rope count and geometry of a multi-rope hook block.

    Attributes
    ----------
    count : int
        Number of ropes (1, 2 or 4).
    top_spread : tuple of float
        Spacing of the sheave points on the trolley along x and y [m].
    block_spread : tuple of float
        Spacing of the attachment points on the block's top face along x and y [m].
    wind_eccentricity : tuple of float
        Horizontal offset of the block's centre of wind pressure from its centre of mass [m].
    """

    count: int = 1
    top_spread: tuple[float, float] = (0.0, 0.0)
    block_spread: tuple[float, float] = (0.0, 0.0)
    wind_eccentricity: tuple[float, float] = (0.0, 0.0)

    def validate(self, where: str) -> None:
        if self.count not in ROPE_COUNTS:
            raise DescriptionError(f"{where}: field 'count' must be one of {ROPE_COUNTS}, "
                                   f"got {self.count!r}")
        self.top_spread = _pair(where, "top_spread", self.top_spread)
        self.block_spread = _pair(where, "block_spread", self.block_spread)
        self.wind_eccentricity = _pair(where, "wind_eccentricity", self.wind_eccentricity)
        for name in ("top_spread", "block_spread"):
            if min(getattr(self, name)) < 0:
                raise DescriptionError(f"{where}: field '{name}' must be >= 0, got "
                                       f"{list(getattr(self, name))}")
        if self.count > 1 and max(self.block_spread) == 0.0:
            raise DescriptionError(f"{where}: {self.count} ropes need a block_spread > 0 in x "
                                   "or y, else they all end at one point")

    @property
    def multi(self) -> bool:
        """More than one rope (the tree then needs loop closures)."""
        return self.count > 1

    def _corners(self, spread: tuple[float, float]) -> np.ndarray:
        hx, hy = spread[0] / 2, spread[1] / 2
        if self.count == 1:
            return np.zeros((1, 2))
        if self.count == 2:
            return np.array([[hx, hy], [-hx, -hy]])
        return np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])

    def sheave_points(self) -> np.ndarray:
        """Horizontal positions of the sheave points in the trolley frame, ``(count, 2)`` [m]."""
        return self._corners(self.top_spread)

    def block_points(self) -> np.ndarray:
        """Horizontal positions of the attachment points relative to the block's centre of mass,
        ``(count, 2)`` [m]."""
        return self._corners(self.block_spread)
