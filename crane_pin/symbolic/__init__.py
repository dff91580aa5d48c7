"""CasADi SX twin of the Pinocchio crane model: ABA, kinematics, the full crane dynamics and the
RK4 step that discretises them."""

from crane_pin.symbolic.aba import aba_sx, kinematics_sx, symbolic_aba, symbolic_kinematics
from crane_pin.symbolic.codegen import compile_function
from crane_pin.symbolic.integrators import rk4_step
from crane_pin.symbolic.twin import casadi_crane_dynamics, crane_acceleration_sx

__all__ = ["aba_sx", "casadi_crane_dynamics", "compile_function", "crane_acceleration_sx",
           "kinematics_sx", "rk4_step", "symbolic_aba", "symbolic_kinematics"]
