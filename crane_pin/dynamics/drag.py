"""Aerodynamic drag of the wind on the crane's drag bodies.

For each :class:`~crane_pin.model.crane.DragBody` at point ``p`` with velocity ``v_p`` and the
horizontal wind ``w = (w_x, w_y, 0)`` at the point's world position (the wind field's
:meth:`~crane_pin.wind.base.WindField.velocity_at`):

    F = ½ ρ C_D A |w − v_p| (w − v_p)        [N]

(:func:`crane_pin.laws.drag_force`, docs/physics.md §2).

The force is handed to Pinocchio as an external spatial force on the body's joint, *expressed in
that joint's local frame* (``f_local = Rᵀ F``, moment ``p × f_local`` about the joint origin), as
``pin.aba`` expects.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from crane_pin import laws
from crane_pin.laws import AIR_DENSITY, drag_force
from crane_pin.model.crane import Crane

__all__ = ["AIR_DENSITY", "WindDrag", "drag_force"]


def _skew(points: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[p]ₓ`` of ``(n, 3)`` points, so ``p × f = [p]ₓ f``."""
    out = np.zeros((len(points), 3, 3))
    x, y, z = points.T
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -z, y, -x
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = z, -y, x
    return out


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
        #: ``C_D·A`` of each body [m²]
        self.cda = np.array([b.cda for b in self.bodies], dtype=float)
        self.frames = [b.frame for b in self.bodies]
        self.model = crane.model
        self._skew = _skew(self.points)
        # Bodies sharing a joint (a rope link and the hook below it) have their wrenches summed
        # into one Force per joint by a 0/1 matrix, so each ABA call sets each joint once.
        self._unique_joints = sorted(set(self.joints))
        self._sum = (None if self.joints == self._unique_joints else
                     np.array([[float(j == u) for j in self.joints] for u in self._unique_joints]))
        self._fext = pin.StdVec_Force()
        for _ in range(crane.model.njoints):
            self._fext.append(pin.Force.Zero())

    def __len__(self) -> int:
        return len(self.bodies)

    def kinematics(self, data: pin.Data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint rotations ``(n, 3, 3)``, world positions ``(n, 3)`` [m] of the drag points (where
        the wind field is evaluated) and their velocities in the joint axes ``(n, 3)`` [m/s].

        ``data`` must hold ``forwardKinematics(model, data, q, v)``.
        """
        model, local, placements = self.model, pin.ReferenceFrame.LOCAL, data.oMi
        # one pybind call per body: the 4x4 placement holds rotation and translation
        homogeneous = np.array([placements[j].homogeneous for j in self.joints]).reshape(-1, 4, 4)
        rotations = homogeneous[:, :3, :3]
        positions = homogeneous[:, :3, 3] + (rotations @ self.points[:, :, None])[:, :, 0]
        velocities = np.array([pin.getFrameVelocity(model, data, f, local).linear
                               for f in self.frames]).reshape(-1, 3)
        return rotations, positions, velocities

    def external_forces(self, data: pin.Data, wind_xy: np.ndarray,
                        kinematics: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                        world: bool = True) -> tuple[pin.StdVec_Force, np.ndarray | None]:
        """Local-frame external forces for ``pin.aba`` and the world drag forces ``(n, 3)``.

        Parameters
        ----------
        data : pinocchio.Data
            After ``forwardKinematics(model, data, q, v)``.
        wind_xy : numpy.ndarray
            Horizontal wind at each drag point, shape ``(n, 2)`` [m/s].
        kinematics : tuple, optional
            :meth:`kinematics` of the same ``data``, if already computed.
        world : bool
            Also return the world-frame forces (``None`` otherwise, which saves the rotation).
        """
        rotations, _, velocities = kinematics or self.kinematics(data)
        # Work in the joint axes: |w − v| is frame-invariant, so only the wind is rotated.
        # matmul, not einsum: einsum's Python dispatch costs more than the arithmetic here
        wind_local = (wind_xy[:, None, :] @ rotations[:, :2, :])[:, 0, :]
        f_local = laws.drag_force(self.cda, wind_local - velocities, self.rho, laws.NUMPY)
        wrench = np.empty((len(f_local), 6))
        wrench[:, :3] = f_local
        wrench[:, 3:] = (self._skew @ f_local[:, :, None])[:, :, 0]
        if self._sum is not None:
            wrench = self._sum @ wrench
        fext = self._fext
        for j, w in zip(self._unique_joints, wrench):
            fext[j] = pin.Force(w)
        if not world:
            return fext, None
        return fext, np.einsum("nij,nj->ni", rotations, f_local)

    def __repr__(self) -> str:
        names = [b.name for b in self.bodies]
        return f"WindDrag(rho={self.rho}, bodies={names})"
