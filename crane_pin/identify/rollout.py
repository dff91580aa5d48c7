"""The re-simulation of a record as one CasADi function, with its exact Jacobian.

For a tree crane the output-error objective needs hundreds of re-simulations; the numeric
(``pin.aba``) simulator spends them in Python overhead. Here the whole rollout is one CasADi
``mapaccum`` of the project's RK4 step (:func:`crane_pin.symbolic.integrators.rk4_step`) of the
symbolic twin (:func:`crane_pin.symbolic.crane_acceleration_sx`, verified against ``pin.aba``),
with the fitted friction coefficients as symbols ``θ``: joint ``i`` of parameter ``p`` gets
``d_i = s_i θ_p`` (viscous) or ``c_i = s_i θ_p`` (Coulomb), ``s_i`` its share
(:meth:`FrictionParameters.slot`), in the twin's ``τ = S u − d v − c tanh(v / v_s)``. The
Jacobian with respect to ``(x_0, θ)`` comes from forward-mode AD instead of finite differences.

The wind is linear between the record's samples, so the mid-step wind is their mean; with that,
the rollout at the true parameters is :func:`crane_pin.simulation.simulate` of the record.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from crane_pin.dynamics.friction import COULOMB_VELOCITY
from crane_pin.identify.parameters import FrictionParameters
from crane_pin.model.crane import Crane
from crane_pin.symbolic.integrators import rk4_step
from crane_pin.symbolic.twin import crane_acceleration_sx


class Rollout:
    """``X(x_0, θ) = [x_1 … x_N]`` under recorded inputs, and ``∂X/∂(x_0, θ)``.

    Parameters
    ----------
    crane : Crane
        A crane without loop closures.
    parameters : FrictionParameters
    u : numpy.ndarray
        Motor forces over each step ``(N, nu)`` [N].
    wind : numpy.ndarray
        Horizontal wind at the sample times ``(N + 1, 2)`` [m/s] (linear in between).
    dt : float
        Step [s].
    """

    def __init__(self, crane: Crane, parameters: FrictionParameters, u: np.ndarray,
                 wind: np.ndarray, dt: float, coulomb_velocity: float = COULOMB_VELOCITY) -> None:
        model = crane.model
        nx, nu, npar = model.nq + model.nv, len(crane.actuators), len(parameters.names)
        x, uu = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        w, theta = ca.SX.sym("w", 2), ca.SX.sym("theta", npar)
        damping = ca.SX(ca.DM(np.asarray(model.damping, dtype=float)))
        friction = ca.SX(ca.DM(np.asarray(model.friction, dtype=float)))
        for p, name in enumerate(parameters.names):
            kind, idx, share = parameters.slot(name)
            coefficients = damping if kind == "viscous" else friction
            for i in idx:
                coefficients[int(i)] = share * theta[p]
        q, v = x[: model.nq], x[model.nq:]
        vdot = crane_acceleration_sx(crane, q, v, uu, w, coulomb_velocity=coulomb_velocity,
                                     damping=damping, friction=friction)
        f = ca.Function("f", [x, uu, w, theta], [ca.vertcat(v, vdot)])
        w0, w1 = ca.SX.sym("w0", 2), ca.SX.sym("w1", 2)
        x_next = rk4_step(lambda xs, us, ws: f(xs, us, ws, theta), x, uu,
                          (w0, 0.5 * (w0 + w1), w1), dt)
        step = ca.Function("step", [x, uu, w0, w1, theta], [x_next])
        n = len(u)
        roll = step.mapaccum("roll", n)
        x0s, ths = ca.MX.sym("x0", nx), ca.MX.sym("theta", npar)
        traj = roll(x0s, ca.DM(u.T), ca.DM(wind[:-1].T), ca.DM(wind[1:].T), ca.repmat(ths, 1, n))
        flat = ca.vec(traj)
        z = ca.vertcat(x0s, ths)
        self._f = ca.Function("rollout", [x0s, ths], [flat])
        self._jac = ca.Function("rollout_jac", [x0s, ths], [flat, ca.jacobian(flat, z)])
        self.nx, self.n = nx, n

    def states(self, x0: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """States ``(N + 1, nx)`` including ``x_0``."""
        xs = np.asarray(self._f(x0, theta)).reshape(self.n, self.nx)
        return np.vstack([x0, xs])

    def jacobian(self, x0: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States ``(N + 1, nx)`` and ``∂vec(x_1 … x_N)/∂(x_0, θ)`` ``(N·nx, nx + p)``."""
        flat, jac = self._jac(x0, theta)
        xs = np.asarray(flat).reshape(self.n, self.nx)
        return np.vstack([x0, xs]), np.asarray(jac)
