"""Aerodynamic drag of the wind on the crane's drag bodies.

For each :class:`~crane_pin.model.crane.DragBody` at point ``p`` with velocity ``v_p`` and the
horizontal wind ``w = (w_x, w_y, 0)`` at the point's height:

    F = ½ ρ C_D A |w − v_p| (w − v_p)        [N]

The force is handed to Pinocchio as an external spatial force on the body's joint, *expressed in
that joint's local frame* (``f_local = Rᵀ F``, moment ``p × f_local`` about the joint origin), as
``pin.aba`` expects.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from crane_pin.model.crane import Crane

#: Air density [kg/m³] used by the reference article.
AIR_DENSITY = 1.2


def drag_force(cda: float, relative_velocity: np.ndarray, rho: float = AIR_DENSITY) -> np.ndarray:
    """``½ ρ C_D A |u| u`` for a relative air velocity ``u = w − v`` [m/s] → force [N]."""
    u = np.asarray(relative_velocity, dtype=float)
    return 0.5 * rho * cda * np.linalg.norm(u, axis=-1, keepdims=u.ndim > 1) * u


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(n, 3)`` arrays (``np.cross`` costs ~20 µs a call)."""
    return a[:, [1, 2, 0]] * b[:, [2, 0, 1]] - a[:, [2, 0, 1]] * b[:, [1, 2, 0]]


class WindDrag:
    """Drag forces on every drag body of a crane, as Pinocchio external forces.

    The per-body work is batched in numpy because the simulator calls this at every RK4 stage:
    Python overhead, not arithmetic, is what costs here.

    Parameters
    ----------
    crane : Crane
    rho : float
        Air density [kg/m³].
    """

    def __init__(self, crane: Crane, rho: float = AIR_DENSITY) -> None:
        self.rho = float(rho)
        self.bodies = crane.drag_bodies
        self.joints = [b.joint for b in self.bodies]
        self.points = np.array([b.point for b in self.bodies], dtype=float).reshape(-1, 3)
        self.half_rho_cda = np.array([0.5 * self.rho * b.cda for b in self.bodies])
        self.frames = [b.frame for b in self.bodies]
        self.model = crane.model
        self._unique_joints = sorted(set(self.joints))
        self._fext = pin.StdVec_Force()
        for _ in range(crane.model.njoints):
            self._fext.append(pin.Force.Zero())

    def __len__(self) -> int:
        return len(self.bodies)

    def kinematics(self, data: pin.Data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint rotations ``(n, 3, 3)``, world heights ``(n,)`` of the drag points and their
        velocities in the joint axes ``(n, 3)``.

        ``data`` must hold ``forwardKinematics(model, data, q, v)``.
        """
        model, local = self.model, pin.ReferenceFrame.LOCAL
        placements = [data.oMi[j] for j in self.joints]
        rotations = np.array([m.rotation for m in placements])
        heights = np.array([m.translation[2] for m in placements])
        heights += np.einsum("nj,nj->n", rotations[:, 2, :], self.points)
        velocities = np.array([pin.getFrameVelocity(model, data, f, local).linear
                               for f in self.frames])
        return rotations, heights, velocities

    def external_forces(self, data: pin.Data, wind_xy: np.ndarray,
                        kinematics: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                        ) -> tuple[pin.StdVec_Force, np.ndarray]:
        """Local-frame external forces for ``pin.aba`` and the world drag forces ``(n, 3)``.

        Parameters
        ----------
        data : pinocchio.Data
            After ``forwardKinematics(model, data, q, v)``.
        wind_xy : numpy.ndarray
            Horizontal wind at each drag point, shape ``(n, 2)`` [m/s].
        kinematics : tuple, optional
            :meth:`kinematics` of the same ``data``, if already computed.
        """
        rotations, _, velocities = kinematics or self.kinematics(data)
        # Work in the joint axes: |w − v| is frame-invariant, so only the wind is rotated.
        wind_local = np.einsum("nji,nj->ni", rotations[:, :2, :], wind_xy)
        rel = wind_local - velocities
        f_local = (self.half_rho_cda * np.linalg.norm(rel, axis=1))[:, None] * rel
        wrench = np.hstack([f_local, _cross(self.points, f_local)])
        fext = self._fext
        for j in self._unique_joints:
            fext[j] = pin.Force.Zero()
        for j, w in zip(self.joints, wrench):
            fext[j] = fext[j] + pin.Force(w)
        return fext, np.einsum("nij,nj->ni", rotations, f_local)

    def __repr__(self) -> str:
        names = [b.name for b in self.bodies]
        return f"WindDrag(rho={self.rho}, bodies={names})"
