"""crane-pin: dynamics, wind and anti-sway control of gantry and shipyard cranes.

The data flows one way: description (specs → URDF) → model (``pin.Model`` with roles) →
dynamics (``pin.aba`` with friction and wind drag) → simulation → analysis / control → view.
"""

from crane_pin.description import CraneSpec, shipped_crane_names, to_urdf
from crane_pin.dynamics import CraneDynamics
from crane_pin.exceptions import CranePinError
from crane_pin.model import Crane, load, load_urdf_string
from crane_pin.simulation import Trajectory, simulate

__version__ = "0.1.0"


def __getattr__(name: str):
    # python-control (and with it pyplot) takes ~1.5 s to import: only load the analysis
    # package when it is asked for, so commands that do not analyse start fast.
    if name in ("equilibrium", "linearize"):
        from crane_pin import analysis

        return getattr(analysis, name)
    raise AttributeError(f"module 'crane_pin' has no attribute {name!r}")

__all__ = ["Crane", "CraneDynamics", "CranePinError", "CraneSpec", "Trajectory", "__version__",
           "equilibrium", "linearize", "load", "load_urdf_string", "shipped_crane_names",
           "simulate", "to_urdf"]
