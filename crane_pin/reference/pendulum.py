r"""Planar single pendulum: nonlinear and linear ODEs, closed-form periods, wind-loaded hook.

Analytic reference for validating the Pinocchio crane dynamics (docs/physics.md §6.1, §6.2,
§6.5). Written from the equations only; nothing here uses Pinocchio. The drag law is the
project's one (:func:`crane_pin.laws.drag_force`), so a change of the law reaches this reference
too; ``tests/test_laws.py`` checks the law itself against its closed form.

Convention: the pivot sits at ``(x_p, 0)``, the point mass ``m`` [kg] hangs at
``(x_p + r sinθ, -r cosθ)`` on a massless rod of length ``r`` [m]; ``θ = 0`` is hanging straight
down and ``θ > 0`` moves the mass towards +x. State vectors are ``(θ, θ̇)`` [rad, rad/s].
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import ellipk

from crane_pin import laws

#: Standard gravity [m/s²], the value the physics reference uses.
G = 9.81
#: Air density [kg/m³], the value the physics reference uses.
RHO_AIR = laws.AIR_DENSITY


def pendulum_rhs(t: float, x: np.ndarray, r: float, g: float = G, a: float = 0.0) -> np.ndarray:
    r"""Nonlinear pendulum with a pivot accelerating horizontally.

    .. math:: \ddot\theta = -\frac{a\cos\theta + g\sin\theta}{r}

    from the Lagrangian ``L = ½m[(ẋ_p + r cosθ θ̇)² + (r sinθ θ̇)²] + m g r cosθ`` with ``ẍ_p = a``.

    Parameters
    ----------
    t : float
        Time [s] (unused; present for ``scipy.integrate.solve_ivp``).
    x : array_like, shape (2,)
        State ``(θ, θ̇)`` [rad, rad/s].
    r : float
        Rod length [m].
    g : float
        Gravity [m/s²].
    a : float
        Horizontal pivot acceleration along +x [m/s²]; 0 for a fixed pivot.

    Returns
    -------
    numpy.ndarray, shape (2,)
        ``(θ̇, θ̈)`` [rad/s, rad/s²].
    """
    theta, dtheta = x
    return np.array([dtheta, -(a * math.cos(theta) + g * math.sin(theta)) / r])


def linear_pendulum_rhs(
    t: float, x: np.ndarray, r: float, g: float = G, a: float = 0.0
) -> np.ndarray:
    r"""Small-angle linearisation of :func:`pendulum_rhs` about ``θ = 0``.

    .. math:: \ddot\theta = -\frac{a + g\,\theta}{r}

    Its transfer function from pivot acceleration to angle is ``θ/a = -(1/r)/(s² + g/r)``.

    Parameters and return value as in :func:`pendulum_rhs`.
    """
    theta, dtheta = x
    return np.array([dtheta, -(a + g * theta) / r])


def pendulum_energy(x: np.ndarray, r: float, m: float = 1.0, g: float = G) -> np.ndarray:
    r"""Total energy of the fixed-pivot pendulum [J].

    .. math:: E = \tfrac12 m r^2 \dot\theta^2 - m g r \cos\theta

    Parameters
    ----------
    x : array_like, shape (2,) or (2, n)
        State(s) ``(θ, θ̇)`` [rad, rad/s]; columns are time samples (``solve_ivp``'s ``y``).
    r : float
        Rod length [m].
    m : float
        Mass [kg].
    g : float
        Gravity [m/s²].
    """
    theta, dtheta = np.asarray(x, dtype=float)
    return 0.5 * m * r**2 * dtheta**2 - m * g * r * np.cos(theta)


def small_angle_period(r: float, g: float = G) -> float:
    r"""Small-angle period ``T0 = 2π √(r/g)`` [s] of a pendulum of length ``r`` [m]."""
    return 2.0 * math.pi * math.sqrt(r / g)


def exact_period(theta0: float, r: float, g: float = G) -> float:
    r"""Exact period of the nonlinear pendulum released from rest at amplitude ``θ0`` [rad].

    .. math:: T = 4\sqrt{r/g}\,K(k),\qquad k = \sin(\theta_0/2)

    with ``K`` the complete elliptic integral of the first kind. ``scipy.special.ellipk`` takes
    the parameter ``m = k²``, not the modulus ``k``.

    Parameters
    ----------
    theta0 : float
        Amplitude [rad], ``0 <= |θ0| < π``.
    r : float
        Rod length [m].
    g : float
        Gravity [m/s²].

    Returns
    -------
    float
        Period [s].
    """
    if not abs(theta0) < math.pi:
        raise ValueError(f"amplitude theta0 must satisfy |theta0| < pi, got {theta0!r}")
    k = math.sin(0.5 * theta0)
    return 4.0 * math.sqrt(r / g) * float(ellipk(k * k))


def drag_force(relative_speed: float | np.ndarray, cd_area: float, rho: float = RHO_AIR):
    r"""Quadratic drag ``F = ½ ρ C_D A · u|u|`` [N] for the relative air speed ``u`` [m/s]
    along one axis (:func:`crane_pin.laws.drag_force` of a one-component velocity).

    Parameters
    ----------
    relative_speed : float or array
        Air speed relative to the body, ``u = w - v`` [m/s], signed.
    cd_area : float
        Drag area ``C_D·A`` [m²].
    rho : float
        Air density [kg/m³].
    """
    u = np.asarray(relative_speed, dtype=float)
    return laws.drag_force(cd_area, u[..., None], rho, laws.NUMPY)[..., 0]


def static_drag_angle(force: float, m: float, g: float = G) -> float:
    r"""Steady sway angle under a constant horizontal force: ``θ_ss = atan(F / (m g))`` [rad].

    Parameters
    ----------
    force : float
        Horizontal force on the hook [N].
    m : float
        Hook mass [kg].
    g : float
        Gravity [m/s²].
    """
    return math.atan2(force, m * g)


@dataclass(frozen=True)
class WindLoadedHook:
    r"""Damped pendulum (fixed pivot) with quadratic wind drag on the hook point mass.

    Equation of motion (moments about the pivot), hook at ``(r sinθ, −r cosθ)``:

    .. math::

        m r^2 \ddot\theta = -m g r \sin\theta - k\,\dot\theta + r\cos\theta\,F_x
                           + r\sin\theta\,F_z

    The pivot damping ``k`` [N·m·s/rad] is a viscous torque ``−k θ̇`` at the pivot joint, and
    ``w(t)`` is the horizontal wind speed along +x. Two drag laws:

    - ``vertical_drag=False`` (the textbook hook model): only the horizontal relative speed counts,

      .. math:: F_x = \tfrac12 \rho C_D A\,(w - v_h)\,|w - v_h|,\quad
                v_h = r\cos\theta\,\dot\theta,\quad F_z = 0

    - ``vertical_drag=True`` (drag on the full relative air velocity of the point, as a 3-D
      drag body sees it): with ``u = (w − r cosθ θ̇, −r sinθ θ̇)``,

      .. math:: (F_x, F_z) = \tfrac12 \rho C_D A\,|u|\,u

    Both agree when ``θ̇ = 0`` (same static angle ``atan(F/(m g))``) and when ``θ = 0``.

    Parameters
    ----------
    m : float
        Hook mass [kg].
    r : float
        Rope length, pivot to hook [m].
    k : float
        Pivot damping [N·m·s/rad].
    cd_area : float
        Hook drag area ``C_D·A`` [m²].
    wind : float or callable
        Wind speed along +x [m/s], constant or a function ``w(t)`` of time [s].
    rho : float
        Air density [kg/m³].
    g : float
        Gravity [m/s²].
    vertical_drag : bool
        Use the full relative velocity (see above) instead of its horizontal part only.
    """

    m: float
    r: float
    k: float
    cd_area: float
    wind: float | Callable[[float], float] = 0.0
    rho: float = RHO_AIR
    g: float = G
    vertical_drag: bool = False

    def wind_speed(self, t: float) -> float:
        """Wind speed ``w(t)`` [m/s] along +x."""
        return float(self.wind(t)) if callable(self.wind) else float(self.wind)

    def wind_force(self, t: float, theta: float, dtheta: float) -> np.ndarray:
        """Drag on the hook ``(F_x, F_z)`` [N] at time ``t`` [s] and state ``(θ, θ̇)``."""
        u_x = self.wind_speed(t) - self.r * math.cos(theta) * dtheta
        if not self.vertical_drag:
            return np.array([float(drag_force(u_x, self.cd_area, self.rho)), 0.0])
        u = np.array([u_x, -self.r * math.sin(theta) * dtheta])
        return laws.drag_force(self.cd_area, u, self.rho, laws.NUMPY)

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """``(θ̇, θ̈)`` [rad/s, rad/s²] at time ``t`` [s] and state ``x = (θ, θ̇)``."""
        theta, dtheta = x
        m, r = self.m, self.r
        f_x, f_z = self.wind_force(t, theta, dtheta)
        torque = (
            -m * self.g * r * math.sin(theta)
            - self.k * dtheta
            + r * (math.cos(theta) * f_x + math.sin(theta) * f_z)
        )
        return np.array([dtheta, torque / (m * r * r)])

    def static_angle(self) -> float:
        """Equilibrium angle under the wind at ``t = 0`` held steady: ``atan(F/(m g))`` [rad]."""
        force = float(drag_force(self.wind_speed(0.0), self.cd_area, self.rho))
        return static_drag_angle(force, self.m, self.g)
