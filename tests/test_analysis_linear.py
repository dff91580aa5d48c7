"""Equilibrium, linearisation, transfer functions and ZOH models against closed forms.

The reference cranes are built from a CraneSpec with frictionless axes, a massless single-link
rope (no rope drag) and a point-mass hook, so the textbook cart–pendulum formulas hold exactly;
the A/B matrices are checked on the shipped cranes (rope mass, rope drag, friction, hoist)
against central differences of the nonlinear dynamics.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from crane_pin.analysis import (
    DrivenDynamics,
    dc_gain,
    discretize,
    equilibrium,
    linearize,
    modes,
    transfer_function,
)
from crane_pin.description import AxisSpec, CraneSpec, HookSpec, RopeSpec, to_urdf
from crane_pin.dynamics import CraneDynamics
from crane_pin.exceptions import AnalysisError
from crane_pin.model import load, load_urdf_string

G = 9.81
RHO = 1.2
R, M_HOOK, M_GANTRY, M_TROLLEY, CDA = 10.0, 50.0, 300.0, 100.0, 2.0


def _axis(mass: float) -> AxisSpec:
    return AxisSpec(mass=mass, lower=-50.0, upper=50.0, force_limit=1e6, speed_limit=10.0)


@pytest.fixture(scope="module")
def pendulum_crane():
    spec = CraneSpec(name="pendulum", height=R + 5.0, gantry=_axis(M_GANTRY),
                     trolley=_axis(M_TROLLEY), rope=RopeSpec(length=R, swing_limit=3.0),
                     hook=HookSpec(mass=M_HOOK, cda=CDA, point_mass=True))
    return load_urdf_string(to_urdf(spec), "pendulum")


def _central_jacobian(f, x, h):
    cols = []
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = h[k] if np.ndim(h) else h
        cols.append((f(x + e) - f(x - e)) / (2 * e[k]))
    return np.array(cols).T


@pytest.mark.parametrize("name", ["shipyard_gantry", "inteco_3d_crane"])
@pytest.mark.parametrize("inputs", ["force", "acceleration"])
def test_A_B_match_central_differences(name, inputs):
    crane = load(name)
    dyn = CraneDynamics(crane)
    eq = equilibrium(crane, wind=[14.0, -6.0], dynamics=dyn)
    sys = linearize(crane, at=eq, inputs=inputs, dynamics=dyn, coulomb_slope=True)
    nu = dyn.nu
    if inputs == "force":
        def f(x, u, w):
            return dyn.rhs(0.0, x, u, w)
        u0 = eq.u
    else:
        driven = DrivenDynamics(dyn)

        def f(x, u, w):
            return driven.rhs(0.0, x, u, w)
        u0 = np.zeros(nu)
    # steps well below the Coulomb smoothing velocity 0.01 so its slope is resolved
    A_fd = _central_jacobian(lambda x: f(x, u0, eq.wind), eq.x, 1e-7)
    B_fd = _central_jacobian(lambda u: f(eq.x, u, eq.wind), u0,
                             1e-3 * max(1.0, float(np.max(np.abs(crane.force_limits))))
                             if inputs == "force" else 1e-4)
    W_fd = _central_jacobian(lambda w: f(eq.x, u0, w), eq.wind, 1e-5)
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    np.testing.assert_allclose(A, A_fd, rtol=1e-5, atol=1e-6 * np.abs(A_fd).max())
    np.testing.assert_allclose(B[:, :nu], B_fd, rtol=1e-5, atol=1e-6 * np.abs(B_fd).max())
    np.testing.assert_allclose(B[:, nu:], W_fd, rtol=1e-5, atol=1e-6 * np.abs(W_fd).max())


def test_output_matrix_matches_central_differences():
    crane = load("inteco_3d_crane")
    eq = equilibrium(crane, wind=[10.0, 4.0])
    sys = linearize(crane, at=eq)

    def y(q):
        return np.concatenate([crane.sway_angles(q), crane.hook_position(q)])
    C_fd = _central_jacobian(y, eq.q, 1e-7)
    np.testing.assert_allclose(np.asarray(sys.C)[:, : crane.nq], C_fd, atol=1e-7)


def test_acceleration_input_gives_pendulum_poles_and_period(pendulum_crane):
    sys = linearize(pendulum_crane, inputs="acceleration")
    w0 = math.sqrt(G / R)
    osc = modes(sys, oscillatory_only=True)
    assert len(osc) == 2  # sway in x and in y
    for m in osc:
        assert m.pole.real == pytest.approx(0.0, abs=1e-9)
        assert m.pole.imag == pytest.approx(w0, rel=1e-9)
        assert m.period == pytest.approx(2 * math.pi * math.sqrt(R / G), rel=1e-9)
    # the textbook θ/a = −(1/r)/(s² + g/r) (docs/physics.md §6.5)
    tf = transfer_function(sys, "sway_x", "a_gantry")
    num, den = np.asarray(tf.num[0][0]), np.asarray(tf.den[0][0])
    np.testing.assert_allclose(num / den[0], [-1.0 / R], rtol=1e-9)
    np.testing.assert_allclose(den / den[0], [1.0, 0.0, G / R], atol=1e-9)


def test_force_input_gives_cart_pendulum_frequency(pendulum_crane):
    sys = linearize(pendulum_crane, inputs="force")
    freqs = sorted(m.natural_frequency for m in modes(sys, oscillatory_only=True))
    m = M_HOOK
    cart_x = M_GANTRY + M_TROLLEY  # the gantry carries the trolley
    expected = sorted([math.sqrt(G * (cart_x + m) / (cart_x * R)),
                       math.sqrt(G * (M_TROLLEY + m) / (M_TROLLEY * R))])
    np.testing.assert_allclose(freqs, expected, rtol=1e-9)


def test_equilibrium_hangs_at_the_drag_angle(pendulum_crane):
    w0 = 12.0
    eq = equilibrium(pendulum_crane, wind=[0.0, w0])
    drag = 0.5 * RHO * CDA * w0**2
    assert eq.sway[1] == pytest.approx(math.atan(drag / (M_HOOK * G)), rel=1e-10)
    assert eq.sway[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(eq.u, [0.0, -drag], atol=1e-8)  # the trolley holds the drag


def test_hoist_holds_the_weight():
    crane = load("inteco_3d_crane")
    eq = equilibrium(crane)
    weight = crane.suspended_mass * G
    assert eq.u[crane.actuators.index("hoist")] == pytest.approx(-weight, rel=1e-10)
    assert eq.q[crane.q_index("hoist")] == pytest.approx(crane.q0[crane.q_index("hoist")])
    sys = linearize(crane, at=eq)
    assert "hoist" in sys.state_labels and "hoist_dot" in sys.state_labels


def test_dc_gain_sway_per_wind_closed_form(pendulum_crane):
    r"""Static sway in steady wind w along x (axes held, point hook, no rope drag).

    F = ½ρC_DA w², tan θ = F/(m g).  Balance of moments about the pivot, m g sin θ = F cos θ,
    perturbed: (m g cos θ + F sin θ) δθ = cos θ δF, and m g cos θ + F sin θ = m g / cos θ, so
    δθ/δF = cos²θ/(m g).  With ∂F_x/∂w_x = ρ C_D A w (|u|u has slope 2|u| along u):

        ∂θ_x/∂w_x = ρ C_D A w cos²θ / (m g).

    Across the wind the slope of |u|u is |u|, ∂F_y/∂w_y = ½ρC_DA w; the rope tension
    T = m g/cos θ gives δy = r cos θ δF_y/(m g), and sway_y = δy/(r cos θ):

        ∂θ_y/∂w_y = ½ ρ C_D A w / (m g).
    """
    w0 = 10.0
    eq = equilibrium(pendulum_crane, wind=[w0, 0.0])
    held = linearize(pendulum_crane, at=eq, inputs="acceleration")
    theta = math.atan(0.5 * RHO * CDA * w0**2 / (M_HOOK * G))
    assert dc_gain(held, "sway_x", "wind_x") == pytest.approx(
        RHO * CDA * w0 * math.cos(theta) ** 2 / (M_HOOK * G), rel=1e-8)
    assert dc_gain(held, "sway_y", "wind_y") == pytest.approx(
        0.5 * RHO * CDA * w0 / (M_HOOK * G), rel=1e-8)
    assert dc_gain(held, "sway_y", "wind_x") == pytest.approx(0.0, abs=1e-12)


def test_discrete_poles_are_exp_of_continuous():
    crane = load("shipyard_gantry")
    sys = linearize(crane, at=equilibrium(crane, wind=[8.0, 3.0]))
    dt = 0.2
    sys_d = discretize(sys, dt)
    assert sys_d.dt == dt and sys_d.input_labels == sys.input_labels
    expected = np.sort_complex(np.exp(sys.poles() * dt))
    np.testing.assert_allclose(np.sort_complex(sys_d.poles()), expected, atol=1e-9)
    assert modes(sys_d, True)[0].natural_frequency == pytest.approx(
        modes(sys, True)[0].natural_frequency, rel=1e-9)


@pytest.mark.parametrize("dt", [0.0, -0.1, float("nan")])
def test_bad_sample_time_is_named(dt):
    sys = linearize(load("shipyard_gantry"))
    with pytest.raises(AnalysisError, match=f"dt must be .*got {dt!r}"):
        discretize(sys, dt)


def test_unknown_output_is_named():
    with pytest.raises(AnalysisError, match="unknown output 'sway_z'.*sway_x"):
        linearize(load("shipyard_gantry"), outputs=["sway_x", "sway_z"])


def test_equilibrium_that_does_not_converge_is_reported():
    pattern = r"\[30.0, 0.0\] m/s did not converge.*max_evaluations=3"
    with pytest.raises(AnalysisError, match=pattern):
        equilibrium(load("shipyard_gantry_chain"), wind=[30.0, 0.0], max_evaluations=3)


def test_wind_beyond_the_swing_limit_is_reported():
    with pytest.raises(AnalysisError, match="rope_1_sway_x.*outside its limits"):
        equilibrium(load("shipyard_gantry"), wind=[200.0, 0.0])
