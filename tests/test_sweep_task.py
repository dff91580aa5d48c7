"""One sweep run: crane overrides, wind template, controller lookup (mpc imported lazily)."""

import subprocess
import sys

import pytest

from crane_pin.exceptions import SweepError
from crane_pin.sweep.task import build_crane, build_wind, controller_factory, run_task


def test_spec_overrides_build_the_configured_crane():
    crane = build_crane({"crane": "shipyard_gantry", "rope.length": 15.0, "hook.mass": 1e4})
    assert crane.rope_length(crane.q0) == pytest.approx(15.0, rel=1e-9)
    assert build_crane({"crane": "shipyard_gantry", "rope.length": 15.0,
                        "hook.mass": 1e4}) is crane  # cached per process
    chain = build_crane({"crane": "shipyard_gantry", "rope.n_links": 3})
    assert len(chain.roles.rope_joints) == 6
    with pytest.raises(SweepError, match="no spec field 'colour'"):
        build_crane({"rope.colour": 1})


def test_wind_template_is_filled_from_the_parameters():
    wind = build_wind({"wind": "const:{wind_speed}@{dir}", "wind_speed": 7.0, "dir": 90})
    assert wind.velocity(0.0) == pytest.approx([0.0, 7.0], abs=1e-12)
    assert build_wind({"wind": "none"}) is None
    with pytest.raises(SweepError, match="no run parameter 'seed'"):
        build_wind({"wind": "kaimal:5:seed={seed}"})


def test_physics_core_does_not_import_mpc():
    code = "import sys, crane_pin.sweep, crane_pin.cli.sweep; print('mpc' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    assert controller_factory("none") is None


def test_a_controller_from_mpc_runs_and_reports_its_statistics():
    row = run_task({"run_id": "x", "duration": 10.0, "controller": "lqr",
                    "wind": "const:{wind_speed}", "wind_speed": 10.0})
    assert row["status"] == "ok", row["error"]
    assert row["solves"] > 0 and row["sway_peak_rad"] >= 0
    bad = run_task({"run_id": "y", "duration": 1.0, "controller": "no-such-controller"})
    assert bad["status"] == "error" and "unknown controller" in bad["error"]
