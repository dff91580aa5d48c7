"""The physical laws of crane-pin, each written once, generic over a math namespace.

Every form of the crane's physics (the numeric dynamics on ``pin.aba``, the CasADi twin, the
analytic Jacobians, the reduced NMPC models, the estimator, the reference models) evaluates its
drag, friction, integration step and sway angles through these functions, so a change of a law
here reaches all of them (``tests/test_laws.py`` checks that each use calls its law). The same
code runs on numpy arrays and on CasADi ``SX``/``MX``/``DM`` expressions, as Pinocchio writes its
algorithms once over a scalar type: the few operations that differ between the two come from a
:class:`Namespace`, picked from the arguments (:func:`namespace`) or passed as ``xp``.

Laws (docs/physics.md §2):

- quadratic wind drag ``F = ½ ρ C_D A |u| u`` [N] (:func:`drag_force`, derivative
  :func:`drag_force_jacobian`);
- joint friction ``τ_f = −d v − c tanh(v / v_s)`` [N or N·m] (:func:`friction_torque`,
  derivative :func:`friction_slope`);
- the rail-end buffers (:func:`buffer_force`) and the brake or drive that holds a travel axis
  (:func:`hold_force`);
- the classic RK4 step (:func:`rk4_step`);
- the sway angles from vertical ``(atan2(Δx, −Δz), atan2(Δy, −Δz))`` [rad] (:func:`sway_angles`,
  derivative :func:`sway_angles_jacobian`), and the joint angles of a single rope along the
  chord with their rates (:func:`chord_angles`).

Derivatives for CasADi come by its automatic differentiation of the same expressions; the
analytic ones for numpy are written beside their law. This module imports neither Pinocchio nor
CasADi (CasADi is loaded when a CasADi argument first arrives).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

#: Air density ρ [kg/m³] (docs/physics.md, conventions).
AIR_DENSITY = 1.2
#: Smoothing velocity ``v_s`` of the Coulomb friction [m/s or rad/s] (docs/physics.md §2).
COULOMB_VELOCITY = 0.01


@dataclass(frozen=True)
class Namespace:
    """The operations a law needs that numpy and CasADi spell differently.

    Attributes
    ----------
    name : str
        ``"numpy"`` or ``"casadi"``.
    tanh, atan2 : callable
        Elementwise functions.
    norm : callable
        Euclidean norm of a vector: over the last axis with the axis kept for numpy (rows of
        vectors, ``(..., k) -> (..., 1)``), of a column for CasADi (``(k, 1) -> (1, 1)``). The
        CasADi norm is guarded to a zero slope at 0: ``sqrt`` has an infinite slope there and
        ``d(|u| u)/du = |u| I + u uᵀ/|u|`` would evaluate 0/0 (a crane at rest in still air); of
        a scalar it is ``fabs`` (same value, slope ``sign(u)``, 0 at 0).
    stack : callable
        Components ``[a, b, ...]`` into one vector: the last numpy axis, a CasADi column.
    fmin, fmax : callable
        Elementwise minimum and maximum of two operands.
    where : callable
        ``where(condition, a, b)``: ``a`` where ``condition`` holds, else ``b``.
    """

    name: str
    tanh: Callable[[Any], Any]
    atan2: Callable[[Any, Any], Any]
    norm: Callable[[Any], Any]
    stack: Callable[[list], Any]
    fmin: Callable[[Any, Any], Any]
    fmax: Callable[[Any, Any], Any]
    where: Callable[[Any, Any, Any], Any]


def _numpy_norm(u: np.ndarray) -> np.ndarray:
    return np.sqrt((u * u).sum(axis=-1, keepdims=True))


NUMPY = Namespace("numpy", np.tanh, np.arctan2, _numpy_norm, lambda xs: np.stack(xs, axis=-1),
                  np.minimum, np.maximum, np.where)


@cache
def casadi_namespace() -> Namespace:
    """The CasADi :class:`Namespace` (imports CasADi on first call)."""
    import casadi as ca

    def norm(u):
        if u.numel() == 1:
            return ca.fabs(u)
        s2 = ca.dot(u, u)
        return ca.if_else(s2 > 0, ca.sqrt(s2), 0)

    return Namespace("casadi", ca.tanh, ca.atan2, norm, lambda xs: ca.vertcat(*xs), ca.fmin,
                     ca.fmax, ca.if_else)


def namespace(*values: Any) -> Namespace:
    """CasADi's namespace if any of ``values`` is a CasADi ``SX``/``MX``/``DM``, else numpy's."""
    for value in values:
        if type(value).__module__.startswith("casadi"):
            return casadi_namespace()
    return NUMPY


def drag_force(cda: Any, relative_velocity: Any, rho: float = AIR_DENSITY,
               xp: Namespace | None = None) -> Any:
    """Quadratic drag ``F = ½ ρ C_D A |u| u`` [N] of the relative air velocity ``u = w − v``.

    docs/physics.md §2 (Hoerner, *Fluid-Dynamic Drag*, 1965).

    Parameters
    ----------
    cda : float, array or CasADi expression
        Drag area ``C_D·A`` [m²]; for numpy a scalar or one per row of ``relative_velocity``
        (shape ``u.shape[:-1]``).
    relative_velocity : array or CasADi expression
        ``u`` [m/s]: numpy ``(..., k)`` rows of ``k``-vectors (``k = 1`` for a signed speed along
        one axis), or a CasADi column.
    rho : float
        Air density [kg/m³].
    xp : Namespace, optional
        Default :func:`namespace` of the arguments.

    Returns
    -------
    array or CasADi expression
        ``F`` [N], the shape of ``relative_velocity``.
    """
    xp = xp or namespace(cda, relative_velocity)
    if xp is NUMPY:
        u = np.asarray(relative_velocity, dtype=float)
        return (0.5 * rho * np.asarray(cda, dtype=float))[..., None] * _numpy_norm(u) * u
    return 0.5 * rho * cda * xp.norm(relative_velocity) * relative_velocity


def drag_force_jacobian(cda: Any, relative_velocity: Any,
                        rho: float = AIR_DENSITY) -> np.ndarray:
    """``∂F/∂u = ½ ρ C_D A (|u| I + u uᵀ / |u|)`` [kg/m] of :func:`drag_force` (numpy).

    The slope is 0 at ``u = 0`` (``|u| u`` is flat there; the ``0/0`` is kept out).

    Parameters
    ----------
    cda, relative_velocity, rho
        As in :func:`drag_force` (numpy only).

    Returns
    -------
    numpy.ndarray
        ``(..., k, k)``.
    """
    u = np.asarray(relative_velocity, dtype=float)
    speed = _numpy_norm(u)[..., None]
    outer = u[..., :, None] * u[..., None, :] / np.where(speed > 0, speed, 1.0)
    scale = (0.5 * rho * np.asarray(cda, dtype=float))[..., None, None]
    return scale * (speed * np.eye(u.shape[-1]) + outer)


def friction_torque(v: Any, viscous: Any, coulomb: Any, coulomb_velocity: float = COULOMB_VELOCITY,
                    xp: Namespace | None = None) -> Any:
    """Joint friction ``τ_f = −d v − c tanh(v / v_s)`` [N or N·m] (docs/physics.md §2).

    A viscous term and a Coulomb term smoothed by ``tanh`` over ``v_s`` so that the ODE stays
    Lipschitz (an exact ``sign`` would need an event-driven stick/slip integrator).

    Parameters
    ----------
    v : array or CasADi expression
        Joint velocity [m/s or rad/s].
    viscous : array or CasADi expression
        ``d`` [N·s/m or N·m·s/rad], broadcast against ``v``.
    coulomb : array or CasADi expression
        ``c`` [N or N·m], broadcast against ``v``.
    coulomb_velocity : float
        ``v_s`` [m/s or rad/s], > 0.
    xp : Namespace, optional
        Default :func:`namespace` of the arguments.
    """
    xp = xp or namespace(v, viscous, coulomb)
    return -viscous * v - coulomb * xp.tanh(v / coulomb_velocity)


def friction_slope(v: np.ndarray, viscous: Any, coulomb: Any,
                   coulomb_velocity: float = COULOMB_VELOCITY) -> np.ndarray:
    """``∂τ_f/∂v = −d − (c / v_s) sech²(v / v_s)`` of :func:`friction_torque` (numpy).

    ``sech² = 1 − tanh²``: ``cosh`` would overflow at ``|v| ≫ v_s``, where the slope is just 0.
    Pass ``coulomb=0`` for the viscous slope alone, ``viscous=0`` for the Coulomb part alone.
    """
    return -viscous - coulomb / coulomb_velocity * (1.0 - np.tanh(v / coulomb_velocity) ** 2)


def buffer_force(x: Any, xd: Any, lower: float, upper: float, stiffness: float, damping: float,
                 engage: float, xp: Namespace | None = None) -> Any:
    """Rail-end buffer force [N] on a travel axis at position ``x`` [m] and speed ``xd`` [m/s].

    Zero inside the travel ``[lower, upper]``; past a limit, with compression ``d``, the
    spring–damper ``k d + c min(d / d_e, 1) ḋ`` pushing back only (a buffer does not pull), its
    damper building up over the first ``d_e = engage`` of compression so that the force has no
    jump at contact (docs/physics.md §2).

    Parameters
    ----------
    x, xd : float, array or CasADi expression
        Axis position [m] and speed [m/s].
    lower, upper : float
        Travel limits [m] where the buffers start.
    stiffness, damping : float
        ``k`` [N/m] and ``c`` [N·s/m].
    engage : float
        ``d_e`` [m].
    xp : Namespace, optional
        Default :func:`namespace` of ``x`` and ``xd``.
    """
    xp = xp or namespace(x, xd)
    du, dl = x - upper, lower - x
    push_down = xp.fmin(0.0, -stiffness * du - damping * xp.fmin(du / engage, 1.0) * xd)
    push_up = xp.fmax(0.0, stiffness * dl - damping * xp.fmin(dl / engage, 1.0) * xd)
    return xp.where(du > 0, push_down, xp.where(dl > 0, push_up, 0.0))


def hold_force(x: Any, xd: Any, hold: Any, mass: float, bandwidth: float, force_limit: float,
               speed_limit: float | None = None, xp: Namespace | None = None) -> Any:
    """Brake or drive force [N] holding a travel axis at ``hold`` [m] (docs/physics.md §2).

    The critically damped position loop ``F = sat(k (x_h − x) − c ẋ, F_max)`` with
    ``k = m ω²``, ``c = 2 m ω`` on the carried mass ``m`` at the bandwidth ``ω``, saturated at
    ``±F_max``; with a speed limit ``v_max`` (a drive) it pushes no further in the direction of
    travel once ``|ẋ| ≥ v_max`` (``F = 0`` there when ``F ẋ > 0``). A brake has no speed limit.

    Parameters
    ----------
    x, xd : float, array or CasADi expression
        Axis position [m] and speed [m/s].
    hold : float, array or CasADi expression
        Held position ``x_h`` [m].
    mass : float
        ``m`` [kg].
    bandwidth : float
        ``ω`` [rad/s].
    force_limit : float
        ``F_max`` [N].
    speed_limit : float, optional
        ``v_max`` [m/s]; ``None`` for none.
    xp : Namespace, optional
        Default :func:`namespace` of ``x``, ``xd`` and ``hold``.
    """
    xp = xp or namespace(x, xd, hold)
    force = mass * bandwidth * bandwidth * (hold - x) - 2 * mass * bandwidth * xd
    force = xp.fmin(xp.fmax(force, -force_limit), force_limit)
    if speed_limit is None:
        return force
    return xp.where(abs(xd) >= speed_limit, xp.where(force * xd > 0, 0.0, force), force)


def rk4_step(stage: Callable[[float, Any], Any], x: Any, h: Any) -> Any:
    """One classic Runge–Kutta step ``x(t) → x(t + h)`` (docs/physics.md §2, Hairer et al.)::

        k1 = f(t, x),                k2 = f(t + h/2, x + h/2 k1),
        k3 = f(t + h/2, x + h/2 k2), k4 = f(t + h, x + h k3),
        x⁺ = x + h/6 (k1 + 2 k2 + 2 k3 + k4).

    Local error O(h⁵), global O(h⁴).

    Parameters
    ----------
    stage : callable
        ``stage(c, y) -> ẏ`` at the time ``t + c·h`` of the node ``c`` (0, ½ or 1), so a caller
        can evaluate a time-varying input (a wind sample) at the node.
    x : array or CasADi expression
        State at ``t`` (any type with ``+`` and scalar ``*``).
    h : float or CasADi expression
        Step [s].
    """
    k1 = stage(0.0, x)
    k2 = stage(0.5, x + 0.5 * h * k1)
    k3 = stage(0.5, x + 0.5 * h * k2)
    k4 = stage(1.0, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def sway_angles(offset: Any, xp: Namespace | None = None) -> Any:
    """Rope angles from vertical in the x–z and y–z planes ``(atan2(Δx, −Δz), atan2(Δy, −Δz))``
    [rad] of the hook-minus-suspension-point offset ``Δ`` [m] (the raw sway, not about the drag
    equilibrium).

    Parameters
    ----------
    offset : array or CasADi expression
        ``Δ``: numpy ``(..., 3)`` or a CasADi column of 3.
    xp : Namespace, optional
        Default :func:`namespace` of ``offset``.

    Returns
    -------
    array or CasADi expression
        ``(..., 2)`` for numpy, a CasADi column of 2.
    """
    xp = xp or namespace(offset)
    d = offset if xp is not NUMPY else np.asarray(offset, dtype=float)
    dx, dy, dz = (d[..., 0], d[..., 1], d[..., 2]) if xp is NUMPY else (d[0], d[1], d[2])
    return xp.stack([xp.atan2(dx, -dz), xp.atan2(dy, -dz)])


def chord_angles(offset: np.ndarray, rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles ``(a, c)`` [rad] of a single rigid rope along the offset ``d`` [m] and their
    rates [rad/s] for the offset's rate ``ḋ`` [m/s] (numpy), in the single-link URDF convention
    ``d/|d| = (sin a cos c, sin c, −cos a cos c)``::

        a = atan2(d_x, −d_z),   ȧ = (d_x ḋ_z − d_z ḋ_x) / ρ²,   ρ = √(d_x² + d_z²)
        c = atan2(d_y, ρ),      ċ = (ρ ḋ_y − d_y ρ̇) / |d|²,    ρ̇ = (d_x ḋ_x + d_z ḋ_z) / ρ

    ``a`` is :func:`sway_angles`'s first angle; ``tan c = tan(sway_y) cos a``.
    """
    d, dd = offset, rate
    if np.ndim(d) == 1 and np.ndim(dd) == 1:
        # one offset (a controller's state map, every step): the same formulas on floats, a
        # tenth of the time of numpy's scalar operations
        (x, y, z), (xd, yd, zd) = np.asarray(d, float).tolist(), np.asarray(dd, float).tolist()
        r2 = x * x + z * z
        if r2 > 0.0:  # else numpy's inf / nan (a horizontal rope along y), not an exception
            r = math.sqrt(r2)
            r_dot = (x * xd + z * zd) / r
            return (np.array([math.atan2(x, -z), math.atan2(y, r)]),
                    np.array([(x * zd - z * xd) / r2, (r * yd - y * r_dot) / (r2 + y * y)]))
    rho2 = d[0] ** 2 + d[2] ** 2
    rho = np.sqrt(rho2)
    rho_dot = (d[0] * dd[0] + d[2] * dd[2]) / rho
    return (np.array([np.arctan2(d[0], -d[2]), np.arctan2(d[1], rho)]),
            np.array([(d[0] * dd[2] - d[2] * dd[0]) / rho2,
                      (rho * dd[1] - d[1] * rho_dot) / (rho2 + d[1] ** 2)]))


def sway_angles_jacobian(offset: np.ndarray) -> np.ndarray:
    """``∂(sway_x, sway_y)/∂Δ`` [rad/m] of :func:`sway_angles` (numpy, one offset ``(3,)``).

    ``∂ atan2(a, b) = (b δa − a δb) / (a² + b²)`` with ``a = Δx`` or ``Δy`` and ``b = −Δz``.

    Returns
    -------
    numpy.ndarray
        ``(2, 3)``.
    """
    d = np.asarray(offset, dtype=float)
    out = np.zeros((2, 3))
    for k in (0, 1):
        a, b = d[k], -d[2]
        s = a * a + b * b
        out[k, k], out[k, 2] = b / s, a / s
    return out
