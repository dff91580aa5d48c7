"""Fixed-step integration and the choice of the default step.

The default step is the smallest of three limits, all read off the eigenvalues ``λ`` of the
Jacobian ``∂f/∂x`` of the crane at rest:

- stability and accuracy of the fastest dynamics (the highest rope mode, or the friction time
  constant ``M / (d + c/v_s)`` of a light axis): ``h ≤ STEP_FACTOR / |λ|max``; classic RK4 is
  stable up to ``|λ| h ≈ 2.8`` and its error per step is of order ``(|λ| h)^5``;
- energy of the slowest sway mode ``ω``: RK4 loses about ``(ωh)^6/72`` of a free oscillation's
  energy per step, ``2π (ωh)^5 / 72`` per period; ``h ≤ PHASE_FACTOR / ω`` keeps that below
  ``3e-8`` of the swing energy per period (1e-6 over 60 s of a 2 s pendulum);
- ``MAX_STEP``.

On the shipped cranes this keeps the hook within 1 mm of a 10× finer run over 20 s
(``benchmarks/simulation.py``) and the free-swing energy drift below 1e-6 over 60 s.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from crane_pin import laws

#: ``h ≤ STEP_FACTOR / |λ|max``.
STEP_FACTOR = 2.0
#: ``h ≤ PHASE_FACTOR / ω_min`` for the slowest oscillatory mode.
PHASE_FACTOR = 0.045
#: Longest default step [s].
MAX_STEP = 0.1


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray,
             h: float) -> np.ndarray:
    """One classic Runge–Kutta step of ``ẋ = f(t, x)`` from ``t`` [s] with step ``h`` [s]
    (:func:`crane_pin.laws.rk4_step`)."""
    return laws.rk4_step(lambda c, y: f(t + c * h, y), x, h)


def jacobian_eigenvalues(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray,
                         eps: float = 1e-6) -> np.ndarray:
    """Eigenvalues of ``∂f/∂x`` at ``x`` (central differences)."""
    n = len(x)
    jac = np.empty((n, n))
    for i in range(n):
        dx = np.zeros(n)
        dx[i] = eps * max(1.0, abs(x[i]))
        jac[:, i] = (f(x + dx) - f(x - dx)) / (2 * dx[i])
    return np.linalg.eigvals(jac)


def default_step(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> float:
    """Default RK4 step [s] for ``ẋ = f(x)`` near ``x`` (see the module docstring)."""
    lam = jacobian_eigenvalues(f, x)
    h = MAX_STEP
    radius = float(np.max(np.abs(lam)))
    if radius > 0:
        h = min(h, STEP_FACTOR / radius)
    oscillatory = np.abs(lam[np.abs(lam.imag) > 1e-9])
    if len(oscillatory):
        h = min(h, PHASE_FACTOR / float(np.min(oscillatory)))
    return h
