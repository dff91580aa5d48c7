"""``crane-pin study ropes`` end to end on a short run, and its equivalent-rope state reduction."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from typer.testing import CliRunner

import crane_pin.cli.study  # noqa: F401  (registers the command)
from crane_pin.cli.app import app
from crane_pin.dynamics.constrained import assemble, dynamics_for
from crane_pin.model import load
from crane_pin.studies.ropes import EquivalentRopeController


def test_study_cli_writes_table_and_plot(tmp_path):
    res = CliRunner().invoke(app, ["study", "ropes", "--speeds", "12", "--duration", "40",
                                   "--controllers", "none", "-o", str(tmp_path)])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader((tmp_path / "ropes.csv").open()))
    assert [r["case"] for r in rows] == ["1 rope", "2 ropes parallel", "2 ropes inclined",
                                         "4 ropes parallel", "4 ropes inclined"]
    assert float(rows[0]["twist_rms_deg"]) == 0.0          # one rope: no twist freedom
    assert all(float(r["min_tension_ratio"]) > 0 for r in rows[1:])   # no rope pushes
    assert (tmp_path / "ropes.png").stat().st_size > 0
    assert "| 4 ropes inclined | 12 | none |" in (tmp_path / "ropes.md").read_text()


def test_study_cli_rejects_bad_speeds(tmp_path):
    res = CliRunner().invoke(app, ["study", "ropes", "--speeds", "fast", "-o", str(tmp_path)])
    assert res.exit_code == 2 and "--speeds" in res.output


def test_equivalent_rope_state_of_a_displaced_block():
    plant, single = load("shipyard_gantry_4rope"), load("shipyard_gantry")
    dyn = dynamics_for(plant)
    q = plant.q0.copy()
    q[plant.q_index("block_x")], q[plant.q_index("block_y")] = 0.6, -0.4
    q[plant.q_index("trolley_travel")] = 3.0
    q = assemble(dyn, q, fixed=("block_x", "block_y"))
    qm, vm = EquivalentRopeController(None, plant, single).reduce(q, np.zeros(plant.nv))
    # The single rope from the trolley centre must point at the hook: same sway angles.
    np.testing.assert_allclose(single.sway_angles(qm), plant.sway_angles(q), atol=1e-12)
    assert qm[single.q_index("trolley_travel")] == 3.0
    np.testing.assert_allclose(vm, 0.0, atol=1e-12)
    assert qm[single.q_index("rope_1_sway_x")] == pytest.approx(math.atan2(0.6, 25.0), abs=0.01)


def test_equivalent_rope_rates_are_the_derivatives_of_its_angles():
    from crane_pin.simulation import simulate
    from crane_pin.wind.constant import ConstantWind

    plant, single = load("shipyard_gantry_4rope"), load("shipyard_gantry")
    traj = simulate(plant, wind=ConstantWind(15.0, 45.0), duration=20.0, dt=0.02)
    eq = EquivalentRopeController(None, plant, single)
    reduced = [eq.reduce(q, v) for q, v in zip(traj.q, traj.v)]
    angles = np.array([r[0][2:] for r in reduced])
    rates = np.array([r[1][2:] for r in reduced])
    numeric = np.gradient(angles, traj.t, axis=0)
    assert np.abs(rates).max() > 1e-3                       # the block does swing
    np.testing.assert_allclose(rates[5:-5], numeric[5:-5], atol=1e-5)


def test_study_cli_reports_only_the_bad_field(tmp_path):
    res = CliRunner().invoke(app, ["study", "ropes", "--duration", "nan", "-o", str(tmp_path)])
    assert res.exit_code == 2 and "--duration" in res.output and "nan" in res.output
    assert "--speeds" not in res.output
    res = CliRunner().invoke(app, ["study", "ropes", "--speeds", "10,nan", "-o", str(tmp_path)])
    assert res.exit_code == 2 and "--speeds" in res.output and "--duration" not in res.output


class _Hold:
    """Zero-force controller that counts its resets (the study must reuse, not rebuild)."""

    control_dt = 0.5

    def __init__(self, crane, target):
        self.crane, self.target, self.resets = crane, target, 0

    def reset(self, crane, wind):
        self.resets += 1

    def __call__(self, t, q, v, wind):
        return np.zeros(len(self.crane.actuators))


def test_study_builds_each_controller_once_and_resets_it_per_run():
    from crane_pin.studies.ropes import rope_study

    built = []

    def factory(name, crane, target):
        built.append((name, crane.name, target, _Hold(crane, target)))
        return built[-1][-1]

    # what is counted happens as a run starts (the build, simulate's reset, the row): 1 s, two
    # control periods of _Hold, decides it as 4 s did (7.2 -> 2.9 s CPU)
    rows = rope_study(speeds=(12.0, 16.0), duration=1.0, controllers=("none", "hold"),
                      controller_factory=factory)
    assert len(rows) == 5 * 2 * 2
    # Every case hangs its hook under the trolley at the origin: one target, one controller.
    assert [b[:3] for b in built] == [("hold", "shipyard_gantry", (0.0, 0.0))]
    assert built[0][3].resets == 5 * 2                       # once per run it served
    assert [r["controller"] for r in rows[:2]] == ["none", "hold"]


def test_study_without_a_factory_runs_only_uncontrolled_cases():
    from crane_pin.exceptions import SimulationError
    from crane_pin.studies.ropes import rope_study

    with pytest.raises(SimulationError, match=r"\['mpc'\] need a controller_factory"):
        rope_study(speeds=(12.0,), duration=4.0, controllers=("none", "mpc"))


def test_a_reset_mpc_repeats_the_run_of_a_fresh_one():
    # The study reuses one CraneMPC for all runs: after reset(crane, wind) (simulate calls it)
    # a controller that has already run in another wind must act as a new one.
    from crane_pin.simulation import simulate
    from crane_pin.wind.turbulence import TurbulentWind
    from mpc import make_controller

    single = load("shipyard_gantry")
    winds = [TurbulentWind(s, 0.15, seed=s, duration=600.0, dt=0.1, z=25.0, direction_deg=45.0)
             for s in (10, 15)]
    # no deadline: under machine load a late (rejected) solve would make the runs differ by
    # timing; what must repeat is the state a reset clears (the backup QP's osqp memory was not)
    reused = make_controller("mpc", single, (0.0, 0.0), max_wall_ms=math.inf)
    simulate(single, controller=reused, wind=winds[0], duration=6.0)
    again = simulate(single, controller=reused, wind=winds[1], duration=6.0)
    fresh = simulate(single, controller=make_controller("mpc", single, (0.0, 0.0),
                                                        max_wall_ms=math.inf),
                     wind=winds[1], duration=6.0)
    assert np.abs(fresh.u).max() > 1e3                       # the MPC does act
    np.testing.assert_allclose(again.u, fresh.u, rtol=0, atol=1e-9 * single.force_limits.max())
    assert again.info["controller_stats"]["solves"] == fresh.info["controller_stats"]["solves"]
