"""The laws of :mod:`crane_pin.laws`: each against its closed form, numpy against CasADi, its
derivative against finite differences, and every use of it calling it.

The use tests double a law (monkeypatch ``crane_pin.laws.<law>`` with ``2 × law``) and check that
each form of the physics that evaluates the law follows: a use that went back to writing the law
inline would keep its old value and fail here.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from crane_pin import laws, load
from crane_pin.dynamics import CraneDynamics

RNG = np.random.default_rng(20261216)


@pytest.fixture(scope="module")
def gantry():
    return load("shipyard_gantry")


def _doubled(monkeypatch, name: str) -> None:
    law = getattr(laws, name)
    monkeypatch.setattr(laws, name, lambda *a, **k: 2.0 * law(*a, **k))


def _state(crane, scale: float = 0.3):
    rng = np.random.default_rng(3)
    q = crane.q0 + 0.05 * rng.standard_normal(crane.nq)
    return q, scale * rng.standard_normal(crane.nv)


# --- drag -------------------------------------------------------------------------------------

def test_drag_closed_form():
    # ½ · 1.2 kg/m³ · 2 m² · |(3, 4, 0)| m/s · (3, 4, 0) m/s = 1.2 · 5 · (3, 4, 0) N
    np.testing.assert_allclose(laws.drag_force(2.0, [3.0, 4.0, 0.0]), [18.0, 24.0, 0.0],
                               rtol=1e-15)
    # one axis: a signed speed, u|u|, and a row per body with its own C_D·A
    np.testing.assert_allclose(laws.drag_force(1.0, [[-2.0]], rho=1.0), [[-2.0]], rtol=1e-15)
    rows = laws.drag_force(np.array([1.0, 3.0]), np.array([[1.0, 0, 0], [0, -2.0, 0]]))
    np.testing.assert_allclose(rows, [[0.6, 0, 0], [0, -7.2, 0]], rtol=1e-15)


def test_drag_numpy_equals_casadi():
    u = ca.SX.sym("u", 3)
    f = ca.Function("f", [u], [laws.drag_force(1.7, u, 1.1)])
    for rel in RNG.standard_normal((20, 3)) * 10:
        np.testing.assert_allclose(f(rel).full().ravel(), laws.drag_force(1.7, rel, 1.1),
                                   rtol=1e-14, atol=1e-14)
    assert laws.namespace(u) is laws.casadi_namespace()
    assert laws.namespace(np.ones(3)) is laws.NUMPY


def test_drag_jacobian_against_differences_and_casadi_ad():
    u = ca.SX.sym("u", 3)
    ad = ca.Function("j", [u], [ca.jacobian(laws.drag_force(0.8, u), u)])
    rel = RNG.standard_normal((10, 3)) * 5
    jac = laws.drag_force_jacobian(0.8, rel)
    h = 1e-6
    for r, j in zip(rel, jac, strict=True):
        fd = np.column_stack([(laws.drag_force(0.8, r + h * e) - laws.drag_force(0.8, r - h * e))
                              / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(j, fd, rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(j, ad(r).full(), rtol=1e-13, atol=1e-13)
    # at rest in still air: a zero slope, not 0/0
    assert np.array_equal(laws.drag_force_jacobian(0.8, np.zeros(3)), np.zeros((3, 3)))
    assert np.array_equal(ad(np.zeros(3)).full(), np.zeros((3, 3)))


def test_every_drag_use_calls_the_law(gantry, monkeypatch):
    from crane_pin.analysis.jacobians import dynamics_jacobians
    from crane_pin.dynamics.derivatives import DynamicsDerivatives
    from crane_pin.reference import WindLoadedHook, drag_force
    from crane_pin.simulation.metrics import drag_equilibrium_gain
    from crane_pin.symbolic.twin import casadi_crane_dynamics
    from mpc.crane.estimator import CraneEKF
    from mpc.crane.model import pendulum_model

    q, v = _state(gantry)
    u, w = np.array([3e4, -2e3]), np.array([8.0, -3.0])
    x = np.concatenate([q, v])

    def uses():
        dyn = CraneDynamics(gantry)
        model = pendulum_model(gantry)
        xm = model.state(q, v)
        ekf = CraneEKF(gantry, 0.1, np.full(6, 0.01), model=model, compiled=False)
        z = np.concatenate([xm, w, np.zeros(ekf.nz - xm.size - 2)])
        hook = WindLoadedHook(m=10.0, r=2.0, k=0.0, cd_area=0.5, wind=7.0, vertical_drag=True)
        return {"WindDrag": dyn.drag_forces(q, v, w),
                "twin": casadi_crane_dynamics(gantry)(x, u, w).full().ravel(),
                "numeric": dyn.rhs(0.0, x, u, w),
                "jacobians.dw": dynamics_jacobians(dyn, q, v, u, w).dw,
                "derivatives.dv": DynamicsDerivatives(dyn)(q, v, u, w).dv,
                "pendulum_model": model.f(xm, u / gantry.force_limits, w).full().ravel(),
                "ekf_force": ekf._force(z).full().ravel(),
                "reference": drag_force(np.array([-3.0, 5.0]), 0.4),
                "reference_hook": hook.wind_force(0.0, 0.3, 0.5),
                "drag_gain": drag_equilibrium_gain(gantry)}

    base = uses()
    _doubled(monkeypatch, "drag_force")
    _doubled(monkeypatch, "drag_force_jacobian")
    twice = uses()
    for name in base:
        assert not np.allclose(twice[name], base[name], rtol=1e-9, atol=0), name
    for name in ("WindDrag", "jacobians.dw", "ekf_force", "reference", "reference_hook",
                 "drag_gain"):
        np.testing.assert_allclose(twice[name], 2 * base[name], rtol=1e-12, err_msg=name)
    # the twin follows the numeric dynamics under the changed law
    np.testing.assert_allclose(twice["twin"], twice["numeric"], rtol=1e-9, atol=1e-12)


def test_scalar_drag_uses_call_the_law(gantry, monkeypatch):
    """The one-axis uses: the planar benchmark crane and the study's damped-hook model."""
    from crane_pin.studies import models as ms
    from mpc.crane.planar import dynamics

    x = np.array([1.0, 0.2, 0.5, -0.1])
    scenario = ms.make_scenario(gantry, "gust", 3.0)
    q = gantry.q0  # hanging straight, at rest: the gust alone moves the hook
    start = ms._analytic_start(gantry, q, np.zeros(gantry.nv))
    d, height = ms.derive(gantry, ms._hang(gantry, q)), float(gantry.hook_position(q)[2])

    def uses():
        return {"planar": dynamics()(x, 0.3, 8.0).full().ravel(),
                "damped_hook": ms.run_planar("damped_hook", d, start, scenario, height).sway}

    base = uses()
    _doubled(monkeypatch, "drag_force")
    twice = uses()
    for name in base:
        assert not np.allclose(twice[name], base[name], rtol=1e-6, atol=0), name
    # ẍ, θ̇ untouched; θ̈'s drag term doubled
    np.testing.assert_allclose(twice["planar"][:3], base["planar"][:3], rtol=1e-15)
    with monkeypatch.context() as m:
        m.setattr(laws, "drag_force", lambda *a, **k: 0 * a[1])
        no_drag = dynamics()(x, 0.3, 8.0).full().ravel()[3]
    assert twice["planar"][3] - no_drag == pytest.approx(2 * (base["planar"][3] - no_drag),
                                                         rel=1e-12)


# --- friction ---------------------------------------------------------------------------------

def test_friction_closed_form():
    # −d v − c tanh(v / v_s) at v = 0.02, d = 3, c = 5, v_s = 0.01
    assert laws.friction_torque(0.02, 3.0, 5.0, 0.01) == pytest.approx(-0.06 - 5 * np.tanh(2.0),
                                                                        rel=1e-15)
    # sliding far above v_s: viscous plus the full Coulomb force against the motion
    np.testing.assert_allclose(laws.friction_torque(np.array([-1.0, 2.0]), 10.0, 7.0),
                               [10.0 + 7.0, -20.0 - 7.0], rtol=1e-15)
    assert laws.friction_torque(0.0, 10.0, 7.0) == 0.0


def test_friction_numpy_equals_casadi_and_slope_against_differences():
    v = ca.SX.sym("v")
    f = ca.Function("f", [v], [laws.friction_torque(v, 2.5, 4.0, 0.05)])
    ad = ca.Function("df", [v], [ca.jacobian(laws.friction_torque(v, 2.5, 4.0, 0.05), v)])
    vs = np.concatenate([RNG.standard_normal(10) * 0.1, [0.0, 3.0, -40.0]])
    h = 1e-7
    for x in vs:
        assert float(f(x)) == pytest.approx(laws.friction_torque(x, 2.5, 4.0, 0.05), rel=1e-14,
                                            abs=1e-15)
        slope = laws.friction_slope(x, 2.5, 4.0, 0.05)
        fd = (laws.friction_torque(x + h, 2.5, 4.0, 0.05)
              - laws.friction_torque(x - h, 2.5, 4.0, 0.05)) / (2 * h)
        assert slope == pytest.approx(fd, rel=1e-6)
        assert slope == pytest.approx(float(ad(x)), rel=1e-13)
    # far beyond v_s: the viscous slope, no overflow of cosh
    assert laws.friction_slope(1e3, 2.5, 4.0, 0.01) == -2.5


def test_every_friction_use_calls_the_law(gantry, monkeypatch):
    from crane_pin.analysis.jacobians import dynamics_jacobians
    from crane_pin.dynamics.derivatives import DynamicsDerivatives
    from crane_pin.symbolic.twin import casadi_crane_dynamics
    from mpc.crane.baselines import make_controller
    from mpc.crane.model import pendulum_model

    q, v = _state(gantry, scale=0.005)  # |v| ~ v_s: both friction terms count
    u, w = np.array([3e4, -2e3]), np.zeros(2)
    x = np.concatenate([q, v])

    def uses():
        dyn = CraneDynamics(gantry)
        model = pendulum_model(gantry)
        ctrl = make_controller("trapezoid", gantry, [5.0, 2.0])
        ctrl(0.0, gantry.q0, np.zeros(gantry.nv), w)
        return {"JointFriction": dyn.friction.torque(v),
                "twin": casadi_crane_dynamics(gantry)(x, u, w).full().ravel(),
                "numeric": dyn.rhs(0.0, x, u, w),
                "jacobians.dv": dynamics_jacobians(dyn, q, v, u, w, coulomb_slope=True).dv,
                "derivatives.dv": DynamicsDerivatives(dyn)(q, v, u, w).dv,
                "pendulum_model": model.f(model.state(q, v), u / gantry.force_limits,
                                          w).full().ravel(),
                "trapezoid": ctrl(2.0, gantry.q0, np.zeros(gantry.nv), w)}

    base = uses()
    _doubled(monkeypatch, "friction_torque")
    _doubled(monkeypatch, "friction_slope")
    twice = uses()
    for name in base:
        assert not np.allclose(twice[name], base[name], rtol=1e-9, atol=0), name
    np.testing.assert_allclose(twice["JointFriction"], 2 * base["JointFriction"], rtol=1e-15)
    np.testing.assert_allclose(twice["twin"], twice["numeric"], rtol=1e-9, atol=1e-12)


# --- RK4 --------------------------------------------------------------------------------------

def _counted(monkeypatch, name: str) -> list[int]:
    law, calls = getattr(laws, name), [0]

    def counting(*a, **k):
        calls[0] += 1
        return law(*a, **k)

    monkeypatch.setattr(laws, name, counting)
    return calls


def test_rk4_closed_form_numpy_and_casadi():
    # ẋ = λ x: one step multiplies by the degree-4 Taylor polynomial of e^{λh}
    lam, h = np.array([-1.3, 0.7, -4.0]), 0.2
    z = lam * h
    taylor = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    x0 = np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(laws.rk4_step(lambda c, y: lam * y, x0, h), taylor * x0,
                               rtol=1e-15)
    # the node argument is the stage time: ẋ = t from t = 1 integrates exactly (cubic order)
    t0 = 1.0
    assert laws.rk4_step(lambda c, y: t0 + c * h, 0.0, h) == pytest.approx(t0 * h + h**2 / 2,
                                                                           rel=1e-15)
    x, hs = ca.SX.sym("x", 3), ca.SX.sym("h")
    step = ca.Function("s", [x, hs], [laws.rk4_step(lambda c, y: ca.DM(lam) * y, x, hs)])
    np.testing.assert_allclose(step(x0, h).full().ravel(), taylor * x0, rtol=1e-15)


def test_every_rk4_use_calls_the_law(gantry, monkeypatch):
    from crane_pin.dynamics.derivatives import RK4Linearisation
    from crane_pin.simulation import rk4_step, simulate
    from crane_pin.symbolic import rk4_step as rk4_sx
    from mpc.crane.estimator import CraneEKF
    from mpc.crane.model import pendulum_model
    from mpc.nmpc.integrators import rk4

    calls = _counted(monkeypatch, "rk4_step")

    def count(run) -> int:
        before = calls[0]
        run()
        return calls[0] - before

    x = ca.SX.sym("x")
    assert count(lambda: rk4_step(lambda t, y: -y, 0.0, np.ones(2), 0.1)) == 1
    assert count(lambda: rk4_sx(lambda y, u, w: -y, x, 0, 0, 0.1)) == 1
    assert count(lambda: rk4(ca.Function("f", [x, ca.SX.sym("u")], [-x]), 0.3, substeps=3)) == 3
    lin = RK4Linearisation(CraneDynamics(gantry), dt=0.1, substeps=2)
    x0 = np.concatenate([gantry.q0, np.zeros(gantry.nv)])
    assert count(lambda: lin(x0, np.zeros(2), np.zeros(2))) == 2
    traj = []
    n = count(lambda: traj.append(simulate(gantry, duration=0.5, integrator="rk4",
                                           engine="pinocchio")))
    assert n == traj[0].info["steps"]
    assert count(lambda: CraneEKF(gantry, 0.1, np.full(6, 0.01), model=pendulum_model(gantry),
                                  compiled=False)) >= 1


# --- sway angles ------------------------------------------------------------------------------

def test_sway_angles_closed_form_numpy_and_casadi():
    # hook 1 m to +x and √3 m to −y of a point √3 m above it: 30° and −45°
    d = np.array([1.0, -np.sqrt(3.0), -np.sqrt(3.0)])
    np.testing.assert_allclose(laws.sway_angles(d), [np.pi / 6, -np.pi / 4], rtol=1e-15)
    rows = RNG.standard_normal((6, 3)) - [0, 0, 3]
    np.testing.assert_allclose(laws.sway_angles(rows)[:, 0],
                               np.arctan(rows[:, 0] / -rows[:, 2]), rtol=1e-14)
    x = ca.SX.sym("d", 3)
    f = ca.Function("s", [x], [laws.sway_angles(x)])
    for r in rows:
        np.testing.assert_allclose(f(r).full().ravel(), laws.sway_angles(r), rtol=1e-15)


def test_sway_jacobian_against_differences_and_casadi_ad():
    x = ca.SX.sym("d", 3)
    ad = ca.Function("j", [x], [ca.jacobian(laws.sway_angles(x), x)])
    h = 1e-7
    for d in RNG.standard_normal((6, 3)) - [0, 0, 3]:
        fd = np.column_stack([(laws.sway_angles(d + h * e) - laws.sway_angles(d - h * e)) / (2 * h)
                              for e in np.eye(3)])
        np.testing.assert_allclose(laws.sway_angles_jacobian(d), fd, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(laws.sway_angles_jacobian(d), ad(d).full(), rtol=1e-14,
                                   atol=1e-15)


def test_chord_angles_closed_form_rates_and_uses(gantry, monkeypatch):
    from mpc.crane.model import _block_joints, pendulum_model

    d, dd = np.array([0.3, -0.4, -2.0]), np.array([0.05, 0.02, -0.01])
    (a, c), rates = laws.chord_angles(d, dd)
    n = d / np.linalg.norm(d)
    np.testing.assert_allclose([np.sin(a) * np.cos(c), np.sin(c), -np.cos(a) * np.cos(c)], n,
                               rtol=1e-15)
    assert a == laws.sway_angles(d)[0]
    assert np.tan(c) == pytest.approx(np.tan(laws.sway_angles(d)[1]) * np.cos(a), rel=1e-14)
    h = 1e-6
    fd = (laws.chord_angles(d + h * dd, dd)[0] - laws.chord_angles(d - h * dd, dd)[0]) / (2 * h)
    np.testing.assert_allclose(rates, fd, rtol=1e-8)

    q, v = _state(gantry)
    four = load("shipyard_gantry_4rope")
    pend = pendulum_model(four)
    q4 = four.q0.copy()
    v4 = np.zeros(four.nv)
    block = _block_joints(four)["PX"]  # the block swung out and moving
    q4[four.q_index(block)] += 0.1
    v4[four.v_index(block)] = 0.2
    base = [np.concatenate(gantry.chord_angles(q, v)), pend.state(q4, v4)]
    law = laws.chord_angles
    monkeypatch.setattr(laws, "chord_angles", lambda *x: tuple(2.0 * r for r in law(*x)))
    twice = [np.concatenate(gantry.chord_angles(q, v)), pend.state(q4, v4)]
    np.testing.assert_allclose(twice[0], 2 * base[0], rtol=1e-15)
    assert not np.allclose(twice[1], base[1]), "multi-rope state"


def test_chord_angles_of_one_offset_equal_the_vectorised_law():
    # one offset takes a float path (a controller's state map calls it every step)
    rng = np.random.default_rng(4)
    d, dd = rng.standard_normal((3, 50)), rng.standard_normal((3, 50))
    d[2] = -np.abs(d[2]) - 0.1
    angles, rates = laws.chord_angles(d, dd)
    for k in range(50):
        a1, r1 = laws.chord_angles(d[:, k], dd[:, k])
        np.testing.assert_allclose(a1, angles[:, k], rtol=0, atol=1e-15)
        np.testing.assert_allclose(r1, rates[:, k], rtol=1e-14, atol=1e-15)
    # a rope along y (no x-z extent): numpy's inf / nan as before, not a ZeroDivisionError
    with np.errstate(divide="ignore", invalid="ignore"):
        a0, r0 = laws.chord_angles(np.array([0.0, 1.0, 0.0]), np.array([0.1, 0.0, 0.1]))
    assert a0[1] == pytest.approx(np.pi / 2) and not np.all(np.isfinite(r0))


def test_every_sway_use_calls_the_law(gantry, monkeypatch):
    from crane_pin.analysis.outputs import output_jacobian
    from crane_pin.simulation.compiled import crane_outputs_sx
    from crane_pin.studies import models as ms
    from mpc.crane.model import pendulum_model, twin_model

    q, v = _state(gantry)
    x = np.concatenate([q, v])
    swing = ms.make_scenario(gantry, "free", 1.0, {"rope_1_sway_x": 0.05, "rope_1_sway_y": 0.03})
    q_s, v_s = ms._start_state(gantry, swing)
    start, d = ms._analytic_start(gantry, q_s, v_s), ms.derive(gantry, ms._hang(gantry, q_s))

    def uses():
        xs = ca.SX.sym("x", 2 * gantry.nq)
        outputs = ca.Function("o", [xs], [crane_outputs_sx(gantry, xs)])
        pend = pendulum_model(gantry)
        return {"Crane": gantry.sway_angles(q),
                "compiled": outputs(x).full().ravel()[3:5],
                "twin_model": twin_model(gantry).sway(x).full().ravel()[:2],
                "pendulum_model": pend.sway(pend.state(q, v)).full().ravel()[:2],
                "study_aksjonov8": ms.run_inteco("aksjonov8", d, gantry, start, swing).sway[-1]}

    base = uses()
    base["output_jacobian"] = output_jacobian(gantry, q, ["sway_x", "sway_y"])
    _doubled(monkeypatch, "sway_angles")
    _doubled(monkeypatch, "sway_angles_jacobian")
    twice = uses()
    twice["output_jacobian"] = output_jacobian(gantry, q, ["sway_x", "sway_y"])
    for name in base:
        np.testing.assert_allclose(twice[name], 2 * base[name], rtol=1e-12, err_msg=name)
        assert np.any(np.abs(base[name]) > 1e-6), name


# --- registries -------------------------------------------------------------------------------

def test_cli_choices_come_from_the_registries():
    from crane_pin.cli import simulate as cli_simulate
    from crane_pin.cli.demo import demo_controllers
    from crane_pin.wind.forecast import FORECASTER_NAMES
    from mpc.crane.baselines import CONTROLLERS, REGISTRY

    assert CONTROLLERS == tuple(REGISTRY)
    listed = cli_simulate.CONTROLLER_HELP.split(" ")[0].split("|")
    assert sorted(listed) == sorted(CONTROLLERS)
    assert sorted(demo_controllers()) == sorted(CONTROLLERS)
    assert demo_controllers()[-1] == "mpc"
    assert cli_simulate.FORECASTS is FORECASTER_NAMES


def test_forecast_study_specs_name_registered_forecasters():
    from crane_pin.studies.forecast import FORECASTS
    from crane_pin.wind.forecast import parse_forecast_spec

    for spec in FORECASTS:
        parse_forecast_spec(spec)  # raises for a name outside FORECASTER_NAMES


# --- rail-end buffers -------------------------------------------------------------------------

def test_buffer_law_closed_form_and_numpy_equals_casadi():
    k, c, de = 1e5, 2e3, 0.02
    x = np.array([0.5, 1.005, 1.05, -1.01, -1.3, 1.0, 1.01])
    xd = np.array([1.0, 0.3, -0.2, -0.5, 0.4, 5.0, -50.0])
    expected = []
    for xi, vi in zip(x, xd):  # the law written out case by case
        if xi > 1.0:
            d = xi - 1.0
            expected.append(min(0.0, -k * d - c * min(d / de, 1.0) * vi))
        elif xi < -1.0:
            d = -1.0 - xi
            expected.append(max(0.0, k * d - c * min(d / de, 1.0) * vi))
        else:
            expected.append(0.0)
    got = laws.buffer_force(x, xd, -1.0, 1.0, k, c, de)
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-9)
    assert got[-1] == 0.0  # a buffer does not pull: a fast rebound leaves it with zero force
    s, sd = ca.SX.sym("x"), ca.SX.sym("xd")
    f = ca.Function("f", [s, sd], [laws.buffer_force(s, sd, -1.0, 1.0, k, c, de)])
    np.testing.assert_allclose([float(f(a, b)) for a, b in zip(x, xd)], got, rtol=1e-15,
                               atol=0)


def test_every_buffer_use_follows_a_doubled_law(monkeypatch):
    """The numeric buffers (CraneDynamics' carriages) and the twin's follow the one law."""
    from crane_pin.dynamics.carriages import rail_buffers

    crane = load("shipyard_gantry")
    b = rail_buffers(crane)[0]
    x, xd = b.upper + 0.01, 0.2
    s, sd = ca.SX.sym("x"), ca.SX.sym("xd")

    def uses():
        return {"force": b.force(x, xd),
                "force_sx": float(ca.Function("f", [s, sd], [b.force_sx(s, sd)])(x, xd))}

    base = uses()
    assert base["force"] < 0 and base["force"] == pytest.approx(base["force_sx"], rel=1e-15)
    _doubled(monkeypatch, "buffer_force")
    twice = uses()
    for name in base:
        assert twice[name] == pytest.approx(2 * base[name], rel=1e-15), name


# --- brakes and drives ------------------------------------------------------------------------

def test_hold_law_closed_form_and_numpy_equals_casadi():
    m, w, f_max, v_max, hold = 2e3, 3.0, 5e3, 0.6, 0.25
    x = np.array([0.25, 0.3, 0.1, -2.0, 2.0, 0.4, -2.0, -2.0, -2.0])
    xd = np.array([0.0, 0.1, -0.2, 0.0, 0.0, -0.7, 0.7, 0.6, 0.59])
    for speed_limit in (None, v_max):
        expected = []
        for xi, vi in zip(x, xd):  # the law written out case by case
            f = m * w ** 2 * (hold - xi) - 2 * m * w * vi
            f = min(max(f, -f_max), f_max)
            if speed_limit is not None and abs(vi) >= speed_limit and f * vi > 0:
                f = 0.0
            expected.append(f)
        got = laws.hold_force(x, xd, hold, m, w, f_max, speed_limit)
        np.testing.assert_allclose(got, expected, rtol=1e-15, atol=0)
        s, sd, sh = ca.SX.sym("x"), ca.SX.sym("xd"), ca.SX.sym("hold")
        f = ca.Function("f", [s, sd, sh], [laws.hold_force(s, sd, sh, m, w, f_max, speed_limit)])
        np.testing.assert_allclose([float(f(a, b, hold)) for a, b in zip(x, xd)], got,
                                   rtol=1e-15, atol=0)
    braked = laws.hold_force(x, xd, hold, m, w, f_max)
    driven = laws.hold_force(x, xd, hold, m, w, f_max, v_max)
    assert abs(braked[3]) == f_max and braked[6] != 0.0   # saturated; a brake has no speed limit
    assert driven[6] == 0.0 and driven[5] == braked[5]    # no push beyond the speed limit, only
    assert driven[7] == 0.0 and driven[8] == braked[8] > 0.0   # at the limit vs just below it


@pytest.mark.parametrize("mode", ["braked", "driven"])
def test_every_brake_and_drive_use_follows_a_doubled_law(monkeypatch, gantry, mode):
    """The numeric carriages (CraneDynamics) and the twin's brakes and drives follow one law."""
    from crane_pin.symbolic.twin import casadi_crane_dynamics

    dyn = CraneDynamics(gantry, carriages=mode)
    q, v = _state(gantry)
    hold = dyn.carriages.hold_positions() + 0.01
    axes = [a.index for a in dyn.carriages.held]
    q[axes], v[axes] = hold - 1e-4, 1e-5               # off the hold, below the force limits
    for a, h in zip(dyn.carriages.held, hold):
        dyn.carriages.hold[a.role] = h
    x, u, w = np.concatenate([q, v]), np.zeros(dyn.nu), np.zeros(2)

    def uses():
        twin = casadi_crane_dynamics(gantry, carriages=dyn.carriages)
        free = CraneDynamics(gantry).rhs(0.0, x, u, w)   # the part that is not the hold law
        return {"forces": dyn.carriages.forces(q, v),
                "rhs": dyn.rhs(0.0, x, u, w) - free,
                "twin": np.asarray(twin(x, np.r_[u, hold], w)).ravel() - free}

    base = uses()
    assert np.all(np.abs(base["forces"]) > 0)
    assert np.all(np.abs(base["forces"]) < [a.force_limit for a in dyn.carriages.held])
    np.testing.assert_allclose(base["twin"], base["rhs"], rtol=1e-9, atol=1e-12)
    assert np.all(np.abs(base["rhs"][gantry.nv + np.array(axes)]) > 1e-6)
    _doubled(monkeypatch, "hold_force")
    twice = uses()
    for name in base:
        np.testing.assert_allclose(twice[name], 2 * base[name], rtol=1e-9, atol=1e-12,
                                   err_msg=name)
