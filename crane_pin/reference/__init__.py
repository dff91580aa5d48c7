"""Analytic reference models (plain numpy/scipy, independent of Pinocchio).

Used by the test suite to validate the Pinocchio crane dynamics:

- :mod:`crane_pin.reference.pendulum`: planar pendulum ODEs, exact periods, wind-loaded hook.
- :mod:`crane_pin.reference.inteco`: INTECO 3D crane 8-state and 10-state models.
- :mod:`crane_pin.reference.modes`: normal modes of double pendulums and hanging chains.
"""

from crane_pin.reference.inteco import (
    IntecoParams,
    hold_length_input,
    hook_offset_from_joint,
    inteco_from_joint,
    joint_from_inteco,
    payload_offset,
    rhs8,
    rhs10,
)
from crane_pin.reference.modes import (
    chain_frequencies,
    chain_matrices,
    double_pendulum_frequencies,
    hanging_chain_frequencies,
    lumped_chain_frequencies,
    rod_chain_frequencies,
    rope_hook_frequencies,
)
from crane_pin.reference.pendulum import (
    RHO_AIR,
    G,
    WindLoadedHook,
    drag_force,
    exact_period,
    linear_pendulum_rhs,
    pendulum_energy,
    pendulum_rhs,
    small_angle_period,
    static_drag_angle,
)

__all__ = [
    "G",
    "RHO_AIR",
    "IntecoParams",
    "WindLoadedHook",
    "chain_frequencies",
    "chain_matrices",
    "double_pendulum_frequencies",
    "drag_force",
    "exact_period",
    "hanging_chain_frequencies",
    "hold_length_input",
    "hook_offset_from_joint",
    "inteco_from_joint",
    "joint_from_inteco",
    "linear_pendulum_rhs",
    "lumped_chain_frequencies",
    "payload_offset",
    "pendulum_energy",
    "pendulum_rhs",
    "rhs10",
    "rhs8",
    "rod_chain_frequencies",
    "rope_hook_frequencies",
    "small_angle_period",
    "static_drag_angle",
]
