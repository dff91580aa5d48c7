"""crane-pin model predictive control: generic multiple-shooting NMPC over CasADi dynamics.

Public API::

    OCP, SoftConstraint, PathConstraint   problem description (mpc.problem)
    NMPC                                  the controller (mpc.nmpc)
    SolveStats, RunStats                  per-solve records and run summary (mpc.stats)
    Controller                            protocol every controller satisfies (mpc.base)
    rk4                                   RK4 discretisation of f(x, u, p) (mpc.integrators)
"""

from mpc.base import Controller
from mpc.integrators import rk4
from mpc.nmpc import NMPC
from mpc.problem import OCP, PathConstraint, SoftConstraint
from mpc.stats import RunStats, SolveStats

__all__ = ["NMPC", "OCP", "Controller", "PathConstraint", "RunStats", "SoftConstraint",
           "SolveStats", "rk4"]
