"""Results files: Parquet with typed columns as well as CSV, resumable in both; a lock against
two sweeps on one file; damaged rows set aside on resume; a crashing run recorded, not fatal."""

import io
import os
import signal

import pandas as pd
import pytest

import crane_pin.sweep.runner as runner
from crane_pin.exceptions import SweepError
from crane_pin.sweep.design import RUN_ID, SweepSpec
from crane_pin.sweep.results import ResultsFile, read_results
from crane_pin.sweep.runner import TaskProcess, run_sweep

FIELDS = ["run_id", "wind_speed", "status", "error", "sway_peak_rad"]


def spec(n: int = 4) -> SweepSpec:
    return SweepSpec.from_dict({"base": {"duration": 0.5, "wind": "const:{wind_speed}"},
                                "grid": {"wind_speed": [float(v) for v in range(1, n + 1)]}})


def row(i: int, **extra) -> dict:
    return {RUN_ID: f"{i:016x}", "wind_speed": float(i), "status": "ok", "error": "",
            "sway_peak_rad": 0.01 * i, **extra}


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_both_formats_resume_without_duplicates(tmp_path, suffix):
    out = tmp_path / f"r{suffix}"
    first = run_sweep(spec(), out, serial=True, max_runs=2, progress=None, log=None)
    second = run_sweep(spec(), out, serial=True, progress=None, log=None)
    assert (first.ran, second.skipped, second.ran) == (2, 2, 2)
    table = read_results(out)
    assert len(table) == 4 and table[RUN_ID].is_unique and (table["status"] == "ok").all()
    if suffix == ".parquet":  # typed columns, not text
        assert table["wind_speed"].dtype == "float64"
        assert pd.api.types.is_string_dtype(table["status"])
        assert pd.api.types.is_float_dtype(table["sway_peak_rad"])


def test_parquet_column_mixing_numbers_and_text_is_stored_as_text(tmp_path):
    out = tmp_path / "m.parquet"
    with ResultsFile(out) as results:
        results.append(row(1, target_x=5.0))
        results.append(row(2, target_x="none"))
    assert read_results(out)["target_x"].tolist() == ["5.0", "none"]


def test_a_truncated_parquet_file_is_refused(tmp_path):
    out = tmp_path / "t.parquet"
    with ResultsFile(out) as results:
        results.append(row(1))
    out.write_bytes(out.read_bytes()[:-20])
    with pytest.raises(SweepError, match="not a readable Parquet file"):
        read_results(out)


def test_two_sweeps_cannot_write_one_results_file(tmp_path):
    out = tmp_path / "r.csv"
    with ResultsFile(out):
        with pytest.raises(SweepError, match="another sweep is writing"):
            ResultsFile(out)
    with ResultsFile(out):  # released on close
        pass


@pytest.mark.parametrize("damage", [
    b"0000000000000009,9.0,ok\n",                       # chopped
    b"0000000000000009,9.0,ok,,0.09,surplus\n",          # widened
    b"\x00\x00\x00\x00\x00\x00\x00\x00\n",              # NUL-filled (a crash on some file systems)
    b"0000000000000009,9.0,ok,\xff\xfe,0.09\n",          # not UTF-8
    b"0000000000000009,9.0,maybe,,0.09\n",               # no valid status
])
def test_damaged_rows_are_set_aside_with_a_warning(tmp_path, damage):
    out = tmp_path / "r.csv"
    with ResultsFile(out) as results:
        results.append(row(1))
        results.append(row(2))
    with out.open("ab") as fh:
        fh.write(damage)
    warn = io.StringIO()
    with ResultsFile(out, warn=warn) as results:
        assert results.completed_ids == {f"{1:016x}", f"{2:016x}"}
        results.append(row(3))
    assert "1 damaged row(s) set aside" in warn.getvalue()
    assert (tmp_path / "r.csv.rejected").read_bytes().startswith(damage[:4].replace(b"\xff", b""))
    table = read_results(out)
    assert table[RUN_ID].tolist() == [f"{i:016x}" for i in (1, 2, 3)]


def _crash_on_two(params, make_controller=None):
    if params["wind_speed"] == 2.0:
        os.kill(os.getpid(), signal.SIGSEGV)
    return {**params, "status": "ok", "error": "", "wall_time_s": 0.0}


@pytest.mark.slow
def test_a_run_that_kills_its_process_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "run_task", _crash_on_two)  # the forked child inherits it
    report = run_sweep(spec(3), tmp_path / "c.csv", serial=True, progress=None, log=None)
    assert (report.ran, report.failed) == (3, 1)
    table = read_results(tmp_path / "c.csv").set_index("wind_speed")
    assert table.loc[2.0, "status"] == "error" and "SIGSEGV" in table.loc[2.0, "error"]
    assert (table.loc[[1.0, 3.0], "status"] == "ok").all()


def test_task_process_stops_its_child(tmp_path):
    worker = TaskProcess()
    worker.run({RUN_ID: "a", "duration": 0.1})
    child = worker._proc
    worker.close()
    assert not child.is_alive()
