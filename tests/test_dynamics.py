"""CraneDynamics: friction, wind drag as Pinocchio external forces, and the wind forms it takes.

The drag check is independent of :class:`WindDrag`'s bookkeeping: the drag points' positions and
Jacobians come from closed-form geometry (one link) or from Pinocchio Jacobians of frames placed
here at the link centres of mass (chain); the force ``½ ρ C_D A |w − v_p| (w − v_p)`` is
computed here, mapped with ``Σ Jᵀ F`` into joint torques, and the accelerations are solved from
``M v̇ = τ − h`` (CRBA and RNEA, not ABA).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from crane_pin.description import shipped_spec
from crane_pin.dynamics import AIR_DENSITY, CraneDynamics, JointFriction
from crane_pin.model import load
from crane_pin.wind import PowerLawProfile, ProfiledWind
from crane_pin.wind.constant import ConstantWind

RNG = np.random.default_rng(7)


@pytest.fixture(scope="module")
def gantry():
    return CraneDynamics(load("shipyard_gantry"))


@pytest.fixture(scope="module")
def chain():
    return CraneDynamics(load("shipyard_gantry_chain"))


def _random_state(crane, rng, speed: float = 1.0):
    q = crane.q0.copy()
    rope = [crane.q_index(j) for j in crane.roles.rope_joints]
    q[rope] = rng.uniform(-0.4, 0.4, len(rope))
    q[:2] = rng.uniform(-5.0, 5.0, 2)
    v = rng.uniform(-speed, speed, crane.nv)
    return q, v


def _accel_from_torques(model, q, v, tau):
    """``v̇ = M⁻¹ (τ − h(q, v))`` with CRBA and RNEA."""
    data = model.createData()
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    bias = pin.rnea(model, data, q, v, np.zeros(model.nv))
    return np.linalg.solve(mass, tau - bias)


def _drag(cda: float, wind_xy, point_velocity) -> np.ndarray:
    rel = np.array([wind_xy[0], wind_xy[1], 0.0]) - point_velocity
    return 0.5 * AIR_DENSITY * cda * np.linalg.norm(rel) * rel


def _single_link_point(q, height: float, r: float) -> np.ndarray:
    """World position of the point ``r`` down a single rope link (closed form).

    ``sway_x`` turns about −y, then ``sway_y`` about +x:
    ``p = (x + r sin θx cos θy, y + r sin θy, h − r cos θx cos θy)``.
    """
    x, y, tx, ty = q
    return np.array([x + r * math.sin(tx) * math.cos(ty), y + r * math.sin(ty),
                     height - r * math.cos(tx) * math.cos(ty)])


def _jacobian(fun, q, eps: float = 1e-7) -> np.ndarray:
    return np.column_stack([(fun(q + e) - fun(q - e)) / (2 * eps) for e in np.eye(len(q)) * eps])


# ------------------------------------------------------------------------ friction


def test_joint_torques_are_motor_force_plus_urdf_friction(gantry):
    spec = shipped_spec("shipyard_gantry")
    v = np.array([0.3, -0.002, 0.05, -0.1])
    u = np.array([1234.0, -567.0])
    vs = gantry.friction.coulomb_velocity
    expected = np.array([
        u[0] - spec.gantry.viscous * v[0] - spec.gantry.coulomb * math.tanh(v[0] / vs),
        u[1] - spec.trolley.viscous * v[1] - spec.trolley.coulomb * math.tanh(v[1] / vs),
        -spec.rope.pivot_damping * v[2],
        -spec.rope.pivot_damping * v[3],
    ])
    np.testing.assert_allclose(gantry.joint_torques(v, u), expected, rtol=1e-14)


def test_friction_rejects_a_non_positive_smoothing_velocity(gantry):
    with pytest.raises(ValueError, match="coulomb_velocity must be > 0, got 0.0"):
        JointFriction(gantry.model, 0.0)


# ------------------------------------------------------------------------ drag


def test_single_link_drag_forces_and_accelerations_from_closed_form_geometry(gantry):
    spec = shipped_spec("shipyard_gantry")
    crane, h, length = gantry.crane, spec.height, spec.rope.length
    bodies = {"hook": (length, spec.hook.cda),
              "rope_1": (length / 2, spec.rope.drag_coefficient * spec.rope.diameter * length)}
    assert sorted(b.name for b in crane.drag_bodies) == sorted(bodies)
    for _ in range(20):
        q, v = _random_state(crane, RNG)
        u = RNG.uniform(-2e4, 2e4, 2)
        wind = RNG.uniform(-20.0, 20.0, 2)
        tau = gantry.joint_torques(v, u)
        forces = []
        for body in crane.drag_bodies:
            r, cda = bodies[body.name]
            jac = _jacobian(lambda s, r=r: _single_link_point(s, h, r), q)
            force = _drag(cda, wind, jac @ v)
            forces.append(force)
            tau = tau + jac.T @ force
        np.testing.assert_allclose(gantry.drag_forces(q, v, wind), forces, rtol=1e-7, atol=1e-6)
        np.testing.assert_allclose(gantry.acceleration(q, v, u, wind),
                                   _accel_from_torques(gantry.model, q, v, tau),
                                   rtol=1e-6, atol=1e-9)


def test_chain_drag_equals_jacobian_transpose_of_the_forces(chain):
    """fext in pin.aba ≡ adding Σ Jᵀ F to the joint torques, on the 8-link chain with a
    height-dependent wind evaluated at each drag point."""
    crane, model = chain.crane, chain.model
    spec = shipped_spec("shipyard_gantry_chain")
    seg = spec.rope.length / spec.rope.n_links
    rope_cda = spec.rope.drag_coefficient * spec.rope.diameter * seg
    points = {f"rope_{i}": (np.array([0, 0, -seg / 2]), rope_cda)
              for i in range(1, spec.rope.n_links + 1)}
    points["hook"] = (np.zeros(3), spec.hook.cda)
    wind = ProfiledWind(ConstantWind(15.0, 60.0), PowerLawProfile(0.14, 10.0))
    data = model.createData()
    for _ in range(5):
        q, v = _random_state(crane, RNG, speed=0.5)
        u = RNG.uniform(-2e4, 2e4, 2)
        t = float(RNG.uniform(0, 100))
        pin.computeJointJacobians(model, data, q)
        pin.forwardKinematics(model, data, q, v)
        tau = chain.joint_torques(v, u)
        for name, (com, cda) in points.items():
            body = model.frames[model.getFrameId(name, pin.FrameType.BODY)]
            placement = body.placement * pin.SE3(np.eye(3), com)
            jac = pin.getFrameJacobian(model, data, body.parentJoint, placement,
                                       pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
            height = (data.oMi[body.parentJoint] * placement).translation[2]
            force = _drag(cda, wind.velocity(t, height), jac @ v)
            tau = tau + jac.T @ force
        np.testing.assert_allclose(chain.acceleration(q, v, u, wind, t),
                                   _accel_from_torques(model, q, v, tau), rtol=1e-7, atol=1e-9)


def test_still_air_drag_opposes_the_motion_and_dissipates(gantry):
    for _ in range(10):
        q, v = _random_state(gantry.crane, RNG)
        forces = gantry.drag_forces(q, v, None)
        data = gantry.model.createData()
        pin.forwardKinematics(gantry.model, data, q, v)
        for body, force in zip(gantry.crane.drag_bodies, forces):
            vel = pin.getFrameVelocity(gantry.model, data, body.frame,
                                       pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear
            # F = −½ρ C_D A |v| v: antiparallel to v, magnitude quadratic in |v|
            np.testing.assert_allclose(force, -0.5 * AIR_DENSITY * body.cda
                                       * np.linalg.norm(vel) * vel, rtol=1e-10, atol=1e-12)


def test_wind_forms_agree(gantry):
    q, v = _random_state(gantry.crane, RNG)
    u = np.array([100.0, -50.0])
    w = np.array([6.0, -8.0])
    field = ConstantWind(10.0, math.degrees(math.atan2(-8.0, 6.0)))
    per_body = np.tile(w, (len(gantry.drag), 1))
    a = gantry.acceleration(q, v, u, w)
    np.testing.assert_allclose(gantry.acceleration(q, v, u, field), a, rtol=1e-12)
    np.testing.assert_allclose(gantry.acceleration(q, v, u, per_body), a, rtol=1e-12)
    # per-body wind really is per body: wind on the hook only differs from wind everywhere
    only_hook = np.zeros_like(per_body)
    only_hook[[b.name == "hook" for b in gantry.crane.drag_bodies]] = w
    assert not np.allclose(gantry.acceleration(q, v, u, only_hook), a)


def test_rhs_stacks_velocity_and_acceleration(gantry):
    q, v = _random_state(gantry.crane, RNG)
    u = np.array([1e4, 0.0])
    x = np.concatenate([q, v])
    np.testing.assert_array_equal(gantry.rhs(0.0, x, u, None),
                                  np.concatenate([v, gantry.acceleration(q, v, u)]))


def test_no_drag_bodies_is_plain_aba():
    from crane_pin.description import to_urdf
    from crane_pin.model import load_urdf_string

    spec = shipped_spec("inteco_3d_crane")
    spec.hook.cda = 0.0
    dyn = CraneDynamics(load_urdf_string(to_urdf(spec), "no_drag"))
    assert len(dyn.drag) == 0
    q, v = _random_state(dyn.crane, RNG, speed=0.2)
    u = np.array([3.0, -2.0, 1.0])
    # the random travel (±5 m) lies past the lab crane's ±0.3 m: its rail-end buffers push
    tau = dyn.joint_torques(v, u) + dyn.carriages.torque(q, v)
    np.testing.assert_allclose(dyn.acceleration(q, v, u, np.array([30.0, 0.0])),
                               _accel_from_torques(dyn.model, q, v, tau), rtol=1e-9, atol=1e-9)
