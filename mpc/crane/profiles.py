"""Reference motions of the crane axes: trapezoidal velocity moves and input-shaped moves.

A trapezoidal move of one axis from ``p0`` to ``p1`` accelerates at ``a_max`` to ``v_max``,
cruises, and brakes at ``a_max`` (a triangle when the move is too short to reach ``v_max``).

Input shaping convolves the reference with impulses ``A_i δ(t − t_i)`` that cancel the residual
oscillation of a mode with damped period ``T_d`` and damping ratio ``ζ`` (Singer & Seering 1990);
with ``K = exp(−ζπ/√(1−ζ²))``:

* ZV:  ``A = [1, K] / (1 + K)``,            ``t = [0, T_d/2]``
* ZVD: ``A = [1, 2K, K²] / (1 + K)²``,      ``t = [0, T_d/2, T_d]``

Since the convolution is linear, the shaped position, velocity and acceleration are
``Σ A_i r(t − t_i)`` of the unshaped ones.
"""

from __future__ import annotations

import math

import numpy as np

from crane_pin.exceptions import ControllerError


class TrapezoidProfile:
    """Independent trapezoidal moves of several axes, all starting at ``t0`` [s].

    Parameters
    ----------
    start, goal : array_like
        Axis positions [m] at the start and the end.
    v_max, a_max : array_like
        Cruise speed [m/s] and acceleration [m/s²] per axis, > 0.
    t0 : float
        Start time [s].
    """

    def __init__(self, start, goal, v_max, a_max, t0: float = 0.0) -> None:
        self.start = np.asarray(start, dtype=float).ravel()
        self.goal = np.asarray(goal, dtype=float).ravel()
        n = self.start.size
        self.v_max = np.broadcast_to(np.asarray(v_max, dtype=float), (n,)).copy()
        self.a_max = np.broadcast_to(np.asarray(a_max, dtype=float), (n,)).copy()
        if self.goal.size != n or np.any(self.v_max <= 0) or np.any(self.a_max <= 0):
            raise ControllerError("trapezoid profile needs start/goal of equal size and "
                                  f"v_max, a_max > 0, got v_max={self.v_max}, a_max={self.a_max}")
        self.t0 = float(t0)
        dist = np.abs(self.goal - self.start)
        # cruise speed: v_max, or the triangle's peak sqrt(a d) when the move is short
        self._v = np.minimum(self.v_max, np.sqrt(self.a_max * dist))
        self._ta = self._v / self.a_max
        self._tc = np.where(self._v > 0, dist / np.where(self._v > 0, self._v, 1.0), 0.0) - self._ta
        self._sign = np.sign(self.goal - self.start)

    @property
    def duration(self) -> float:
        """Time [s] until the last axis stops."""
        return float(np.max(2 * self._ta + self._tc)) if self.start.size else 0.0

    @property
    def end_time(self) -> float:
        return self.t0 + self.duration

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position [m], velocity [m/s], acceleration [m/s²], each ``(len(t), n)`` (or ``(n,)``)."""
        scalar = np.ndim(t) == 0
        tt = np.atleast_1d(np.asarray(t, dtype=float))[:, None] - self.t0
        ta, tc, v, a = self._ta, self._tc, self._v, self.a_max
        t1, t2 = ta, ta + tc
        t3 = t2 + ta
        s = np.clip(tt, 0.0, None)
        acc = np.where(s < t1, a, np.where(s < t2, 0.0, np.where(s < t3, -a, 0.0)))
        vel = np.where(s < t1, a * s, np.where(s < t2, v, np.clip(v - a * (s - t2), 0.0, None)))
        d1 = 0.5 * a * t1 ** 2
        pos = np.where(s < t1, 0.5 * a * s ** 2,
                       np.where(s < t2, d1 + v * (s - t1),
                                d1 + v * tc + v * np.minimum(s - t2, ta)
                                - 0.5 * a * np.minimum(s - t2, ta) ** 2))
        acc = np.where(tt < 0, 0.0, acc)
        pos = self.start + self._sign * pos
        out = (pos, self._sign * vel, self._sign * acc)
        return tuple(o[0] for o in out) if scalar else out

    def __repr__(self) -> str:
        return (f"TrapezoidProfile(start={self.start.tolist()}, goal={self.goal.tolist()}, "
                f"duration={self.duration:.2f} s)")


def shaper(kind: str, period: float, zeta: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Impulse times [s] and amplitudes of a ZV or ZVD shaper for damped period ``period``."""
    if not (math.isfinite(period) and period > 0) or not 0 <= zeta < 1:
        raise ControllerError(f"shaper needs period > 0 s and 0 <= zeta < 1, got {period}, {zeta}")
    K = math.exp(-zeta * math.pi / math.sqrt(1 - zeta * zeta))
    if kind == "zv":
        return np.array([0.0, period / 2]), np.array([1.0, K]) / (1 + K)
    if kind == "zvd":
        return np.array([0.0, period / 2, period]), np.array([1.0, 2 * K, K * K]) / (1 + K) ** 2
    raise ControllerError(f"unknown shaper {kind!r}; expected 'zv' or 'zvd'")


class ShapedProfile:
    """A profile convolved with a shaper's impulses: ``Σ A_i r(t − t_i)``."""

    def __init__(self, base: TrapezoidProfile, times: np.ndarray, amplitudes: np.ndarray) -> None:
        self.base = base
        self.times = np.asarray(times, dtype=float)
        self.amplitudes = np.asarray(amplitudes, dtype=float)

    @property
    def start(self) -> np.ndarray:
        return self.base.start

    @property
    def goal(self) -> np.ndarray:
        return self.base.goal

    @property
    def end_time(self) -> float:
        return self.base.end_time + float(self.times.max())

    def __call__(self, t):
        parts = [self.base(np.asarray(t, dtype=float) - ti) for ti in self.times]
        return tuple(sum(A * p[i] for A, p in zip(self.amplitudes, parts, strict=True))
                     for i in range(3))

    def __repr__(self) -> str:
        return f"ShapedProfile({self.base!r}, impulses at {self.times.round(3).tolist()} s)"
