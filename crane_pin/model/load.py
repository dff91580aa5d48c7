"""``crane_pin.load``: URDF (a shipped name, a path or text) → :class:`Crane`."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from crane_pin.description.shipped import shipped_crane_names, shipped_spec
from crane_pin.description.spec import CraneSpec
from crane_pin.description.urdf_check import check_urdf_tree
from crane_pin.description.urdf_writer import NAMESPACE, to_urdf
from crane_pin.exceptions import DescriptionError, RoleError
from crane_pin.model.closures import read_closures
from crane_pin.model.crane import Crane, DragBody
from crane_pin.model.meshes import resolve_meshes
from crane_pin.model.roles import resolve_roles

_AERO = f"{{{NAMESPACE}}}aerodynamics"
_INITIAL = f"{{{NAMESPACE}}}initial_position"
_SUSPENSION = f"{{{NAMESPACE}}}suspension_point"


def load(name_or_path: str | Path, roles: dict[str, str] | None = None,
         drag: dict[str, float] | None = None,
         package_dirs: Sequence[str | Path] = ()) -> Crane:
    """Load a crane.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped crane name (see ``crane-pin cranes``), the path of a URDF file, or of a crane
        spec YAML (``.yaml``/``.yml``, see :class:`~crane_pin.description.CraneSpec`).
    roles : dict, optional
        Role → URDF name for URDFs that do not follow crane-pin's naming, e.g.
        ``{"gantry": "rail_travel", "trolley": "crab_travel", "hook": "block"}``.
    drag : dict, optional
        Link name → ``C_D·A`` [m²], overriding or adding to the URDF's aerodynamics elements.
    package_dirs : sequence of path
        Folders searched for the ``package://`` meshes before ``ROS_PACKAGE_PATH``
        (:mod:`crane_pin.model.meshes`); relative mesh paths are relative to the URDF's folder.

    Returns
    -------
    Crane

    Examples
    --------
    >>> crane = load("shipyard_gantry")
    >>> crane.actuators
    ('gantry', 'trolley')
    """
    text = str(name_or_path)
    if text in shipped_crane_names():
        return load_urdf_string(to_urdf(shipped_spec(text)), f"shipped:{text}", roles, drag,
                                package_dirs)
    path = Path(name_or_path)
    if not path.is_file():
        raise DescriptionError(f"{path}: no such URDF file, and not a shipped crane "
                               f"({', '.join(shipped_crane_names())})")
    if path.suffix in (".yaml", ".yml"):  # a crane spec: generate its URDF
        return load_urdf_string(to_urdf(CraneSpec.from_yaml(path)), str(path), roles, drag,
                                package_dirs, base_dir=path.resolve().parent)
    try:
        urdf = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise DescriptionError(f"{path}: cannot read URDF ({exc})") from exc
    return load_urdf_string(urdf, str(path), roles, drag, package_dirs,
                            base_dir=path.resolve().parent)


def load_urdf_string(urdf: str, source: str = "<string>", roles: dict[str, str] | None = None,
                     drag: dict[str, float] | None = None,
                     package_dirs: Sequence[str | Path] = (),
                     base_dir: str | Path | None = None) -> Crane:
    """Load a crane from URDF text; ``source`` names it in error messages.

    ``base_dir`` is the folder relative mesh paths start from (the URDF file's folder; default
    the working directory), ``package_dirs`` as in :func:`load`.
    """
    root = _parse_xml(urdf, source)
    links = {link.get("name"): link for link in root.iter("link")}
    _check_inertials(links, source)
    check_urdf_tree(root, source)  # numbers, axes, inertias, size: before Pinocchio sees them
    base = None if base_dir is None else Path(base_dir)
    # Pinocchio gets the geometry with every mesh filename made absolute (meshes.py), so a
    # missing mesh is reported with the link and the folders searched.
    geometry_urdf = (ET.tostring(root, encoding="unicode")
                     if resolve_meshes(root, source, base, package_dirs) else urdf)
    try:
        model = pin.buildModelFromXML(urdf)
        visual = pin.buildGeomFromUrdfString(model, geometry_urdf, pin.GeometryType.VISUAL)
        collision = pin.buildGeomFromUrdfString(model, geometry_urdf,
                                                pin.GeometryType.COLLISION)
    except (RuntimeError, ValueError) as exc:
        raise DescriptionError(f"{source}: Pinocchio cannot build a model: {exc}") from exc
    for jid in range(1, model.njoints):
        if model.joints[jid].nq != model.joints[jid].nv:
            raise DescriptionError(f"{source}: joint '{model.names[jid]}' "
                                   f"({model.joints[jid].shortname()}) has nq != nv; use "
                                   "'revolute' with limits instead of 'continuous'")
    resolved = resolve_roles(model, source, roles)
    _check_drives(model, resolved, source)

    hook_link = resolved.names["hook"]
    hook_frame = model.frames[resolved.hook_frame]
    hook_point = hook_frame.placement.act(_com(links[hook_link]))
    if model.inertias[hook_frame.parentJoint].mass <= 0.0:
        raise DescriptionError(f"{source}: the hook link '{hook_link}' carries no mass")

    cdas = {name: float(el.get("cda")) for name, link in links.items()
            for el in link.iter(_AERO)}
    for name, value in (drag or {}).items():
        if name not in links:
            raise DescriptionError(f"{source}: drag given for link '{name}', which the URDF "
                                   "does not have")
        cdas[name] = float(value)
    bodies = []
    for name, cda in cdas.items():
        if not (math.isfinite(cda) and cda >= 0.0):
            raise DescriptionError(f"{source}: link '{name}': aerodynamics cda must be finite "
                                   f"and >= 0, got {cda!r}")
        frame = model.frames[model.getFrameId(name, pin.FrameType.BODY)]
        if cda > 0.0:
            point = frame.placement.act(_com(links[name]))
            fid = model.addFrame(pin.Frame(f"drag:{name}", frame.parentJoint, frame.parentFrame,
                                           pin.SE3(np.eye(3), point), pin.FrameType.OP_FRAME))
            bodies.append(DragBody(name, frame.parentJoint, point, cda, fid))

    q0 = np.clip(np.zeros(model.nq), model.lowerPositionLimit, model.upperPositionLimit)
    for el in root.iter(_INITIAL):
        joint = el.get("joint")
        if not model.existJointName(joint):
            raise DescriptionError(f"{source}: initial_position names joint '{joint}', which "
                                   "the URDF does not have")
        q0[model.joints[model.getJointId(joint)].idx_q] = float(el.get("value"))
    crane = Crane(root.get("name", "crane"), source, urdf, model, visual, collision, resolved,
                  tuple(bodies), hook_point, q0, closures=read_closures(root, model, source),
                  suspension_anchor=_suspension_anchor(root, model, source))
    if crane.rope_length(q0) <= 0.0:
        raise DescriptionError(f"{source}: rope length at the initial configuration is "
                               f"{crane.rope_length(q0)!r} m, must be > 0")
    drop = crane.suspension_point(q0)[2] - crane.hook_position(q0)[2]
    if not drop > 0.0:
        raise DescriptionError(f"{source}: the hook '{hook_link}' hangs {-drop:.3g} m above its "
                               "suspension point at the initial configuration; it must hang "
                               "below it")
    return crane


def _check_drives(model: pin.Model, resolved, source: str) -> None:
    """One joint per role, and every drive can push and move (effort and velocity limits > 0)."""
    by_joint: dict[int, list[str]] = {}
    for role, jid in resolved.joints.items():
        by_joint.setdefault(jid, []).append(role)
    for jid, shared in by_joint.items():
        if len(shared) > 1:
            raise RoleError(f"{source}: roles {shared} all name joint "
                            f"'{model.names[jid]}'; each role needs its own joint")
    for role, jid in resolved.joints.items():
        iv = model.joints[jid].idx_v
        for what, limits in (("velocity", model.velocityLimit), ("effort", model.effortLimit)):
            if not limits[iv] > 0.0:
                raise DescriptionError(f"{source}: {role} joint '{model.names[jid]}': <limit> "
                                       f"{what} must be > 0, got {limits[iv]!r}")


def _suspension_anchor(root: ET.Element, model: pin.Model,
                       source: str) -> tuple[int, np.ndarray] | None:
    """(joint id, point in its frame) of a ``crane_pin:suspension_point`` element, if any."""
    el = root.find(_SUSPENSION)
    if el is None:
        return None
    link = el.get("link")
    if not model.existFrame(link, pin.FrameType.BODY):
        raise DescriptionError(f"{source}: suspension_point names link {link!r}, which the URDF "
                               "does not have")
    frame = model.frames[model.getFrameId(link, pin.FrameType.BODY)]
    point = np.array([float(x) for x in el.get("point", "0 0 0").split()])
    return frame.parentJoint, frame.placement.act(point)


def _parse_xml(urdf: str, source: str) -> ET.Element:
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise DescriptionError(f"{source}: malformed XML ({exc})") from exc
    if root.tag != "robot":
        raise DescriptionError(f"{source}: not a URDF: the root element is <{root.tag}>, "
                               "expected <robot>")
    return root


def _check_inertials(links: dict[str, ET.Element], source: str) -> None:
    for name, link in links.items():
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass_el = inertial.find("mass")
        raw = None if mass_el is None else mass_el.get("value")
        try:
            mass = float(raw)
        except (TypeError, ValueError):
            raise DescriptionError(f"{source}: link '{name}': inertial mass value {raw!r} is not "
                                   "a number") from None
        if not (math.isfinite(mass) and mass >= 0.0):
            raise DescriptionError(f"{source}: link '{name}': inertial mass must be finite and "
                                   f">= 0, got {mass!r}")


def _com(link: ET.Element) -> np.ndarray:
    origin = link.find("inertial/origin")
    if origin is None:
        return np.zeros(3)
    return np.array([float(x) for x in origin.get("xyz", "0 0 0").split()])
