"""Fixed-step Runge-Kutta integrators for CasADi dynamics.

The NMPC discretises ``xdot = f(x, u, p)`` on each shooting interval of length ``dt`` [s] with the
classical fourth-order Runge-Kutta scheme (the project's one step,
:func:`crane_pin.symbolic.integrators.rk4_step`), ``M`` equal substeps, ``u`` and ``p`` held
constant::

    h = dt / M
    k1 = f(x, u, p)            k2 = f(x + h/2 k1, u, p)
    k3 = f(x + h/2 k2, u, p)   k4 = f(x + h k3, u, p)
    x+ = x + h/6 (k1 + 2 k2 + 2 k3 + k4)

The local error is O(h^5), the global error over a horizon O(h^4).
"""

from __future__ import annotations

import casadi as ca

from crane_pin.exceptions import ControllerError
from crane_pin.symbolic.integrators import rk4_step


def as_xup(f: ca.Function) -> ca.Function:
    """Return ``f`` as a three-input Function ``f(x, u, p) -> xdot``.

    A two-input ``f(x, u)`` gets an empty parameter vector, so problems without stage parameters
    use the same code path as problems with a wind forecast.
    """
    if f.n_out() != 1:
        raise ControllerError(f"dynamics Function '{f.name()}' must have 1 output, has {f.n_out()}")
    if f.n_in() == 2:
        x = ca.SX.sym("x", f.size1_in(0))
        u = ca.SX.sym("u", f.size1_in(1))
        p = ca.SX.sym("p", 0)
        return ca.Function(f.name(), [x, u, p], [f(x, u)], ["x", "u", "p"], ["xdot"])
    if f.n_in() != 3:
        raise ControllerError(
            f"dynamics Function '{f.name()}' must take (x, u) or (x, u, p), takes {f.n_in()} inputs"
        )
    for i in range(3):
        if f.numel_in(i) and f.size2_in(i) != 1:
            raise ControllerError(
                f"dynamics Function '{f.name()}' input {f.name_in(i)} must be a column vector, "
                f"has shape {f.size_in(i)}"
            )
    if f.size1_out(0) != f.size1_in(0):
        raise ControllerError(
            f"dynamics Function '{f.name()}' returns {f.size1_out(0)} derivatives for "
            f"{f.size1_in(0)} states"
        )
    return f


def rk4(f: ca.Function, dt: float, substeps: int = 1) -> ca.Function:
    """Discrete map ``F(x, u, p) -> x(t + dt)`` by ``substeps`` RK4 steps of ``dt/substeps`` [s].

    Parameters
    ----------
    f
        Continuous dynamics ``f(x, u, p) -> xdot`` (or ``f(x, u)``), SX or MX.
    dt
        Interval length [s], > 0.
    substeps
        Number ``M`` of equal RK4 steps per interval, >= 1.
    """
    if not dt > 0:
        raise ControllerError(f"integrator dt must be > 0, got {dt!r}")
    if int(substeps) != substeps or substeps < 1:
        raise ControllerError(f"integrator substeps must be an integer >= 1, got {substeps!r}")
    f = as_xup(f)
    x = ca.SX.sym("x", f.size1_in(0))
    u = ca.SX.sym("u", f.size1_in(1))
    p = ca.SX.sym("p", f.size1_in(2))
    h = dt / int(substeps)
    xk = x
    for _ in range(int(substeps)):
        xk = rk4_step(f, xk, u, p, h)
    return ca.Function("rk4", [x, u, p], [xk], ["x", "u", "p"], ["xnext"])
