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


def _check_steps(dt: float, substeps: int) -> None:
    if not dt > 0:
        raise ControllerError(f"integrator dt must be > 0, got {dt!r}")
    if int(substeps) != substeps or substeps < 1:
        raise ControllerError(f"integrator substeps must be an integer >= 1, got {substeps!r}")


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
    _check_steps(dt, substeps)
    f = as_xup(f)
    x = ca.SX.sym("x", f.size1_in(0))
    u = ca.SX.sym("u", f.size1_in(1))
    p = ca.SX.sym("p", f.size1_in(2))
    h = dt / int(substeps)
    xk = x
    for _ in range(int(substeps)):
        xk = rk4_step(f, xk, u, p, h)
    return ca.Function("rk4", [x, u, p], [xk], ["x", "u", "p"], ["xnext"])


def rk4_linearisation(f: ca.Function, dt: float, substeps: int = 1) -> ca.Function:
    """``L(x, u, p) -> (x(t + dt), ∂x(t + dt)/∂(x, u))``: the map of :func:`rk4` and its exact
    Jacobian, by RK4 on the state and its sensitivity ``Φ = ∂x/∂(x, u)`` together::

        Φ(0) = [I 0],   Φ' = ∂f/∂(x, u) · [Φ; 0 I]   (each stage at RK4's own stage state)

    Parameters
    ----------
    f
        Continuous dynamics ``f(x, u, p) -> xdot`` (or ``f(x, u)``), SX.
    dt
        Interval length [s], > 0.
    substeps
        Number ``M`` of equal RK4 steps per interval, >= 1.

    Why: differentiating the explicit RK4 formula stage by stage is the same as this recursion,
    so ``Φ`` equals the Jacobian of the discrete map (to rounding, ~1e-16), while the
    ``nx + nu`` forward directions run through ``f`` only (its Jacobian ``∂f/∂(x, u)``, a few
    times ``f``) instead of through the whole RK4 graph: the shipyard gantry twin's interval
    15788 -> 8282 SX instructions, INTECO's five substeps 109226 -> 56468. The state is the
    same arithmetic as :func:`rk4` (bit for bit).
    """
    _check_steps(dt, substeps)
    f = as_xup(f)
    nx, nu, np_ = f.size1_in(0), f.size1_in(1), f.size1_in(2)
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", np_)
    y = ca.SX.sym("y", nx)
    fy = f(y, u, p)
    # forward mode with the identity seed: its zeros and ones fold away, and for INTECO it has
    # 1448 instructions where ca.jacobian's choice has 2143; sparsify drops the folded zeros, so
    # that Φ keeps the structural zeros of ca.jacobian(F) (a pendulum model's 66 of 80 entries)
    jac = ca.sparsify(ca.jtimes(fy, ca.vertcat(y, u), ca.SX.eye(nx + nu), False))
    f_lin = ca.Function("rk4_linearisation_ode", [y, u, p], [fy, jac])
    held = ca.horzcat(ca.SX(nu, nx), ca.SX.eye(nu))  # ca.SX(n, m): structural zeros

    def augmented(Y: ca.SX, u_: ca.SX, p_: ca.SX) -> ca.SX:
        ydot, J = f_lin(Y[:, 0], u_, p_)
        return ca.horzcat(ydot, ca.mtimes(J, ca.vertcat(Y[:, 1:], held)))

    Y = ca.horzcat(x, ca.SX.eye(nx), ca.SX(nx, nu))
    for _ in range(int(substeps)):
        Y = rk4_step(augmented, Y, u, p, dt / int(substeps))
    return ca.Function("rk4_linearisation", [x, u, p], [Y[:, 0], Y[:, 1:]],
                       ["x", "u", "p"], ["xnext", "jac"])
