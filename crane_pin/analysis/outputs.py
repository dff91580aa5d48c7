"""Measured outputs of a crane and their Jacobians ``∂y/∂q`` (none depends on ``v``).

Outputs by name:

- ``sway_x``, ``sway_y``: rope angles ``atan2(Δx, −Δz)``, ``atan2(Δy, −Δz)`` [rad] of the hook
  seen from the suspension point (``Δ`` = hook − suspension point, :meth:`Crane.sway_angles`);
  ``J = ∂sway/∂Δ · ∂Δ/∂q`` (:func:`crane_pin.laws.sway_angles_jacobian`).
- ``hook_x``, ``hook_y``, ``hook_z``: world hook position [m], ``J = J_lin − [R p]_× J_ω``
  (LOCAL_WORLD_ALIGNED joint Jacobian of the hook joint, ``p`` the hook point).
- a joint name (``trolley_travel``, ``rope_1_sway_x``, …) or an actuator role (``gantry``,
  ``trolley``, ``hoist``): that joint's position [m or rad].
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from crane_pin import laws
from crane_pin.analysis.jacobians import skew
from crane_pin.exceptions import AnalysisError
from crane_pin.model.crane import Crane

#: Outputs of :func:`crane_pin.analysis.linearize` unless others are asked for.
DEFAULT_OUTPUTS = ("sway_x", "sway_y", "hook_x", "hook_y", "hook_z")
_GEOMETRIC = ("sway_x", "sway_y", "hook_x", "hook_y", "hook_z")


def available_outputs(crane: Crane) -> list[str]:
    """Every output name :func:`output_jacobian` understands for ``crane``."""
    return list(_GEOMETRIC) + list(crane.actuators) + crane.joint_names


def output_jacobian(crane: Crane, q: np.ndarray,
                    names: list[str] | tuple[str, ...]) -> np.ndarray:
    """``∂y/∂q`` of the named outputs, shape ``(len(names), nq)``.

    Raises
    ------
    AnalysisError
        For a name that is not an output of this crane (the message lists the valid ones).
    """
    for n in names:
        if n not in _GEOMETRIC and n not in crane.actuators and n not in crane.joint_names:
            raise AnalysisError(f"unknown output '{n}' for crane '{crane.name}'; outputs: "
                                f"{', '.join(available_outputs(crane))}")
    model = crane.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    jh = pin.getJointJacobian(model, data, crane.hook_joint, world)
    lever = data.oMi[crane.hook_joint].rotation @ crane.hook_point
    hook_jac = jh[:3] - skew(lever) @ jh[3:]
    # the suspension point: the top rope joint's origin, or a multi-rope block's anchor
    joint, point = crane.suspension_anchor or (crane.suspension_joint, np.zeros(3))
    js = pin.getJointJacobian(model, data, joint, world)
    anchor = data.oMi[joint].rotation @ np.asarray(point, dtype=float)
    susp_jac = js[:3] - skew(anchor) @ js[3:]
    delta = data.oMi[crane.hook_joint].act(crane.hook_point) - data.oMi[joint].act(point)
    d_delta = hook_jac - susp_jac
    rows = {}
    rows["sway_x"], rows["sway_y"] = laws.sway_angles_jacobian(delta) @ d_delta
    for k, name in enumerate(("hook_x", "hook_y", "hook_z")):
        rows[name] = hook_jac[k]
    out = np.zeros((len(names), model.nq))
    for i, n in enumerate(names):
        if n in rows:
            out[i] = rows[n]
        else:
            out[i, _joint_q_index(crane, n)] = 1.0
    return out


def _joint_q_index(crane: Crane, name: str) -> int:
    if name in crane.actuators:
        return crane.q_index(crane.roles.joints[name])
    return crane.q_index(name)
