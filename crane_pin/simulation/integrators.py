"""Fixed-step integration and the choice of the default step.

The default step comes from the fastest dynamics of the crane at rest: the largest eigenvalue
magnitude ``|λ|max`` of the Jacobian ``∂f/∂x`` (the highest rope mode, or the friction time
constant ``M / (d + c/v_s)`` of a light axis). Classic RK4 has an error per step of order
``(|λ| h)^5`` and is stable up to ``|λ| h ≈ 2.8``; ``h = STEP_FACTOR / |λ|max``
keeps the hook error over 20 s below 1 mm on the
shipped cranes (measured in ``benchmarks/simulation.py`` against a 10× finer step).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: Default step ``h = STEP_FACTOR / |λ|max``.
STEP_FACTOR = 1.0
#: Longest default step [s].
MAX_STEP = 0.1


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray,
             h: float) -> np.ndarray:
    """One classic Runge–Kutta step of ``ẋ = f(t, x)`` with step ``h`` [s]."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, x + 0.5 * h * k1)
    k3 = f(t + 0.5 * h, x + 0.5 * h * k2)
    k4 = f(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def spectral_radius(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray,
                    eps: float = 1e-6) -> float:
    """Largest eigenvalue magnitude of ``∂f/∂x`` at ``x`` (central differences)."""
    n = len(x)
    jac = np.empty((n, n))
    for i in range(n):
        dx = np.zeros(n)
        dx[i] = eps * max(1.0, abs(x[i]))
        jac[:, i] = (f(x + dx) - f(x - dx)) / (2 * dx[i])
    return float(np.max(np.abs(np.linalg.eigvals(jac))))


def default_step(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> float:
    """Default RK4 step [s] for ``ẋ = f(x)`` near ``x``: ``min(MAX_STEP, STEP_FACTOR/|λ|max)``."""
    radius = spectral_radius(f, x)
    return MAX_STEP if radius <= STEP_FACTOR / MAX_STEP else STEP_FACTOR / radius
