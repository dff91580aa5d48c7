"""The typer application every ``crane-pin`` command registers on, and its error handling."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar, get_args, get_origin

import typer
import typer.core

from crane_pin.exceptions import CranePinError

if TYPE_CHECKING:
    from crane_pin.model import Crane

F = TypeVar("F", bound=Callable[..., Any])

#: Command → the module of :mod:`crane_pin.cli` that defines it, and its one-line summary
#: (``crane-pin --help`` prints these without importing any command; a test checks they match).
COMMANDS: dict[str, tuple[str, str]] = {
    "cranes": ("catalog", "List the shipped cranes with their main figures."),
    "urdf": ("catalog", "Generate the URDF of a crane spec (YAML), checked by loading it into..."),
    "simulate": ("simulate", "Simulate a crane (optionally under a controller) and write the "
                             "trajectory."),
    "demo": ("demo", "MPC with wind preview vs no control, trapezoid, ZVD shaper, LQR and MPC..."),
    "analyze": ("analyze", "Equilibrium in steady wind, linearisation, modes, sway/wind gains and "
                           "an LQR..."),
    "view": ("view", "Replay a run in 3-D: live in meshcat, or as one HTML file that plays "
                     "offline."),
    "plot": ("view", "Plot sway, hook path, motion and inputs, wind vs forecast and solve "
                     "time..."),
    "identify": ("identify", "Fit viscous + Coulomb rail friction and rope-pivot damping by "
                             "nonlinear least..."),
    "study": ("study", "Parameter studies."),
    "sweep": ("sweep", "Run every closed-loop run of a sweep (skipping those already in the "
                       "results..."),
    "envelope": ("sweep", "Largest mean wind speed whose P95 peak sway meets the tolerance, per "
                          "group; a..."),
    "wind": ("wind", "Write the wind field at fixed points: columns t [s], then "
                     "p<i>_wind_x,..."),
}
#: Width of the summaries in :data:`COMMANDS` (click's ``get_short_help_str`` limit).
SUMMARY_WIDTH = 80
APP_HELP = "Dynamics, wind and anti-sway control of gantry and shipyard cranes."


#: Metavars of options that take a structured value (help shows ``--q0 JOINT=VALUE``, not the
#: Python type). Other options and arguments show their name in capitals.
METAVARS = {"q0": "JOINT=VALUE", "v0": "JOINT=VALUE", "role": "ROLE=NAME", "wind": "SPEC",
            "package_dir": "DIR", "target": "X,Y", "outdir": "DIR", "out": "DIR",
            "out_dir": "DIR", "plots": "DIR"}


try:  # typer >= 0.2x coerces every value through a pydantic TypeAdapter
    from typer._coercion import RuntimeParam as _RuntimeParam
except ImportError:  # older typer: click's own types, nothing to replace
    _RuntimeParam = None

#: Value types :class:`_PlainValue` converts itself (leaf types and lists of them).
_BOOL_WORDS = {"true": True, "1": True, "yes": True, "on": True, "t": True, "y": True,
               "false": False, "0": False, "no": False, "off": False, "f": False, "n": False}


def _bool(value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in _BOOL_WORDS:
        return _BOOL_WORDS[value.strip().lower()]
    raise ValueError(value)


_PLAIN_TYPES: dict[Any, Callable[[Any], Any]] = {str: str, float: float, int: int, Path: Path,
                                                 bool: _bool}
_TYPE_WORDS = {float: "a valid number", int: "a valid integer", bool: "a valid boolean"}


def _plain_value_class() -> type | None:
    if _RuntimeParam is None:
        return None

    class _PlainValue(_RuntimeParam):  # type: ignore[misc, valid-type]
        """Converts a ``str``, ``float``, ``int`` or ``Path`` value (or a list of them) without
        pydantic: importing pydantic and building its adapters cost ~0.25 s CPU of every
        command's start-up (``benchmarks/startup.py``), for values this simple."""

        def _coerce_value(self, value: Any, param: Any, ctx: Any) -> Any:
            leaf = get_args(self.annotation)[0] if get_origin(self.annotation) is list else None
            if leaf is None:
                return self._leaf(self.annotation, value, param, ctx)
            items = value if isinstance(value, (list, tuple)) else [value]
            return [self._leaf(leaf, item, param, ctx) for item in items]

        def _leaf(self, kind: Any, value: Any, param: Any, ctx: Any) -> Any:
            if kind in (float, int) and (isinstance(value, bool) or not isinstance(
                    value, (str, int, float))):
                raise typer.BadParameter(f"Input should be {_TYPE_WORDS[kind]}", ctx, param)
            try:
                out = _PLAIN_TYPES[kind](value)
            except (TypeError, ValueError):
                raise typer.BadParameter(f"Input should be {_TYPE_WORDS.get(kind, kind)}, got "
                                         f"{value!r}", ctx, param) from None
            info = self.parameter_info
            if getattr(info, "min", None) is not None and out < info.min:
                raise typer.BadParameter(f"Input should be greater than or equal to {info.min}",
                                         ctx, param)
            if getattr(info, "max", None) is not None and out > info.max:
                raise typer.BadParameter(f"Input should be less than or equal to {info.max}",
                                         ctx, param)
            return out

    return _PlainValue


_PlainValue = _plain_value_class()


def _is_plain(annotation: Any, info: Any) -> bool:
    """True for a value :class:`_PlainValue` converts as typer would: no parser, clamp, file
    or path checks."""
    leaf = get_args(annotation)[0] if get_origin(annotation) is list else annotation
    if leaf not in _PLAIN_TYPES or getattr(info, "parser", None) is not None:
        return False
    if getattr(info, "clamp", False) or getattr(info, "exists", False):
        return False
    return not any(getattr(info, flag, False) for flag in ("resolve_path", "allow_dash"))


def _convert_plainly(param: Any) -> None:
    """Give ``param`` a :class:`_PlainValue` converter if its value type is plain."""
    descriptor = getattr(param, "type_descriptor", None)
    if (_PlainValue is not None and descriptor is not None
            and getattr(param, "_runtime_param", False) is None
            and _is_plain(descriptor.annotation, descriptor.parameter_info)):
        param._runtime_param = _PlainValue(parameter_info=descriptor.parameter_info,
                                           annotation=descriptor.annotation)


class _PlainHelp:
    """The ``--help`` option of a command or group converted without pydantic too."""

    def get_help_option(self, ctx: Any) -> Any:
        option = super().get_help_option(ctx)  # type: ignore[misc]
        if option is not None:
            _convert_plainly(option)
        return option


class _Group(_PlainHelp, typer.core.TyperGroup):
    """The ``crane-pin`` group, its values converted without pydantic."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        for param in self.params:
            _convert_plainly(param)


class _Command(_PlainHelp, typer.core.TyperCommand):
    """A command whose help names what each value is (``SPEC``, ``JOINT=VALUE``) and whose plain
    values are converted without pydantic (:class:`_PlainValue`)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        for param in self.params:
            _convert_plainly(param)
            if isinstance(param, typer.core.TyperArgument):
                # the name says what it is; typer would add the Python type ("CRANE <str>")
                param.display_type_rich = _no_type
            if param.metavar is not None or getattr(param, "is_flag", False) or not param.name:
                continue
            param.metavar = METAVARS.get(param.name, param.name.upper())


def _no_type(ctx: Any) -> None:
    return None


class SubCommands(typer.Typer):
    """A group of commands under one name (``crane-pin study ROPES|FORECAST|MODELS``) whose
    commands have the help and value conversion of the others (:class:`_Command`)."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault("cls", _Group)
        super().__init__(**kwargs)

    def command(self, *args: Any, **kwargs: Any) -> Callable[[F], F]:
        kwargs.setdefault("cls", _Command)
        return super().command(*args, **kwargs)


class _LazyTyper(typer.Typer):
    """A Typer app whose command modules are imported when the app is first built: all of them,
    or only :attr:`only` (what ``crane-pin COMMAND`` needs), so a command starts without the
    imports of the others."""

    only: set[str] | None = None
    _loaded: set[str]
    _registering = False  # a command module registering itself must not load the others

    def command(self, *args: Any, **kwargs: Any) -> Callable[[F], F]:
        kwargs.setdefault("cls", _Command)
        decorator = super().command(*args, **kwargs)

        def register(func: F) -> F:
            self._registering = True
            try:
                return decorator(func)
            finally:
                self._registering = False

        return register

    def add_typer(self, *args: Any, **kwargs: Any) -> None:
        self._registering = True
        try:
            super().add_typer(*args, **kwargs)
        finally:
            self._registering = False

    @property
    def registered_commands(self) -> list[Any]:
        if not self._registering:
            self._load()
        return self._commands

    @registered_commands.setter
    def registered_commands(self, value: list[Any]) -> None:
        self._commands = value

    @property
    def registered_groups(self) -> list[Any]:
        if not self._registering:
            self._load()
        return self._groups

    @registered_groups.setter
    def registered_groups(self, value: list[Any]) -> None:
        self._groups = value

    def _load(self) -> None:
        import importlib

        if not hasattr(self, "_loaded"):
            self._loaded = set()
        if self.only is None:  # every module of the package: a new command shows up in tests
            import pkgutil

            import crane_pin.cli as package

            wanted = {m.name for m in pkgutil.iter_modules(package.__path__)} - {"app"}
        else:
            wanted = self.only
        for module in sorted(wanted - self._loaded):
            self._loaded.add(module)  # first: the module's decorators come back here
            importlib.import_module(f"crane_pin.cli.{module}")


app = _LazyTyper(
    name="crane-pin",
    cls=_Group,
    help=APP_HELP,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Plain help: rich markup would eat the unit brackets ("[m]") of our help texts.
    rich_markup_mode=None,
    context_settings={"max_content_width": 110, "help_option_names": ["-h", "--help"]},
)



def _version(value: bool) -> None:
    if value:
        from crane_pin import __version__

        typer.echo(f"crane-pin {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """Dynamics, wind and anti-sway control of gantry and shipyard cranes."""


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
            where = f"{exc.filename}: " if exc.filename is not None else ""
            typer.echo(f"crane-pin: error: {where}{exc.strerror or exc}", err=True)
            raise typer.Exit(code=2) from None
        except MemoryError:
            typer.echo("crane-pin: error: out of memory (the model, run or design is too large "
                       "for this machine)", err=True)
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
        if key.strip() in out:
            typer.echo(f"crane-pin: error: {option} {key.strip()} given twice "
                       f"({out[key.strip()]!r} and {value.strip()!r})", err=True)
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


#: Image files matplotlib writes from the name alone.
IMAGE_SUFFIXES = (".png", ".svg", ".pdf")


def check_image_name(path: Path, option: str) -> None:
    """Refuse an image file name matplotlib cannot write (``--plot run.csv``) before any work.

    Raises
    ------
    OutputError
        ``"--plot <path>: ..."`` naming the suffixes that work.
    """
    from crane_pin.exceptions import OutputError

    if Path(path).suffix.lower() not in IMAGE_SUFFIXES:
        raise OutputError(f"{option} {path}: a plot is written as {', '.join(IMAGE_SUFFIXES)}; "
                          "give one of these names")


def echo(text: str) -> None:
    sys.stdout.write(text + "\n")
