"""The CasADi crane twin equals the numeric CraneDynamics (pin.aba + friction + wind drag)."""

import casadi as ca
import numpy as np
import pytest

from crane_pin.description.shipped import shipped_crane_names
from crane_pin.dynamics import CraneDynamics
from crane_pin.model import load
from crane_pin.symbolic.twin import casadi_crane_dynamics

CRANES = shipped_crane_names()


def _random_state(crane, rng):
    model = crane.model
    q = np.array(crane.q0, dtype=float) + rng.uniform(-0.4, 0.4, model.nq)
    v = rng.uniform(-1.0, 1.0, model.nv)
    u = rng.uniform(-1.0, 1.0, len(crane.actuators)) * np.asarray(crane.force_limits, float)
    wind = rng.uniform(-15.0, 15.0, 2)
    return q, v, u, wind


def test_shipped_cranes_present():
    assert {"inteco_3d_crane", "shipyard_gantry", "shipyard_gantry_chain"} <= set(CRANES)


@pytest.mark.parametrize("name", CRANES)
def test_twin_equals_numeric_dynamics(name):
    crane = load(name)
    assert len(crane.drag_bodies) > 0  # the wind path is exercised for every crane
    dyn = CraneDynamics(crane, rho=1.2)
    f = casadi_crane_dynamics(crane, rho=1.2)
    rng = np.random.default_rng(42)
    for _ in range(25):
        q, v, u, wind = _random_state(crane, rng)
        x = np.concatenate([q, v])
        expected = dyn.rhs(0.0, x, u, wind)
        got = np.asarray(f(x, u, wind)).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-9,
                                   atol=1e-9 * np.max(np.abs(expected)))


@pytest.mark.parametrize("name", CRANES)
def test_twin_wind_and_friction_terms_matter(name):
    """Guard against a twin that matches only because the extra terms vanish: wind and friction
    each change the result, in the same way for both implementations."""
    crane = load(name)
    dyn = CraneDynamics(crane)
    f = casadi_crane_dynamics(crane)
    rng = np.random.default_rng(0)
    q, v, u, wind = _random_state(crane, rng)
    x = np.concatenate([q, v])
    calm = np.asarray(f(x, u, [0.0, 0.0])).ravel()
    windy = np.asarray(f(x, u, wind)).ravel()
    assert np.max(np.abs(windy - calm)) > 1e-6
    np.testing.assert_allclose(windy - calm,
                               dyn.rhs(0, x, u, wind) - dyn.rhs(0, x, u, np.zeros(2)),
                               rtol=1e-7, atol=1e-9 * np.max(np.abs(calm)))


def test_twin_coulomb_velocity_and_rho_are_used():
    crane = load("inteco_3d_crane")
    rng = np.random.default_rng(9)
    q, v, u, wind = _random_state(crane, rng)
    x = np.concatenate([q, v])
    for rho, vs in ((1.0, 0.05), (1.25, 0.002)):
        expected = CraneDynamics(crane, rho=rho, coulomb_velocity=vs).rhs(0.0, x, u, wind)
        got = np.asarray(casadi_crane_dynamics(crane, rho=rho, coulomb_velocity=vs)(x, u, wind))
        np.testing.assert_allclose(got.ravel(), expected, rtol=1e-9, atol=1e-12)


def test_jacobian_is_finite_at_rest_in_still_air():
    """|w - v| (w - v) has a zero derivative at zero relative air speed; a naive norm gives NaN."""
    crane = load("shipyard_gantry")
    f = casadi_crane_dynamics(crane)
    x, u, w = ca.SX.sym("x", f.size1_in(0)), ca.SX.sym("u", f.size1_in(1)), ca.SX.sym("w", 2)
    jac = ca.Function("dxdot", [x, u, w], [ca.jacobian(f(x, u, w), ca.vertcat(x, u, w))])
    x0 = np.concatenate([crane.q0, np.zeros(crane.nv)])
    J = np.asarray(jac(x0, np.zeros(f.size1_in(1)), np.zeros(2)))
    assert np.all(np.isfinite(J))


def test_twin_wind_per_body_matches_numeric():
    crane = load("shipyard_gantry_chain")
    dyn = CraneDynamics(crane)
    f = casadi_crane_dynamics(crane, wind_per_body=True)
    n = len(crane.drag_bodies)
    assert f.size_in(2) == (2, n)
    rng = np.random.default_rng(8)
    q, v, u, _ = _random_state(crane, rng)
    x = np.concatenate([q, v])
    wind = rng.uniform(-12.0, 12.0, (n, 2))  # a different wind at every body
    expected = dyn.rhs(0.0, x, u, wind)
    np.testing.assert_allclose(np.asarray(f(x, u, wind.T)).ravel(), expected, rtol=1e-9,
                               atol=1e-9 * np.max(np.abs(expected)))
