"""Sensor models: encoders, a sway sensor and an anemometer, ideal or realistic (``--sensors``).

:mod:`crane_pin.sensors.config` holds the figures (presets and YAML files),
:mod:`crane_pin.sensors.suite` the instruments in the loop. The estimator that turns the
measurements back into a state is :mod:`mpc.crane.estimator`.
"""

from crane_pin.sensors.config import (
    PRESETS,
    AnemometerConfig,
    EncoderConfig,
    SensorConfig,
    SwaySensorConfig,
    load_sensor_config,
    preset,
    sensor_config_from_dict,
)
from crane_pin.sensors.suite import SensorSuite

__all__ = [
    "PRESETS",
    "AnemometerConfig",
    "EncoderConfig",
    "SensorConfig",
    "SensorSuite",
    "SwaySensorConfig",
    "load_sensor_config",
    "preset",
    "sensor_config_from_dict",
]
