"""The cranes that ship with crane-pin, as YAML specs inside the package."""

from __future__ import annotations

from importlib import resources

from crane_pin.description.spec import CraneSpec
from crane_pin.exceptions import DescriptionError

_SPEC_PACKAGE = "crane_pin.data.specs"


def shipped_crane_names() -> list[str]:
    """Names of the shipped cranes (``crane-pin cranes``)."""
    files = resources.files(_SPEC_PACKAGE).iterdir()
    return sorted(f.name[: -len(".yaml")] for f in files if f.name.endswith(".yaml"))


def shipped_spec(name: str) -> CraneSpec:
    """The :class:`CraneSpec` of a shipped crane."""
    if name not in shipped_crane_names():
        raise DescriptionError(f"unknown crane {name!r}: shipped cranes are "
                               f"{', '.join(shipped_crane_names())}, or give a URDF path")
    ref = resources.files(_SPEC_PACKAGE) / f"{name}.yaml"
    with resources.as_file(ref) as path:
        return CraneSpec.from_yaml(path)
