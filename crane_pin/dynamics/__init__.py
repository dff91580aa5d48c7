"""Forward dynamics of a crane: ``pin.aba`` with motors, friction and wind drag."""

from crane_pin.dynamics.drag import AIR_DENSITY, WindDrag, drag_force
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.dynamics.friction import COULOMB_VELOCITY, JointFriction

__all__ = ["AIR_DENSITY", "COULOMB_VELOCITY", "CraneDynamics", "JointFriction", "WindDrag",
           "drag_force"]
