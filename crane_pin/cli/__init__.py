"""The ``crane-pin`` command line: each command lives in its own module and registers on
:data:`crane_pin.cli.app.app`; this is the one place that ties every package together.

Start-up is lazy: ``crane-pin --help`` and ``--version`` import no command, and ``crane-pin
COMMAND`` imports only the module of that command (:data:`~crane_pin.cli.app.COMMANDS`); the app
imports every command module when it is first built otherwise (``typer.testing.CliRunner``).
"""

from __future__ import annotations

import os
import sys

from crane_pin.cli.app import APP_HELP, COMMANDS, app

_TOP_HELP = ("-h", "--help")


def _static_help() -> str:
    width = max(len(name) for name in COMMANDS)
    lines = ["Usage: crane-pin [OPTIONS] COMMAND [ARGS]...", "", f"  {APP_HELP}", "",
             "Options:", "  --version   Print the version and exit.",
             "  -h, --help  Show this message and exit.", "", "Commands:"]
    lines += [f"  {name:<{width}}  {summary}" for name, (_, summary) in COMMANDS.items()]
    return "\n".join(lines) + "\n"


def _version() -> str:
    from crane_pin import __version__

    return f"crane-pin {__version__}"


#: Thread-count variables of the BLAS builds numpy and scipy ship with (OpenBLAS, MKL) and of
#: OpenMP, set to 1 for a command unless the user set them.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")


def _single_threaded_blas() -> None:
    """Run BLAS in one thread unless the user chose otherwise.

    Why: the crane's matrices are small (tens of states), so BLAS threads buy nothing, while
    OpenBLAS spinning up its pool costs ~0.15 s CPU of every command's start-up and its spinning
    threads compete with the simulation for the cores; the spatial-wind synthesis (462 nodes, 1 h
    at 10 Hz) measured 1.0 s wall single-threaded against 1.6 s with two threads on a 2-core
    machine (docs: README, *Start-up*). Has an effect only before numpy is imported, which the
    lazy CLI guarantees; dask workers get one thread from their nanny anyway.
    """
    if "numpy" in sys.modules:
        return
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``crane-pin`` script.

    No traceback reaches a user: an error that is not one of the project's (those exit 2 with one
    line, see :func:`crane_pin.cli.app.user_errors`) prints one line and exits 1; set
    ``CRANE_PIN_TRACEBACK=1`` to see the traceback. Ctrl-C exits 130.
    """
    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] in _TOP_HELP:
        sys.stdout.write(_static_help())
        return
    if args[0] == "--version":
        sys.stdout.write(_version() + "\n")
        return
    if args[0] in COMMANDS:
        app.only = {COMMANDS[args[0]][0]}
    _single_threaded_blas()
    try:
        app(args=args, prog_name="crane-pin")
    except KeyboardInterrupt:
        sys.stderr.write("crane-pin: interrupted\n")
        raise SystemExit(130) from None
    except Exception as exc:  # noqa: BLE001 -- the last line of defence: one line, not a trace
        if os.environ.get("CRANE_PIN_TRACEBACK"):
            raise
        sys.stderr.write(f"crane-pin: internal error: {type(exc).__name__}: {exc} (a bug: "
                         "please report it; CRANE_PIN_TRACEBACK=1 shows where)\n")
        raise SystemExit(1) from None


__all__ = ["app", "main"]
