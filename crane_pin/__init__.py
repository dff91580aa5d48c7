"""crane-pin: dynamics, wind and anti-sway control of gantry and shipyard cranes.

The data flows one way: description (specs → URDF) → model (``pin.Model`` with roles) →
dynamics (``pin.aba`` with friction and wind drag) → simulation → analysis / control → view.
"""

from importlib import import_module

__version__ = "0.1.0"

#: Public name → the module that defines it. Loaded on first use (PEP 562), so that
#: ``crane-pin --help`` and commands that need one part start without Pinocchio, CasADi or
#: python-control (~1.5 s of imports); ``import crane_pin; crane_pin.load(...)`` is unchanged.
_LAZY = {
    "CraneSpec": "crane_pin.description", "shipped_crane_names": "crane_pin.description",
    "to_urdf": "crane_pin.description", "CraneDynamics": "crane_pin.dynamics",
    "CranePinError": "crane_pin.exceptions", "Crane": "crane_pin.model",
    "load": "crane_pin.model", "load_urdf_string": "crane_pin.model",
    "Trajectory": "crane_pin.simulation", "simulate": "crane_pin.simulation",
    "equilibrium": "crane_pin.analysis", "linearize": "crane_pin.analysis",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'crane_pin' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = ["Crane", "CraneDynamics", "CranePinError", "CraneSpec", "Trajectory", "__version__",
           "equilibrium", "linearize", "load", "load_urdf_string", "shipped_crane_names",
           "simulate", "to_urdf"]
