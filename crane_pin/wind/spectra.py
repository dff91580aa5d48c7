"""One-sided turbulence power spectral densities ``S(f)`` [m²/s²/Hz] with ``∫₀^∞ S df = σ²``.

Formulas from docs/physics.md §3.2 (IEC 61400-1 Ed.3 Kaimal and von Kármán, Davenport 1961):

* Kaimal: ``S(f) = 4 σ² (L/V) / (1 + 6 f L/V)^(5/3)``, with the IEC scales ``L_u = 8.1 Λ``,
  ``L_v = 2.7 Λ`` and ``Λ = 0.7 min(z, 60 m)``.
* von Kármán (IEC, ``L = 3.5 Λ``): longitudinal ``S_u = 4 σ² (L/V) / (1 + 70.8 (fL/V)²)^(5/6)``,
  lateral ``S_v = 2 σ² (L/V) (1 + 189 (fL/V)²) / (1 + 70.8 (fL/V)²)^(11/6)``.
* Davenport: ``f S(f) / (κ U²) = 4 x² / (1 + x²)^(4/3)`` with ``x = L f / U`` and ``L = 1200 m``.
  Its integral is ``6 κ U²``, so for a requested ``σ`` we use ``κ = σ² / (6 U²)``, i.e.
  ``S(f) = (2/3) σ² (L/U) x / (1 + x²)^(4/3)``.
"""

from __future__ import annotations

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind.base import check_number

#: Kaimal and von Kármán length scale factors on Λ (docs/physics.md §3.2)
_KAIMAL_SCALE = {"u": 8.1, "v": 2.7}
_VON_KARMAN_SCALE = 3.5
#: Davenport's fixed length [m]
DAVENPORT_LENGTH = 1200.0


def iec_turbulence_scale(z: float) -> float:
    """IEC 61400-1 turbulence scale parameter ``Λ = 0.7 min(z, 60 m)`` [m] at height ``z`` [m]."""
    z = check_number("height z [m]", z, positive=True)
    return 0.7 * min(z, 60.0)


class _Spectrum:
    """Common parameters: standard deviation σ [m/s], mean speed V [m/s], length scale L [m]."""

    def __init__(self, sigma: float, mean_speed: float, length_scale: float) -> None:
        self.sigma = check_number("turbulence sigma [m/s]", sigma, minimum=0.0)
        self.mean_speed = check_number("mean wind speed [m/s]", mean_speed, positive=True)
        self.length_scale = check_number("turbulence length scale [m]", length_scale, positive=True)

    @property
    def integral_time(self) -> float:
        """``L / V`` [s]."""
        return self.length_scale / self.mean_speed

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(sigma={self.sigma:g} m/s, V={self.mean_speed:g} m/s, "
            f"L={self.length_scale:g} m)"
        )


class KaimalSpectrum(_Spectrum):
    """Kaimal spectrum ``S(f) = 4 σ² (L/V) / (1 + 6 f L/V)^(5/3)`` [m²/s²/Hz]."""

    @classmethod
    def iec(cls, sigma: float, mean_speed: float, z: float, component: str = "u") -> KaimalSpectrum:
        """IEC length scale for ``component`` "u" (``8.1 Λ``) or "v" (``2.7 Λ``) at height ``z``."""
        return cls(sigma, mean_speed, _KAIMAL_SCALE[component] * iec_turbulence_scale(z))

    def psd(self, f: np.ndarray) -> np.ndarray:
        tl = self.integral_time
        return 4.0 * self.sigma**2 * tl / (1.0 + 6.0 * np.asarray(f) * tl) ** (5.0 / 3.0)


class VonKarmanSpectrum(_Spectrum):
    """von Kármán spectrum, longitudinal ("u") or lateral ("v") form, see the module docstring."""

    def __init__(
        self, sigma: float, mean_speed: float, length_scale: float, component: str = "u"
    ) -> None:
        super().__init__(sigma, mean_speed, length_scale)
        if component not in ("u", "v"):
            raise WindSpecError(f"spectrum component must be 'u' or 'v', got {component!r}")
        self.component = component

    @classmethod
    def iec(
        cls, sigma: float, mean_speed: float, z: float, component: str = "u"
    ) -> VonKarmanSpectrum:
        """IEC length scale ``L = 3.5 Λ`` at height ``z`` [m]."""
        return cls(sigma, mean_speed, _VON_KARMAN_SCALE * iec_turbulence_scale(z), component)

    def psd(self, f: np.ndarray) -> np.ndarray:
        tl = self.integral_time
        y2 = (np.asarray(f) * tl) ** 2
        if self.component == "u":
            return 4.0 * self.sigma**2 * tl / (1.0 + 70.8 * y2) ** (5.0 / 6.0)
        return 2.0 * self.sigma**2 * tl * (1.0 + 189.0 * y2) / (1.0 + 70.8 * y2) ** (11.0 / 6.0)

    def __repr__(self) -> str:
        return super().__repr__()[:-1] + f", component={self.component!r})"


class DavenportSpectrum(_Spectrum):
    """Davenport (1961) spectrum scaled to variance σ², ``L = 1200 m`` unless given."""

    def __init__(
        self, sigma: float, mean_speed: float, length_scale: float = DAVENPORT_LENGTH
    ) -> None:
        super().__init__(sigma, mean_speed, length_scale)

    def psd(self, f: np.ndarray) -> np.ndarray:
        tl = self.integral_time
        x = np.asarray(f) * tl
        # (2/3) σ² x²/f / (1+x²)^(4/3), written with x²/f = x L/V so that f = 0 is finite (S = 0)
        return (2.0 / 3.0) * self.sigma**2 * tl * x / (1.0 + x * x) ** (4.0 / 3.0)


def make_spectrum(
    name: str,
    sigma: float,
    mean_speed: float,
    *,
    z: float = 10.0,
    length_scale: float | None = None,
    component: str = "u",
) -> _Spectrum:
    """Spectrum by name ("kaimal", "davenport", "vonkarman") for a component ("u" or "v").

    ``length_scale`` [m] overrides the default for the *longitudinal* component: the IEC scale at
    height ``z`` for Kaimal and von Kármán, 1200 m for Davenport. The lateral Kaimal scale keeps the
    IEC ratio ``L_v / L_u = 2.7 / 8.1``; von Kármán and Davenport use the same scale for both.
    """
    if name == "kaimal":
        if length_scale is None:
            return KaimalSpectrum.iec(sigma, mean_speed, z, component)
        return KaimalSpectrum(
            sigma, mean_speed, length_scale * _KAIMAL_SCALE[component] / _KAIMAL_SCALE["u"]
        )
    if name == "vonkarman":
        if length_scale is None:
            return VonKarmanSpectrum.iec(sigma, mean_speed, z, component)
        return VonKarmanSpectrum(sigma, mean_speed, length_scale, component)
    if name == "davenport":
        return DavenportSpectrum(sigma, mean_speed, length_scale or DAVENPORT_LENGTH)
    raise WindSpecError(f"unknown spectrum {name!r}; expected 'kaimal', 'davenport' or 'vonkarman'")
