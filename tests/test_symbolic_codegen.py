"""Compiled (gcc) crane twin: equals the numeric dynamics and is cached by content hash."""

import shutil

import numpy as np
import pytest

from crane_pin.dynamics import CraneDynamics
from crane_pin.exceptions import SymbolicError
from crane_pin.model import load
from crane_pin.symbolic import casadi_crane_dynamics
from crane_pin.symbolic.codegen import compile_function

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def test_compiled_twin_equals_numeric_and_is_cached(tmp_path):
    crane = load("inteco_3d_crane")
    f = casadi_crane_dynamics(crane)
    compiled = compile_function(f, tmp_path)
    libraries = list(tmp_path.glob("*.so"))
    assert len(libraries) == 1
    mtime = libraries[0].stat().st_mtime_ns

    dyn = CraneDynamics(crane)
    rng = np.random.default_rng(4)
    for _ in range(10):
        x = np.concatenate([crane.q0 + rng.uniform(-0.3, 0.3, crane.nq),
                            rng.uniform(-0.5, 0.5, crane.nv)])
        u, w = rng.uniform(-5, 5, len(crane.actuators)), rng.uniform(-10, 10, 2)
        expected = dyn.rhs(0.0, x, u, w)
        np.testing.assert_allclose(np.asarray(compiled(x, u, w)).ravel(), expected,
                                   rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))

    compile_function(f, tmp_path)  # same source: loaded, not rebuilt
    assert list(tmp_path.glob("*.so")) == libraries
    assert libraries[0].stat().st_mtime_ns == mtime
    compile_function(casadi_crane_dynamics(crane, rho=1.0), tmp_path)  # other physics: new key
    assert len(list(tmp_path.glob("*.so"))) == 2


def test_compiler_failure_raises_symbolic_error(tmp_path):
    f = casadi_crane_dynamics(load("inteco_3d_crane"))
    with pytest.raises(SymbolicError, match="crane_dynamics"):
        compile_function(f, tmp_path, compiler="false")
    assert not list(tmp_path.glob("*.so"))


def test_known_library_round_trip_and_stale_records(tmp_path):
    from crane_pin.symbolic.codegen import known_library, remember_library

    assert known_library("a key", tmp_path) is None
    library = tmp_path / "lib_x.so"
    library.write_bytes(b"\x7fELF")
    remember_library("a key", library, tmp_path)
    assert known_library("a key", tmp_path) == library
    assert known_library("another key", tmp_path) is None
    library.unlink()  # a record whose library left the cache is no hit
    assert known_library("a key", tmp_path) is None


def test_a_cache_that_cannot_be_written_records_nothing_and_raises_nothing(tmp_path):
    # the record is a shortcut: an unwritable cache (here a path under a file) must not cost
    # the compiled engine its library (_compiled_stepper falls back on OSError)
    from crane_pin.symbolic.codegen import known_library, remember_library

    blocked = tmp_path / "a_file"
    blocked.write_text("")
    remember_library("a key", tmp_path / "lib_x.so", blocked)
    assert known_library("a key", blocked) is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_engine_found_by_key_follows_the_model(tmp_path):
    """The compiled engine is found by the crane's numbers without building its graph; a crane
    whose model was changed in place gets its own library, with its own physics."""
    from crane_pin.simulation import compiled

    crane = load("shipyard_gantry")
    x = np.concatenate([crane.q0, np.zeros(crane.nv)])
    x[crane.nq + 2] = 0.05  # the rope swinging
    u = np.zeros(len(crane.actuator_v_indices))
    w = np.tile([[8.0], [0.0]], len(crane.drag_bodies))  # (x, y) per drag body
    f1, _, _ = compiled._build_kernels(crane, 1.2, 0.01, tmp_path)
    f1_again, _, _ = compiled._build_kernels(crane, 1.2, 0.01, tmp_path)
    assert np.array_equal(np.asarray(f1(x, u, w)), np.asarray(f1_again(x, u, w)))
    heavier = load("shipyard_gantry")
    hook = heavier.model.njoints - 1  # the last joint carries the hook block
    inertia = heavier.model.inertias[hook]
    inertia.mass = 2.0 * inertia.mass
    heavier.model.inertias[hook] = inertia
    assert compiled._engine_key(heavier, 1.2, 0.01) != compiled._engine_key(crane, 1.2, 0.01)
    f2, _, _ = compiled._build_kernels(heavier, 1.2, 0.01, tmp_path)
    expected = CraneDynamics(heavier).rhs(0.0, x, u, np.array([8.0, 0.0]))
    np.testing.assert_allclose(np.asarray(f2(x, u, w)).ravel(), expected, rtol=1e-9, atol=1e-12)
    assert not np.allclose(np.asarray(f1(x, u, w)), np.asarray(f2(x, u, w)))
