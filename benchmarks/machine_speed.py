"""The machine's compute speed at each control step: a fixed reference workload timed beside it.

Why: the 2-core KVM guest these benchmarks run on executes compute-bound code at one of two
speeds, for stretches of seconds to minutes: the same pure-Python loop, a numpy product or an
MPC step takes 1.0x or ~1.7x the CPU time (memory-bound work hardly changes), whatever this
machine itself is doing. A median over one run is then a draw of that, and a figure compared
with another stack's is only like with like at the same speed. So each controller call is
preceded by :func:`probe_ms`, a fixed workload of both kinds of code the step runs (interpreted
Python and small numpy products), and :func:`speed_split` sorts the steps by the probe beside
them: steps at the machine's normal speed (probe within :data:`NORMAL_BAND` of the fast mode
of every probe the benchmark took, which runs long enough to see both speeds) and the rest,
each with its median, and the ratio of the two beside the probe's own.

The split can only err on the side of the slow figure: probes that never saw the fast speed
have their fast mode at the slow one, and all their steps count as "normal".
"""

from __future__ import annotations

import time

import numpy as np

#: A step counts as at normal speed when the probe beside it took at most this many times the
#: run's fast mode (the 10th percentile of its probes); the two speeds differ by ~1.7x.
NORMAL_BAND = 1.25
#: The percentile of a run's probes that marks its fast mode.
FAST_MODE_PERCENTILE = 10

_A = np.linspace(0.1, 1.0, 100).reshape(10, 10)


def probe_ms() -> float:
    """CPU time [ms] of a fixed reference workload (~0.3 ms at this machine's normal speed):
    an interpreted loop and 10x10 matrix products."""
    c0 = time.process_time_ns()
    s = 0
    for i in range(1500):
        s += i * i
    b = _A
    for _ in range(40):
        b = _A @ b
        b *= 0.1
    return (time.process_time_ns() - c0) / 1e6


class Probed:
    """A controller whose every call is preceded by :func:`probe_ms` (recorded in
    :attr:`probes`, outside the controller's own timing); everything else is the controller's.
    """

    def __init__(self, controller) -> None:
        self.controller = controller
        self.probes: list[float] = []

    def __call__(self, *args, **kwargs):
        self.probes.append(probe_ms())
        return self.controller(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self.controller, name)

    def __repr__(self) -> str:
        return f"Probed({self.controller!r}, probes={len(self.probes)})"


def fast_mode(probes_ms) -> float:
    """The fast mode [ms] of probes: their :data:`FAST_MODE_PERCENTILE` th percentile."""
    return float(np.percentile(np.asarray(probes_ms, float), FAST_MODE_PERCENTILE))


def speed_split(step_ms, probes_ms, skip_first: bool = True, fast_ms: float | None = None
                ) -> dict:
    """The steps' median [ms] at the run's normal speed and in the rest.

    Parameters
    ----------
    step_ms, probes_ms
        Each step's time [ms] and the probe's [ms] before it, pooled over a run's passes or
        processes.
    skip_first
        Leave out the first step (a cold solve) of the pooled list.
    fast_ms
        The fast mode [ms] to compare with: a whole benchmark's (:func:`fast_mode` of every
        probe it took, which has seen both speeds), or ``None`` for these probes' own.

    Returns
    -------
    dict
        ``normal_median``, ``slow_median`` (``None`` without such steps), ``normal_steps``,
        ``slow_steps``, ``probe_fast_ms`` (the fast mode), ``probe_ratio`` and ``step_ratio``
        (slow over normal medians of the probe and of the steps; ``None`` unless both kinds).
    """
    steps = np.asarray(step_ms, float)
    probes = np.asarray(probes_ms, float)
    if steps.shape != probes.shape:
        raise ValueError(f"{steps.size} steps but {probes.size} probes")
    if skip_first:
        steps, probes = steps[1:], probes[1:]
    fast = fast_mode(probes) if fast_ms is None else float(fast_ms)
    normal = probes <= NORMAL_BAND * fast
    out = {"normal_median": None, "slow_median": None, "normal_steps": int(normal.sum()),
           "slow_steps": int((~normal).sum()), "probe_fast_ms": fast, "probe_ratio": None,
           "step_ratio": None}
    if normal.any():
        out["normal_median"] = float(np.median(steps[normal]))
    if (~normal).any():
        out["slow_median"] = float(np.median(steps[~normal]))
    if normal.any() and (~normal).any():
        out["probe_ratio"] = float(np.median(probes[~normal]) / np.median(probes[normal]))
        out["step_ratio"] = out["slow_median"] / out["normal_median"]
    return out


def format_speed_split(split: dict) -> str:
    """A :func:`speed_split` as a phrase."""
    normal = ("none" if split["normal_median"] is None else
              f"CPU median {split['normal_median']:.3f} ms")
    slow = ("none" if split["slow_median"] is None else f"{split['slow_median']:.3f} ms")
    ratio = ("" if split["step_ratio"] is None else
             f" ({split['step_ratio']:.2f}x; the probe {split['probe_ratio']:.2f}x)")
    return (f"{split['normal_steps']} steps at the machine's normal speed: {normal}; "
            f"{split['slow_steps']} in the slow phase: {slow}{ratio}")
