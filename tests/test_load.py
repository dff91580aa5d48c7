"""Loading cranes into Pinocchio: shipped names, URDF files, role maps, and bad input.

The user URDF below is written by hand with foreign names (``rail_travel``, ``crab_travel``,
``upper_*``, ``lower_*``, ``block``): a point-mass double pendulum (m1 at the end of the upper
link, m2 the block) hung from a trolley. It is loaded through a role map and its normal modes,
measured from simulated hook motion, match the analytic double pendulum (docs/physics.md §6.3).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from crane_pin.description import shipped_spec
from crane_pin.exceptions import DescriptionError, RoleError
from crane_pin.model import load, load_urdf_string
from crane_pin.simulation import simulate

G = 9.81
L1 = L2 = 2.0
M1 = M2 = 50.0
HEIGHT = 6.0
ROLES = {"gantry": "rail_travel", "trolley": "crab_travel", "hook": "block"}


def _revolute(name: str, parent: str, child: str, z: float, axis: str) -> str:
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
            f'<limit lower="-2" upper="2" effort="0" velocity="10"/></joint>')


def _point(mass: float, z: float) -> str:
    return (f'<inertial><origin xyz="0 0 {z}"/><mass value="{mass}"/>'
            '<inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial>')


def foreign_urdf(m1: float = M1, m2: float = M2, block_mass: str | None = None) -> str:
    """Point-mass double pendulum under a very heavy (practically fixed) bridge and crab."""
    heavy = _point(1e12, 0.0)
    return f"""<?xml version="1.0"?>
<robot name="yard_crane">
  <link name="world"/>
  <joint name="rail_travel" type="prismatic"><parent link="world"/><child link="bridge"/>
    <axis xyz="1 0 0"/><limit lower="-20" upper="20" effort="5000" velocity="1"/></joint>
  <link name="bridge">{heavy}</link>
  <joint name="crab_travel" type="prismatic"><parent link="bridge"/><child link="crab"/>
    <origin xyz="0 0 {HEIGHT}"/><axis xyz="0 1 0"/>
    <limit lower="-5" upper="5" effort="3000" velocity="1"/></joint>
  <link name="crab">{heavy}</link>
  {_revolute("upper_swing_a", "crab", "upper_cardan", 0.0, "0 -1 0")}
  <link name="upper_cardan"/>
  {_revolute("upper_swing_b", "upper_cardan", "upper_rope", 0.0, "1 0 0")}
  <link name="upper_rope">{_point(m1, -L1)}</link>
  {_revolute("lower_swing_a", "upper_rope", "lower_cardan", -L1, "0 -1 0")}
  <link name="lower_cardan"/>
  {_revolute("lower_swing_b", "lower_cardan", "lower_rope", 0.0, "1 0 0")}
  <link name="lower_rope"/>
  <joint name="block_pin" type="fixed"><parent link="lower_rope"/><child link="block"/>
    <origin xyz="0 0 {-L2}"/></joint>
  <link name="block">{_point(m2, 0.0) if block_mass is None else
      f'<inertial><mass value="{block_mass}"/></inertial>'}</link>
</robot>
"""


def test_shipped_crane_structure_and_rest_state():
    for name in ("inteco_3d_crane", "shipyard_gantry", "shipyard_gantry_chain"):
        spec = shipped_spec(name)
        crane = load(name)
        n = spec.rope.n_links
        hoist = spec.hoist is not None
        assert crane.nq == crane.nv == 2 + 2 * n + hoist
        assert crane.actuators == (("gantry", "trolley", "hoist") if hoist
                                   else ("gantry", "trolley"))
        assert len(crane.roles.rope_joints) == 2 * n
        rope_mass = spec.rope.mass_per_length * spec.rope.length
        assert crane.suspended_mass == pytest.approx(spec.hook.mass + rope_mass, rel=1e-12)
        np.testing.assert_allclose(crane.hook_position(crane.q0),
                                   [0, 0, spec.height - spec.rope.length], atol=1e-12)
        np.testing.assert_allclose(crane.force_limits,
                                   [spec.gantry.force_limit, spec.trolley.force_limit]
                                   + ([spec.hoist.force_limit] if hoist else []))
        # drag bodies: the hook and every rope segment with a diameter
        cdas = {b.name: b.cda for b in crane.drag_bodies}
        assert cdas.pop("hook") == spec.hook.cda
        seg = spec.rope.length / n
        expected = spec.rope.drag_coefficient * spec.rope.diameter * seg
        assert all(c == pytest.approx(expected) for c in cdas.values())
        assert len(cdas) == (n if spec.rope.diameter > 0 else 0)


def test_shipped_gantry_friction_reaches_the_model():
    crane = load("shipyard_gantry")
    spec = shipped_spec("shipyard_gantry")
    g, t = crane.v_index("gantry_travel"), crane.v_index("trolley_travel")
    assert crane.model.damping[g] == spec.gantry.viscous
    assert crane.model.friction[t] == spec.trolley.coulomb
    assert crane.model.damping[crane.v_index("rope_1_sway_x")] == spec.rope.pivot_damping


def test_urdf_file_and_name_agree(tmp_path):
    from crane_pin.description import to_urdf

    path = tmp_path / "gantry.urdf"
    path.write_text(to_urdf(shipped_spec("shipyard_gantry")))
    from_file, shipped = load(path), load("shipyard_gantry")
    assert from_file.source == str(path)
    assert from_file.joint_names == shipped.joint_names
    np.testing.assert_array_equal(from_file.model.inertias[-1].inertia,
                                  shipped.model.inertias[-1].inertia)


def test_hoist_starts_at_the_recorded_rope_length():
    crane = load("inteco_3d_crane")
    spec = shipped_spec("inteco_3d_crane")
    assert crane.q0[crane.q_index("hoist")] == spec.rope.length
    assert crane.rope_length(crane.q0) == pytest.approx(spec.rope.length, abs=1e-12)


# --------------------------------------------------------------- user URDF, role map


def test_foreign_urdf_through_a_role_map(tmp_path):
    path = tmp_path / "yard.urdf"
    path.write_text(foreign_urdf())
    crane = load(path, roles=ROLES, drag={"block": 2.5})
    assert crane.actuators == ("gantry", "trolley")
    assert crane.roles.names == ROLES
    names = [crane.model.names[j] for j in crane.roles.rope_joints]
    assert names == ["upper_swing_a", "upper_swing_b", "lower_swing_a", "lower_swing_b"]
    assert crane.suspended_mass == M1 + M2
    np.testing.assert_allclose(crane.hook_position(crane.q0), [0, 0, HEIGHT - L1 - L2])
    assert [(b.name, b.cda) for b in crane.drag_bodies] == [("block", 2.5)]
    np.testing.assert_allclose(crane.force_limits, [5000, 3000])
    # both links swung by 0.3 rad towards +x: hook at (L1+L2) sin 0.3 ahead of the trolley
    q = crane.q0.copy()
    q[crane.q_index("upper_swing_a")] = 0.3
    np.testing.assert_allclose(crane.sway_angles(q), [0.3, 0.0], atol=1e-12)


def _zero_crossing_period(t: np.ndarray, x: np.ndarray) -> float:
    """Mean period from the linearly interpolated upward zero crossings of ``x``."""
    i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    crossings = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    assert len(crossings) >= 3
    return float((crossings[-1] - crossings[0]) / (len(crossings) - 1))


@pytest.mark.parametrize("mode", [0, 1])
def test_foreign_double_pendulum_normal_modes(mode):
    """Equal masses, equal lengths: ω² = (g/l)(2 ∓ √2), ω = 0.765367, 1.847759 √(g/l)."""
    crane = load_urdf_string(foreign_urdf(), "yard", roles=ROLES)
    omega = [0.765367, 1.847759][mode] * math.sqrt(G / L1)
    # absolute-angle mode shape of the equal double pendulum: θ2/θ1 = ±√2 (in phase, anti)
    ratio = [math.sqrt(2.0), -math.sqrt(2.0)][mode]
    a = 1e-3
    q0 = {"upper_swing_a": a, "lower_swing_a": a * (ratio - 1.0)}  # joint 2 is relative
    period = 2 * math.pi / omega
    # a fine step, so RK4's phase error (~(ωh)⁴/120) stays far below the tolerance
    traj = simulate(crane, duration=6 * period, q0=q0, dt=period / 100)
    hook_x = traj.hook[:, 0]
    assert _zero_crossing_period(traj.t, hook_x) == pytest.approx(period, rel=1e-5)
    # a pure mode stays pure: the shape ratio holds along the run
    th1 = traj.joint("upper_swing_a")[0]
    th2 = th1 + traj.joint("lower_swing_a")[0]
    big = np.abs(th1) > 0.5 * a
    np.testing.assert_allclose(th2[big] / th1[big], ratio, rtol=2e-3)


# ----------------------------------------------------------------------- bad input


def test_malformed_xml_names_the_source(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(DescriptionError, match=r"broken\.urdf: malformed XML"):
        load(path)


def test_non_urdf_xml_names_the_root_element():
    with pytest.raises(DescriptionError, match=r"page\.html: not a URDF.*<html>"):
        load_urdf_string("<html><body/></html>", "page.html")


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(DescriptionError, match=r"nowhere\.urdf: no such URDF file.*shipyard"):
        load(tmp_path / "nowhere.urdf")


def test_foreign_urdf_without_role_map_names_role_and_joints():
    with pytest.raises(RoleError) as err:
        load_urdf_string(foreign_urdf(), "yard.urdf")
    msg = str(err.value)
    assert "yard.urdf" in msg and "'gantry'" in msg and "gantry_travel" in msg
    assert "rail_travel" in msg  # lists the joints the URDF has


@pytest.mark.parametrize("roles, pattern", [
    (ROLES | {"trolley": "crab_drive"}, r"role 'trolley'.*'crab_drive'"),
    (ROLES | {"hook": "hook_block"}, r"role 'hook'.*'hook_block'.*links:.*block"),
    (ROLES | {"hoist": "winch"}, r"role 'hoist'.*'winch'"),
    (ROLES | {"winch": "x"}, r"unknown role.*winch"),
    (ROLES | {"trolley": "upper_swing_a"}, r"role 'trolley'.*'upper_swing_a'.*prismatic"),
    (ROLES | {"hook": "bridge"}, r"hook link 'bridge' does not hang below"),
])
def test_bad_role_maps(roles, pattern):
    with pytest.raises(RoleError, match=pattern):
        load_urdf_string(foreign_urdf(), "yard.urdf", roles=roles)


@pytest.mark.parametrize("m1, block, pattern", [
    (-5.0, None, r"link 'upper_rope'.*mass must be finite and >= 0, got -5\.0"),
    (M1, "-1", r"link 'block'.*>= 0, got -1\.0"),
    (M1, "nan", r"link 'block'.*got nan"),
    (M1, "heavy", r"link 'block'.*'heavy' is not a number"),
    (M1, "0", r"hook link 'block' carries no mass"),
])
def test_bad_masses_name_the_link_and_value(m1, block, pattern):
    with pytest.raises(DescriptionError, match=pattern):
        load_urdf_string(foreign_urdf(m1=m1, block_mass=block), "yard.urdf", roles=ROLES)


def test_zero_length_rope_is_rejected():
    urdf = foreign_urdf().replace(f'<origin xyz="0 0 {-L1}"/><axis', '<origin xyz="0 0 0"/><axis')
    urdf = urdf.replace(f'<origin xyz="0 0 {-L2}"/>', '<origin xyz="0 0 0"/>')
    with pytest.raises(DescriptionError, match=r"yard\.urdf: rope length .* must be > 0"):
        load_urdf_string(urdf, "yard.urdf", roles=ROLES)


def test_bad_drag_override():
    with pytest.raises(DescriptionError, match=r"drag given for link 'sail'"):
        load_urdf_string(foreign_urdf(), "yard.urdf", roles=ROLES, drag={"sail": 1.0})
    with pytest.raises(DescriptionError, match=r"link 'block'.*cda.*got -2\.0"):
        load_urdf_string(foreign_urdf(), "yard.urdf", roles=ROLES, drag={"block": -2.0})


def _probe_crane():
    """Two 4 m rope rods (20 kg/m, Ø 0.1 m, C_D 1.2) and a 500 kg point hook (C_D A 3 m²)."""
    from crane_pin.description import AxisSpec, CraneSpec, HookSpec, RopeSpec, to_urdf

    def axis(**kw):
        return AxisSpec(**(dict(mass=100.0, lower=-10.0, upper=10.0, force_limit=1e4,
                                speed_limit=1.0) | kw))

    spec = CraneSpec(name="probe", height=12.0, gantry=axis(mass=1000.0), trolley=axis(),
                     rope=RopeSpec(length=8.0, n_links=2, mass_per_length=20.0, diameter=0.1,
                                   drag_coefficient=1.2),
                     hook=HookSpec(mass=500.0, point_mass=True, cda=3.0))
    return load_urdf_string(to_urdf(spec))


def test_pendulum_moments_closed_forms():
    crane = _probe_crane()
    mom = crane.pendulum_moments()
    link = 80.0   # 20 kg/m × 4 m, centres at 2 m and 6 m below the pivot
    own = link * (3 * 0.05 ** 2 + 4.0 ** 2) / 12   # solid cylinder about a diameter
    assert mom.mass == pytest.approx(2 * link + 500.0, rel=1e-12)
    assert mom.first == pytest.approx(link * (2 + 6) + 500.0 * 8, rel=1e-12)
    assert mom.inertia == pytest.approx(link * (4 + 36) + 2 * own + 500.0 * 64, rel=1e-12)
    rod_cda = 1.2 * 0.1 * 4.0
    assert mom.drag == pytest.approx(rod_cda * (2 + 6) + 3.0 * 8, rel=1e-12)
    assert mom.height == pytest.approx(12.0)
    assert mom.length == pytest.approx(mom.inertia / mom.first)
    # point masses of the hand-written URDF: S = m1 L1 + m2 (L1 + L2), I = m1 L1² + m2 (L1 + L2)²
    foreign = load_urdf_string(foreign_urdf(), roles=ROLES)
    fm = foreign.pendulum_moments()
    assert fm.first == pytest.approx(M1 * L1 + M2 * (L1 + L2), rel=1e-12)
    assert fm.inertia == pytest.approx(M1 * L1 ** 2 + M2 * (L1 + L2) ** 2, rel=1e-12)
    assert fm.drag == 0.0


def test_gravity_is_the_models():
    crane = _probe_crane()
    assert crane.gravity == pytest.approx(G)
    crane.model.gravity.linear = np.array([0.0, 0.0, -3.71])
    assert crane.gravity == pytest.approx(3.71)


@pytest.mark.parametrize("name", ["shipyard_gantry_chain", "shipyard_gantry_2rope"])
def test_chord_angles_match_finite_differences_of_sway_angles(name):
    import pinocchio as pin

    crane = load(name)
    rng = np.random.default_rng(7)
    q = crane.q0.copy()
    if not crane.closures:   # bend the chain; a multi-rope block must keep its loops closed
        q[[crane.q_index(j) for j in crane.roles.rope_joints]] += rng.uniform(
            -0.3, 0.3, len(crane.roles.rope_joints))
    v = rng.normal(0.0, 0.3, crane.nv)

    def chord(qq):
        # a = sway_x; tan c = d_y / √(d_x² + d_z²) = tan(sway_y) cos(sway_x)
        sx, sy = crane.sway_angles(qq)
        return np.array([sx, math.atan(math.tan(sy) * math.cos(sx))])

    angles, rates = crane.chord_angles(q, v)
    np.testing.assert_allclose(angles, chord(q), atol=1e-12)
    h = 1e-6
    fd = (chord(pin.integrate(crane.model, q, h * v))
          - chord(pin.integrate(crane.model, q, -h * v))) / (2 * h)
    np.testing.assert_allclose(rates, fd, rtol=1e-6, atol=1e-8)
    assert np.abs(rates).max() > 1e-3   # the check is not trivially zero
