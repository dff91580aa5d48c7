"""``crane-pin study forecast``: the skill part on a short record, input errors, and the closed-loop
checks of issue 11 on the gusty record (upwind preview against the oracle and persistence,
realistic sensors against ideal, no fallbacks)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from forked import fork_map, idle_cores
from typer.testing import CliRunner

from crane_pin.cli.app import app
from crane_pin.model import load
from crane_pin.studies import forecast as study


def test_skill_part_writes_its_table_and_upwind_foresees_the_gust(tmp_path):
    res = CliRunner().invoke(app, ["study", "forecast", "--skip-closed-loop", "--forecasts",
                                   "persistence,upwind:150", "--skill-duration", "150",
                                   "--seeds", "101",
                                   "-o", str(tmp_path)])
    assert res.exit_code == 0, res.output
    for name in ("skill.csv", "skill.png", "forecast.md"):
        assert (tmp_path / name).is_file()
    rows = {(r["case"], r["forecast"]): r for r in csv.DictReader(open(tmp_path / "skill.csv"))}
    assert set(rows) == {(c, f) for c in ("turbulence", "gust")
                         for f in ("persistence", "upwind:150")}
    gust_p, gust_u = rows["gust", "persistence"], rows["gust", "upwind:150"]
    assert float(gust_p["rmse_0"]) == pytest.approx(0.0, abs=1e-9)  # persistence at lead 0
    # 150 m upwind at 11 m/s: 13.6 s of preview, so the gust is seen 5 and 10 s ahead (the
    # floor is the advection speed's estimate: a lead error of a few %)
    for lead in ("5", "10"):
        assert float(gust_u[f"rmse_{lead}"]) < 0.7 * float(gust_p[f"rmse_{lead}"])


@pytest.mark.parametrize("args, message", [
    (["--forecasts", "oracle"], "unknown forecaster 'oracle'"),
    (["--sensors", "perfect"], "--sensors 'perfect'"),
    (["--window", "80", "--duration", "60"], "--window 80.0 s is longer"),
    (["--scenarios", "storm"], "--scenarios: unknown ['storm']"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, message):
    res = CliRunner().invoke(app, ["study", "forecast", *args, "-o", str(tmp_path)])
    assert res.exit_code == 2
    assert message in res.output and len(res.output.strip().splitlines()) == 1


def test_closed_loop_on_the_gusty_record(unoptimised_nmpc_builds):
    """Issue 11's closed-loop checks: the block moved 15 m along the bridge, an unforecast 9 m/s
    gust on 11 m/s after the move; hook error RMS over the last 25 s of a 55 s run.

    The study's sparse HPIPM path compiles QP data no other test uses, at -O0 here (gcc 77 ->
    7-11 s CPU): it and the post step cost 0.23 + 0.36 ms CPU per call against 0.11 ms at -O2
    and 0.22 ms at -O1 (measured on the built libraries), nothing beside the 50 ms deadline,
    and the test checks the hook error and the fallbacks, not the speed."""
    from mpc import make_controller

    crane = load(study.CRANE)
    hook = crane.hook_position(crane.q0)
    scenario = study.Scenario("transport-in-gust", crane, study.gust_record(t0=30.0,
                              duration=90.0), hook[:2] + np.array([0.0, 15.0]), 55.0, dt=None,
                              window=25.0)
    cases = [("perfect", "ideal"), ("upwind:150", "ideal"), ("persistence", "ideal"),
             ("upwind:150", "realistic")]
    # the four runs are independent: two at a time in forked children where a core is idle
    # (with the 50 ms deadline on, never on a busy machine: idle_cores), after one build here
    # so that the children load its compiled functions, not build them twice on a cold cache
    make_controller("mpc", scenario.crane, scenario.target, forecast="perfect", sensors="ideal",
                    nmpc_options=dict(study.NMPC_OPTIONS))
    runs = dict(zip(cases, fork_map(lambda case: study.run_closed_loop(scenario, *case,
                                                                      make_controller),
                                    cases, workers=idle_cores())))
    err = {k: r["hook_error_rms_m"] for k, r in runs.items()}
    summary = {f"{f}/{s}": (round(e, 3), runs[f, s]["fallbacks"]) for (f, s), e in err.items()}
    assert err["upwind:150", "ideal"] <= 2.0 * err["perfect", "ideal"], summary
    assert err["upwind:150", "ideal"] <= 0.5 * err["persistence", "ideal"], summary
    assert err["upwind:150", "realistic"] <= 1.5 * err["upwind:150", "ideal"], summary
    assert all(r["fallbacks"] == 0 for r in runs.values()), summary
