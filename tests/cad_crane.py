"""A crane URDF as a CAD exporter writes it: foreign joint and link names, STL meshes with
upper-case extensions referenced by ``package://`` URI and by a path relative to the URDF.

The physics is the shipped ``shipyard_gantry``'s (same numbers), so results can be compared
with the shipped crane joint by joint through :data:`JOINTS`.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np

from crane_pin.description import shipped_spec, to_urdf

#: shipped name → foreign name (joints and links).
JOINTS = {"gantry_travel": "Joint_RailTravel", "trolley_travel": "Joint_CrabTravel",
          "rope_1_sway_x": "Rev_Sway_A", "rope_1_sway_y": "Rev_Sway_B"}
LINKS = {"gantry": "Portal_LINK", "trolley": "Crab_LINK", "rope_1": "Rope_LINK",
         "rope_1_gimbal": "Gimbal_LINK", "hook": "Block_LINK"}
#: The role map the foreign crane needs.
ROLES = {"gantry": "Joint_RailTravel", "trolley": "Joint_CrabTravel", "hook": "Block_LINK"}
PACKAGE = "crane_cad"


def box_stl(path: Path, size: tuple[float, float, float]) -> Path:
    """A binary STL of a box centred on the origin [m] (12 triangles)."""
    half = np.asarray(size, dtype=float) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:
        fh.write(b"crane-pin test box".ljust(80, b"\0"))
        fh.write(struct.pack("<I", len(tris)))
        for tri in tris:
            p = corners[list(tri)]
            n = np.cross(p[1] - p[0], p[2] - p[0])
            n /= np.linalg.norm(n)
            fh.write(struct.pack("<12fH", *n, *p.ravel(), 0))
    return path


def write_cad_crane(folder: Path, crane: str = "shipyard_gantry") -> Path:
    """Write ``folder/crane_cad/urdf/crane.urdf`` with its meshes; returns the URDF path.

    ``crane`` is the shipped crane whose physics it has; every joint and link is renamed (the
    first rope link's names in :data:`JOINTS` and :data:`LINKS`, a chain's further links
    ``Rev_Sway<k>_A/B``, ``Gimbal<k>_LINK``, ``Rope<k>_LINK``).

    The hook block's visual and collision are ``package://crane_cad/meshes/Block.STL``, the
    trolley's visual ``../meshes/crab.Stl`` (relative to the URDF). ``folder`` is the folder to
    pass as ``--package-dir`` (it holds the package ``crane_cad``).
    """
    text = to_urdf(shipped_spec(crane))
    for old, new in {**JOINTS, **LINKS}.items():
        text = text.replace(f'"{old}"', f'"{new}"')
    # a chain's further links: Rev_Sway<k>_A/B, Gimbal<k>_LINK, Rope<k>_LINK (no shipped name left)
    text = re.sub(r'"rope_(\d+)_sway_([xy])"',
                  lambda m: f'"Rev_Sway{m[1]}_{"A" if m[2] == "x" else "B"}"', text)
    text = re.sub(r'"rope_(\d+)_gimbal"', r'"Gimbal\1_LINK"', text)
    text = re.sub(r'"rope_(\d+)"', r'"Rope\1_LINK"', text)
    package = folder / PACKAGE
    box_stl(package / "meshes" / "Block.STL", (3.0, 3.0, 2.0))
    box_stl(package / "meshes" / "crab.Stl", (1.8, 1.8, 1.08))
    block = '<mesh filename="package://crane_cad/meshes/Block.STL"/>'
    hook = re.search(r'<link name="Block_LINK">.*?</link>', text, re.S)
    assert hook is not None
    link = re.sub(r"<box [^>]*/>", block, hook.group(0))
    if "<collision>" not in link:
        origin = re.search(r"<visual>\s*(<origin [^>]*/>)", link)
        link = link.replace("</link>", f"  <collision>{origin.group(1) if origin else ''}"
                            f"<geometry>{block}</geometry></collision>\n  </link>")
    text = text.replace(hook.group(0), link)
    crab = re.search(r'<link name="Crab_LINK">.*?</link>', text, re.S)
    assert crab is not None
    text = text.replace(crab.group(0), re.sub(r"<box [^>]*/>",
                                              '<mesh filename="../meshes/crab.Stl"/>',
                                              crab.group(0), count=1))
    path = package / "urdf" / "crane.urdf"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path
