"""Joint friction from the URDF: viscous plus smoothed Coulomb.

``τ_f = −d·v − c·tanh(v / v_s)`` per joint, with ``d = model.damping`` [N·s/m or N·m·s/rad] and
``c = model.friction`` [N or N·m] read from the URDF ``<dynamics damping friction>`` tags. The
Coulomb term is smoothed by ``tanh`` over a velocity scale ``v_s`` so the ODE stays Lipschitz (an
exact ``sign`` would need an event-driven stick/slip integrator). On the rope joints ``d`` is the
pivot damping ``k`` of the damped hook model. The law is :func:`crane_pin.laws.friction_torque`
(docs/physics.md §2).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from crane_pin import laws
from crane_pin.laws import COULOMB_VELOCITY

__all__ = ["COULOMB_VELOCITY", "JointFriction"]


class JointFriction:
    """Viscous + smoothed Coulomb friction of every joint of a model.

    Parameters
    ----------
    model : pinocchio.Model
    coulomb_velocity : float
        Smoothing velocity ``v_s`` of the Coulomb term [m/s or rad/s].
    """

    def __init__(self, model: pin.Model, coulomb_velocity: float = COULOMB_VELOCITY) -> None:
        if not coulomb_velocity > 0:
            raise ValueError(f"coulomb_velocity must be > 0, got {coulomb_velocity!r}")
        self.viscous = np.array(model.damping, dtype=float)
        self.coulomb = np.array(model.friction, dtype=float)
        self.coulomb_velocity = float(coulomb_velocity)

    def torque(self, v: np.ndarray) -> np.ndarray:
        """Friction generalised force ``τ_f(v)`` [N or N·m]."""
        return laws.friction_torque(v, self.viscous, self.coulomb, self.coulomb_velocity,
                                    laws.NUMPY)

    def slope(self, v: np.ndarray, coulomb: bool = True) -> np.ndarray:
        """``∂τ_f/∂v`` (nv,) [N·s/m or N·m·s/rad], diagonal; without the smoothed Coulomb part
        (the viscous friction alone) if ``coulomb`` is false."""
        return laws.friction_slope(v, self.viscous, self.coulomb if coulomb else 0.0,
                                   self.coulomb_velocity)

    def __repr__(self) -> str:
        return (f"JointFriction(viscous={self.viscous.tolist()}, coulomb={self.coulomb.tolist()},"
                f" v_s={self.coulomb_velocity})")
