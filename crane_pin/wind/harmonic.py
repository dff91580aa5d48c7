"""Sinusoidal wind, a single tone or a band of tones, to excite a sway resonance on purpose.

``u(t) = V + Σ_k a_k sin(2π f_k t + φ_k)``. A single tone has ``a_1 = A`` and phase ``φ``; a band
spreads ``n`` tones evenly over ``[f_lo, f_hi]`` with random phases (seeded) and ``a_k = A/√n``,
so the band has the same RMS fluctuation ``A/√2`` as the single tone. (A pendulum of length ``ℓ``
resonates at ``f = √(g/ℓ) / 2π``.)
"""

from __future__ import annotations

import math

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind.base import DirectionalWind, check_number


class HarmonicWind(DirectionalWind):
    """Mean wind plus one sinusoid or a band of sinusoids along the mean direction.

    Parameters
    ----------
    mean_speed : float
        Mean speed ``V`` [m/s].
    amplitude : float
        Amplitude ``A`` of the single tone [m/s] (band: RMS ``A/√2``).
    frequency : float
        Tone frequency, or the low edge of the band [Hz].
    frequency_hi : float, optional
        High edge of the band [Hz]; None for a single tone.
    n_components : int
        Number of tones in the band.
    seed : int
        Seed of the band's random phases.
    phase_deg : float
        Phase of the single tone [deg].
    direction_deg : float
        Direction the wind blows towards [deg from +x towards +y].
    """

    def __init__(
        self,
        mean_speed: float,
        amplitude: float,
        frequency: float,
        *,
        frequency_hi: float | None = None,
        n_components: int = 8,
        seed: int = 0,
        phase_deg: float = 0.0,
        direction_deg: float = 0.0,
    ) -> None:
        super().__init__(direction_deg)
        self.mean_speed = check_number("sine mean speed [m/s]", mean_speed)
        self.amplitude = check_number("sine amplitude [m/s]", amplitude)
        f_lo = check_number("sine frequency [Hz]", frequency, positive=True)
        if frequency_hi is None:
            self.frequencies = np.array([f_lo])
            self.amplitudes = np.array([self.amplitude])
            self.phases = np.array([math.radians(check_number("sine phase [deg]", phase_deg))])
        else:
            f_hi = check_number("sine band upper frequency f2 [Hz]", frequency_hi, positive=True)
            if f_hi <= f_lo or n_components < 2:
                raise WindSpecError(
                    f"sine band needs f2 > f (got f={f_lo}, f2={f_hi}) and n >= 2 "
                    f"(got n={n_components})"
                )
            self.frequencies = np.linspace(f_lo, f_hi, int(n_components))
            self.amplitudes = np.full(int(n_components), self.amplitude / math.sqrt(n_components))
            self.phases = np.random.default_rng(seed).uniform(0.0, 2 * np.pi, int(n_components))

    def components(self, t: np.ndarray) -> tuple[np.ndarray, None]:
        arg = 2 * np.pi * np.outer(np.asarray(t, dtype=float), self.frequencies) + self.phases
        return self.mean_speed + np.sin(arg) @ self.amplitudes, None

    def __repr__(self) -> str:
        if self.frequencies.size == 1:
            band = f"f={self.frequencies[0]:g} Hz"
        else:
            band = (
                f"f={self.frequencies[0]:g}..{self.frequencies[-1]:g} Hz x{self.frequencies.size}"
            )
        return (
            f"HarmonicWind(mean={self.mean_speed:g} m/s, amplitude={self.amplitude:g} m/s, {band}, "
            f"direction={self.direction_deg:g} deg)"
        )
