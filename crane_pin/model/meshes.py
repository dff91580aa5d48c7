"""Mesh files of a URDF: where ``<mesh filename="...">`` points, resolved before Pinocchio reads it.

A CAD exporter writes meshes as ``package://PKG/meshes/Part.STL`` or as a path relative to the
URDF file (``meshes/part.stl``). ROS resolves ``package://PKG`` to the folder of package ``PKG``
found on ``ROS_PACKAGE_PATH``; crane-pin does the same, and also searches the folders given with
``--package-dir DIR`` (``package_dirs``). A folder ``D`` provides package ``PKG`` if it is itself
named ``PKG`` or if it holds a folder ``PKG`` (so both the package folder and the folder above it
work). Relative paths are taken relative to the URDF's folder; ``file://`` URIs and absolute
paths are used as they are. STL, COLLADA (``.dae``) and Wavefront OBJ are read, whatever the case
of the extension (``.STL``).

Every filename is rewritten to an absolute path in the text handed to Pinocchio, so a mesh that
cannot be found is reported here, naming the URDF, the link, the filename and the folders
searched, rather than by Pinocchio's "could not be found".
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from pathlib import Path

from crane_pin.exceptions import DescriptionError

#: Mesh formats Pinocchio (through assimp) and meshcat both read, compared case-insensitively.
MESH_EXTENSIONS = (".stl", ".dae", ".obj")
_PACKAGE = re.compile(r"^package://([^/]+)/(.+)$")


def package_search_path(package_dirs: Iterable[str | Path] = ()) -> list[Path]:
    """The folders searched for ``package://`` URIs: ``package_dirs`` first, then the entries of
    ``ROS_PACKAGE_PATH`` (``os.pathsep``-separated), in order."""
    out = [Path(d) for d in package_dirs]
    out += [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    return out


def resolve_mesh(filename: str, base_dir: Path | None, search: list[Path],
                 where: str) -> Path:
    """Absolute path of a URDF mesh ``filename`` (module docstring for the rules).

    Parameters
    ----------
    filename : str
        The ``<mesh filename>`` attribute.
    base_dir : Path or None
        Folder of the URDF file (``None`` for URDF text without a file: relative paths are then
        taken relative to the working directory).
    search : list of Path
        Folders searched for packages (:func:`package_search_path`).
    where : str
        Prefix of error messages (URDF and link).

    Raises
    ------
    DescriptionError
        Unsupported format, unknown package, or a file that does not exist.
    """
    if Path(filename).suffix.lower() not in MESH_EXTENSIONS:
        raise DescriptionError(f"{where}: mesh {filename!r}: unsupported format (read: "
                               f"{', '.join(MESH_EXTENSIONS)}, any case)")
    match = _PACKAGE.match(filename)
    if match:
        package, rest = match.groups()
        candidates = []
        for folder in search:
            if folder.name == package:
                candidates.append(folder / rest)
            candidates.append(folder / package / rest)
        for path in candidates:
            if path.is_file():
                return path.resolve()
        searched = ", ".join(str(p) for p in search) or "none"
        raise DescriptionError(f"{where}: mesh {filename!r}: package '{package}' with that file "
                               f"is not in any searched folder ({searched}); pass --package-dir "
                               "DIR (the package folder or the folder holding it) or set "
                               "ROS_PACKAGE_PATH")
    path = Path(filename[len("file://"):] if filename.startswith("file://") else filename)
    if not path.is_absolute():
        path = (base_dir or Path.cwd()) / path
    if not path.is_file():
        raise DescriptionError(f"{where}: mesh {filename!r}: no such file {path}"
                               + ("" if base_dir is None else
                                  f" (relative paths are relative to the URDF's folder "
                                  f"{base_dir})"))
    return path.resolve()


def resolve_meshes(root: ET.Element, source: str, base_dir: Path | None,
                   package_dirs: Iterable[str | Path] = ()) -> bool:
    """Rewrite every ``<mesh filename>`` under ``root`` to an absolute path, in place.

    Returns whether the URDF has any mesh. Errors as :func:`resolve_mesh`.
    """
    search = package_search_path(package_dirs)
    found = False
    for link in root.iter("link"):
        for kind in ("visual", "collision"):
            for mesh in link.iterfind(f"{kind}/geometry/mesh"):
                raw = mesh.get("filename")
                where = f"{source}: link '{link.get('name')}' {kind}"
                if not raw:
                    raise DescriptionError(f"{where}: <mesh> without a filename")
                mesh.set("filename", str(resolve_mesh(raw.strip(), base_dir, search, where)))
                found = True
    return found
