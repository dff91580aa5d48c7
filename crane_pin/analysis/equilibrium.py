"""Static equilibrium of a crane in a steady wind, solved on the nonlinear Pinocchio model.

At rest (``v = 0``, ``v̇ = 0``) the friction ``τ_f(0) = 0`` vanishes and the dynamics reduce to the
generalised force balance

    g(q) = S u + Σ_b J_b(q)ᵀ F_b(q, 0, w)

(gravity = motor forces + wind drag). The travel axes and the hoist keep their given positions,
so the unknowns are the rope (unactuated) joint angles and the motor forces ``u`` that hold the
axes against the drag and the hoist against the weight: ``n_rope + n_u = n_v`` unknowns for
``n_v`` equations. :func:`equilibrium` finds them with :func:`scipy.optimize.root` on
``v̇(q, 0, u, w) = 0`` (:meth:`CraneDynamics.acceleration`), from the guess of a single pendulum at
the drag angle ``tan θ = F/(m g)``. The result is what the model says, not an assumption: a
multi-link rope bends, rope drag shifts the angle, the hoist force comes out as the rope tension.

A multi-rope block (loop closures ``φ(q) = 0``, :mod:`crane_pin.dynamics.constrained`) is
solved the same way, on its constraint dynamics. Their Baumgarte terms pull a gap back only
along the range of the closure Jacobian ``J``; a gap along a direction where ``J`` is (near)
singular leaves ``v̇ = 0``, so a ``v̇ = 0`` state can have open loops. Four parallel ropes of a
square block do this: the four rope lengths fix ``R₀₁ + R₁₀ = 0`` of the block's rotation and,
with the swing, its axis, so a block swung along a diagonal cannot twist with its loops closed.
In an oblique wind that twists it the ``v̇ = 0`` state leaves them open (1.7e-10 m at 5 m/s,
1.6e-7 m at 12 m/s, 5.9e-6 m at 20 m/s, at 45°; ``J``'s smallest singular value 1e-8 to 1e-4
m/rad, all of the gap along it), and Gauss–Newton on the static equations with the closure
forces does not close them (no solution near). The plant keeps that state: the constraint
dynamics cannot pull a gap back along a near-singular direction, and a run started there stays
within 1e-11 m of it. The result is put through the simulator's start check
(:func:`~crane_pin.dynamics.constrained.assemble_state`), which takes such a start as given
(below :data:`ASSEMBLY_TOLERANCE` along the regular directions of ``J`` and
:data:`~crane_pin.dynamics.constrained.SINGULAR_GAP_TOLERANCE` along the near-singular ones), and an
equilibrium the simulator would refuse is refused here, with the gap and the singular value.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares, root

from crane_pin.dynamics.constrained import (
    ASSEMBLY_TOLERANCE,
    ConstrainedCraneDynamics,
    assemble_state,
    closure_jacobian,
    dynamics_for,
)
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.exceptions import AnalysisError, AssemblyError, DriveLimitWarning
from crane_pin.model.crane import Crane
from crane_pin.wind.base import WindField
from crane_pin.wind.constant import ConstantWind


def wind_vector(wind: ArrayLike | ConstantWind | None) -> np.ndarray:
    """Horizontal wind ``(w_x, w_y)`` [m/s] from ``None`` (still air), a pair or a ConstantWind.

    Raises
    ------
    AnalysisError
        If the value is not two finite numbers.
    """
    if wind is None:
        return np.zeros(2)
    if isinstance(wind, ConstantWind):
        return wind.velocity(0.0)
    try:
        w = np.asarray(wind, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise AnalysisError(f"wind must be (w_x, w_y) in m/s, got {wind!r}") from None
    if w.shape != (2,) or not np.all(np.isfinite(w)):
        raise AnalysisError(f"wind must be two finite numbers (w_x, w_y) in m/s, got {wind!r}")
    return w


@dataclass(frozen=True)
class OperatingPoint:
    """A state, motor force and wind a crane is linearised about.

    Attributes
    ----------
    q, v : numpy.ndarray
        Configuration and velocity (joint order of the crane's model).
    u : numpy.ndarray
        Motor forces in ``crane.actuators`` order [N].
    wind : numpy.ndarray
        Uniform horizontal wind ``(w_x, w_y)`` [m/s].
    """

    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    wind: np.ndarray

    @property
    def x(self) -> np.ndarray:
        """State ``[q; v]``."""
        return np.concatenate([self.q, self.v])


@dataclass(frozen=True)
class Equilibrium(OperatingPoint):
    """Static equilibrium in steady wind (see :func:`equilibrium`).

    Attributes
    ----------
    sway : numpy.ndarray
        Rope angles ``(sway_x, sway_y)`` from vertical of the hook seen from the suspension point
        [rad] (:meth:`Crane.sway_angles`).
    hook : numpy.ndarray
        Hook position in the world frame [m].
    residual : float
        Largest joint acceleration left at the solution [m/s² or rad/s²].
    evaluations : int
        Dynamics evaluations the solver used.
    actuators : tuple of str
        Names of the entries of ``u``.
    """

    sway: np.ndarray = field(default_factory=lambda: np.zeros(2))
    hook: np.ndarray = field(default_factory=lambda: np.zeros(3))
    residual: float = 0.0
    evaluations: int = 0
    actuators: tuple[str, ...] = ()

    def __repr__(self) -> str:
        forces = ", ".join(f"{a}={f:.6g} N" for a, f in zip(self.actuators, self.u))
        return (f"Equilibrium(wind={self.wind.tolist()} m/s, sway={self.sway.tolist()} rad, "
                f"u=[{forces}], residual={self.residual:.2e})")


def equilibrium(crane: Crane, wind: ArrayLike | ConstantWind | None = None,
                q: ArrayLike | None = None, dynamics: CraneDynamics | None = None,
                tol: float = 1e-10, max_evaluations: int = 400) -> Equilibrium:
    """Static state of ``crane`` in a steady uniform wind: the hook hangs at the drag angle.

    Parameters
    ----------
    crane : Crane
    wind : (w_x, w_y), ConstantWind or None
        Steady horizontal wind [m/s]; ``None`` is still air.
    q : array, optional
        Configuration whose actuated joints (travel axes, hoist length) are kept [m]; default
        ``crane.q0``. Its rope angles are replaced by the solution.
    dynamics : CraneDynamics, optional
        Dynamics to use (air density, ...); default ``dynamics_for(crane)`` (the constraint
        dynamics of a multi-rope block).
    tol : float
        Largest joint acceleration accepted at the solution [m/s² or rad/s²].
    max_evaluations : int
        Budget of dynamics evaluations for :func:`scipy.optimize.root`.

    Returns
    -------
    Equilibrium
        ``v = 0``; ``u`` holds the axes in place (it balances the drag on the travel axes and the
        rope tension on the hoist, negative = hauling in).

    Warns
    -----
    DriveLimitWarning
        If holding the equilibrium needs more force on an axis than its drive limit
        (:attr:`Crane.force_limits`): the state is the plant's equilibrium, which the crane's
        motors cannot hold.

    Raises
    ------
    AnalysisError
        If the solver does not reach ``tol`` within ``max_evaluations``, the solution leaves
        a joint's limits (a wind too strong for the rope's swing limit), or a multi-rope block's
        loops are open where the simulator's start check would refuse them (more than
        :data:`ASSEMBLY_TOLERANCE` along the closure Jacobian's regular directions, or
        :data:`~crane_pin.dynamics.constrained.SINGULAR_GAP_TOLERANCE` along its near-singular ones;
        the message names the crane's file, the wind, the gap and the closure Jacobian's
        smallest singular value).

    Notes
    -----
    A multi-rope block's ``q`` closes its loops to round-off where ``J`` is regular. Where it
    is near singular (the shipped 4-rope block twisted by an oblique wind or one along y:
    4.4e-9 m open at 12 m/s along y, 1.6e-7 m at 45°, 8.2e-6 m at 20 m/s and −60°), the gap lies
    along ``J``'s near-singular direction, where the plant holds it, and
    ``simulate(crane, q0=q, v0=0)`` starts from ``q`` itself and stays at rest.
    """
    dyn = dynamics or dynamics_for(crane)
    w = wind_vector(wind)
    model = crane.model
    q_ref = crane.q0.copy() if q is None else np.asarray(q, dtype=float).copy()
    if q_ref.shape != (crane.nq,) or not np.all(np.isfinite(q_ref)):
        raise AnalysisError(f"equilibrium: q must be {crane.nq} finite values, got {q!r}")
    free = np.setdiff1d(np.arange(crane.nv), crane.actuator_v_indices)
    zero_v = np.zeros(crane.nv)
    weight = crane.suspended_mass * float(np.linalg.norm(model.gravity.linear))
    force_scale = max(weight, 1.0)  # unknown forces ~ weight, so z stays O(1)

    def unpack(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qz = q_ref.copy()
        qz[free] = z[: len(free)]
        return qz, z[len(free):] * force_scale

    def residual(z: np.ndarray) -> np.ndarray:
        qz, u = unpack(z)
        return dyn.acceleration(qz, zero_v, u, w)

    if crane.closures:
        # A multi-rope block: the unknowns are the block pose and every rope angle, tied by the
        # loop closures, so the Jacobian of v̇ is singular along redundant ropes; damped
        # least squares (Levenberg–Marquardt) from the hanging rest handles that where
        # Powell's hybrid method stalls.
        z0 = np.concatenate([q_ref[free], _force_guess(crane, dyn, q_ref, w, weight)
                             / force_scale])
        sol = least_squares(residual, z0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                            max_nfev=max_evaluations)
        sol.message = str(sol.message)
    else:
        z0 = np.concatenate([_angle_guess(crane, free, dyn, q_ref, w, weight),
                             _force_guess(crane, dyn, q_ref, w, weight) / force_scale])
        sol = root(residual, z0, method="hybr", tol=1e-14, options={"maxfev": max_evaluations})
    worst = float(np.max(np.abs(residual(sol.x))))
    where = f"equilibrium of {crane.label} in wind {w.tolist()} m/s"
    if not (np.all(np.isfinite(sol.x)) and worst <= tol):
        raise AnalysisError(
            f"{where} did not converge: largest acceleration {worst:.3g} > tol {tol:g} after "
            f"{sol.nfev} evaluations (max_evaluations={max_evaluations}; "
            f"{sol.message.strip()})")
    qs, u = unpack(sol.x)
    if crane.closures:
        _check_loops(crane, dyn, qs, free, w, worst, where)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    for i in free:
        if not lo[i] <= qs[i] <= hi[i]:
            raise AnalysisError(
                f"{where} puts joint '{crane.joint_names[i]}' at {qs[i]:.4g} rad, outside its "
                f"limits [{lo[i]:.4g}, {hi[i]:.4g}]: the wind is too strong for this rope")
    limits = crane.force_limits
    for name, f, limit in zip(crane.actuators, u, limits):
        if math.isfinite(limit) and limit > 0 and abs(f) > limit:
            warnings.warn(f"{where}: holding it needs {abs(f):.4g} N on the {name} axis, beyond "
                          f"its drive limit of {limit:.4g} N (<limit effort>): the crane cannot "
                          "hold the hook there, a closed loop saturates and drifts",
                          DriveLimitWarning, stacklevel=2)
    return Equilibrium(q=qs, v=zero_v.copy(), u=u, wind=w, sway=crane.sway_angles(qs),
                       hook=crane.hook_position(qs), residual=worst, evaluations=int(sol.nfev),
                       actuators=tuple(crane.actuators))


def equilibrium_start(crane: Crane, wind: WindField | ArrayLike | None = None,
                      q: ArrayLike | None = None) -> dict[str, float]:
    """Joint values [rad, m] that start a run at rest in its drag equilibrium, ``{joint: value}``:
    the rope angles, and for a multi-rope block every joint the roles do not drive (the block's
    position and attitude and its ropes' angles).

    The wind is the field's velocity at ``t = 0`` at the hook (the wind has been blowing before
    the run starts), solved on the nonlinear model (:func:`equilibrium`, a multi-rope block's on
    the constrained model, its loops closed or open only where the plant holds them so) with the
    travel axes and the hoist where ``q`` puts them (default ``crane.q0``). This is the start of
    ``crane-pin simulate --start equilibrium`` and of the closed-loop scenarios; the carriages
    stay at rest only under the holding forces (``equilibrium(...).u``), which a closed loop's
    controller supplies.

    Raises
    ------
    AnalysisError
        From :func:`equilibrium`; or a multi-rope block with an undriven joint of more than one
        coordinate, which a ``{joint: value}`` start cannot hold.

    Parameters
    ----------
    crane : Crane
    wind : WindField, (w_x, w_y) or None
        The run's wind [m/s]; ``None`` is still air.
    q : array, optional
        Configuration whose actuated joints are kept [m]; default ``crane.q0``.
    """
    model = crane.model
    if crane.closures:
        driven = set(crane.roles.joints.values())
        joints = [j for j in range(1, model.njoints) if j not in driven]
        wide = [j for j in joints if model.joints[j].nq != 1]
        if wide:
            raise AnalysisError(f"equilibrium start of {crane.label}: joint "
                                f"'{model.names[wide[0]]}' has {model.joints[wide[0]].nq} "
                                "coordinates, a {joint: value} start holds one per joint")
    else:
        joints = list(crane.roles.rope_joints)
    q_ref = crane.q0 if q is None else np.asarray(q, dtype=float)
    if isinstance(wind, WindField):
        wind = wind.velocity(0.0, float(crane.hook_position(q_ref)[2]))
    q_eq = equilibrium(crane, wind=wind, q=q_ref).q
    return {model.names[j]: float(q_eq[crane.q_index(j)]) for j in joints}


def _check_loops(crane: Crane, dyn: CraneDynamics, q: np.ndarray, free: np.ndarray,
                 w: np.ndarray, worst: float, where: str) -> None:
    """Refuse an equilibrium whose rope loops the simulator's start would refuse.

    :func:`~crane_pin.dynamics.constrained.assemble_state` with the actuated joints held is the
    check ``simulate(crane, q0=q)`` makes; it raises if the gaps cannot be brought below
    :data:`ASSEMBLY_TOLERANCE`, unless the start's gap lies along the closure Jacobian's
    near-singular directions, below
    :data:`~crane_pin.dynamics.constrained.SINGULAR_GAP_TOLERANCE` (taken as given).

    Raises
    ------
    AnalysisError
        Naming the crane's file, the wind, the gap, the acceleration left and the closure
        Jacobian's smallest singular value.
    """
    try:
        assemble_state(crane, q, tol=ASSEMBLY_TOLERANCE)
    except AssemblyError as exc:
        gaps = (dyn if isinstance(dyn, ConstrainedCraneDynamics)
                else ConstrainedCraneDynamics(crane)).constraint_gaps(q)
        sigma = np.linalg.svd(closure_jacobian(crane, q)[:, free], compute_uv=False)[-1]
        refused = str(exc).split(": ", 1)[-1]
        raise AnalysisError(
            f"{where} ({np.hypot(*w):.4g} m/s towards "
            f"{math.degrees(math.atan2(w[1], w[0])):.4g} deg): v̇ = 0 (largest acceleration "
            f"{worst:.2g}) leaves the rope loops {np.max(gaps):.3g} m open, and the "
            f"simulator's start check refuses them ({refused}); the closure Jacobian's "
            f"smallest singular value there is {sigma:.2g} m/rad: the loops are (near) "
            "singular, and the static equations with the closure forces have no solution "
            "near. An exactly parallel reeving swung across its rope planes cannot twist "
            "with its loops closed: start a run from the hanging rest, or take a wind along a "
            "rope plane") from None


def _angle_guess(crane: Crane, free: np.ndarray, dyn: CraneDynamics, q: np.ndarray,
                 w: np.ndarray, weight: float) -> np.ndarray:
    """Top sway joints at the single-pendulum drag angle ``atan(F/W)``, the rest straight."""
    force = dyn.drag_forces(q, np.zeros(crane.nv), w).sum(axis=0)
    guess = np.zeros(len(free))
    top_x, top_y = crane.roles.rope_joints[:2]
    for joint, f in ((top_x, force[0]), (top_y, force[1])):
        k = int(np.flatnonzero(free == crane.v_index(joint))[0])
        guess[k] = math.atan2(f, weight) if weight > 0 else 0.0
    return guess


def _force_guess(crane: Crane, dyn: CraneDynamics, q: np.ndarray, w: np.ndarray,
                 weight: float) -> np.ndarray:
    """Travel axes push back the total drag; the hoist carries the weight."""
    force = dyn.drag_forces(q, np.zeros(crane.nv), w).sum(axis=0)
    along = {"gantry": -force[0], "trolley": -force[1], "hoist": -weight}
    return np.array([along.get(a, 0.0) for a in crane.actuators])
