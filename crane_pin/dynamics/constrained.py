"""Forward dynamics of a multi-rope crane: the tree plus loop-closure constraints.

A multi-rope block is a kinematic tree (the block floats on six joints below the trolley, each rope
hangs from its sheave on two sway joints) closed by one 3-D point constraint per rope,
``φ_i(q) = p_rope,i(q) − p_block,i(q) = 0``
(:mod:`crane_pin.model.closures`). Pinocchio's constraint dynamics solves

    [ M(q)  Jᵀ ] [ v̇ ]   [ τ − h(q, v)                 ]
    [ J     −μ ] [ −λ ] = [ −J̇ v − k_p φ − k_d J v        ]

with ``τ = S u + τ_f(v) + Σ_b J_bᵀ F_b`` as in :class:`~crane_pin.dynamics.forward.CraneDynamics`
and ``λ`` the closure forces. The Baumgarte terms ``k_p φ + k_d φ̇`` pull a drifting constraint
back (the error obeys ``φ̈ + k_d φ̇ + k_p φ = 0``), and the proximal iterations with ``μ > 0``
solve redundant constraints (four parallel ropes fix the block's height, roll and pitch four
times over) by the least-norm forces. Least norm is the load split of equally stiff elastic ropes
(it minimises the complementary energy ``Σ T_i² / 2k``), so symmetric ropes share equally; this
is why no rope is part of the tree: a tree joint's force would escape the minimisation.

Why constraints rather than tension-only stiff rope springs: a hoist rope is axially stiff
(``EA/L`` of order MN/m, docs/physics.md §5), so a spring model adds a bounce mode near 3 Hz that
sets the step and carries no information about sway, whereas a constraint keeps the rope length
exact up to a bounded drift at no step-size cost, and it is the formulation
``pin.computeConstraintDynamicsDerivatives`` differentiates. The price is that a constraint can
push: :meth:`ConstrainedCraneDynamics.tensions` reports the signed tension so that slack (a
negative value) is visible rather than hidden; in every run of the rope study the tensions
stayed positive.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from crane_pin.dynamics.carriages import Carriages
from crane_pin.dynamics.drag import AIR_DENSITY
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.dynamics.friction import COULOMB_VELOCITY
from crane_pin.exceptions import AssemblyError
from crane_pin.model.closures import constraint_models
from crane_pin.model.crane import Crane
from crane_pin.wind.base import WindField

log = logging.getLogger(__name__)

#: Default Baumgarte bandwidth ``ω_c`` [rad/s]: ``k_p = ω_c²``, ``k_d = 2 ω_c`` (critical).
BAUMGARTE_BANDWIDTH = 10.0
#: Default proximal damping ``μ`` (must be > 0 for redundant closures).
PROXIMAL_MU = 1e-8
#: Singular values of the closure Jacobian ``J`` below this fraction of the largest count as
#: redundant (near-parallel ropes are redundant to ~1e-5): the rope forces are reduced to least
#: norm over the others (:meth:`ConstrainedCraneDynamics.rope_forces`), and a loop gap along their
#: left singular vectors ``u`` (``uᵀJ ≈ 0``: no motion changes it to first order, and no closure
#: force along ``u`` does work) is not closed by the start check (:func:`assemble_state`). On the
#: shipped blocks the spectrum splits far from it: the regular directions lie at ≥ 0.06 of the
#: largest, the 4-rope block's one singular direction (a square block swung along a diagonal
#: cannot twist with its loops closed) at ≤ 5e-6 up to 20 m/s of oblique wind.
REDUNDANCY_CUTOFF = 1e-3


class ConstrainedCraneDynamics(CraneDynamics):
    """``ẋ = f(t, x, u)`` of a crane whose block hangs from several ropes (loop closures).

    Same interface as :class:`CraneDynamics`, plus the closure forces and rope tensions.

    Parameters
    ----------
    crane : Crane
        A crane with ``crane.closures``.
    rho : float
        Air density [kg/m³].
    coulomb_velocity : float
        Coulomb friction smoothing velocity [m/s or rad/s].
    bandwidth : float
        Baumgarte bandwidth ``ω_c`` [rad/s] (``k_p = ω_c²``, ``k_d = 2 ω_c``).
    mu : float
        Proximal damping of the constraint solve (> 0).
    accuracy : float
        Absolute accuracy of the proximal iterations.
    max_iter : int
        Iteration limit of the proximal iterations.
    carriages : str, dict or Carriages, optional
        As for :class:`CraneDynamics`.
    """

    def __init__(self, crane: Crane, rho: float = AIR_DENSITY,
                 coulomb_velocity: float = COULOMB_VELOCITY,
                 bandwidth: float = BAUMGARTE_BANDWIDTH, mu: float = PROXIMAL_MU,
                 accuracy: float = 1e-12, max_iter: int = 20,
                 carriages: str | dict[str, str] | Carriages | None = None) -> None:
        super().__init__(crane, rho, coulomb_velocity, carriages)
        if not crane.closures:
            raise ValueError(f"crane {crane.name!r} has no loop closures; use CraneDynamics")
        if not mu > 0:
            raise ValueError(f"mu must be > 0 (redundant rope constraints), got {mu!r}")
        self.bandwidth = float(bandwidth)
        self.constraints = constraint_models(crane.model, crane.closures, bandwidth ** 2,
                                             2.0 * bandwidth)
        self.constraint_data = pin.StdVec_RigidConstraintData()
        for cm in self.constraints:
            self.constraint_data.append(cm.createData())
        pin.initConstraintDynamics(self.model, self.data, self.constraints, self.constraint_data)
        self.settings = pin.ProximalSettings(accuracy, mu, max_iter)
        self._aux = crane.model.createData()

    def external_torque(self, q: np.ndarray, v: np.ndarray,
                        wind: WindField | np.ndarray | None, t: float) -> np.ndarray:
        """Generalised wind force ``Σ_b J_bᵀ F_b`` [N or N·m].

        ``rnea(q, 0, 0) − rnea(q, 0, 0, f_ext) = Σ J_bᵀ f_b`` (the gravity terms cancel).
        """
        if len(self.drag) == 0:
            return np.zeros(self.nv)
        aux = self._aux
        pin.forwardKinematics(self.model, aux, q, v)
        kin = self.drag.kinematics(aux)
        fext, _ = self.drag.external_forces(aux, self.wind_at_bodies(wind, t, kin[1]), kin)
        zero = np.zeros(self.nv)
        gravity = pin.rnea(self.model, aux, q, zero, zero).copy()
        return gravity - pin.rnea(self.model, aux, q, zero, zero, fext)

    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                     wind: WindField | np.ndarray | None = None, t: float = 0.0) -> np.ndarray:
        """Joint accelerations ``v̇`` of the closed-loop system [m/s² or rad/s²]."""
        tau = self.joint_torques(v, u) + self.external_torque(q, v, wind, t)
        self.carriages.add_torque(q, v, tau)
        return pin.constraintDynamics(self.model, self.data, q, v, tau, self.constraints,
                                      self.constraint_data, self.settings).copy()

    def rope_forces(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                    wind: WindField | np.ndarray | None = None,
                    t: float = 0.0) -> np.ndarray:
        """World-frame force of each closed rope on the block, ``(n, 3)`` [N]."""
        self.acceleration(q, v, u, wind, t)
        # Redundant ropes leave internal forces in the (near) null space of Jᵀ undetermined, and
        # the solve lets them grow as e/σ² where drift makes the Baumgarte targets inconsistent:
        # keep the least-norm forces that produce the same generalised force Jᵀλ.
        jac = pin.getConstraintsJacobian(self.model, self.data, self.constraints,
                                         self.constraint_data)
        generalised = jac.T @ np.asarray(self.data.lambda_c)
        lam = np.linalg.lstsq(jac.T, generalised, rcond=REDUNDANCY_CUTOFF)[0]
        # lambda_c is the force on the closure's first (rope) frame, in that frame's axes; the
        # block feels the opposite.
        lam = lam.reshape(-1, 3)
        return np.array([-cd.oMc1.rotation @ f for cd, f in zip(self.constraint_data, lam)])

    def rope_directions(self, q: np.ndarray) -> np.ndarray:
        """Unit vectors from each block attachment point up to its sheave, ``(n, 3)``.

        The sheave of the rope closed by closure ``i`` is the origin of the parent of the joint
        its rope link hangs from (the rope's first sway joint).
        """
        aux, crane = self._aux, self.crane
        pin.forwardKinematics(self.model, aux, q)
        tops = [aux.oMi[self.model.parents[c.parent_joint]].translation for c in crane.closures]
        ends = [aux.oMi[c.child_joint].act(c.child_point) for c in crane.closures]
        d = np.array(tops) - np.array(ends)
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def tensions(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                 wind: WindField | np.ndarray | None = None, t: float = 0.0) -> np.ndarray:
        """Signed rope tensions at the block, ``(n,)`` [N].

        The force of each rope on the block projected on the unit vector from the attachment
        point to the sheave: positive pulls, negative would push (a slack rope).
        """
        forces = self.rope_forces(q, v, u, wind, t)
        return np.einsum("ij,ij->i", forces, self.rope_directions(q))

    def constraint_gaps(self, q: np.ndarray) -> np.ndarray:
        """Distance between the two points of each closure ``|φ_i(q)|`` [m] (the drift)."""
        aux = self._aux
        pin.forwardKinematics(self.model, aux, q)
        return np.array([np.linalg.norm(aux.oMi[c.parent_joint].act(c.parent_point)
                                        - aux.oMi[c.child_joint].act(c.child_point))
                         for c in self.crane.closures])

    def __repr__(self) -> str:
        return (f"ConstrainedCraneDynamics({self.crane.name!r}, nu={self.nu}, "
                f"closures={len(self.constraints)}, bandwidth={self.bandwidth} rad/s, "
                f"mu={self.settings.mu})")


def dynamics_for(crane: Crane, **kwargs: Any) -> CraneDynamics:
    """The dynamics a crane needs: :class:`ConstrainedCraneDynamics` when it has loop closures,
    :class:`CraneDynamics` otherwise (keyword arguments are passed on)."""
    if crane.closures:
        return ConstrainedCraneDynamics(crane, **kwargs)
    return CraneDynamics(crane, **kwargs)


#: Largest closure gap [m] of an assembled configuration (along the regular directions of the
#: closure Jacobian).
ASSEMBLY_TOLERANCE = 1e-10
#: Largest closure gap [m] a start keeps, unclosed, along the near-singular directions of the
#: closure Jacobian (:data:`REDUNDANCY_CUTOFF`). The constraint dynamics hold such a gap rather
#: than close it (their Baumgarte pull ``J v̇ = −k_p φ`` has no reach along ``u`` with
#: ``uᵀJ ≈ 0``): a rest start of the shipped 4-rope block in 20 m/s of wind at 45° or −60°
#: carries up to 5.1e-5 m over its first minute and still 2.1e-5 m after 40 s; its drag
#: equilibria there are 8.2e-6 m open (2.2e-5 m at 25 m/s), all along that direction. 1e-4 m
#: covers these twice and lies an order or more below the rope stretch the rigid ropes neglect
#: (``EA/L`` of order MN/m, docs/physics.md: millimetres to centimetres under the 49 kN each
#: rope of that block carries).
SINGULAR_GAP_TOLERANCE = 1e-4
#: A given coordinate the closest closed configuration moves by less than this [m or rad] counts
#: as kept (the loop closes with it held, to round-off).
KEPT_TOLERANCE = 1e-7


@dataclass(frozen=True)
class Assembly:
    """A start put on the loop constraints (:func:`assemble_state`).

    Attributes
    ----------
    q, v : numpy.ndarray
        Assembled configuration and velocity (``φ(q) = 0``, ``J(q) v = 0`` to the tolerance;
        ``φ(q)`` up to :attr:`kept_gap` along near-singular directions).
    gap : float
        Largest closure gap ``max |φ_i(q)|`` after assembly [m].
    velocity_residual : float
        ``max |J(q) v|`` after assembly [m/s].
    initial_gap : float
        Largest closure gap of the configuration as given [m].
    moved : dict
        Joint → change [m or rad] of the coordinates the assembly set (those not given).
    iterations : int
        Gauss–Newton iterations used.
    kept_gap : float
        Largest gap component [m] left open along the closure Jacobian's near-singular
        directions of a start taken as given (``q`` is the given configuration; 0 when the
        loops were closed to the tolerance).
    """

    q: np.ndarray
    v: np.ndarray
    gap: float
    velocity_residual: float
    initial_gap: float
    moved: dict[str, float]
    iterations: int
    kept_gap: float = 0.0

    def summary(self) -> str:
        """One line for the console: gaps before and after, and what moved most."""
        if self.kept_gap > 0:
            return (f"took the start as given: its rope loops are {self.initial_gap:.3g} m open, "
                    f"{self.kept_gap:.3g} m along the closure Jacobian's near-singular "
                    f"direction(s), which the constraint dynamics hold (kept up to "
                    f"{SINGULAR_GAP_TOLERANCE:g} m); |J v| {self.velocity_residual:.2g} m/s")
        top = sorted(self.moved.items(), key=lambda kv: -abs(kv[1]))[:3]
        moved = ", ".join(f"{k} {v:+.4g}" for k, v in top if abs(v) > 0) or "nothing"
        return (f"assembled the start onto the rope loops: gap {self.initial_gap:.3g} m -> "
                f"{self.gap:.2g} m in {self.iterations} iteration(s), |J v| "
                f"{self.velocity_residual:.2g} m/s; moved {moved}")


def _gaps_and_jacobian(crane: Crane, data: pin.Data, q: np.ndarray,
                       jacobian: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    model = crane.model
    pin.forwardKinematics(model, data, q)
    gaps = np.concatenate([data.oMi[c.parent_joint].act(c.parent_point)
                           - data.oMi[c.child_joint].act(c.child_point)
                           for c in crane.closures])
    if not jacobian:
        return gaps, None
    pin.computeJointJacobians(model, data, q)
    jac = np.vstack([_point_jacobian(model, data, c.parent_joint, c.parent_point)
                     - _point_jacobian(model, data, c.child_joint, c.child_point)
                     for c in crane.closures])
    return gaps, jac


class GapSplit(NamedTuple):
    """Loop gaps split along the closure Jacobian's regular and near-singular directions
    (:func:`gap_split`).

    Attributes
    ----------
    regular, singular : float
        Largest component [m] of the part of the gaps along the directions whose singular
        value is above :data:`REDUNDANCY_CUTOFF` of the largest (those motion closes), and of
        the rest (near-singular directions, and those ``J`` has no singular value for).
    count : int
        Number of near-singular directions.
    ratio : float
        Smallest singular value over the largest (0 for fewer columns than rows).
    leak : float
        How much of the near-singular part may show along the regular directions [m]:
        ``σ_s / σ_r · |φ_s|``, the largest near-singular over the smallest regular singular
        value times the near-singular part's length. The near-singular directions are fixed
        by ``J`` only to within that angle (Wedin's sin θ theorem: a change of ``J``'s
        column weights, such as the constraint dynamics' ``M⁻¹``, turns them by up to that
        much times the weights' condition number). The shipped 4-rope block's drag equilibria,
        which the plant holds, show 30-130 times less than this along the regular directions
        (1.6e-10 m of 5e-9 m at 25 m/s 45°).
    """

    regular: float
    singular: float
    count: int
    ratio: float
    leak: float

    def held_open(self, tol: float) -> bool:
        """Whether these are the gaps of a start the constraint dynamics hold as it is
        (:func:`assemble_state`): below ``tol`` [m] (plus the :attr:`leak`) along the regular
        directions and :data:`SINGULAR_GAP_TOLERANCE` along the near-singular ones."""
        return self.regular < tol + self.leak and self.singular < SINGULAR_GAP_TOLERANCE


def gap_split(jac: np.ndarray, gaps: np.ndarray) -> GapSplit:
    """Split stacked loop gaps along the left singular vectors of the closure Jacobian.

    Parameters
    ----------
    jac : numpy.ndarray
        ``J = ∂φ/∂q``, ``(3 n_closures, n)`` [m/rad or m/m].
    gaps : numpy.ndarray
        Stacked gaps ``φ`` [m].
    """
    u, s, _ = np.linalg.svd(jac)
    sigma = np.zeros(len(gaps))
    sigma[:len(s)] = s
    largest = sigma[0] if len(sigma) else 0.0
    near = sigma <= REDUNDANCY_CUTOFF * largest
    coef = u.T @ gaps
    regular = u[:, ~near] @ coef[~near]
    singular = u[:, near] @ coef[near]
    leak = (float(np.max(sigma[near]) / np.min(sigma[~near]) * np.linalg.norm(singular))
            if near.any() and (~near).any() else 0.0)
    return GapSplit(regular=float(np.max(np.abs(regular), initial=0.0)),
                    singular=float(np.max(np.abs(singular), initial=0.0)),
                    count=int(np.count_nonzero(near)),
                    ratio=float(sigma[-1] / largest) if largest > 0 else 0.0, leak=leak)


def _close_regular(crane: Crane, data: pin.Data, q: np.ndarray, free: np.ndarray, tol: float,
                   max_iter: int) -> np.ndarray:
    """Gauss–Newton over the ``free`` coordinates on the part of the gaps along the regular
    directions of ``J`` (the pseudo-inverse truncated at :data:`REDUNDANCY_CUTOFF`), leaving the
    near-singular part, which :func:`_close` chases with ever longer steps where ``J`` is near
    singular, as it is."""
    for _ in range(max_iter):
        gaps, jac = _gaps_and_jacobian(crane, data, q)
        split = gap_split(jac, gaps)
        if split.regular < tol + split.leak:
            break
        step = np.zeros(crane.model.nv)
        step[free] = -np.linalg.lstsq(jac[:, free], gaps, rcond=REDUNDANCY_CUTOFF)[0]
        q = pin.integrate(crane.model, q, step)
    return q


def closure_jacobian(crane: Crane, q: np.ndarray) -> np.ndarray:
    """``J = ∂φ/∂q`` of the stacked closure gaps (world axes), ``(3 n_closures, nv)`` [m/rad]."""
    return _gaps_and_jacobian(crane, crane.model.createData(), np.asarray(q, dtype=float))[1]


def _close(crane: Crane, data: pin.Data, q: np.ndarray, free: np.ndarray, tol: float,
           max_iter: int) -> tuple[np.ndarray, float, int]:
    """Damped Gauss–Newton (Levenberg–Marquardt) on the closure gaps over the ``free``
    velocity coordinates: ``δq = −(JᵀJ + λI)⁻¹ Jᵀ φ``, ``λ`` raised when a step does not reduce
    ``|φ|`` and lowered when it does, so a far start converges where plain Gauss–Newton may
    overshoot the rope angles. Returns ``(q, max gap, iterations)``."""
    model = crane.model
    gaps, jac = _gaps_and_jacobian(crane, data, q)
    cost = float(gaps @ gaps)
    damping = 1e-6
    for it in range(1, max_iter + 1):
        if np.max(np.abs(gaps)) < tol:
            return q, float(np.max(np.abs(gaps))), it - 1
        jf = jac[:, free]
        grad = jf.T @ gaps
        while True:
            step = np.zeros(model.nv)
            step[free] = -np.linalg.solve(jf.T @ jf + damping * np.eye(jf.shape[1]), grad)
            trial = pin.integrate(model, q, step)
            trial_gaps, _ = _gaps_and_jacobian(crane, data, trial, jacobian=False)
            trial_cost = float(trial_gaps @ trial_gaps)
            if trial_cost < cost or damping > 1e12:
                break
            damping *= 10.0
        if trial_cost >= cost:  # no descent at any damping: a local minimum of |φ|
            break
        damping = max(damping / 10.0, 1e-12)
        q, cost = trial, trial_cost
        gaps, jac = _gaps_and_jacobian(crane, data, q)
    return q, float(np.max(np.abs(gaps))), max_iter


def assemble_state(crane: Crane, q: np.ndarray, v: np.ndarray | None = None,
                   given_q: tuple[str, ...] = (), given_v: tuple[str, ...] = (),
                   tol: float = ASSEMBLY_TOLERANCE, max_iter: int = 100) -> Assembly:
    """Put a start ``(q, v)`` of a closed-loop crane on its loop constraints.

    The coordinates in ``given_q`` (the ones the user set) and the actuated joints are held;
    the others are found by damped Gauss–Newton on the closure gaps ``φ(q)``. The velocity is
    projected onto ``J(q) v = 0`` with the ``given_v`` entries and the actuated joints held (the
    least-norm change of the others). A start whose loops do not close with the given
    coordinates held is refused, naming how far the closest closed configuration is.

    A start whose gap lies, to within ``tol`` (and the :attr:`GapSplit.leak` of the split),
    along near-singular directions of the closure Jacobian ``J`` over all coordinates
    (singular value below :data:`REDUNDANCY_CUTOFF` of the largest) and is smaller than
    :data:`SINGULAR_GAP_TOLERANCE` there is taken as given, not moved, and logged. The
    constraint dynamics hold such a gap (their Baumgarte pull ``J v̇ = −k_p φ − k_d J v``
    cannot act along a ``u`` with ``uᵀJ ≈ 0``), so closing it would move the start off the
    state the plant keeps: the shipped 4-rope block's drag equilibrium in an oblique wind, which
    no closed configuration is near (a square block swung along a diagonal cannot twist with its
    loops closed), or in a wind along y, 4.4e-9 m open at 12 m/s, which Gauss–Newton closed by
    moving the block 3.8 mm off rest. ``J`` is taken over every coordinate, the held ones too,
    since the plant moves them all: a gap only the held coordinates could close is left to
    Gauss–Newton as before.

    Parameters
    ----------
    crane : Crane
        A crane with loop closures.
    q, v : numpy.ndarray
        The start as given (``v`` default zero).
    given_q, given_v : tuple of str
        Joint names whose position / velocity the user set.
    tol : float
        Largest closure gap accepted [m].
    max_iter : int
        Gauss–Newton iteration limit.

    Raises
    ------
    AssemblyError
        The loops cannot be closed with the given coordinates held (or violate joint limits).
    """
    model = crane.model
    data = model.createData()
    who = crane.label
    q = np.array(q, dtype=float)
    v = np.zeros(model.nv) if v is None else np.array(v, dtype=float)
    held = np.zeros(model.nv, dtype=bool)
    for name in given_q:
        held[crane.v_index(name)] = True
    held[crane.actuator_v_indices] = True
    gaps0, jac0 = _gaps_and_jacobian(crane, data, q)
    initial_gap = float(np.max(np.abs(gaps0)))
    split = gap_split(jac0, gaps0) if initial_gap >= tol else None  # open: where?
    kept = split is not None and split.held_open(tol)
    if kept:
        log.info("q0: the rope loops of %s are %.3g m open, %.3g m along %d near-singular "
                 "direction(s) of the closure Jacobian (smallest singular value %.2g of the "
                 "largest, below %g), which the constraint dynamics hold (< %g m), and %.2g m "
                 "(< %g m + %.2g m the near-singular part may show there) along the regular "
                 "ones: the start is taken as given, not moved",
                 who, initial_gap, split.singular, split.count, split.ratio, REDUNDANCY_CUTOFF,
                 SINGULAR_GAP_TOLERANCE, split.regular, tol, split.leak)
        closed, gap, iterations, kept_gap = q, initial_gap, 0, split.singular
    else:
        closed, gap, iterations = _close(crane, data, q, ~held, tol, max_iter)
        kept_gap = 0.0
    if gap >= tol and not kept:
        given = ", ".join(given_q) or "none"
        hint = ""
        if given_q:  # how far the given coordinates are from any closed configuration
            free = np.ones(model.nv, dtype=bool)
            free[crane.actuator_v_indices] = False
            nearest, nearest_gap, _ = _close(crane, data, q, free, tol, max_iter)
            held_open = False
            if nearest_gap >= tol:  # a near-singular J: is it closed but where the plant holds?
                nearest = _close_regular(crane, data, nearest, free, tol, max_iter)
                near_gaps, near_jac = _gaps_and_jacobian(crane, data, nearest)
                held_open = gap_split(near_jac, near_gaps).held_open(tol)
            if nearest_gap < tol or held_open:
                diff = pin.difference(model, q, nearest)
                changes = ", ".join(f"{n} {q[crane.q_index(n)]:.4g} -> "
                                    f"{q[crane.q_index(n)] + diff[crane.v_index(n)]:.4g}"
                                    for n in given_q)
                which = ("closed configuration" if not held_open else "configuration closed "
                         "but along the closure Jacobian's near-singular directions")
                hint = f"; the nearest {which} has {changes}"
            else:  # not even freed do they close within the iterations: a singular pose
                hint = (f"; nor do they close within {tol:g} m with those freed too (smallest "
                        f"gap {nearest_gap:.3g} m): give fewer of them, e.g. not the block's "
                        "yaw together with both its horizontal offsets")
        if split is not None and split.singular >= tol:  # too much where the plant holds
            hint += (f"; of the start's own gap, {split.regular:.3g} m lies along the regular "
                     f"directions of the closure Jacobian and {split.singular:.3g} m along its "
                     f"near-singular ones (a start is kept unclosed only with less than "
                     f"{tol:g} m + {split.leak:.2g} m along the former and "
                     f"{SINGULAR_GAP_TOLERANCE:g} m along the latter)")
        raise AssemblyError(f"q0: the rope loops of {who} do not close with the given "
                            f"coordinates ({given}) held: smallest gap {gap:.3g} m (needs "
                            f"< {tol:g} m){hint}")
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    outside = np.flatnonzero((closed < lo - 1e-12) | (closed > hi + 1e-12))
    if len(outside):
        i = int(outside[0])
        raise AssemblyError(f"q0: closing the rope loops of {who} puts joint "
                            f"'{crane.joint_names[i]}' at {closed[i]:.4g}, outside its limits "
                            f"[{lo[i]:g}, {hi[i]:g}]")
    _, jac = _gaps_and_jacobian(crane, data, closed)
    vheld = np.zeros(model.nv, dtype=bool)
    for name in given_v:
        vheld[crane.v_index(name)] = True
    vheld[crane.actuator_v_indices] = True
    v = v.copy()
    residual = jac @ v
    if np.any(~vheld):
        v[~vheld] -= np.linalg.lstsq(jac[:, ~vheld], residual, rcond=None)[0]
    velocity_residual = float(np.max(np.abs(jac @ v)))
    scale = max(1.0, float(np.max(np.abs(v))))
    if velocity_residual > 1e-9 * scale:
        raise AssemblyError(f"v0: the given velocities ({', '.join(given_v) or 'none'}) open the "
                            f"rope loops of {who} at rate {velocity_residual:.3g} m/s "
                            "with the given ones held; give fewer velocities")
    diff = pin.difference(model, q, closed)
    moved = {crane.joint_names[i]: float(diff[i]) for i in np.flatnonzero(~held)}
    return Assembly(q=closed, v=v, gap=gap, velocity_residual=velocity_residual,
                    initial_gap=initial_gap, moved=moved, iterations=iterations,
                    kept_gap=kept_gap)


def assemble(dynamics: ConstrainedCraneDynamics, q: np.ndarray,
             fixed: tuple[str, ...] = (), tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
    """A configuration near ``q`` that closes every loop, keeping the ``fixed`` joints' values
    (and the actuated joints'): :func:`assemble_state` without velocities.

    Parameters
    ----------
    dynamics : ConstrainedCraneDynamics
    q : numpy.ndarray
        Starting guess.
    fixed : tuple of str
        Joint names whose values stay as given.
    tol : float
        Largest closure gap accepted [m].

    Raises
    ------
    AssemblyError
        (a ``ValueError``) when the loops do not close.
    """
    return assemble_state(dynamics.crane, q, None, given_q=tuple(fixed), tol=tol,
                          max_iter=max_iter).q


def _point_jacobian(model: pin.Model, data: pin.Data, joint: int, point: np.ndarray) -> np.ndarray:
    """World-axes linear Jacobian ``∂p/∂q`` of a point fixed in a joint frame."""
    jac = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    lever = data.oMi[joint].rotation @ point
    return jac[:3] - np.cross(lever, jac[3:].T).T
