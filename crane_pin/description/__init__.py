"""Crane descriptions: parametric specs, their URDF, and the shipped cranes."""

from crane_pin.description.shipped import shipped_crane_names, shipped_spec
from crane_pin.description.spec import AxisSpec, CraneSpec, HoistSpec, HookSpec, RopeSpec
from crane_pin.description.urdf_writer import NAMESPACE, to_urdf

__all__ = ["AxisSpec", "CraneSpec", "HoistSpec", "HookSpec", "RopeSpec", "NAMESPACE", "to_urdf",
           "shipped_crane_names", "shipped_spec"]
