"""Loading a crane URDF into Pinocchio, with its roles and wind-drag bodies."""

from crane_pin.model.crane import Crane, DragBody, PendulumMoments
from crane_pin.model.load import load, load_urdf_string
from crane_pin.model.roles import ACTUATOR_ROLES, DEFAULT_ROLES, Roles, resolve_roles

__all__ = ["ACTUATOR_ROLES", "DEFAULT_ROLES", "Crane", "DragBody", "PendulumMoments", "Roles",
           "load", "load_urdf_string", "resolve_roles"]
