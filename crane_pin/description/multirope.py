"""URDF of a hook block hung from 2 or 4 ropes: a kinematic tree plus loop-closure elements.

URDF describes trees only, so the closed loops through the block are written as extension
elements that URDF parsers ignore and :func:`crane_pin.load` reads
(:mod:`crane_pin.model.closures`). Below the trolley the tree is::

    trolley ─rope_1_sway_x→ rope_1_gimbal ─rope_1_sway_y→ rope_1          (the "master" rope)
      ─block_yaw (z)→ block_yaw_link ─block_pitch (y)→ block_pitch_link ─block_roll (x)→ hook
    trolley ─rope_i_sway_x→ rope_i_gimbal ─rope_i_sway_y→ rope_i          (i = 2 … count)

and each rope ``i ≥ 2`` is closed onto the block by a 3-D point constraint::

    <crane_pin:loop_closure name="rope_i" type="point" parent_link="rope_i"
        parent_point="0 0 -ℓ_i" child_link="hook" child_point="x y z"/>

(points in the link frames [m]). A rope is a rigid rod between two ball joints — two revolute
joints at its sheave, the point constraint (or, for rope 1, the three block joints) at its lower
end — which is a distance constraint ``|p_block,i − s_i| = ℓ_i`` between sheave and block point.

Rope ``i`` runs from sheave point ``s_i = (a_i, 0)`` of the trolley frame to the block point
``p_i = (b_i, −h)``, ``h = rope.length − hook.size_z / 2`` (the block's centre of mass hangs
``rope.length`` below the sheaves, the ropes attach to its top face). Its joint frame is turned
(``rpy``) so that the rope hangs along its own −z at ``q = 0``: the zero configuration is the
assembled block at rest, and the sway joints measure the rope's swing from its rest direction. The
first block joint undoes that turn, so the block's axes are the world's at ``q = 0``.

``<crane_pin:suspension_point link="trolley" point="0 0 0"/>`` records the centre the block hangs
below; :meth:`Crane.sway_angles` measures sway from there rather than from rope 1's sheave.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from crane_pin.description.spec import CraneSpec
from crane_pin.description.urdf_writer import (
    _aero,
    _box,
    _box_inertial,
    _f,
    _inertial,
    _joint,
    _vec,
    _visual,
)


def rope_geometry(spec: CraneSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sheave points (trolley frame), block points (relative to the block's centre of mass) and
    rope lengths of a multi-rope spec, shapes ``(n, 3)``, ``(n, 3)``, ``(n,)`` [m]."""
    ropes = spec.ropes
    c = spec.hook.size[2] / 2
    n = ropes.count
    top = np.column_stack([ropes.sheave_points(), np.zeros(n)])
    block = np.column_stack([ropes.block_points(), np.full(n, c)])
    lengths = np.linalg.norm(block + [0.0, 0.0, -spec.rope.length] - top, axis=1)
    return top, block, lengths


def _hang_rotation(direction: np.ndarray) -> np.ndarray:
    """Rotation taking −z onto the unit vector ``direction`` (the smallest such turn)."""
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(down, direction)
    s, c = np.linalg.norm(axis), float(down @ direction)
    if s < 1e-12:
        return np.eye(3)
    return pin.exp3(axis / s * np.arctan2(s, c))


def _turned_joint(name: str, parent: str, child: str, xyz: np.ndarray, rotation: np.ndarray,
                  axis: tuple[float, float, float], limit: float, damping: float) -> str:
    rpy = pin.rpy.matrixToRpy(rotation)
    text = _joint(name, "revolute", parent, child, tuple(xyz), axis, -limit, limit, 0.0, 100.0,
                  damping)
    return text.replace('rpy="0 0 0"', f'rpy="{_vec(*rpy)}"', 1)


def multirope_links(spec: CraneSpec) -> list[str]:
    """URDF elements below the trolley for ``spec.ropes.count`` ≥ 2 ropes (see module doc)."""
    rope, hook, ropes = spec.rope, spec.hook, spec.ropes
    top, block, lengths = rope_geometry(spec)
    com = np.array([0.0, 0.0, -rope.length])
    damping = rope.pivot_damping / ropes.count  # the spec's damping is the block's total
    radius = max(rope.diameter / 2, 1e-3)
    parts: list[str] = []
    for i, (s, p, ell) in enumerate(zip(top, block + com, lengths), start=1):
        turn = _hang_rotation((p - s) / ell)
        gimbal, link = f"rope_{i}_gimbal", f"rope_{i}"
        parts.append(_turned_joint(f"rope_{i}_sway_x", "trolley", gimbal, s, turn, (0, -1, 0),
                                   rope.swing_limit, damping))
        parts.append(f'  <link name="{gimbal}"/>\n')
        parts.append(_joint(f"rope_{i}_sway_y", "revolute", gimbal, link, (0, 0, 0), (1, 0, 0),
                            -rope.swing_limit, rope.swing_limit, 0.0, 100.0, damping))
        mass = rope.mass_per_length * ell
        body = [f'  <link name="{link}">\n']
        if mass > 0:
            rod = mass * (ell * ell / 12 + radius * radius / 4)
            body.append(_inertial(mass, (0, 0, -ell / 2), rod, rod, mass * radius * radius / 2))
        body.append(_visual(f'<cylinder radius="{_f(radius)}" length="{_f(ell)}"/>',
                            (0, 0, -ell / 2), "rope"))
        if rope.diameter > 0:
            body.append(_aero(rope.drag_coefficient * rope.diameter * ell))
        parts += body + ['  </link>\n']

    # The block floats on six joints below the trolley (translation, then yaw-pitch-roll about
    # its centre of mass); every rope holds it through a closure, so no rope is privileged.
    limit = rope.length
    parts += [_joint("block_x", "prismatic", "trolley", "block_x_link", tuple(com), (1, 0, 0),
                     -limit, limit, 0.0, 100.0),
              '  <link name="block_x_link"/>\n']
    for parent, name, axis, lim in (("block_x_link", "block_y", (0, 1, 0), limit),
                                    ("block_y_link", "block_z", (0, 0, 1), limit)):
        parts += [_joint(name, "prismatic", parent, f"{name}_link", (0, 0, 0), axis, -lim, lim,
                         0.0, 100.0), f'  <link name="{name}_link"/>\n']
    for parent, name, axis, lim in (("block_z_link", "block_yaw", (0, 0, 1), np.pi),
                                    ("block_yaw_link", "block_pitch", (0, 1, 0),
                                     rope.swing_limit)):
        parts += [_joint(name, "revolute", parent, f"{name}_link", (0, 0, 0), axis, -lim, lim,
                         0.0, 100.0), f'  <link name="{name}_link"/>\n']
    parts.append(_joint("block_roll", "revolute", "block_pitch_link", "hook", (0, 0, 0),
                        (1, 0, 0), -rope.swing_limit, rope.swing_limit, 0.0, 100.0))
    parts += ['  <link name="hook">\n', _box_inertial(hook.mass, hook.size),
              _visual(_box(hook.size), (0, 0, 0), "hook")]
    ex, ey = ropes.wind_eccentricity
    if hook.cda > 0 and ex == 0 and ey == 0:
        parts.append(_aero(hook.cda))
    parts.append('  </link>\n')
    if hook.cda > 0 and (ex != 0 or ey != 0):
        # Drag acts at a link's origin when it has no inertia: a frame at the pressure centre.
        parts += [_joint("hook_wind_mount", "fixed", "hook", "hook_wind", (ex, ey, 0.0)),
                  '  <link name="hook_wind">\n', _aero(hook.cda), '  </link>\n']

    for i in range(1, ropes.count + 1):
        parts.append(f'  <crane_pin:loop_closure name="rope_{i}" type="point" '
                     f'parent_link="rope_{i}" parent_point="{_vec(0, 0, -lengths[i - 1])}" '
                     f'child_link="hook" child_point="{_vec(*block[i - 1])}"/>\n')
    parts.append('  <crane_pin:suspension_point link="trolley" point="0 0 0"/>\n')
    return parts
