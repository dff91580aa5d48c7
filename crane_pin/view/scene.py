"""What a replay draws in meshcat: crane, optional ghost crane, wind arrow, hook trace, target.

The crane comes from its Pinocchio visual model through ``pinocchio.visualize.MeshcatVisualizer``
(rails, gantry, trolley, rope links as thin cylinders, hook block, all from the URDF). Everything
sits under one node scaled by ``k = VIEW_SIZE / S`` (``S`` = largest extent of the crane and the
hook path [m]) so the 60 m shipyard gantry and the 1 m laboratory crane both fit meshcat's default
camera, whose far plane is 100 m.
"""

from __future__ import annotations

import math

import meshcat.geometry as mg
import meshcat.transformations as tf
import numpy as np
import pinocchio as pin
from pinocchio.visualize import MeshcatVisualizer

from crane_pin.exceptions import TrajectoryError
from crane_pin.model import Crane
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.view.match import check_joints

ROOT = "crane_pin"
VIEW_SIZE = 4.0  # [m] drawn size of the scene's largest extent
GHOST_RGBA = (0.25, 0.55, 1.0, 0.35)
TRACE_RGB = 0xD62728
GHOST_TRACE_RGB = 0x1F77B4
WIND_RGB = 0x2CA02C
TARGET_RGB = 0x17BECF
# wind arrow: drawn length = WIND_LENGTH_PER_MS * S * |w|, i.e. 10 m/s spans 40 % of the scene
WIND_LENGTH_PER_MS = 0.04


def sample(traj: Trajectory, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint positions, hook positions and wind at ``times`` [s], linearly interpolated.

    Times outside the run are clamped to its ends. Returns ``q (m, nq)``, ``hook (m, 3)`` [m]
    and ``wind (m, 2)`` [m/s].
    """
    times = np.asarray(times, dtype=float)

    def interp(a: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(times, traj.t, a[:, j]) for j in range(a.shape[1])])

    return interp(traj.q), interp(traj.hook), interp(traj.wind)


def _extent(crane: Crane, trajs: list[Trajectory]) -> tuple[np.ndarray, float]:
    """Centre [m] and size S [m] of the box holding the crane's visuals and every hook path."""
    data = crane.model.createData()
    gdata = pin.GeometryData(crane.visual_model)
    pin.forwardKinematics(crane.model, data, crane.q0)
    pin.updateGeometryPlacements(crane.model, data, crane.visual_model, gdata)
    points = [m.translation for m in gdata.oMg] + [p for tr in trajs for p in tr.hook]
    lo, hi = np.min(points, axis=0), np.max(points, axis=0)
    return 0.5 * (lo + hi), float(max(np.max(hi - lo), 1e-3))


class CraneScene:
    """The drawing of one run (and optionally a ghost run) on a ``meshcat.Visualizer``.

    Parameters
    ----------
    viewer : meshcat.Visualizer
        Live (connected to a :class:`~crane_pin.view.server.MeshcatServer`) or recording
        (:class:`~crane_pin.view.replay_html.RecordingWindow`).
    crane : Crane
    traj : Trajectory
        Must have the crane's joints (:class:`TrajectoryError` otherwise).
    ghost : Trajectory, optional
        A second run drawn as a translucent crane, e.g. the uncontrolled run beside the MPC run.
    ghost_crane : Crane, optional
        The ghost's crane; ``crane`` by default.
    target : sequence of 2 or 3 floats, optional
        Target hook position [m]; ``z`` defaults to the hook's final height.
    """

    def __init__(self, viewer, crane: Crane, traj: Trajectory, ghost: Trajectory | None = None,
                 ghost_crane: Crane | None = None, target=None) -> None:
        check_joints(traj, crane)
        self.ghost_crane = ghost_crane or crane
        if ghost is not None:
            check_joints(ghost, self.ghost_crane, "ghost trajectory")
        self.viewer = viewer
        self.crane = crane
        self.traj = traj
        self.ghost = ghost
        self.target = self._target(target)
        self.center, self.size = _extent(crane, [traj] + ([ghost] if ghost else []))
        self.scale = VIEW_SIZE / self.size
        self.root = viewer[ROOT]
        self._viz = MeshcatVisualizer(crane.model, crane.collision_model, crane.visual_model)
        self._ghost_viz = (MeshcatVisualizer(self.ghost_crane.model,
                                             self.ghost_crane.collision_model,
                                             self.ghost_crane.visual_model)
                           if ghost is not None else None)

    def _target(self, target) -> np.ndarray | None:
        if target is None:
            return None
        p = np.asarray(target, dtype=float).ravel()
        if p.size not in (2, 3) or not np.all(np.isfinite(p)):
            raise TrajectoryError(f"target {list(p)}: expected finite x, y [m] or x, y, z")
        return p if p.size == 3 else np.append(p, self.traj.hook[-1, 2])

    @property
    def t0(self) -> float:
        return float(self.traj.t[0])

    @property
    def t1(self) -> float:
        end = self.traj.t[-1] if self.ghost is None else max(self.traj.t[-1], self.ghost.t[-1])
        return float(end)

    # -- building ---------------------------------------------------------------------------------
    def load(self) -> CraneScene:
        """Send every object and the camera, and pose the scene at the run's first sample."""
        self.root.delete()
        self.root.set_transform(tf.scale_matrix(self.scale) @ tf.translation_matrix(-self.center))
        self._viz.initViewer(viewer=self.viewer)
        self._viz.loadViewerModel(rootNodeName=f"{ROOT}/crane")
        if self._ghost_viz is not None:
            self._ghost_viz.initViewer(viewer=self.viewer)
            self._ghost_viz.loadViewerModel(rootNodeName=f"{ROOT}/ghost",
                                            visual_color=list(GHOST_RGBA))
            self._trace("ghost_trace", self.ghost.hook, GHOST_TRACE_RGB)
        self._trace("trace", self.traj.hook, TRACE_RGB)
        self._wind_arrow()
        if self.target is not None:
            self.root["target"].set_object(mg.Sphere(0.025 * self.size),
                                           mg.MeshLambertMaterial(color=TARGET_RGB))
            self.root["target"].set_transform(tf.translation_matrix(self.target))
        # camera: looking at the scene centre from the −y side, a little above and along +x
        self.viewer["/Cameras/default"].set_transform(np.eye(4))
        d = VIEW_SIZE * np.array([0.7, -1.45, 0.45])  # world offset; three.js is y-up below
        self.viewer["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(d[0]), float(d[2]), float(-d[1])])
        self.draw(self.t0)
        return self

    def _trace(self, name: str, points: np.ndarray, color: int) -> None:
        self.root[name].set_object(mg.Line(mg.PointsGeometry(np.asarray(points, float).T),
                                           mg.LineBasicMaterial(color=color, linewidth=2)))

    def _wind_arrow(self) -> None:
        # unit arrow along +x (0.8 shaft, 0.2 head); meshcat cylinders run along y
        r = 0.012 * self.size
        along_x = tf.rotation_matrix(-math.pi / 2, [0, 0, 1])
        mat = mg.MeshLambertMaterial(color=WIND_RGB)
        node = self.root["wind"]["arrow"]
        node["shaft"].set_object(mg.Cylinder(0.8, r), mat)
        node["shaft"].set_transform(tf.translation_matrix([0.4, 0, 0]) @ along_x)
        node["head"].set_object(mg.Cylinder(0.2, radiusTop=0.0, radiusBottom=2.5 * r), mat)
        node["head"].set_transform(tf.translation_matrix([0.9, 0, 0]) @ along_x)

    # -- posing -----------------------------------------------------------------------------------
    def wind_pose(self, hook: np.ndarray, wind: np.ndarray) -> tuple[np.ndarray, list[float]]:
        """Transform and scale of the wind arrow for a hook position [m] and wind [m/s].

        The arrow starts above the hook, points along the wind and is
        ``L = WIND_LENGTH_PER_MS · S · |w|`` long; it thins out below a quarter of the scene so a
        calm frame draws nothing.
        """
        speed = float(np.hypot(wind[0], wind[1]))
        length = WIND_LENGTH_PER_MS * self.size * speed
        thick = min(1.0, length / (0.25 * self.size))
        pose = (tf.translation_matrix(np.asarray(hook) + [0, 0, 0.06 * self.size])
                @ tf.rotation_matrix(math.atan2(wind[1], wind[0]), [0, 0, 1]))
        return pose, [max(length, 1e-9), max(thick, 1e-9), max(thick, 1e-9)]

    def draw(self, t: float, frame=None) -> None:
        """Pose everything at run time ``t`` [s] on the viewer, or on an animation ``frame``
        (a ``meshcat.animation.AnimationFrameVisualizer``) when one is given."""
        target = self.viewer if frame is None else frame
        q, hook, wind = sample(self.traj, np.array([t]))
        self._display(self._viz, target, q[0])
        if self._ghost_viz is not None:
            gq, _, _ = sample(self.ghost, np.array([t]))
            self._display(self._ghost_viz, target, gq[0])
        pose, scale = self.wind_pose(hook[0], wind[0])
        node = target[ROOT]["wind"]
        if frame is None:
            node.set_transform(pose @ np.diag(scale + [1.0]))
        else:
            node.set_transform(pose)
            node.set_property("scale", "vector3", scale)

    @staticmethod
    def _display(viz: MeshcatVisualizer, target, q: np.ndarray) -> None:
        # pinocchio's display() writes to viz.viewer; pointing it at an animation frame records
        # the same transforms as keyframes instead of sending them
        live = viz.viewer
        viz.viewer = target
        try:
            viz.display(q)
        finally:
            viz.viewer = live

    def __repr__(self) -> str:
        return (f"CraneScene(crane={self.crane.name!r}, t=[{self.t0:.3g}, {self.t1:.3g}] s, "
                f"size={self.size:.3g} m, ghost={self.ghost is not None}, "
                f"target={None if self.target is None else self.target.tolist()})")
