"""One run of a sweep: parameters in, one results row out (:func:`run_task`).

Run parameters (every other parameter is free, e.g. ``wind_speed`` or ``seed``, and only fills
the wind template):

- ``crane``: shipped crane name or URDF path (default ``shipyard_gantry``); ``role.ROLE``:
  the URDF name of a role (``role.gantry: rail_travel``, as ``--role`` on the command line);
  ``package_dir``: folder(s) searched for ``package://`` meshes (a list, or one string with
  ``os.pathsep`` between folders), as ``--package-dir``.
- ``SECTION.FIELD`` with SECTION one of gantry, trolley, rope, hook, hoist, or ``spec.FIELD``
  for a top-level field (height, span): overrides of a shipped crane's spec, e.g.
  ``rope.length: 20``, ``rope.n_links: 4``, ``hook.mass: 15000`` (the rope configuration and
  payload axes of a sweep).
- ``q0.JOINT``, ``v0.JOINT``: initial joint position / velocity.
- ``duration`` [s] (default 60), ``dt`` [s] (default from the crane), ``control_dt`` [s].
- ``wind``: wind spec template (:func:`crane_pin.wind.parse_wind_spec`), formatted with all run
  parameters by ``str.format``, e.g. ``kaimal:{wind_speed}:ti={ti}:seed={seed}``; default still air.
- ``controller``: ``none`` (zero motor force), a name given to the ``make_controller`` the caller
  passes (the CLI passes ``mpc.make_controller``: ``lqr``, ``mpc``, ``mpc-nopreview``,
  ``shaper``, ``trapezoid``), or a plug-in declared as an entry point of the group
  ``crane_pin.controllers``: a factory ``f(crane, target=..., forecast=..., params=...)``
  installed on every worker. A sweep file cannot name a module to import (``module:function``).
- ``target_x``, ``target_y`` [m]: the hook target in the world frame (default: where the hook
  starts, i.e. hold the load in the wind); ``forecast``: the wind forecaster of the controller
  (``perfect``, ``persistence``, ...; default the controller's).
- ``engine``: ``pinocchio`` (default, :func:`crane_pin.simulation.simulate`) or ``fast`` (the
  compiled twin, :class:`crane_pin.sweep.fastpath.FastSimulator`; open loop only).
- ``metrics_after`` [s]: start of the "after arrival" window of the residual metrics when the
  hook never arrives (default: the last quarter of the run).

The metrics are those of :func:`crane_pin.simulation.metrics.closed_loop_stats` for every
controller (``none`` included, so rows compare): ``sway_peak_rad`` is the peak sway about the
quasi-static drag angle, ``sway_raw_peak_rad`` the peak raw rope angle.

The physics core never imports ``mpc``: the controller factory is passed in (as
:func:`crane_pin.studies.ropes.rope_study` takes one). Cranes and fast simulators are cached
per worker process, keyed by the parameters that define them.
"""

from __future__ import annotations

import difflib
import functools
import json
import math
import os
import string
import time
import traceback
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Any

import numpy as np

from crane_pin.description.shipped import shipped_crane_names, shipped_spec
from crane_pin.description.spec import CraneSpec
from crane_pin.description.urdf_writer import to_urdf
from crane_pin.exceptions import SweepError
from crane_pin.model.crane import Crane
from crane_pin.model.load import load, load_urdf_string
from crane_pin.simulation.metrics import closed_loop_stats
from crane_pin.simulation.simulate import initial_state, simulate
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.sweep.design import RUN_ID
from crane_pin.sweep.fastpath import FastSimulator
from crane_pin.wind.base import WindField
from crane_pin.wind.spec import parse_wind_spec

#: Spec sections a dotted parameter may override.
SPEC_SECTIONS = ("gantry", "trolley", "rope", "hook", "hoist")
#: Columns every results row has besides its parameters and metrics.
STATUS, ERROR, WALL = "status", "error", "wall_time_s"
_DEFAULT_CRANE = "shipyard_gantry"
_DEFAULT_DURATION = 60.0
_OPEN_LOOP = ("none", "zero", "")

#: ``factory(crane, target, forecast, params) -> controller``.
ControllerFactory = Callable[..., Any]
#: ``make_controller(name, crane, target, forecast=...) -> controller``, e.g.
#: :func:`mpc.make_controller`.
MakeController = Callable[..., Any]


def _prefixed(params: dict[str, Any], prefix: str) -> dict[str, Any]:
    return {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix)}


def spec_overrides(params: dict[str, Any]) -> dict[str, Any]:
    """The crane-spec overrides among the run parameters, ``{"rope.length": 20, ...}``."""
    out = {k: v for k, v in params.items() if k.partition(".")[0] in SPEC_SECTIONS}
    out.update({k: v for k, v in params.items() if k.startswith("spec.")})
    return out


@functools.lru_cache(maxsize=32)
def _crane(name: str, overrides_json: str, roles_json: str = "{}",
           package_dirs: tuple[str, ...] = ()) -> Crane:
    overrides = json.loads(overrides_json)
    roles = json.loads(roles_json) or None
    if not overrides:
        return load(name, roles=roles, package_dirs=package_dirs)
    if name not in shipped_crane_names():
        raise SweepError(f"crane {name!r}: spec overrides {sorted(overrides)} need a shipped "
                         f"crane ({', '.join(shipped_crane_names())})")
    data = shipped_spec(name).to_dict()
    for key, value in overrides.items():
        section, _, fld = key.partition(".")
        target = data if section == "spec" else data.get(section)
        if not isinstance(target, dict) or fld not in target:
            raise SweepError(f"parameter {key!r}: crane {name!r} has no spec field {fld!r} in "
                             f"{section!r}")
        target[fld] = value
    spec = CraneSpec.from_dict(data, source=f"sweep parameters {overrides}")
    return load_urdf_string(to_urdf(spec), f"shipped:{name}+{overrides_json}", roles=roles,
                            package_dirs=package_dirs)


def build_crane(params: dict[str, Any]) -> Crane:
    """The run's crane (cached per process by name, spec overrides, roles and package dirs)."""
    name = str(params.get("crane", _DEFAULT_CRANE))
    roles = {k: str(v) for k, v in _prefixed(params, "role.").items()}
    dirs = params.get("package_dir") or ()
    if isinstance(dirs, str):
        dirs = [d for d in dirs.split(os.pathsep) if d]
    return _crane(name, json.dumps(spec_overrides(params), sort_keys=True),
                  json.dumps(roles, sort_keys=True), tuple(str(d) for d in dirs))


@functools.lru_cache(maxsize=8)
def _fast_simulator(crane: Crane, dt: float | None) -> FastSimulator:
    return FastSimulator(crane, dt=dt)


def build_wind(params: dict[str, Any]) -> WindField | None:
    """The run's wind field: the ``wind`` template filled with the run parameters, or None."""
    template = params.get("wind")
    if template in (None, "", "none"):
        return None
    try:
        spec = str(template).format(**params)
    except KeyError as exc:
        raise SweepError(f"wind template {template!r}: no run parameter {exc.args[0]!r} "
                         f"(parameters: {', '.join(sorted(params))})") from None
    except (IndexError, ValueError) as exc:
        raise SweepError(f"wind template {template!r}: {exc}") from None
    return parse_wind_spec(spec)


#: Entry-point group of controller plug-ins: ``NAME = "package.module:factory"`` with
#: ``factory(crane, target=..., forecast=..., params=...) -> controller``.
PLUGIN_GROUP = "crane_pin.controllers"


def controller_plugins() -> dict[str, Any]:
    """Controller plug-ins declared as entry points of :data:`PLUGIN_GROUP` (name → entry point)."""
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=PLUGIN_GROUP)}


def controller_factory(name: str, make_controller: MakeController | None = None,
                       ) -> ControllerFactory | None:
    """``factory(crane, target, forecast, params) -> controller`` for a controller name, or
    ``None`` for ``none`` (zero motor force).

    Parameters
    ----------
    name : str
        ``none``, a plug-in of :data:`PLUGIN_GROUP`, or a name ``make_controller`` knows.
    make_controller : callable, optional
        ``make_controller(name, crane, target, forecast=...)``, e.g. :func:`mpc.make_controller`,
        which the CLI passes: the physics core does not import :mod:`mpc` (nor, from a sweep
        file, any module it names: ``module:function`` is refused).
    """
    if name in _OPEN_LOOP:
        return None
    if ":" in name:
        raise SweepError(f"controller {name!r}: a sweep file cannot name a module to import; use "
                         "a registered controller or a plug-in declared under the entry-point "
                         f"group {PLUGIN_GROUP!r}")
    plugins = controller_plugins()
    if name in plugins:
        factory = plugins[name].load()
        return lambda crane, target, forecast, params: factory(crane, target=target,
                                                                forecast=forecast, params=params)
    if make_controller is None:
        raise SweepError(f"controller {name!r} needs a controller factory (crane-pin sweep "
                         "passes mpc.make_controller); only 'none' runs without one")

    def factory(crane: Crane, target: np.ndarray, forecast: str | None,
                params: dict[str, Any]) -> Any:
        kw = {} if forecast is None else {"forecast": forecast}
        return make_controller(name, crane, target, **kw)

    return factory


#: Parameters :func:`simulate_run` reads (besides ``q0.*``, ``v0.*`` and spec overrides).
RUN_PARAMETERS = ("crane", "package_dir", "duration", "dt", "control_dt", "wind", "controller",
                  "target_x", "target_y", "forecast", "engine", "metrics_after")


def _template_names(template: Any) -> set[str]:
    try:
        return {f for _, f, _, _ in string.Formatter().parse(str(template)) if f}
    except ValueError:  # a malformed template fails its runs with the parser's message
        return set()


def check_runs(runs: list[dict[str, Any]], controllers: Collection[str] | None = None) -> None:
    """Check a design before its first run, so a misspelt name does not cost a whole sweep.

    Every parameter must be one :func:`simulate_run` reads (:data:`RUN_PARAMETERS`, ``role.*``),
    ``q0.JOINT``
    / ``v0.JOINT`` of a joint of the run's crane, a spec field of the run's (shipped) crane, or a
    name the run's wind template uses; every controller must be ``none``, a plug-in, or one of
    ``controllers`` (when given).

    Raises
    ------
    SweepError
        Naming the parameter and the nearest known name.
    """
    cranes: dict[str, set[str]] = {}
    for params in runs:
        cranes.setdefault(str(params.get("crane", _DEFAULT_CRANE)), set()).update(params)
    templates = {params.get("wind") for params in runs}
    used = set().union(*(_template_names(t) for t in templates))
    for crane, names in cranes.items():
        spec = shipped_spec(crane).to_dict() if crane in shipped_crane_names() else None
        joints: list[str] | None = None
        known = set(RUN_PARAMETERS) | used | {RUN_ID}
        if spec is not None:
            known |= {f"{section}.{k}" for section in SPEC_SECTIONS
                      if isinstance(spec.get(section), dict) for k in spec[section]}
            known |= {f"spec.{k}" for k, v in spec.items() if not isinstance(v, dict)}
        for name in sorted(names - known):
            if name.startswith("role."):  # checked when the crane loads
                continue
            if name.startswith(("q0.", "v0.")):
                if joints is None:
                    joints = list(build_crane({"crane": crane}).model.names)[1:]
                if name[3:] in joints:
                    continue
                near = difflib.get_close_matches(name[3:], joints, n=1)
                hint = f"; did you mean {name[:3]}{near[0]!r}" if near else ""
                raise SweepError(f"parameter {name!r}: crane {crane!r} has no joint "
                                 f"{name[3:]!r}{hint}")
            if name.partition(".")[0] in SPEC_SECTIONS + ("spec",) and spec is None:
                raise SweepError(f"parameter {name!r}: spec overrides need a shipped crane "
                                 f"({', '.join(shipped_crane_names())}), not {crane!r}")
            near = difflib.get_close_matches(name, sorted(known), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise SweepError(f"parameter {name!r} is neither a run parameter nor a spec field of "
                             f"{crane!r} nor used by the wind template{hint}")
    plugins = None
    for name in sorted({str(params.get("controller", "none")) for params in runs}):
        if name in _OPEN_LOOP or (controllers is not None and name in controllers):
            continue
        plugins = controller_plugins() if plugins is None else plugins
        if name in plugins:
            continue
        if ":" in name:
            controller_factory(name)  # raises: a sweep file cannot name a module
        if controllers is not None:
            raise SweepError(f"controller {name!r}: unknown; choose one of "
                             f"{', '.join(sorted(set(controllers) | set(plugins)))}")


def _number(params: dict[str, Any], key: str, default: float | None) -> float | None:
    value = params.get(key, default)
    if value is None or value == "none":
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise SweepError(f"parameter {key!r}: expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise SweepError(f"parameter {key!r}: expected a finite number, got {value!r}")
    return x


def simulate_run(params: dict[str, Any],
                 make_controller: MakeController | None = None) -> Trajectory:
    """Build crane, wind and controller from the run parameters and simulate the run
    (``make_controller`` as in :func:`controller_factory`)."""
    crane = build_crane(params)
    wind = build_wind(params)
    duration = _number(params, "duration", _DEFAULT_DURATION)
    dt = _number(params, "dt", None)
    q0, v0 = _prefixed(params, "q0."), _prefixed(params, "v0.")
    name = str(params.get("controller", "none"))
    engine = str(params.get("engine", "pinocchio"))
    if engine == "fast":
        if name not in _OPEN_LOOP:
            raise SweepError(f"engine 'fast' runs open loop only; controller {name!r} needs "
                             "engine 'pinocchio'")
        return _fast_simulator(crane, dt).simulate(wind, duration, q0=q0 or None, v0=v0 or None)
    if engine != "pinocchio":
        raise SweepError(f"parameter 'engine': expected 'pinocchio' or 'fast', got {engine!r}")
    factory = controller_factory(name, make_controller)
    controller = None
    if factory is not None:
        forecast = params.get("forecast")
        controller = factory(crane, hook_target(crane, params), forecast, params)
    return simulate(crane, controller, wind, duration=duration, dt=dt, q0=q0 or None,
                    v0=v0 or None, control_dt=_number(params, "control_dt", None))


def hook_target(crane: Crane, params: dict[str, Any]) -> np.ndarray:
    """Hook target ``(target_x, target_y)`` [m]; each defaults to the hook's start position."""
    q0, _ = initial_state(crane, _prefixed(params, "q0.") or None, None)
    start = crane.hook_position(q0)
    return np.array([_number(params, "target_x", start[0]), _number(params, "target_y", start[1])])


def run_metrics(traj: Trajectory, params: dict[str, Any]) -> dict[str, float]:
    """The row's metrics: :func:`closed_loop_stats` flattened (``solve_time_ms_p99``,
    ``violations_speed``, ...; a never-arriving hook has ``arrival_time_s`` NaN), the peak
    horizontal hook excursion from its start [m] and the run's real-time factor."""
    crane = build_crane(params)
    stats = closed_loop_stats(traj, crane, hook_target(crane, params),
                              settle_from=_number(params, "metrics_after", None))
    out: dict[str, float] = {}
    for key, value in stats.items():
        if isinstance(value, dict):
            out.update({f"{key}_{k}": float(v) for k, v in value.items()})
        elif key != "controller":  # the parameter column already names it
            out[key] = math.nan if value is None else float(value)
    offset = traj.hook[:, :2] - traj.hook[0, :2]
    out["hook_excursion_m"] = float(np.max(np.hypot(offset[:, 0], offset[:, 1])))
    out["real_time_factor"] = float(traj.info.get("real_time_factor", math.nan))
    return out


def run_task(params: dict[str, Any],
             make_controller: MakeController | None = None) -> dict[str, Any]:
    """Run one sweep point; never raises for a failing run (``make_controller`` as in
    :func:`controller_factory`).

    Returns the results row: the parameters, ``status`` (``ok`` or ``error``), ``error`` (the
    exception type and message, empty when ok), ``wall_time_s`` [s] and the metrics of
    :func:`run_metrics`.
    """
    wall0 = time.perf_counter()
    row: dict[str, Any] = dict(params)
    try:
        traj = simulate_run(params, make_controller)
        metrics = run_metrics(traj, params)
    except Exception as exc:  # noqa: BLE001 -- a failed run is a result, not a crash of the sweep
        where = traceback.extract_tb(exc.__traceback__)[-1]
        origin = f"{Path(where.filename).name}:{where.lineno}"
        row.update({STATUS: "error", ERROR: f"{type(exc).__name__}: {exc} [{origin}]"})
    else:
        row.update({STATUS: "ok", ERROR: "", **metrics})
    row[WALL] = time.perf_counter() - wall0
    row.setdefault(RUN_ID, "")
    return row
