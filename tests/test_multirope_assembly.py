"""Multi-rope starts: ``q0``/``v0`` are put on the rope loops before the run (assembly).

Before assembly, ``q0={"block_x": 0.5}`` on the 4-rope block started with the ropes detached by
0.5 m, the Baumgarte terms snapped them shut and the passive crane gained 1077 J. Assembled, a
frictionless crane in vacuum keeps its energy to the integrator's tolerance.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import crane_pin.cli.simulate  # noqa: F401  (registers the command)
from crane_pin.cli.app import app
from crane_pin.dynamics.constrained import assemble_state, dynamics_for
from crane_pin.exceptions import AssemblyError
from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.simulation.simulate import assembled_start


@pytest.mark.parametrize("name, q0", [("shipyard_gantry_4rope", {"block_x": 0.5}),
                                      ("shipyard_gantry_2rope", {"block_yaw": 0.2})])
def test_assembled_start_conserves_energy(name, q0):
    crane = load(name)
    crane.model.damping[:] = 0.0
    crane.model.friction[:] = 0.0
    dyn = dynamics_for(crane, rho=0.0)  # no air: nothing dissipates
    traj = simulate(crane, duration=20.0, q0=q0, dynamics=dyn)
    swing = traj.energy[0] - crane.energy(crane.q0, np.zeros(crane.nv))
    assert swing > 100.0  # the start does swing
    # the given coordinate is kept, the loops are closed from the first sample on
    (joint, value), = q0.items()
    assert traj.q[0, crane.q_index(joint)] == value
    assert dyn.constraint_gaps(traj.q[0]).max() < 1e-10
    assert np.max(np.abs(traj.energy - traj.energy[0])) < 1e-6 * swing


def test_velocities_projected_onto_the_loops():
    crane = load("shipyard_gantry_4rope")
    start = assemble_state(crane, crane.q0.copy(), np.eye(crane.nv)[crane.v_index("block_x")],
                           given_q=(), given_v=("block_x",))
    assert start.v[crane.v_index("block_x")] == 1.0
    assert start.velocity_residual < 1e-12
    # parallel ropes: the block translates, every rope swings at v / l about its sheave
    rates = start.v[[crane.v_index(f"rope_{i}_sway_x") for i in range(1, 5)]]
    np.testing.assert_allclose(rates, rates[0], rtol=1e-9)


def test_a_start_that_cannot_close_is_refused():
    crane = load("shipyard_gantry_4rope")
    with pytest.raises(AssemblyError, match=r"do not close .*\(block_z\) held: smallest gap 10 m"
                                            ".*nearest closed configuration has block_z -10"):
        assembled_start(crane, {"block_z": -10.0}, None)
    runner = CliRunner()
    result = runner.invoke(app, ["simulate", "shipyard_gantry_4rope", "--q0", "block_z=-10",
                                 "--duration", "1", "-o", "never.csv"])
    assert result.exit_code == 2 and "do not close" in result.output


def test_cli_reports_the_residual(tmp_path):
    runner = CliRunner()
    result = runner.invoke(app, ["simulate", "shipyard_gantry_2rope", "--q0", "block_x=0.5",
                                 "--duration", "1", "-o", str(tmp_path / "r.csv")])
    assert result.exit_code == 0, result.output
    assert "assembled the start onto the rope loops: gap 0.5 m ->" in result.output


def test_stats_and_sweeps_on_a_displaced_multi_rope_start(tmp_path):
    runner = CliRunner()
    stats = tmp_path / "stats.json"
    result = runner.invoke(app, ["simulate", "shipyard_gantry_4rope", "--q0", "block_x=0.3",
                                 "--duration", "2", "--stats", str(stats), "-o",
                                 str(tmp_path / "r.csv")])
    assert result.exit_code == 0, result.output
    assert json.loads(stats.read_text())["sway_raw_peak_rad"] > 0.01
    import crane_pin.cli.sweep  # noqa: F401  (registers the command)

    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: ropes\nbase: {crane: shipyard_gantry_4rope, duration: 2.0, "
                     "controller: none, q0.block_x: 0.3, wind: 'const:{wind_speed}'}\n"
                     "grid: {wind_speed: [5.0]}\n")
    out = tmp_path / "rows.csv"
    result = runner.invoke(app, ["sweep", str(sweep), "-o", str(out), "--serial"])
    assert result.exit_code == 0 and "1 run(s) done (0 failed)" in result.output, result.output
