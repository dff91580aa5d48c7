"""Reading a project YAML file (crane spec, sweep file) with errors that name the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from crane_pin.exceptions import CranePinError

#: Largest YAML file read [bytes]: specs and sweep files are a few kB; this refuses a device or
#: a data file given by mistake before it is read into memory.
MAX_YAML_BYTES = 10 * 10**6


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
        ``"<path>: not valid YAML: <parser message>"``, or if it is not UTF-8 text.
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_YAML_BYTES + 1)
        if len(data) > MAX_YAML_BYTES:
            raise error_cls(f"{path}: larger than {MAX_YAML_BYTES // 10**6} MB; not a {what}")
        return yaml.safe_load(data.decode("utf-8"))
    except OSError as exc:
        raise error_cls(f"{path}: cannot read {what} ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise error_cls(f"{path}: {what} is not UTF-8 text (byte {exc.start})") from None
    except yaml.YAMLError as exc:
        # the parser's own message quotes whole lines of the file: give the problem and place
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise error_cls(f"{path}: not valid YAML: {problem}{where}") from None
