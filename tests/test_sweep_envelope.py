"""Operability envelope of a synthetic results table against hand-computed values."""

import math

import pandas as pd
import pytest

from crane_pin.exceptions import SweepError
from crane_pin.sweep.envelope import operability_envelope, operable_fraction

TOL = 0.05
CELLS = {  # controller -> speed -> peak sways of 5 seeds
    "a": {4.0: [0.01, 0.02, 0.03, 0.04, 0.05],    # P95 = 0.04 + 0.8*0.01 = 0.048 (pass)
          8.0: [0.02, 0.04, 0.06, 0.08, 0.10],    # P95 = 0.096 (fail)
          12.0: [0.1, 0.1, 0.1, 0.1, 0.1]},
    "b": {4.0: [0.01] * 5,
          8.0: [0.01, 0.01, 0.01, 0.01, 0.2],     # P95 = 0.01 + 0.8*0.19 = 0.162 (fail)
          12.0: [0.01] * 5},                      # passes again, but after a failing speed
    "c": {4.0: [0.01] * 5, 8.0: [0.02] * 5, 12.0: [0.049] * 5},   # never fails
    "d": {4.0: [0.06] * 5, 8.0: [0.07] * 5},      # fails at the lowest speed
}


def synthetic_table() -> pd.DataFrame:
    rows = []
    for ctrl, cells in CELLS.items():
        for speed, values in cells.items():
            for seed, value in enumerate(values):
                rows.append({"run_id": f"{ctrl}{speed}{seed}", "controller": ctrl,
                             "crane": "shipyard_gantry", "wind_speed": speed, "seed": seed,
                             "status": "ok", "error": "", "sway_peak_rad": value})
    # a failed run in c at 8 m/s: counted, not used in the percentile
    rows.append({"run_id": "c-fail", "controller": "c", "crane": "shipyard_gantry",
                 "wind_speed": 8.0, "seed": 9, "status": "error", "error": "boom",
                 "sway_peak_rad": float("nan")})
    return pd.DataFrame(rows)


def test_envelope_equals_hand_computed_values():
    env = operability_envelope(synthetic_table(), TOL, weibull=(2.0, 8.0))
    assert env.group == ["controller", "crane"]
    s = env.summary.set_index("controller")
    assert s.loc["a", "envelope_speed"] == 4.0 and s.loc["a", "first_failing_speed"] == 8.0
    assert s.loc["b", "envelope_speed"] == 4.0 and s.loc["b", "first_failing_speed"] == 8.0
    assert s.loc["c", "envelope_speed"] == 12.0 and s.loc["c", "limited_by"] == "tested range"
    assert math.isnan(s.loc["d", "envelope_speed"]) and s.loc["d", "first_failing_speed"] == 4.0
    assert s.loc["c", "n_failed"] == 1 and s.loc["c", "n_runs"] == 16
    # Weibull k = 2, c = 8 m/s: 1 - exp(-(4/8)^2), 1 - exp(-(12/8)^2), 0 for no envelope
    assert s.loc["a", "operable_fraction"] == pytest.approx(0.2211992169, abs=1e-9)
    assert s.loc["c", "operable_fraction"] == pytest.approx(0.8946007754, abs=1e-9)
    assert s.loc["d", "operable_fraction"] == 0.0
    cells = env.cells.set_index(["controller", "speed"])
    assert cells.loc[("a", 4.0), "p95"] == pytest.approx(0.048, abs=1e-12)
    assert cells.loc[("a", 8.0), "p95"] == pytest.approx(0.096, abs=1e-12)
    assert cells.loc[("b", 8.0), "p95"] == pytest.approx(0.162, abs=1e-12)
    assert cells.loc[("c", 8.0), "n_ok"] == 5 and cells.loc[("c", 8.0), "n_failed"] == 1


def test_speed_bins_are_labelled_by_their_lower_edge():
    table = pd.DataFrame({"run_id": list("abcd"), "controller": "none", "status": "ok",
                          "wind_speed": [4.3, 5.9, 6.1, 7.5],
                          "sway_peak_rad": [0.01, 0.02, 0.2, 0.3]})
    env = operability_envelope(table, TOL, bin_width=2.0)
    assert env.cells["speed"].tolist() == [4.0, 6.0]
    assert env.summary["envelope_speed"].iloc[0] == 4.0


def test_operable_fraction_closed_form():
    assert operable_fraction(8.0, 2.0, 8.0) == pytest.approx(1 - math.exp(-1.0))
    assert operable_fraction(5.0, 1.0, 10.0) == pytest.approx(1 - math.exp(-0.5))
    with pytest.raises(SweepError, match="k > 0"):
        operable_fraction(5.0, 0.0, 10.0)


def test_save_writes_table_and_plot(tmp_path):
    env = operability_envelope(synthetic_table(), TOL, weibull=(2.0, 8.0))
    paths = env.save(tmp_path)
    assert [p.name for p in paths] == ["envelope.csv", "envelope_cells.csv", "envelope.png"]
    assert paths[2].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(pd.read_csv(paths[0])) == 4
    assert "envelope_speed" in env.to_text()


def test_errors_name_the_column():
    table = synthetic_table()
    with pytest.raises(SweepError, match="no column 'speed_mean'"):
        operability_envelope(table, TOL, speed="speed_mean")
    with pytest.raises(SweepError, match="tolerance"):
        operability_envelope(table, -1.0)
