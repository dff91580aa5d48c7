"""Reading a project YAML file (crane spec, sweep file) with errors that name the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from crane_pin.exceptions import CranePinError


def read_yaml(path: str | Path, error_cls: type[CranePinError], what: str) -> Any:
    """The parsed content of the YAML file ``path`` (``yaml.safe_load``).

    Parameters
    ----------
    path : str or Path
    error_cls : type
        The :mod:`crane_pin.exceptions` class to raise, e.g. ``DescriptionError``.
    what : str
        What the file is, for the message (``"crane spec"``, ``"sweep file"``).

    Raises
    ------
    error_cls
        ``"<path>: cannot read <what> (<reason>)"`` if the file cannot be read, or
        ``"<path>: not valid YAML: <parser message>"``.
    """
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except OSError as exc:
        raise error_cls(f"{path}: cannot read {what} ({exc.strerror})") from exc
    except yaml.YAMLError as exc:
        raise error_cls(f"{path}: not valid YAML: {exc}") from exc
