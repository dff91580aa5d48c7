"""``crane-pin view`` and ``crane-pin plot`` through typer's runner."""

import pytest
from typer.testing import CliRunner

import crane_pin.cli.view  # noqa: F401  (registers the commands)
from crane_pin.cli.app import app
from crane_pin.model import load
from crane_pin.simulation import simulate

runner = CliRunner()


@pytest.fixture(scope="module")
def csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("runs") / "run.csv"
    simulate(load("shipyard_gantry"), duration=2, q0={"rope_1_sway_x": 0.2}).to_csv(path)
    return path


def test_view_html(csv, tmp_path):
    out = tmp_path / "replay.html"
    result = runner.invoke(app, ["view", str(csv), "--html", str(out), "--target", "3,2"])
    assert result.exit_code == 0, result.output
    assert out.read_text().startswith("<!DOCTYPE html>")


def test_plot_command(csv, tmp_path):
    result = runner.invoke(app, ["plot", str(csv), str(csv), "-o", str(tmp_path / "p"),
                                 "--label", "a", "--label", "b"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "p" / "hook_path.svg").is_file()


@pytest.mark.parametrize("args, message", [
    (["view", "missing.csv", "--html", "x.html"], "missing.csv: no such trajectory file"),
    (["view", "{csv}", "--crane", "inteco_3d_crane", "--html", "x.html"], "hoist"),
    (["view", "{csv}", "--target", "1", "--html", "x.html"], "--target"),
    (["view", "{csv}", "--port", "99999", "--no-keep"], "99999"),
])
def test_user_errors_exit_2(csv, tmp_path, args, message):
    args = [a.replace("{csv}", str(csv)).replace("x.html", str(tmp_path / "x.html"))
            for a in args]
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    assert message in result.output


def test_live_playback_ends_with_a_sentence_and_a_real_speed():
    from crane_pin.view.playback import PlaybackReport

    assert PlaybackReport(frames=4, wall_s=0.146, run_s=2.0).sentence() == (
        "played 2 s of the run in 0.146 s (4 frames, 13.7x real time)")
    slow = PlaybackReport(frames=3, wall_s=240.0, run_s=1.0).sentence()
    assert "0.00417x real time" in slow and "PlaybackReport" not in slow
