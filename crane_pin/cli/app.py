"""The typer application every ``crane-pin`` command registers on, and its error handling."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import typer

from crane_pin.exceptions import CranePinError

if TYPE_CHECKING:
    from crane_pin.model import Crane

app = typer.Typer(
    name="crane-pin",
    help="Dynamics, wind and anti-sway control of gantry and shipyard cranes.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Plain help: rich markup would eat the unit brackets ("[m]") of our help texts.
    rich_markup_mode=None,
    context_settings={"max_content_width": 110, "help_option_names": ["-h", "--help"]},
)

F = TypeVar("F", bound=Callable[..., Any])


def user_errors(func: F) -> F:
    """Turn a :class:`CranePinError`, or a file the command cannot read or write, into one line
    on stderr and exit code 2 (no traceback)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except CranePinError as exc:
            typer.echo(f"crane-pin: error: {exc}", err=True)
            raise typer.Exit(code=2) from None
        except OSError as exc:  # e.g. an output folder that does not exist
            where = exc.filename if exc.filename is not None else ""
            typer.echo(f"crane-pin: error: {where}: {exc.strerror or exc}", err=True)
            raise typer.Exit(code=2) from None

    return wrapper  # type: ignore[return-value]


def parse_pairs(items: list[str] | None, option: str) -> dict[str, str]:
    """``["a=1", "b=2"]`` → ``{"a": "1", "b": "2"}``; a malformed item exits with code 2."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            typer.echo(f"crane-pin: error: {option} expects NAME=VALUE, got {item!r}", err=True)
            raise typer.Exit(code=2)
        out[key.strip()] = value.strip()
    return out


def parse_floats(items: list[str] | None, option: str) -> dict[str, float]:
    """Like :func:`parse_pairs` with float values."""
    out = {}
    for key, value in parse_pairs(items, option).items():
        try:
            out[key] = float(value)
        except ValueError:
            typer.echo(f"crane-pin: error: {option} {key}={value!r}: not a number", err=True)
            raise typer.Exit(code=2) from None
    return out


#: Help of the ``--role`` and ``--package-dir`` options every command that takes a crane has.
ROLE_HELP = ("ROLE=NAME for URDFs with other names (gantry, trolley, hoist: joints; hook: link), "
             "repeatable.")
PACKAGE_DIR_HELP = ("Folder searched for package:// meshes (the package folder or the one "
                    "holding it), before ROS_PACKAGE_PATH; repeatable.")


def load_crane(crane: str, role: list[str] | None = None,
               package_dir: list[Path] | None = None) -> Crane:
    """``crane_pin.load`` of a command's crane argument with its ``--role`` and
    ``--package-dir`` options."""
    from crane_pin.model import load

    return load(crane, roles=parse_pairs(role, "--role") or None,
                package_dirs=list(package_dir or ()))


def echo(text: str) -> None:
    sys.stdout.write(text + "\n")
