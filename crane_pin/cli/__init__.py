"""The ``crane-pin`` command line: each command lives in its own module and registers on
:data:`crane_pin.cli.app.app`; this is the one place that ties every package together."""

from __future__ import annotations

import importlib

from crane_pin.cli.app import app

_COMMAND_MODULES = ["catalog", "simulate", "demo", "analyze", "view", "identify", "study",
                    "sweep", "wind"]

for _name in _COMMAND_MODULES:
    try:
        importlib.import_module(f"crane_pin.cli.{_name}")
    except ModuleNotFoundError as exc:  # a command module not written yet
        if exc.name != f"crane_pin.cli.{_name}":
            raise


def main() -> None:
    """Entry point of the ``crane-pin`` script."""
    app()


__all__ = ["app", "main"]
