"""crane-pin model predictive control, in two sub-packages that show the split.

:mod:`mpc.nmpc` -- the generic multiple-shooting NMPC over CasADi dynamics (problem description,
transcription, SQP/RTI and IPOPT solvers, statistics); it knows nothing of cranes.
:mod:`mpc.crane` -- that NMPC on a :class:`crane_pin.Crane` (prediction models derived from the
``pin.Model``, the move task, wind forecasters, the baselines, the state estimator, scenarios).

Public API::

    OCP, SoftConstraint, PathConstraint   problem description (mpc.nmpc.problem)
    NMPC                                  the controller (mpc.nmpc.controller)
    SolveStats, RunStats                  per-solve records and run summary (mpc.nmpc.stats)
    StateFeedback                         protocol u = κ(t, x, forecast) of the generic NMPC
                                          (mpc.nmpc.protocol)
    rk4                                   RK4 discretisation of f(x, u, p) (mpc.nmpc.integrators)
    CraneMPC                              the NMPC on a crane, with a wind forecaster
    make_controller                       none|trapezoid|shaper|lqr|mpc|mpc-nopreview by name
"""

from mpc.crane.baselines import make_controller
from mpc.crane.controller import CraneMPC
from mpc.nmpc.controller import NMPC
from mpc.nmpc.integrators import rk4
from mpc.nmpc.problem import OCP, PathConstraint, SoftConstraint
from mpc.nmpc.protocol import StateFeedback
from mpc.nmpc.stats import RunStats, SolveStats

__all__ = ["NMPC", "OCP", "CraneMPC", "PathConstraint", "RunStats", "SoftConstraint",
           "SolveStats", "StateFeedback", "make_controller", "rk4"]
