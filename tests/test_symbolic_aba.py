"""The CasADi ABA twin equals pin.aba on random states, efforts and local external forces."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from crane_pin.exceptions import SymbolicError
from crane_pin.symbolic import symbolic_aba, symbolic_kinematics


def _link(name: str, mass: float, com: str, rpy: str = "0 0 0") -> str:
    return f"""
  <link name="{name}">
    <inertial>
      <origin xyz="{com}" rpy="{rpy}"/>
      <mass value="{mass}"/>
      <inertia ixx="{0.3 * mass}" ixy="{0.01 * mass}" ixz="{-0.02 * mass}"
               iyy="{0.25 * mass}" iyz="{0.015 * mass}" izz="{0.2 * mass}"/>
    </inertial>
  </link>"""


def _joint(name: str, kind: str, parent: str, child: str, axis: str, xyz: str,
           rpy: str = "0 0 0") -> str:
    return f"""
  <joint name="{name}" type="{kind}">
    <parent link="{parent}"/><child link="{child}"/>
    <origin xyz="{xyz}" rpy="{rpy}"/>
    <axis xyz="{axis}"/>
    <limit lower="-100" upper="100" effort="1e9" velocity="1e3"/>
  </joint>"""


def crane_chain_urdf(n_pairs: int, hoist_after: int | None = None) -> str:
    """world -> gantry (prismatic x) -> trolley (prismatic y) -> n_pairs of rope links, each a
    revolute about -y then about +x; optional prismatic 'hoist' along -z after pair hoist_after."""
    parts = ['<robot name="chain">', '  <link name="world"/>',
             _link("gantry", 50.0, "0.1 0 0.2"), _link("trolley", 20.0, "0 0.1 -0.1"),
             _joint("gantry_x", "prismatic", "world", "gantry", "1 0 0", "0 0 10"),
             _joint("trolley_y", "prismatic", "gantry", "trolley", "0 1 0", "0.2 0 -0.3",
                    "0 0 0.3")]
    parent = "trolley"
    for k in range(n_pairs):
        # tilted origins so that every placement has a non-trivial rotation and translation
        parts += [_link(f"rope{k}_a", 0.5, "0.01 0.02 -0.05"),
                  _link(f"rope{k}_b", 1.0 + 0.3 * k, "0.02 -0.01 -0.5", "0.1 0.2 0.3"),
                  _joint(f"rope{k}_ry", "revolute", parent, f"rope{k}_a", "0 -1 0",
                         "0.01 0 -0.1" if k == 0 else "0 0.02 -1.0", "0.05 -0.02 0.1"),
                  _joint(f"rope{k}_rx", "revolute", f"rope{k}_a", f"rope{k}_b", "1 0 0",
                         "0 0 -0.01")]
        parent = f"rope{k}_b"
        if hoist_after is not None and k == hoist_after:
            parts += [_link("hook", 5.0, "0 0 -0.2"),
                      _joint("hoist", "prismatic", parent, "hook", "0 0 -1", "0 0 -0.5")]
            parent = "hook"
    parts.append("</robot>")
    return "\n".join(parts)


MODELS = {
    "one_pair": crane_chain_urdf(1),
    "eight_links_with_hoist": crane_chain_urdf(4, hoist_after=1),
    "sixteen_links_with_hoist": crane_chain_urdf(8, hoist_after=3),
}


def _random_inputs(model: pin.Model, rng: np.random.Generator):
    q = rng.uniform(-1.0, 1.0, model.nq)
    v = rng.uniform(-2.0, 2.0, model.nv)
    tau = rng.uniform(-50.0, 50.0, model.nv)
    fext = rng.uniform(-20.0, 20.0, (6, model.njoints - 1))
    return q, v, tau, fext


@pytest.mark.parametrize("name", MODELS)
def test_aba_matches_pinocchio(name):
    model = pin.buildModelFromXML(MODELS[name])
    model.armature[:] = np.linspace(0.0, 0.3, model.nv)  # pin.aba adds armature to D
    data = model.createData()
    f = symbolic_aba(model)
    assert f.name() == "aba" and f.size_out(0) == (model.nv, 1)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q, v, tau, fext = _random_inputs(model, rng)
        forces = pin.StdVec_Force()
        forces.append(pin.Force.Zero())
        for j in range(model.njoints - 1):
            forces.append(pin.Force(fext[:, j]))
        expected = pin.aba(model, data, q, v, tau, forces)
        got = np.asarray(f(q, v, tau, fext)).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-10,
                                   atol=1e-10 * np.max(np.abs(expected)))


CART_PENDULUM = """
<robot name="cart_pendulum">
  <link name="world"/>
  <link name="cart"><inertial><origin xyz="0 0 0"/><mass value="{M}"/>
    <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="bob"><inertial><origin xyz="0 0 -{L}"/><mass value="{m}"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="{Iyy}" iyz="0" izz="0.1"/></inertial></link>
  <joint name="x" type="prismatic"><parent link="world"/><child link="cart"/>
    <axis xyz="1 0 0"/><limit lower="-10" upper="10" effort="1e6" velocity="10"/></joint>
  <joint name="theta" type="revolute"><parent link="cart"/><child link="bob"/>
    <axis xyz="0 1 0"/><limit lower="-10" upper="10" effort="1e6" velocity="10"/></joint>
</robot>"""


def test_aba_matches_cart_pendulum_closed_form():
    """Lagrange equations of a cart (mass M) with a pendulum (bob m at distance L, inertia Iyy
    about its CoM, rotation about +y so the bob sits at x - L sin(theta), z = -L cos(theta)):
    (M + m) xdd - m L (cos th thdd - sin th thd^2) = F
    (m L^2 + Iyy) thdd - m L cos th xdd + m g L sin th = tau."""
    M, m, L, Iyy, g = 7.0, 2.0, 1.5, 0.3, 9.81
    model = pin.buildModelFromXML(CART_PENDULUM.format(M=M, m=m, L=L, Iyy=Iyy))
    f = symbolic_aba(model)
    rng = np.random.default_rng(1)
    for _ in range(10):
        th, xd, thd, F, tau = rng.uniform(-2, 2, 5)
        c, s = np.cos(th), np.sin(th)
        mass = np.array([[M + m, -m * L * c], [-m * L * c, m * L**2 + Iyy]])
        rhs = np.array([F - m * L * s * thd**2, tau - m * g * L * s])
        expected = np.linalg.solve(mass, rhs)
        got = np.asarray(f([0.3, th], [xd, thd], [F, tau], np.zeros((6, 2)))).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_kinematics_matches_pinocchio():
    model = pin.buildModelFromXML(MODELS["eight_links_with_hoist"])
    data = model.createData()
    kin = symbolic_kinematics(model)
    rng = np.random.default_rng(3)
    n = model.njoints - 1
    for _ in range(10):
        q, v, _, _ = _random_inputs(model, rng)
        points = rng.uniform(-1.0, 1.0, (3, n))
        rot, trans, pos, vel = (np.asarray(x) for x in kin(q, v, points))
        pin.forwardKinematics(model, data, q, v)
        for j in range(n):
            oMi = data.oMi[j + 1]
            np.testing.assert_allclose(rot[:, 3 * j:3 * j + 3], oMi.rotation, atol=1e-12)
            np.testing.assert_allclose(trans[:, j], oMi.translation, atol=1e-12)
            np.testing.assert_allclose(pos[:, j], oMi.act(points[:, j]), atol=1e-12)
            # point velocity: world-aligned linear velocity of the point, via pin's frame tools
            v_local = data.v[j + 1]
            expected = oMi.rotation @ (v_local.linear + np.cross(v_local.angular, points[:, j]))
            np.testing.assert_allclose(vel[:, j], expected, atol=1e-12)


def test_point_velocity_is_time_derivative_of_position():
    """Independent check of the velocity output: finite difference of the position output."""
    model = pin.buildModelFromXML(MODELS["eight_links_with_hoist"])
    kin = symbolic_kinematics(model)
    rng = np.random.default_rng(5)
    q, v, _, _ = _random_inputs(model, rng)
    points = rng.uniform(-1.0, 1.0, (3, model.njoints - 1))
    h = 1e-6
    pos_plus = np.asarray(kin(q + h * v, v, points)[2])
    pos_minus = np.asarray(kin(q - h * v, v, points)[2])
    vel = np.asarray(kin(q, v, points)[3])
    np.testing.assert_allclose(vel, (pos_plus - pos_minus) / (2 * h), atol=1e-6)


def test_continuous_joint_supported():
    urdf = crane_chain_urdf(1).replace('type="revolute"', 'type="continuous"', 1)
    model = pin.buildModelFromXML(urdf)
    assert any(model.joints[i].nq == 2 for i in range(1, model.njoints))
    data = model.createData()
    rng = np.random.default_rng(11)
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    _, v, tau, fext = _random_inputs(model, rng)
    forces = pin.StdVec_Force()
    for j in range(model.njoints):
        forces.append(pin.Force.Zero() if j == 0 else pin.Force(fext[:, j - 1]))
    expected = pin.aba(model, data, q, v, tau, forces)
    got = np.asarray(symbolic_aba(model)(q, v, tau, fext)).ravel()
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)


def test_unsupported_joint_raises_with_name_and_type():
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(SymbolicError, match="ball.*JointModelSpherical"):
        symbolic_aba(model)


def test_jacobian_matches_finite_difference():
    model = pin.buildModelFromXML(MODELS["one_pair"])
    f = symbolic_aba(model)
    q = ca.SX.sym("q", model.nq)
    v = ca.SX.sym("v", model.nv)
    tau = ca.SX.sym("tau", model.nv)
    fext = ca.SX.sym("fext", 6, model.njoints - 1)
    jac = ca.Function("j", [q, v, tau, fext], [ca.jacobian(f(q, v, tau, fext), v)])
    rng = np.random.default_rng(2)
    qn, vn, taun, fn = _random_inputs(model, rng)
    h = 1e-6
    fd = np.column_stack([
        (np.asarray(f(qn, vn + h * e, taun, fn)) - np.asarray(f(qn, vn - h * e, taun, fn))).ravel()
        / (2 * h) for e in np.eye(model.nv)])
    np.testing.assert_allclose(np.asarray(jac(qn, vn, taun, fn)), fd, rtol=1e-6, atol=1e-6)
