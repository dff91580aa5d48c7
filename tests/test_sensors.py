"""Sensor models: presets and YAML files (errors naming file, field, value); the instruments'
quantisation, bias, latency, lag and noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

import crane_pin
from crane_pin.exceptions import SensorError
from crane_pin.sensors import (
    SensorConfig,
    SensorSuite,
    SwaySensorConfig,
    load_sensor_config,
    preset,
)
from crane_pin.sensors.config import AnemometerConfig, EncoderConfig
from crane_pin.wind import ConstantWind, GustWind


@pytest.fixture(scope="module")
def crane():
    return crane_pin.load("shipyard_gantry")


def test_presets():
    assert preset("ideal").ideal and SensorConfig().ideal
    real = load_sensor_config("realistic")
    assert not real.ideal
    assert real.encoders.resolution == pytest.approx(1e-3)
    assert real.sway.noise == pytest.approx(math.radians(0.3))
    assert np.abs(real.sway.bias) == pytest.approx([math.radians(0.2)] * 2)
    assert real.sway.latency == pytest.approx(0.05)
    assert (real.anemometer.noise, real.anemometer.distance_constant) == (0.3, 3.0)
    with pytest.raises(SensorError, match="unknown sensor preset"):
        preset("perfect")


def test_yaml_overrides_a_preset(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("base: ideal\nseed: 4\nsway: {noise: 0.01, bias: [0.002, -0.001]}\n"
                    "anemometer: {distance_constant: 2.5}\n")
    cfg = load_sensor_config(path)
    assert cfg.seed == 4 and cfg.name == str(path)
    assert cfg.sway == SwaySensorConfig(noise=0.01, bias=(0.002, -0.001), latency=0.0)
    assert cfg.anemometer == AnemometerConfig(noise=0.0, distance_constant=2.5)
    assert cfg.encoders == EncoderConfig()
    path.write_text("sway: {bias: 0.003}\n")  # base realistic; one bias for both planes
    cfg = load_sensor_config(path)
    assert cfg.sway.bias == (0.003, 0.003) and cfg.encoders.resolution == 1e-3


def test_the_profile_exponent_is_the_estimators_assumption_not_a_measurement_error(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("base: ideal\nanemometer: {profile_exponent: 0.14}\n")
    cfg = load_sensor_config(path)
    assert cfg.anemometer.profile_exponent == 0.14
    assert cfg.ideal  # exact instruments: no estimator runs
    path.write_text("anemometer: {profile_exponent: -0.1}\n")
    with pytest.raises(SensorError, match=r"anemometer\.profile_exponent: must be >= 0"):
        load_sensor_config(path)


@pytest.mark.parametrize("text, where", [
    ("encoders: {resolution: -1}", r"encoders\.resolution: must be >= 0, got -1"),
    ("sway: {noise: fast}", r"sway\.noise: expected a number, got 'fast'"),
    ("sway: {delay: 0.1}", r"sway\.delay: unknown field"),
    ("sway: {bias: [1, 2, 3]}", r"sway\.bias: expected one number or \[x, y\]"),
    ("camera: {noise: 1}", "unknown field 'camera'"),
    ("base: perfect", r"base: 'perfect' is not a preset"),
    ("seed: 1.5", r"seed: expected an integer, got 1\.5"),
    ("anemometer: 3", r"anemometer: expected a mapping"),
    ("- 1\n- 2", "expected a mapping"),
    ("sway: {noise: [", "not valid YAML"),
])
def test_yaml_errors_name_file_field_and_value(tmp_path, text, where):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(SensorError, match=where) as err:
        load_sensor_config(path)
    assert str(path) in str(err.value)


def test_missing_or_unknown_sensor_file(tmp_path):
    with pytest.raises(SensorError, match="no such sensor file"):
        load_sensor_config(tmp_path / "none.yaml")
    with pytest.raises(SensorError, match="choose ideal, realistic or a .yaml file"):
        load_sensor_config("camera")


def test_encoders_quantise_and_the_sway_sensor_is_biased_and_late(crane):
    cfg = SensorConfig(name="t", encoders=EncoderConfig(resolution=1e-3),
                       sway=SwaySensorConfig(bias=(0.01, -0.02), latency=0.05))
    suite = SensorSuite(crane, cfg)
    suite.reset(ConstantWind(0.0))
    i_sway = crane.q_index("rope_1_sway_x")
    readings = []
    for k in range(4):  # a sway angle rising 0.1 rad/s, sampled every 0.1 s
        q = crane.q0.copy()
        q[0] = 1.23456
        q[i_sway] = 0.01 * k
        readings.append(suite.measure(0.1 * k, q, np.zeros(crane.nv)))
    y = np.array(readings)
    assert suite.channels == ["enc_gantry", "enc_trolley", "sway_x", "sway_y", "anemo_x",
                              "anemo_y"]
    assert y[:, 0] == pytest.approx(1.235)
    # at t = 0.1 k the sensor reads the angle of t − 0.05 s: 0.01 k − 0.005 (first: held)
    assert y[1:, 2] == pytest.approx(0.01 * np.arange(1, 4) - 0.005 + 0.01, abs=1e-6)
    assert y[:, 3] == pytest.approx(-0.02)


def test_trolley_anemometer_lags_by_its_distance_constant(crane):
    cfg = SensorConfig(name="t", anemometer=AnemometerConfig(distance_constant=3.0))
    suite = SensorSuite(crane, cfg)
    suite.reset(GustWind(10.0, 5.0, t0=0.0, rise=1e-6, hold=math.inf))  # a step to 15 m/s
    v = np.zeros(crane.nv)
    first = suite.measure(0.0, crane.q0, v)[-2:]
    second = suite.measure(0.1, crane.q0, v)[-2:]
    # first-order lag of time constant D_c/U from the reading 10 m/s: τ = 0.3 s
    expected = first[0] + (15.0 - first[0]) * (1.0 - math.exp(-0.1 / (3.0 / first[0])))
    assert second[0] == pytest.approx(expected, rel=1e-9)
    assert second[1] == pytest.approx(0.0, abs=1e-12)


def test_noise_has_its_standard_deviation(crane):
    cfg = SensorConfig(name="t", encoders=EncoderConfig(noise=0.002),
                       sway=SwaySensorConfig(noise=0.004), anemometer=AnemometerConfig(noise=0.3),
                       seed=2)
    suite = SensorSuite(crane, cfg)
    suite.reset(ConstantWind(8.0))
    y = np.array([suite.measure(0.1 * k, crane.q0, np.zeros(crane.nv)) for k in range(4000)])
    std = y.std(axis=0)
    assert std == pytest.approx([0.002, 0.002, 0.004, 0.004, 0.3, 0.3], rel=0.05)
    assert suite.noise_std == pytest.approx([0.002, 0.002, 0.004, 0.004, 0.3, 0.3])


def test_cli_rejects_a_bad_sensor_file(tmp_path):
    from typer.testing import CliRunner

    from crane_pin.cli.app import app

    bad = tmp_path / "bad.yaml"
    bad.write_text("sway: {latency: -0.1}")
    res = CliRunner().invoke(app, ["simulate", "shipyard_gantry", "--controller", "lqr",
                                   "--target", "1,0", "--sensors", str(bad), "-o",
                                   str(tmp_path / "r.csv")])
    assert res.exit_code == 2
    assert "sway.latency: must be >= 0, got -0.1" in res.output
