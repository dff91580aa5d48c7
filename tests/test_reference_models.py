"""Checks of the analytic reference models against closed forms and the physics reference tables."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from crane_pin.reference import (
    IntecoParams,
    WindLoadedHook,
    chain_frequencies,
    double_pendulum_frequencies,
    exact_period,
    hanging_chain_frequencies,
    hold_length_input,
    hook_offset_from_joint,
    inteco_from_joint,
    joint_from_inteco,
    linear_pendulum_rhs,
    lumped_chain_frequencies,
    payload_offset,
    pendulum_energy,
    pendulum_rhs,
    rhs8,
    rhs10,
    rod_chain_frequencies,
    rope_hook_frequencies,
    small_angle_period,
    static_drag_angle,
)

G = 9.81
TIGHT = dict(method="DOP853", rtol=1e-12, atol=1e-12)


def _random_inteco_state(rng: np.random.Generator) -> np.ndarray:
    """A 10-state inside the INTECO swing limits (α ∈ [45°, 135°], |β| <= 45°)."""
    return np.array(
        [
            rng.uniform(-0.35, 0.35),
            rng.uniform(-0.5, 0.5),
            rng.uniform(-0.3, 0.3),
            rng.uniform(-0.5, 0.5),
            rng.uniform(math.pi / 4, 3 * math.pi / 4),
            rng.uniform(-3.0, 3.0),
            rng.uniform(-math.pi / 4, math.pi / 4),
            rng.uniform(-3.0, 3.0),
            rng.uniform(0.16, 0.98),
            rng.uniform(-0.5, 0.5),
        ]
    )


# ---------------------------------------------------------------- single pendulum (§6.1, §6.2)

PERIOD_TABLE = [  # θ0 [deg], T/T0 (physics reference §6.1)
    (5, 1.000476),
    (10, 1.001907),
    (20, 1.007669),
    (30, 1.017409),
    (45, 1.039973),
    (60, 1.073182),
    (90, 1.180341),
    (120, 1.372881),
    (170, 2.439363),
]


def test_small_angle_period_value():
    assert small_angle_period(1.0, G) == pytest.approx(2.00607, abs=5e-6)


@pytest.mark.parametrize(("theta0_deg", "ratio"), PERIOD_TABLE)
def test_exact_period_table(theta0_deg, ratio):
    r = 1.0
    T = exact_period(math.radians(theta0_deg), r, G)
    assert T / small_angle_period(r, G) == pytest.approx(ratio, abs=5e-7)


def test_exact_period_series_small_amplitude():
    theta0 = 0.05
    series = 1 + theta0**2 / 16 + 11 * theta0**4 / 3072
    assert exact_period(theta0, 1.0) / small_angle_period(1.0) == pytest.approx(series, rel=1e-9)


@pytest.mark.parametrize("theta0_deg", [30.0, 90.0, 150.0])
def test_integrated_period_matches_elliptic(theta0_deg):
    """Two successive upward zero crossings of the integrated ODE are one period apart."""
    r, theta0 = 2.0, math.radians(theta0_deg)

    def upward_crossing(t, x, r):
        return x[0]

    upward_crossing.direction = 1.0
    T = exact_period(theta0, r)
    sol = solve_ivp(
        pendulum_rhs, (0.0, 2.2 * T), [theta0, 0.0], args=(r,), events=upward_crossing, **TIGHT
    )
    t_up = sol.t_events[0]  # first upward crossing at 3T/4, the next at 7T/4
    assert t_up[1] - t_up[0] == pytest.approx(T, rel=1e-9)


def test_energy_conserved_undamped_pendulum():
    r, m = 1.5, 3.0
    x0 = [1.2, 0.4]
    t_end = 10 * exact_period(1.3, r)
    sol = solve_ivp(pendulum_rhs, (0.0, t_end), x0, args=(r,), dense_output=True, **TIGHT)
    E = pendulum_energy(sol.y, r, m)
    E0 = pendulum_energy(np.array(x0), r, m)
    assert np.max(np.abs(E - E0)) / abs(E0) < 1e-9


def test_moving_pivot_equilibrium_angle():
    """A steadily accelerating pivot holds the pendulum at θ = −atan(a/g)."""
    r, a = 0.8, 2.5
    theta_eq = -math.atan(a / G)
    assert pendulum_rhs(0.0, np.array([theta_eq, 0.0]), r, a=a)[1] == pytest.approx(0.0, abs=1e-14)
    assert pendulum_rhs(0.0, np.array([theta_eq + 0.01, 0.0]), r, a=a)[1] < 0.0


def test_linear_pendulum_matches_cosine():
    r, theta0 = 0.7, 0.3
    w = math.sqrt(G / r)
    t = np.linspace(0.0, 5.0, 51)
    sol = solve_ivp(linear_pendulum_rhs, (0.0, 5.0), [theta0, 0.0], args=(r,), t_eval=t, **TIGHT)
    np.testing.assert_allclose(sol.y[0], theta0 * np.cos(w * t), atol=1e-10)


def test_linear_pendulum_is_jacobian_of_nonlinear():
    r, a, h = 0.9, 0.0, 1e-7
    for th, dth in [(1e-3, 0.2), (-2e-3, -0.1)]:
        f_nl = pendulum_rhs(0.0, np.array([th, dth]), r, a=a)
        f_lin = linear_pendulum_rhs(0.0, np.array([th, dth]), r, a=a)
        assert f_nl[1] == pytest.approx(f_lin[1], rel=1e-5, abs=h)


# ---------------------------------------------------------------- damped wind-loaded hook (§6.5)


@pytest.mark.parametrize("vertical_drag", [False, True])
def test_hook_static_angle_after_long_integration(vertical_drag):
    hook = WindLoadedHook(
        m=10.0, r=2.0, k=20.0, cd_area=0.5, wind=10.0, vertical_drag=vertical_drag
    )
    force = 0.5 * 1.2 * 0.5 * 10.0**2  # ½ρC_DA w² [N]
    expected = math.atan(force / (10.0 * G))
    sol = solve_ivp(hook.rhs, (0.0, 150.0), [0.0, 0.0], method="DOP853", rtol=1e-10, atol=1e-12)
    assert sol.y[0, -1] == pytest.approx(expected, abs=1e-8)
    assert abs(sol.y[1, -1]) < 1e-8
    assert hook.static_angle() == pytest.approx(expected, rel=1e-14)
    assert static_drag_angle(force, 10.0) == pytest.approx(expected, rel=1e-14)


def test_hook_drag_uses_relative_velocity():
    hook = WindLoadedHook(m=5.0, r=1.0, k=0.0, cd_area=0.2, wind=lambda t: 3.0)
    theta = 0.4
    dtheta = 3.0 / (1.0 * math.cos(theta))  # hook moves horizontally with the wind: no drag
    np.testing.assert_allclose(hook.wind_force(0.0, theta, dtheta), [0.0, 0.0], atol=1e-12)
    # still air, hook moving at +2 m/s: drag ½ρC_DA·2² against the motion
    still = WindLoadedHook(m=5.0, r=1.0, k=0.0, cd_area=0.2, wind=0.0)
    assert still.wind_force(0.0, 0.0, 2.0)[0] == pytest.approx(-0.5 * 1.2 * 0.2 * 4.0)


def test_hook_full_drag_opposes_the_hook_velocity():
    """In still air the full-velocity drag is −½ρC_DA|v|v and dissipates ½ρC_DA|v|³."""
    hook = WindLoadedHook(m=5.0, r=1.5, k=0.0, cd_area=0.2, wind=0.0, vertical_drag=True)
    theta, dtheta = 0.6, -1.1
    v = 1.5 * dtheta * np.array([math.cos(theta), math.sin(theta)])
    f = hook.wind_force(0.0, theta, dtheta)
    np.testing.assert_allclose(f, -0.5 * 1.2 * 0.2 * np.linalg.norm(v) * v, rtol=1e-14)
    # power of the generalized force equals F·v
    q_wind = 5.0 * 1.5**2 * hook.rhs(0.0, [theta, dtheta])[1] + 5.0 * G * 1.5 * math.sin(theta)
    assert q_wind * dtheta == pytest.approx(-0.5 * 1.2 * 0.2 * np.linalg.norm(v) ** 3, rel=1e-12)


def test_hook_without_wind_and_damping_is_the_pendulum():
    hook = WindLoadedHook(m=2.0, r=1.3, k=0.0, cd_area=0.0)
    x = np.array([0.7, -0.4])
    np.testing.assert_allclose(hook.rhs(0.0, x), pendulum_rhs(0.0, x, 1.3), rtol=1e-15)


def test_hook_damping_dissipates_at_rate_k_dtheta_squared():
    hook = WindLoadedHook(m=2.0, r=1.3, k=0.8, cd_area=0.0)
    x = np.array([0.7, -0.4])
    # dE/dt = m r² θ̇ θ̈ + m g r sinθ θ̇ = −k θ̇²
    power = 2.0 * 1.3**2 * x[1] * hook.rhs(0.0, x)[1] + 2.0 * G * 1.3 * math.sin(x[0]) * x[1]
    assert power == pytest.approx(-0.8 * x[1] ** 2, rel=1e-12)


# ---------------------------------------------------------------- INTECO 8/10-state (§1.2, §1.3)


def test_eight_state_is_ten_state_with_rope_held():
    rng = np.random.default_rng(1)
    p = IntecoParams()
    worst = 0.0
    for _ in range(1000):
        x10 = _random_inteco_state(rng)
        x10[9] = 0.0  # Ṙ = 0: the rope is held, as in the 8-state model
        N1, N2 = rng.uniform(-5.0, 5.0, size=2)
        N3 = hold_length_input(x10, N1, N2, p)
        f10 = rhs10(x10, N1, N2, N3, p)
        assert abs(f10[9]) < 1e-12
        f8 = rhs8(x10[:8], N1, N2, IntecoParams(R=x10[8]))
        worst = max(worst, float(np.max(np.abs(f10[:8] - f8))))
    assert worst < 1e-12


def test_ten_state_hanging_at_rest():
    p = IntecoParams()
    x = np.array([0, 0, 0, 0, math.pi / 2, 0, 0, 0, 0.5, 0.0])
    f = rhs10(x, 0.0, 0.0, p.g, p)
    np.testing.assert_allclose(f, np.zeros(10), atol=1e-14)
    assert rhs10(x, 0.0, 0.0, 0.0, p)[9] == pytest.approx(p.g)  # R̈ = g − N3


def _inteco_energy(x: np.ndarray, N: tuple[float, float, float], p: IntecoParams) -> float:
    """Energy of the crane plus the potentials of the constant net forces [J].

    T = ½(m_w+m_s)ẋ_w² + ½m_w ẏ_w² + ½m_c|v_c|², V = m_c g z_c; constant forces
    m_w N1 (y), (m_w+m_s) N2 (x) and the rope tension m_c N3 (doing −m_c N3 dR) add potentials.
    """
    y, dy, xw, dx, a, da, b, db, R, dR = x
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    vc = np.array(
        [
            dx + dR * sa * sb + R * ca * sb * da + R * sa * cb * db,
            dy + dR * ca - R * sa * da,
            -dR * sa * cb - R * ca * cb * da + R * sa * sb * db,
        ]
    )
    zc = payload_offset(a, b, R)[2]
    kinetic = 0.5 * (p.m_w + p.m_s) * dx**2 + 0.5 * p.m_w * dy**2 + 0.5 * p.m_c * vc @ vc
    N1, N2, N3 = N
    work_potential = -p.m_w * N1 * y - (p.m_w + p.m_s) * N2 * xw + p.m_c * N3 * R
    return kinetic + p.m_c * p.g * zc + work_potential


def test_ten_state_conserves_energy_under_constant_net_forces():
    """Constant N1, N2, N3 are conservative forces, so the total energy must not drift."""
    p = IntecoParams()
    rng = np.random.default_rng(7)
    for _ in range(3):
        x0 = _random_inteco_state(rng)
        x0[[5, 7]] *= 0.3
        N = (rng.uniform(-1, 1), rng.uniform(-1, 1), p.g * rng.uniform(0.9, 1.1))
        sol = solve_ivp(lambda t, x, N=N: rhs10(x, *N, p), (0.0, 1.0), x0, **TIGHT)
        assert sol.success
        assert np.min(np.sin(sol.y[4])) > 0.3  # stayed away from the β singularity
        E = np.array([_inteco_energy(xi, N, p) for xi in sol.y.T])
        assert np.max(np.abs(E - E[0])) < 1e-9 * (1 + abs(E[0]))


def test_eight_state_conserves_energy_unforced():
    p = IntecoParams(R=0.6)
    x0 = np.array([0.0, 0.1, 0.0, -0.2, 1.2, 0.5, 0.3, -0.4])
    sol = solve_ivp(lambda t, x: rhs8(x, 0.0, 0.0, p), (0.0, 3.0), x0, **TIGHT)
    E = np.array([_inteco_energy(np.r_[xi, p.R, 0.0], (0, 0, 0), p) for xi in sol.y.T])
    assert np.max(np.abs(E - E[0])) < 1e-9 * (1 + abs(E[0]))


def test_joint_inteco_conversion_reproduces_hook_positions_and_velocities():
    rng = np.random.default_rng(3)
    for _ in range(200):
        tx, ty = rng.uniform(-1.2, 1.2, size=2)
        dtx, dty = rng.uniform(-2.0, 2.0, size=2)
        R = rng.uniform(0.2, 30.0)
        # URDF chain: sway_x about −y, then sway_y about +x, rope along −z
        rot = Rotation.from_rotvec([0.0, -tx, 0.0]) * Rotation.from_rotvec([ty, 0.0, 0.0])
        p_joint = rot.apply([0.0, 0.0, -R])
        np.testing.assert_allclose(hook_offset_from_joint(tx, ty, R), p_joint, atol=1e-12 * R)
        a, da, b, db = inteco_from_joint(tx, ty, dtx, dty)
        np.testing.assert_allclose(payload_offset(a, b, R), p_joint, atol=1e-12 * R)
        # velocities: the same hook displacement for a small step along the rates
        h = 1e-6
        v_joint = (hook_offset_from_joint(tx + h * dtx, ty + h * dty, R) - p_joint) / h
        v_inteco = (payload_offset(a + h * da, b + h * db, R) - p_joint) / h
        np.testing.assert_allclose(v_inteco, v_joint, atol=1e-8 * R)
        np.testing.assert_allclose(joint_from_inteco(a, da, b, db), (tx, ty, dtx, dty), atol=1e-15)
    # positive sway_x moves the hook towards +x, positive sway_y towards +y
    assert hook_offset_from_joint(0.1, 0.0, 1.0)[0] > 0
    assert hook_offset_from_joint(0.0, 0.1, 1.0)[1] > 0


# ---------------------------------------------------------------- normal modes (§6.3, §6.4)


def test_double_pendulum_equal_masses():
    length = 2.0
    w1, w2 = double_pendulum_frequencies(1.0, 1.0, length, length)
    scale = math.sqrt(G / length)
    assert w1 / scale == pytest.approx(0.765367, abs=5e-7)
    assert w2 / scale == pytest.approx(1.847759, abs=5e-7)


def test_double_pendulum_formula_matches_chain_eigenproblem_and_limit():
    m1, m2, l1, l2 = 3.0, 1.3, 2.0, 0.6
    w = double_pendulum_frequencies(m1, m2, l1, l2)
    w_chain = chain_frequencies([l1, l2], [m1, m2], [1.0, 1.0], [0.0, 0.0])
    np.testing.assert_allclose(w, w_chain, rtol=1e-12)
    w_lim = double_pendulum_frequencies(1.0, 1e-9, l1, l2)
    np.testing.assert_allclose(w_lim, [math.sqrt(G / l1), math.sqrt(G / l2)], rtol=1e-6)


LUMPED_TABLE = {
    1: [1.0],
    2: [1.0824, 2.6131],
    3: [1.1168, 2.6235, 4.3439],
    5: [1.1480, 2.6584, 4.2405, 5.9522],
    10: [1.1739, 2.7008, 4.2525, 5.8322],
    20: [1.1878, 2.7281, 4.2815, 5.8435],
    50: [1.1965, 2.7467, 4.3067, 5.8698],
    100: [1.1994, 2.7532, 4.3164, 5.8819],
}

ROD_TABLE = {
    1: [1.2247],
    2: [1.2101, 3.2459],
    3: [1.2061, 3.0000, 5.6676],
    5: [1.2038, 2.8571, 4.8489, 7.4603],
    10: [1.2028, 2.7867, 4.4843, 6.3629],
    20: [1.2025, 2.7670, 4.3714, 6.0392],
    50: [1.2024, 2.7612, 4.3345, 5.9223],
}


@pytest.mark.parametrize(("n", "table"), LUMPED_TABLE.items())
def test_lumped_chain_table(n, table):
    L = 3.0
    w = lumped_chain_frequencies(n, L) / math.sqrt(G / L)
    np.testing.assert_allclose(w[: len(table)], table, atol=5e-5)


@pytest.mark.parametrize(("n", "table"), ROD_TABLE.items())
def test_rod_chain_table(n, table):
    L = 3.0
    w = rod_chain_frequencies(n, L) / math.sqrt(G / L)
    np.testing.assert_allclose(w[: len(table)], table, atol=5e-5)


def test_single_rod_is_compound_pendulum():
    assert rod_chain_frequencies(1, 2.0)[0] == pytest.approx(math.sqrt(1.5 * G / 2.0), rel=1e-14)


@pytest.mark.parametrize(
    ("ratio", "mode1", "mode2", "tol2"),
    [
        (0.01, 1.0008, 31.4, 0.05),
        (0.1, 1.0078, 10.26, 0.005),
        (0.5, 1.0325, 5.18, 0.005),
        (1.0, 1.0539, 4.12, 0.005),
        (10.0, 1.1402, 2.85, 0.005),
    ],
)
def test_rope_hook_table(ratio, mode1, mode2, tol2):
    L, hook = 4.0, 2.0
    w = rope_hook_frequencies(10, ratio * hook, hook, L) / math.sqrt(G / L)
    assert w[0] == pytest.approx(mode1, abs=5e-5)
    assert w[1] == pytest.approx(mode2, abs=tol2)


def test_hanging_chain_bessel_values_and_convergence():
    L = 2.0
    w = hanging_chain_frequencies(5, L) / math.sqrt(G / L)
    np.testing.assert_allclose(w, [1.202413, 2.760039, 4.326864, 5.895767, 7.465459], atol=5e-7)
    # the discrete chains converge to it: lumped from below, rods from above (mode 1)
    assert lumped_chain_frequencies(100, L)[0] / math.sqrt(G / L) < w[0]
    assert rod_chain_frequencies(50, L)[0] / math.sqrt(G / L) > w[0]
    assert rod_chain_frequencies(200, L)[0] / math.sqrt(G / L) == pytest.approx(w[0], rel=1e-5)
