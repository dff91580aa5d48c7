"""Roles: which joints and link of a URDF play gantry, trolley, hoist, rope and hook.

crane-pin's own URDFs follow a naming convention (:data:`DEFAULT_ROLES`); any other URDF works
with an explicit role map such as ``{"gantry": "rail_travel", "hook": "block"}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import pinocchio as pin

from crane_pin.exceptions import RoleError

#: Role → joint (or, for ``hook``, link) name in crane-pin's own URDFs.
DEFAULT_ROLES: dict[str, str] = {
    "gantry": "gantry_travel",
    "trolley": "trolley_travel",
    "hoist": "hoist",
    "hook": "hook",
}
ACTUATOR_ROLES = ("gantry", "trolley", "hoist")
_REQUIRED = ("gantry", "trolley", "hook")
_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}


@dataclass(frozen=True)
class Roles:
    """Resolved roles of a crane model.

    Attributes
    ----------
    joints : dict
        Role (``gantry``, ``trolley``, optionally ``hoist``) → Pinocchio joint id.
    hook_frame : int
        Pinocchio frame id of the hook link.
    rope_joints : tuple of int
        Revolute joint ids on the path from the trolley to the hook, top first.
    names : dict
        Role → the URDF name it was resolved to.
    """

    joints: dict[str, int]
    hook_frame: int
    rope_joints: tuple[int, ...]
    names: dict[str, str]

    @property
    def actuators(self) -> tuple[str, ...]:
        """Actuated roles, in input order (gantry, trolley[, hoist])."""
        return tuple(r for r in ACTUATOR_ROLES if r in self.joints)


def resolve_roles(model: pin.Model, source: str, roles: dict[str, str] | None = None) -> Roles:
    """Find the role joints and hook link in ``model``; errors name ``source`` and the role."""
    given = dict(roles or {})
    unknown = set(given) - set(DEFAULT_ROLES)
    if unknown:
        raise RoleError(f"{source}: unknown role(s) {sorted(unknown)}; roles are "
                        f"{', '.join(DEFAULT_ROLES)}")
    names = {**DEFAULT_ROLES, **given}
    joints: dict[str, int] = {}
    for role in ACTUATOR_ROLES:
        name = names[role]
        if model.existJointName(name):
            jid = model.getJointId(name)
            kind = model.joints[jid].shortname()
            if kind not in _PRISMATIC:
                raise RoleError(f"{source}: role '{role}' joint '{name}' must be prismatic, "
                                f"it is {kind}")
            joints[role] = jid
        elif role in _REQUIRED or role in given:
            raise RoleError(f"{source}: role '{role}' expects a joint named '{name}', which the "
                            f"URDF does not have (joints: {', '.join(list(model.names)[1:])}); "
                            f"pass --role {role}=JOINT")
    hook = names["hook"]
    if not model.existFrame(hook, pin.FrameType.BODY):
        bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise RoleError(f"{source}: role 'hook' expects a link named '{hook}', which the URDF "
                        f"does not have (links: {', '.join(bodies)}); pass --role hook=LINK")
    hook_frame = model.getFrameId(hook, pin.FrameType.BODY)

    # Rope joints: the revolute joints between the trolley and the hook.
    chain = []
    jid = model.frames[hook_frame].parentJoint
    while jid != 0 and jid != joints["trolley"]:
        chain.append(jid)
        jid = model.parents[jid]
    if jid != joints["trolley"]:
        raise RoleError(f"{source}: the hook link '{hook}' does not hang below the trolley joint "
                        f"'{names['trolley']}'")
    rope = tuple(j for j in reversed(chain) if model.joints[j].shortname() in _REVOLUTE)
    if not rope:
        raise RoleError(f"{source}: no revolute (sway) joint between trolley "
                        f"'{names['trolley']}' and hook '{hook}'")
    resolved = {r: names[r] for r in joints} | {"hook": hook}
    return Roles(joints=joints, hook_frame=hook_frame, rope_joints=rope, names=resolved)
