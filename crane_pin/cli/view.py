"""``crane-pin view`` (3-D replay, live or as one HTML file) and ``crane-pin plot``."""

from __future__ import annotations

import time
import webbrowser
from pathlib import Path

import typer

from crane_pin.cli.app import PACKAGE_DIR_HELP, ROLE_HELP, app, echo, load_crane, user_errors
from crane_pin.exceptions import TrajectoryError


def _target(text: str | None) -> list[float] | None:
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise TrajectoryError(f"--target {text!r}: expected X,Y or X,Y,Z in metres") from None
    if len(values) not in (2, 3):
        raise TrajectoryError(f"--target {text!r}: expected X,Y or X,Y,Z in metres")
    return values


@app.command("view")
@user_errors
def view(
    run: Path = typer.Argument(..., help="Trajectory file (.csv or .npz)."),
    crane: str = typer.Option(None, help="Shipped crane name or URDF path (default: from the "
                              "file, or the shipped crane with the same joint names)."),
    ghost: Path = typer.Option(None, help="Second run drawn as a translucent ghost crane."),
    target: str = typer.Option(None, help="Target hook position X,Y[,Z] [m]."),
    html: Path = typer.Option(None, "--html", help="Write a self-contained offline replay "
                              "to this file instead of starting a viewer."),
    speed: float = typer.Option(1.0, help="Run seconds per wall second (2 = twice as fast)."),
    fps: float = typer.Option(30.0, help="Frames per wall second."),
    host: str = typer.Option("127.0.0.1", help="Address the viewer binds to (loopback only "
                             "unless you pass another)."),
    port: int = typer.Option(None, help="Web port of the viewer (default: a free port)."),
    open_browser: bool = typer.Option(False, "--open", help="Open the viewer in a browser."),
    wait: bool = typer.Option(False, "--wait", help="Start playing once a browser connects."),
    keep: bool = typer.Option(True, help="After playing, keep serving the looping animation "
                              "(time slider) until Ctrl-C."),
    role: list[str] = typer.Option(None, "--role", help=ROLE_HELP + " With --crane."),
    package_dir: list[Path] = typer.Option(None, "--package-dir", help=PACKAGE_DIR_HELP),
) -> None:
    """Replay a run in 3-D: live in meshcat, or as one HTML file that plays offline."""
    from crane_pin.simulation.trajectory import Trajectory
    from crane_pin.view import (
        CraneScene,
        MeshcatServer,
        crane_for,
        play_live,
        set_animation,
        write_replay_html,
    )

    if html is not None and html.suffix.lower() not in (".html", ".htm"):
        raise TrajectoryError(f"--html {html}: the replay is an HTML page; give a .html name")
    traj = Trajectory.load(run)
    if crane is None and (role or package_dir):
        raise TrajectoryError("--role and --package-dir apply to --crane CRANE; give the crane")
    the_crane = crane_for(traj, None if crane is None else load_crane(crane, role, package_dir))
    ghost_traj = Trajectory.load(ghost) if ghost is not None else None
    if html is not None:
        path = write_replay_html(html, traj, crane=the_crane, ghost=ghost_traj,
                                 target=_target(target), fps=fps, speed=speed)
        echo(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
        return
    with MeshcatServer(host=host, port=port) as server:
        echo(f"meshcat viewer: {server.web_url}")
        viewer = server.visualizer()
        scene = CraneScene(viewer, the_crane, traj, ghost=ghost_traj,
                           target=_target(target)).load()
        if open_browser:
            webbrowser.open(server.web_url, new=2)
        if wait:
            echo("waiting for a browser to connect ...")
            viewer.wait()
        played = play_live(scene, speed=speed, fps=fps)
        echo(played.sentence())
        set_animation(scene, fps=fps, speed=speed)
        if keep:
            echo("looping animation in the viewer (Animations panel: time slider); Ctrl-C stops")
            try:
                while True:
                    time.sleep(3600)
            except KeyboardInterrupt:
                pass


@app.command("plot")
@user_errors
def plot(
    runs: list[Path] = typer.Argument(..., help="Trajectory files drawn on the same axes."),
    outdir: Path = typer.Option(..., "-o", "--output", "--outdir",
                                help="Output directory (--outdir: the same, its former name)."),
    label: list[str] = typer.Option(None, help="Legend label per run (repeat)."),
    target: str = typer.Option(None, help="Target hook position X,Y [m] on the path plot."),
    fmt: list[str] = typer.Option(["png", "svg"], "--format", help="File formats (repeat)."),
) -> None:
    """Plot sway, hook path, motion and inputs, wind vs forecast and solve time (PNG, SVG)."""
    from crane_pin.simulation.trajectory import Trajectory
    from crane_pin.view.plots import write_report_plots

    trajs = [Trajectory.load(p) for p in runs]
    labels = label or [p.stem for p in runs]
    written = write_report_plots(trajs, outdir, labels=labels, target=_target(target),
                                 formats=fmt)
    for name, paths in written.items():
        echo(f"{name}: {', '.join(str(p) for p in paths)}")
