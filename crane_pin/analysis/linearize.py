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

from crane_pin.analysis.equilibrium import OperatingPoint, equilibrium
from crane_pin.analysis.jacobians import dynamics_jacobians
from crane_pin.analysis.outputs import DEFAULT_OUTPUTS, output_jacobian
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
    dyn = dynamics or CraneDynamics(crane)
    at = at or equilibrium(crane, dynamics=dyn)
    nq, nv = crane.nq, crane.nv
    if at.q.shape != (nq,) or at.v.shape != (nv,) or at.u.shape != (dyn.nu,):
        raise AnalysisError(f"operating point does not match crane '{crane.name}': q {at.q.shape},"
                            f" v {at.v.shape}, u {at.u.shape}; expected ({nq},), ({nv},), "
                            f"({dyn.nu},)")
    C = np.hstack([output_jacobian(crane, at.q, outputs), np.zeros((len(outputs), nv))])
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
    return ct.ss(A, B, C, np.zeros((len(outputs), nu + 2)), states=state_names(crane),
                 inputs=input_names(crane, inputs), outputs=outputs,
                 name=f"{crane.name}_{inputs}")
