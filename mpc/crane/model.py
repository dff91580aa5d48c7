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

  **Multi-rope blocks** (``crane.closures``): the block hangs from parallel or inclined ropes, it
  does not swing as a rigid body about the trolley. The equivalent pendulum comes from the
  constrained Pinocchio model itself (:func:`multirope_modes`): the small-sway frequencies ``ω_x,
  ω_y`` and the twist frequency ``ω_ψ`` with the carriages held, from the accelerations at a
  displaced, re-assembled configuration. Then ``l_eq = g / ω̄²`` (``ω̄²`` the mean of the two
  planes), the pendulum pivot ``hook_length − l_eq`` below the trolley centre (for parallel ropes
  the block translates on a circle of the rope drop, so this is exact), ``m_eq`` the block plus
  half the ropes (rods hinged at the sheaves), and a **twist** state ``ψ`` (block yaw)::

      ψ̈ = −ω_ψ² sin ψ + M_z / I_ψ,   M_z = (R_z(ψ) e × F_b)_z,
      F_b = ½ ρ (C_D A)_b |r| r,   r = w − ṗ − ψ̇ e_z × R_z(ψ) e

  with ``e`` the horizontal offset of the block's wind-pressure centre from its centre of mass
  (the URDF drag point), so eccentric wind twists the block and the air damps the twist. Ropes
  of drop ``h`` hung at a radius ``r`` lift the turned block by ``r² (1 − cos ψ) / h``: the
  restoring moment goes as ``sin ψ`` (the plant's twist in a steady wind follows ``tan ψ ∝ |w|²``
  to 0.3 % up to 0.5 rad). The twist inertia ``I_ψ = K_ψ / ω_ψ²`` is not the block's own
  ``I_z``: the ropes swing with a turning block (``I_z`` plus ``m_rope r² / 3`` per rope, 1.3 %
  on the 2-rope block, 2.7 % on the 4-rope), so ``ω_ψ`` with ``I_z`` would put the twist that
  much off the plant's. ``K_ψ`` is the plant's static twist stiffness: the wind's moment per
  unit pressure over the twist it makes in the drag equilibrium below.

  The drag of a multi-rope block is not lumped by its moments about that pivot: the block and
  the ropes do not turn about it (the block translates on the rope drop, a rope's drag point
  moves half as far as the block, two ropes in one plane let the block roll as well), so a
  moment-equivalent area at ``l_eq`` misplaces the equilibrium (in 12 m/s by 3 mm of the 2-rope
  block's 0.66 m along its rope plane and 30 mm of 0.68 m across it, by 12 mm of the 4-rope's
  0.67 m; docs/physics.md §5). The plant's own drag equilibrium sets it
  instead (:func:`multirope_compliance`): the hook's offset ``C_i`` (and the block's twist) per
  unit drag pressure of a small uniform wind along ``i = x, y``, solved on the constrained
  Pinocchio model with the carriages held. The pendulum point gets the drag area
  ``A_i = C_i m_eq g / l_eq`` in plane ``i`` (its equilibrium offset
  ``l_eq sin θ_i ≈ C_i ½ ρ |w| w_i`` is the plant's; ``A_z`` their mean, the point's vertical
  speed being second order in the sway), and the carriages get the rest of the hung bodies' drag
  directly, ``(Σ_b (C_D A)_b − A_i) ½ ρ |w − v_c| (w − v_c)_i``, so that holding the hook against
  the wind takes the plant's drive force. The drag gain is per plane,
  ``k_i = ½ ρ A_i l_eq / (m_eq g · hook_length)``: the model's own equilibrium seen from the
  suspension point, which the MPC's sway reference ``θ_qs`` must match (a ``θ_qs`` off the
  model's equilibrium pulls the hook off its target in steady wind; the rigid-pendulum gain
  :func:`~crane_pin.simulation.metrics.drag_equilibrium_gain` of the whole block about the
  trolley is up to 4 % above it).

  What this assumes: the block's sway planes are x and y, and one ``l_eq`` serves both. The
  plant's whole 2×2 compliance is solved (:class:`MultiRopeCompliance`) and checked; the model
  is built anyway (it holds the plant's equilibrium along x and y), but with a
  :class:`ReducedModelWarning` and a caveat on its parameters (``caveats``) when the wind also
  pushes the hook across it (``|C_yx|, |C_xy|`` above :data:`MAX_CROSS_COMPLIANCE` of the
  smaller ``C_ii``: two ropes in the diagonal plane, 2.0 %, 13 mm across the wind of 0.67 m
  along it in 12 m/s), when a carriage drag area comes out negative (ropes inclined in one
  plane only: the 2-rope block spread 6 m at the trolley, 2 m at the block has ``C_x, C_y =
  0.0054, 0.0079`` m/(N/m²), and the common ``l_eq`` gives ``A_y`` above the hung bodies' whole
  drag, the y carriage −11.6 m²), or when the equilibrium leaves the loops open by more than
  :data:`MAX_COMPLIANCE_GAP`. Not caught, being second order at :data:`COMPLIANCE_WIND`: cross
  motion that grows with the twist (an inclined 4-rope block with an eccentric pressure centre,
  1e-6 of the offset at 1 m/s, 3-5 % at 12 m/s).

Both models take **scaled inputs** ``u_s = u / u_scale`` (``u_scale = crane.force_limits``, so the
box is ``|u_s| <= 1``) and the horizontal wind ``w`` [m/s] as the stage parameter. Each gives the
hook position and the sway angles ``(atan2(Δx, −Δz), atan2(Δy, −Δz))`` (the simulator's
definition) as CasADi Functions of ``x``, and maps the plant state ``(q, v)`` to its own ``x``.
"""

from __future__ import annotations

import math
import warnings
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from crane_pin import laws
from crane_pin.dynamics.constrained import ConstrainedCraneDynamics, assemble
from crane_pin.dynamics.drag import AIR_DENSITY
from crane_pin.exceptions import AnalysisError, ControllerError
from crane_pin.model.crane import Crane, point_velocity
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
    drag_gain : float or numpy.ndarray
        ``k`` of ``tan θ_qs = k |w_rel| w_rel`` [s²/m²] (the crane's drag equilibrium); per plane
        ``(k_x, k_y)`` for a multi-rope block, whose equilibrium differs between the planes.
    twist_v : int or None
        Index in ``x`` of the block's twist rate (multi-rope reduced model), else ``None``.
    caveats : tuple of str
        What the model is known to leave out of the plant's response
        (:class:`PendulumParameters`); empty when nothing is.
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
    drag_gain: float | np.ndarray
    twist_v: int | None = None
    caveats: tuple[str, ...] = ()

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
    """Sway angles ``(atan2(dx, −dz), atan2(dy, −dz))`` of the hook-minus-suspension vector
    (:func:`crane_pin.laws.sway_angles`)."""
    return laws.sway_angles(d)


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


#: Coulomb smoothing velocity ``v_s`` [m/s] of the MPC's and the estimator's predictions: wider
#: than the plant's (:data:`crane_pin.laws.COULOMB_VELOCITY`), so that RK4 on coarse shooting
#: intervals stays stable (the slope ``c / v_s`` at rest is 5× smaller).
PREDICTION_COULOMB_VELOCITY = 0.05


def crane_axis_q(crane: Crane) -> list[int]:
    """Configuration indices of the actuated axes, in actuator order."""
    return [crane.q_index(crane.roles.joints[r]) for r in crane.actuators]


def twin_model(crane: Crane, rho: float = AIR_DENSITY,
               coulomb_velocity: float = laws.COULOMB_VELOCITY) -> PredictionModel:
    """The full twin ``xdot = f([q; v], u, w)`` of :func:`casadi_crane_dynamics`, scaled inputs.

    ``coulomb_velocity`` [m/s] smooths the Coulomb friction of the prediction (the plant keeps its
    own); a larger value than the plant's keeps RK4 on coarse shooting intervals stable.
    """
    if crane.closures:
        raise ControllerError(f"twin model: crane '{crane.name}' hangs its block from "
                              f"{len(crane.closures)} ropes (loop closures), which the tree twin "
                              "does not hold; use the pendulum model (rope-count aware)")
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
class MultiRopeModes:
    """Small-oscillation frequencies of a multi-rope block with the carriages held.

    Attributes
    ----------
    sway : numpy.ndarray
        ``(ω_x, ω_y)`` [rad/s] of the block translating along x and y.
    twist : float
        ``ω_ψ`` [rad/s] of the block turning about the vertical.
    """

    sway: np.ndarray
    twist: float


_MODES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _block_joints(crane: Crane) -> dict[str, int]:
    """The floating block's joints between trolley and hook by kind: ``PX``, ``PY``, ``RZ``."""
    model, found, j = crane.model, {}, crane.hook_joint
    while j > 0:
        kind = model.joints[j].shortname().removeprefix("JointModel")
        if j not in crane.roles.joints.values():
            found.setdefault(kind, j)
        j = model.parents[j]
    missing = [k for k in ("PX", "PY", "RZ") if k not in found]
    if missing:
        raise ControllerError(f"{crane.label}: the multi-rope block has no {missing} "
                              "joint between trolley and hook")
    return found


def multirope_modes(crane: Crane) -> MultiRopeModes:
    """Sway and twist frequencies of a multi-rope block from its constrained Pinocchio model.

    The carriages are held (their masses ×10⁹ in a copy of the model); each mode's joint (block
    x, y, yaw) is displaced by ±δ, the loops re-closed (:func:`assemble`) and ``ω² = −Δq̈ / 2δ``
    read from the constraint dynamics at rest. Cached per crane.
    """
    if crane in _MODES:
        return _MODES[crane]
    if not crane.closures:
        raise ControllerError(f"{crane.label} has no loop closures (one rope)")
    model = pin.Model(crane.model)
    for role in ("gantry", "trolley"):
        j = crane.roles.joints[role]
        body = model.inertias[j]
        model.inertias[j] = pin.Inertia(body.mass * 1e9, body.lever, body.inertia * 1e9)
    held = Crane(crane.name, crane.source, crane.urdf, model, crane.visual_model,
                 crane.collision_model, crane.roles, crane.drag_bodies, crane.hook_point,
                 crane.q0, crane.closures, crane.suspension_anchor)
    dyn = ConstrainedCraneDynamics(held)
    joints = _block_joints(crane)
    zero_v, zero_u = np.zeros(crane.nv), np.zeros(len(crane.actuators))
    omega2 = {}
    for kind in ("PX", "PY", "RZ"):
        j = joints[kind]
        name = crane.model.names[j]
        delta = 1e-3 if kind == "RZ" else 1e-3 * crane.rope_length(crane.q0)
        acc = []
        for sign in (1.0, -1.0):
            q = crane.q0.copy()
            q[crane.q_index(j)] += sign * delta
            # a 1e-10 m gap moves the Baumgarte term by 1e-8 m/s², far below ω² δ
            q = assemble(dyn, q, fixed=(name,), tol=1e-10)
            acc.append(dyn.acceleration(q, zero_v, zero_u)[crane.v_index(j)])
        omega2[kind] = -(acc[0] - acc[1]) / (2 * delta)
    if min(omega2.values()) <= 0:
        raise ControllerError(f"{crane.label}: the multi-rope block is not stable at "
                              f"rest (ω² = {omega2})")
    modes = MultiRopeModes(sway=np.sqrt([omega2["PX"], omega2["PY"]]),
                           twist=float(np.sqrt(omega2["RZ"])))
    _MODES[crane] = modes
    return modes


#: Wind speed [m/s] of the drag equilibrium :func:`multirope_compliance` solves: the hook's offset
#: is linear in the drag pressure there to ~1e-6 (the geometric terms grow with the offset
#: squared: on the shipyard blocks 1e-5 at 5 m/s, 3e-3 at 20 m/s, which the reduced pendulum's
#: own geometry reproduces), and its 5 mm on those blocks are far above the solver's accuracy
#: (accelerations to 1e-10, positions to ~1e-10 m).
COMPLIANCE_WIND = 1.0

#: Smallest twist [rad] of the block in the drag equilibrium at :data:`COMPLIANCE_WIND` that sets
#: the twist stiffness (:class:`MultiRopeCompliance`), 10³ times the solver's accuracy. Below it
#: the wind hardly twists the block (its pressure centre on its centre of mass) and the twist
#: inertia is the block's own.
MIN_COMPLIANCE_TWIST = 1e-6

#: Largest cross compliance ``|C_yx|, |C_xy|`` the reduced model takes without a caveat, as a
#: fraction of the smaller ``C_xx, C_yy``: its sway planes are x and y, so a hook the wind also
#: pushes across it sits that fraction of its offset off the plant's (1 %: 7 mm of a 0.67 m
#: offset in 12 m/s; the shipyard blocks' is below 1e-5).
MAX_CROSS_COMPLIANCE = 0.01

#: Largest loop-closure gap [m] of the plant's drag equilibria at :data:`COMPLIANCE_WIND` the
#: reduced model takes its drag areas from without a caveat: 10× the accuracy the loops are
#: assembled to (:func:`~crane_pin.dynamics.constrained.assemble`); a larger gap means the
#: constrained model did not hold the rope loops there.
MAX_COMPLIANCE_GAP = 1e-9


class ReducedModelWarning(UserWarning):
    """The reduced model of a multi-rope block leaves out part of the plant's static response
    (:class:`PendulumParameters`'s ``caveats``)."""


@dataclass(frozen=True)
class MultiRopeCompliance:
    """Static response of a multi-rope block to a steady uniform wind, per unit drag pressure.

    Attributes
    ----------
    hook : numpy.ndarray
        ``(C_x, C_y)`` [m per N/m²]: the hook's offset along a wind along x, along y (the
        diagonal of ``matrix``).
    twist : numpy.ndarray
        ``(T_x, T_y)`` [rad per N/m²]: the block's yaw in those winds.
    matrix : numpy.ndarray
        ``C[j, i]`` (2, 2) [m per N/m²]: the hook's offset along ``j`` in a wind along ``i``; the
        off-diagonal terms are the hook's motion across the wind, which the reduced model (sway
        planes x and y) leaves out.
    gap : float
        Largest loop-closure gap [m] of the two equilibria.
    pressure : float
        The drag law's force per unit area [N/m²] at :data:`COMPLIANCE_WIND`, which the
        compliances are per.
    """

    hook: np.ndarray
    twist: np.ndarray
    matrix: np.ndarray
    gap: float
    pressure: float


_COMPLIANCE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def multirope_compliance(crane: Crane) -> MultiRopeCompliance:
    """Hook offset and block twist per unit drag pressure of a multi-rope block in steady wind.

    The plant's static drag equilibrium (:func:`crane_pin.analysis.equilibrium.equilibrium`, the
    constrained Pinocchio model with the carriages held at ``crane.q0`` by their drives) in a
    wind of :data:`COMPLIANCE_WIND` along x, then along y: the hook's offset along the wind and
    the block's yaw (:meth:`~crane_pin.model.Crane.hook_twist`) over the drag law's force per
    unit area at that speed (:func:`crane_pin.laws.drag_force`, the ``½ ρ |w| w`` of every drag
    body), and the hook's offset across the wind and the loops' closure gap in those equilibria
    (which :class:`PendulumParameters` checks). Cached per crane.

    Raises
    ------
    ControllerError
        If the crane has no loop closures, or an equilibrium fails (its reason quoted).
    """
    if crane in _COMPLIANCE:
        return _COMPLIANCE[crane]
    if not crane.closures:
        raise ControllerError(f"{crane.label} has no loop closures (one rope)")
    # imported here: the analysis package imports python-control, which `import mpc` leaves out
    # (tests/test_import_direction.py)
    from crane_pin.analysis.equilibrium import equilibrium

    rho = AIR_DENSITY  # the response over the pressure does not depend on it
    dyn = ConstrainedCraneDynamics(crane, rho)
    rest = crane.hook_position(crane.q0)
    pressure = float(laws.drag_force(1.0, np.array([COMPLIANCE_WIND]), rho, laws.NUMPY)[0])
    matrix, twist, gap = np.empty((2, 2)), np.empty(2), 0.0
    for i in range(2):
        wind = np.zeros(2)
        wind[i] = COMPLIANCE_WIND
        try:
            q = equilibrium(crane, wind, dynamics=dyn).q
        except AnalysisError as exc:
            raise ControllerError(
                f"building the reduced model of {crane.label}: the static equilibrium at "
                f"{COMPLIANCE_WIND:g} m/s along {'xy'[i]} failed: {exc}") from exc
        matrix[:, i] = (crane.hook_position(q)[:2] - rest[:2]) / pressure
        twist[i] = (crane.hook_twist(q) - crane.hook_twist(crane.q0)) / pressure
        gap = max(gap, float(np.max(dyn.constraint_gaps(q))))
    out = MultiRopeCompliance(hook=np.diag(matrix).copy(), twist=twist, matrix=matrix, gap=gap,
                              pressure=pressure)
    _COMPLIANCE[crane] = out
    return out


def _twist_inertia(crane: Crane, compliance: MultiRopeCompliance, pressure_centre: np.ndarray,
                   cda_block: float, omega: float, i_z: float) -> float:
    """Twist inertia ``I_ψ = K_ψ / ω_ψ²`` [kg·m²] of the reduced model from the plant's static
    twist stiffness ``K_ψ`` (module docstring): the wind's moment ``(e × F_b)_z`` per unit
    pressure over the twist it makes, least squares over the two winds; ``i_z`` (the block's
    own inertia) if the wind hardly twists the block."""
    ex, ey = pressure_centre
    tx, ty = compliance.twist
    if max(abs(tx), abs(ty)) * compliance.pressure < MIN_COMPLIANCE_TWIST:
        return i_z
    stiffness = cda_block * (ex * ty - ey * tx) / (tx * tx + ty * ty)
    if stiffness <= 0:
        links = [b.name for b in crane.drag_bodies if b.joint == crane.hook_joint]
        raise ControllerError(f"{crane.label}: the block twists against the wind's moment "
                              f"(twist per pressure {compliance.twist.tolist()} rad/(N/m²), "
                              f"pressure centre {pressure_centre.tolist()} m of drag link(s) "
                              f"{links})")
    return stiffness / omega ** 2


def _multirope_caveats(crane: Crane, compliance: MultiRopeCompliance, cda_carriage: np.ndarray,
                       stiffness: float) -> tuple[str, ...]:
    """What the multi-rope reduced model leaves out of the plant's static response (see
    :class:`PendulumParameters`), each also warned (:class:`ReducedModelWarning`).

    ``stiffness = m_eq g / l_eq`` [N/m] is the pendulum point's restoring force per unit offset.
    """
    found = []
    cross = compliance.matrix[[1, 0], [0, 1]]  # (C_yx, C_xy): across a wind along x, along y
    ratio = float(np.max(np.abs(cross))) / float(np.min(np.abs(compliance.hook)))
    if ratio > MAX_CROSS_COMPLIANCE:
        found.append(
            f"the plant's hook moves across the wind by {ratio:.1%} of its offset along it "
            f"(C_yx, C_xy = {cross[0]:.3g}, {cross[1]:.3g} m/(N/m²) beside C_xx, C_yy = "
            f"{compliance.hook[0]:.3g}, {compliance.hook[1]:.3g}): the reduced model's sway "
            f"planes are x and y, expect hook errors of O({ratio:.1%} x the wind offset)")
    negative = [f"{'xy'[k]} {a:.3g} m²" for k, a in enumerate(cda_carriage) if a < 0]
    if negative:
        found.append(
            f"negative carriage drag area ({', '.join(negative)}): one l_eq for both planes puts "
            "the pendulum point's drag area C_i m_eq g / l_eq above the hung bodies' whole drag "
            "in that plane, so the predicted drive force grows as the carriage runs with the "
            f"wind (sway planes x and y, C_x, C_y = {compliance.hook[0]:.3g}, "
            f"{compliance.hook[1]:.3g} m/(N/m²), m_eq g / l_eq = {stiffness:.4g} N/m)")
    if compliance.gap > MAX_COMPLIANCE_GAP:
        found.append(
            f"the plant's equilibrium at {COMPLIANCE_WIND:g} m/s leaves the rope loops "
            f"{compliance.gap:.2g} m open (> {MAX_COMPLIANCE_GAP:g} m): the drag areas and "
            "twist inertia come from a configuration the ropes do not hold")
    for text in found:
        warnings.warn(f"reduced model of {crane.label}: {text}", ReducedModelWarning,
                      stacklevel=4)
    return tuple(found)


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
    cda_eq : [m²] equivalent drag area at ``l_eq``; a multi-rope block's per axis ``(A_x, A_y,
        A_z)`` (3,), from its drag equilibrium (module docstring)
    damping, coulomb : (2,) axis viscous [N·s/m] and Coulomb [N] friction
    pivot_damping : [N·m·s/rad] per sway angle
    pivot_drop : [m] depth of the pendulum pivot below the suspension point (0 for one rope)
    drag_gain : [s²/m²] ``k`` of the drag equilibrium ``tan θ_qs = k |w_rel| w_rel`` of the
        hook seen from the suspension point; per plane ``(k_x, k_y)`` for a multi-rope block
    twist : [rad/s] twist frequency ``ω_ψ`` of a multi-rope block (``None``: no twist state)
    twist_inertia : [kg·m²] ``I_ψ = K_ψ / ω_ψ²`` of the block's twist (module docstring): the
        block's inertia about the vertical plus the ropes' turning with it
    eccentricity : (2,) [m] horizontal offset of the block's wind-pressure centre, block frame
    cda_block : [m²] the block's own drag area (the one that twists it)
    cda_carriage : (2,) [m²] drag area whose force acts on the gantry (x) and the trolley (y)
        directly: the hung bodies' drag the pendulum point does not carry (multi-rope block)
    caveats : tuple of str, what a multi-rope block's reduced model leaves out of the plant's
        static response (its sway planes are x and y, one ``l_eq`` for both): a hook the wind
        also pushes across it (cross compliance above :data:`MAX_CROSS_COMPLIANCE`), a negative
        ``cda_carriage`` (the carriage's own drag then grows as it runs with the wind), loops the
        equilibrium did not close (gap above :data:`MAX_COMPLIANCE_GAP`); each also issued as a
        :class:`ReducedModelWarning`
    """

    carriage_mass: np.ndarray
    m_eq: float
    l_eq: float
    hook_length: float
    height: float
    gravity: float
    cda_eq: float | np.ndarray
    damping: np.ndarray
    coulomb: np.ndarray
    pivot_damping: float
    pivot_drop: float = 0.0
    drag_gain: float | np.ndarray | None = None
    twist: float | None = None
    twist_inertia: float = 0.0
    eccentricity: np.ndarray | None = None
    cda_block: float = 0.0
    cda_carriage: np.ndarray | None = None
    caveats: tuple[str, ...] = ()

    @classmethod
    def from_crane(cls, crane: Crane, rho: float = AIR_DENSITY) -> PendulumParameters:
        if tuple(crane.actuators) != ("gantry", "trolley"):
            raise ControllerError(f"pendulum model: crane '{crane.name}' has actuators "
                                  f"{crane.actuators}; the reduced model has gantry and trolley "
                                  "only (use the twin model for a hoist)")
        if crane.closures:
            return cls._multirope(crane, rho)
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
                   pivot_damping=float(model.damping[crane.v_index(s_joint)]),
                   drag_gain=drag_equilibrium_gain(crane, rho))

    @classmethod
    def _multirope(cls, crane: Crane, rho: float) -> PendulumParameters:
        """The rope-count-aware equivalent pendulum plus twist (see the module docstring)."""
        model, data = crane.model, crane.model.createData()
        modes = multirope_modes(crane)
        g = crane.gravity
        l_eq = g / float(np.mean(modes.sway ** 2))
        t_id = crane.roles.joints["trolley"]
        hook_j = crane.hook_joint
        m_hook = float(model.inertias[hook_j].mass)
        m_sus = crane.mass_below(t_id) - float(model.inertias[t_id].mass)
        m_eq = m_hook + 0.5 * (m_sus - m_hook)
        pin.forwardKinematics(model, data, crane.q0)
        anchor = crane.suspension_point(crane.q0)
        hook = crane.hook_position(crane.q0)
        hook_length = float(np.linalg.norm(hook - anchor))
        ecc, cda_block = np.zeros(2), 0.0
        for b in crane.drag_bodies:
            if b.joint == hook_j:
                ecc = (np.asarray(b.point, float) - crane.hook_point)[:2]
                cda_block += b.cda
        # the pendulum point's drag areas give the plant's equilibrium offsets C_i ½ρ|w|w_i
        # (module docstring); the rest of the drag of the bodies each axis carries acts on it
        compliance = multirope_compliance(crane)
        cda_sway = compliance.hook * m_eq * g / l_eq
        carried = [sum(b.cda for b in crane.drag_bodies
                       if b.joint in model.subtrees[crane.roles.joints[r]])
                   for r in ("gantry", "trolley")]
        per_area = float(laws.drag_force(1.0, np.ones(1), rho, laws.NUMPY)[0])
        gain = per_area * cda_sway * l_eq / (m_eq * g * hook_length)
        rot = data.oMi[hook_j].rotation
        i_z = float((rot @ model.inertias[hook_j].inertia @ rot.T)[2, 2])
        i_twist = _twist_inertia(crane, compliance, ecc, cda_block, modes.twist, i_z)
        iv = crane.actuator_v_indices
        rope_damping = sum(float(model.damping[crane.v_index(c.parent_joint)])
                           for c in crane.closures)
        cda_carriage = np.asarray(carried) - cda_sway
        caveats = _multirope_caveats(crane, compliance, cda_carriage, m_eq * g / l_eq)
        return cls(carriage_mass=np.array([crane.mass_below(crane.roles.joints[r]) - m_eq
                                           for r in ("gantry", "trolley")]),
                   m_eq=m_eq, l_eq=l_eq, hook_length=hook_length, height=float(anchor[2]),
                   gravity=g, cda_eq=np.append(cda_sway, cda_sway.mean()),
                   damping=model.damping[iv].copy(), coulomb=model.friction[iv].copy(),
                   pivot_damping=rope_damping, pivot_drop=hook_length - l_eq,
                   drag_gain=gain, twist=modes.twist, twist_inertia=i_twist, eccentricity=ecc,
                   cda_block=cda_block, cda_carriage=cda_carriage, caveats=caveats)


def pendulum_period(crane: Crane) -> float:
    """Small-sway period [s] with the carriages held: ``2π √(I / (g S))`` of the suspended bodies
    as one rigid pendulum (:meth:`crane_pin.model.Crane.pendulum_moments`, ``g`` of the model);
    for a multi-rope block ``2π / ω̄`` of its sway modes (:func:`multirope_modes`, the slower
    plane)."""
    if crane.closures:
        return 2 * np.pi / float(multirope_modes(crane).sway.min())
    mom = crane.pendulum_moments()
    if mom.first <= 0:
        raise ControllerError(f"crane '{crane.name}': no mass hangs below the suspension "
                              "point, so it has no pendulum period")
    return 2 * np.pi * float(np.sqrt(mom.inertia / (crane.gravity * mom.first)))


def _direction(a: ca.SX, c: ca.SX) -> ca.SX:
    return ca.vertcat(ca.sin(a) * ca.cos(c), ca.sin(c), -ca.cos(a) * ca.cos(c))


def _multirope_state(crane: Crane, par: PendulumParameters, axes: list[int]):
    """Plant ``(q, v)`` → ``[x_g, y_t, a, c, ψ; rates]`` of the multi-rope reduced model: the
    pendulum angles of the hook about the pivot ``pivot_drop`` below the trolley centre, and
    the block yaw."""
    model, data = crane.model, crane.model.createData()
    joint, point = crane.suspension_anchor or (crane.suspension_joint, np.zeros(3))
    point = np.asarray(point, dtype=float)
    hook_j, hook_p = crane.hook_joint, np.asarray(crane.hook_point, dtype=float)
    ns = len(axes) + 3  # [axes, a, c, ψ] and their rates
    ia = np.asarray(axes)

    def state(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(model, data, q, v)
        rot = data.oMi[hook_j].rotation
        d = data.oMi[hook_j].act(hook_p) - data.oMi[joint].act(point)
        hd = point_velocity(data, hook_j, hook_p)
        sd = point_velocity(data, joint, point)
        d[2] += par.pivot_drop
        ang, rate = laws.chord_angles(d, hd - sd)
        x = np.empty(2 * ns)
        x[:len(axes)], x[len(axes):ns - 1] = q[ia], ang
        x[ns - 1] = math.atan2(rot[1, 0], rot[0, 0])
        x[ns:ns + len(axes)], x[ns + len(axes):2 * ns - 1] = v[ia], rate
        x[2 * ns - 1] = rot[2] @ data.v[hook_j].angular
        return x

    return state


def pendulum_model(crane: Crane, rho: float = AIR_DENSITY,
                   coulomb_velocity: float = laws.COULOMB_VELOCITY) -> PredictionModel:
    """Reduced model: one rigid pendulum on the gantry/trolley, plus the twist state of a
    multi-rope block (see the module docstring)."""
    par = PendulumParameters.from_crane(crane, rho)
    ns = 4 if par.twist is None else 5
    x = ca.SX.sym("x", 2 * ns)
    us = ca.SX.sym("u", 2)
    w = ca.SX.sym("w", 2)
    s, sd = x[:4], x[ns:ns + 4]
    scale = crane.force_limits.astype(float)
    u = us * ca.DM(scale)
    susp = ca.vertcat(s[0], s[1], par.height)
    pivot = susp - ca.vertcat(0, 0, par.pivot_drop)
    p = pivot + par.l_eq * _direction(s[2], s[3])
    J = ca.jacobian(p, s)
    Jd_sd = ca.jtimes(J @ sd, s, sd)
    vel = J @ sd
    w3 = ca.vertcat(w[0], w[1], 0)
    rel = w3 - vel
    # a multi-rope block's drag areas per axis (module docstring)
    cda = par.cda_eq if par.cda_carriage is None else ca.DM(par.cda_eq)
    drag = laws.drag_force(cda, rel, rho)
    M = ca.diag(ca.vertcat(par.carriage_mass[0], par.carriage_mass[1], 0, 0)) + par.m_eq * J.T @ J
    # axes: drive, viscous and Coulomb friction; sway angles: the pivot damping alone
    drive = [u[0], u[1], 0, 0]
    viscous = [par.damping[0], par.damping[1], par.pivot_damping, par.pivot_damping]
    coulomb = [par.coulomb[0], par.coulomb[1], 0.0, 0.0]
    tau = ca.vertcat(*[drive[k] + laws.friction_torque(sd[k], viscous[k], coulomb[k],
                                                        coulomb_velocity) for k in range(4)])
    if par.cda_carriage is not None:  # the hung drag the pendulum point does not carry
        tau += ca.vertcat(laws.drag_force(ca.DM(par.cda_carriage), w - sd[:2], rho), 0, 0)
    rhs = tau + J.T @ (drag - ca.vertcat(0, 0, par.m_eq * par.gravity)) - par.m_eq * J.T @ Jd_sd
    acc = [ca.solve(M, rhs)]
    if par.twist is not None:
        psi, psi_dot = x[4], x[2 * ns - 1]
        ex, ey = float(par.eccentricity[0]), float(par.eccentricity[1])
        e_w = ca.vertcat(ca.cos(psi) * ex - ca.sin(psi) * ey, ca.sin(psi) * ex + ca.cos(psi) * ey)
        # the pressure centre moves with the block and turns with its yaw: the air damps twist
        r_b = w3 - vel - ca.vertcat(-psi_dot * e_w[1], psi_dot * e_w[0], 0)
        f_b = laws.drag_force(par.cda_block, r_b, rho)
        moment = e_w[0] * f_b[1] - e_w[1] * f_b[0]
        acc.append(-par.twist ** 2 * ca.sin(psi) + moment / par.twist_inertia)
    f = ca.Function("crane_pendulum", [x, us, w], [ca.vertcat(sd, x[2 * ns - 1] if ns == 5
                                                             else ca.SX(0, 1), *acc)],
                    ["x", "u", "p"], ["xdot"])
    hook_pos = pivot + (par.hook_length - par.pivot_drop) * _direction(s[2], s[3])
    hook = ca.Function("hook", [x], [hook_pos])
    nx = 2 * ns
    lb, ub = np.full(nx, -np.inf), np.full(nx, np.inf)
    model = crane.model
    for k, role in enumerate(("gantry", "trolley")):
        j = crane.roles.joints[role]
        iq, iv = crane.q_index(j), crane.v_index(j)
        lb[k], ub[k] = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        lb[ns + k], ub[ns + k] = -model.velocityLimit[iv], model.velocityLimit[iv]
    axes = [crane.q_index(crane.roles.joints[r]) for r in ("gantry", "trolley")]

    if par.twist is None:
        def state(q: np.ndarray, v: np.ndarray) -> np.ndarray:
            a, ad = crane.chord_angles(q, v)
            return np.concatenate([q[axes], a, v[axes], ad])
    else:
        state = _multirope_state(crane, par, axes)

    return PredictionModel(
        name=f"pendulum:{crane.name}", f=f, hook=hook,
        sway=_sway_function(x, hook_pos - susp, ns), state=state, u_scale=scale,
        axis_q=np.array([0, 1]), axis_v=np.array([ns, ns + 1]), x_lb=lb, x_ub=ub,
        drag_gain=par.drag_gain, twist_v=None if par.twist is None else nx - 1,
        caveats=par.caveats)


MODELS = {"twin": twin_model, "pendulum": pendulum_model}


def make_model(name: str, crane: Crane, **kw) -> PredictionModel:
    """Prediction model by name: ``"twin"`` or ``"pendulum"``."""
    if name not in MODELS:
        raise ControllerError(f"unknown prediction model {name!r}; "
                              f"expected one of {sorted(MODELS)}")
    return MODELS[name](crane, **kw)
