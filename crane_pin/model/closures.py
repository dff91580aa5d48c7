"""Loop closures of a multi-rope crane: read from the URDF, turned into Pinocchio constraints.

URDF only holds trees, so crane-pin writes each closed loop as an extension element
(:mod:`crane_pin.description.multirope`)::

    <crane_pin:loop_closure name="rope_2" type="point" parent_link="rope_2"
        parent_point="0 0 -24.2" child_link="hook" child_point="-2 0 0"/>

``type="point"`` (the only type) makes the two points coincide, a 3-D bilateral constraint
``p_parent(q) − p_child(q) = 0`` [m]. Points are given in the link frames and stored here in the
frames of the links' joints, which is what ``pin.RigidConstraintModel`` expects.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from crane_pin.description.urdf_writer import NAMESPACE
from crane_pin.exceptions import DescriptionError

_CLOSURE = f"{{{NAMESPACE}}}loop_closure"
_TYPES = ("point",)


@dataclass(frozen=True)
class LoopClosure:
    """A point-on-point loop closure between two links.

    Attributes
    ----------
    name : str
        Name of the closure (the rope it closes).
    parent_joint, child_joint : int
        Pinocchio joint ids the two links hang from.
    parent_point, child_point : numpy.ndarray
        The two coinciding points in their joint frames [m].
    """

    name: str
    parent_joint: int
    parent_point: np.ndarray
    child_joint: int
    child_point: np.ndarray

    def __repr__(self) -> str:
        return (f"LoopClosure({self.name!r}, joints=({self.parent_joint}, {self.child_joint}), "
                f"parent_point={self.parent_point.round(4).tolist()}, "
                f"child_point={self.child_point.round(4).tolist()})")


def _point(el: ET.Element, attribute: str, where: str) -> np.ndarray:
    raw = el.get(attribute)
    try:
        point = np.array([float(x) for x in (raw or "").split()])
    except ValueError:
        point = np.zeros(0)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise DescriptionError(f"{where}: '{attribute}' must be three finite numbers, got {raw!r}")
    return point


def _in_joint_frame(model: pin.Model, link: str | None, point: np.ndarray,
                    where: str, attribute: str) -> tuple[int, np.ndarray]:
    if link is None or not model.existFrame(link, pin.FrameType.BODY):
        raise DescriptionError(f"{where}: '{attribute}' names link {link!r}, which the URDF does "
                               "not have")
    frame = model.frames[model.getFrameId(link, pin.FrameType.BODY)]
    return frame.parentJoint, frame.placement.act(point)


def read_closures(root: ET.Element, model: pin.Model, source: str) -> tuple[LoopClosure, ...]:
    """The ``crane_pin:loop_closure`` elements of a parsed URDF, in document order."""
    closures = []
    for k, el in enumerate(root.iter(_CLOSURE)):
        name = el.get("name", f"closure_{k + 1}")
        where = f"{source}: loop_closure '{name}'"
        if el.get("type", "point") not in _TYPES:
            raise DescriptionError(f"{where}: type {el.get('type')!r} is not supported "
                                   f"(types: {', '.join(_TYPES)})")
        pj, pp = _in_joint_frame(model, el.get("parent_link"), _point(el, "parent_point", where),
                                 where, "parent_link")
        cj, cp = _in_joint_frame(model, el.get("child_link"), _point(el, "child_point", where),
                                 where, "child_link")
        if pj == cj:
            raise DescriptionError(f"{where}: both links move with joint "
                                   f"'{model.names[pj]}', the closure constrains nothing")
        closures.append(LoopClosure(name, pj, pp, cj, cp))
    return tuple(closures)


def constraint_models(model: pin.Model, closures: tuple[LoopClosure, ...], kp: float,
                      kd: float) -> pin.StdVec_RigidConstraintModel:
    """One ``CONTACT_3D`` ``pin.RigidConstraintModel`` per closure, Baumgarte-stabilised.

    The constraint acceleration is driven to ``ä_e = −k_p e − k_d ė`` for the point gap ``e``
    [m], so a drift ``e`` decays like a damped oscillator instead of growing.

    Parameters
    ----------
    kp, kd : float
        Baumgarte gains [1/s²] and [1/s].
    """
    out = pin.StdVec_RigidConstraintModel()
    for c in closures:
        cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model,
                                      c.parent_joint, pin.SE3(np.eye(3), c.parent_point),
                                      c.child_joint, pin.SE3(np.eye(3), c.child_point),
                                      pin.ReferenceFrame.LOCAL)
        cm.name = c.name
        cm.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(kp, kd))
        out.append(cm)
    return out
