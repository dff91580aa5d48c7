"""The generic :mod:`mpc.nmpc` on a crane: prediction models derived from the ``pin.Model``
(:mod:`~mpc.crane.model`), the move task, :class:`CraneMPC` with its wind forecaster, the baseline
controllers, the state estimator, the YAML configuration and the benchmark scenarios.

Every controller here follows the simulator's :class:`crane_pin.simulation.CraneController`
protocol ``u = κ(t, q, v, wind)``.
"""

from mpc.crane.baselines import make_controller
from mpc.crane.controller import CraneMPC

__all__ = ["CraneMPC", "make_controller"]
