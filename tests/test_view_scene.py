"""Scene, crane matching and animation keyframes against closed-form positions."""

import math

import numpy as np
import pytest
from meshcat import Visualizer

from crane_pin.exceptions import TrajectoryError
from crane_pin.model import load
from crane_pin.simulation import Trajectory, simulate
from crane_pin.view.match import crane_for
from crane_pin.view.playback import build_animation, frame_times
from crane_pin.view.replay_html import RecordingWindow
from crane_pin.view.scene import WIND_LENGTH_PER_MS, CraneScene, sample

ROPE = 25.0  # shipyard_gantry rope length [m] (crane_pin/data/specs/shipyard_gantry.yaml)


@pytest.fixture(scope="module")
def gantry():
    return load("shipyard_gantry")


@pytest.fixture(scope="module")
def run(gantry):
    return simulate(gantry, duration=2, q0={"rope_1_sway_x": 0.2})


def test_crane_inferred_from_csv_joint_names(run, tmp_path):
    traj = Trajectory.load(run.to_csv(tmp_path / "run.csv"))
    assert "crane" not in traj.info
    assert crane_for(traj).name == "shipyard_gantry"
    inteco = simulate(load("inteco_3d_crane"), duration=0.2)
    assert crane_for(Trajectory.load(inteco.to_csv(tmp_path / "i.csv"))).name == "inteco_3d_crane"


def test_trajectory_of_another_crane_is_rejected(run, tmp_path):
    path = run.to_csv(tmp_path / "run.csv")
    with pytest.raises(TrajectoryError, match=r"run\.csv.*inteco_3d_crane.*hoist"):
        crane_for(Trajectory.load(path), "inteco_3d_crane")
    renamed = tmp_path / "other.csv"
    renamed.write_text(path.read_text().replace("rope_1_sway_x", "boom_x"))
    with pytest.raises(TrajectoryError, match="no shipped crane"):
        crane_for(Trajectory.load(renamed))


def test_missing_file():
    with pytest.raises(TrajectoryError, match="no such trajectory file"):
        Trajectory.load("does/not/exist.csv")


def test_frame_times_cover_the_run_at_the_requested_speed():
    np.testing.assert_allclose(frame_times(0.0, 1.0, fps=4, speed=1), [0, .25, .5, .75, 1])
    np.testing.assert_allclose(frame_times(0.0, 1.0, fps=4, speed=2), [0, .5, 1])
    np.testing.assert_allclose(frame_times(0.0, 1.0, fps=2, speed=0.25), np.arange(9) / 8)
    with pytest.raises(TrajectoryError, match="speed"):
        frame_times(0.0, 1.0, speed=0)


def test_sample_interpolates_linearly(run):
    t = np.array([0.5 * (run.t[0] + run.t[1]), 1.95, 99.0])  # half-way between samples 0, 1
    q, hook, _ = sample(run, t)
    np.testing.assert_allclose(q[0], 0.5 * (run.q[0] + run.q[1]))
    np.testing.assert_allclose(hook[2], run.hook[-1])  # clamped at the end


def test_wind_arrow_length_and_direction(gantry, run):
    scene = CraneScene(Visualizer(window=RecordingWindow()), gantry, run)
    pose, scale = scene.wind_pose(np.zeros(3), np.array([3.0, 4.0]))
    assert scale[0] == pytest.approx(WIND_LENGTH_PER_MS * scene.size * 5.0)
    np.testing.assert_allclose(pose[:3, 0], [0.6, 0.8, 0.0], atol=1e-12)  # arrow axis ∥ wind
    _, calm = scene.wind_pose(np.zeros(3), np.zeros(2))
    assert max(calm) < 1e-6


def test_keyframes_put_the_hook_block_at_the_pendulum_position(gantry):
    theta = 0.2
    traj = simulate(gantry, duration=1, q0={"rope_1_sway_x": theta})
    scene = CraneScene(Visualizer(window=RecordingWindow()), gantry, traj).load()
    anim = build_animation(scene, fps=10)
    clips = {str(path.lower()): clip for path, clip in anim.clips.items()}
    hook = clips["/meshcat/crane_pin/crane/visuals/hook_0"].tracks["position"]
    assert len(hook.frames) == 11
    top = gantry.suspension_point(gantry.q0)
    # frame 0 is t = 0: rope at theta from vertical in the x–z plane, hook box at its end
    np.testing.assert_allclose(hook.values[0], top + ROPE * np.array(
        [math.sin(theta), 0.0, -math.cos(theta)]), atol=1e-9)
    assert "scale" in clips["/meshcat/crane_pin/wind"].tracks


def test_ghost_of_another_crane_is_checked(gantry, run):
    other = simulate(load("inteco_3d_crane"), duration=0.2)
    with pytest.raises(TrajectoryError, match="ghost trajectory"):
        CraneScene(Visualizer(window=RecordingWindow()), gantry, run, ghost=other)


def test_notebook_html_holds_plot_and_offline_viewer(run):
    from crane_pin.view.notebook import trajectory_html, trajectory_png

    assert trajectory_png(run)[:4] == b"\x89PNG"
    page = trajectory_html(run)
    assert page.startswith('<div><img src="data:image/png;base64,') and "<iframe srcdoc=" in page
    assert "MeshCat.Viewer" in page
