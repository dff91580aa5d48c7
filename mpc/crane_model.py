"""Prediction models derived from a :class:`~crane_pin.model.Crane` for the crane NMPC.

Two models, same interface (:class:`PredictionModel`):

* :func:`twin_model` -- the full CasADi twin ``casadi_crane_dynamics(crane)``, state ``x = [q; v]``
  of the crane itself (every rope link).
* :func:`pendulum_model` -- a reduced model: one rigid pendulum on the gantry/trolley, state
  ``x = [x_g, y_t, a, c; velocities]`` with the single-link joint angles of the URDF convention
  (hook direction ``(sin a cos c, sin c, -cos a cos c)``). Parameters come from the same crane:
  the suspended bodies' mass ``m``, first moment ``S = Σ m_i d_i`` and inertia about the
  suspension point ``I = Σ (m_i d_i² + I_i)`` give the equivalent point pendulum
  ``l_eq = I / S``, ``m_eq = S² / I`` (same period, same gravity moment ``m g l_c``, same
  coupling) with ``m − m_eq`` added to the carriages; drag ``(C_D A)_eq = Σ (C_D A)_b d_b / l_eq``
  (same moment); viscous, Coulomb and pivot friction from the URDF. Lagrange's equations of a
  point mass on the moving carriage::

      (M_c + m_eq Jᵀ J) s̈ = S u − d ṡ − c tanh(ṡ / v_s) + Jᵀ (F_drag − m_eq g e_z) − m_eq Jᵀ J̇ ṡ

  with ``J = ∂p/∂s`` of the pendulum point ``p(s)``.

Both models take **scaled inputs** ``u_s = u / u_scale`` (``u_scale = crane.force_limits``, so the
box is ``|u_s| <= 1``) and the horizontal wind ``w`` [m/s] as the stage parameter. Each gives the
hook position and the sway angles ``(atan2(Δx, −Δz), atan2(Δy, −Δz))`` (the simulator's
definition) as CasADi Functions of ``x``, and maps the plant state ``(q, v)`` to its own ``x``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from crane_pin.dynamics.drag import AIR_DENSITY
from crane_pin.exceptions import ControllerError
from crane_pin.model.crane import Crane
from crane_pin.simulation.metrics import drag_equilibrium_gain
from crane_pin.symbolic.aba import kinematics_sx
from crane_pin.symbolic.twin import crane_acceleration_sx


@dataclass
class PredictionModel:
    """A CasADi prediction model of a crane, in the form the NMPC needs.

    Attributes
    ----------
    name : str
    f : ca.Function
        ``f(x, u_s, w) -> xdot`` with scaled inputs ``u_s = u / u_scale``.
    hook : ca.Function
        ``hook(x) -> (3,)`` hook position [m], world frame.
    sway : ca.Function
        ``sway(x) -> (4,)``: sway angles (2,) [rad] and their rates (2,) [rad/s].
    state : callable
        ``state(q, v) -> x``: the model state for a plant state.
    u_scale : numpy.ndarray
        Force per unit scaled input [N] (the actuator force limits).
    axis_q, axis_v : numpy.ndarray
        Indices in ``x`` of the actuated axes' positions and velocities (actuator order).
    x_lb, x_ub : numpy.ndarray
        Travel and speed limits of the axes, ``±inf`` elsewhere.
    drag_gain : float
        ``k`` of ``tan θ_qs = k |w_rel| w_rel`` [s²/m²] (the crane's drag equilibrium).
    """

    name: str
    f: ca.Function
    hook: ca.Function
    sway: ca.Function
    state: Callable[[np.ndarray, np.ndarray], np.ndarray]
    u_scale: np.ndarray
    axis_q: np.ndarray
    axis_v: np.ndarray
    x_lb: np.ndarray
    x_ub: np.ndarray
    drag_gain: float

    @property
    def nx(self) -> int:
        return int(self.f.size1_in(0))

    @property
    def nu(self) -> int:
        return int(self.f.size1_in(1))

    def __repr__(self) -> str:
        return (f"PredictionModel({self.name!r}, nx={self.nx}, nu={self.nu}, "
                f"instructions={self.f.n_instructions()})")


def _angles(d: ca.SX) -> ca.SX:
    """Sway angles ``(atan2(dx, −dz), atan2(dy, −dz))`` of the hook-minus-suspension vector."""
    return ca.vertcat(ca.atan2(d[0], -d[2]), ca.atan2(d[1], -d[2]))


def _sway_function(x: ca.SX, d: ca.SX, nq: int) -> ca.Function:
    ang = _angles(d)
    rate = ca.jtimes(ang, x[:nq], x[nq:])
    return ca.Function("sway", [x], [ca.vertcat(ang, rate)])


def _axis_limits(crane: Crane, nx: int, nq: int) -> tuple[np.ndarray, np.ndarray]:
    """Travel and speed bounds of the actuated axes in ``x = [q; v]``, free elsewhere."""
    model = crane.model
    lb, ub = np.full(nx, -np.inf), np.full(nx, np.inf)
    for iq, iv in zip(crane_axis_q(crane), crane.actuator_v_indices, strict=True):
        lb[iq], ub[iq] = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        lb[nq + iv], ub[nq + iv] = -model.velocityLimit[iv], model.velocityLimit[iv]
    return lb, ub


def crane_axis_q(crane: Crane) -> list[int]:
    """Configuration indices of the actuated axes, in actuator order."""
    return [crane.q_index(crane.roles.joints[r]) for r in crane.actuators]


def twin_model(crane: Crane, rho: float = AIR_DENSITY,
               coulomb_velocity: float = 0.01) -> PredictionModel:
    """The full twin ``xdot = f([q; v], u, w)`` of :func:`casadi_crane_dynamics`, scaled inputs.

    ``coulomb_velocity`` [m/s] smooths the Coulomb friction of the prediction (the plant keeps its
    own); a larger value than the plant's keeps RK4 on coarse shooting intervals stable.
    """
    model = crane.model
    nq = model.nq
    x = ca.SX.sym("x", 2 * nq)
    us = ca.SX.sym("u", len(crane.actuators))
    w = ca.SX.sym("w", 2)
    scale = crane.force_limits.astype(float)
    q, v = x[:nq], x[nq:]
    vdot = crane_acceleration_sx(crane, q, v, us * ca.DM(scale), w, rho, coulomb_velocity)
    f = ca.Function("crane_twin", [x, us, w], [ca.vertcat(v, vdot)], ["x", "u", "p"], ["xdot"])
    kin = kinematics_sx(model, q, v)
    hook = kin.world[crane.hook_joint - 1].act_point(ca.DM(crane.hook_point))
    susp = kin.world[crane.suspension_joint - 1].translation
    q_idx = crane_axis_q(crane)
    v_idx = [nq + int(i) for i in crane.actuator_v_indices]
    lb, ub = _axis_limits(crane, 2 * nq, nq)
    return PredictionModel(
        name=f"twin:{crane.name}", f=f, hook=ca.Function("hook", [x], [hook]),
        sway=_sway_function(x, hook - susp, nq),
        state=lambda qq, vv: np.concatenate([qq, vv]), u_scale=scale,
        axis_q=np.array(q_idx), axis_v=np.array(v_idx), x_lb=lb, x_ub=ub,
        drag_gain=drag_equilibrium_gain(crane, rho))


@dataclass(frozen=True)
class PendulumParameters:
    """Lumped parameters of the reduced model, taken from a crane (see the module docstring).

    Attributes
    ----------
    carriage_mass : (2,) [kg] masses moved by the gantry (it carries the trolley) and by the
        trolley, besides ``m_eq``
    m_eq, l_eq : [kg], [m] equivalent point pendulum
    hook_length : [m] suspension point to hook
    height : [m] suspension point height
    gravity : [m/s²] the crane model's ``g``
    cda_eq : [m²] equivalent drag area at ``l_eq``
    damping, coulomb : (2,) axis viscous [N·s/m] and Coulomb [N] friction
    pivot_damping : [N·m·s/rad] per sway angle
    """

    carriage_mass: np.ndarray
    m_eq: float
    l_eq: float
    hook_length: float
    height: float
    gravity: float
    cda_eq: float
    damping: np.ndarray
    coulomb: np.ndarray
    pivot_damping: float

    @classmethod
    def from_crane(cls, crane: Crane) -> PendulumParameters:
        if tuple(crane.actuators) != ("gantry", "trolley"):
            raise ControllerError(f"pendulum model: crane '{crane.name}' has actuators "
                                  f"{crane.actuators}; the reduced model has gantry and trolley "
                                  "only (use the twin model for a hoist)")
        model = crane.model
        mom = crane.pendulum_moments()
        s_joint = crane.suspension_joint
        m_sus = mom.mass
        l_eq = mom.length
        m_eq = mom.first * mom.first / mom.inertia
        g_id, t_id = crane.roles.joints["gantry"], crane.roles.joints["trolley"]
        m_gantry = crane.mass_below(g_id) - m_sus
        m_trolley = crane.mass_below(t_id) - m_sus
        iv = crane.actuator_v_indices
        return cls(carriage_mass=np.array([m_gantry, m_trolley]) + (m_sus - m_eq),
                   m_eq=m_eq, l_eq=l_eq, hook_length=crane.rope_length(crane.q0),
                   height=mom.height, gravity=crane.gravity, cda_eq=mom.drag / l_eq,
                   damping=model.damping[iv].copy(),
                   coulomb=model.friction[iv].copy(),
                   pivot_damping=float(model.damping[crane.v_index(s_joint)]))


def pendulum_period(crane: Crane) -> float:
    """Small-sway period ``2π √(I / (g S))`` [s] of the suspended bodies as one rigid pendulum
    (:meth:`crane_pin.model.Crane.pendulum_moments`, ``g`` of the model)."""
    mom = crane.pendulum_moments()
    return 2 * np.pi * float(np.sqrt(mom.inertia / (crane.gravity * mom.first)))


def _direction(a: ca.SX, c: ca.SX) -> ca.SX:
    return ca.vertcat(ca.sin(a) * ca.cos(c), ca.sin(c), -ca.cos(a) * ca.cos(c))


def pendulum_model(crane: Crane, rho: float = AIR_DENSITY,
                   coulomb_velocity: float = 0.01) -> PredictionModel:
    """Reduced model: one rigid pendulum on the gantry/trolley (see the module docstring)."""
    par = PendulumParameters.from_crane(crane)
    x = ca.SX.sym("x", 8)
    us = ca.SX.sym("u", 2)
    w = ca.SX.sym("w", 2)
    s, sd = x[:4], x[4:]
    scale = crane.force_limits.astype(float)
    u = us * ca.DM(scale)
    susp = ca.vertcat(s[0], s[1], par.height)
    p = susp + par.l_eq * _direction(s[2], s[3])
    J = ca.jacobian(p, s)
    Jd_sd = ca.jtimes(J @ sd, s, sd)
    vel = J @ sd
    rel = ca.vertcat(w[0], w[1], 0) - vel
    speed = ca.if_else(ca.dot(rel, rel) > 0, ca.norm_2(rel), 0)
    drag = 0.5 * rho * par.cda_eq * speed * rel
    M = ca.diag(ca.vertcat(par.carriage_mass[0], par.carriage_mass[1], 0, 0)) + par.m_eq * J.T @ J
    tau = ca.vertcat(u[0] - par.damping[0] * sd[0]
                     - par.coulomb[0] * ca.tanh(sd[0] / coulomb_velocity),
                     u[1] - par.damping[1] * sd[1]
                     - par.coulomb[1] * ca.tanh(sd[1] / coulomb_velocity),
                     -par.pivot_damping * sd[2], -par.pivot_damping * sd[3])
    rhs = tau + J.T @ (drag - ca.vertcat(0, 0, par.m_eq * par.gravity)) - par.m_eq * J.T @ Jd_sd
    sdd = ca.solve(M, rhs)
    f = ca.Function("crane_pendulum", [x, us, w], [ca.vertcat(sd, sdd)],
                    ["x", "u", "p"], ["xdot"])
    d_hook = par.hook_length * _direction(s[2], s[3])
    hook = ca.Function("hook", [x], [susp + d_hook])
    lb, ub = np.full(8, -np.inf), np.full(8, np.inf)
    model = crane.model
    for k, role in enumerate(("gantry", "trolley")):
        j = crane.roles.joints[role]
        iq, iv = crane.q_index(j), crane.v_index(j)
        lb[k], ub[k] = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        lb[4 + k], ub[4 + k] = -model.velocityLimit[iv], model.velocityLimit[iv]
    axes = [crane.q_index(crane.roles.joints[r]) for r in ("gantry", "trolley")]

    def state(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        a, ad = crane.chord_angles(q, v)
        return np.concatenate([q[axes], a, v[axes], ad])

    return PredictionModel(
        name=f"pendulum:{crane.name}", f=f, hook=hook, sway=_sway_function(x, d_hook, 4),
        state=state, u_scale=scale, axis_q=np.array([0, 1]), axis_v=np.array([4, 5]),
        x_lb=lb, x_ub=ub, drag_gain=drag_equilibrium_gain(crane, rho))


MODELS = {"twin": twin_model, "pendulum": pendulum_model}


def make_model(name: str, crane: Crane, **kw) -> PredictionModel:
    """Prediction model by name: ``"twin"`` or ``"pendulum"``."""
    if name not in MODELS:
        raise ControllerError(f"unknown prediction model {name!r}; "
                              f"expected one of {sorted(MODELS)}")
    return MODELS[name](crane, **kw)
