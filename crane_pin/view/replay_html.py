"""A replay as one self-contained HTML file: meshcat's viewer script inlined, the scene and its
animation embedded as msgpack commands; it plays offline with no server and no CDN."""

from __future__ import annotations

import html
from pathlib import Path

import umsgpack
from meshcat import Visualizer
from meshcat.servers.tree import SceneTree, find_node, walk
from meshcat.servers.zmqserver import VIEWER_ROOT, create_command

from crane_pin.io import write_text
from crane_pin.model import Crane
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.view.match import crane_for
from crane_pin.view.playback import set_animation
from crane_pin.view.scene import CraneScene

_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{margin: 0;}} #meshcat-pane {{width: 100vw; height: 100vh; overflow: hidden;}}
#crane-pin-caption {{position: fixed; left: 8px; bottom: 8px; font: 13px sans-serif;
color: #fff; background: rgba(0,0,0,.45); padding: 4px 8px; border-radius: 4px;}}</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="crane-pin-caption">{caption}</div>
<script>{script}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{commands}
</script>
</body>
</html>
"""


class RecordingWindow:
    """Stands in for meshcat's ZeroMQ window: keeps the scene tree the server would keep.

    A later command on a path replaces the earlier one, as in meshcat's server; the animation is
    kept apart and replayed last, after the objects it animates exist.
    """

    def __init__(self) -> None:
        self.tree = SceneTree()
        self.animation: bytes | None = None
        self.web_url = "(static replay)"

    def send(self, command) -> None:
        data = command.lower()
        packed = umsgpack.packb(data)
        if data["type"] == "set_animation":
            self.animation = packed
            return
        path = [p for p in data["path"].split("/") if p]
        if data["type"] == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                if path[-1] in parent:
                    del parent[path[-1]]
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if data["type"] == "set_object":
            node.object = packed
            node.properties = []
        elif data["type"] == "set_transform":
            node.transform = packed
        elif data["type"] == "set_property":
            node.properties.append(packed)

    def commands(self) -> list[bytes]:
        """The scene as msgpack blobs in replay order."""
        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out

    def html(self, title: str = "crane-pin replay", caption: str = "") -> str:
        """The self-contained page."""
        script = (Path(VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")
        return _PAGE.format(title=html.escape(title), caption=html.escape(caption),
                            script=script.replace("</script", "<\\/script"),
                            commands="".join(create_command(c) for c in self.commands()))

    def __repr__(self) -> str:
        return f"RecordingWindow(commands={len(self.commands())})"


def replay_html(traj: Trajectory, crane: str | Path | Crane | None = None,
                ghost: Trajectory | None = None, target=None, fps: float = 30.0,
                speed: float = 1.0, loop: bool = True) -> str:
    """The replay page of a run (and optional ghost run) as a string; see :class:`CraneScene`.

    ``speed`` is run seconds per wall second; the viewer's time-scale slider changes it later.
    """
    crane = crane_for(traj, crane)
    window = RecordingWindow()
    scene = CraneScene(Visualizer(window=window), crane, traj, ghost=ghost, target=target).load()
    set_animation(scene, fps=fps, speed=speed, loop=loop)
    caption = (f"{crane.name} · {traj.duration:g} s · red: hook path · green: wind"
               + (" · translucent blue: ghost run" if ghost is not None else "")
               + (" · cyan: target" if target is not None else ""))
    return window.html(title=f"crane-pin replay: {crane.name}", caption=caption)


def write_replay_html(path: str | Path, traj: Trajectory, **kwargs) -> Path:
    """Write :func:`replay_html` to ``path`` (keyword arguments as there)."""
    path = Path(path)
    write_text(path, replay_html(traj, **kwargs))  # temporary name, renamed when complete
    return path
