"""One sweep run: crane overrides, wind template, controller lookup (mpc imported lazily)."""

import subprocess
import sys

import pytest

from crane_pin.exceptions import SweepError
from crane_pin.sweep.task import (
    build_crane,
    build_wind,
    check_runs,
    controller_factory,
    run_task,
)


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
    from mpc import make_controller  # passed in, as the CLI does

    row = run_task({"run_id": "x", "duration": 10.0, "controller": "lqr",
                    "wind": "const:{wind_speed}", "wind_speed": 10.0}, make_controller)
    assert row["status"] == "ok", row["error"]
    assert row["solves"] > 0 and row["sway_peak_rad"] >= 0
    bad = run_task({"run_id": "y", "duration": 1.0, "controller": "no-such-controller"},
                   make_controller)
    assert bad["status"] == "error" and "unknown controller" in bad["error"]
    alone = run_task({"run_id": "z", "duration": 1.0, "controller": "lqr"})
    assert alone["status"] == "error" and "needs a controller factory" in alone["error"]


def test_a_sweep_file_cannot_name_a_module_to_import():
    with pytest.raises(SweepError, match="cannot name a module"):
        controller_factory("os:system")
    row = run_task({"run_id": "x", "duration": 1.0, "controller": "os:getcwd"})
    assert row["status"] == "error" and "cannot name a module" in row["error"]


@pytest.mark.parametrize("params, pattern", [
    ({"durration": 5.0}, r"'durration'.*did you mean 'duration'"),
    ({"hook.mas": 1e4}, r"'hook.mas'.*did you mean 'hook.mass'"),
    ({"q0.rope_1_swayx": 0.1}, r"no joint 'rope_1_swayx'.*rope_1_sway_x"),
    ({"crane": "x.urdf", "rope.length": 20.0}, r"spec overrides need a shipped crane"),
    ({"controller": "lqr"}, r"controller 'lqr': unknown; choose one of mpc"),
    ({"controller": "os:system"}, r"cannot name a module"),
])
def test_a_design_is_checked_before_its_first_run(params, pattern):
    with pytest.raises(SweepError, match=pattern):
        check_runs([{"run_id": "a", "duration": 1.0, **params}], controllers=["mpc"])
    check_runs([{"run_id": "a", "wind": "const:{speed}", "speed": 3.0, "rope.length": 20.0,
                 "q0.rope_1_sway_x": 0.1, "role.hook": "hook", "controller": "mpc"}],
               controllers=["mpc"])
