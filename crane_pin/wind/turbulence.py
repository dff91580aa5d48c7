"""Turbulent wind synthesised from a spectrum by the spectral representation method.

physics.md §3.4 (Shinozuka; Branlard 2010): a zero-mean series with one-sided PSD ``S(f)`` is

    u(t) = Σ_{k=1}^{N/2-1} √(2 S(f_k) Δf) cos(2π f_k t + φ_k),   f_k = k Δf,  Δf = 1 / (N Δt),

with independent phases ``φ_k`` uniform on ``[0, 2π)``. It is evaluated with one inverse real FFT
(complex amplitudes ``(N/2) √(2 S Δf) e^{iφ}``), so an hour at 10 Hz takes milliseconds. The series
is periodic with period ``N Δt`` (the ``duration``) and is repeated seamlessly beyond it.

The sample variance is exactly ``Σ S(f_k) Δf``, which misses the spectral content below
``1/duration`` and above the Nyquist frequency (about 1-3 % of σ² for an hour at 10 Hz). By default
the amplitudes are scaled so that the series has exactly the requested σ (``match_std=True``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind.base import DirectionalWind, check_number
from crane_pin.wind.spectra import make_spectrum


def synthesise(
    psd: Callable[[np.ndarray], np.ndarray],
    n: int,
    dt: float,
    rng: np.random.Generator,
    sigma: float | None = None,
) -> np.ndarray:
    """Zero-mean series of ``n`` samples at spacing ``dt`` [s] with one-sided PSD ``psd(f)``.

    Parameters
    ----------
    psd : callable
        ``S(f)`` [unit²/Hz] for an array of frequencies ``f`` [Hz].
    n, dt : int, float
        Number of samples and sample spacing [s]; the series is periodic with period ``n dt``.
    rng : numpy.random.Generator
        Source of the random phases (``n // 2 + 1`` uniform draws).
    sigma : float, optional
        If given, scale the amplitudes so that the sample standard deviation is exactly ``sigma``.
    """
    f = np.fft.rfftfreq(n, dt)
    amp = np.sqrt(2.0 * psd(f) * (1.0 / (n * dt)))
    amp[0] = 0.0  # the mean is added by the caller
    if n % 2 == 0:
        amp[-1] = 0.0  # the Nyquist bin has no phase freedom
    phases = rng.uniform(0.0, 2.0 * np.pi, size=f.size)
    if sigma is not None:
        resolved = np.sqrt(0.5 * np.sum(amp**2))  # the exact sample std of the cosine sum
        if resolved > 0.0:
            amp *= sigma / resolved
    return np.fft.irfft(0.5 * n * amp * np.exp(1j * phases), n)


class TurbulentWind(DirectionalWind):
    """Mean wind plus synthesised along-wind and cross-wind turbulence, reproducible per seed.

    Parameters
    ----------
    mean_speed : float
        Mean speed ``V`` [m/s], > 0.
    turbulence_intensity : float
        ``I = σ_u / V`` [-]; ignored if ``sigma`` is given.
    spectrum : {"kaimal", "davenport", "vonkarman"}
        Target spectrum (see :mod:`crane_pin.wind.spectra`).
    sigma : float, optional
        Along-wind standard deviation ``σ_u`` [m/s].
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same series bit for bit.
    duration, dt : float
        Length [s] and sample spacing [s] of the synthesised series (repeated beyond ``duration``,
        linearly interpolated between samples). Resolved band: ``1/duration`` to ``1/(2 dt)`` [Hz].
    z : float
        Height [m] that sets the IEC length scale ``Λ = 0.7 min(z, 60 m)``.
    length_scale : float, optional
        Longitudinal length scale ``L_u`` [m], overriding the default of the spectrum.
    lateral_ratio : float
        ``σ_v / σ_u`` of the cross-wind component (IEC Kaimal: 0.8); 0 gives along-wind only.
    direction_deg : float
        Mean direction the wind blows towards [deg from +x towards +y].
    match_std : bool
        Scale the resolved band so the series standard deviations are exactly ``σ_u``, ``σ_v``.
    """

    def __init__(
        self,
        mean_speed: float,
        turbulence_intensity: float = 0.15,
        *,
        spectrum: str = "kaimal",
        sigma: float | None = None,
        seed: int = 0,
        duration: float = 3600.0,
        dt: float = 0.1,
        z: float = 10.0,
        length_scale: float | None = None,
        lateral_ratio: float = 0.8,
        direction_deg: float = 0.0,
        match_std: bool = True,
    ) -> None:
        super().__init__(direction_deg)
        self.mean_speed = check_number("mean wind speed [m/s]", mean_speed, positive=True)
        if sigma is None:
            ti = check_number("turbulence intensity", turbulence_intensity, minimum=0.0)
            sigma = ti * self.mean_speed
        self.sigma = check_number("turbulence sigma [m/s]", sigma, minimum=0.0)
        self.dt = check_number("turbulence dt [s]", dt, positive=True)
        self.duration = check_number("turbulence duration [s]", duration, positive=True)
        self.n = int(round(self.duration / self.dt))
        if self.n < 4:
            raise WindSpecError(
                f"turbulence duration {duration} s must span at least 4 samples of dt={dt} s"
            )
        self.period = self.n * self.dt
        self.lateral_ratio = check_number(
            "lateral ratio sigma_v/sigma_u", lateral_ratio, minimum=0.0
        )
        self.seed = int(seed)
        self.spectrum_name = spectrum
        self.spectrum_u = make_spectrum(
            spectrum, self.sigma, self.mean_speed, z=z, length_scale=length_scale
        )
        self.spectrum_v = make_spectrum(
            spectrum,
            self.lateral_ratio * self.sigma,
            self.mean_speed,
            z=z,
            length_scale=length_scale,
            component="v",
        )
        rng = np.random.default_rng(self.seed)
        target_u = self.sigma if match_std else None
        target_v = self.lateral_ratio * self.sigma if match_std else None
        self.u = self.mean_speed + synthesise(self.spectrum_u.psd, self.n, self.dt, rng, target_u)
        self.v = synthesise(self.spectrum_v.psd, self.n, self.dt, rng, target_v)

    @property
    def times(self) -> np.ndarray:
        """Sample times ``k dt`` [s] of one period."""
        return np.arange(self.n) * self.dt

    def components(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # periodic linear interpolation by index arithmetic (no search): O(len(t))
        s = np.asarray(t, dtype=float) / self.dt
        i0 = np.floor(s)
        frac = s - i0
        i0 = i0.astype(np.int64) % self.n
        i1 = (i0 + 1) % self.n
        u = self.u[i0] + frac * (self.u[i1] - self.u[i0])
        v = self.v[i0] + frac * (self.v[i1] - self.v[i0])
        return u, v

    def __repr__(self) -> str:
        return (
            f"TurbulentWind({self.spectrum_name}, V={self.mean_speed:g} m/s, "
            f"sigma={self.sigma:g} m/s, seed={self.seed}, duration={self.period:g} s, "
            f"dt={self.dt:g} s, direction={self.direction_deg:g} deg)"
        )
