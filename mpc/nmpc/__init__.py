"""Generic NMPC: an :class:`OCP` over CasADi dynamics, its multiple-shooting transcription, the
SQP-RTI / converged SQP / IPOPT solvers, the bounded-time structured QP path and the statistics.

Nothing here knows about cranes; :mod:`mpc.crane` builds on it.
"""

from mpc.nmpc.controller import NMPC, SOLVERS
from mpc.nmpc.problem import OCP, PathConstraint, SoftConstraint
from mpc.nmpc.protocol import StateFeedback
from mpc.nmpc.stats import RunStats, SolveStats

__all__ = ["NMPC", "OCP", "SOLVERS", "PathConstraint", "RunStats", "SoftConstraint", "SolveStats",
           "StateFeedback"]
