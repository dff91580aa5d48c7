"""Transfer functions, poles, zeros and modes of a crane's linear model.

A crane model has pure integrators (a travel axis' position never comes back) and, with
acceleration input, a double integrator per drive that the wind cannot reach. A channel such as
``G(s) = θ(s)/w(s)`` (sway over wind, the reference's eq. 12) is therefore computed on its
*minimal realisation*: the states the input cannot reach or the output cannot see are removed by
an orthogonal (Krylov) staircase, the numerically safe way to cancel pole–zero pairs exactly. Its
poles are the modes the channel shows, its zeros the transmission zeros, its DC gain the static
response ``−C A⁻¹ B`` of what remains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.linalg import null_space, orth
from scipy.optimize import minimize_scalar

from crane_pin.exceptions import AnalysisError


@dataclass(frozen=True)
class Mode:
    """One pole of a linear model.

    Attributes
    ----------
    pole : complex
        Eigenvalue ``p`` [1/s].
    natural_frequency : float
        ``ω_n = |p|`` [rad/s].
    damping_ratio : float
        ``ζ = −Re p / |p|`` (1 for a pole at 0 by convention, python-control's ``damp``).
    period : float
        Damped period ``2π / |Im p|`` [s]; ``inf`` for a real pole.
    """

    pole: complex
    natural_frequency: float
    damping_ratio: float
    period: float

    @property
    def oscillatory(self) -> bool:
        return self.pole.imag > 0


def modes(sys: ct.StateSpace, oscillatory_only: bool = False) -> list[Mode]:
    """Poles of ``sys`` as :class:`Mode` s, by increasing natural frequency.

    A discrete-time pole ``z`` is mapped back to ``s = log(z)/dt`` first, so the two
    descriptions of one plant give the same modes.
    """
    poles = sys.poles()
    if sys.isdtime(strict=True):
        poles = np.log(poles.astype(complex)) / sys.dt
    out = []
    for p in poles:
        s = complex(p)
        wn = abs(s)
        period = 2 * math.pi / abs(s.imag) if abs(s.imag) > 0 else math.inf
        out.append(Mode(pole=s, natural_frequency=wn,
                        damping_ratio=-s.real / wn + 0.0 if wn > 0 else 1.0, period=period))
    out.sort(key=lambda m: (m.natural_frequency, m.pole.imag))
    if not oscillatory_only:
        return out
    # A double rigid-body pole (a free carriage) splits into a ±1e-11 pair in a model from
    # differences (closed-loop cranes): that is no oscillation.
    floor = 1e-8 * max((m.natural_frequency for m in out), default=0.0)
    return [m for m in out if m.oscillatory and m.natural_frequency > floor]


def _krylov_basis(A: np.ndarray, B: np.ndarray, rtol: float) -> np.ndarray:
    """Orthonormal basis of ``span[B, AB, A²B, …]`` (block Arnoldi with re-orthogonalisation)."""
    n = A.shape[0]
    block = orth(B, rcond=rtol) if np.linalg.norm(B) > 0 else np.zeros((n, 0))
    basis = block
    a_norm = max(np.linalg.norm(A), 1e-300)
    while block.shape[1] and basis.shape[1] < n:
        new = A @ block
        for _ in range(2):  # twice is enough (Kahan–Parlett)
            new -= basis @ (basis.T @ new)
        u, s, _ = np.linalg.svd(new, full_matrices=False)
        block = u[:, s > rtol * a_norm]
        basis = np.hstack([basis, block])
    return basis


def minimal(sys: ct.StateSpace, rtol: float = 1e-9) -> ct.StateSpace:
    """Minimal realisation: drop unreachable, then unobservable states (orthogonal staircase)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    T = _krylov_basis(A, B, rtol)
    A, B, C = T.T @ A @ T, T.T @ B, C @ T
    T = _krylov_basis(A.T, C.T, rtol)
    A, B, C = T.T @ A @ T, T.T @ B, C @ T
    return ct.ss(A, B, C, D, sys.dt, inputs=sys.input_labels, outputs=sys.output_labels,
                 name=f"{sys.name}$minimal")


def channel(sys: ct.StateSpace, output: str, input: str) -> ct.StateSpace:
    """The SISO channel ``output/input`` of ``sys``, as a minimal realisation.

    Raises
    ------
    AnalysisError
        If ``output`` or ``input`` is not a signal name of ``sys``.
    """
    if output not in sys.output_labels:
        raise AnalysisError(f"unknown output '{output}' of {sys.name}; outputs: "
                            f"{', '.join(sys.output_labels)}")
    if input not in sys.input_labels:
        raise AnalysisError(f"unknown input '{input}' of {sys.name}; inputs: "
                            f"{', '.join(sys.input_labels)}")
    i, j = sys.output_labels.index(output), sys.input_labels.index(input)
    siso = ct.ss(sys.A, sys.B[:, [j]], sys.C[[i], :], sys.D[[i]][:, [j]], sys.dt,
                 inputs=[input], outputs=[output], name=f"{output}/{input}")
    return minimal(siso)


def transfer_function(sys: ct.StateSpace, output: str, input: str,
                      rtol: float = 1e-9) -> ct.TransferFunction:
    """``G(s) = output(s)/input(s)`` as a python-control TransferFunction (minimal order).

    Coefficients below ``rtol`` times the largest one are round-off of cancelled terms and are
    dropped.
    """
    siso = channel(sys, output, input)
    name = f"{output}/{input}"
    if siso.nstates == 0:
        return ct.tf([float(siso.D[0, 0])], [1.0], sys.dt, inputs=[input], outputs=[output],
                     name=name)
    tf = ct.ss2tf(siso)
    num, den = (np.asarray(c[0][0], dtype=float) for c in (tf.num, tf.den))
    num = np.where(np.abs(num) < rtol * np.abs(num).max(initial=0.0), 0.0, num)
    den = np.where(np.abs(den) < rtol * np.abs(den).max(), 0.0, den)
    num = np.trim_zeros(num, "f") if np.any(num) else np.zeros(1)
    return ct.tf(num, np.trim_zeros(den, "f"), sys.dt, inputs=[input], outputs=[output],
                 name=name)


def zeros(sys: ct.StateSpace, output: str, input: str) -> np.ndarray:
    """Transmission zeros of the channel ``output/input`` [1/s]."""
    siso = channel(sys, output, input)
    return siso.zeros() if siso.nstates else np.array([], dtype=complex)


def dc_gain(sys: ct.StateSpace, output: str, input: str) -> float:
    """Static gain ``−C A⁻¹ B + D`` of the minimal channel; ``inf`` if it keeps an integrator."""
    siso = channel(sys, output, input)
    if siso.nstates == 0:
        return float(siso.D[0, 0])
    A = siso.A - np.eye(siso.nstates) if siso.isdtime(strict=True) else siso.A
    if null_space(A, rcond=1e-12).shape[1]:
        return math.inf
    return float((siso.D - siso.C @ np.linalg.solve(A, siso.B))[0, 0])


@dataclass(frozen=True)
class Resonance:
    """Largest ``|G(jω)|`` of a channel.

    Attributes
    ----------
    frequency : float
        ``ω_r`` [rad/s].
    gain : float
        ``|G(jω_r)|`` [output unit per input unit].
    period : float
        ``2π/ω_r`` [s].
    """

    frequency: float
    gain: float
    period: float


def resonance(sys: ct.StateSpace, output: str, input: str,
              omega_range: tuple[float, float] | None = None) -> Resonance | None:
    """Peak of the magnitude response of ``output/input`` (``None`` for an identically 0 channel).

    The peak is searched on a log grid spanning the channel's poles, then refined by
    :func:`scipy.optimize.minimize_scalar` in ``log ω``.
    """
    siso = channel(sys, output, input)
    if siso.nstates == 0 or not np.any(siso.B) or not np.any(siso.C):
        return None
    if omega_range is None:
        radii = np.abs(siso.poles())
        radii = radii[radii > 1e-6 * radii.max()] if radii.max() > 0 else np.array([1.0])
        omega_range = (radii.min() / 30, radii.max() * 30)
    lo, hi = np.log10(omega_range[0]), np.log10(omega_range[1])

    def magnitude(logw: float | np.ndarray) -> np.ndarray:
        w = 10.0 ** np.asarray(logw, dtype=float)
        points = np.exp(1j * w * siso.dt) if siso.isdtime(strict=True) else 1j * w
        return np.abs(np.reshape(siso(points), np.shape(w)))

    grid = np.linspace(lo, hi, 2000)
    mags = magnitude(grid)
    k = int(np.argmax(mags))
    step = grid[1] - grid[0]
    best = minimize_scalar(lambda x: -float(magnitude(x)),
                           bounds=(grid[k] - step, grid[k] + step), method="bounded",
                           options={"xatol": 1e-10})
    logw = float(best.x) if -best.fun >= mags[k] else float(grid[k])
    w = 10 ** logw
    return Resonance(frequency=w, gain=float(magnitude(logw)), period=2 * math.pi / w)
