"""What a crane measures, and how well: the sensor set of ``--sensors ideal|realistic|FILE.yaml``.

Three instruments (:class:`SensorConfig`):

* **encoders** on the travel axes and the hoist (:class:`EncoderConfig`): quantised to
  ``resolution`` [m], plus white noise ``noise`` [m];
* a **sway sensor** — a rope-angle sensor at the suspension point or a camera on the trolley
  looking down at the hook (:class:`SwaySensorConfig`): the two sway angles
  ``(atan2(Δx, −Δz), atan2(Δy, −Δz))`` of the hook seen from the suspension point, with white
  noise ``noise`` [rad], a constant ``bias`` [rad] and a ``latency`` [s];
* an **anemometer** on the trolley (:class:`AnemometerConfig`): the horizontal wind at the
  suspension point, through a cup anemometer's first-order lag of time constant
  ``distance_constant / U`` [s], with white noise ``noise`` [m/s] per component.

``ideal`` measures the true state and the true wind at the hook without error (the simulator's
default: no estimator runs). ``realistic`` is a typical set for a large gantry, stated as orders of
magnitude, not as any one product's data sheet:

============================  ===========  =================================================
quantity                       realistic    basis
============================  ===========  =================================================
encoder resolution             1 mm         absolute multi-turn encoders on the travel drives
                                            resolve ~1 mm of travel; noise-free at 10–100 Hz
sway noise (1σ)                0.3°         rope-angle sensors and hook cameras: a few tenths
sway bias                      0.2°         of a degree of noise and of bias (mounting,
sway latency                   50 ms        calibration); image processing adds tens of ms
anemometer noise (1σ)          0.3 m/s      WMO-No. 8 (*Guide to Instruments and Methods of
anemometer distance constant   3 m          Observation*, Part I, ch. 5): cup anemometers read
                                            within ~0.5 m/s and have distance constants of
                                            2–5 m (ISO 17713-1 defines the test)
============================  ===========  =================================================

A YAML file gives any of these fields over a preset (``base: ideal`` or ``realistic``, default
``realistic``)::

    base: realistic
    seed: 3
    encoders: {resolution: 0.001, noise: 0.0}
    sway: {noise: 0.005, bias: [0.003, -0.002], latency: 0.05}
    anemometer: {noise: 0.3, distance_constant: 3.0, profile_exponent: 0.0}

Errors name the file, the field and the value (:class:`~crane_pin.exceptions.SensorError`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crane_pin.description.yamlio import read_yaml
from crane_pin.exceptions import SensorError

#: Names of the presets.
PRESETS = ("ideal", "realistic")


@dataclass(frozen=True)
class EncoderConfig:
    """Axis encoders: quantisation step ``resolution`` [m] (0 = exact) and white ``noise`` [m]."""

    resolution: float = 0.0
    noise: float = 0.0


@dataclass(frozen=True)
class SwaySensorConfig:
    """Rope-angle sensor or hook camera: white ``noise`` [rad], constant ``bias`` (x, y) [rad],
    ``latency`` [s] (the reading at ``t`` is the angle at ``t − latency``)."""

    noise: float = 0.0
    bias: tuple[float, float] = (0.0, 0.0)
    latency: float = 0.0


@dataclass(frozen=True)
class AnemometerConfig:
    """Anemometer on the trolley: white ``noise`` [m/s] per component and the cup's
    ``distance_constant`` [m] (first-order lag ``D_c / U``; 0 = no lag). ``profile_exponent``
    is not the instrument's but what the estimator assumes of the site: the power-law exponent
    ``α`` of the mean wind between the anemometer and the hook (0 = the same mean at both)."""

    noise: float = 0.0
    distance_constant: float = 0.0
    profile_exponent: float = 0.0


@dataclass(frozen=True)
class SensorConfig:
    """The sensor set: encoders, sway sensor, anemometer and the noise ``seed``.

    ``ideal`` is True for the exact set: the simulator then hands the true state and the true
    wind at the hook to the controller and no estimator runs.
    """

    name: str = "ideal"
    encoders: EncoderConfig = field(default_factory=EncoderConfig)
    sway: SwaySensorConfig = field(default_factory=SwaySensorConfig)
    anemometer: AnemometerConfig = field(default_factory=AnemometerConfig)
    seed: int = 0

    @property
    def ideal(self) -> bool:
        exact = SensorConfig()
        # the profile exponent is the estimator's assumption, not a measurement error
        anemometer = dataclasses.replace(self.anemometer, profile_exponent=0.0)
        return (self.encoders, self.sway, anemometer) == (exact.encoders, exact.sway,
                                                          exact.anemometer)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for ``Trajectory.info`` and JSON)."""
        return dataclasses.asdict(self)


def preset(name: str) -> SensorConfig:
    """The ``ideal`` or ``realistic`` sensor set (see the module docstring for the figures)."""
    if name == "ideal":
        return SensorConfig(name="ideal")
    if name == "realistic":
        return SensorConfig(
            name="realistic",
            encoders=EncoderConfig(resolution=1e-3, noise=0.0),
            sway=SwaySensorConfig(noise=math.radians(0.3),
                                  bias=(math.radians(0.2), -math.radians(0.2)), latency=0.05),
            anemometer=AnemometerConfig(noise=0.3, distance_constant=3.0))
    raise SensorError(f"unknown sensor preset {name!r}; choose one of {', '.join(PRESETS)} or "
                      "give a YAML file")


_SECTIONS = {"encoders": EncoderConfig, "sway": SwaySensorConfig,
             "anemometer": AnemometerConfig}


def _number(where: str, value: Any, *, nonnegative: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SensorError(f"{where}: expected a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise SensorError(f"{where}: must be finite, got {value!r}")
    if nonnegative and x < 0.0:
        raise SensorError(f"{where}: must be >= 0, got {value!r}")
    return x


def _section(where: str, cls: type, base: Any, data: Any) -> Any:
    if not isinstance(data, dict):
        raise SensorError(f"{where}: expected a mapping of fields, got {data!r}")
    names = [f.name for f in dataclasses.fields(cls)]
    values: dict[str, Any] = {}
    for key, value in data.items():
        if key not in names:
            raise SensorError(f"{where}.{key}: unknown field (fields: {', '.join(names)})")
        if key == "bias":
            pair = value if isinstance(value, (list, tuple)) else [value, value]
            if len(pair) != 2:
                raise SensorError(f"{where}.bias: expected one number or [x, y], got {value!r}")
            values[key] = tuple(_number(f"{where}.bias", v, nonnegative=False) for v in pair)
        else:
            values[key] = _number(f"{where}.{key}", value)
    return dataclasses.replace(base, **values)


def sensor_config_from_dict(data: Any, where: str = "sensors") -> SensorConfig:
    """A :class:`SensorConfig` from a mapping (the YAML layout of the module docstring)."""
    if not isinstance(data, dict):
        raise SensorError(f"{where}: expected a mapping with base/encoders/sway/anemometer/seed, "
                          f"got {data!r}")
    allowed = ("base", "seed", *_SECTIONS)
    for key in data:
        if key not in allowed:
            raise SensorError(f"{where}: unknown field {key!r} (fields: {', '.join(allowed)})")
    base_name = data.get("base", "realistic")
    if base_name not in PRESETS:
        raise SensorError(f"{where}.base: {base_name!r} is not a preset ({', '.join(PRESETS)})")
    config = preset(base_name)
    parts: dict[str, Any] = {}
    for key, cls in _SECTIONS.items():
        if key in data:
            parts[key] = _section(f"{where}.{key}", cls, getattr(config, key), data[key])
    if "seed" in data:
        seed = data["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise SensorError(f"{where}.seed: expected an integer, got {seed!r}")
        parts["seed"] = seed
    return dataclasses.replace(config, name=str(where), **parts)


def load_sensor_config(spec: str | Path) -> SensorConfig:
    """``ideal``, ``realistic`` or the path of a sensor YAML file → :class:`SensorConfig`."""
    text = str(spec)
    if text in PRESETS:
        return preset(text)
    path = Path(text)
    if path.suffix not in (".yaml", ".yml"):
        raise SensorError(f"--sensors {text!r}: choose {', '.join(PRESETS)} or a .yaml file")
    if not path.is_file():
        raise SensorError(f"{path}: no such sensor file")
    data = read_yaml(path, SensorError, "sensor file")
    return sensor_config_from_dict(data, where=str(path))
