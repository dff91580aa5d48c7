"""Spatial (6-D) algebra on CasADi SX, in Pinocchio's conventions.

Motions are 6-vectors ``[v; w]`` (linear [m/s] then angular [rad/s]) and forces are 6-vectors
``[f; n]`` (force [N] then moment [N m]), exactly like ``pin.Motion`` / ``pin.Force``. A placement
``aMb = (R, p)`` maps coordinates of frame b into frame a: ``x_a = R x_b + p``.

Formulas (Featherstone, *Rigid Body Dynamics Algorithms*, ch. 2, in [lin; ang] order):

- motion action     ``aMb.act(v, w)    = (R v + p x R w, R w)``
- inverse action    ``aMb.act_inv(v, w) = (R^T (v - p x w), R^T w)``
- force action      ``aMb.act(f, n)    = (R f, p x R f + R n)``
- motion cross      ``(v1, w1) x (v2, w2)  = (w1 x v2 + v1 x w2, w1 x w2)``
- force cross       ``(v, w) x* (f, n)     = (w x f, w x n + v x f)``
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


def skew(a: ca.SX) -> ca.SX:
    """Cross-product matrix ``[a]x`` with ``[a]x b = a x b`` for a 3-vector ``a``."""
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def axis_rotation(axis: np.ndarray, c: ca.SX, s: ca.SX) -> ca.SX:
    """Rotation by angle theta about the unit ``axis``, given ``c = cos theta``, ``s = sin theta``.

    Rodrigues: ``R = c I + s [a]x + (1 - c) a a^T``. Written entry-wise so that the zero entries of
    an aligned axis (e.g. ``a = e_x``) fold away in SX instead of costing instructions.
    """
    x, y, z = (float(a) for a in axis)
    t = 1 - c
    return ca.vertcat(
        ca.horzcat(c + t * x * x, t * x * y - s * z, t * x * z + s * y),
        ca.horzcat(t * x * y + s * z, c + t * y * y, t * y * z - s * x),
        ca.horzcat(t * x * z - s * y, t * y * z + s * x, c + t * z * z),
    )


@dataclass(frozen=True)
class Placement:
    """Rigid placement ``aMb`` = (rotation ``R`` (3x3), translation ``p`` [m] (3,)) as SX."""

    rotation: ca.SX
    translation: ca.SX

    @classmethod
    def from_se3(cls, M) -> Placement:
        """Constant placement from a ``pin.SE3``."""
        return cls(ca.SX(ca.DM(M.rotation)), ca.SX(ca.DM(M.translation)))

    @classmethod
    def identity(cls) -> Placement:
        return cls(ca.SX.eye(3), ca.SX.zeros(3, 1))

    def __mul__(self, other: Placement) -> Placement:
        """Composition ``aMc = aMb * bMc``."""
        R, p = self.rotation, self.translation
        return Placement(R @ other.rotation, R @ other.translation + p)

    def act_point(self, x: ca.SX) -> ca.SX:
        """Point coordinates in frame a from coordinates ``x`` in frame b [m]."""
        return self.rotation @ x + self.translation

    def act_inv_motion(self, m: ca.SX) -> ca.SX:
        R, p = self.rotation, self.translation
        return ca.vertcat(R.T @ (m[:3] - ca.cross(p, m[3:])), R.T @ m[3:])

    def act_force(self, f: ca.SX) -> ca.SX:
        R, p = self.rotation, self.translation
        lin = R @ f[:3]
        return ca.vertcat(lin, ca.cross(p, lin) + R @ f[3:])

    def act_inertia(self, inertia: ca.SX) -> ca.SX:
        """Symmetric spatial/articulated inertia of frame b (6x6) expressed in frame a.

        ``I_a = X^T I_b X`` with ``X = act_inv`` as a 6x6 matrix (a force ``I_b X v_a`` maps back
        through the force action, the transpose of ``act_inv``). Done in 3x3 blocks, rotation
        first then translation ``P = [p]x``: with ``I_b = [[A, B], [B^T, D]]`` rotated to
        ``A' = R A R^T`` etc., ``I_a = [[A', B' - A' P], [., D' - P A' P + P B' - B'^T P]]``.
        Only upper triangles are built; the unused lower entries never enter the SX graph.
        """
        R, P = self.rotation, skew(self.translation)
        A = symmetric_from_upper(R @ inertia[:3, :3] @ R.T)
        B = R @ inertia[:3, 3:] @ R.T
        D = symmetric_from_upper(R @ inertia[3:, 3:] @ R.T)
        AP = A @ P
        top_right = B - AP
        PB = P @ B
        bottom_right = symmetric_from_upper(D - P @ AP + PB + PB.T)
        return ca.vertcat(ca.horzcat(A, top_right), ca.horzcat(top_right.T, bottom_right))

    def __repr__(self) -> str:
        return f"Placement(rotation={self.rotation}, translation={self.translation})"


def symmetric_from_upper(M: ca.SX) -> ca.SX:
    """Symmetric matrix from the upper triangle of the square ``M``.

    Used where the result is symmetric in exact arithmetic (inertias): the lower entries of ``M``
    then never enter the SX graph, which saves their instructions.
    """
    n = M.size1()
    return ca.vertcat(*[ca.horzcat(*[M[min(i, j), max(i, j)] for j in range(n)])
                        for i in range(n)])


def motion_cross_motion(v: ca.SX, m: ca.SX) -> ca.SX:
    """Spatial motion cross product ``v x m``."""
    return ca.vertcat(
        ca.cross(v[3:], m[:3]) + ca.cross(v[:3], m[3:]),
        ca.cross(v[3:], m[3:]),
    )


def motion_cross_force(v: ca.SX, f: ca.SX) -> ca.SX:
    """Spatial force cross product ``v x* f``."""
    return ca.vertcat(
        ca.cross(v[3:], f[:3]),
        ca.cross(v[3:], f[3:]) + ca.cross(v[:3], f[:3]),
    )


def spatial_inertia(mass: float, lever: np.ndarray, inertia: np.ndarray) -> ca.SX:
    """6x6 spatial inertia of a body in its joint frame, like ``pin.Inertia.matrix()``.

    ``[[m I, -m [c]x], [m [c]x, I_c - m [c]x [c]x]]`` with mass ``m`` [kg], centre of mass ``c``
    [m] and rotational inertia ``I_c`` about the centre of mass [kg m^2].
    """
    c = np.asarray(lever, dtype=float)
    C = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    top = np.hstack([mass * np.eye(3), -mass * C])
    bottom = np.hstack([mass * C, np.asarray(inertia, dtype=float) - mass * C @ C])
    return ca.SX(ca.DM(np.vstack([top, bottom])))
