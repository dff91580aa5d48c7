"""mpc.nmpc.integrators.rk4_linearisation against the SX Jacobian of rk4."""

import casadi as ca
import numpy as np
import pytest

from crane_pin.exceptions import ControllerError
from mpc.nmpc.integrators import rk4, rk4_linearisation


def _pendulum_cart() -> ca.Function:
    """A cart (position free: no column of x[0] in ∂f/∂x) with a damped pendulum, wind p, and a
    soft end stop on x[1] (an if_else branch)."""
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", 1)
    stop = ca.if_else(x[1] > 1.0, -50.0 * (x[1] - 1.0), 0.0)
    acc = u[0] + 0.3 * ca.sin(x[2]) * x[3] ** 2 + stop
    dd = -9.81 * ca.sin(x[2]) - acc * ca.cos(x[2]) - 0.1 * x[3] + p[0] * ca.sqrt(1 + x[3] ** 2)
    xdot = ca.vertcat(x[1], acc, x[3], dd + 0 * u[1])
    return ca.Function("f", [x, u, p], [xdot])


@pytest.mark.parametrize("substeps", [1, 3])
def test_equals_the_jacobian_of_rk4(substeps: int) -> None:
    f = _pendulum_cart()
    F = rk4(f, 0.1, substeps)
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", 1)
    J_ref = ca.jacobian(F(x, u, p), ca.vertcat(x, u))
    xn, J = rk4_linearisation(f, 0.1, substeps)(x, u, p)
    assert J.sparsity() == J_ref.sparsity()  # the structural zeros (column x[0], column u[1])
    ref = ca.Function("ref", [x, u, p], [F(x, u, p), J_ref])
    new = ca.Function("new", [x, u, p], [xn, J])
    rng = np.random.default_rng(3)
    for _ in range(50):  # both sides of the end stop
        args = (rng.uniform(-2, 2, 4), rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 1))
        (x1, J1), (x2, J2) = ref(*args), new(*args)
        assert np.array_equal(np.array(x1), np.array(x2))  # the same arithmetic as rk4
        np.testing.assert_allclose(np.array(J2), np.array(J1), rtol=0, atol=1e-13)


def test_bad_steps_are_refused() -> None:
    with pytest.raises(ControllerError, match="substeps"):
        rk4_linearisation(_pendulum_cart(), 0.1, 0)
    with pytest.raises(ControllerError, match="dt"):
        rk4_linearisation(_pendulum_cart(), 0.0)


def test_chained_substeps_equal_the_jacobian_of_the_whole_interval() -> None:
    # the RTI's linearisation of an interval of several RK4 substeps (INTECO: 5) is the chain
    # rule over one substep's rk4_linearisation: the same Jacobian as the SX one of rk4
    from mpc.nmpc.problem import OCP
    from mpc.nmpc.rti import _chained_linearisation
    from mpc.nmpc.transcription import Transcription

    f = _pendulum_cart()
    ocp = OCP(f, N=3, dt=0.1, substeps=5, Q=[1.0, 1.0, 1.0, 1.0], R=0.1)
    lin, _ = _chained_linearisation(Transcription(ocp))
    F = rk4(f, 0.1, 5)
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", 1)
    ref = ca.Function("ref", [x, u, p], [F(x, u, p),
                                         ca.densify(ca.jacobian(F(x, u, p), ca.vertcat(x, u)))])
    rng = np.random.default_rng(5)
    for _ in range(20):
        args = (rng.uniform(-2, 2, 4), rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 1))
        out = np.array(lin(*args)).ravel()
        x1, J1 = (np.array(a) for a in ref(*args))
        np.testing.assert_allclose(out[:4], x1.ravel(), rtol=0, atol=1e-14)
        np.testing.assert_allclose(out[4:].reshape(6, 4).T, J1, rtol=0, atol=1e-12)
