"""Jupyter display of a run: its overview plot and the 3-D replay inline.

The replay is the self-contained page of :mod:`crane_pin.view.replay_html` in an ``<iframe
srcdoc>``, so it works when the kernel runs on another machine and needs no meshcat server.
"""

from __future__ import annotations

import base64
import html

from crane_pin.simulation.trajectory import Trajectory
from crane_pin.view.plots import overview_png
from crane_pin.view.replay_html import replay_html


def trajectory_png(traj: Trajectory) -> bytes:
    """PNG bytes for ``Trajectory._repr_png_``."""
    return overview_png(traj)


def trajectory_html(traj: Trajectory, crane=None, height: int = 420) -> str:
    """HTML for ``Trajectory._repr_html_``: the overview plot above the meshcat replay.

    ``crane`` as in :func:`crane_pin.view.match.crane_for`; ``height`` of the viewer [px].
    """
    png = base64.b64encode(overview_png(traj)).decode("ascii")
    page = html.escape(replay_html(traj, crane=crane), quote=True)
    return (f'<div><img src="data:image/png;base64,{png}" alt="{html.escape(repr(traj))}"/>'
            f'<iframe srcdoc="{page}" style="width: 100%; height: {height}px; border: none">'
            "</iframe></div>")
