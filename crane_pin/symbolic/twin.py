"""CasADi twin of :class:`crane_pin.dynamics.CraneDynamics`: ``xdot = f(x, u, w)`` in SX.

Same physics as the numeric dynamics (which uses ``pin.aba``), term by term, through the same
laws (:mod:`crane_pin.laws`, docs/physics.md §2):

    tau   = S u - d v - c tanh(v / v_s)                      (motors, viscous + smoothed Coulomb)
          + F_s(x, xdot) on a travel axis past its URDF limit  (rail-end buffers)
          + F_h(x, xdot, x_h) on a braked or driven travel axis (brake or drive, given carriages)
    F_b   = 1/2 rho (C_D A)_b |w_b - v_b| (w_b - v_b)         (drag on each drag body b)
    vdot  = ABA(q, v, tau, f_ext),  f_ext_b = (R_b^T F_b, p_b x R_b^T F_b)  in the joint frame

with ``d = model.damping`` (also the pivot damping of the rope joints), ``c = model.friction``,
``w_b = R_b^T (w_x, w_y, 0)`` the one horizontal wind ``w`` seen in the axes of the body's joint and
``v_b = v_i + omega_i x p_b`` the velocity of the drag point ``p_b`` in the same axes.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from crane_pin import laws
from crane_pin.dynamics.carriages import Carriages, rail_buffers
from crane_pin.exceptions import SymbolicError
from crane_pin.laws import AIR_DENSITY, COULOMB_VELOCITY
from crane_pin.model.crane import Crane
from crane_pin.symbolic.aba import aba_sx, kinematics_sx


def crane_acceleration_sx(crane: Crane, q: ca.SX, v: ca.SX, u: ca.SX, w: ca.SX,
                          rho: float = AIR_DENSITY,
                          coulomb_velocity: float = COULOMB_VELOCITY,
                          damping: ca.SX | None = None, friction: ca.SX | None = None,
                          buffers: bool = True, carriages: Carriages | None = None,
                          hold: ca.SX | None = None) -> ca.SX:
    """Joint accelerations ``vdot`` (nv,) as an SX expression of ``q``, ``v``, ``u``, ``w``.

    Parameters
    ----------
    crane : Crane
    q, v : ca.SX
        Configuration (nq,) and velocity (nv,).
    u : ca.SX
        Motor forces [N] in ``crane.actuators`` order (nu,).
    w : ca.SX
        Horizontal wind (w_x, w_y) [m/s]: (2,) the same at every drag body, or (2, n_bodies)
        with column ``b`` the wind at ``crane.drag_bodies[b]``.
    rho : float
        Air density [kg/m^3].
    coulomb_velocity : float
        Smoothing velocity ``v_s`` of the Coulomb friction [m/s or rad/s].
    damping, friction : ca.SX or array, optional
        Viscous ``d`` [N·s/m or N·m·s/rad] and Coulomb ``c`` [N or N·m] coefficients (nv,) in
        place of ``model.damping`` / ``model.friction``, e.g. with symbolic entries for the
        parameters an identification fits.
    buffers : bool
        Add the rail-end buffers of the travel axes at their URDF limits
        (:func:`crane_pin.dynamics.carriages.rail_buffers`), as :class:`CraneDynamics` has in
        every carriage mode; they act only past the limits.
    carriages : Carriages, optional
        Add the brake or drive force of each braked or driven axis
        (:attr:`Carriages.held <crane_pin.dynamics.carriages.Carriages.held>`, through
        :meth:`~crane_pin.dynamics.carriages.Axis.hold_force`), as its :class:`CraneDynamics`
        has them.
    hold : ca.SX, optional
        The positions [m] those axes hold, one per held axis (needed with ``carriages``).
    """
    model = crane.model
    d_all = ca.SX(ca.DM(np.asarray(model.damping, float)) if damping is None else damping)
    c_all = ca.SX(ca.DM(np.asarray(model.friction, float)) if friction is None else friction)
    for label, coef in (("damping", d_all), ("friction", c_all)):
        if coef.shape != (model.nv, 1):
            raise SymbolicError(f"crane '{crane.name}': {label} needs {model.nv} coefficients, "
                                f"got shape {coef.shape}")
    xp = laws.casadi_namespace()
    kin = kinematics_sx(model, q, v)
    tau = [ca.SX(0)] * model.nv
    for k, iv in enumerate(crane.actuator_v_indices):
        tau[int(iv)] = tau[int(iv)] + u[k]
    for iv in range(model.nv):
        torque = laws.friction_torque(v[iv], d_all[iv], c_all[iv], coulomb_velocity, xp)
        if not torque.is_zero():  # zero coefficients fold away: frictionless joints cost nothing
            tau[iv] = tau[iv] + torque

    if buffers:
        for b in rail_buffers(crane):
            tau[b.v_index] = tau[b.v_index] + b.force_sx(q[b.q_index], v[b.v_index])
    held = carriages.held if carriages is not None else ()
    if held and (hold is None or hold.numel() != len(held)):
        raise SymbolicError(f"crane '{crane.name}': the carriages hold {len(held)} axes "
                            f"({', '.join(a.role for a in held)}), got "
                            f"{0 if hold is None else hold.numel()} hold positions")
    for k, a in enumerate(held):
        tau[a.index] = tau[a.index] + a.hold_force(q[a.index], v[a.index], hold[k], xp)

    columns = [ca.SX.zeros(6, 1) for _ in range(model.njoints - 1)]
    for b, body in enumerate(crane.drag_bodies):
        wb = w[:, b] if w.size2() > 1 else w
        wind3 = ca.vertcat(wb[0], wb[1], 0)
        k = body.joint - 1
        point = ca.SX(ca.DM(np.asarray(body.point, dtype=float)))
        vel = kin.velocity[k]
        rel = kin.world[k].rotation.T @ wind3 - (vel[:3] + ca.cross(vel[3:], point))
        f_local = laws.drag_force(float(body.cda), rel, rho, xp)
        columns[k] = columns[k] + ca.vertcat(f_local, ca.cross(point, f_local))
    fext = ca.horzcat(*columns)
    return aba_sx(model, q, v, ca.vertcat(*tau), fext, kinematics=kin)


def casadi_crane_dynamics(crane: Crane, rho: float = AIR_DENSITY,
                          coulomb_velocity: float = COULOMB_VELOCITY,
                          wind_per_body: bool = False,
                          carriages: Carriages | None = None) -> ca.Function:
    """CasADi Function ``crane_dynamics(x[nq+nv], u[nu], w[2]) -> xdot[nq+nv]``.

    ``xdot = [v; vdot]`` with ``x = [q; v]``: the symbolic equal of
    ``CraneDynamics(crane, rho, coulomb_velocity).rhs(t, x, u, w)`` for a horizontal wind ``w``
    [m/s] (see :func:`crane_acceleration_sx` for the terms). With ``wind_per_body=True`` the wind
    input is ``w[2, n_bodies]``, column ``b`` at ``crane.drag_bodies[b]`` (e.g. a height profile
    evaluated by the caller), matching ``rhs(t, x, u, w.T)``. With ``carriages`` that brake or
    drive axes (:attr:`Carriages.held <crane_pin.dynamics.carriages.Carriages.held>`) the input
    ``u`` is ``[u; x_h]``, the positions ``x_h`` [m] they hold appended
    (:meth:`Carriages.hold_positions <crane_pin.dynamics.carriages.Carriages.hold_positions>`):
    the hold is set at a run's start, so one library serves every start; the equal of
    ``CraneDynamics(crane, rho, coulomb_velocity, carriages)``.

    Raises
    ------
    crane_pin.exceptions.SymbolicError
        If the crane's model has a joint type the twin does not support, or ``nq != nv``
        (``qdot = v`` would not hold, e.g. with a URDF "continuous" joint).
    """
    model = crane.model
    if model.nq != model.nv:
        raise SymbolicError(
            f"crane '{crane.name}': the twin's state x = [q; v] needs nq == nv, got nq={model.nq}, "
            f"nv={model.nv} (use revolute joints with limits instead of 'continuous' ones)")
    x = ca.SX.sym("x", model.nq + model.nv)
    nu = len(crane.actuator_v_indices)
    held = carriages.held if carriages is not None else ()
    u = ca.SX.sym("u", nu + len(held))
    w = ca.SX.sym("w", 2, len(crane.drag_bodies) if wind_per_body else 1)
    q, v = x[: model.nq], x[model.nq:]
    if held:
        vdot = crane_acceleration_sx(crane, q, v, u[:nu], w, rho, coulomb_velocity,
                                     carriages=carriages, hold=u[nu:])
    else:
        vdot = crane_acceleration_sx(crane, q, v, u, w, rho, coulomb_velocity)
    return ca.Function("crane_dynamics", [x, u, w], [ca.vertcat(v, vdot)],
                       ["x", "u", "w"], ["xdot"])
