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
