"""Crane specs and the URDF generated from them.

The generated URDF is checked with an independent parser (yourdfpy): it parses, validates, forms
one tree rooted at ``world``, and carries the spec's masses, limits and friction. The committed
copies in ``urdf/`` must equal the generator's output for every shipped crane.
"""

from __future__ import annotations

import dataclasses
import io
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
import yourdfpy

from crane_pin.description import (
    AxisSpec,
    CraneSpec,
    HoistSpec,
    HookSpec,
    RopeSpec,
    shipped_crane_names,
    shipped_spec,
    to_urdf,
)
from crane_pin.exceptions import DescriptionError

REPO = Path(__file__).resolve().parents[1]
#: single-rope (tree) cranes; the multi-rope ones have their own tests
SHIPPED = ["inteco_3d_crane", "shipyard_gantry", "shipyard_gantry_chain"]


def _axis(**kw) -> AxisSpec:
    base = dict(mass=100.0, lower=-10.0, upper=10.0, force_limit=1e4, speed_limit=1.0)
    return AxisSpec(**(base | kw))


def _spec(**kw) -> CraneSpec:
    base = dict(name="probe", height=12.0, gantry=_axis(mass=1000.0), trolley=_axis(),
                rope=RopeSpec(length=8.0), hook=HookSpec(mass=500.0, point_mass=True))
    return CraneSpec(**(base | kw))


def _parse(urdf: str) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(io.StringIO(urdf), build_scene_graph=False, load_meshes=False)


def test_shipped_crane_names():
    assert set(SHIPPED) <= set(shipped_crane_names())
    assert shipped_crane_names() == sorted(shipped_crane_names())


@pytest.mark.parametrize("name", shipped_crane_names())
def test_committed_urdf_equals_generator(name):
    committed = (REPO / "urdf" / f"{name}.urdf").read_text()
    assert committed == to_urdf(shipped_spec(name)), (
        f"urdf/{name}.urdf is stale: regenerate it from crane_pin/data/specs/{name}.yaml")


def test_every_committed_urdf_is_a_shipped_crane():
    assert sorted(p.stem for p in (REPO / "urdf").glob("*.urdf")) == shipped_crane_names()


@pytest.mark.parametrize("name", SHIPPED)
def test_generated_urdf_parses_as_one_tree_with_spec_limits(name):
    spec = shipped_spec(name)
    robot = _parse(to_urdf(spec))
    assert robot.validate()
    assert robot.robot.name == spec.name
    # one tree: every link but the root has exactly one parent joint, the root is 'world'
    children = [j.child for j in robot.robot.joints]
    assert len(children) == len(set(children))
    roots = set(robot.link_map) - set(children)
    assert roots == {"world"}
    n = spec.rope.n_links
    sways = [f"rope_{i}_sway_{a}" for i in range(1, n + 1) for a in "xy"]
    expected = ["gantry_travel", "trolley_travel"] + sways[:2]
    expected += (["hoist"] if spec.hoist else []) + sways[2:]
    assert robot.actuated_joint_names == expected
    for jname, axis_spec, axis in (("gantry_travel", spec.gantry, [1, 0, 0]),
                                   ("trolley_travel", spec.trolley, [0, 1, 0])):
        joint = robot.joint_map[jname]
        assert joint.type == "prismatic"
        np.testing.assert_array_equal(joint.axis, axis)
        assert (joint.limit.lower, joint.limit.upper) == (axis_spec.lower, axis_spec.upper)
        assert joint.limit.effort == axis_spec.force_limit
        assert joint.limit.velocity == axis_spec.speed_limit
        assert float(joint.dynamics.damping) == axis_spec.viscous
        assert float(joint.dynamics.friction) == axis_spec.coulomb
    for i in range(1, n + 1):
        sx, sy = robot.joint_map[f"rope_{i}_sway_x"], robot.joint_map[f"rope_{i}_sway_y"]
        np.testing.assert_array_equal(sx.axis, [0, -1, 0])
        np.testing.assert_array_equal(sy.axis, [1, 0, 0])
        for joint in (sx, sy):
            assert joint.type == "revolute"
            assert (joint.limit.lower, joint.limit.upper) == (-spec.rope.swing_limit,
                                                              spec.rope.swing_limit)
    if spec.hoist:
        hoist = robot.joint_map["hoist"]
        assert hoist.type == "prismatic"
        np.testing.assert_array_equal(hoist.axis, [0, 0, -1])
        assert (hoist.limit.lower, hoist.limit.upper) == (spec.hoist.min_length,
                                                          spec.hoist.max_length)
        assert hoist.limit.effort == spec.hoist.force_limit
    # the suspension point sits at the spec's height above the rails
    np.testing.assert_allclose(robot.joint_map["trolley_travel"].origin[:3, 3],
                               [0, 0, spec.height])


@pytest.mark.parametrize("name", SHIPPED)
def test_generated_urdf_masses_add_up_to_the_spec(name):
    spec = shipped_spec(name)
    robot = _parse(to_urdf(spec))
    masses = {link.name: link.inertial.mass for link in robot.robot.links
              if link.inertial is not None}
    rope_mass = spec.rope.mass_per_length * spec.rope.length
    expected = spec.gantry.mass + spec.trolley.mass + rope_mass + spec.hook.mass
    assert math.isclose(sum(masses.values()), expected, rel_tol=1e-12)
    assert masses["hook"] == spec.hook.mass


def test_rope_links_are_uniform_rods():
    spec = _spec(rope=RopeSpec(length=9.0, n_links=3, mass_per_length=20.0, diameter=0.1))
    robot = _parse(to_urdf(spec))
    seg, m = 3.0, 60.0
    r = 0.05
    for i in (1, 2, 3):
        inertial = robot.link_map[f"rope_{i}"].inertial
        assert inertial.mass == pytest.approx(m)
        np.testing.assert_allclose(inertial.origin[:3, 3], [0, 0, -seg / 2])
        rod = m * (seg**2 / 12 + r**2 / 4)  # solid cylinder about a transverse axis
        np.testing.assert_allclose(np.diag(inertial.inertia), [rod, rod, m * r**2 / 2])
    for i in (2, 3):  # each link hangs from the end of the one above
        np.testing.assert_allclose(robot.joint_map[f"rope_{i}_sway_x"].origin[:3, 3],
                                   [0, 0, -seg])
    np.testing.assert_allclose(robot.joint_map["hook_mount"].origin[:3, 3], [0, 0, -seg])


def test_yaml_round_trip_preserves_the_spec(tmp_path):
    spec = shipped_spec("inteco_3d_crane")
    path = tmp_path / "copy.yaml"
    path.write_text(spec.to_yaml())
    assert CraneSpec.from_yaml(path) == spec


# ------------------------------------------------------------------------ bad input


@pytest.mark.parametrize("section, field, value", [
    ("gantry", "mass", 0.0), ("gantry", "mass", -5.0), ("trolley", "mass", math.nan),
    ("hook", "mass", 0.0), ("hook", "mass", -1.0), ("rope", "length", 0.0),
    ("rope", "length", -3.0), ("rope", "length", math.inf), ("rope", "n_links", 0),
    ("rope", "mass_per_length", -1.0), ("gantry", "force_limit", 0.0),
])
def test_impossible_values_name_section_field_and_value(section, field, value):
    spec = _spec()
    part = dataclasses.replace(getattr(spec, section), **{field: value})
    with pytest.raises(DescriptionError) as err:
        dataclasses.replace(spec, **{section: part})
    msg = str(err.value)
    assert section in msg and f"'{field}'" in msg and repr(value) in msg


def test_inverted_travel_limits():
    with pytest.raises(DescriptionError, match=r"trolley.*lower=5\.0.*upper=-5\.0"):
        _spec(trolley=_axis(lower=5.0, upper=-5.0))


def test_rope_longer_than_the_height():
    with pytest.raises(DescriptionError, match=r"rope length 12\.5 m.*height 12\.0"):
        _spec(rope=RopeSpec(length=12.5))


def test_hoist_initial_length_outside_its_limits():
    hoist = HoistSpec(min_length=1.0, max_length=5.0, force_limit=100.0, speed_limit=1.0)
    with pytest.raises(DescriptionError, match=r"hoist.*8\.0.*\[1\.0, 5\.0\]"):
        _spec(hoist=hoist)


def test_yaml_errors_name_the_file_and_field(tmp_path):
    good = shipped_spec("shipyard_gantry").to_dict()
    bad = tmp_path / "bad_mass.yaml"
    bad.write_text(yaml.safe_dump(good | {"hook": good["hook"] | {"mass": -20.0}}))
    with pytest.raises(DescriptionError) as err:
        CraneSpec.from_yaml(bad)
    assert str(bad) in str(err.value) and "hook" in str(err.value) and "-20.0" in str(err.value)

    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("name: x\nheigth: 3\n")
    with pytest.raises(DescriptionError, match=r"unknown\.yaml.*unknown field.*heigth"):
        CraneSpec.from_yaml(unknown)

    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [unclosed\n")
    with pytest.raises(DescriptionError, match=r"broken\.yaml: not valid YAML"):
        CraneSpec.from_yaml(broken)

    missing = tmp_path / "missing.yaml"
    missing.write_text("name: x\nheight: 3\n")
    with pytest.raises(DescriptionError, match=r"missing\.yaml: missing field.*gantry"):
        CraneSpec.from_yaml(missing)

    with pytest.raises(DescriptionError, match=r"nowhere\.yaml: cannot read"):
        CraneSpec.from_yaml(tmp_path / "nowhere.yaml")


def test_non_numeric_field_is_reported():
    with pytest.raises(DescriptionError, match=r"rope.*'length' must be a number.*'long'"):
        CraneSpec.from_dict(shipped_spec("shipyard_gantry").to_dict()
                            | {"rope": {"length": "long"}})


def test_unknown_shipped_crane_lists_the_shipped_ones():
    with pytest.raises(DescriptionError, match=r"unknown crane 'tower'.*shipyard_gantry"):
        shipped_spec("tower")
