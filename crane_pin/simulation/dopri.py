"""Error-controlled integration: the Dormand–Prince 5(4) pair with a PI step controller.

One step of ``ẋ = f(t, x)`` from ``x`` with step ``h`` evaluates the seven stages

    k_i = f(t + c_i h, x + h Σ_j a_ij k_j),   i = 1 … 7,

takes the 5th-order solution ``x⁺ = x + h Σ_j b_j k_j`` (``b`` is the last row of ``a``, so
``k_7 = f(t + h, x⁺)`` is the next step's ``k_1``: "first same as last", six new evaluations per
step) and estimates its local error by the embedded 4th-order solution,
``e = h Σ_j (b_j − b̂_j) k_j``. The step is accepted when the scaled RMS error

    err = sqrt(mean((e_i / (atol + rtol max(|x_i|, |x⁺_i|)))²)) ≤ 1,

and the next step is ``h_new = h / clamp(err^(0.2 − 0.75 β) / err_prev^β / 0.9, 0.1, 5)`` with
``β = 0.04`` (the PI controller of Hairer, Nørsett & Wanner, *Solving Ordinary Differential
Equations I*, §II.4 and the code ``DOPRI5``; coefficients from Dormand & Prince 1980). A rejected
step is retried shorter. Between steps the solution is the 4th-order continuous extension of
Dormand & Prince (Hairer's ``CONTD5``), so output samples cost no extra step and do not shorten
the steps.

The simulator's controller instants and the end of the run are step boundaries: a step that would
cross one is shortened to land on it, and the motor forces (and therefore ``k_1``) change only
there.

Two engines run this loop: :func:`integrate` itself over a :class:`Stepper` (numpy, the
Pinocchio path), and the compiled twin's C driver over whole control intervals
(:class:`IntervalStepper`, :mod:`crane_pin.simulation.compiled`), which is generated from the
constants of this module and does the arithmetic in the same order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from crane_pin.exceptions import SimulationError

#: Nodes ``c_i`` of the stages.
C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
#: Coefficients ``a_ij`` (row ``i`` for stage ``i + 1``; the last row is the 5th-order ``b``).
A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
#: Error coefficients ``b_j − b̂_j``.
E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)
#: Coefficients of the continuous extension (Hairer's ``d``).
D = (-12715105075 / 11282082432, 0.0, 87487479700 / 32700410799, -10690763975 / 1880347072,
     701980252875 / 199316789632, -1453857185 / 822651844, 69997945 / 29380423)

#: PI controller: exponent ``β``, safety factor, and the bounds of one step's change.
BETA, SAFETY, FAC_MIN, FAC_MAX = 0.04, 0.9, 0.2, 10.0
#: Most steps (accepted or rejected) one run may take.
MAX_STEPS = 5_000_000
#: Statuses of an :class:`IntervalStepper`'s ``segment``: landed on ``t_stop``; one step
#: accepted (``one_step``); its row buffer is full (call again); the step underflowed; the
#: trials allowed are used up; the wind callback failed; no memory.
LANDED, ONE_STEP, ROWS_FULL, UNDERFLOW, TOO_MANY_STEPS, CALLBACK_FAILED, NO_MEMORY = range(7)


def dopri_stages(f: Callable[[int, Any], Any], x: Any, k1: Any, h: Any) -> tuple[Any, list[Any]]:
    """``x⁺`` and the stages ``[k_1 … k_7]`` of one step; ``f(i, x_i)`` evaluates stage ``i``.

    ``f`` receives the stage index (1 … 6, for ``k_2 … k_7``) so that the caller can give each
    stage its own time ``t + c_i h`` and wind.
    """
    ks = [k1]
    for i in range(1, 7):
        xi = x
        for a, k in zip(A[i], ks):
            if a != 0.0:
                xi = xi + (h * a) * k
        ks.append(f(i, xi))
        if i == 6:
            x_new = xi  # the argument of stage 7 is the 5th-order solution
    return x_new, ks


def error_and_dense(x: np.ndarray, x_new: np.ndarray, ks: list[np.ndarray], h: float,
                    rtol: float, atol: float) -> tuple[float, list[np.ndarray]]:
    """Scaled RMS error of a step and the coefficients ``r_1 … r_5`` of its continuous extension.

    ``x(t + θh) = r_1 + θ (r_2 + (1 − θ) (r_3 + θ (r_4 + (1 − θ) r_5)))``, ``θ ∈ [0, 1]``.
    """
    e = sum((h * c) * k for c, k in zip(E, ks) if c != 0.0)
    scaled = e / (atol + rtol * np.maximum(np.abs(x), np.abs(x_new)))
    err = (float(np.dot(scaled, scaled)) / len(x)) ** 0.5
    diff = x_new - x
    spline = h * ks[0] - diff
    r5 = h * sum(d * k for d, k in zip(D, ks) if d != 0.0)
    return err, [x, diff, spline, diff - h * ks[6] - spline, r5]


def next_steps(h_try: float, err: float, err_prev: float,
               last_rejected: bool) -> tuple[float, float, float]:
    """The PI controller: the next step after accepting, the retry after rejecting a trial of
    ``h_try`` with scaled error ``err``, and the ``err_prev`` the next step's control uses.

    No growth right after a rejection (Hairer).
    """
    expo = 0.2 - 0.75 * BETA
    # an exact zero error (a step in which nothing moves) would divide by zero in the retry
    grow = max(err, 1e-10) ** expo
    h_accept = h_try / min(1 / FAC_MIN, max(1 / FAC_MAX, grow / err_prev ** BETA / SAFETY))
    if last_rejected:
        h_accept = min(h_accept, h_try)
    h_reject = h_try / min(1 / FAC_MIN, grow / SAFETY)
    return h_accept, h_reject, max(err, 1e-4)


def dense_value(r: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Continuous extension at ``θ``: ``r`` is ``(m, 5, nx)``, ``θ`` is ``(m,)`` → ``(m, nx)``."""
    th = theta[:, None]
    return r[:, 0] + th * (r[:, 1] + (1 - th) * (r[:, 2] + th * (r[:, 3] + (1 - th) * r[:, 4])))


class Stepper(Protocol):
    """One engine's evaluation of the crane's ``ẋ = f(t, x, u)`` for the driver.

    ``derivative`` gives ``k_1`` where the motor forces change; ``attempt`` one trial step
    (``x⁺``, ``k_7``, scaled error, ``(5, nx)`` dense coefficients; the arrays may be the engine's
    buffers, valid until its next call); ``accept`` is told when a trial is kept (an engine may
    cache what it computed at ``x⁺``).
    """

    def derivative(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def attempt(self, t: float, x: np.ndarray, k1: np.ndarray, u: np.ndarray,
                h: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]: ...

    def accept(self) -> None: ...


class IntervalStepper(Protocol):
    """An engine that runs the trial loop itself, up to the next controller instant.

    ``derivative`` as in :class:`Stepper`; ``segment(state, u, t_stop, max_step, max_trials,
    one_step, fresh)`` makes trial steps from ``state = [x; k1; t; h; err_prev; last_rejected]``
    (updated in place; ``k1`` computed first if ``fresh``, at a new controller instant) exactly
    as the loop of :func:`integrate` does and returns the accepted
    steps' rows ``[t, h, r_1 … r_5]`` (kept by the caller, so never overwritten), the number of
    trials and a status (:data:`LANDED` …).
    """

    def derivative(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def segment(self, state: np.ndarray, u: np.ndarray, t_stop: float, max_step: float,
                max_trials: int, one_step: bool,
                fresh: bool = False) -> tuple[np.ndarray, int, int]: ...


class NumpyStepper:
    """Dormand–Prince steps of ``rhs(t, x, u)`` in numpy (the Pinocchio path).

    Parameters
    ----------
    rhs : callable
        ``rhs(t, x, u) -> ẋ``.
    rtol, atol : float
        Relative and absolute tolerance of the error test.
    """

    def __init__(self, rhs: Callable[[float, np.ndarray, np.ndarray], np.ndarray], rtol: float,
                 atol: float) -> None:
        self.rhs, self.rtol, self.atol = rhs, rtol, atol

    def derivative(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.rhs(t, x, u)

    def attempt(self, t: float, x: np.ndarray, k1: np.ndarray, u: np.ndarray,
                h: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        rhs = self.rhs
        x_new, ks = dopri_stages(lambda i, xi: rhs(t + C[i] * h, xi, u), x, k1, h)
        err, r = error_and_dense(x, x_new, ks, h, self.rtol, self.atol)
        return x_new, ks[6], err, np.array(r)

    def accept(self) -> None:
        """Nothing is cached between steps."""


@dataclass
class AdaptiveRun:
    """The accepted steps of one run and what the controller did.

    ``t[k]``, ``h[k]`` and ``dense[k]`` (``(5, nx)``) describe step ``k`` over
    ``[t[k], t[k] + h[k]]``; the controller set ``u_values[j]`` at ``u_times[j]``. ``samples``:
    the states at the ``sample_times`` given to :func:`integrate`; an engine that sampled them
    itself as it went keeps no ``dense`` (``None``).
    """

    t: np.ndarray
    h: np.ndarray
    dense: np.ndarray | None
    x_end: np.ndarray
    u_times: np.ndarray
    u_values: np.ndarray
    rejected: int
    evaluations: int
    samples: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def sample(self, times: np.ndarray) -> np.ndarray:
        """States ``(len(times), nx)`` at ``times`` [s] from the continuous extension."""
        if self.dense is None:
            raise SimulationError("this run was sampled by its engine at the integration's "
                                  "sample_times (AdaptiveRun.samples); it kept no continuous "
                                  "extension to sample elsewhere")
        times = np.asarray(times, dtype=float)
        k = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, len(self.t) - 1)
        theta = np.clip((times - self.t[k]) / self.h[k], 0.0, 1.0)
        return dense_value(self.dense[k], theta)

    def inputs(self, times: np.ndarray) -> np.ndarray:
        """Motor forces ``(len(times), nu)`` in effect at ``times`` [s] (held between instants)."""
        j = np.clip(np.searchsorted(self.u_times, np.asarray(times) + 1e-12, side="right") - 1,
                    0, len(self.u_times) - 1)
        return self.u_values[j]


def initial_step(stepper: Stepper, t: float, x: np.ndarray, k1: np.ndarray, u: np.ndarray,
                 rtol: float, atol: float, h_max: float) -> float:
    """First trial step [s] (Hairer's ``HINIT``): a 5th-order step whose error is about ``tol``,
    estimated from ``|x|``, ``|ẋ|`` and a finite-difference ``|ẍ|``."""
    scale = atol + rtol * np.abs(x)
    d0, d1 = np.sqrt(np.mean((x / scale) ** 2)), np.sqrt(np.mean((k1 / scale) ** 2))
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, h_max)
    k2 = stepper.derivative(t + h0, x + h0 * k1, u)
    d2 = np.sqrt(np.mean(((k2 - k1) / scale) ** 2)) / h0
    big = max(d1, d2)
    h1 = max(1e-6, h0 * 1e-3) if big <= 1e-15 else (0.01 / big) ** 0.2
    return float(min(100 * h0, h1, h_max))


def integrate(stepper: Stepper | IntervalStepper, x0: np.ndarray, duration: float,
              policy: Callable[[float, np.ndarray], np.ndarray],
              control_dt: float | None, every_step: bool, rtol: float, atol: float,
              max_step: float, on_instant: Callable[[float, np.ndarray], None] | None = None,
              sample_times: np.ndarray | None = None) -> AdaptiveRun:
    """Integrate from ``x0`` over ``[0, duration]`` with error control (module docstring).

    Parameters
    ----------
    stepper : Stepper or IntervalStepper
        An engine with ``segment`` runs each control interval's trial loop itself.
    x0 : numpy.ndarray
        Initial state.
    duration : float
        End time [s].
    policy : callable
        ``policy(t, x) -> u`` at each controller instant (``u`` held until the next).
    control_dt : float or None
        Time between controller instants [s] (each a step boundary); ``None``: only ``t = 0``,
        or every accepted step if ``every_step``.
    every_step : bool
        Call ``policy`` after every accepted step (a controller without a sample time).
    rtol, atol : float
        Tolerances of the error test.
    max_step : float
        Longest step [s].
    on_instant : callable, optional
        ``on_instant(t, x)`` before ``policy`` at each instant (e.g. a finiteness check).
    sample_times : numpy.ndarray, optional
        Increasing times [s] in ``[0, duration]`` whose states the run returns in
        ``samples``: written by an engine with ``bind_samples`` as it goes, else sampled from
        the kept steps at the end (:meth:`AdaptiveRun.sample`; the same rule and arithmetic).

    Raises
    ------
    SimulationError
        If the step underflows (a state that became non-finite, or dynamics too stiff for an
        explicit method at this tolerance) or the run takes more than :data:`MAX_STEPS` steps.
    """
    x = np.array(x0, dtype=float)
    nx = len(x)
    n_instants = 1 if control_dt is None else max(1, math.ceil(duration / control_dt - 1e-9))
    instants = ([0.0] if control_dt is None
                else np.minimum(np.arange(n_instants + 1) * control_dt, duration).tolist())
    blocks: list[np.ndarray] = []  # rows [t, h, r_1 … r_5] of the accepted steps
    u_times, u_values = [], []
    t, j, accepted, rejected, evaluations = 0.0, 0, 0, 0, 0
    h = None
    err_prev, last_rejected = 1e-4, False
    segment = getattr(stepper, "segment", None)
    state = None  # the interval engine's [x; k1; t; h; err_prev; last_rejected], kept throughout
    u_last = None  # the forces of the last interval, as a list
    bind = getattr(stepper, "bind_samples", None) if segment is not None else None
    samples = None if sample_times is None or bind is None else bind(sample_times)

    def too_many() -> SimulationError:
        return SimulationError(f"more than {MAX_STEPS} steps by t = {t:.6g} s: loosen rtol/atol "
                               f"(rtol = {rtol}, atol = {atol})")

    def underflow() -> SimulationError:
        return SimulationError(f"the step size underflowed at t = {t:.6g} s (the state became "
                               f"non-finite, or the dynamics are too stiff at rtol = {rtol}, "
                               f"atol = {atol})")

    while True:
        # a controller instant (or the start): new forces, new k1
        if on_instant is not None:
            on_instant(t, x)
        u = np.array(policy(t, x), dtype=float)
        u_times.append(t)
        u_values.append(u)
        # unchanged forces leave ẋ continuous: the last step's k7 is k1 ("first same as last"
        # across the instant, as if there were none); else k1 is evaluated anew, by the interval
        # engine itself after the start
        u_list = u.tolist()
        fresh = u_list != u_last
        u_last = u_list
        if fresh:
            evaluations += 1
            if state is None:  # the numpy loop, or the start of the interval engine's run
                k1 = stepper.derivative(t, x, u)
                fresh = False
        j += 1
        t_stop = duration if control_dt is None or j >= len(instants) else instants[j]
        if h is None:
            h = initial_step(stepper, t, x, k1, u, rtol, atol, min(max_step, t_stop))
            evaluations += 1
        if segment is not None:
            # the engine runs the trial loop of the interval (in C for the compiled twin)
            if state is None:
                state = np.concatenate([x, k1, [t, h, err_prev, float(last_rejected)]])
            while True:
                rows, tried, status = segment(state, u, t_stop, max_step,
                                              MAX_STEPS - accepted - rejected, every_step, fresh)
                fresh = False
                n_rows = len(rows)
                if n_rows:
                    blocks.append(rows)
                accepted += n_rows
                rejected += tried - n_rows
                evaluations += 6 * tried
                t = state[2 * nx].item()
                if status in (LANDED, ONE_STEP):
                    break
                if status == TOO_MANY_STEPS:
                    raise too_many()
                if status == UNDERFLOW:
                    raise underflow()
                if status != ROWS_FULL:
                    raise SimulationError(f"the compiled engine failed at t = {t:.6g} s "
                                          f"(status {status})")
            x = state[:nx].copy()
        else:
            landed = False
            while not landed:
                if accepted + rejected >= MAX_STEPS:
                    raise too_many()
                h_try = h_free = min(h, max_step)
                landed = t + 1.01 * h_try >= t_stop  # land on the boundary, no sliver step after it
                if landed:
                    h_try = t_stop - t
                if not h_try > 1e-12 * max(1.0, abs(t)):
                    raise underflow()
                x_new, k7, err, r = stepper.attempt(t, x, k1, u, h_try)
                evaluations += 6
                if not math.isfinite(err):
                    err = 1e10  # non-finite trial: reject and shrink hard
                h_accept, h_reject, err_accept = next_steps(h_try, err, err_prev, last_rejected)
                if err <= 1.0:
                    # a step cut short to land says nothing against the step it was cut from
                    h = max(h_accept, h_free) if landed else h_accept
                    if not landed or h_try >= h_free:  # nor does its error (PI memory)
                        err_prev = err_accept
                    last_rejected = False
                    stepper.accept()
                    blocks.append(np.concatenate([[t, h_try], np.ravel(r)])[None, :])
                    accepted += 1
                    t = t_stop if landed else t + h_try
                    x, k1 = x_new.copy(), k7.copy()
                    if every_step and not landed:
                        break
                else:
                    rejected += 1
                    h, last_rejected, landed = h_reject, True, False
        if t >= duration:
            break
    rows = blocks[0] if len(blocks) == 1 else np.concatenate(blocks)
    if samples is not None and stepper.sampled != len(samples):
        raise SimulationError(f"the compiled engine wrote {stepper.sampled} of "
                              f"{len(samples)} samples (times beyond the run's {duration} s?)")
    run = AdaptiveRun(t=rows[:, 0], h=rows[:, 1],
                      dense=None if samples is not None else rows[:, 2:].reshape(-1, 5, nx),
                      x_end=x, u_times=np.array(u_times), u_values=np.array(u_values),
                      rejected=rejected, evaluations=evaluations, samples=samples)
    if sample_times is not None and samples is None:
        run.samples = run.sample(sample_times)
    return run
