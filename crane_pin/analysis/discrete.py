"""Discrete-time crane model by zero-order hold (python-control ``sample`` → scipy).

With the input held constant over each sample ``dt``, the exact discretisation is

    x[k+1] = A_d x[k] + B_d u[k],   A_d = e^{A dt},   B_d = ∫₀^dt e^{A τ} dτ B

so each continuous pole ``p`` maps to ``z = e^{p dt}``.
"""

from __future__ import annotations

import math

import control as ct

from crane_pin.exceptions import AnalysisError


def discretize(sys: ct.StateSpace, dt: float) -> ct.StateSpace:
    """Zero-order-hold discretisation of a continuous model at sample time ``dt`` [s].

    Signal names are kept; the result is named ``<name>_d``.

    Raises
    ------
    AnalysisError
        If ``dt`` is not a finite number > 0, or ``sys`` is already discrete.
    """
    try:
        ok = math.isfinite(float(dt)) and float(dt) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise AnalysisError(f"sample time dt must be a finite number > 0 s, got {dt!r}")
    if sys.isdtime(strict=True):
        raise AnalysisError(f"{sys.name} is already discrete (dt = {sys.dt} s)")
    return sys.sample(float(dt), method="zoh", name=f"{sys.name}_d")
