"""Checks of URDF text before Pinocchio sees it: numbers, sizes, axes, inertias, model size.

Pinocchio's URDF parser either stops with a generic "not a valid URDF model" (and prints the
reason to stderr), or accepts values it cannot simulate (a zero joint axis becomes NaN, a negative
inertia or damping runs silently). :func:`check_urdf_tree` reads every numeric attribute crane-pin
and Pinocchio use and raises a :class:`~crane_pin.exceptions.DescriptionError` naming the link or
joint, the attribute and (a short quote of) the value. It also caps the model size, since the
memory of loading and simulating grows faster than the number of joints (measured: a 100-link
chain takes 0.6 GB and 2 s to load; 500 links exhausted 23 GB).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from crane_pin.description.urdf_writer import NAMESPACE
from crane_pin.exceptions import DescriptionError

#: Most joints a crane model may have (a 60-link rope has 122 joints with the travel axes).
MAX_JOINTS = 128
#: Most characters of a value quoted in an error message (it may come from a foreign file).
QUOTE_CHARS = 40
#: crane-pin's extension elements: (tag, numeric attribute, number of components).
_EXTENSIONS = (("aerodynamics", "cda", 1), ("initial_position", "value", 1),
               ("suspension_point", "point", 3))
_SHAPES = (("box", {"size": 3}), ("cylinder", {"radius": 1, "length": 1}),
           ("sphere", {"radius": 1}))
_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def quote(text: object, limit: int = QUOTE_CHARS) -> str:
    """``repr`` of ``text`` cut to ``limit`` characters (``'abc…'``), for error messages."""
    text = str(text)
    return repr(text) if len(text) <= limit else repr(text[:limit]) + "…"


def _numbers(raw: str | None, count: int, where: str, attribute: str) -> list[float]:
    parts = (raw or "").split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        need = "a finite number" if count == 1 else f"{count} finite numbers"
        raise DescriptionError(f"{where}: '{attribute}' must be {need}, got {quote(raw)}")
    return values


def _optional(el: ET.Element | None, attribute: str, count: int, where: str) -> list[float] | None:
    if el is None or el.get(attribute) is None:
        return None
    return _numbers(el.get(attribute), count, f"{where} <{el.tag.rpartition('}')[2]}>", attribute)


def _check_inertial(link: ET.Element, where: str) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        return
    _optional(inertial.find("origin"), "xyz", 3, where)
    _optional(inertial.find("origin"), "rpy", 3, where)
    mass_el = inertial.find("mass")
    (mass,) = _numbers(None if mass_el is None else mass_el.get("value"), 1,
                       f"{where} <mass>", "value")
    if mass < 0:
        raise DescriptionError(f"{where} <mass>: 'value' must be >= 0, got {mass!r}")
    el = inertial.find("inertia")
    if el is None:
        return
    values = {k: _numbers(el.get(k, "0"), 1, f"{where} <inertia>", k)[0] for k in _INERTIA}
    matrix = np.array([[values["ixx"], values["ixy"], values["ixz"]],
                       [values["ixy"], values["iyy"], values["iyz"]],
                       [values["ixz"], values["iyz"], values["izz"]]])
    eig = np.linalg.eigvalsh(matrix)
    scale = max(float(np.abs(eig).max()), 1e-300)
    # zero is allowed (point masses); below zero beyond round-off is not a physical body
    if eig[0] < -1e-9 * scale:
        raise DescriptionError(f"{where} <inertia>: not positive semi-definite (eigenvalues "
                               f"{np.round(eig, 6).tolist()} [kg m²])")
    if eig[0] + eig[1] < eig[2] * (1 - 1e-9) - 1e-12:
        raise DescriptionError(f"{where} <inertia>: principal moments {np.round(eig, 6).tolist()}"
                               " break the triangle inequality (no rigid body has them)")


def _check_geometry(link: ET.Element, where: str) -> None:
    for tag in ("visual", "collision"):
        for item in link.findall(tag):
            _optional(item.find("origin"), "xyz", 3, f"{where} <{tag}>")
            _optional(item.find("origin"), "rpy", 3, f"{where} <{tag}>")
            geometry = item.find("geometry")
            if geometry is None:
                continue
            for shape, attributes in _SHAPES:
                el = geometry.find(shape)
                for attribute, count in attributes.items():
                    values = _optional(el, attribute, count, f"{where} <{tag}>")
                    if values is not None and min(values) < 0:
                        raise DescriptionError(f"{where} <{tag}> <{shape}>: '{attribute}' must "
                                               f"be >= 0, got {el.get(attribute)!r}")


def _check_joint(joint: ET.Element, where: str) -> None:
    kind = joint.get("type")
    _optional(joint.find("origin"), "xyz", 3, where)
    _optional(joint.find("origin"), "rpy", 3, where)
    if kind in ("fixed", "floating", None):
        return
    axis = _optional(joint.find("axis"), "xyz", 3, where)
    if axis is not None and math.hypot(*axis) < 1e-12:
        raise DescriptionError(f"{where} <axis>: 'xyz' is the zero vector; a joint needs a "
                               "direction")
    limit = joint.find("limit")
    for attribute in ("lower", "upper", "effort", "velocity"):
        values = _optional(limit, attribute, 1, where)
        if values is not None and attribute in ("effort", "velocity") and values[0] < 0:
            raise DescriptionError(f"{where} <limit>: '{attribute}' must be >= 0, got "
                                   f"{limit.get(attribute)!r}")
    dynamics = joint.find("dynamics")
    for attribute in ("damping", "friction"):
        values = _optional(dynamics, attribute, 1, where)
        if values is not None and values[0] < 0:
            raise DescriptionError(f"{where} <dynamics>: '{attribute}' must be >= 0 (a negative "
                                   f"value feeds energy in), got {dynamics.get(attribute)!r}")


def _check_tree(root: ET.Element, source: str) -> None:
    """Every link has at most one parent joint and the joints form no cycle."""
    parent_of: dict[str, str] = {}
    for joint in root.iter("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            continue
        p, c = parent.get("link"), child.get("link")
        if c in parent_of:
            raise DescriptionError(f"{source}: link {quote(c)} has two parent joints; a URDF is "
                                   "a tree (close loops with crane_pin:loop_closure)")
        parent_of[c] = p
    for start in parent_of:
        seen, link = {start}, parent_of[start]
        while link in parent_of:
            if link in seen:
                raise DescriptionError(f"{source}: the joints form a cycle through link "
                                       f"{quote(link)}; a URDF is a tree, so no link can be the "
                                       "root the roles hang from")
            seen.add(link)
            link = parent_of[link]


def check_urdf_tree(root: ET.Element, source: str) -> None:
    """Validate a parsed URDF before it is built (see the module docstring).

    Raises
    ------
    DescriptionError
        Naming ``source``, the link or joint, the attribute and the value.
    """
    joints = root.findall("joint")
    if len(joints) > MAX_JOINTS:
        raise DescriptionError(f"{source}: {len(joints)} joints; crane-pin models have at most "
                               f"{MAX_JOINTS} (memory grows faster than the joint count: a "
                               "100-link rope took 0.6 GB to load, 500 links more than 23 GB)")
    for link in root.findall("link"):
        where = f"{source}: link {quote(link.get('name'))}"
        _check_inertial(link, where)
        _check_geometry(link, where)
    for joint in joints:
        _check_joint(joint, f"{source}: joint {quote(joint.get('name'))}")
    for tag, attribute, count in _EXTENSIONS:
        for el in root.iter(f"{{{NAMESPACE}}}{tag}"):
            _optional(el, attribute, count, f"{source}:")
            if tag == "aerodynamics" and float(el.get(attribute, "0")) < 0:
                raise DescriptionError(f"{source}: <aerodynamics>: 'cda' must be >= 0, got "
                                       f"{el.get(attribute)!r}")
    _check_tree(root, source)
