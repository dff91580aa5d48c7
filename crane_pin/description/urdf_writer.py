"""Turn a :class:`~crane_pin.description.spec.CraneSpec` into URDF text.

Kinematic tree (names are the convention :func:`crane_pin.load` recognises)::

    world ─gantry_travel (prismatic x)→ gantry ─trolley_travel (prismatic y)→ trolley
      ─rope_1_sway_x (revolute, axis −y)→ rope_1_gimbal ─rope_1_sway_y (revolute, axis +x)→ rope_1
      [─hoist (prismatic, axis −z)→ rope_1_lower]
      ─rope_2_sway_x → … → rope_N ─hook_mount (fixed)→ hook

``sway_x`` turns about −y so a positive angle moves the hook towards +x; ``sway_y`` turns about +x
so a positive angle moves it towards +y. The rope's suspension point is the trolley frame origin.
Each rope link is a uniform rod (mass ``mass_per_length · length / n_links``) centred half-way
down the link. With a hoist the first segment's length is the joint ``hoist`` and its rope mass is
lumped at the segment's lower end, since a rod of varying length is not a rigid body.

A hoisted crane also records its initial rope length, ``<crane_pin:initial_position
joint="hoist" value="…"/>``, because the joint's zero would mean a rope of no length.

Wind areas go into a namespaced extension element that URDF parsers ignore::

    <link name="hook"> … <crane_pin:aerodynamics cda="4.0"/> </link>

``cda`` is ``C_D·A`` [m²] and acts at the link's centre of mass.
"""

from __future__ import annotations

from html import escape

from crane_pin.description.spec import AxisSpec, CraneSpec

NAMESPACE = "https://github.com/crane-pin/crane-pin/urdf"

_COLOURS = {
    "steel": "0.85 0.55 0.10 1",
    "trolley": "0.20 0.35 0.70 1",
    "rope": "0.15 0.15 0.15 1",
    "hook": "0.95 0.80 0.10 1",
    "rail": "0.50 0.50 0.50 1",
}


def quoteattr(text: str) -> str:
    """``text`` as a double-quoted XML attribute value (``&``, ``<``, ``>``, quotes escaped).

    Not ``xml.sax.saxutils.quoteattr``: importing it pulls in urllib and http (~0.2 s of start-up).
    """
    return '"' + escape(str(text), quote=True) + '"'


def _f(x: float) -> str:
    return repr(float(x))


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _inertial(mass: float, com: tuple[float, float, float],
              ixx: float, iyy: float, izz: float) -> str:
    return (f'    <inertial>\n      <origin xyz="{_vec(*com)}" rpy="0 0 0"/>\n'
            f'      <mass value="{_f(mass)}"/>\n'
            f'      <inertia ixx="{_f(ixx)}" iyy="{_f(iyy)}" izz="{_f(izz)}" '
            f'ixy="0" ixz="0" iyz="0"/>\n    </inertial>\n')


def _box_inertial(mass: float, size: tuple[float, float, float],
                  com: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> str:
    a, b, c = size
    return _inertial(mass, com, mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12,
                     mass * (a * a + b * b) / 12)


def _visual(geometry: str, xyz: tuple[float, float, float], colour: str) -> str:
    return (f'    <visual>\n      <origin xyz="{_vec(*xyz)}" rpy="0 0 0"/>\n'
            f'      <geometry>{geometry}</geometry>\n'
            f'      <material name="{colour}"><color rgba="{_COLOURS[colour]}"/></material>\n'
            f'    </visual>\n')


def _box(size: tuple[float, float, float]) -> str:
    return f'<box size="{_vec(*size)}"/>'


def _joint(name: str, kind: str, parent: str, child: str, xyz: tuple[float, float, float],
           axis: tuple[float, float, float] | None = None, lower: float = 0.0,
           upper: float = 0.0, effort: float = 0.0, velocity: float = 0.0,
           damping: float = 0.0, friction: float = 0.0) -> str:
    out = (f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n'
           f'    <child link="{child}"/>\n    <origin xyz="{_vec(*xyz)}" rpy="0 0 0"/>\n')
    if kind != "fixed":
        out += (f'    <axis xyz="{_vec(*axis)}"/>\n'
                f'    <limit lower="{_f(lower)}" upper="{_f(upper)}" effort="{_f(effort)}" '
                f'velocity="{_f(velocity)}"/>\n'
                f'    <dynamics damping="{_f(damping)}" friction="{_f(friction)}"/>\n')
    return out + "  </joint>\n"


def _axis_joint(name: str, parent: str, child: str, xyz: tuple[float, float, float],
                axis: tuple[float, float, float], spec: AxisSpec) -> str:
    return _joint(name, "prismatic", parent, child, xyz, axis, spec.lower, spec.upper,
                  spec.force_limit, spec.speed_limit, spec.viscous, spec.coulomb)


def _aero(cda: float) -> str:
    return f'    <crane_pin:aerodynamics cda={quoteattr(_f(cda))}/>\n'


def to_urdf(spec: CraneSpec) -> str:
    """URDF text of the crane described by ``spec`` (see the module docstring for the tree)."""
    spec.validate()
    rope, hook, h = spec.rope, spec.hook, spec.height
    seg = rope.length / rope.n_links
    seg_mass = rope.mass_per_length * seg
    span = spec.span if spec.span > 0 else max(spec.trolley.upper - spec.trolley.lower, 1.0)
    girder = max(0.02 * span, 0.02)
    leg = (girder, girder, h)
    parts = [f'<?xml version="1.0"?>\n<robot name={quoteattr(spec.name)} '
             f'xmlns:crane_pin="{NAMESPACE}">\n',
             '  <link name="world">\n',
             _visual(_box((spec.gantry.upper - spec.gantry.lower + span * 0.2, girder, girder)),
                     ((spec.gantry.upper + spec.gantry.lower) / 2, -span / 2 - girder, 0.0),
                     "rail"),
             _visual(_box((spec.gantry.upper - spec.gantry.lower + span * 0.2, girder, girder)),
                     ((spec.gantry.upper + spec.gantry.lower) / 2, span / 2 + girder, 0.0),
                     "rail"),
             '  </link>\n',
             _axis_joint("gantry_travel", "world", "gantry", (0, 0, 0), (1, 0, 0), spec.gantry),
             '  <link name="gantry">\n',
             _box_inertial(spec.gantry.mass, (girder * 2, span, h), (0, 0, h / 2)),
             _visual(_box(leg), (0, -span / 2 - girder, h / 2), "steel"),
             _visual(_box(leg), (0, span / 2 + girder, h / 2), "steel"),
             _visual(_box((girder * 2, span + 2 * girder, girder)), (0, 0, h + girder), "steel"),
             '  </link>\n',
             _axis_joint("trolley_travel", "gantry", "trolley", (0, 0, h), (0, 1, 0),
                         spec.trolley)]
    t = girder * 1.5
    parts += ['  <link name="trolley">\n', _box_inertial(spec.trolley.mass, (t, t, t)),
              _visual(_box((t, t, t * 0.6)), (0, 0, t * 0.3), "trolley"), '  </link>\n']
    if spec.ropes is not None and spec.ropes.multi:
        # Imported here: multirope builds on this module's element helpers.
        from crane_pin.description.multirope import multirope_links

        return "".join(parts + multirope_links(spec) + ['</robot>\n'])

    parent = "trolley"
    offset = 0.0
    for i in range(1, rope.n_links + 1):
        gimbal, link = f"rope_{i}_gimbal", f"rope_{i}"
        damping = rope.pivot_damping if i == 1 else rope.internal_damping
        parts.append(_joint(f"rope_{i}_sway_x", "revolute", parent, gimbal, (0, 0, offset),
                            (0, -1, 0), -rope.swing_limit, rope.swing_limit, 0.0, 100.0,
                            damping))
        parts.append(f'  <link name="{gimbal}"/>\n')
        parts.append(_joint(f"rope_{i}_sway_y", "revolute", gimbal, link, (0, 0, 0),
                            (1, 0, 0), -rope.swing_limit, rope.swing_limit, 0.0, 100.0,
                            damping))
        radius = max(rope.diameter / 2, 1e-3)
        cylinder = f'<cylinder radius="{_f(radius)}" length="{_f(seg)}"/>'
        if i == 1 and spec.hoist is not None:
            # The hoisted segment: massless frame; its rope mass sits at the lower end.
            parts += [f'  <link name="{link}">\n',
                      _visual(cylinder, (0, 0, -seg / 2), "rope"), '  </link>\n']
            hs = spec.hoist
            parts.append(_joint("hoist", "prismatic", link, "rope_1_lower", (0, 0, 0),
                                (0, 0, -1), hs.min_length, hs.max_length, hs.force_limit,
                                hs.speed_limit, hs.viscous, hs.coulomb))
            lower = ['  <link name="rope_1_lower">\n']
            if seg_mass > 0:
                lower.append(_inertial(seg_mass, (0, 0, 0), 0.0, 0.0, 0.0))
            if rope.diameter > 0:
                lower.append(_aero(rope.drag_coefficient * rope.diameter * seg))
            parts += lower + ['  </link>\n']
            parent, offset = "rope_1_lower", 0.0
            continue
        body = [f'  <link name="{link}">\n']
        if seg_mass > 0:
            rod = seg_mass * (seg * seg / 12 + radius * radius / 4)
            body.append(_inertial(seg_mass, (0, 0, -seg / 2), rod, rod,
                                  seg_mass * radius * radius / 2))
        body.append(_visual(cylinder, (0, 0, -seg / 2), "rope"))
        if rope.diameter > 0:
            body.append(_aero(rope.drag_coefficient * rope.diameter * seg))
        parts += body + ['  </link>\n']
        parent, offset = link, -seg

    parts.append(_joint("hook_mount", "fixed", parent, "hook", (0, 0, offset)))
    parts.append('  <link name="hook">\n')
    if hook.point_mass:
        parts.append(_inertial(hook.mass, (0, 0, 0), 0.0, 0.0, 0.0))
    else:
        parts.append(_box_inertial(hook.mass, hook.size))
    parts.append(_visual(_box(hook.size), (0, 0, 0), "hook"))
    if hook.cda > 0:
        parts.append(_aero(hook.cda))
    parts.append('  </link>\n')
    if spec.hoist is not None:
        # The hoist joint's value is the segment length; record where a simulation starts.
        parts.append(f'  <crane_pin:initial_position joint="hoist" value="{_f(seg)}"/>\n')
    parts.append('</robot>\n')
    return "".join(parts)
