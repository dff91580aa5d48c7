"""The classic Runge–Kutta step every CasADi discretisation of the project uses.

The step is the project's one (:func:`crane_pin.laws.rk4_step`, docs/physics.md §2), here with
a stage parameter picked per node. For ``ẋ = f(x, u, w)`` with ``u`` held over the step and the
wind ``w`` either held or sampled at the start, middle and end of the step (``w(t)``,
``w(t + h/2)``, ``w(t + h)``)::

    k1 = f(x, u, w(t)),                  k2 = f(x + h/2 k1, u, w(t + h/2)),
    k3 = f(x + h/2 k2, u, w(t + h/2)),   k4 = f(x + h k3, u, w(t + h)),
    x⁺ = x + h/6 (k1 + 2 k2 + 2 k3 + k4).

The stages and their wind samples are those of the numeric loop of
:func:`crane_pin.simulation.simulate`, so a CasADi rollout built from this step reproduces that
simulation to rounding error. Local error O(h⁵), global O(h⁴).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca

from crane_pin import laws

#: ``w`` of :func:`rk4_step`: one value held over the step, or ``(w(t), w(t + h/2), w(t + h))``.
Wind = Any


def rk4_step(f: Callable[[Any, Any, Any], Any], x: Any, u: Any, w: Wind,
             h: float | ca.SX | ca.MX) -> Any:
    """``x(t + h)`` of ``ẋ = f(x, u, w)`` by one classic RK4 step (see the module docstring).

    Parameters
    ----------
    f : callable
        ``f(x, u, w) -> ẋ``: a :class:`casadi.Function` or any callable on CasADi expressions.
    x, u : casadi expression
        State at ``t`` and input held over the step.
    w : casadi expression or tuple of three
        Wind (or any stage parameter) held over the step, or its samples
        ``(w(t), w(t + h/2), w(t + h))``.
    h : float or casadi expression
        Step [s].

    Returns
    -------
    casadi expression
        ``x⁺``, of the type of ``x``.
    """
    w0, wm, w1 = w if isinstance(w, tuple) else (w, w, w)
    at_node = {0.0: w0, 0.5: wm, 1.0: w1}
    return laws.rk4_step(lambda c, y: f(y, u, at_node[c]), x, h)
