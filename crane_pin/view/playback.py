"""Playing a :class:`~crane_pin.view.scene.CraneScene`: live at a chosen speed, or as a meshcat
animation (keyframes the browser plays by itself, with play/pause and a time slider)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from meshcat.animation import Animation

from crane_pin.exceptions import TrajectoryError
from crane_pin.view.scene import CraneScene

MAX_FRAMES = 20_000  # ~11 min of run at 30 frames/s; keeps replay files under ~30 MB


def _check(speed: float, fps: float) -> None:
    if not (np.isfinite(speed) and speed > 0):
        raise TrajectoryError(f"playback speed {speed}: must be a positive number (1 = real time)")
    if not (np.isfinite(fps) and fps > 0):
        raise TrajectoryError(f"frame rate {fps}: must be a positive number [1/s]")


def frame_times(t0: float, t1: float, fps: float = 30.0, speed: float = 1.0) -> np.ndarray:
    """Run times [s] of the frames of a playback at ``fps`` frames per wall second.

    Frame ``k`` shows run time ``t0 + k·speed/fps``; the last frame is ``t1``.
    """
    _check(speed, fps)
    step = speed / fps
    n = int(np.floor((t1 - t0) / step + 1e-9)) + 1
    if n > MAX_FRAMES:
        raise TrajectoryError(f"{n} frames for {t1 - t0:g} s at {fps:g} frames/s and speed "
                              f"{speed:g}: more than {MAX_FRAMES}; lower the frame rate or raise "
                              "the speed")
    times = t0 + step * np.arange(n)
    return times if times[-1] >= t1 - 1e-12 else np.append(times, t1)


def build_animation(scene: CraneScene, fps: float = 30.0, speed: float = 1.0) -> Animation:
    """Keyframes of the whole run: frame ``k`` at wall time ``k/fps`` shows run time
    ``t0 + k·speed/fps`` (so ``speed`` = 2 plays twice as fast as real time)."""
    anim = Animation(default_framerate=fps)
    for k, t in enumerate(frame_times(scene.t0, scene.t1, fps, speed)):
        with anim.at_frame(scene.viewer, k) as frame:
            scene.draw(float(t), frame)
    return anim


def set_animation(scene: CraneScene, fps: float = 30.0, speed: float = 1.0, play: bool = True,
                  loop: bool = True) -> Animation:
    """Send the run as a meshcat animation (play/pause/reset, time slider, time scale in the
    viewer's *Animations* panel); ``loop`` repeats it endlessly."""
    anim = build_animation(scene, fps, speed)
    scene.viewer.set_animation(anim, play=play, repetitions=float("inf") if loop else 1)
    return anim


@dataclass(frozen=True)
class PlaybackReport:
    """What a live playback achieved.

    Attributes
    ----------
    frames : int
        Frames sent.
    wall_s : float
        Wall time of the playback [s].
    run_s : float
        Run time shown [s].
    """

    frames: int
    wall_s: float
    run_s: float

    @property
    def speed(self) -> float:
        """Achieved speed, run seconds per wall second (1 = real time)."""
        return self.run_s / self.wall_s if self.wall_s > 0 else float("inf")

    def __repr__(self) -> str:
        return (f"PlaybackReport(frames={self.frames}, wall={self.wall_s:.3f} s, "
                f"run={self.run_s:.3f} s, speed={self.speed:.3g}x)")

    def sentence(self) -> str:
        """What ``crane-pin view`` prints: ``played 2.0 s of the run in 0.1 s (4 frames, 13.7x
        real time)`` (three significant digits: a slow playback reads 0.00417x, not 0x)."""
        return (f"played {self.run_s:.3g} s of the run in {self.wall_s:.3g} s ({self.frames} "
                f"frames, {self.speed:.3g}x real time)")


def play_live(scene: CraneScene, speed: float = 1.0, fps: float = 30.0,
              clock: Callable[[], float] = time.monotonic,
              sleep: Callable[[float], None] = time.sleep) -> PlaybackReport:
    """Pose the scene in step with the wall clock: run time ``t0 + speed·(wall − wall0)``.

    Frames are paced at ``fps`` per wall second; when sending falls behind, the next frame jumps
    to the current run time (frames are dropped, the clock is kept). Ends on the run's last
    sample.
    """
    _check(speed, fps)
    start = clock()
    frames = 0
    while True:
        t = min(scene.t0 + speed * (clock() - start), scene.t1)
        scene.draw(t)
        frames += 1
        if t >= scene.t1:
            break
        next_wall = start + (np.floor((t - scene.t0) / speed * fps) + 1) / fps
        sleep(max(0.0, next_wall - clock()))
    return PlaybackReport(frames=frames, wall_s=clock() - start, run_s=scene.t1 - scene.t0)
