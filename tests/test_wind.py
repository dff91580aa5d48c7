"""Wind fields: spectra, synthesised turbulence, gusts, sinusoids, profiles, sums, CSV records.

Reference values come from docs/physics.md §3 (closed forms and worked numbers), not from the code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.signal import welch

from crane_pin.exceptions import WindSpecError
from crane_pin.wind import (
    CompositeWind,
    ConstantWind,
    DavenportSpectrum,
    GustWind,
    HarmonicWind,
    KaimalSpectrum,
    LogProfile,
    PowerLawProfile,
    ProfiledWind,
    RecordedWind,
    TurbulentWind,
    VonKarmanSpectrum,
    iec_eog_amplitude,
    iec_turbulence_scale,
)

# ---------------------------------------------------------------- spectra


@pytest.mark.parametrize(
    "spectrum",
    [
        KaimalSpectrum(2.0, 12.0, 56.7),
        VonKarmanSpectrum(2.0, 12.0, 24.5, "u"),
        VonKarmanSpectrum(2.0, 12.0, 24.5, "v"),
        DavenportSpectrum(2.0, 12.0),
    ],
    ids=repr,
)
def test_spectra_integrate_to_variance(spectrum):
    # one-sided PSDs: ∫0^∞ S df = σ² (Kaimal and Davenport exactly; von Kármán u to 0.02 %:
    # 4/√70.8 · √π Γ(1/3) / (2 Γ(5/6)) = 0.99985; v to 0.07 % since 189 rounds 8/3 · 70.8)
    tl = spectrum.integral_time
    # integrate in the scaled variable y = f L/V, split where the spectrum bends
    total = sum(
        integrate.quad(lambda y: spectrum.psd(y / tl) / tl, a, b, limit=200)[0]
        for a, b in [(0, 1), (1, 1e3), (1e3, np.inf)]
    )
    assert total == pytest.approx(4.0, rel=1e-3)


def test_kaimal_closed_form_values():
    s = KaimalSpectrum(1.0, 10.0, 100.0)  # L/V = 10 s
    assert s.psd(0.0) == pytest.approx(40.0)  # 4 σ² L/V
    assert s.psd(1.0 / 60.0) == pytest.approx(40.0 / 2.0 ** (5 / 3))  # 6 f L/V = 1


def test_iec_length_scales_match_reference():
    # docs/physics.md §3.2: Λ = 0.7 min(z, 60); at z >= 60 m L_u = 8.1·42 = 340 m,
    # T_u = 22.7 s at 15 m/s
    assert iec_turbulence_scale(10.0) == pytest.approx(7.0)
    assert iec_turbulence_scale(100.0) == pytest.approx(42.0)
    s = KaimalSpectrum.iec(1.0, 15.0, 80.0)
    assert s.length_scale == pytest.approx(340.2)
    assert s.integral_time == pytest.approx(22.7, abs=0.05)
    assert KaimalSpectrum.iec(1.0, 15.0, 80.0, "v").length_scale == pytest.approx(2.7 * 42.0)


# ---------------------------------------------------------------- turbulence

BANDS = np.geomspace(0.02, 2.0, 8)  # resolved band of 1 h at 10 Hz, Welch segments of 410 s


def _band_ratios(series, spectrum, fs=10.0):
    f, p = welch(series - series.mean(), fs=fs, nperseg=4096)
    ratios = []
    for lo, hi in zip(BANDS[:-1], BANDS[1:], strict=True):
        m = (f >= lo) & (f < hi)
        ratios.append(p[m].mean() / spectrum.psd(f[m]).mean())
    return np.array(ratios)


@pytest.mark.parametrize("kind", ["kaimal", "davenport", "vonkarman"])
def test_turbulence_psd_follows_target(kind):
    # stated tolerance: every band average of the Welch PSD within ±20 % of the target over
    # 0.02–2 Hz, the average over all bands within +12 % / -5 % (default match_std scales the
    # resolved band up by the 2-8 % of variance that lies above Nyquist / below 1/duration)
    for seed in (0, 1):
        w = TurbulentWind(12.0, 0.15, spectrum=kind, seed=seed)
        for series, spectrum in ((w.u, w.spectrum_u), (w.v, w.spectrum_v)):
            ratios = _band_ratios(series, spectrum)
            assert np.all(np.abs(ratios - 1.0) < 0.20), ratios
            assert -0.05 < ratios.mean() - 1.0 < 0.12, ratios


def test_turbulence_psd_unscaled_is_unbiased():
    w = TurbulentWind(12.0, 0.15, spectrum="kaimal", seed=4, match_std=False)
    ratios = _band_ratios(w.u, w.spectrum_u)
    assert np.all(np.abs(ratios - 1.0) < 0.15), ratios
    assert abs(ratios.mean() - 1.0) < 0.05, ratios


def test_unscaled_variance_is_resolved_band():
    # docs/physics.md §3.4: without scaling the sample variance is Σ S(f_k) Δf
    # over 1/T ... < Nyquist
    w = TurbulentWind(10.0, 0.2, spectrum="kaimal", seed=0, match_std=False, lateral_ratio=0)
    df = 1.0 / 3600.0
    f = np.arange(1, 18000) * df
    resolved = math.sqrt(np.sum(w.spectrum_u.psd(f)) * df)
    assert w.u.std() == pytest.approx(resolved, rel=1e-9)
    assert 0.95 * 2.0 < w.u.std() < 2.0


@pytest.mark.parametrize("kind", ["kaimal", "davenport", "vonkarman"])
def test_turbulence_mean_and_intensity(kind):
    w = TurbulentWind(12.0, 0.15, spectrum=kind, seed=7, direction_deg=90.0)
    xy = w.sample(w.times)
    # direction 90: along-wind is +y, cross-wind is -x
    assert xy[:, 1].mean() == pytest.approx(12.0, abs=1e-9)
    assert xy[:, 1].std() == pytest.approx(0.15 * 12.0, rel=1e-9)
    assert xy[:, 0].mean() == pytest.approx(0.0, abs=1e-9)
    assert xy[:, 0].std() == pytest.approx(0.8 * 0.15 * 12.0, rel=1e-9)


def test_turbulence_seed_reproduces_bit_for_bit():
    a = TurbulentWind(12.0, 0.15, seed=3)
    b = TurbulentWind(12.0, 0.15, seed=3)
    c = TurbulentWind(12.0, 0.15, seed=4)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.v, b.v)
    t = np.linspace(0.0, 100.0, 777)
    assert np.array_equal(a.sample(t), b.sample(t))
    assert not np.array_equal(a.u, c.u)


def test_turbulence_interpolates_and_repeats():
    """Between samples the series is the periodic interpolating cubic spline through them (C2:
    no kink at a sample for an error-controlled integrator), as scipy's, repeated beyond the
    period."""
    from scipy.interpolate import CubicSpline

    w = TurbulentWind(8.0, 0.1, seed=1, duration=600.0, dt=0.5)
    assert w.period == 600.0
    assert np.array_equal(w.sample(w.times), np.column_stack([w.u, w.v]))  # the samples
    knots = np.append(w.times, w.period)
    spline = CubicSpline(knots, np.append(w.u, w.u[0]), bc_type="periodic")
    t = np.random.default_rng(0).uniform(0.0, 600.0, 500)
    np.testing.assert_allclose(w.sample(t)[:, 0], spline(t), rtol=0, atol=1e-12)
    assert np.allclose(w.velocity(12.3), w.velocity(12.3 + 600.0))
    # the last interval runs into sample 0 (periodic series)
    assert w.velocity(599.9)[0] == pytest.approx(float(spline(599.9)), abs=1e-12)
    # the slopes just before and after sample 10 (t = 5 s) agree: no kink there
    d = 1e-5
    left, at, right = w.sample(np.array([5.0 - d, 5.0, 5.0 + d]))[:, 0]
    kink = (w.u[11] - 2.0 * w.u[10] + w.u[9]) / w.dt  # the slope jump of linear interpolation
    assert abs((right - at) - (at - left)) / d < 1e-3 * abs(kink)


def test_turbulence_rejects_bad_values():
    with pytest.raises(WindSpecError, match="mean wind speed"):
        TurbulentWind(0.0, 0.1)
    with pytest.raises(WindSpecError, match="unknown spectrum"):
        TurbulentWind(10.0, 0.1, spectrum="dryden")
    with pytest.raises(WindSpecError, match="dt"):
        TurbulentWind(10.0, 0.1, dt=-1.0)


# ---------------------------------------------------------------- gusts


def test_one_minus_cos_gust_reaches_amplitude_at_requested_time():
    g = GustWind(8.0, 7.0, t0=20.0, rise=4.0)
    t = np.linspace(0.0, 40.0, 40001)
    u = g.sample(t)[:, 0]
    assert u.max() == pytest.approx(15.0, abs=1e-9)
    assert t[np.argmax(u)] == pytest.approx(24.0, abs=1e-3)
    assert g.velocity(24.0)[0] == pytest.approx(15.0)
    assert g.velocity(22.0)[0] == pytest.approx(8.0 + 3.5)  # (A/2)(1 − cos(π/2))
    assert g.velocity(19.99)[0] == 8.0 and g.velocity(28.0)[0] == pytest.approx(8.0)
    assert np.all(g.sample(t)[:, 1] == 0.0)


def test_gust_hold_and_lull_and_direction():
    g = GustWind(5.0, -3.0, t0=0.0, rise=2.0, hold=10.0, direction_deg=90.0)
    assert g.velocity(7.0) == pytest.approx([0.0, 2.0], abs=1e-12)
    assert g.velocity(13.0)[1] == pytest.approx(5.0 - 1.5)  # half-way down
    assert g.velocity(20.0)[1] == pytest.approx(5.0)
    step = GustWind(0.0, 4.0, t0=1.0, rise=1.0, hold=math.inf)
    assert step.velocity(1e6)[0] == pytest.approx(4.0)


def test_eog_shape_matches_iec_numbers():
    # docs/physics.md §3.3: dip −0.268 V_gust at 0.234 T, peak +0.740 V_gust at T/2, T = 10.5 s
    g = GustWind(15.0, 8.65, t0=0.0, shape="eog")
    assert g.rise == pytest.approx(5.25)
    t = np.linspace(0.0, 10.5, 100001)
    u = g.sample(t)[:, 0]
    assert u.max() == pytest.approx(15.0 + 0.740 * 8.65, abs=1e-6)
    assert t[np.argmax(u)] == pytest.approx(5.25, abs=1e-3)
    first = t < 5.25  # the two dips are mirror images; look at the first
    assert u[first].min() == pytest.approx(15.0 - 0.268 * 8.65, abs=1e-3)
    assert t[first][np.argmin(u[first])] / 10.5 == pytest.approx(0.234, abs=1e-3)
    assert u.min() == pytest.approx(u[first].min())
    assert g.velocity(-1.0)[0] == 15.0 and g.velocity(11.0)[0] == 15.0


def test_iec_eog_amplitude_reference_example():
    # docs/physics.md §3.3: V_hub 15 m/s, z 50 m, D 10 m, class I-A -> V_gust = 8.65 m/s
    assert iec_eog_amplitude(15.0, 50.0, 10.0, "I", "A") == pytest.approx(8.65, abs=0.005)
    # the 1.35 (V_e1 − V_hub) branch binds close to V_e1 = 0.8·1.4·37.5 = 42 m/s (class III)
    assert iec_eog_amplitude(40.0, 50.0, 10.0, "III", "A") == pytest.approx(1.35 * 2.0)
    with pytest.raises(WindSpecError):
        iec_eog_amplitude(15.0, 50.0, 10.0, "IV")


# ---------------------------------------------------------------- sinusoids


def test_single_tone():
    h = HarmonicWind(5.0, 2.0, 0.25, phase_deg=90.0)
    assert h.velocity(0.0)[0] == pytest.approx(7.0)
    assert h.velocity(2.0)[0] == pytest.approx(3.0)  # half a period later


def test_band_has_tone_rms_and_frequency_content():
    h = HarmonicWind(0.0, 2.0, 0.1, frequency_hi=0.2, n_components=5, seed=1)
    t = np.arange(0.0, 1000.0, 0.05)  # whole number of periods of every tone (Δf = 0.025 Hz)
    u = h.sample(t)[:, 0]
    assert np.sqrt(np.mean(u**2)) == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-6)
    spectrum = np.abs(np.fft.rfft(u)) ** 2
    f = np.fft.rfftfreq(t.size, 0.05)
    assert np.sum(spectrum[(f >= 0.099) & (f <= 0.201)]) > 0.999 * np.sum(spectrum)


# ---------------------------------------------------------------- profiles, sums, interface


def test_power_and_log_profiles():
    p = PowerLawProfile(0.2, 10.0)
    assert p.factor(10.0) == pytest.approx(1.0)
    assert p.factor(40.0) == pytest.approx(4.0**0.2)
    assert p.factor(-1.0) == 0.0
    lg = LogProfile(0.03, 10.0)
    assert lg.factor(10.0) == pytest.approx(1.0)
    assert lg.factor(40.0) == pytest.approx(math.log(40 / 0.03) / math.log(10 / 0.03))
    assert lg.factor(0.01) == 0.0
    with pytest.raises(WindSpecError):
        LogProfile(z0=20.0, z_ref=10.0)


def test_profiled_wind_scales_by_height():
    w = ProfiledWind(ConstantWind(10.0, 90.0), PowerLawProfile(0.14, 10.0))
    z = np.array([0.0, 10.0, 20.0, 50.0])
    v = w.velocity(3.0, z)
    assert v.shape == (4, 2)
    assert np.allclose(v[:, 0], 0.0, atol=1e-12)
    assert np.allclose(v[:, 1], 10.0 * (z / 10.0) ** 0.14)
    assert w.velocity(3.0, 20.0) == pytest.approx(v[2])
    assert np.allclose(w.sample(np.array([0.0, 1.0]), 50.0), np.tile(v[3], (2, 1)))


def test_composite_sums_fields():
    w = ConstantWind(3.0, 0.0) + GustWind(0.0, 4.0, t0=0.0, rise=1.0, direction_deg=90.0)
    assert isinstance(w, CompositeWind)
    assert w.velocity(1.0) == pytest.approx([3.0, 4.0])
    assert np.allclose(w.velocity(1.0, np.array([1.0, 2.0])), [[3.0, 4.0], [3.0, 4.0]])
    assert np.allclose(w.sample(np.array([1.0, 5.0])), [[3.0, 4.0], [3.0, 0.0]])
    assert len((w + ConstantWind(1.0)).fields) == 3


@pytest.mark.parametrize(
    "wind",
    [
        ConstantWind(5.0, 30.0),
        GustWind(5.0, 2.0),
        HarmonicWind(5.0, 1.0, 0.1),
        TurbulentWind(5.0, 0.1, duration=100.0),
        RecordedWind([0.0, 10.0], [[1.0, 2.0], [3.0, 4.0]]),
        ProfiledWind(GustWind(5.0, 2.0), LogProfile()),
    ],
    ids=lambda w: type(w).__name__,
)
def test_velocity_shapes_and_sample_agree(wind):
    z = np.linspace(1.0, 40.0, 7)
    assert wind.velocity(12.0).shape == (2,)
    v = wind.velocity(12.0, z)
    assert v.shape == (7, 2)
    assert v[3] == pytest.approx(wind.velocity(12.0, float(z[3])))
    t = np.array([0.0, 12.0, 33.3])
    s = wind.sample(t, 20.0)
    assert s.shape == (3, 2)
    assert s[1] == pytest.approx(wind.velocity(12.0, 20.0))


# ---------------------------------------------------------------- recorded CSV


def test_a_record_is_a_c2_spline_through_its_samples_by_default():
    """The default interpolation passes through every sample and is C2: at each inner sample
    the value, slope and curvature from both sides agree (to rounding); with ``interp=linear``
    the slope jumps there. Beyond the record it is held."""
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.05, 0.2, 40))
    w = np.column_stack([10.0 + rng.normal(0, 1, 40), rng.normal(0, 1, 40)])
    cubic = RecordedWind(t, w)
    np.testing.assert_allclose(cubic.sample(t), w, rtol=0, atol=1e-12)
    h = 1e-4
    inner = t[1:-1]

    def one_sided(field, sign):
        f = [field.sample(inner + sign * k * h) for k in (0.5, 1.5, 2.5)]
        return (sign * (f[1] - f[0]) / h, (f[2] - 2 * f[1] + f[0]) / h**2)

    for field, smooth in ((cubic, True), (RecordedWind(t, w, interp="linear"), False)):
        (slope_l, curv_l), (slope_r, curv_r) = one_sided(field, -1), one_sided(field, 1)
        jump = np.abs(slope_r - slope_l).max()
        if smooth:  # O(h) from the one-sided stencils, orders below the slopes themselves
            assert jump < 0.05 * np.abs(slope_r).max()
            assert np.abs(curv_r - curv_l).max() < 0.05 * np.abs(curv_r).max()
        else:
            assert jump > 1.0
    np.testing.assert_allclose(cubic.sample([t[0] - 5.0, t[-1] + 5.0]), w[[0, -1]])
    assert "interp='cubic'" in repr(cubic)


def test_a_repeated_record_that_closes_is_periodic_and_the_spec_picks_the_interpolation(tmp_path):
    """A repeated record whose ends agree is a periodic spline: its slope is continuous across
    the wrap. ``file:…:interp=linear`` gives straight lines, a wrong value names itself."""
    from crane_pin.wind import parse_wind_spec

    t = np.linspace(0.0, 10.0, 21)
    w = np.column_stack([5.0 + np.sin(2 * np.pi * t / 10.0), np.cos(2 * np.pi * t / 5.0)])
    loop = RecordedWind(t, w, extend="repeat")
    h = 1e-6
    left = (loop.sample([10.0]) - loop.sample([10.0 - h])) / h
    right = (loop.sample([10.0 + h]) - loop.sample([10.0])) / h
    np.testing.assert_allclose(left, right, rtol=0, atol=1e-4)
    np.testing.assert_allclose(right[0], [2 * np.pi / 10.0, 0.0], atol=0.02)
    open_ends = RecordedWind(t, w + np.column_stack([0 * t, 0.1 * t]), extend="repeat")  # a jump
    assert abs(open_ends.sample([10.0 + h])[0, 1] - open_ends.sample([10.0 - h])[0, 1]) > 0.9
    path = tmp_path / "w.csv"
    path.write_text("t,wind_x,wind_y\n" + "".join(f"{a},{b},{c}\n" for a, (b, c) in zip(t, w)))
    linear = parse_wind_spec(f"file:{path}:interp=linear")
    assert linear.interp == "linear" and parse_wind_spec(f"file:{path}").interp == "cubic"
    np.testing.assert_allclose(linear.sample([0.25]), 0.5 * (w[0] + w[1])[None, :])
    with pytest.raises(WindSpecError, match="interp"):
        parse_wind_spec(f"file:{path}:interp=quadratic")



def _write(tmp_path, text, name="wind.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_recorded_speed_direction_with_units(tmp_path):
    path = _write(
        tmp_path,
        "# anemometer at 30 m\nt [s], speed [km/h], direction [deg], gust\n"
        "0, 36, 0, 1\n10, 72, 90, 2\n\n20, 36, 90, 3\n",
    )
    w = RecordedWind.from_csv(path, interp="linear")
    assert w.velocity(0.0) == pytest.approx([10.0, 0.0])
    assert w.velocity(10.0) == pytest.approx([0.0, 20.0], abs=1e-12)
    assert w.velocity(5.0) == pytest.approx([5.0, 10.0], abs=1e-12)  # components interpolated
    assert w.velocity(-5.0) == pytest.approx([10.0, 0.0])  # hold before
    assert w.velocity(99.0) == pytest.approx([0.0, 10.0], abs=1e-12)  # hold after


def test_recorded_components_repeat_and_rotation(tmp_path):
    path = _write(tmp_path, "time,wind_x,wind_y\n0,1,0\n1,2,0\n2,1,0\n")
    w = RecordedWind.from_csv(path, extend="repeat", direction_deg=90.0)
    assert w.velocity(1.0) == pytest.approx([0.0, 2.0], abs=1e-12)
    assert w.velocity(3.0) == pytest.approx([0.0, 2.0], abs=1e-12)  # period 2 s
    assert w.velocity(4.5) == pytest.approx([0.0, 1.5], abs=1e-12)


@pytest.mark.parametrize(
    ("text", "line", "what"),
    [
        ("t,speed,direction\n0,5,0\n2,5,0\n1,5,0\n", 4, "increas"),
        ("t,speed,direction\n0,5,0\n1,5,0\n1,6,0\n", 4, "increas"),
        ("t,speed,direction\n0,5,0\n1,nan,0\n", 3, "not finite"),
        ("t,speed,direction\n0,5,0\n1,inf,0\n", 3, "not finite"),
        ("t,speed\n0,5\n", 1, "missing column"),
        ("t,wind_x,direction\n0,5,3\n", 1, "missing column"),
        ("t,speed,direction\n0,5\n", 2, "missing value"),
        ("t,speed,direction\n0,abc,0\n", 2, "not a number"),
        ("t,speed [furlong/fortnight],direction\n0,5,0\n", 1, "unknown unit"),
        ("t,speed,direction\n0,-5,0\n", 2, "negative"),
    ],
)
def test_bad_files_are_rejected_naming_file_and_line(tmp_path, text, line, what):
    path = _write(tmp_path, text, "bad_wind.csv")
    with pytest.raises(WindSpecError, match=what) as err:
        RecordedWind.from_csv(path)
    assert f"bad_wind.csv line {line}" in str(err.value)


def test_empty_and_missing_files(tmp_path):
    with pytest.raises(WindSpecError, match="no data"):
        RecordedWind.from_csv(_write(tmp_path, "t,speed,direction\n"))
    with pytest.raises(WindSpecError, match="no header"):
        RecordedWind.from_csv(_write(tmp_path, "# nothing\n"))
    with pytest.raises(WindSpecError, match="nope.csv"):
        RecordedWind.from_csv(tmp_path / "nope.csv")
    with pytest.raises(WindSpecError, match="increase strictly"):
        RecordedWind([0.0, 0.0], [[1, 1], [1, 1]])
