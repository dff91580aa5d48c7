"""The ``--wind`` SPEC grammar: every kind, @DIR, sums, profiles, files and the error messages."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from crane_pin.exceptions import WindSpecError
from crane_pin.wind import (
    WIND_SPEC_HELP,
    CompositeWind,
    ConstantWind,
    GustWind,
    HarmonicWind,
    LogProfile,
    PowerLawProfile,
    ProfiledWind,
    RecordedWind,
    TurbulentWind,
    parse_wind_spec,
)


def test_const_with_direction():
    w = parse_wind_spec("const:12@90")
    assert isinstance(w, ConstantWind)
    assert np.allclose(w.velocity(0.0), [0.0, 12.0], atol=1e-12)
    assert np.allclose(parse_wind_spec("const:5").velocity(0.0), [5.0, 0.0])
    assert np.allclose(parse_wind_spec("const:2@-90").velocity(0.0), [0.0, -2.0], atol=1e-12)


def test_gust_spec_reaches_amplitude():
    w = parse_wind_spec("gust:8:+7:t0=20:rise=4")
    assert isinstance(w, GustWind)
    assert (w.mean_speed, w.amplitude, w.t0, w.rise, w.shape) == (8.0, 7.0, 20.0, 4.0, "1-cos")
    assert w.velocity(24.0)[0] == pytest.approx(15.0)
    lull = parse_wind_spec("gust:8:-3:t0=0:rise=2:hold=inf@180")
    assert np.allclose(lull.velocity(100.0), [-5.0, 0.0], atol=1e-12)


def test_eog_forms_agree():
    a = parse_wind_spec("eog:15:8.65:t0=5")
    b = parse_wind_spec("gust:15:8.65:t0=5:shape=eog")
    assert a.shape == b.shape == "eog" and a.rise == b.rise == 5.25
    assert a.velocity(10.25)[0] == pytest.approx(15.0 + 0.74 * 8.65)


def test_sine_forms():
    w = parse_wind_spec("sine:5:2:period=8")
    assert isinstance(w, HarmonicWind)
    assert w.frequencies == pytest.approx([0.125])
    assert w.velocity(2.0)[0] == pytest.approx(7.0)  # quarter period
    band = parse_wind_spec("sine:0:1:f=0.1:f2=0.2:n=5:seed=2")
    assert band.frequencies == pytest.approx(np.linspace(0.1, 0.2, 5))


@pytest.mark.parametrize("kind", ["kaimal", "davenport", "vonkarman"])
def test_turbulence_spec_keys(kind):
    w = parse_wind_spec(f"{kind}:12:ti=0.15:seed=3:duration=600:dt=0.2:z=30:lat=0.5@45")
    assert isinstance(w, TurbulentWind)
    assert (w.spectrum_name, w.seed, w.period, w.dt) == (kind, 3, 600.0, 0.2)
    assert w.sigma == pytest.approx(1.8)
    assert w.lateral_ratio == 0.5 and w.direction_deg == 45.0
    same = TurbulentWind(
        12.0,
        0.15,
        spectrum=kind,
        seed=3,
        duration=600.0,
        dt=0.2,
        z=30.0,
        lateral_ratio=0.5,
        direction_deg=45.0,
    )
    assert np.array_equal(w.u, same.u)


def test_turbulence_defaults_and_length_override():
    w = parse_wind_spec("kaimal:12:sigma=2:L=100")
    assert w.period == 3600.0 and w.dt == 0.1 and w.sigma == 2.0
    assert w.spectrum_u.length_scale == 100.0


def test_power_and_log_profiles():
    w = parse_wind_spec("const:10:profile=power:0.2:zref=20@90")
    assert isinstance(w, ProfiledWind) and isinstance(w.profile, PowerLawProfile)
    assert np.allclose(w.velocity(0.0, 40.0), [0.0, 10.0 * 2.0**0.2], atol=1e-12)
    lg = parse_wind_spec("kaimal:12:ti=0.1:profile=log:z0=0.1")
    assert isinstance(lg.profile, LogProfile)
    assert (lg.profile.z0, lg.profile.z_ref) == (0.1, 10.0)
    default = parse_wind_spec("const:1:profile=power")
    assert default.profile.alpha == 0.14


def test_sum_of_terms():
    w = parse_wind_spec("const:3, gust:0:+4:t0=0:rise=1@90 ,const:1@180")
    assert isinstance(w, CompositeWind) and len(w.fields) == 3
    assert np.allclose(w.velocity(1.0), [2.0, 4.0], atol=1e-12)


def test_file_spec(tmp_path):
    path = tmp_path / "wind.csv"
    path.write_text("t,wind_x,wind_y\n0,1,2\n10,3,4\n")
    w = parse_wind_spec(f"file:{path}:extend=repeat@90")
    assert isinstance(w, RecordedWind) and w.extend == "repeat"
    assert np.allclose(w.velocity(5.0), [-3.0, 2.0])


@pytest.mark.parametrize(
    ("spec", "token"),
    [
        ("breeze:12", "breeze"),
        ("const:twelve", "twelve"),
        ("const:12@east", "@east"),
        ("gust:8:+7:t1=20", "t1=20"),
        ("gust:8:+7:rise=fast", "rise=fast"),
        ("gust:8:+7:shape=square", "shape=square"),
        ("const:1:2", "2"),
        ("kaimal:12:seed=1.5", "seed=1.5"),
        ("kaimal:12:ti=0.1:profile=cubic:0.2", "profile=cubic"),
        ("const:1:profile=power:zref=x", "zref=x"),
        ("const:1:profile=power:0.1:0.2", "0.2"),
        ("const:1,,const:2", ""),
        ("gust:8", "gust:8"),
        ("const:nan", "nan"),
    ],
)
def test_bad_specs_name_spec_and_token(spec, token):
    with pytest.raises(WindSpecError) as err:
        parse_wind_spec(spec)
    message = str(err.value)
    assert repr(spec) in message
    assert f"bad token {token!r}" in message


@pytest.mark.parametrize(
    "spec", ["const:-1", "kaimal:0:ti=0.1", "sine:1:2", "gust:1:2:rise=0", "file:/no/such.csv"]
)
def test_bad_values_name_spec(spec):
    with pytest.raises(WindSpecError, match=re.escape(repr(spec))):
        parse_wind_spec(spec)


def test_bad_file_error_names_file_and_line(tmp_path):
    path = tmp_path / "gusty.csv"
    path.write_text("t,speed,direction\n0,5,0\n1,nan,0\n")
    with pytest.raises(WindSpecError, match="gusty.csv line 3"):
        parse_wind_spec(f"file:{path}")


@pytest.mark.parametrize("spec", ["", "   ", None])
def test_empty_spec(spec):
    with pytest.raises(WindSpecError, match="empty"):
        parse_wind_spec(spec)


def test_help_documents_every_kind_and_its_examples_parse(tmp_path, monkeypatch):
    for word in (
        "const",
        "gust",
        "eog",
        "sine",
        "kaimal",
        "davenport",
        "vonkarman",
        "file",
        "profile",
        "power",
        "log",
        "@DIR",
        "duration",
        "dt",
        "seed",
        "ti",
    ):
        assert word in WIND_SPEC_HELP
    monkeypatch.chdir(tmp_path)
    (tmp_path / "wind.csv").write_text("t,speed,direction\n0,5,0\n1,6,10\n")
    # concrete examples: tokens such as kind:12:... with no placeholders (CAPS, [..], a|b)
    examples = [
        tok.rstrip(".;")
        for tok in WIND_SPEC_HELP.split()
        if re.match(r"^[a-z]+:[^A-Z\[|]+$", tok) and not tok.startswith(("power:", "log:"))
    ]
    assert len(examples) >= 8, examples
    for example in examples:
        assert isinstance(parse_wind_spec(example).velocity(1.0), np.ndarray), example
    assert all(len(line) <= 100 for line in WIND_SPEC_HELP.splitlines())
    summed = parse_wind_spec("kaimal:10:ti=0.12,gust:0:+7:t0=20:rise=4")
    assert math.isfinite(summed.velocity(20.0)[0])
