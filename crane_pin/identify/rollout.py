"""The re-simulation of a record as one CasADi function, with its exact Jacobian.

For a tree crane the output-error objective needs hundreds of re-simulations; the numeric
(``pin.aba``) simulator spends them in Python overhead. Here the whole RK4 rollout is one CasADi
``mapaccum`` of the symbolic twin (:mod:`crane_pin.symbolic.twin`, verified against ``pin.aba``),
and the Jacobian with respect to ``(x_0, θ)`` comes from forward-mode AD instead of finite
differences. The friction parameters enter through the linearity of ABA in ``τ``:

    v̇(θ) = ABA(q, v, τ_0) + M⁻¹ δτ(θ),   M⁻¹ δτ = ABA(q, 0, δτ) − ABA(q, 0, 0),

with ``τ_0`` the twin's torque with the fitted coefficients set to zero and
``δτ = −d v − c tanh(v / v_s)`` on the fitted joints (symbolic ``d``, ``c``).
"""

from __future__ import annotations

import copy

import casadi as ca
import numpy as np
import pinocchio as pin

from crane_pin.dynamics.friction import COULOMB_VELOCITY
from crane_pin.identify.parameters import FrictionParameters
from crane_pin.model.crane import Crane
from crane_pin.symbolic.aba import aba_sx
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
        model = pin.Model(crane.model)
        viscous, coulomb = [], []   # (v index, share, parameter position)
        damping, friction = np.array(model.damping), np.array(model.friction)
        for p, name in enumerate(parameters.names):
            kind, idx, share = parameters._slot(name)
            (viscous if kind == "viscous" else coulomb).extend((int(i), share, p) for i in idx)
            (damping if kind == "viscous" else friction)[idx] = 0.0
        model.damping, model.friction = damping, friction
        bare = copy.copy(crane)
        bare.model = model

        nx, nu, npar = model.nq + model.nv, len(crane.actuators), len(parameters.names)
        x, uu = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        w, theta = ca.SX.sym("w", 2), ca.SX.sym("theta", npar)
        q, v = x[: model.nq], x[model.nq:]
        delta = [ca.SX(0)] * model.nv
        for i, share, p in viscous:
            delta[i] = delta[i] - share * theta[p] * v[i]
        for i, share, p in coulomb:
            delta[i] = delta[i] - share * theta[p] * ca.tanh(v[i] / coulomb_velocity)
        zero, fext = ca.SX.zeros(model.nv), ca.SX.zeros(6, model.njoints - 1)
        vdot = (crane_acceleration_sx(bare, q, v, uu, w, coulomb_velocity=coulomb_velocity)
                + aba_sx(model, q, zero, ca.vertcat(*delta), fext)
                - aba_sx(model, q, zero, zero, fext))
        f = ca.Function("f", [x, uu, w, theta], [ca.vertcat(v, vdot)])
        w0, w1 = ca.SX.sym("w0", 2), ca.SX.sym("w1", 2)
        wm = 0.5 * (w0 + w1)
        k1 = f(x, uu, w0, theta)
        k2 = f(x + 0.5 * dt * k1, uu, wm, theta)
        k3 = f(x + 0.5 * dt * k2, uu, wm, theta)
        k4 = f(x + dt * k3, uu, w1, theta)
        step = ca.Function("step", [x, uu, w0, w1, theta],
                           [x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)])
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
