"""The interface every closed-loop controller implements.

A controller maps the measured state and a forecast of the disturbance to the input to apply::

    u = controller(t, x, forecast)

* ``t`` -- time [s] of the sample.
* ``x`` -- measured state, shape ``(nx,)``, SI units of the plant model.
* ``forecast`` -- stage parameters over the controller's horizon, shape ``(N + 1, np)`` (for the
  crane: the predicted horizontal wind ``(w_x, w_y)`` [m/s] at the start of each shooting
  interval), or ``None`` when the controller needs none or should assume zero.
* ``u`` -- input, shape ``(nu,)``, held constant until the next sample.

``reset()`` forgets everything carried between samples (warm starts, integrator states, last
input, statistics) so one instance can run several scenarios. Controllers that do not look ahead
simply ignore ``forecast``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class StateFeedback(Protocol):
    """Sampled-data feedback law ``u = controller(t, x, forecast)``; see the module docstring."""

    def reset(self) -> None:
        """Forget all state carried between samples."""

    def __call__(self, t: float, x: np.ndarray, forecast: np.ndarray | None = None) -> np.ndarray:
        """Input ``u`` (nu,) to hold from time ``t`` [s] given state ``x`` and ``forecast``."""
