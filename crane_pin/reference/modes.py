r"""Normal-mode frequencies of hanging pendulum chains (physics reference §6.3, §6.4).

Analytic / small-oscillation references for the multi-link rope models; nothing here uses
Pinocchio.

Planar chain model
------------------
``n`` rigid links hang from a fixed pivot, link ``i`` (0 = top) has length ``l_i`` [m], mass
``m_i`` [kg] with its centre of mass a fraction ``c_i`` down the link and a centroidal moment of
inertia ``I_i`` [kg·m²]. With absolute link angles ``θ_i`` from the vertical, the centre of mass of
link ``i`` sits at

.. math:: x_i = \sum_{k<i} l_k \sin\theta_k + c_i l_i \sin\theta_i,\qquad
          z_i = -\sum_{k<i} l_k \cos\theta_k - c_i l_i \cos\theta_i .

For small angles ``x_i ≈ J_i θ`` with ``J_{ik} = l_k`` (k < i), ``c_i l_i`` (k = i), 0 (k > i), so

.. math::

    T &= \tfrac12 \dot\theta^T M \dot\theta,\quad M = \sum_i m_i J_i^T J_i + \mathrm{diag}(I_i) \\
    V &\approx \mathrm{const} + \tfrac12 \theta^T K \theta,\quad
        K = \mathrm{diag}\Big(g\,l_k \sum_{i>k} m_i + g\,c_k l_k m_k\Big)

and the mode frequencies solve the generalized eigenproblem ``K φ = ω² M φ``
(:func:`scipy.linalg.eigh`). A point mass at the end of a massless link is ``c = 1, I = 0``; a
uniform rod is ``c = 1/2, I = m l²/12``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import eigh
from scipy.special import jn_zeros

from crane_pin.reference.pendulum import G


def double_pendulum_frequencies(
    m1: float, m2: float, l1: float, l2: float, g: float = G
) -> tuple[float, float]:
    r"""Normal-mode angular frequencies of a point-mass double pendulum [rad/s].

    .. math::

        \omega^2 = \frac{g}{2 m_1 l_1 l_2}\Big[M(l_1 + l_2)
                   \mp \sqrt{M^2 (l_1 + l_2)^2 - 4 M m_1 l_1 l_2}\Big],\qquad M = m_1 + m_2

    Parameters
    ----------
    m1, m2 : float
        Upper (hook) and lower (load) mass [kg].
    l1, l2 : float
        Upper (rope) and lower (rigging) link length [m].
    g : float
        Gravity [m/s²].

    Returns
    -------
    tuple of float
        ``(ω1, ω2)`` with ``ω1 < ω2`` [rad/s].
    """
    M = m1 + m2
    s = l1 + l2
    root = math.sqrt(M * M * s * s - 4.0 * M * m1 * l1 * l2)
    scale = g / (2.0 * m1 * l1 * l2)
    return math.sqrt(scale * (M * s - root)), math.sqrt(scale * (M * s + root))


def chain_matrices(
    lengths: np.ndarray,
    masses: np.ndarray,
    com_fractions: np.ndarray,
    inertias: np.ndarray,
    g: float = G,
) -> tuple[np.ndarray, np.ndarray]:
    """Small-oscillation mass and gravity-stiffness matrices ``(M, K)`` of a planar chain.

    See the module docstring for the model and the formulas.

    Parameters
    ----------
    lengths : array_like, shape (n,)
        Link lengths ``l_i`` [m], top link first.
    masses : array_like, shape (n,)
        Link masses ``m_i`` [kg].
    com_fractions : array_like, shape (n,)
        Centre-of-mass position along each link as a fraction of its length from its top [-].
    inertias : array_like, shape (n,)
        Centroidal moments of inertia about the swing axis ``I_i`` [kg·m²].
    g : float
        Gravity [m/s²].

    Returns
    -------
    M : numpy.ndarray, shape (n, n)
        Mass matrix in absolute link angles [kg·m²].
    K : numpy.ndarray, shape (n, n)
        Gravity stiffness matrix [N·m/rad] (diagonal).
    """
    lengths = np.asarray(lengths, dtype=float)
    masses = np.asarray(masses, dtype=float)
    com_fractions = np.asarray(com_fractions, dtype=float)
    n = lengths.size
    M = np.diag(np.asarray(inertias, dtype=float))
    k_diag = np.zeros(n)
    for i in range(n):
        J = np.zeros(n)
        J[:i] = lengths[:i]
        J[i] = com_fractions[i] * lengths[i]
        M += masses[i] * np.outer(J, J)
        # ∂²(m_i g z_i)/∂θ_k² at θ = 0 is m_i g J_ik
        k_diag += masses[i] * g * J
    return M, np.diag(k_diag)


def chain_frequencies(
    lengths: np.ndarray,
    masses: np.ndarray,
    com_fractions: np.ndarray,
    inertias: np.ndarray,
    g: float = G,
) -> np.ndarray:
    """Ascending normal-mode angular frequencies [rad/s] of a planar chain (``K φ = ω² M φ``).

    Arguments as in :func:`chain_matrices`.
    """
    M, K = chain_matrices(lengths, masses, com_fractions, inertias, g)
    return np.sqrt(eigh(K, M, eigvals_only=True))


def lumped_chain_frequencies(
    n: int, length: float = 1.0, mass: float = 1.0, g: float = G
) -> np.ndarray:
    """Modes [rad/s] of ``n`` equal point masses ``mass/n`` on massless links ``length/n``.

    Parameters
    ----------
    n : int
        Number of links (= point masses), >= 1.
    length : float
        Total chain length ``L`` [m].
    mass : float
        Total chain mass [kg] (the frequencies do not depend on it).
    g : float
        Gravity [m/s²].
    """
    ones = np.ones(n)
    return chain_frequencies(ones * length / n, ones * mass / n, ones, np.zeros(n), g)


def rod_chain_frequencies(
    n: int, length: float = 1.0, mass: float = 1.0, g: float = G
) -> np.ndarray:
    """Modes [rad/s] of ``n`` equal uniform rigid rods (length ``length/n``, mass ``mass/n``).

    Each rod has its centre of mass at mid-length and ``I = m l²/12``. Arguments as in
    :func:`lumped_chain_frequencies`; ``n = 1`` gives the compound pendulum ``√(3g/(2L))``.
    """
    ones = np.ones(n)
    link, m = length / n, mass / n
    return chain_frequencies(ones * link, ones * m, 0.5 * ones, ones * m * link**2 / 12.0, g)


def rope_hook_frequencies(
    n: int, rope_mass: float, hook_mass: float, length: float = 1.0, g: float = G
) -> np.ndarray:
    """Modes [rad/s] of a light rope with a heavy hook, rope lumped on ``n`` massless links.

    Every link end (node) carries ``rope_mass/n``; the bottom node also carries the hook.

    Parameters
    ----------
    n : int
        Number of rope links, >= 1.
    rope_mass, hook_mass : float
        Total rope mass and hook mass [kg].
    length : float
        Rope length, pivot to hook [m].
    g : float
        Gravity [m/s²].
    """
    masses = np.full(n, rope_mass / n)
    masses[-1] += hook_mass
    ones = np.ones(n)
    return chain_frequencies(ones * length / n, masses, ones, np.zeros(n), g)


def hanging_chain_frequencies(modes: int, length: float = 1.0, g: float = G) -> np.ndarray:
    r"""First ``modes`` frequencies [rad/s] of the continuous uniform hanging chain.

    .. math:: \omega_n = \frac{j_{0,n}}{2}\sqrt{g/L}

    with ``j_{0,n}`` the zeros of the Bessel function ``J0`` (mode shape ``J0(2ω√(x/g))``, ``x``
    up from the free end).
    """
    return 0.5 * jn_zeros(0, modes) * math.sqrt(g / length)
