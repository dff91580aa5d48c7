"""Per-solve records and their run summary."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np


@dataclass(frozen=True)
class SolveStats:
    """What one controller step did.

    Attributes
    ----------
    status
        Solver status (``rti``, ``converged``, ``Solve_Succeeded``, ``qp_failed``, ``timeout`` ...).
    success
        The solver's answer was accepted and applied.
    iterations
        SQP / interior-point iterations of this solve.
    wall_ms
        Wall time of the whole step [ms]: argument packing, solver call(s), unpacking.
    fallback
        The applied input came from the previous plan (shifted) or the braking law instead.
    """

    status: str
    success: bool
    iterations: int
    wall_ms: float
    fallback: bool


@dataclass
class RunStats:
    """All solves of a run; the first solve after a reset is reported apart as the cold solve."""

    records: list[SolveStats] = field(default_factory=list)

    def append(self, rec: SolveStats) -> None:
        """Add one solve."""
        self.records.append(rec)

    @property
    def solves(self) -> int:
        """Number of solves."""
        return len(self.records)

    @property
    def fallbacks(self) -> int:
        """Number of steps that applied a fallback input."""
        return sum(r.fallback for r in self.records)

    @property
    def late(self) -> int:
        """Number of solves rejected for missing the deadline (status ``timeout``)."""
        return sum(r.status == "timeout" for r in self.records)

    def summary(self) -> dict:
        """Counts and wall-time percentiles [ms] of the warm solves (all but the first).

        Keys: ``solves, fallbacks, late, cold_ms, median_ms, p90_ms, p99_ms, max_ms,
        mean_iterations, statuses`` (count per status string).
        """
        if not self.records:
            return {"solves": 0, "fallbacks": 0, "late": 0}
        warm = np.array([r.wall_ms for r in self.records[1:]] or [self.records[0].wall_ms])
        statuses: dict[str, int] = {}
        for r in self.records:
            statuses[r.status] = statuses.get(r.status, 0) + 1
        return {
            "solves": self.solves,
            "fallbacks": self.fallbacks,
            "late": self.late,
            "cold_ms": self.records[0].wall_ms,
            "median_ms": float(np.median(warm)),
            "p90_ms": float(np.percentile(warm, 90)),
            "p99_ms": float(np.percentile(warm, 99)),
            "max_ms": float(warm.max()),
            "mean_iterations": float(np.mean([r.iterations for r in self.records[1:]]
                                             or [self.records[0].iterations])),
            "statuses": statuses,
        }

    def to_list(self) -> list[dict]:
        """Records as plain dicts (for JSON)."""
        return [asdict(r) for r in self.records]

    def __repr__(self) -> str:
        s = self.summary()
        if not self.records:
            return "RunStats(solves=0)"
        return (f"RunStats(solves={s['solves']}, fallbacks={s['fallbacks']}, "
                f"median={s['median_ms']:.3f} ms, p99={s['p99_ms']:.3f} ms, "
                f"max={s['max_ms']:.3f} ms)")
