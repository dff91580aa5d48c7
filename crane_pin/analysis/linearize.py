"""Jacobian linearisation of a crane about an operating point → python-control ``StateSpace``.

With deviations ``δx = x − x₀`` (``x = [q; v]``), ``δu``, ``δw`` from the operating point,

    δẋ = A δx + B [δu; δw],   δy = C δx

**Force input** (``inputs="force"``, the Pinocchio model as it is: motor forces ``F_<role>`` [N]):

    A = [[0, I], [∂v̇/∂q, ∂v̇/∂v]],   B = [[0, 0], [M⁻¹S, ∂v̇/∂w]]

from :func:`crane_pin.analysis.jacobians.dynamics_jacobians` (``pin.computeABADerivatives`` plus
the friction and drag chain rule). A trolley of mass ``M`` with a point hook ``m`` on a rope ``r``
then sways at the coupled cart–pendulum frequency ``√(g (M + m)/(M r))``.

**Acceleration input** (``inputs="acceleration"``, the drives impose ``a_<role>`` [m/s²], see
:mod:`crane_pin.analysis.driven`): the motor forces become whatever makes ``v̇_A = a_A``. From
the force-input rows ``δv̇ = X δz + M⁻¹_{:,A} δτ_A`` (``X`` the Jacobian w.r.t. ``z = (x, w)``):

    δτ_A = P⁻¹ (δa_A − X_A δz),  P = (M⁻¹)_AA
    δv̇_U = (X_U − (M⁻¹)_UA P⁻¹ X_A) δz + (M⁻¹)_UA P⁻¹ δa_A,    δv̇_A = δa_A

which equals the linearised ``a_U = M_UU⁻¹(τ_U − b_U − M_UA a_A)`` (a Schur-complement
identity); the pendulum then sways at ``√(g/r)`` whatever the trolley mass.

Inputs are the actuators followed by the wind components ``wind_x``, ``wind_y`` [m/s]; states are
named ``<joint>`` and ``<joint>_dot``; outputs see :mod:`crane_pin.analysis.outputs`.
"""

from __future__ import annotations

from collections.abc import Sequence

import control as ct
import numpy as np
import pinocchio as pin

from crane_pin.analysis.equilibrium import OperatingPoint, equilibrium
from crane_pin.analysis.jacobians import constrained_jacobians, dynamics_jacobians
from crane_pin.analysis.outputs import DEFAULT_OUTPUTS, output_jacobian
from crane_pin.dynamics.constrained import REDUNDANCY_CUTOFF, closure_jacobian, dynamics_for
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.exceptions import AnalysisError
from crane_pin.model.crane import Crane

INPUT_MODES = ("force", "acceleration")
WIND_INPUTS = ("wind_x", "wind_y")


def input_names(crane: Crane, inputs: str) -> list[str]:
    """Input names of a linearisation: ``F_<role>`` or ``a_<role>``, then ``wind_x, wind_y``."""
    prefix = {"force": "F_", "acceleration": "a_"}[inputs]
    return [prefix + a for a in crane.actuators] + list(WIND_INPUTS)


def state_names(crane: Crane) -> list[str]:
    """``<joint>`` for each position, then ``<joint>_dot`` for each velocity."""
    return crane.joint_names + [n + "_dot" for n in crane.joint_names]


def linearize(crane: Crane, at: OperatingPoint | None = None, inputs: str = "force",
              outputs: Sequence[str] = DEFAULT_OUTPUTS, dynamics: CraneDynamics | None = None,
              coulomb_slope: bool = False) -> ct.StateSpace:
    """Linear model of ``crane`` about ``at`` with named states, inputs and outputs.

    Parameters
    ----------
    crane : Crane
    at : OperatingPoint or Equilibrium, optional
        Point to linearise about; default the still-air equilibrium :func:`equilibrium`.
    inputs : {"force", "acceleration"}
        Motor forces [N] as inputs, or the actuated joints driven kinematically with their
        accelerations [m/s²] as inputs (module docstring). Both add ``wind_x``, ``wind_y``.
    outputs : sequence of str
        Output names (:func:`crane_pin.analysis.outputs.available_outputs`).
    dynamics : CraneDynamics, optional
        Dynamics (air density, Coulomb smoothing); default ``CraneDynamics(crane)``.
    coulomb_slope : bool
        Linearise the smoothed Coulomb friction too (its slope ``c/v_s`` at rest); default off,
        i.e. the sliding regime (see :func:`~crane_pin.analysis.jacobians.dynamics_jacobians`).

    Returns
    -------
    control.StateSpace
        Continuous-time model in deviation variables, named ``<crane>_<inputs>``.

    Raises
    ------
    AnalysisError
        For an unknown input mode or output name, or an operating point of the wrong size.
    """
    if inputs not in INPUT_MODES:
        raise AnalysisError(f"inputs must be one of {', '.join(INPUT_MODES)}, got {inputs!r}")
    outputs = list(outputs)
    dyn = dynamics or dynamics_for(crane)
    at = at or equilibrium(crane, dynamics=dyn)
    nq, nv = crane.nq, crane.nv
    if at.q.shape != (nq,) or at.v.shape != (nv,) or at.u.shape != (dyn.nu,):
        raise AnalysisError(f"operating point does not match crane '{crane.name}': q {at.q.shape},"
                            f" v {at.v.shape}, u {at.u.shape}; expected ({nq},), ({nv},), "
                            f"({dyn.nu},)")
    C = np.hstack([output_jacobian(crane, at.q, outputs), np.zeros((len(outputs), nv))])
    if crane.closures:
        jac = constrained_jacobians(dyn, at.q, at.v, at.u, at.wind, coulomb_slope)
    else:
        jac = dynamics_jacobians(dyn, at.q, at.v, at.u, at.wind, coulomb_slope)
    X = np.hstack([jac.dq, jac.dv, jac.dw])  # ∂v̇/∂(q, v, w)
    nu = dyn.nu
    if inputs == "force":
        drive = jac.du
    else:
        act = dyn.actuated
        free = np.setdiff1d(np.arange(nv), act)
        gain = np.linalg.solve(jac.minv[np.ix_(act, act)].T, jac.minv[np.ix_(free, act)].T).T
        X_free = X[free] - gain @ X[act]
        X = np.zeros_like(X)
        X[free] = X_free
        drive = np.zeros((nv, nu))
        drive[free] = gain
        drive[act, np.arange(nu)] = 1.0
    A = np.block([[np.zeros((nq, nq)), np.eye(nq)], [X[:, : nq + nv]]])
    B = np.vstack([np.zeros((nq, nu + 2)), np.hstack([drive, X[:, nq + nv:]])])
    states = state_names(crane)
    if crane.closures:
        A, B, C, states = _on_the_loops(crane, at.q, A, B, C)
    return ct.ss(A, B, C, np.zeros((len(outputs), nu + 2)), states=states,
                 inputs=input_names(crane, inputs), outputs=outputs,
                 name=f"{crane.name}_{inputs}")


def independent_coordinates(crane: Crane, q: np.ndarray,
                            rtol: float = REDUNDANCY_CUTOFF) -> tuple[np.ndarray, np.ndarray]:
    """Joints that parametrise a closed-loop crane's motion near ``q``, and the map to all.

    The closure Jacobian ``J`` (:func:`crane_pin.dynamics.constrained.closure_jacobian`) fixes
    ``rank J`` velocity coordinates from the others. They are taken among the rope joints first,
    then the block's, so the independent ones are the travel axes, the block pose along its free
    directions (sway, twist) and whatever else the loops leave free. Singular values of ``J``
    below ``rtol`` of the largest count as redundant, as in the rope-force split of
    :class:`~crane_pin.dynamics.constrained.ConstrainedCraneDynamics`: four ropes whose
    rectangles stop being similar (a block yawed by an eccentric wind load) lock the twist only
    to ~1e-8, and the twist mode is kept. Returns the independent
    velocity indices ``I`` and ``N`` (nv × |I|) with ``δq = N δq_I`` and ``J N = 0``.
    """
    jac = closure_jacobian(crane, q)
    rank = np.linalg.matrix_rank(jac, tol=rtol * max(1.0, np.abs(jac).max()))
    ropes = [crane.model.joints[j].idx_v for c in crane.closures
             for j in _rope_chain(crane, c.parent_joint)]
    # After the ropes, joints that lift or tilt the block are fixed first, so the ones left
    # free are the horizontal shifts and the yaw: the sway and twist coordinates.
    model, data = crane.model, crane.model.createData()
    pin.computeJointJacobians(model, data, np.asarray(q, dtype=float))
    lift = {}
    for j in range(1, model.njoints):
        i = model.joints[j].idx_v
        col = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:, i]
        lift[i] = abs(col[2]) + np.hypot(col[3], col[4]) - np.hypot(col[0], col[1]) - abs(col[5])
    rest = sorted((i for i in range(crane.nv) if i not in ropes), key=lambda i: -lift[i])
    order = ropes + rest
    dependent: list[int] = []
    for i in order:
        if len(dependent) == rank:
            break
        trial = dependent + [i]
        if np.linalg.matrix_rank(jac[:, trial], tol=rtol * max(1.0, np.abs(jac).max())) \
                == len(trial):
            dependent = trial
    independent = np.array([i for i in range(crane.nv) if i not in dependent], dtype=int)
    N = np.zeros((crane.nv, len(independent)))
    N[independent, np.arange(len(independent))] = 1.0
    N[dependent] = -np.linalg.lstsq(jac[:, dependent], jac[:, independent], rcond=None)[0]
    return independent, N


def _rope_chain(crane: Crane, joint: int) -> list[int]:
    """The joints of one rope: from its last link up to the block's or trolley's subtree."""
    model = crane.model
    chain = []
    hook_path = set()
    j = crane.hook_joint
    while j:
        hook_path.add(j)
        j = model.parents[j]
    while joint and joint not in hook_path:
        chain.append(joint)
        joint = model.parents[joint]
    return chain


def _on_the_loops(crane: Crane, q: np.ndarray, A: np.ndarray, B: np.ndarray,
                  C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """The linear model of a closed-loop crane on its constraint manifold.

    With ``T = diag(N, N)`` (:func:`independent_coordinates`) the loop-consistent deviations
    are ``δx = T δx_I``. The Baumgarte-stabilised constraint error obeys ``ë + k_d ė + k_p e =
    0``, so ``{J δq = 0, J δv = 0}`` is invariant under ``A`` and ``A T = T A_I`` exactly:
    ``A_I = T⁺ A T``, ``B_I = T⁺ B``, ``C_I = C T``, without the Baumgarte modes and without
    the redundant coordinates (states named by the independent joints).
    """
    independent, N = independent_coordinates(crane, q)
    zero = np.zeros_like(N)
    T = np.block([[N, zero], [zero, N]])
    Tp = np.linalg.pinv(T)
    names = [crane.joint_names[i] for i in independent]
    return Tp @ A @ T, Tp @ B, C @ T, names + [n + "_dot" for n in names]
