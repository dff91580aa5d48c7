"""Per-solve records, their run summary, the console line that reports them, and progress."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass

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


class RunStats:
    """All solves of a run; the first solve after a reset is reported apart as the cold solve.

    A control step records its solve with :meth:`add`, as a plain tuple: the
    :class:`SolveStats` of :attr:`records` are made when they are read (a frozen dataclass
    costs several microseconds to build inside the step, right after the solver's C code).

    Parameters
    ----------
    records
        Solves to start with.
    """

    def __init__(self, records: Iterable[SolveStats] = ()) -> None:
        self._records: list[SolveStats] = list(records)
        self._new: list[tuple] = []  # added, not yet made SolveStats

    def add(self, status: str, success: bool, iterations: int, wall_ms: float,
            fallback: bool) -> None:
        """Add one solve, given the fields of its :class:`SolveStats`."""
        self._new.append((status, success, iterations, wall_ms, fallback))

    def append(self, rec: SolveStats) -> None:
        """Add one solve."""
        self.records.append(rec)

    @property
    def records(self) -> list[SolveStats]:
        """The solves in order (add to them with :meth:`add` or :meth:`append`)."""
        if self._new:
            self._records.extend([SolveStats(*row) for row in self._new])
            self._new.clear()
        return self._records

    @property
    def last(self) -> SolveStats | None:
        """The latest solve (``None`` before the first)."""
        return self.records[-1] if self._records or self._new else None

    def __eq__(self, other: object) -> bool:
        return isinstance(other, RunStats) and self.records == other.records

    __hash__ = None  # mutable: compared by its records

    @property
    def solves(self) -> int:
        """Number of solves."""
        return len(self._records) + len(self._new)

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


def solve_line(summary: dict) -> str:
    """One console line of a controller's ``summary()``: solve-time median / p99 / max [ms] of
    the warm solves and the fallback count (late solves among them), e.g.
    ``mpc[perfect]: 200 solves, solve time median 1.83 / p99 2.61 / max 3.30 ms, 0 fallbacks``.
    """
    ms = summary.get("solve_time_ms", {})
    line = (f"{summary.get('controller', 'controller')}: {summary.get('solves', 0)} solves, "
            f"solve time median {ms.get('median', float('nan')):.2f} / p99 "
            f"{ms.get('p99', float('nan')):.2f} / max {ms.get('max', float('nan')):.2f} ms, "
            f"{summary.get('fallbacks', 0)} fallbacks")
    if "solve_cpu_ms" in summary:
        line = line.replace(" ms, ", f" ms (CPU median {summary['solve_cpu_ms']['median']:.2f} "
                                     "ms), ", 1)
    if "late" in summary:
        line += f" ({summary['late']} late"
        if "max_wall_ms" in summary:
            line += f" past the {summary['max_wall_ms']:.0f} ms deadline"
        line += ")"
    return line


class Progress:
    """A progress line every ``every_s`` of wall time once a run has taken ``after_s``.

    Called by the controller after each step with the simulated time and its
    :class:`RunStats`; the wall clock restarts when the simulated time goes back (a new run).

    Parameters
    ----------
    emit : callable
        Where the line goes, e.g. ``print`` or the CLI's ``echo``.
    duration : float, optional
        Simulated time of the run [s], for the percentage and the time left.
    after_s, every_s : float
        Wall time [s] before the first line and between lines.
    """

    def __init__(self, emit: Callable[[str], None], duration: float | None = None,
                 after_s: float = 3.0, every_s: float = 5.0) -> None:
        self.emit, self.duration = emit, duration
        self.after_s, self.every_s = float(after_s), float(every_s)
        self._start: float | None = None
        self._last_t = np.inf
        self._next = 0.0

    def __call__(self, t: float, stats: RunStats) -> None:
        now = time.perf_counter()
        if self._start is None or t < self._last_t:
            self._start, self._next = now, now + self.after_s
        self._last_t = t
        if now < self._next:
            return
        self._next = now + self.every_s
        s = stats.summary()
        elapsed = now - self._start
        where = f"t = {t:.1f} s"
        if self.duration:
            frac = min(1.0, t / self.duration)
            left = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
            where = f"t = {t:.1f} / {self.duration:g} s ({100 * frac:.0f} %), ~{left:.0f} s left"
        self.emit(f"  ... {where}, {s.get('solves', 0)} solves, median "
                  f"{s.get('median_ms', float('nan')):.1f} ms, {s.get('fallbacks', 0)} "
                  f"fallbacks, {elapsed:.0f} s elapsed")
