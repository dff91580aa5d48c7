"""Closed-loop metrics: the quasi-static drag angle against the nonlinear equilibrium."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from crane_pin.analysis import equilibrium
from crane_pin.cli import app
from crane_pin.model import load
from crane_pin.simulation.metrics import drag_equilibrium_gain, format_table


@pytest.mark.parametrize("speed, direction", [(8.0, 0.0), (15.0, 90.0), (22.0, 30.0)])
def test_quasi_static_angle_equals_the_solved_equilibrium(speed, direction):
    """``atan(k|w|w)`` (rigid-pendulum moment balance) against :func:`equilibrium`, which solves
    the full nonlinear model for zero acceleration; exact for a straight one-link rope."""
    crane = load("shipyard_gantry")
    k = drag_equilibrium_gain(crane)
    w = (speed * math.cos(math.radians(direction)), speed * math.sin(math.radians(direction)))
    eq = equilibrium(crane, wind=w)
    hook = eq.hook - crane.suspension_point(eq.q)
    # The drag on the still hook acts along the wind: the rope leans along it by θ, where
    # tan θ = k |w|² (the plane angles follow from the lean's direction).
    lean = math.atan2(math.hypot(hook[0], hook[1]), -hook[2])
    assert lean == pytest.approx(math.atan(k * speed**2), rel=1e-6)


@pytest.fixture(scope="module")
def held_in_wind(tmp_path_factory):
    """``crane-pin simulate`` with braked travel axes in a steady wind, started in the drag
    equilibrium and (the default) from the URDF's straight-down start."""
    out = tmp_path_factory.mktemp("eq")
    runner = CliRunner()
    args = ["simulate", "shipyard_gantry", "--wind", "const:12@30", "--carriages", "braked",
            "--duration", "3", "-o", str(out / "run.csv"), "--stats", str(out / "stats.json")]
    runs = {"equilibrium": runner.invoke(app, [*args, "--start", "equilibrium"])}
    stats_eq = json.loads((out / "stats.json").read_text())
    runs["urdf"] = runner.invoke(app, args)
    return runs, stats_eq, json.loads((out / "stats.json").read_text())


def test_a_run_started_in_equilibrium_stays_still(held_in_wind):
    runs, eq, urdf = held_in_wind
    assert all(r.exit_code == 0 for r in runs.values()), [r.output for r in runs.values()]
    crane = load("shipyard_gantry")
    w = 12.0 * np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    lean = float(np.hypot(*equilibrium(crane, wind=w).sway))
    # in equilibrium: it hangs at the drag angle and does not swing about it
    assert eq["sway_about_equilibrium_peak_rad"] < 1e-4
    assert eq["sway_angle_peak_rad"] == pytest.approx(lean, rel=1e-3)
    # from the URDF start (straight down) the wind sets it swinging by the drag angle
    assert urdf["sway_about_equilibrium_peak_rad"] > 0.9 * lean
    assert "about the drag equilibrium" in runs["equilibrium"].output


def test_stats_keys_name_what_they_measure(held_in_wind):
    _, _, stats = held_in_wind  # the URDF start: it swings
    # old keys stay and mean what they meant in --stats: sway about the drag equilibrium
    assert stats["sway_peak_rad"] == stats["sway_about_equilibrium_peak_rad"]
    assert stats["sway_rms_rad"] == stats["sway_about_equilibrium_rms_rad"]
    assert stats["residual_sway_rad"] == stats["residual_sway_about_equilibrium_rad"]
    assert stats["sway_raw_peak_rad"] == stats["sway_angle_peak_rad"]
    assert stats["sway_angle_peak_rad"] > stats["sway_about_equilibrium_peak_rad"]


def test_equilibrium_start_is_refused_with_a_rope_angle_in_q0(tmp_path):
    r = CliRunner().invoke(app, ["simulate", "shipyard_gantry", "--start", "equilibrium",
                                 "--q0", "rope_1_sway_x=0.1", "-o", str(tmp_path / "r.csv")])
    assert r.exit_code == 2 and "--start equilibrium solves the rope angles" in r.output


def test_the_table_says_which_sway_it_shows(held_in_wind):
    _, eq, urdf = held_in_wind
    table = format_table([eq, urdf]).splitlines()
    assert f"{1e3 * urdf['sway_about_equilibrium_peak_rad']:.1f}" in table[3]
    assert "about the drag equilibrium" in table[-1]


#: Every key of the ``--stats`` JSON, in its order (the old alias names included).
STATS_KEYS = ["controller", "solve_time_ms", "solves", "fallbacks", "late_solves",
              "backup_qp_calls", "constraint_violations", "violations", "sway_peak_rad",
              "sway_rms_rad", "residual_sway_rad", "hook_error_rms_m", "hook_error_max_m",
              "arrival_time_s", "window_start_s", "sway_raw_peak_rad", "sway_raw_rms_rad",
              "residual_sway_raw_rad", "drag_angle_mean_rad", "tolerance_m",
              "sway_about_equilibrium_peak_rad", "sway_about_equilibrium_rms_rad",
              "residual_sway_about_equilibrium_rad", "sway_angle_peak_rad", "sway_angle_rms_rad",
              "residual_sway_about_mean_rad"]


def test_closed_loop_stats_are_typed_and_keep_the_json_keys():
    from crane_pin.exceptions import ControllerError
    from crane_pin.simulation import simulate
    from crane_pin.simulation.metrics import (
        ClosedLoopStats,
        ControllerSummary,
        closed_loop_metrics,
        closed_loop_stats,
    )

    crane = load("shipyard_gantry")
    traj = simulate(crane, None, "const:8", duration=1.0)
    stats = closed_loop_metrics(traj, crane, [0.0, 0.0])
    assert isinstance(stats, ClosedLoopStats) and stats.summary is None
    data = closed_loop_stats(traj, crane, [0.0, 0.0])
    assert list(data) == STATS_KEYS and data == stats.to_dict()
    assert data["sway_peak_rad"] == stats.sway_about_equilibrium_peak_rad > 0
    assert data["sway_raw_peak_rad"] == stats.sway_angle_peak_rad
    assert data["solves"] == 0 and data["solve_time_ms"] == {"median": 0.0, "p99": 0.0,
                                                              "max": 0.0}
    mpc_like = {"controller": "mpc", "solves": 40, "fallbacks": 3,
                "solve_time_ms": {"median": 2.0, "p99": 5.0, "max": 9.0},
                "solve_cpu_ms": {"median": 1.0, "p99": 4.0, "max": 8.0}, "late": 2,
                "backup_qp_calls": 1, "max_wall_ms": 25.0, "records": [{"k": 0}]}
    summary = ControllerSummary.from_dict(mpc_like)
    assert (summary.solves, summary.fallbacks, summary.late, summary.backup_qp_calls) == (
        40, 3, 2, 1)
    assert summary.solve_time_ms.p99 == 5.0 and summary.extra["max_wall_ms"] == 25.0
    assert list(summary.to_dict().items()) == list(mpc_like.items())  # the JSON round-trips
    traj.info["controller_stats"] = mpc_like
    data = closed_loop_stats(traj, crane, [0.0, 0.0])
    assert list(data) == STATS_KEYS
    assert (data["controller"], data["solves"], data["fallbacks"], data["late_solves"],
            data["backup_qp_calls"]) == ("mpc", 40, 3, 2, 1)
    assert data["solve_time_ms"] == mpc_like["solve_time_ms"]
    # a baseline has no deadline and no QP: none late, no backup calls
    traj.info["controller_stats"] = {"controller": "lqr", "solves": 20, "fallbacks": 0}
    data = closed_loop_stats(traj, crane, [0.0, 0.0])
    assert (data["late_solves"], data["backup_qp_calls"]) == (0, 0)
    # a malformed summary is an error naming the key, not a silent 0
    for bad, key in (({"controller": "x"}, "'solves'"),
                     ({"controller": "x", "solves": "3"}, "'solves'"),
                     ({"controller": "x", "solves": 3, "fallbacks": -1}, "'fallbacks'"),
                     ({"controller": "x", "solves": 3, "solve_time_ms": {"median": 1}},
                      "solve_time_ms.p99")):
        traj.info["controller_stats"] = bad
        with pytest.raises(ControllerError, match=key):
            closed_loop_metrics(traj, crane, [0.0, 0.0])


def test_a_scenario_starts_in_its_drag_equilibrium_and_runs_a_controller():
    from crane_pin.exceptions import ControllerError
    from crane_pin.simulation.controller import ConstantForce
    from crane_pin.simulation.scenario import Scenario
    from crane_pin.wind import ConstantWind

    crane = load("shipyard_gantry")
    sc = Scenario("hold", crane, ConstantWind(12.0, 90.0), np.zeros(2), 1.0)
    start = sc.initial_state()
    eq = equilibrium(crane, wind=(0.0, 12.0))
    assert start["rope_1_sway_y"] == pytest.approx(eq.q[crane.q_index(
        crane.model.getJointId("rope_1_sway_y"))], abs=1e-12) and start["rope_1_sway_y"] > 0.02
    with pytest.raises(ControllerError, match="controller factory"):
        sc.run("lqr")
    hold = ConstantForce(np.zeros(len(crane.actuators)))
    built = []

    def factory(name, crane_, target, forecast, **kw):
        built.append((name, forecast, kw))
        return hold

    sc.controllers = factory
    traj, stats = sc.run("mpc", forecast="persistence", horizon=3)
    assert built == [("mpc", "persistence", {"horizon": 3})]
    assert stats["controller"] == "mpc[persistence]" and list(stats) == STATS_KEYS
    assert traj.duration == pytest.approx(1.0)
    # started in the drag equilibrium: the hook barely swings about it
    assert stats["sway_about_equilibrium_peak_rad"] < 0.1 * stats["sway_angle_peak_rad"]
