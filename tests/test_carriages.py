"""Carriages: brakes hold in a storm, drives hold position, buffers stop a carriage at the rail
end, and a run that reaches a rail end or a speed limit says so."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import crane_pin.cli.simulate  # noqa: F401  (registers the command)
from crane_pin.cli.app import app
from crane_pin.dynamics.carriages import Carriages, carriage_events
from crane_pin.dynamics.constrained import dynamics_for
from crane_pin.exceptions import SimulationError
from crane_pin.model import load
from crane_pin.simulation import simulate

runner = CliRunner()


@pytest.fixture(scope="module")
def crane():
    return load("shipyard_gantry")


def test_braked_carriages_hold_in_20_m_s_wind(crane):
    wind = "const:20@45"
    braked = dynamics_for(crane, carriages="braked")
    traj = simulate(crane, wind=wind, duration=60.0, dynamics=braked)
    axes = crane.actuator_v_indices
    assert np.max(np.abs(traj.q[:, axes])) < 1e-3      # held to the millimetre
    # on average over the swing the brakes carry the whole drag (momentum balance)
    late = traj.t >= 20.0
    w = np.array([20.0, 20.0]) / np.sqrt(2)
    forces = np.array([braked.carriages.forces(q, v) for q, v in zip(traj.q[late],
                                                                      traj.v[late])])
    drag = np.array([braked.drag_forces(q, v, w).sum(axis=0)[:2]
                     for q, v in zip(traj.q[late], traj.v[late])])
    np.testing.assert_allclose(-forces.mean(axis=0), drag.mean(axis=0), rtol=0.05)
    assert carriage_events(crane, traj.t, traj.q, traj.v, traj.u, braked.carriages) == []
    free = simulate(crane, wind=wind, duration=60.0)
    assert np.max(np.abs(free.q[:, axes])) > 1.0        # without brakes the storm moves it


def test_buffers_stop_a_carriage_at_the_rail_end(crane):
    driven = dynamics_for(crane, carriages="driven")
    start = {"trolley_travel": 24.0}
    driven.carriages.engage(crane.q0 + np.eye(crane.nq)[crane.q_index("trolley_travel")] * 24)
    traj = simulate(crane, duration=20.0, q0=start, v0={"trolley_travel": 1.9}, dynamics=driven)
    i = crane.q_index("trolley_travel")
    assert 25.0 < traj.q[:, i].max() < 25.3          # into the buffer, about v/omega
    assert abs(traj.q[-1, i] - 24.0) < 0.5           # the drive pulls it back (load swinging)
    events = carriage_events(crane, traj.t, traj.q, traj.v, traj.u, driven.carriages)
    assert any("on its rail-end buffer" in e for e in events)
    assert any("exceeded its speed limit 0.6" in e for e in events)


def test_cli_says_so_and_records_the_brake_force(tmp_path):
    out = tmp_path / "run.csv"
    result = runner.invoke(app, ["simulate", "shipyard_gantry", "--wind", "const:20",
                                 "--duration", "10", "--carriages", "braked", "-o", str(out)])
    assert result.exit_code == 0, result.output
    frame = pd.read_csv(out)
    assert frame["carriage_force_gantry"].min() < -1e4   # the brake holds against the drag
    result = runner.invoke(app, ["simulate", "shipyard_gantry", "--duration", "5", "--q0",
                                 "trolley_travel=24.5", "--v0", "trolley_travel=1.9", "-o",
                                 str(out)])
    assert result.exit_code == 0, result.output
    assert "warning: trolley reached its travel limit [-25, 25] m" in result.output
    assert "past its rail end" in result.output
    for args, message in ((["--carriages", "parked"], "choose one of free, braked, driven"),
                          (["--carriages", "braked", "--controller", "lqr", "--target", "1,0"],
                           "the controller drives them")):
        result = runner.invoke(app, ["simulate", "shipyard_gantry", *args, "-o", str(out)])
        assert result.exit_code == 2 and message in result.output


def test_unknown_axis_is_an_error(crane):
    with pytest.raises(SimulationError, match="'hoist' is not a travel axis"):
        Carriages(crane, {"hoist": "braked"})
