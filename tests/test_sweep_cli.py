"""``crane-pin sweep`` and ``crane-pin envelope`` through typer's CliRunner."""

import pandas as pd
from typer.testing import CliRunner

import crane_pin.cli.sweep  # noqa: F401  (registers the commands)
from crane_pin.cli.app import app

SWEEP = """
name: cli
base: {crane: shipyard_gantry, duration: 3.0, controller: none,
       wind: "kaimal:{wind_speed}:ti=0.15:seed={seed}:duration=100"}
grid: {wind_speed: [3.0, 12.0], seed: {range: 2}}
envelope: {tolerance: 0.02, weibull: {k: 2.0, c: 6.0}}
"""


def test_sweep_then_envelope(tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(SWEEP)
    runner = CliRunner()
    out = tmp_path / "r.csv"
    res = runner.invoke(app, ["sweep", str(sweep), "-o", str(out), "--serial", "--max-runs", "3"])
    assert res.exit_code == 0, res.output
    assert "3 run(s) done (0 failed), 0 already" in res.output and "1 left" in res.output
    res = runner.invoke(app, ["sweep", str(sweep), "-o", str(out), "--serial"])
    assert "1 run(s) done" in res.output and "3 already" in res.output
    assert len(pd.read_csv(out)) == 4
    res = runner.invoke(app, ["envelope", str(out), "--sweep", str(sweep), "-o",
                              str(tmp_path / "env")])
    assert res.exit_code == 0, res.output
    assert "envelope_speed" in res.output and "Weibull climate k=2, c=6 m/s" in res.output
    assert (tmp_path / "env" / "envelope.png").is_file()
    summary = pd.read_csv(tmp_path / "env" / "envelope.csv")
    assert summary["n_runs"].tolist() == [4]


def test_user_errors_exit_2(tmp_path):
    runner = CliRunner()
    bad = tmp_path / "bad.yaml"
    bad.write_text("grid: {}\n")
    res = runner.invoke(app, ["sweep", str(bad), "--serial"])
    assert res.exit_code == 2 and "grid: must be a non-empty mapping" in res.output
    res = runner.invoke(app, ["envelope", str(tmp_path / "none.csv"), "--tolerance", "0.1"])
    assert res.exit_code == 2 and "no such results file" in res.output
    csv = tmp_path / "r.csv"
    csv.write_text("run_id,status,wind_speed,sway_peak_rad\na,ok,3,0.01\n")
    res = runner.invoke(app, ["envelope", str(csv)])
    assert res.exit_code == 2 and "--tolerance" in res.output
    res = runner.invoke(app, ["envelope", str(csv), "--tolerance", "0.1", "--weibull", "2"])
    assert res.exit_code == 2 and "K,C" in res.output
