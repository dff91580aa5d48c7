"""Jupyter display of a run: its overview plot and the 3-D replay inline.

Importing :mod:`crane_pin.view` in a running IPython kernel registers these renderers for
:class:`~crane_pin.simulation.trajectory.Trajectory` (:func:`register_notebook_display`), so the
physics core never has to import the viewer.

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
    """PNG bytes of the run's overview plot (the notebook's ``image/png`` view)."""
    return overview_png(traj)


def trajectory_html(traj: Trajectory, crane=None, height: int = 420) -> str:
    """HTML of the overview plot above the meshcat replay (the notebook's ``text/html`` view).

    ``crane`` as in :func:`crane_pin.view.match.crane_for`; ``height`` of the viewer [px].
    """
    png = base64.b64encode(overview_png(traj)).decode("ascii")
    page = html.escape(replay_html(traj, crane=crane), quote=True)
    return (f'<div><img src="data:image/png;base64,{png}" alt="{html.escape(repr(traj))}"/>'
            f'<iframe srcdoc="{page}" style="width: 100%; height: {height}px; border: none">'
            "</iframe></div>")


def register_notebook_display() -> bool:
    """Register the PNG and HTML renderers of :class:`Trajectory` with the running IPython.

    Returns ``False`` (and does nothing) outside IPython.
    """
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    if shell is None:
        return False
    formatters = shell.display_formatter.formatters
    formatters["image/png"].for_type(Trajectory, trajectory_png)
    formatters["text/html"].for_type(Trajectory, trajectory_html)
    return True
