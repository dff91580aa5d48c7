"""One-degree-of-freedom Pinocchio joints as CasADi SX: joint placement and motion subspace.

A joint of type J with configuration ``q_J`` moves its frame relative to its placement frame by
``M_J(q_J)`` and has the constant motion subspace ``S`` (a 6-vector, [lin; ang]):

- prismatic along unit axis ``a``:  ``M_J = (I, a q)``,      ``S = [a; 0]``
- revolute about unit axis ``a``:   ``M_J = (Rot(a, q), 0)``, ``S = [0; a]``
- unbounded revolute (nq = 2, ``q = (cos theta, sin theta)``): as revolute, from cos/sin directly.

This mirrors ``JointModelPX/PY/PZ``, ``JointModelPrismaticUnaligned``, ``JointModelRX/RY/RZ``,
``JointModelRevoluteUnaligned``, ``JointModelRUBX/RUBY/RUBZ`` and
``JointModelRevoluteUnboundedUnaligned`` (URDF "continuous") in Pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from crane_pin.exceptions import SymbolicError
from crane_pin.symbolic.spatial import Placement, axis_rotation

_PRISMATIC = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
_REVOLUTE_UNBOUNDED = ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
                       "JointModelRevoluteUnboundedUnaligned")
SUPPORTED_JOINTS = (*_PRISMATIC, *_REVOLUTE, *_REVOLUTE_UNBOUNDED)


@dataclass(frozen=True)
class Joint1Dof:
    """A 1-DoF joint: ``kind`` in {"prismatic", "revolute", "revolute_unbounded"}, unit ``axis``.

    ``idx_q``/``idx_v`` index the joint's slice of the model's q and v vectors.
    """

    name: str
    kind: str
    axis: np.ndarray
    idx_q: int
    idx_v: int

    @property
    def nq(self) -> int:
        return 2 if self.kind == "revolute_unbounded" else 1

    def motion_subspace(self) -> ca.SX:
        """``S`` (6x1): maps the joint velocity [m/s or rad/s] to the joint's spatial velocity."""
        zero = np.zeros(3)
        s = np.concatenate([self.axis, zero] if self.kind == "prismatic" else [zero, self.axis])
        return ca.SX(ca.DM(s))

    def placement(self, q: ca.SX) -> Placement:
        """``M_J(q_J)``: placement of the joint's moving frame in its placement frame."""
        qj = q[self.idx_q : self.idx_q + self.nq]
        if self.kind == "prismatic":
            return Placement(ca.SX.eye(3), ca.SX(ca.DM(self.axis)) * qj[0])
        if self.kind == "revolute":
            R = axis_rotation(self.axis, ca.cos(qj[0]), ca.sin(qj[0]))
        else:
            R = axis_rotation(self.axis, qj[0], qj[1])
        return Placement(R, ca.SX.zeros(3, 1))


def joint_from_model(model, joint_id: int) -> Joint1Dof:
    """Symbolic twin of ``model.joints[joint_id]``.

    The axis is read from the joint's own motion subspace ``S`` (``jmodel.calc`` at the neutral
    configuration), which covers the unaligned joints uniformly (pin does not expose ``axis`` on
    ``JointModelRevoluteUnboundedUnaligned``).

    Raises
    ------
    SymbolicError
        If the joint type is not one of :data:`SUPPORTED_JOINTS`.
    """
    jm = model.joints[joint_id]
    type_name = jm.shortname()
    name = model.names[joint_id]
    if type_name in _PRISMATIC:
        kind = "prismatic"
    elif type_name in _REVOLUTE:
        kind = "revolute"
    elif type_name in _REVOLUTE_UNBOUNDED:
        kind = "revolute_unbounded"
    else:
        raise SymbolicError(
            f"joint '{name}' (model '{model.name}', id {joint_id}) has type {type_name}, which the "
            f"CasADi twin does not support; supported types: {', '.join(SUPPORTED_JOINTS)}"
        )
    jdata = jm.createData()
    jm.calc(jdata, pin.neutral(model))
    S = np.array(jdata.S, dtype=float).ravel()
    axis = S[:3] if kind == "prismatic" else S[3:]
    return Joint1Dof(name=name, kind=kind, axis=axis, idx_q=jm.idx_q, idx_v=jm.idx_v)
