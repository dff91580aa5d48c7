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
- ``controller``: ``none`` (zero motor force), a name given to ``mpc.make_controller`` (``lqr``,
  ``mpc``, ``mpc-nopreview``, ``shaper``, ``trapezoid``), or ``module:function`` for a factory
  ``function(crane, target=..., forecast=..., params=...)`` importable on every worker.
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

``mpc`` is imported inside the task, only when a controller other than ``none`` is asked for:
the physics core never imports it at module import time. Cranes and fast simulators are cached
per worker process, keyed by the parameters that define them.
"""

from __future__ import annotations

import functools
import importlib
import json
import math
import os
import time
import traceback
from collections.abc import Callable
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

ControllerFactory = Callable[..., Any]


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


def _mpc_factory(name: str) -> ControllerFactory:
    # imported at run time: the physics core must not import mpc at module import time
    try:
        mpc = importlib.import_module("mpc")
        make = getattr(mpc, "make_controller", None) or importlib.import_module(
            "mpc.baselines").make_controller
    except (ImportError, AttributeError) as exc:
        raise SweepError(f"controller {name!r} needs mpc.make_controller ({exc}); only "
                         "controller 'none' is available") from exc

    def factory(crane: Crane, target: np.ndarray, forecast: str | None,
                params: dict[str, Any]) -> Any:
        kw = {} if forecast is None else {"forecast": forecast}
        return make(name, crane, target, **kw)

    return factory


def _import_factory(path: str) -> ControllerFactory:
    module, _, attr = path.partition(":")
    try:
        factory = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise SweepError(f"controller {path!r}: cannot import {attr!r} from {module!r} "
                         f"({exc})") from None
    return lambda crane, target, forecast, params: factory(crane, target=target,
                                                            forecast=forecast, params=params)


def controller_factory(name: str) -> ControllerFactory | None:
    """``factory(crane, target, forecast, params) -> controller`` for a controller name, or
    ``None`` for ``none`` (zero motor force). See the module docstring for the names."""
    if name in _OPEN_LOOP:
        return None
    if ":" in name:
        return _import_factory(name)
    return _mpc_factory(name)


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


def simulate_run(params: dict[str, Any]) -> Trajectory:
    """Build crane, wind and controller from the run parameters and simulate the run."""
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
    factory = controller_factory(name)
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


def run_task(params: dict[str, Any]) -> dict[str, Any]:
    """Run one sweep point; never raises for a failing run.

    Returns the results row: the parameters, ``status`` (``ok`` or ``error``), ``error`` (the
    exception type and message, empty when ok), ``wall_time_s`` [s] and the metrics of
    :func:`run_metrics`.
    """
    wall0 = time.perf_counter()
    row: dict[str, Any] = dict(params)
    try:
        traj = simulate_run(params)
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
