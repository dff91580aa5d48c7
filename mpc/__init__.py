"""crane-pin model predictive control: generic multiple-shooting NMPC over CasADi dynamics.

Public API::

    OCP, SoftConstraint, PathConstraint   problem description (mpc.problem)
    NMPC                                  the controller (mpc.nmpc)
    SolveStats, RunStats                  per-solve records and run summary (mpc.stats)
    Controller                            protocol every controller satisfies (mpc.base)
    rk4                                   RK4 discretisation of f(x, u, p) (mpc.integrators)
    CraneMPC                              the NMPC on a crane, with a wind forecaster
    make_controller                       none|trapezoid|shaper|lqr|mpc|mpc-nopreview by name
"""

from mpc.base import Controller
from mpc.baselines import make_controller
from mpc.crane_nmpc import CraneMPC
from mpc.integrators import rk4
from mpc.nmpc import NMPC
from mpc.problem import OCP, PathConstraint, SoftConstraint
from mpc.stats import RunStats, SolveStats

__all__ = ["NMPC", "OCP", "Controller", "CraneMPC", "PathConstraint", "RunStats",
           "SoftConstraint", "SolveStats", "make_controller", "rk4"]
