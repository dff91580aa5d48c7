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
(``EA/L`` of order MN/m, physics.md §5), so a spring model adds a bounce mode near 3 Hz that
sets the step and carries no information about sway, whereas a constraint keeps the rope length
exact up to a bounded drift at no step-size cost, and it is the formulation
``pin.computeConstraintDynamicsDerivatives`` differentiates. The price is that a constraint can
push: :meth:`ConstrainedCraneDynamics.tensions` reports the signed tension so that slack (a
negative value) is visible rather than hidden; in every run of the rope study the tensions
stayed positive.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from crane_pin.dynamics.drag import AIR_DENSITY
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.dynamics.friction import COULOMB_VELOCITY
from crane_pin.model.closures import constraint_models
from crane_pin.model.crane import Crane
from crane_pin.wind.base import WindField

#: Default Baumgarte bandwidth ``ω_c`` [rad/s]: ``k_p = ω_c²``, ``k_d = 2 ω_c`` (critical).
BAUMGARTE_BANDWIDTH = 10.0
#: Default proximal damping ``μ`` (must be > 0 for redundant closures).
PROXIMAL_MU = 1e-8
#: Singular values of ``Jᵀ`` below this fraction of the largest count as redundant when the rope
#: forces are reduced to least norm (near-parallel ropes are redundant to ~1e-5).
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
    """

    def __init__(self, crane: Crane, rho: float = AIR_DENSITY,
                 coulomb_velocity: float = COULOMB_VELOCITY,
                 bandwidth: float = BAUMGARTE_BANDWIDTH, mu: float = PROXIMAL_MU,
                 accuracy: float = 1e-12, max_iter: int = 20) -> None:
        super().__init__(crane, rho, coulomb_velocity)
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


def dynamics_for(crane: Crane, **kwargs: float) -> CraneDynamics:
    """The dynamics a crane needs: :class:`ConstrainedCraneDynamics` when it has loop closures,
    :class:`CraneDynamics` otherwise (keyword arguments are passed on)."""
    if crane.closures:
        return ConstrainedCraneDynamics(crane, **kwargs)
    return CraneDynamics(crane, **kwargs)


def assemble(dynamics: ConstrainedCraneDynamics, q: np.ndarray,
             fixed: tuple[str, ...] = (), tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
    """A configuration near ``q`` that closes every loop, keeping the ``fixed`` joints' values.

    Gauss–Newton on the closure gaps, ``δq = −J⁺ φ(q)`` over the joints not fixed, so a displaced
    start (``q0={"block_x": 0.5}``) begins on the constraint manifold instead of with a gap the
    Baumgarte terms would snap shut.

    Parameters
    ----------
    dynamics : ConstrainedCraneDynamics
    q : numpy.ndarray
        Starting guess.
    fixed : tuple of str
        Joint names whose values stay as given.
    tol : float
        Largest closure gap accepted [m].
    """
    model, crane = dynamics.model, dynamics.crane
    data = model.createData()
    free = np.ones(model.nv, dtype=bool)
    for name in fixed:
        free[crane.v_index(name)] = False
    free[crane.actuator_v_indices] = False
    q = np.array(q, dtype=float)
    for _ in range(max_iter):
        pin.forwardKinematics(model, data, q)
        gaps = np.concatenate([data.oMi[c.parent_joint].act(c.parent_point)
                               - data.oMi[c.child_joint].act(c.child_point)
                               for c in crane.closures])
        if np.max(np.abs(gaps)) < tol:
            return q
        pin.computeJointJacobians(model, data, q)
        jac = np.vstack([_point_jacobian(model, data, c.parent_joint, c.parent_point)
                         - _point_jacobian(model, data, c.child_joint, c.child_point)
                         for c in crane.closures])
        step = np.zeros(model.nv)
        step[free] = -np.linalg.lstsq(jac[:, free], gaps, rcond=None)[0]
        q = pin.integrate(model, q, step)
    raise ValueError(f"cannot close the loops of {crane.name!r} near the given configuration "
                     f"(gap {np.max(np.abs(gaps)):.3g} m)")


def _point_jacobian(model: pin.Model, data: pin.Data, joint: int, point: np.ndarray) -> np.ndarray:
    """World-axes linear Jacobian ``∂p/∂q`` of a point fixed in a joint frame."""
    jac = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    lever = data.oMi[joint].rotation @ point
    return jac[:3] - np.cross(lever, jac[3:].T).T
