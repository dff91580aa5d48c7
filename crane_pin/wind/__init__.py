"""Wind fields ``w(t, z)`` [m/s] for the simulator, the ``--wind`` spec parser, forecasters.

Kinds: constant, discrete gusts (1 − cos, IEC EOG), sinusoids, spectral turbulence (Kaimal,
Davenport, von Kármán), recorded CSV series; height profiles and sums wrap any of them.
"""

from crane_pin.wind.base import DirectionalWind, UniformWind, WindField
from crane_pin.wind.composite import CompositeWind
from crane_pin.wind.constant import ConstantWind
from crane_pin.wind.forecast import (
    FORECASTER_NAMES,
    ARForecaster,
    Forecaster,
    KalmanForecaster,
    NoPreviewForecaster,
    PerfectForecaster,
    PersistenceForecaster,
    SmoothingForecaster,
    UpwindForecaster,
    forecast_error,
    forecast_skill,
    make_forecaster,
)
from crane_pin.wind.gust import GustWind, iec_eog_amplitude
from crane_pin.wind.harmonic import HarmonicWind
from crane_pin.wind.profile import LogProfile, PowerLawProfile, ProfiledWind
from crane_pin.wind.recorded import RecordedWind
from crane_pin.wind.spec import WIND_SPEC_HELP, parse_wind_spec
from crane_pin.wind.spectra import (
    DavenportSpectrum,
    KaimalSpectrum,
    VonKarmanSpectrum,
    iec_turbulence_scale,
    make_spectrum,
)
from crane_pin.wind.turbulence import TurbulentWind, synthesise

__all__ = [
    "forecast_skill",
    "UpwindForecaster",
    "NoPreviewForecaster",
    "KalmanForecaster",
    "FORECASTER_NAMES",
    "ARForecaster",
    "CompositeWind",
    "ConstantWind",
    "DavenportSpectrum",
    "DirectionalWind",
    "Forecaster",
    "GustWind",
    "HarmonicWind",
    "KaimalSpectrum",
    "LogProfile",
    "PerfectForecaster",
    "PersistenceForecaster",
    "PowerLawProfile",
    "ProfiledWind",
    "RecordedWind",
    "SmoothingForecaster",
    "TurbulentWind",
    "UniformWind",
    "VonKarmanSpectrum",
    "WIND_SPEC_HELP",
    "WindField",
    "forecast_error",
    "iec_eog_amplitude",
    "iec_turbulence_scale",
    "make_forecaster",
    "make_spectrum",
    "parse_wind_spec",
    "synthesise",
]
