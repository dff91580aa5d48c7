"""Sweep runner: dask equals serial, interrupt + resume completes without duplicates, failed runs
are recorded and never stop the others, a half-written last line is repaired."""

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from crane_pin.exceptions import SweepError
from crane_pin.sweep.design import RUN_ID, SweepSpec
from crane_pin.sweep.results import ResultsFile, read_results
from crane_pin.sweep.runner import run_sweep

TIMING = ["wall_time_s", "real_time_factor"]
WIND = "kaimal:{wind_speed}:ti=0.15:seed={seed}:duration=100"


def tiny_sweep(duration: float = 4.0) -> SweepSpec:
    # wind_speed -1 is rejected by the wind parser: those runs must fail and be recorded
    return SweepSpec.from_dict({"name": "tiny", "base": {
        "crane": "shipyard_gantry", "duration": duration, "wind": WIND, "controller": "none"},
        "grid": {"wind_speed": [-1.0, 4.0, 9.0], "seed": {"range": 2},
                 "rope.length": [15.0, 25.0]}})


def comparable(path: Path) -> pd.DataFrame:
    table = read_results(path).drop(columns=TIMING)
    return table.sort_values(RUN_ID).reset_index(drop=True)[sorted(table.columns)]


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as c:
        yield c


def test_dask_rows_equal_serial_rows_and_failures_are_recorded(tmp_path, client):
    spec = tiny_sweep()
    serial = run_sweep(spec, tmp_path / "serial.csv", serial=True, progress=None)
    parallel = run_sweep(spec, tmp_path / "dask.csv", client=client, progress=None)
    assert serial.ran == parallel.ran == 12 and serial.failed == parallel.failed == 4
    a, b = comparable(tmp_path / "serial.csv"), comparable(tmp_path / "dask.csv")
    pd.testing.assert_frame_equal(a, b)
    failed = a[a["status"] == "error"]
    assert (failed["wind_speed"] == -1.0).all() and len(failed) == 4
    assert failed["error"].str.contains("WindSpecError.*must be > 0").all()
    ok = a[a["status"] == "ok"]
    assert len(ok) == 8 and (ok["sway_peak_rad"] > 0).all()
    # stronger wind, larger mean sway (drag ~ V²): an independent sanity check of the rows
    by_speed = ok.groupby("wind_speed")["sway_rms_rad"].mean()
    assert by_speed[9.0] > 2 * by_speed[4.0]


def test_resume_after_partial_sweep_has_no_duplicates(tmp_path, client):
    spec, out = tiny_sweep(), tmp_path / "r.csv"
    first = run_sweep(spec, out, client=client, max_runs=7, progress=None)
    assert (first.ran, first.skipped, first.complete) == (7, 0, False)
    second = run_sweep(spec, out, client=client, progress=None)
    assert (second.ran, second.skipped, second.complete) == (5, 7, True)
    third = run_sweep(spec, out, serial=True, progress=None)
    assert third.ran == 0 and third.skipped == 12
    table = read_results(out)
    assert len(table) == 12 and table[RUN_ID].is_unique
    assert set(table[RUN_ID]) == {r[RUN_ID] for r in spec.runs()}
    full = tmp_path / "full.csv"
    run_sweep(spec, full, serial=True, progress=None)
    pd.testing.assert_frame_equal(comparable(out), comparable(full))


_KILLED_RUN = """
import sys
from crane_pin.sweep.design import SweepSpec
from crane_pin.sweep.runner import run_sweep
spec = SweepSpec.from_dict({{"base": {{"crane": "shipyard_gantry", "duration": 60.0,
    "wind": "{wind}"}}, "grid": {{"wind_speed": [3.0, 6.0], "seed": {{"range": 4}}}}}})
run_sweep(spec, sys.argv[1], serial=True, progress=None)
"""


def test_killed_sweep_resumes_to_completion(tmp_path):
    out = tmp_path / "killed.csv"
    script = _KILLED_RUN.format(wind=WIND)
    proc = subprocess.Popen([sys.executable, "-c", script, str(out)])
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait for the header and two rows
            if out.exists() and out.read_text().count("\n") >= 3:
                break
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    written = out.read_text().count("\n") - 1
    assert 2 <= written < 8, "the sweep should have been killed part-way"
    spec = SweepSpec.from_dict({"base": {"crane": "shipyard_gantry", "duration": 60.0,
                                         "wind": WIND},
                                "grid": {"wind_speed": [3.0, 6.0], "seed": {"range": 4}}})
    report = run_sweep(spec, out, serial=True, progress=None)
    assert report.skipped == written and report.ran == 8 - written
    table = read_results(out)
    assert len(table) == 8 and table[RUN_ID].is_unique and (table["status"] == "ok").all()


def test_half_written_last_line_is_cut_and_rerun(tmp_path):
    spec, out = tiny_sweep(duration=2.0), tmp_path / "cut.csv"
    run_sweep(spec, out, serial=True, max_runs=4, progress=None)
    with out.open("a") as fh:
        fh.write("deadbeef00000000,shipyard_gan")  # a kill in the middle of a row
    with ResultsFile(out, warn=None) as results:  # holds the lock until closed
        assert len(results) == 4
    report = run_sweep(spec, out, serial=True, progress=None)
    assert report.ran == 8 and len(read_results(out)) == 12


def test_progress_bar_and_errors(tmp_path):
    stream = io.StringIO()
    run_sweep(tiny_sweep(duration=1.0), tmp_path / "p.csv", serial=True, progress=stream,
              max_runs=3)
    lines = stream.getvalue().splitlines()
    assert lines[-1].startswith("sweep [") and "3/3" in lines[-1] and "failed 3" in lines[-1]
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(SweepError, match="no 'run_id' column"):
        run_sweep(tiny_sweep(), other, serial=True, progress=None)
    with pytest.raises(SweepError, match="use a .csv or .parquet name"):
        run_sweep(tiny_sweep(), tmp_path / "r.xlsx", serial=True, progress=None)
