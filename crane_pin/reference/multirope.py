r"""Closed-form small-oscillation frequencies of a block on n inextensible ropes.

Written from the geometry only (nothing here uses Pinocchio); derivation in the README section
"Multi-rope hook blocks".

Geometry: ``n`` = 2 or 4 ropes, sheave points at ``(±A_x, ±A_y, 0)``, block attachment points
at ``(±B_x, ±B_y, −h)`` on the block's top face, whose centre of mass lies ``c`` below that face.
The top spread is the block spread scaled by ``k = A/B`` (similar rectangles; ``k = 1`` parallel
ropes, ``k > 1`` inclined/trapezoidal). The block has mass ``m`` and inertias ``I_y`` (pitch),
``I_z`` (yaw) about its centre of mass. At rest each rope pulls with ``λ_i ℓ_i``, ``Σ λ_i = mg/h``.

The stiffness is the Hessian of ``V + Σ λ_i ½(|p_i − s_i|² − ℓ_i²)`` on the tangent space of the
constraints (block pose: translation ``δX``, small rotation ``δθ``, ``δp_i = δX + δθ × r_i``):

    K = Σ λ_i (|δp_i|² + d_i · (δθ × (δθ × r_i))) + m g e_z · (δθ × (δθ × r_G)),

``d_i = p_i − s_i``, ``r_G = (0, 0, −c)``. Evaluated for the two modes:

**Sway along x** (x–pitch plane; tangent space ``δz = 0``, ``θ_y = (k − 1) δx / h``)::

    ω² = [ (m g / h)(1 + k B_x² (k − 1)² / h²) + m g c (k − 1)² / h² ]
         / [ m (1 − c (k − 1) / h)² + I_y (k − 1)² / h² ]

``k = 1`` gives ``ω² = g/h``, the pendulum of the rope length, for any number of ropes; ``k > 1``
raises it (the block's instantaneous centre, where the rope lines meet, lies ``h/(k−1)`` below
the attachment face). Point-mass check against docs/physics.md §5 (``ℓ = 20`` m, ``B = 1`` m,
``A = 5`` m): ``ω/√(g/ℓ) = 1.111``.

**Yaw** (tangent space ``δz = 0`` because ``A_x B_y − A_y B_x = 0`` for similar rectangles)::

    ω_ψ² = k m g r_B² / (h I_z),   r_B² = B_x² + B_y²

``k = 1`` is the multifilar pendulum ``m g Σr_i² / (n I_z L)``; a uniform box hung at its top
corners has ``ω_ψ = √(3 k g / h)``. Inclined reeving multiplies the twist stiffness
``K_ψ = k m g r_B² / h`` [N·m/rad] by ``k``.
"""

from __future__ import annotations

import math

from crane_pin.reference.pendulum import G


def sway_frequency(h: float, k: float, bx: float, c: float, m: float, iy: float,
                   g: float = G) -> float:
    """Angular frequency of sway along the spread direction [rad/s] (see module doc).

    Parameters
    ----------
    h : float
        Vertical drop from the sheaves to the attachment face [m].
    k : float
        Spread ratio ``A_x / B_x`` (1 = parallel ropes).
    bx : float
        Half-spacing of the attachment points along the sway direction [m].
    c : float
        Depth of the centre of mass below the attachment face [m].
    m, iy : float
        Block mass [kg] and inertia about the horizontal axis normal to the sway [kg·m²].
    """
    e = k - 1.0
    stiffness = m * g / h * (1.0 + k * bx * bx * e * e / (h * h)) + m * g * c * e * e / (h * h)
    inertia = m * (1.0 - c * e / h) ** 2 + iy * e * e / (h * h)
    return math.sqrt(stiffness / inertia)


def twist_stiffness(h: float, k: float, rb2: float, m: float, g: float = G) -> float:
    """Yaw stiffness ``K_ψ = k m g r_B² / h`` [N·m/rad]; ``rb2`` = ``B_x² + B_y²`` [m²]."""
    return k * m * g * rb2 / h


def twist_frequency(h: float, k: float, rb2: float, m: float, iz: float,
                    g: float = G) -> float:
    """Yaw angular frequency ``√(k m g r_B² / (h I_z))`` [rad/s]."""
    return math.sqrt(twist_stiffness(h, k, rb2, m, g) / iz)
