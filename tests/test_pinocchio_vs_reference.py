"""Pinocchio crane dynamics (CraneDynamics, pin.aba) equal the analytic reference ODEs.

The cranes are built from a :class:`CraneSpec` with a massless rope and a point-mass hook, so
they are exactly the reference models: a planar pendulum, the damped wind-loaded hook, and the
INTECO 8-state (no hoist, or hoist locked) and 10-state (hoist) crane. Joint order of every crane
here: gantry_travel (x), trolley_travel (y), rope_1_sway_x, rope_1_sway_y[, hoist (R)].
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from crane_pin.description import AxisSpec, CraneSpec, HoistSpec, HookSpec, RopeSpec, to_urdf
from crane_pin.dynamics import CraneDynamics
from crane_pin.model import load, load_urdf_string
from crane_pin.reference import (
    IntecoParams,
    WindLoadedHook,
    chain_frequencies,
    hold_length_input,
    inteco_from_joint,
    pendulum_rhs,
    rhs8,
    rhs10,
    rod_chain_frequencies,
)

P = IntecoParams()
RNG_SEED = 20240601
N_STATES = 200


def _axis(mass: float) -> AxisSpec:
    return AxisSpec(mass=mass, lower=-50.0, upper=50.0, force_limit=1e6, speed_limit=10.0)


def _dynamics(
    rope_length: float,
    hook_mass: float,
    gantry_mass: float = 30.0,
    trolley_mass: float = 10.0,
    cda: float = 0.0,
    pivot_damping: float = 0.0,
    hoist: bool = False,
) -> CraneDynamics:
    """Frictionless crane, massless single-link rope, point-mass hook."""
    spec = _spec(rope_length, hook_mass, gantry_mass, trolley_mass, cda, pivot_damping, hoist)
    return CraneDynamics(load_urdf_string(to_urdf(spec), "reference_twin"))


def _spec(
    rope_length: float,
    hook_mass: float,
    gantry_mass: float = 30.0,
    trolley_mass: float = 10.0,
    cda: float = 0.0,
    pivot_damping: float = 0.0,
    hoist: bool = False,
    n_links: int = 1,
    mass_per_length: float = 0.0,
    diameter: float = 0.0,
) -> CraneSpec:
    """Frictionless crane with a point-mass hook; the rope is ``n_links`` uniform rods."""
    return CraneSpec(
        name="reference_twin",
        height=rope_length + 5.0,
        gantry=_axis(gantry_mass),
        trolley=_axis(trolley_mass),
        rope=RopeSpec(
            length=rope_length,
            n_links=n_links,
            mass_per_length=mass_per_length,
            diameter=diameter,
            pivot_damping=pivot_damping,
            swing_limit=3.0,
        ),
        hook=HookSpec(mass=hook_mass, size=(0.1, 0.1, 0.1), cda=cda, point_mass=True),
        hoist=HoistSpec(
            min_length=0.05, max_length=rope_length + 4.0, force_limit=1e6, speed_limit=10.0
        )
        if hoist
        else None,
    )


def _inteco_dynamics(hoist: bool) -> CraneDynamics:
    return _dynamics(P.R, P.m_c, gantry_mass=P.m_s, trolley_mass=P.m_w, hoist=hoist)


def _accel_with_travel_prescribed(dyn, q, v, travel_accel, wind=None) -> np.ndarray:
    """Joint accelerations when the motors make gantry and trolley accelerate as prescribed.

    ``v̇`` is affine in the motor forces, so three ABA calls give the map and one 2x2 solve the
    forces; this holds the pivot's motion exactly without touching the model.
    """
    base = dyn.acceleration(q, v, np.zeros(dyn.nu), wind)
    gain = np.column_stack(
        [dyn.acceleration(q, v, e, wind) - base for e in np.eye(dyn.nu)[:, :2].T]
    )
    forces = np.linalg.solve(gain[:2], np.asarray(travel_accel) - base[:2])
    u = np.zeros(dyn.nu)
    u[:2] = forces
    return dyn.acceleration(q, v, u, wind)


def _random_inteco(rng) -> tuple[np.ndarray, float, float, float]:
    """Random 10-state inside the INTECO swing limits, and random net inputs N1, N2, N3."""
    x = np.array(
        [
            rng.uniform(-0.35, 0.35), rng.uniform(-0.5, 0.5),
            rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5),
            rng.uniform(math.pi / 4, 3 * math.pi / 4), rng.uniform(-3.0, 3.0),
            rng.uniform(-math.pi / 4, math.pi / 4), rng.uniform(-3.0, 3.0),
            rng.uniform(0.16, 0.98), rng.uniform(-0.5, 0.5),
        ]
    )  # fmt: skip
    N1, N2 = rng.uniform(-5.0, 5.0, size=2)
    N3 = P.g + rng.uniform(-5.0, 5.0)
    return x, N1, N2, N3


def _joint_state(x: np.ndarray, hoist: bool) -> tuple[np.ndarray, np.ndarray]:
    """INTECO state → crane (q, v), using β = θx, α = π/2 − θy."""
    y, dy, xw, dx, a, da, b, db = x[:8]
    tx, ty, dtx, dty = b, 0.5 * math.pi - a, db, -da
    q, v = [xw, y, tx, ty], [dx, dy, dtx, dty]
    if hoist:
        q.append(x[8])
        v.append(x[9])
    return np.array(q), np.array(v)


def _inteco_accel(acc: np.ndarray) -> np.ndarray:
    """Crane joint accelerations → INTECO (ÿ_w, ẍ_w, α̈, β̈[, R̈]) (α̈ = −θ̈y, β̈ = θ̈x)."""
    out = [acc[1], acc[0], -acc[3], acc[2]]
    return np.array(out + list(acc[4:5]))


# ---------------------------------------------------------------- planar pendulum


def test_conversion_helper_matches_state_mapping():
    """The mapping used below is the module's documented one."""
    assert inteco_from_joint(0.2, -0.1, 0.3, 0.4) == pytest.approx(
        (0.5 * math.pi + 0.1, -0.4, 0.2, 0.3)
    )


def test_pendulum_on_fixed_and_accelerating_trolley():
    r, m = 3.0, 7.0
    dyn = _dynamics(r, m)
    rng = np.random.default_rng(RNG_SEED)
    for i in range(N_STATES):
        theta, dtheta = rng.uniform(-1.4, 1.4), rng.uniform(-2.0, 2.0)
        a = 0.0 if i % 2 == 0 else rng.uniform(-3.0, 3.0)  # half fixed, half accelerating pivot
        q = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), theta, 0.0])
        v = np.array([rng.uniform(-1, 1), 0.0, dtheta, 0.0])
        acc = _accel_with_travel_prescribed(dyn, q, v, [a, 0.0])
        expected = pendulum_rhs(0.0, np.array([theta, dtheta]), r, P.g, a)[1]
        assert acc[2] == pytest.approx(expected, abs=1e-9)
        assert abs(acc[3]) < 1e-9  # stays in the x–z plane


# ---------------------------------------------------------------- damped wind-loaded hook


def test_damped_wind_loaded_hook_full_drag():
    m, r, k, cda = 12.0, 4.0, 35.0, 1.3
    dyn = _dynamics(r, m, cda=cda, pivot_damping=k)
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(N_STATES):
        w = rng.uniform(-25.0, 25.0)
        theta, dtheta = rng.uniform(-1.2, 1.2), rng.uniform(-2.0, 2.0)
        hook = WindLoadedHook(m=m, r=r, k=k, cd_area=cda, wind=w, vertical_drag=True)
        q = np.array([0.0, 0.0, theta, 0.0])
        v = np.array([0.0, 0.0, dtheta, 0.0])
        acc = _accel_with_travel_prescribed(dyn, q, v, [0.0, 0.0], wind=np.array([w, 0.0]))
        assert acc[2] == pytest.approx(hook.rhs(0.0, [theta, dtheta])[1], abs=1e-9)
        assert abs(acc[3]) < 1e-9


def test_damped_wind_loaded_hook_horizontal_drag_at_rest_states():
    """The textbook horizontal-drag law agrees with the 3-D drag body whenever θ̇ = 0."""
    m, r, k, cda = 12.0, 4.0, 35.0, 1.3
    dyn = _dynamics(r, m, cda=cda, pivot_damping=k)
    rng = np.random.default_rng(RNG_SEED + 2)
    for _ in range(50):
        w, theta = rng.uniform(-25.0, 25.0), rng.uniform(-1.2, 1.2)
        hook = WindLoadedHook(m=m, r=r, k=k, cd_area=cda, wind=w)
        q = np.array([0.0, 0.0, theta, 0.0])
        acc = _accel_with_travel_prescribed(dyn, q, np.zeros(4), [0.0, 0.0], np.array([w, 0.0]))
        assert acc[2] == pytest.approx(hook.rhs(0.0, [theta, 0.0])[1], abs=1e-9)


def test_hook_static_angle_is_a_pinocchio_equilibrium():
    m, r, cda, w = 12.0, 4.0, 1.3, 15.0
    dyn = _dynamics(r, m, cda=cda, pivot_damping=10.0)
    theta_ss = WindLoadedHook(m=m, r=r, k=10.0, cd_area=cda, wind=w).static_angle()
    q = np.array([0.0, 0.0, theta_ss, 0.0])
    acc = _accel_with_travel_prescribed(dyn, q, np.zeros(4), [0.0, 0.0], np.array([w, 0.0]))
    assert abs(acc[2]) < 1e-12


# ---------------------------------------------------------------- INTECO 8-state and 10-state


def test_inteco_eight_state_crane_without_hoist():
    dyn = _inteco_dynamics(hoist=False)
    rng = np.random.default_rng(RNG_SEED + 3)
    for _ in range(N_STATES):
        x, N1, N2, _ = _random_inteco(rng)
        q, v = _joint_state(x, hoist=False)
        acc = dyn.acceleration(q, v, np.array([(P.m_w + P.m_s) * N2, P.m_w * N1]))
        expected = rhs8(x[:8], N1, N2, P)[[1, 3, 5, 7]]
        np.testing.assert_allclose(_inteco_accel(acc), expected, rtol=0, atol=1e-9)


def test_inteco_eight_state_hoist_locked():
    """A hoisted crane with its hoist joint locked by pin.buildReducedModel."""
    full = _inteco_dynamics(hoist=True).model
    hoist = full.getJointId("hoist")
    q_ref = pin.neutral(full)
    q_ref[full.joints[hoist].idx_q] = P.R
    model = pin.buildReducedModel(full, [hoist], q_ref)
    data = model.createData()
    rng = np.random.default_rng(RNG_SEED + 4)
    for _ in range(N_STATES):
        x, N1, N2, _ = _random_inteco(rng)
        q, v = _joint_state(x, hoist=False)
        tau = np.array([(P.m_w + P.m_s) * N2, P.m_w * N1, 0.0, 0.0])
        acc = pin.aba(model, data, q, v, tau)
        expected = rhs8(x[:8], N1, N2, P)[[1, 3, 5, 7]]
        np.testing.assert_allclose(_inteco_accel(acc), expected, rtol=0, atol=1e-9)


def test_inteco_ten_state_with_hoist():
    dyn = _inteco_dynamics(hoist=True)
    rng = np.random.default_rng(RNG_SEED + 5)
    for _ in range(N_STATES):
        x, N1, N2, N3 = _random_inteco(rng)
        q, v = _joint_state(x, hoist=True)
        # rope tension m_c N3 pulls the hook up the rope, i.e. against the hoist coordinate R
        u = np.array([(P.m_w + P.m_s) * N2, P.m_w * N1, -P.m_c * N3])
        acc = dyn.acceleration(q, v, u)
        expected = rhs10(x, N1, N2, N3, P)[[1, 3, 5, 7, 9]]
        np.testing.assert_allclose(_inteco_accel(acc), expected, rtol=0, atol=1e-9)


def test_inteco_ten_state_rope_held_is_eight_state():
    dyn = _inteco_dynamics(hoist=True)
    rng = np.random.default_rng(RNG_SEED + 6)
    for _ in range(50):
        x, N1, N2, _ = _random_inteco(rng)
        x[9] = 0.0
        N3 = hold_length_input(x, N1, N2, P)
        q, v = _joint_state(x, hoist=True)
        u = np.array([(P.m_w + P.m_s) * N2, P.m_w * N1, -P.m_c * N3])
        acc = dyn.acceleration(q, v, u)
        assert abs(acc[4]) < 1e-9
        expected = rhs8(x[:8], N1, N2, IntecoParams(R=x[8]))[[1, 3, 5, 7]]
        np.testing.assert_allclose(_inteco_accel(acc)[:4], expected, rtol=0, atol=1e-9)


def test_shipped_inteco_crane_with_friction_folded_into_net_inputs():
    """The shipped INTECO crane (URDF friction on) equals rhs10 with N = (F − T(v))/m."""
    dyn = CraneDynamics(load("inteco_3d_crane", drag={"hook": 0.0}))
    assert dyn.crane.actuators == ("gantry", "trolley", "hoist")
    friction = dyn.friction
    rng = np.random.default_rng(RNG_SEED + 7)
    for _ in range(N_STATES):
        x, *_ = _random_inteco(rng)
        q, v = _joint_state(x, hoist=True)
        F = rng.uniform(-30.0, 30.0, size=3)  # gantry, trolley, hoist motor forces [N]
        tau_f = friction.torque(v)  # viscous + smoothed Coulomb, per joint
        N2 = (F[0] + tau_f[0]) / (P.m_w + P.m_s)
        N1 = (F[1] + tau_f[1]) / P.m_w
        N3 = -(F[2] + tau_f[4]) / P.m_c
        acc = dyn.acceleration(q, v, F)
        expected = rhs10(x, N1, N2, N3, P)[[1, 3, 5, 7, 9]]
        np.testing.assert_allclose(_inteco_accel(acc), expected, rtol=0, atol=1e-9)


# ---------------------------------------------------------------- multi-link rope: normal modes


def _pinocchio_sway_x_frequencies(spec: CraneSpec) -> np.ndarray:
    """Small-oscillation frequencies [rad/s] of the rope in the x–z plane, trolley locked.

    ``M`` from CRBA and ``K = ∂g/∂q`` from Pinocchio's gravity derivatives at the hanging rest
    state, restricted to the ``sway_x`` joints (x–z and y–z swings decouple there).
    """
    crane = load_urdf_string(to_urdf(spec), "chain_twin")
    model, data = crane.model, crane.model.createData()
    q = pin.neutral(model)
    idx = [crane.v_index(f"rope_{i}_sway_x") for i in range(1, spec.rope.n_links + 1)]
    M = pin.crba(model, data, q)[np.ix_(idx, idx)]
    K = pin.computeGeneralizedGravityDerivatives(model, data, q)[np.ix_(idx, idx)]
    return np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real))


@pytest.mark.parametrize("n_links", [1, 3, 6])
def test_rod_chain_with_hook_modes_equal_reference_eigenproblem(n_links):
    L, mu, d, hook = 20.0, 40.0, 0.3, 500.0
    spec = _spec(L, hook, n_links=n_links, mass_per_length=mu, diameter=d)
    link = L / n_links
    m_rod = mu * link
    masses = np.full(n_links, m_rod)
    com = np.full(n_links, 0.5)
    inertias = np.full(n_links, m_rod * (link**2 / 12 + (d / 2) ** 2 / 4))  # URDF rod inertia
    # last link: rod plus the point-mass hook at its end, as one rigid body
    m_last = m_rod + hook
    c = (0.5 * m_rod + hook) / m_last
    masses[-1], com[-1] = m_last, c
    inertias[-1] += m_rod * ((0.5 - c) * link) ** 2 + hook * ((1.0 - c) * link) ** 2
    expected = chain_frequencies(np.full(n_links, link), masses, com, inertias, P.g)
    np.testing.assert_allclose(_pinocchio_sway_x_frequencies(spec), expected, rtol=1e-9)


def test_rod_chain_with_negligible_hook_matches_the_rod_table():
    """Physics reference §6.4 rod-chain table, N = 5: 1.2038, 2.8571, 4.8489, 7.4603 √(g/L)."""
    L = 50.0
    spec = _spec(L, 1e-9, n_links=5, mass_per_length=10.0)
    w = _pinocchio_sway_x_frequencies(spec) / math.sqrt(P.g / L)
    np.testing.assert_allclose(w[:4], [1.2038, 2.8571, 4.8489, 7.4603], atol=5e-5)
    np.testing.assert_allclose(w, rod_chain_frequencies(5, L) / math.sqrt(P.g / L), rtol=1e-7)
