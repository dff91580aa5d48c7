r"""INTECO 3D crane: the 10-state (rope length is a state) and 8-state (constant rope) models.

Transcribed from the physics reference §1.1–1.3 (INTECO "3DCrane" manual model, as re-implemented
in RedFox20/Crane3dPlugin ``Model.cpp``). Written from the equations only; nothing here uses
Pinocchio, so the Pinocchio crane can be validated against it.

INTECO coordinates
------------------
- ``x_w`` [m]: rail (bridge) position along x; moving mass ``m_w + m_s``.
- ``y_w`` [m]: cart (trolley) position along y on the rail; moving mass ``m_w``.
- ``R`` [m]: rope length, trolley to payload ``m_c``.
- ``α`` [rad]: angle between the +y axis and the rope; ``β`` [rad]: angle between −z and the
  rope's projection on the x–z plane. The rope hangs vertically at ``α = π/2, β = 0``.
- Payload relative to the cart: ``(R sinα sinβ, R cosα, −R sinα cosβ)``.

Inputs are net accelerations with friction folded in (``μ1 = m_c/m_w``, ``μ2 = m_c/(m_w+m_s)``):
``N1 = (F_y − T_y)/m_w``, ``N2 = (F_x − T_x)/(m_w + m_s)``, ``N3 = (F_R − T_R)/m_c``, where
``F_R`` is the rope tension pulling the payload up the rope (``N3 = g`` holds a hanging load).

State orders: 10-state ``(y_w, ẏ_w, x_w, ẋ_w, α, α̇, β, β̇, R, Ṙ)``, 8-state the first eight.

Correspondence with the crane-pin URDF (for the Pinocchio comparison)
---------------------------------------------------------------------
The URDF rope hangs from the trolley by two revolute joints: first ``sway_x`` (angle ``θx``,
axis −y, positive moves the hook towards +x), then ``sway_y`` (angle ``θy``, axis +x, positive
moves the hook towards +y). The hook position relative to the trolley is

    ``(R cosθy sinθx, R sinθy, −R cosθy cosθx)``,

which equals the INTECO one with ``β = θx`` and ``α = π/2 − θy`` (so ``α̇ = −θ̇y``, ``β̇ = θ̇x``).
Use :func:`inteco_from_joint` and :func:`joint_from_inteco` to convert. In joint space the
generalized forces are ``τ_x = (m_w + m_s) N2`` (gantry), ``τ_y = m_w N1`` (trolley) and, for a
hoist prismatic joint whose coordinate is the rope length ``R`` (positive pays rope out),
``τ_R = −m_c N3``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from crane_pin.reference.pendulum import G


@dataclass(frozen=True)
class IntecoParams:
    """Physical parameters of the INTECO 3D crane (defaults: Rebane / TalTech values, §1.5).

    Parameters
    ----------
    m_c : float
        Payload mass [kg].
    m_w : float
        Cart (trolley) mass [kg].
    m_s : float
        Rail (bridge) mass [kg]; the rail carries the cart, so x moves ``m_w + m_s``.
    g : float
        Gravity [m/s²].
    R : float
        Rope length used by the constant-rope model :func:`rhs8` [m].
    """

    m_c: float = 1.0
    m_w: float = 1.155
    m_s: float = 2.2
    g: float = G
    R: float = 0.5

    @property
    def mu1(self) -> float:
        """``μ1 = m_c / m_w`` [-]."""
        return self.m_c / self.m_w

    @property
    def mu2(self) -> float:
        """``μ2 = m_c / (m_w + m_s)`` [-]."""
        return self.m_c / (self.m_w + self.m_s)


def _inertia_factor(alpha: float, beta: float, p: IntecoParams) -> float:
    """``A = 1 + μ1 cos²α + μ2 sin²α sin²β`` [-], shared by both models."""
    sa, ca, sb = math.sin(alpha), math.cos(alpha), math.sin(beta)
    return 1.0 + p.mu1 * ca * ca + p.mu2 * sa * sa * sb * sb


def rhs10(x: np.ndarray, N1: float, N2: float, N3: float, params: IntecoParams) -> np.ndarray:
    r"""Time derivative of the 10-state INTECO model (§1.2).

    .. math::

        V_5 &= R\dot\beta^2\sin\alpha\cos\alpha - 2\dot R\dot\alpha + g\cos\alpha\cos\beta \\
        V_6 &= 2\dot\beta(R\dot\alpha\cos\alpha + \dot R\sin\alpha) + g\sin\beta \\
        V_7 &= R\dot\beta^2\sin^2\alpha + g\sin\alpha\cos\beta + R\dot\alpha^2 \\
        \ddot y_w &= N_1 + \mu_1\cos\alpha\,N_3 \\
        \ddot x_w &= N_2 + \mu_2\sin\alpha\sin\beta\,N_3 \\
        \ddot\alpha &= [\sin\alpha N_1 - \cos\alpha\sin\beta N_2
                      + (\mu_1 - \mu_2\sin^2\beta)\sin\alpha\cos\alpha N_3 + V_5]/R \\
        \ddot\beta &= -[\cos\beta N_2 + \mu_2\sin\alpha\sin\beta\cos\beta N_3 + V_6]
                     /(R\sin\alpha) \\
        \ddot R &= -\cos\alpha N_1 - \sin\alpha\sin\beta N_2
                   - (1 + \mu_1\cos^2\alpha + \mu_2\sin^2\alpha\sin^2\beta) N_3 + V_7

    Parameters
    ----------
    x : array_like, shape (10,)
        ``(y_w, ẏ_w, x_w, ẋ_w, α, α̇, β, β̇, R, Ṙ)`` [m, m/s, m, m/s, rad, rad/s, rad, rad/s, m, m/s].
    N1, N2, N3 : float
        Net input accelerations of cart, rail and rope [m/s²] (see the module docstring).
    params : IntecoParams
        Masses and gravity.

    Returns
    -------
    numpy.ndarray, shape (10,)
        ``ẋ`` in the same order.
    """
    _, dy, _, dx, alpha, dalpha, beta, dbeta, R, dR = x
    g, mu1, mu2 = params.g, params.mu1, params.mu2
    sa, ca, sb, cb = math.sin(alpha), math.cos(alpha), math.sin(beta), math.cos(beta)
    V5 = R * dbeta**2 * sa * ca - 2.0 * dR * dalpha + g * ca * cb
    V6 = 2.0 * dbeta * (R * dalpha * ca + dR * sa) + g * sb
    V7 = R * dbeta**2 * sa * sa + g * sa * cb + R * dalpha**2
    ddy = N1 + mu1 * ca * N3
    ddx = N2 + mu2 * sa * sb * N3
    ddalpha = (sa * N1 - ca * sb * N2 + (mu1 - mu2 * sb * sb) * sa * ca * N3 + V5) / R
    ddbeta = -(cb * N2 + mu2 * sa * sb * cb * N3 + V6) / (R * sa)
    ddR = -ca * N1 - sa * sb * N2 - _inertia_factor(alpha, beta, params) * N3 + V7
    return np.array([dy, ddy, dx, ddx, dalpha, ddalpha, dbeta, ddbeta, dR, ddR])


def rhs8(x: np.ndarray, N1: float, N2: float, params: IntecoParams) -> np.ndarray:
    r"""Time derivative of the 8-state constant-rope INTECO model (§1.3), rope length ``params.R``.

    .. math::

        A &= 1 + \mu_1\cos^2\alpha + \mu_2\sin^2\alpha\sin^2\beta,\qquad B = 1 + \mu_1 \\
        V_1 &= \mu_1 R\cos\alpha(\dot\alpha^2 + \sin^2\alpha\,\dot\beta^2)
               + \mu_1 g\sin\alpha\cos\alpha\cos\beta \\
        V_2 &= \mu_2 R\sin\beta(\sin^3\alpha\,\dot\beta^2 + \sin\alpha\,\dot\alpha^2)
               + \mu_2 g\sin^2\alpha\sin\beta\cos\beta \\
        V_3 &= B g\cos\alpha\cos\beta + B R\sin\alpha\cos\alpha\,\dot\beta^2
               + (\mu_1 - \mu_2\sin^2\beta) R\sin\alpha\cos\alpha\,\dot\alpha^2 \\
        V_4 &= \mu_2 R\sin\alpha\sin\beta\cos\beta(\dot\alpha^2 + \sin^2\alpha\,\dot\beta^2)
               + (B + (\mu_2 - \mu_1)\sin^2\alpha) g\sin\beta
               + 2RA\cos\alpha\,\dot\alpha\dot\beta \\
        \ddot x_w &= [-\mu_2\sin\alpha\cos\alpha\sin\beta N_1
                      + (1 + \mu_1\cos^2\alpha) N_2 + V_2]/A \\
        \ddot y_w &= [(1 + \mu_2\sin^2\alpha\sin^2\beta) N_1
                      - \mu_1\sin\alpha\cos\alpha\sin\beta N_2 + V_1]/A \\
        \ddot\alpha &= [(1 + \mu_2\sin^2\beta)\sin\alpha N_1
                        - B\cos\alpha\sin\beta N_2 + V_3]/(RA) \\
        \ddot\beta &= [\mu_2\sin\alpha\cos\alpha\sin\beta\cos\beta N_1
                      - (B - \mu_1\sin^2\alpha)\cos\beta N_2 - V_4]/(RA\sin\alpha)

    Parameters
    ----------
    x : array_like, shape (8,)
        ``(y_w, ẏ_w, x_w, ẋ_w, α, α̇, β, β̇)`` [m, m/s, m, m/s, rad, rad/s, rad, rad/s].
    N1, N2 : float
        Net input accelerations of cart and rail [m/s²].
    params : IntecoParams
        Masses, gravity and the constant rope length ``R``.

    Returns
    -------
    numpy.ndarray, shape (8,)
        ``ẋ`` in the same order.
    """
    _, dy, _, dx, alpha, dalpha, beta, dbeta = x
    g, mu1, mu2, R = params.g, params.mu1, params.mu2, params.R
    sa, ca, sb, cb = math.sin(alpha), math.cos(alpha), math.sin(beta), math.cos(beta)
    A = _inertia_factor(alpha, beta, params)
    B = 1.0 + mu1
    da2, db2 = dalpha**2, dbeta**2
    V1 = mu1 * R * ca * (da2 + sa * sa * db2) + mu1 * g * sa * ca * cb
    V2 = mu2 * R * sb * (sa**3 * db2 + sa * da2) + mu2 * g * sa * sa * sb * cb
    V3 = B * g * ca * cb + B * R * sa * ca * db2 + (mu1 - mu2 * sb * sb) * R * sa * ca * da2
    V4 = (
        mu2 * R * sa * sb * cb * (da2 + sa * sa * db2)
        + (B + (mu2 - mu1) * sa * sa) * g * sb
        + 2.0 * R * A * ca * dalpha * dbeta
    )
    ddx = (-mu2 * sa * ca * sb * N1 + (1.0 + mu1 * ca * ca) * N2 + V2) / A
    ddy = ((1.0 + mu2 * sa * sa * sb * sb) * N1 - mu1 * sa * ca * sb * N2 + V1) / A
    ddalpha = ((1.0 + mu2 * sb * sb) * sa * N1 - B * ca * sb * N2 + V3) / (R * A)
    ddbeta = (mu2 * sa * ca * sb * cb * N1 - (B - mu1 * sa * sa) * cb * N2 - V4) / (R * A * sa)
    return np.array([dy, ddy, dx, ddx, dalpha, ddalpha, dbeta, ddbeta])


def hold_length_input(x: np.ndarray, N1: float, N2: float, params: IntecoParams) -> float:
    r"""Rope input ``N3`` [m/s²] that makes ``R̈ = 0`` in :func:`rhs10` at state ``x``.

    Solving the ``R̈`` equation of §1.2 for ``N3``:

    .. math:: N_3 = \frac{V_7 - \cos\alpha N_1 - \sin\alpha\sin\beta N_2}
                         {1 + \mu_1\cos^2\alpha + \mu_2\sin^2\alpha\sin^2\beta}

    Parameters
    ----------
    x : array_like, shape (10,)
        10-state vector (see :func:`rhs10`).
    N1, N2 : float
        Net input accelerations of cart and rail [m/s²].
    params : IntecoParams
        Masses and gravity.
    """
    alpha, dalpha, beta, dbeta, R = x[4], x[5], x[6], x[7], x[8]
    sa, ca, sb, cb = math.sin(alpha), math.cos(alpha), math.sin(beta), math.cos(beta)
    V7 = R * dbeta**2 * sa * sa + params.g * sa * cb + R * dalpha**2
    return (V7 - ca * N1 - sa * sb * N2) / _inertia_factor(alpha, beta, params)


def payload_offset(alpha: float, beta: float, R: float) -> np.ndarray:
    """Payload position relative to the cart ``(R sinα sinβ, R cosα, −R sinα cosβ)`` [m]."""
    sa = math.sin(alpha)
    return np.array([R * sa * math.sin(beta), R * math.cos(alpha), -R * sa * math.cos(beta)])


def hook_offset_from_joint(theta_x: float, theta_y: float, R: float) -> np.ndarray:
    """Hook position relative to the trolley for the URDF sway joints [m].

    ``(R cosθy sinθx, R sinθy, −R cosθy cosθx)`` with ``θx = sway_x``, ``θy = sway_y`` [rad].
    """
    cy = math.cos(theta_y)
    return np.array(
        [R * cy * math.sin(theta_x), R * math.sin(theta_y), -R * cy * math.cos(theta_x)]
    )


def inteco_from_joint(
    theta_x: float, theta_y: float, dtheta_x: float, dtheta_y: float
) -> tuple[float, float, float, float]:
    """URDF sway angles and rates -> INTECO ``(α, α̇, β, β̇)`` [rad, rad/s].

    ``α = π/2 − θy``, ``α̇ = −θ̇y``, ``β = θx``, ``β̇ = θ̇x``.
    """
    return 0.5 * math.pi - theta_y, -dtheta_y, theta_x, dtheta_x


def joint_from_inteco(
    alpha: float, dalpha: float, beta: float, dbeta: float
) -> tuple[float, float, float, float]:
    """INTECO ``(α, α̇, β, β̇)`` -> URDF ``(θx, θy, θ̇x, θ̇y)`` [rad, rad/s].

    Inverse of :func:`inteco_from_joint`: ``θx = β``, ``θy = π/2 − α``, ``θ̇x = β̇``, ``θ̇y = −α̇``.
    """
    return beta, 0.5 * math.pi - alpha, dbeta, -dalpha
