"""Report plots: files in both formats, several runs on one set of axes, solve-time series."""

import copy
import re

import numpy as np
import pytest
from matplotlib.figure import Figure

from crane_pin.exceptions import TrajectoryError
from crane_pin.model import load
from crane_pin.simulation import Trajectory, simulate
from crane_pin.simulation.metrics import quasi_static_angles, solve_time_percentiles
from crane_pin.view.plots import (
    FLAT_TOLERANCE,
    deadline_ms,
    flatten_negligible,
    hook_path_figure,
    motion_figure,
    solve_time_figure,
    solve_times,
    sway_figure,
    wind_figure,
    write_report_plots,
)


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


_UNIT = re.compile(r"\[[^\]]+\]")


def _legends_outside(fig) -> None:
    fig.canvas.draw()
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is not None:
            box, frame = legend.get_window_extent(), ax.get_window_extent()
            assert box.x0 >= frame.x1, f"legend of {ax.get_ylabel()!r} over the data"


def test_every_axis_has_units_and_legends_sit_outside(two_runs):
    runs = [(two_runs[0], "a"), (two_runs[1], "b")]
    a = two_runs[0]
    a.info.update(control_dt=0.5, controller_stats={"records": [{"wall_ms": 1.0}] * 4})
    for fig in (sway_figure(runs), hook_path_figure(runs, (1, 1)), motion_figure(runs),
                wind_figure(runs), solve_time_figure(runs)):
        for ax in fig.axes:
            assert _UNIT.search(ax.get_ylabel()), ax.get_ylabel()
        assert _UNIT.search(fig.axes[-1].get_xlabel())
        _legends_outside(fig)


def test_round_off_panels_are_drawn_flat():
    """A swing in the x–z plane only: sway_y is round-off (1e-13 rad), and its panel must not
    magnify it into a curve; the x panel keeps its autoscale."""
    t = np.linspace(0.0, 2.0, 201)
    sway = np.column_stack([0.1 * np.sin(t), 1e-13 * np.cos(40 * t)])
    n = len(t)
    traj = Trajectory(t=t, q=np.zeros((n, 1)), v=np.zeros((n, 1)), u=np.zeros((n, 0)),
                      wind=np.zeros((n, 2)), hook=np.zeros((n, 3)), sway=sway,
                      energy=np.zeros(n), joint_names=["j"], actuators=[])
    fig = sway_figure([(traj, "run")])
    lo, hi = fig.axes[1].get_ylim()
    assert hi - lo >= 10 * FLAT_TOLERANCE["deg"]
    assert any("constant within" in tx.get_text() for tx in fig.axes[1].texts)
    assert not fig.axes[0].texts and fig.axes[0].get_ylim()[1] > 5.0
    ax = Figure().subplots()
    assert not flatten_negligible(ax, [np.array([0.0, 1e-3])], "m")


def test_one_wind_line_per_distinct_series(two_runs):
    a, b = two_runs  # both in still air: one wind, felt by both runs
    fig = wind_figure([(a, "a"), (b, "b")])
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    assert labels == ["wind at the hook (a, b)"]
    c = Trajectory(**{**vars(b), "wind": b.wind + 1.0})
    labels = [ln.get_label() for ln in wind_figure([(a, "a"), (c, "c")]).axes[0].get_lines()]
    assert labels == ["wind at the hook (a)", "wind at the hook (c)"]


def test_solve_time_plot_has_the_deadline_and_the_table_median(two_runs):
    a = copy.copy(two_runs[0])
    wall = [40.0, 2.0, 3.0, 4.0, 2.5]  # a cold first solve, then warm ones
    a.info = {"control_dt": 0.1, "controller_stats": {
        "records": [{"wall_ms": w} for w in wall], "dt": 0.1,
        "solve_time_ms": solve_time_percentiles(wall)}}
    ax = solve_time_figure([(a, "mpc")]).axes[0]
    dots, deadline = ax.get_lines()
    assert "median 2.75 ms" in dots.get_label()  # warm solves only, as the stats tables
    assert list(deadline.get_ydata()) == [50.0, 50.0]  # half the 0.1 s control period
    assert "deadline" in deadline.get_label()
    a.info["controller_stats"]["max_wall_ms"] = 30.0  # a deadline set in the MPC config
    assert deadline_ms(a)[0] == 30.0


def test_sway_plot_shows_the_drag_equilibrium_with_the_crane(two_runs, tmp_path):
    crane = load("shipyard_gantry")
    eq = quasi_static_angles(crane, two_runs[0])
    fig = sway_figure([(two_runs[0], "a")], [eq])
    assert [ln.get_label() for ln in fig.axes[0].get_lines()] == ["a", "a drag equilibrium"]
    assert "angle from vertical" in fig.axes[0].get_ylabel()
    assert write_report_plots(two_runs[0], tmp_path, formats=["png"], crane=crane)["sway"]


def test_gain_units_of_the_analysis_channels():
    from crane_pin.analysis.figures import gain_unit

    assert gain_unit("sway_x", "wind_x") == "rad/(m/s)"
    assert gain_unit("sway_y", "F_trolley") == "rad/N"
    assert gain_unit("hook_x", "a_gantry") == "m/(m/s²)"


@pytest.mark.slow
def test_analysis_figures_have_units_legends_outside_and_no_round_off_zeros():
    import matplotlib.pyplot as plt

    from crane_pin.analysis import analyze, figures

    report = analyze(load("inteco_3d_crane"), wind=(3.0, 0.0))
    for make in (figures.bode, figures.nichols, figures.pole_zero, figures.step):
        fig = make(report)
        try:
            for ax in fig.axes:
                assert _UNIT.search(ax.get_ylabel()), (make.__name__, ax.get_ylabel())
            assert _UNIT.search(fig.axes[-1].get_xlabel()), make.__name__
            _legends_outside(fig)
            if make is figures.pole_zero:
                ax = fig.axes[0]
                reach = max(np.abs(np.concatenate([ln.get_xdata(), ln.get_ydata()])).max(
                    initial=0.0) for ln in ax.get_lines())
                assert reach < 1e6, "a round-off zero at infinity was plotted"
        finally:
            plt.close(fig)
