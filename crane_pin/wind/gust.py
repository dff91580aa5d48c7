"""Discrete gusts on a mean wind: the "1 − cos" gust and the IEC 61400-1 extreme operating gust.

docs/physics.md §3.3:

* "1 − cos" gust (MIL-F-8785C discrete gust): ``ΔV(τ) = (A/2)(1 − cos(π τ / t_r))`` for
  ``0 ≤ τ ≤ t_r`` with ``τ = t − t0``, so it reaches ``A`` at ``t0 + t_r``; here it may then hold
  ``A`` for ``hold`` seconds and falls back with the mirror image over another ``t_r``. With
  ``hold = 0`` this is the full ``(A/2)(1 − cos(2π τ / T))`` gust of length ``T = 2 t_r``.
* IEC extreme operating gust (EOG): ``ΔV(τ) = −0.37 V_gust sin(3π τ/T)(1 − cos(2π τ/T))`` for
  ``0 ≤ τ ≤ T`` (standard ``T = 10.5 s``); a dip of ``−0.268 V_gust`` near ``τ = 0.234 T``, the peak
  ``+0.740 V_gust`` at ``τ = T/2`` and a mirror dip. Here ``T = 2 t_r`` so the peak is again at
  ``t0 + t_r``. :func:`iec_eog_amplitude` gives ``V_gust`` from the turbine-class formula.
"""

from __future__ import annotations

import math

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind.base import DirectionalWind, check_number

#: IEC 61400-1 reference wind speeds V_ref [m/s] per wind turbine class
IEC_V_REF = {"I": 50.0, "II": 42.5, "III": 37.5}
#: IEC 61400-1 Ed.3 reference turbulence intensities I_ref per turbulence category
IEC_I_REF = {"A+": 0.18, "A": 0.16, "B": 0.14, "C": 0.12}
#: standard EOG duration [s]
IEC_EOG_DURATION = 10.5

GUST_SHAPES = ("1-cos", "eog")


def iec_eog_amplitude(
    v_hub: float, z_hub: float, diameter: float, wind_class: str = "I", turbulence: str = "A"
) -> float:
    """IEC 61400-1 EOG magnitude ``V_gust`` [m/s] (docs/physics.md §3.3).

    ``V_gust = min{1.35 (V_e1 − V_hub), 3.3 σ_1 / (1 + 0.1 D / Λ_1)}`` with ``V_e1 = 0.8 · 1.4
    V_ref``, the normal turbulence ``σ_1 = I_ref (0.75 V_hub + 5.6)`` and ``Λ_1 = 0.7 min(z, 60)``.

    Parameters
    ----------
    v_hub : float
        Mean speed at the reference ("hub") height [m/s].
    z_hub, diameter : float
        Reference height [m] and size of the exposed object (rotor diameter ``D``) [m].
    wind_class, turbulence : str
        IEC wind class "I", "II", "III" and turbulence category "A+", "A", "B", "C".
    """
    if wind_class not in IEC_V_REF or turbulence not in IEC_I_REF:
        raise WindSpecError(
            f"unknown IEC class {wind_class!r}/{turbulence!r}; expected one of "
            f"{sorted(IEC_V_REF)} and one of {sorted(IEC_I_REF)}"
        )
    v_e1 = 0.8 * 1.4 * IEC_V_REF[wind_class]
    sigma_1 = IEC_I_REF[turbulence] * (0.75 * v_hub + 5.6)
    scale = 0.7 * min(z_hub, 60.0)
    return min(1.35 * (v_e1 - v_hub), 3.3 * sigma_1 / (1.0 + 0.1 * diameter / scale))


class GustWind(DirectionalWind):
    """Mean wind plus one discrete gust along the mean direction.

    Parameters
    ----------
    mean_speed : float
        Speed before and after the gust [m/s] (may be 0 to use it as a pure gust term).
    amplitude : float
        1-cos: speed increase at the peak [m/s] (negative for a lull). EOG: ``V_gust`` [m/s], the
        peak is ``+0.740 V_gust``.
    t0 : float
        Start time of the gust [s].
    rise : float
        Time from ``t0`` to the peak [s] (EOG: ``T/2``; default 5.25 s there, i.e. ``T = 10.5 s``).
    hold : float
        1-cos only: time the peak is held before the fall [s]; ``inf`` keeps it (a smooth step).
    shape : {"1-cos", "eog"}
    direction_deg : float
        Direction the wind blows towards [deg from +x towards +y].
    """

    def __init__(
        self,
        mean_speed: float,
        amplitude: float,
        *,
        t0: float = 10.0,
        rise: float | None = None,
        hold: float = 0.0,
        shape: str = "1-cos",
        direction_deg: float = 0.0,
    ) -> None:
        super().__init__(direction_deg)
        if shape not in GUST_SHAPES:
            raise WindSpecError(f"unknown gust shape {shape!r}; expected one of {GUST_SHAPES}")
        self.shape = shape
        self.mean_speed = check_number("gust mean speed [m/s]", mean_speed)
        self.amplitude = check_number("gust amplitude [m/s]", amplitude)
        self.t0 = check_number("gust start t0 [s]", t0)
        if rise is None:
            rise = IEC_EOG_DURATION / 2.0 if shape == "eog" else 4.0
        self.rise = check_number("gust rise time [s]", rise, positive=True)
        if math.isnan(hold) or hold < 0.0:
            raise WindSpecError(f"gust hold time [s] must be >= 0 (or inf), got {hold!r}")
        if shape == "eog" and hold != 0.0:
            raise WindSpecError("the EOG gust has a fixed shape; hold must be 0")
        self.hold = float(hold)

    def gust(self, t: np.ndarray) -> np.ndarray:
        """Speed deviation ``ΔV(t)`` [m/s] from the mean."""
        tau = np.asarray(t, dtype=float) - self.t0
        if self.shape == "eog":
            period = 2.0 * self.rise
            inside = (tau >= 0.0) & (tau <= period)
            s = np.where(inside, tau / period, 0.0)
            return -0.37 * self.amplitude * np.sin(3 * np.pi * s) * (1 - np.cos(2 * np.pi * s))
        # time folded onto the rise: 0 before, rise..rise while held, mirrored on the fall
        fall = tau - self.rise - self.hold
        phase = np.where(tau < self.rise, tau, np.where(fall > 0.0, self.rise - fall, self.rise))
        phase = np.clip(phase, 0.0, self.rise)
        return 0.5 * self.amplitude * (1.0 - np.cos(np.pi * phase / self.rise))

    def components(self, t: np.ndarray) -> tuple[np.ndarray, None]:
        return self.mean_speed + self.gust(t), None

    def __repr__(self) -> str:
        hold = f", hold={self.hold:g} s" if self.hold else ""
        return (
            f"GustWind({self.shape}, mean={self.mean_speed:g} m/s, amplitude={self.amplitude:+g} "
            f"m/s, t0={self.t0:g} s, rise={self.rise:g} s{hold}, "
            f"direction={self.direction_deg:g} deg)"
        )
