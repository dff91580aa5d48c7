"""The friction parameters :mod:`crane_pin.identify` can fit, and where they live in the model.

=================  ===========================================  ==============
name               joints (``model.damping`` / ``.friction``)   unit
=================  ===========================================  ==============
gantry_viscous     gantry travel, viscous                       N·s/m
gantry_coulomb     gantry travel, Coulomb                       N
trolley_viscous    trolley travel, viscous                      N·s/m
trolley_coulomb    trolley travel, Coulomb                      N
pivot_damping      rope sway joints at the sheaves, viscous     N·m·s/rad
=================  ===========================================  ==============

``pivot_damping`` is the total over the ropes, as in the spec: each of the ``n`` ropes' two sheave
joints (revolute joints hanging from the trolley, and the gimbal joint below each) gets ``k / n``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crane_pin.dynamics.friction import JointFriction
from crane_pin.exceptions import IdentificationError
from crane_pin.model.crane import Crane

#: Parameter name → (role, kind) for the travel axes.
_AXIS_PARAMETERS = {
    "gantry_viscous": ("gantry", "viscous"),
    "gantry_coulomb": ("gantry", "coulomb"),
    "trolley_viscous": ("trolley", "viscous"),
    "trolley_coulomb": ("trolley", "coulomb"),
}
#: Every parameter name, in the default fitting order.
PARAMETERS = (*_AXIS_PARAMETERS, "pivot_damping")
UNITS = {"gantry_viscous": "N·s/m", "gantry_coulomb": "N", "trolley_viscous": "N·s/m",
         "trolley_coulomb": "N", "pivot_damping": "N·m·s/rad"}
_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}


def pivot_v_indices(crane: Crane) -> np.ndarray:
    """Velocity indices of the sheave sway joints: revolute joints whose parent is the trolley
    joint, and the revolute joint directly below each at the same origin (the gimbal)."""
    model = crane.model
    trolley = crane.roles.joints["trolley"]
    tops = [j for j in range(1, model.njoints)
            if model.parents[j] == trolley and model.joints[j].shortname() in _REVOLUTE]
    below = [j for j in range(1, model.njoints) if model.parents[j] in tops
             and model.joints[j].shortname() in _REVOLUTE
             and np.allclose(model.jointPlacements[j].translation, 0.0)]
    return np.array(sorted(crane.v_index(j) for j in tops + below), dtype=int)


def available_parameters(crane: Crane) -> tuple[str, ...]:
    """The names of :data:`PARAMETERS` ``crane`` has: an axis parameter where its role joint
    exists, ``pivot_damping`` where there are sheave sway joints (:func:`pivot_v_indices`)."""
    return tuple(n for n in PARAMETERS
                 if (n == "pivot_damping" and len(pivot_v_indices(crane)) > 0)
                 or (n in _AXIS_PARAMETERS and _AXIS_PARAMETERS[n][0] in crane.roles.joints))


@dataclass(frozen=True)
class FrictionParameters:
    """Maps a vector of named friction parameters onto a :class:`JointFriction`.

    Attributes
    ----------
    names : tuple of str
        Fitted parameters (a subset of :data:`PARAMETERS`).
    crane : Crane
    """

    names: tuple[str, ...]
    crane: Crane

    def __post_init__(self) -> None:
        unknown = [n for n in self.names if n not in PARAMETERS]
        if unknown or not self.names:
            raise IdentificationError(f"unknown or no parameter(s) {unknown or list(self.names)};"
                                      f" parameters are {', '.join(PARAMETERS)}")
        if "pivot_damping" in self.names and len(self.pivot) == 0:
            raise IdentificationError(f"crane {self.crane.name!r} has no sway joint below the "
                                      "trolley for 'pivot_damping'")

    @property
    def pivot(self) -> np.ndarray:
        return pivot_v_indices(self.crane)

    def slot(self, name: str) -> tuple[str, np.ndarray, float]:
        """(``viscous``/``coulomb``, velocity indices, share per index) of a parameter."""
        if name == "pivot_damping":
            pivot = self.pivot
            return "viscous", pivot, 2.0 / len(pivot)  # two joints per rope, k/n per rope
        role, kind = _AXIS_PARAMETERS[name]
        return kind, np.array([self.crane.v_index(self.crane.roles.joints[role])]), 1.0

    def values(self, friction: JointFriction | None = None) -> np.ndarray:
        """Current values of the parameters in ``friction`` (default: the URDF's)."""
        friction = friction or JointFriction(self.crane.model)
        out = []
        for name in self.names:
            kind, idx, share = self.slot(name)
            out.append(float(getattr(friction, kind)[idx[0]] / share))
        return np.array(out)

    def apply(self, friction: JointFriction, values: np.ndarray) -> None:
        """Write ``values`` (in :attr:`names` order) into ``friction`` in place."""
        for name, value in zip(self.names, values):
            kind, idx, share = self.slot(name)
            getattr(friction, kind)[idx] = value * share
