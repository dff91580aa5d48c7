"""MPC settings from a YAML file (``crane-pin simulate --mpc-config FILE.yaml``).

Every key is optional; a missing key keeps the :class:`~mpc.crane.controller.CraneMPC` default::

    horizon: 40                  # shooting intervals N
    control_period: 0.1          # interval = control period [s]
    deadline_ms: 50              # solve deadline [ms] (default half the control period)
    model: auto                  # prediction model: auto | twin | pendulum
    solver: sqp-rti              # sqp-rti | sqp | ipopt | fatrop
    move_blocking: auto          # auto | none | [1, 1, 2, 4, ...] intervals per held QP input
    weights:                     # factors on the default cost terms (mpc.crane.controller.WEIGHTS)
      hook: 1.0
      sway: 8.0
    constraints:
      sway_limit: 0.08           # soft bound on |θ − θ_qs| [rad]
      speed_margin: 0.98         # fraction of the URDF speed limits used as the hard bound

:func:`load_mpc_config` checks every field and raises :class:`ControllerError` naming the file,
the field and the value.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from crane_pin.description.yamlio import read_yaml
from crane_pin.exceptions import ControllerError
from mpc.crane.controller import MODEL_CHOICES, WEIGHTS
from mpc.nmpc.controller import SOLVERS

#: Top-level keys of the file.
KEYS = ("horizon", "control_period", "deadline_ms", "model", "solver", "move_blocking", "weights",
        "constraints")
#: Keys of ``constraints``.
CONSTRAINTS = ("sway_limit", "speed_margin")


def _number(path: Path | str, field: str, value: Any, *, low: float, high: float = math.inf,
            integer: bool = False, low_open: bool = True) -> float | int:
    """``value`` as a number in ``(low, high]`` (``[low, high]`` if not ``low_open``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ControllerError(f"{path}: field '{field}' must be a number, got {value!r}")
    if integer and int(value) != value:
        raise ControllerError(f"{path}: field '{field}' must be an integer, got {value!r}")
    ok = (value > low if low_open else value >= low) and value <= high and not math.isnan(value)
    if not ok:
        lo = "(" if low_open else "["
        raise ControllerError(f"{path}: field '{field}' must lie in {lo}{low:g}, {high:g}], "
                              f"got {value!r}")
    return int(value) if integer else float(value)


def _choice(path: Path | str, field: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ControllerError(f"{path}: field '{field}' must be one of {', '.join(choices)}, "
                              f"got {value!r}")
    return str(value)


def _mapping(path: Path, field: str, value: Any, allowed: tuple[str, ...]) -> dict:
    if not isinstance(value, dict):
        raise ControllerError(f"{path}: field '{field}' must be a mapping, got {value!r}")
    unknown = sorted(str(k) for k in value if k not in allowed)
    if unknown:
        raise ControllerError(f"{path}: unknown field(s) {unknown} in '{field}'; expected "
                              f"{', '.join(allowed)}")
    return value


def load_mpc_config(path: str | Path) -> dict:
    """``CraneMPC`` keyword arguments from the YAML file ``path`` (see the module docstring).

    Returns
    -------
    dict
        With any of ``N``, ``dt``, ``max_wall_ms``, ``model``, ``solver``, ``weights``,
        ``sway_limit``, ``speed_margin``, ``nmpc_options`` (``{"move_blocking": ...}``).

    Raises
    ------
    ControllerError
        If the file cannot be read, is not a mapping, or a field is unknown or out of range.
    """
    path = Path(path)
    data = read_yaml(path, ControllerError, "MPC config")
    if data is None:
        return {}
    raw = _mapping(path, "(top level)", data, KEYS)
    out: dict[str, Any] = {}
    if "horizon" in raw:
        out["N"] = _number(path, "horizon", raw["horizon"], low=1, high=1000, integer=True,
                           low_open=False)
    if "control_period" in raw:
        out["dt"] = _number(path, "control_period", raw["control_period"], low=0.0, high=10.0)
    if "deadline_ms" in raw:
        out["max_wall_ms"] = _number(path, "deadline_ms", raw["deadline_ms"], low=0.0)
    if "model" in raw:
        out["model"] = _choice(path, "model", raw["model"], MODEL_CHOICES)
    if "solver" in raw:
        out["solver"] = _choice(path, "solver", raw["solver"], SOLVERS)
    if "move_blocking" in raw:
        # NMPC(move_blocking=...): "none" gives the unblocked path (general-sparse qrqp for a
        # 3-D crane); the block lengths must sum to the horizon (checked by the NMPC)
        mb = raw["move_blocking"]
        if isinstance(mb, list):
            if not mb or not all(isinstance(b, int) and not isinstance(b, bool) and b >= 1
                                 for b in mb):
                raise ControllerError(f"{path}: field 'move_blocking' must be auto, none or a "
                                      f"list of positive integers, got {mb!r}")
            mb = tuple(mb)
        else:
            mb = _choice(path, "move_blocking", "none" if mb is None else mb, ("auto", "none"))
        out["nmpc_options"] = {"move_blocking": mb}
    if "weights" in raw:
        weights = _mapping(path, "weights", raw["weights"], tuple(WEIGHTS))
        out["weights"] = {k: _number(path, f"weights.{k}", v, low=0.0, low_open=False)
                          for k, v in weights.items()}
    if "constraints" in raw:
        cons = _mapping(path, "constraints", raw["constraints"], CONSTRAINTS)
        if "sway_limit" in cons:
            out["sway_limit"] = _number(path, "constraints.sway_limit", cons["sway_limit"],
                                        low=0.0, high=math.pi / 2)
        if "speed_margin" in cons:
            out["speed_margin"] = _number(path, "constraints.speed_margin",
                                          cons["speed_margin"], low=0.0, high=1.0)
    return out


def mpc_options(config: str | Path | None = None, model: str | None = None,
                solver: str | None = None, horizon: int | None = None) -> dict:
    """``CraneMPC`` keyword arguments from ``--mpc-config`` and the flags that override it
    (``--mpc-model``, ``--solver``, ``--horizon``), each checked with a message naming the flag.
    """
    out = load_mpc_config(config) if config is not None else {}
    if model is not None:
        out["model"] = _choice("command line", "--mpc-model", model, MODEL_CHOICES)
    if solver is not None:
        out["solver"] = _choice("command line", "--solver", solver, SOLVERS)
    if horizon is not None:
        out["N"] = _number("command line", "--horizon", horizon, low=1, high=1000, integer=True,
                           low_open=False)
    blocks = out.get("nmpc_options", {}).get("move_blocking")
    if isinstance(blocks, tuple):
        import inspect

        from mpc.crane.controller import CraneMPC  # here: the controller imports this module

        N = out.get("N", inspect.signature(CraneMPC).parameters["N"].default)
        if sum(blocks) != N:
            where = ("--horizon" if horizon is not None else "field 'horizon'" if "N" in out
                     else "the default horizon")
            raise ControllerError(f"{config}: field 'move_blocking' {list(blocks)} holds "
                                  f"{sum(blocks)} intervals, but {where} is N = {N}: the block "
                                  "lengths must sum to N")
    return out
