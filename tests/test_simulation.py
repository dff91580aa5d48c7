"""Simulated crane motion against closed forms (docs/physics.md §6.1–6.4, §6.5 steady wind).

Every crane here is built from a :class:`CraneSpec` with a point-mass hook. "Pinned" cranes give
the gantry and trolley a practically infinite mass (1e12 kg), so the suspension point stays put
and the rope swings as the textbook pendulum. Periods come from interpolated zero crossings of
the hook motion; unless a test says otherwise the simulator runs at its default step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import eigh
from scipy.special import ellipk

from crane_pin.description import AxisSpec, CraneSpec, HookSpec, RopeSpec, to_urdf
from crane_pin.exceptions import CranePinError, SimulationError, WindSpecError
from crane_pin.model import load, load_urdf_string
from crane_pin.simulation import ConstantForce, simulate
from crane_pin.wind import parse_wind_spec
from crane_pin.wind.constant import ConstantWind

G = 9.81
RHO = 1.2
PINNED = 1e12


def _axis(mass: float) -> AxisSpec:
    return AxisSpec(mass=mass, lower=-1e3, upper=1e3, force_limit=1e6, speed_limit=10.0)


def _crane(length: float, hook_mass: float = 100.0, travel_mass: float = PINNED,
           n_links: int = 1, mass_per_length: float = 0.0, cda: float = 0.0,
           pivot_damping: float = 0.0):
    spec = CraneSpec(
        name="probe", height=length + 5.0, gantry=_axis(travel_mass),
        trolley=_axis(travel_mass / 5),
        rope=RopeSpec(length=length, n_links=n_links, mass_per_length=mass_per_length,
                      pivot_damping=pivot_damping, swing_limit=3.1),
        hook=HookSpec(mass=hook_mass, size=(0.2, 0.2, 0.2), cda=cda, point_mass=True))
    return load_urdf_string(to_urdf(spec), "probe")


def _period(t: np.ndarray, x: np.ndarray) -> float:
    """Mean period from linearly interpolated upward zero crossings of ``x``."""
    i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    assert len(i) >= 3, "fewer than three upward zero crossings"
    crossings = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    return float((crossings[-1] - crossings[0]) / (len(crossings) - 1))


# ------------------------------------------------------------------------ pendulum periods


@pytest.mark.parametrize("length", [1.0, 25.0])
def test_small_angle_period(length):
    crane = _crane(length)
    t0 = 2 * math.pi * math.sqrt(length / G)
    traj = simulate(crane, duration=5.2 * t0, q0={"rope_1_sway_x": 0.01})
    # amplitude correction θ0²/16 = 6e-6 and RK4 phase error are both far below 1e-4
    assert _period(traj.t, traj.hook[:, 0]) == pytest.approx(t0, rel=1e-4)


@pytest.mark.parametrize("theta0_deg, table", [(45, 1.039973), (90, 1.180341), (120, 1.372881)])
def test_large_amplitude_period_is_the_elliptic_value(theta0_deg, table):
    length = 1.0
    theta0 = math.radians(theta0_deg)
    t0 = 2 * math.pi * math.sqrt(length / G)
    exact = 4 * math.sqrt(length / G) * ellipk(math.sin(theta0 / 2) ** 2)  # ellipk takes m = k²
    assert exact / t0 == pytest.approx(table, abs=1e-6)  # docs/physics.md §6.1 table
    crane = _crane(length)
    traj = simulate(crane, duration=4.3 * exact, q0={"rope_1_sway_x": theta0})
    assert _period(traj.t, traj.hook[:, 0]) == pytest.approx(exact, rel=2e-4)
    # the swing keeps its amplitude
    assert traj.sway[:, 0].max() == pytest.approx(theta0, rel=1e-3)


# ------------------------------------------------------------------------ energy


def _swing_energy_drift(crane, q0: dict[str, float], duration: float,
                        **kw: float) -> tuple[float, float]:
    """Largest ``|E(t) − E(0)|`` divided by the *swing* energy, and the row spacing.

    The swing energy is ``m g Δz`` with ``Δz`` the hook's height above its hanging rest
    position, computed from geometry, not from the simulator: the total energy carries a large
    potential offset (the hook hangs ``height − L`` above the ground) that would make any drift
    look small.
    """
    traj = simulate(crane, duration=duration, q0=q0, **kw)
    rest_z = crane.hook_position(crane.q0)[2]
    swing = crane.suspended_mass * G * (traj.hook[0, 2] - rest_z)
    return float(np.max(np.abs(traj.energy - traj.energy[0])) / swing), traj.info["dt"]


def test_energy_drift_60s_free_swing_shipyard_scale():
    """25 m rope, 20 t hook on a free (frictionless) 400 t gantry and 60 t trolley, swinging in
    both planes: relative swing-energy drift < 1e-6 over 60 s at the default tolerances
    (measured 2.6e-8)."""
    crane = _crane(25.0, hook_mass=20000.0, travel_mass=400000.0)
    drift, dt = _swing_energy_drift(crane, {"rope_1_sway_x": 0.1, "rope_1_sway_y": 0.05}, 60.0)
    assert drift < 1e-6, f"drift {drift:.3g} at dt = {dt} s"


def test_energy_drift_60s_free_swing_lab_scale():
    """1 m rope (ω = 3.1 rad/s), 1 kg hook on a free 10 kg gantry, 19 periods: the default
    tolerances keep the swing-energy drift below 3e-5 (measured 1.1e-5, an amplitude error of
    5e-6), and it shrinks with the tolerance: below 1e-6 at rtol = 1e-9 (measured 1.1e-7).
    (Not on a "pinned" 1e12 kg gantry: its potential energy, ~1e13 J, would bury the 0.06 J
    swing energy in round-off.)"""
    crane = _crane(1.0, hook_mass=1.0, travel_mass=10.0)
    start = {"rope_1_sway_x": 0.1, "rope_1_sway_y": 0.05}
    drift, _ = _swing_energy_drift(crane, start, 60.0)
    assert drift < 3e-5, f"drift {drift:.3g} at the default tolerances"
    tight, _ = _swing_energy_drift(crane, start, 60.0, rtol=1e-9, atol=1e-10)
    assert tight < 1e-6, f"drift {tight:.3g} at rtol = 1e-9"


# ------------------------------------------------------------------------ steady wind


def test_static_sway_angle_in_steady_wind():
    """A damped hook in a steady wind settles at θ = atan(F_D / (m g)), F_D = ½ρ C_D A w²."""
    m, length, cda, w = 100.0, 5.0, 2.0, 15.0
    omega = math.sqrt(G / length)
    crane = _crane(length, hook_mass=m, cda=cda, pivot_damping=2 * omega * m * length**2)
    wind = ConstantWind(w, 90.0)  # blows towards +y: the y–z plane swing
    traj = simulate(crane, wind=wind, duration=8 * 2 * math.pi / omega)
    expected = math.atan(0.5 * RHO * cda * w**2 / (m * G))
    tail = traj.t > traj.t[-1] - 2.0
    np.testing.assert_allclose(traj.sway[tail, 1], expected, atol=1e-6)
    np.testing.assert_allclose(traj.sway[tail, 0], 0.0, atol=1e-9)


# ------------------------------------------------------------------------ 2-link chain


def _two_rod_chain_modes(link: float, rod: float, hook: float) -> tuple[np.ndarray, np.ndarray]:
    """Small-swing modes of two uniform rods (mass ``rod``, length ``link``) with a point mass
    ``hook`` at the bottom, absolute angles ``θ1, θ2``: ``K φ = ω² M φ`` with

        M = [[(m/3 + m + h) l², (m/2 + h) l²], [(m/2 + h) l², (m/3 + h) l²]]
        K = g l diag(m/2 + m + h, m/2 + h)

    Returns ``ω`` [rad/s] and the mode shapes (columns)."""
    m, h, ll = rod, hook, link
    mass = ll**2 * np.array([[m / 3 + m + h, m / 2 + h], [m / 2 + h, m / 3 + h]])
    stiff = G * ll * np.diag([1.5 * m + h, 0.5 * m + h])
    w2, shapes = eigh(stiff, mass)
    return np.sqrt(w2), shapes


@pytest.mark.parametrize("mode", [0, 1])
def test_two_link_chain_normal_modes(mode):
    length, mu, hook = 4.0, 10.0, 20.0  # rope 40 kg, hook 20 kg: both modes matter
    crane = _crane(length, hook_mass=hook, n_links=2, mass_per_length=mu)
    omegas, shapes = _two_rod_chain_modes(length / 2, mu * length / 2, hook)
    # small amplitude: mode 2 bends the rope, its nonlinear frequency shift is ~4e-6·(θ/1e-3)²
    shape = shapes[:, mode] / shapes[0, mode] * 2e-4
    q0 = {"rope_1_sway_x": shape[0], "rope_2_sway_x": shape[1] - shape[0]}  # joint 2 relative
    period = 2 * math.pi / omegas[mode]
    traj = simulate(crane, duration=6.3 * period, q0=q0, dt=period / 100)
    assert _period(traj.t, traj.hook[:, 0]) == pytest.approx(period, rel=2e-6)
    # the hook does not leave the x–z plane
    np.testing.assert_allclose(traj.hook[:, 1], 0.0, atol=1e-12)


def test_two_link_chain_with_light_rope_tends_to_the_simple_pendulum():
    """Rope mass ≪ hook mass: the first mode → √(g/L) (docs/physics.md §6.4 light-rope table)."""
    length = 4.0
    crane = _crane(length, hook_mass=1000.0, n_links=2, mass_per_length=0.01)
    t0 = 2 * math.pi * math.sqrt(length / G)
    traj = simulate(crane, duration=4.2 * t0, q0={"rope_1_sway_x": 1e-3})
    assert _period(traj.t, traj.hook[:, 0]) == pytest.approx(t0, rel=1e-4)


# ------------------------------------------------------------------------ default RK4 step


def _hook_error(crane, duration: float, **kw) -> tuple[float, float]:
    coarse = simulate(crane, duration=duration, integrator="rk4", **kw)
    fine = simulate(crane, duration=duration, dt=coarse.info["dt"] / 10, **kw)
    err = np.max(np.linalg.norm(coarse.hook - fine.hook[::10], axis=1))
    return float(err), coarse.info["dt"]


def test_rk4_default_step_hook_error_shipyard_gantry():
    """Shipped 1-link gantry, 10 m/s wind at 30°, 0.1 rad initial sway: ≤ 1 mm over 20 s."""
    err, dt = _hook_error(load("shipyard_gantry"), 20.0, wind=ConstantWind(10.0, 30.0),
                          q0={"rope_1_sway_x": 0.1, "rope_1_sway_y": -0.05})
    assert err <= 1e-3, f"hook error {err * 1e3:.3g} mm at dt = {dt} s"


def test_rk4_default_step_hook_error_lab_pendulum():
    """Frictionless 1 m pendulum, 0.1 rad initial sway (10 cm): ≤ 1 mm over 20 s."""
    err, dt = _hook_error(_crane(1.0, hook_mass=1.0), 20.0, q0={"rope_1_sway_x": 0.1})
    assert err <= 1e-3, f"hook error {err * 1e3:.3g} mm at dt = {dt} s"


# ------------------------------------------------------------------------ bad input


@pytest.fixture(scope="module")
def gantry():
    return load("shipyard_gantry")


@pytest.mark.parametrize("kw, pattern", [
    ({"q0": {"rope_1_sway_x": math.nan}}, r"q0: joint 'rope_1_sway_x' has non-finite value"),
    ({"v0": {"gantry_travel": math.inf}}, r"v0: joint 'gantry_travel' has non-finite value"),
    ({"q0": [0.0, 0.0, -math.inf, 0.0]}, r"q0: joint 'rope_1_sway_x' has non-finite"),
    ({"q0": {"rope_9_sway_x": 0.1}}, r"q0: unknown joint 'rope_9_sway_x'"),
    ({"q0": [0.0, 0.0]}, r"q0: expected 4 values"),
    ({"q0": {"gantry_travel": 500.0}}, r"q0: joint 'gantry_travel' = .*500\.0.* lies outside"),
    ({"dt": 0.0}, r"dt must be finite and > 0, got 0\.0"),
    ({"dt": -0.01}, r"dt must be finite and > 0, got -0\.01"),
    ({"dt": math.nan}, r"dt must be finite and > 0, got nan"),
    ({"duration": 0.0}, r"duration must be finite and > 0, got 0\.0"),
    ({"duration": -1.0}, r"duration must be finite and > 0"),
    ({"control_dt": -0.5}, r"control_dt must be finite and > 0"),
    ({"integrator": "euler"}, r"integrator 'euler': choose one of dopri5, rk4"),
    ({"engine": "gpu"}, r"engine 'gpu': choose one of auto, compiled, pinocchio"),
    ({"integrator": "dopri5", "dt": 0.01}, r"dt = 0\.01 is the fixed step of integrator 'rk4'"),
    ({"dt": 0.01, "rtol": 1e-6}, r"rtol/atol set the error control of integrator 'dopri5'"),
    ({"rtol": -1e-6}, r"rtol must be finite and > 0, got -1e-06"),
    ({"atol": math.nan}, r"atol must be finite and > 0, got nan"),
    ({"sample_dt": 0.0}, r"sample_dt must be finite and > 0, got 0\.0"),
])
def test_bad_settings_raise_simulation_error(gantry, kw, pattern):
    with pytest.raises(SimulationError, match=pattern):
        simulate(gantry, **({"duration": 1.0} | kw))


def test_initial_state_errors_print_plain_numbers(gantry):
    with pytest.raises(SimulationError, match=r"non-finite value nan$"):
        simulate(gantry, duration=1.0, q0={"rope_1_sway_x": math.nan})


def test_controller_returning_nan_is_reported(gantry):
    with pytest.raises(SimulationError, match=r"controller returned non-finite forces"):
        simulate(gantry, controller=ConstantForce([math.nan, 0.0]), duration=1.0)


@pytest.mark.parametrize("spec, token", [("breeze:5", "breeze"), ("const:fast", "fast"),
                                         ("gust:5:2:t0", "t0")])
def test_unknown_wind_spec_names_the_token(spec, token):
    with pytest.raises(WindSpecError) as err:
        parse_wind_spec(spec)
    assert token in str(err.value)


def test_wind_that_is_not_a_field_is_a_clear_error(gantry):
    with pytest.raises(CranePinError, match=r"float 5.0"):
        simulate(gantry, wind=5.0, duration=1.0)


def test_wind_spec_string_is_parsed(gantry):
    from_string = simulate(gantry, wind="const:5@90", duration=2.0)
    from_field = simulate(gantry, wind=parse_wind_spec("const:5@90"), duration=2.0)
    np.testing.assert_array_equal(from_string.hook, from_field.hook)
    with pytest.raises(WindSpecError, match="breeze"):
        simulate(gantry, wind="breeze:5", duration=1.0)


# ------------------------------------------------------------------------ command line


def test_cli_integrator_options(tmp_path):
    from typer.testing import CliRunner

    from crane_pin.cli.app import app
    from crane_pin.simulation.trajectory import Trajectory

    runner = CliRunner()
    out = tmp_path / "run.csv"
    result = runner.invoke(app, ["simulate", "shipyard_gantry", "--duration", "2", "--q0",
                                 "rope_1_sway_x=0.05", "--rtol", "1e-6", "--atol", "1e-7",
                                 "--sample-dt", "0.1", "-o", str(out)])
    assert result.exit_code == 0, result.output
    traj = Trajectory.load(out)
    assert len(traj) == 21 and traj.t[1] == pytest.approx(0.1)
    result = runner.invoke(app, ["simulate", "shipyard_gantry", "--duration", "1",
                                 "--integrator", "rk4", "--dt", "0.05", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert len(Trajectory.load(out)) == 21
    result = runner.invoke(app, ["simulate", "shipyard_gantry", "--duration", "1", "--dt",
                                 "0.05", "--integrator", "dopri5", "-o", str(out)])
    assert result.exit_code == 2
    assert "fixed step of integrator 'rk4'" in result.output
