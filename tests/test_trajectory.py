"""Trajectory: CSV/npz round trips, the column layout, metrics, and unreadable files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crane_pin.exceptions import TrajectoryError
from crane_pin.model import load
from crane_pin.simulation import ConstantForce, Trajectory, simulate
from crane_pin.wind.constant import ConstantWind


@pytest.fixture(scope="module")
def run():
    crane = load("shipyard_gantry")
    traj = simulate(crane, controller=ConstantForce([2e4, -1e4]), wind=ConstantWind(8.0, 120.0),
                    duration=3.0, q0={"rope_1_sway_x": 0.05})
    return crane, traj


def _assert_same(a: Trajectory, b: Trajectory) -> None:
    for name in ("t", "q", "v", "u", "wind", "hook", "sway", "energy"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.joint_names == b.joint_names and a.actuators == b.actuators


def test_columns(run):
    _, traj = run
    joints = ["gantry_travel", "trolley_travel", "rope_1_sway_x", "rope_1_sway_y"]
    assert traj.columns == (["t", "hook_x", "hook_y", "hook_z", "sway_x", "sway_y", "energy",
                             "wind_x", "wind_y"] + [f"q_{j}" for j in joints]
                            + [f"v_{j}" for j in joints] + ["u_gantry", "u_trolley"])
    assert traj.table().shape == (len(traj), len(traj.columns))


def test_recorded_columns_mean_what_they_say(run):
    crane, traj = run
    k = len(traj) // 2
    np.testing.assert_allclose(traj.hook[k], crane.hook_position(traj.q[k]), atol=1e-12)
    speed_dir = math.radians(120.0)
    np.testing.assert_allclose(traj.wind, np.tile([8 * math.cos(speed_dir),
                                                   8 * math.sin(speed_dir)], (len(traj), 1)))
    np.testing.assert_array_equal(traj.u[:-1], np.tile([2e4, -1e4], (len(traj) - 1, 1)))
    # sway_x = atan2(Δx, −Δz) about the suspension point
    d = traj.hook[k] - crane.suspension_point(traj.q[k])
    assert traj.sway[k, 0] == pytest.approx(math.atan2(d[0], -d[2]), abs=1e-14)
    assert traj.t[1] - traj.t[0] == pytest.approx(traj.info["dt"])


def test_csv_round_trip_is_exact(run, tmp_path):
    _, traj = run
    path = traj.save(tmp_path / "run.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header == traj.columns
    back = Trajectory.load(path)
    _assert_same(traj, back)
    assert back.info["source"] == str(path)


def test_npz_round_trip_keeps_info(run, tmp_path):
    _, traj = run
    back = Trajectory.load(traj.save(tmp_path / "run.npz"))
    _assert_same(traj, back)
    assert back.info["crane"] == "shipyard_gantry"
    assert back.info["dt"] == traj.info["dt"]


def _synthetic(sway_x: np.ndarray, t: np.ndarray) -> Trajectory:
    n = len(t)
    sway = np.column_stack([sway_x, np.zeros(n)])
    return Trajectory(t=t, q=np.zeros((n, 1)), v=np.zeros((n, 1)), u=np.zeros((n, 0)),
                      wind=np.zeros((n, 2)), hook=np.zeros((n, 3)), sway=sway,
                      energy=np.ones(n), joint_names=["j"], actuators=[])


def test_metrics_of_a_known_signal():
    """θ(t) = 0.1 + 0.02 e^{−t/5} sin(2πt): peak, RMS, residual and settling have closed forms."""
    t = np.linspace(0.0, 40.3, 40301)  # ends at a crest, not a zero of the sine
    theta = 0.1 + 0.02 * np.exp(-t / 5) * np.sin(2 * np.pi * t)
    traj = _synthetic(theta, t)
    assert traj.sway_peak() == pytest.approx(theta.max())
    assert traj.sway_rms() == pytest.approx(math.sqrt(np.mean(theta**2)))
    ref = np.full((len(t), 2), [0.1, 0.0])
    # |θ − 0.1| ≤ 0.02 e^{−t/5}: below 1e-3 from t = 5 ln 20 = 14.98 s on
    assert traj.settling_time(1e-3, ref) == pytest.approx(5 * math.log(20), abs=0.3)
    assert traj.residual_sway(20.0, ref) == pytest.approx(0.02 * math.exp(-4), rel=0.05)
    assert traj.settling_time(1e-9, ref) == math.inf  # needs t > 5 ln(2e7) = 84 s > 40 s


def test_metrics_name_the_raw_angle_and_the_sway_about_equilibrium_apart():
    """A rope hanging at 0.1 rad in the wind and swinging ±0.02 rad about it: the raw angle peaks
    at 0.12 rad, the sway about the equilibrium at 0.02 rad; each name means one of them."""
    t = np.linspace(0.0, 10.0, 10001)
    theta = 0.1 + 0.02 * np.cos(2 * np.pi * t)
    traj = _synthetic(theta, t)
    equilibrium = np.column_stack([np.full(len(t), 0.1), np.zeros(len(t))])
    m = traj.metrics(5.0, equilibrium=equilibrium)
    assert m["sway_angle_peak_rad"] == pytest.approx(0.12)
    assert m["sway_angle_rms_rad"] == pytest.approx(math.sqrt(0.1**2 + 0.02**2 / 2), rel=1e-4)
    assert m["sway_about_equilibrium_peak_rad"] == pytest.approx(0.02)
    assert m["sway_about_equilibrium_rms_rad"] == pytest.approx(0.02 / math.sqrt(2), rel=1e-3)
    assert m["residual_sway_about_equilibrium_rad"] == pytest.approx(0.02)
    assert m["residual_sway_about_mean_rad"] == pytest.approx(0.02, rel=1e-3)
    # the old keys keep their meaning: here the raw angle (and the residual about the mean)
    assert (m["sway_peak_rad"], m["sway_rms_rad"], m["residual_sway_rad"]) == (
        m["sway_angle_peak_rad"], m["sway_angle_rms_rad"], m["residual_sway_about_mean_rad"])
    assert "sway_about_equilibrium_peak_rad" not in traj.metrics()
    with pytest.raises(TrajectoryError, match="equilibrium angles have shape"):
        traj.metrics(equilibrium=equilibrium[:10])


def test_unknown_joint_and_empty_window(run):
    _, traj = run
    with pytest.raises(TrajectoryError, match=r"no joint 'hoist'.*gantry_travel"):
        traj.joint("hoist")
    with pytest.raises(TrajectoryError, match=r"no samples after t = 99"):
        traj.sway_peak(after=99)


@pytest.mark.parametrize("text, pattern", [
    ("", r"empty file"),
    ("t,hook_x\n0,1\n", r"missing column\(s\) \['hook_y'"),
    ("t,hook_x,hook_y,hook_z,sway_x,sway_y,energy,wind_x,wind_y\n0,1,2,3,4,5,6,7,x\n",
     r"line 2: non-numeric value"),
    ("t,hook_x,hook_y,hook_z,sway_x,sway_y,energy,wind_x,wind_y\n0,1,2,3,4,5,6,7\n",
     r"line 2: 8 values, header has 9"),
    ("t,hook_x,hook_y,hook_z,sway_x,sway_y,energy,wind_x,wind_y\n0,1,2,3,4,5,6,7,8\n"
     "1,1,2,3,nan,5,6,7,8\n", r"line 3: non-finite value"),
    ("t,hook_x,hook_y,hook_z,sway_x,sway_y,energy,wind_x,wind_y\n", r"no data rows"),
    ("t,hook_x,hook_y,hook_z,sway_x,sway_y,energy,wind_x,wind_y,q_a\n0,1,2,3,4,5,6,7,8,9\n",
     r"missing velocity column\(s\) \['v_a'\]"),
])
def test_bad_csv_names_file_and_problem(tmp_path, text, pattern):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(TrajectoryError, match=r"bad\.csv: " + pattern):
        Trajectory.load(path)


def test_bad_files_and_suffixes(run, tmp_path):
    _, traj = run
    with pytest.raises(TrajectoryError, match=r"gone\.csv: no such trajectory file"):
        Trajectory.load(tmp_path / "gone.csv")
    with pytest.raises(TrajectoryError, match=r"run\.json: unknown trajectory format '\.json'"):
        traj.save(tmp_path / "run.json")
    fake = tmp_path / "fake.npz"
    np.savez(fake, t=np.zeros(3))
    with pytest.raises(TrajectoryError, match=r"fake\.npz: not a crane-pin trajectory"):
        Trajectory.load(fake)
