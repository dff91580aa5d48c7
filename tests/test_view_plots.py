"""Report plots: files in both formats, several runs on one set of axes, solve-time series."""

import numpy as np
import pytest

from crane_pin.exceptions import TrajectoryError
from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.view.plots import solve_times, sway_figure, write_report_plots


@pytest.fixture(scope="module")
def two_runs():
    crane = load("shipyard_gantry")
    return (simulate(crane, duration=2, q0={"rope_1_sway_x": 0.2}),
            simulate(crane, duration=2, q0={"rope_1_sway_y": 0.1}))


def test_report_plots_written_as_png_and_svg(two_runs, tmp_path):
    a, b = two_runs
    a.info["controller_stats"] = {"records": [{"wall_ms": 2.0}] * 5}
    written = write_report_plots([a, b], tmp_path / "r", labels=["mpc", "none"], target=(1, 1))
    assert set(written) == {"sway", "hook_path", "motion", "wind", "solve_time"}
    for paths in written.values():
        png, svg = paths
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert b"<svg" in svg.read_bytes()[:1000]


def test_no_solve_time_plot_without_statistics(two_runs, tmp_path):
    written = write_report_plots(two_runs[1], tmp_path, formats=["png"])
    assert "solve_time" not in written and written["sway"][0].suffix == ".png"


def test_runs_share_axes_in_degrees(two_runs):
    fig = sway_figure([(two_runs[0], "a"), (two_runs[1], "b")])
    top = fig.axes[0]
    assert [ln.get_label() for ln in top.get_lines()] == ["a", "b"]
    assert top.get_lines()[0].get_ydata()[0] == pytest.approx(np.degrees(0.2))


def test_solve_times_at_control_steps(two_runs):
    a = two_runs[0]
    a.info.update(control_dt=0.5, controller_stats={"records": [{"wall_ms": 1.0},
                                                                 {"wall_ms": 3.0}]})
    t, ms = solve_times(a)
    np.testing.assert_allclose(t, [0.0, 0.5])
    np.testing.assert_allclose(ms, [1.0, 3.0])


def test_label_count_must_match(two_runs, tmp_path):
    with pytest.raises(TrajectoryError, match="1 labels for 2"):
        write_report_plots(list(two_runs), tmp_path, labels=["x"])
