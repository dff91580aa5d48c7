"""What the simulator expects of a controller.

A controller is any callable ``controller(t, q, v, wind) -> u`` returning the motor forces [N] in
:attr:`Crane.actuators` order, given the time [s], the measured joint state, and the wind measured
at the hook [m/s] (what an anemometer on the block would read). Optional members:

- ``control_dt`` [s]: the sample time (the simulator holds ``u`` between samples; default: every
  integration step);
- ``reset(crane, wind)``: called once before the run (the wind field is passed so a perfect-
  preview forecaster can read the future; a real one ignores it);
- ``summary() -> dict``: statistics stored in ``Trajectory.info["controller"]`` after the run.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class CraneController(Protocol):
    """Motor-force feedback law ``u = κ(t, q, v, w)``."""

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray,
                 wind: np.ndarray) -> np.ndarray: ...


class ConstantForce:
    """Open loop: constant motor forces ``u`` [N] (zero by default: every joint moves freely).

    Parameters
    ----------
    u : array_like
        Forces in actuator order [N].
    """

    def __init__(self, u: np.ndarray) -> None:
        self.u = np.asarray(u, dtype=float)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, wind: np.ndarray) -> np.ndarray:
        return self.u

    def __repr__(self) -> str:
        return f"ConstantForce(u={self.u.tolist()})"
