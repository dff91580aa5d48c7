"""Simulation: fixed-step integration of a crane under a controller, and its results."""

from crane_pin.simulation.controller import ConstantForce, CraneController
from crane_pin.simulation.integrators import default_step, rk4_step
from crane_pin.simulation.simulate import initial_state, simulate
from crane_pin.simulation.trajectory import Trajectory

__all__ = ["ConstantForce", "CraneController", "Trajectory", "default_step", "initial_state",
           "rk4_step", "simulate"]
