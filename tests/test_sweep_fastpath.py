"""Fast path (compiled twin, mapaccum of RK4 steps) against the Pinocchio simulation path."""

import shutil

import numpy as np
import pytest

from crane_pin.exceptions import SimulationError
from crane_pin.model import load
from crane_pin.simulation import ConstantForce, simulate
from crane_pin.sweep.fastpath import FastSimulator
from crane_pin.sweep.task import run_task
from crane_pin.wind import parse_wind_spec

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


@pytest.fixture(scope="module")
def crane():
    return load("shipyard_gantry")


@pytest.fixture(scope="module")
def fast(crane, tmp_path_factory):
    return FastSimulator(crane, chunk=128, cache_dir=tmp_path_factory.mktemp("cache"))


def test_fast_path_matches_pinocchio_within_1mm_over_60s(crane, fast):
    """The issue asks for the hook within 1 mm of the Pinocchio path over 60 s; the two run the
    same RK4 scheme, step and wind samples, so they agree to rounding error (measured 4e-15 m),
    and the test holds them to 1e-9 m in a steady wind (the same at every point)."""
    wind = parse_wind_spec("const:12@30")
    q0 = {"rope_1_sway_x": 0.05}
    ref = simulate(crane, wind=wind, duration=60.0, q0=q0, integrator="rk4")
    got = fast.simulate(wind, 60.0, q0=q0)  # the same default step as the Pinocchio RK4 path
    assert got.info["dt"] == ref.info["dt"] and len(got) == len(ref)
    assert got.t[-1] == pytest.approx(60.0, abs=1e-9)
    assert np.max(np.linalg.norm(got.hook - ref.hook, axis=1)) < 1e-9
    np.testing.assert_allclose(got.sway, ref.sway, atol=1e-6)
    np.testing.assert_allclose(got.energy, ref.energy, rtol=1e-9)
    np.testing.assert_allclose(got.wind, ref.wind, atol=1e-12)
    assert got.sway_peak() == pytest.approx(ref.sway_peak(), abs=1e-6)


def test_outputs_equal_crane_methods(crane, fast):
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = np.concatenate([crane.q0 + rng.uniform(-0.3, 0.3, crane.nq),
                            rng.uniform(-0.5, 0.5, crane.nv)])
        y = np.asarray(fast._outputs(x)).ravel()
        q, v = x[:crane.nq], x[crane.nq:]
        np.testing.assert_allclose(y[:3], crane.hook_position(q), atol=1e-12)
        np.testing.assert_allclose(y[3:5], crane.sway_angles(q), atol=1e-12)
        assert y[5] == pytest.approx(crane.energy(q, v), rel=1e-12)


def test_constant_input_matches_open_loop_simulation(crane, tmp_path):
    u = np.array([5e4, -1e4])
    ref = simulate(crane, ConstantForce(u), duration=13.0, dt=0.05)
    fast = FastSimulator(crane, dt=0.05, chunk=128, cache_dir=tmp_path)
    got = fast.simulate(None, 13.0, u=u)  # 260 steps: crosses chunk boundaries
    assert len(got) == len(ref) == 261
    assert np.max(np.linalg.norm(got.hook - ref.hook, axis=1)) < 1e-6
    np.testing.assert_array_equal(got.u, ref.u)


def test_spatial_turbulence_stays_within_1cm_of_the_full_path(crane, fast):
    """Spatial turbulence is sampled along the drag bodies' path of a run before (module
    docstring): over 60 s, while the free trolley drifts 25 m downwind onto its rail-end buffer
    (t ≈ 56 s), the hook stays within 1 cm of ``simulate(integrator="rk4")``, which reads the
    field at every stage's own body positions. Measured: hook 0.46 mm, sway 3.1e-5 rad after 7
    passes; a fixed 3 passes left 2.4 mm and 1.3e-4 rad once the buffer stops the trolley, the
    bodies held at rest alone ~3 m (those two on an earlier realisation of the field)."""
    spec = "kaimal:12:ti=0.15:seed=3:duration=600@30"
    q0 = {"rope_1_sway_x": 0.05}
    ref = simulate(crane, wind=parse_wind_spec(spec), duration=60.0, q0=q0, integrator="rk4")
    got = fast.simulate(parse_wind_spec(spec), 60.0, q0=q0)
    travel = np.linalg.norm(ref.hook[:, :2] - ref.hook[0, :2], axis=1)
    assert travel.max() > 10.0  # the case travels: rest positions alone would not do
    assert ref.q[:, crane.q_index(crane.roles.joints["trolley"])].max() > 25.0  # onto the buffer
    assert got.info["spatial_wind_change"] < 1e-3 and got.info["spatial_passes"] > 3
    assert np.max(np.linalg.norm(got.hook - ref.hook, axis=1)) < 1e-2
    np.testing.assert_allclose(got.sway, ref.sway, atol=1e-4)
    np.testing.assert_allclose(got.wind, ref.wind, atol=1e-2)  # at the hook, as simulate says


def test_unsettled_spatial_wind_is_logged(fast, monkeypatch, caplog):
    """Capped at two passes the sampled Kaimal wind still moves by metres per second: said."""
    monkeypatch.setattr("crane_pin.sweep.fastpath.MAX_SPATIAL_PASSES", 2)
    got = fast.simulate(parse_wind_spec("kaimal:12:ti=0.15:seed=3:duration=600@30"), 30.0)
    assert got.info["spatial_passes"] == 2 and got.info["spatial_wind_change"] > 1e-3
    assert "still changed by" in caplog.text


def test_a_height_profile_runs_and_bad_inputs_are_rejected(crane, fast):
    wind = parse_wind_spec("const:10:profile=power")
    ref = simulate(crane, wind=wind, duration=5.0, integrator="rk4")
    got = fast.simulate(wind, 5.0)
    assert np.max(np.linalg.norm(got.hook - ref.hook, axis=1)) < 1e-3
    with pytest.raises(SimulationError, match="u: expected"):
        fast.simulate(None, 5.0, u=np.zeros(3))


def test_engine_fast_in_a_sweep_row():
    params = {"run_id": "x", "duration": 20.0, "wind": "const:{wind_speed}", "wind_speed": 8.0}
    ref, got = run_task(params), run_task({**params, "engine": "fast"})
    assert ref["status"] == got["status"] == "ok"
    assert got["sway_peak_rad"] == pytest.approx(ref["sway_peak_rad"], abs=1e-9)
    bad = run_task({**params, "engine": "fast", "controller": "mpc"})
    assert bad["status"] == "error" and "open loop only" in bad["error"]
