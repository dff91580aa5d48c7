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
