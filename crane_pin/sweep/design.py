"""The ``SWEEP.yaml`` file: fixed run parameters plus a grid or random design over any of them.

Schema (every key but one of ``grid``/``random`` is optional)::

    name: wind_envelope
    base:                       # parameters shared by every run (the design overrides them)
      crane: shipyard_gantry
      duration: 60.0
      wind: "kaimal:{wind_speed}:ti={ti}:seed={seed}"
      ti: 0.15
      controller: none
    grid:                       # full factorial design: every combination of the lists
      wind_speed: [2, 4, 6, 8]          # a list of values
      seed: {range: 10}                 # or {range: [start, stop(, step)]}: integers, stop excluded
      rope.length: {linspace: [15, 25, 3]}    # or evenly spaced floats, both ends included
    random:                     # alternatively n runs drawn from distributions
      n: 200
      seed: 0                           # of the draw (numpy default_rng)
      parameters:
        wind_speed: {uniform: [0, 20]}
        seed: {integers: [0, 1000]}     # low included, high excluded
        controller: {choice: [none, lqr]}
    envelope:                   # defaults for ``crane-pin envelope`` (optional)
      tolerance: 0.05
      weibull: {k: 2.0, c: 8.0}

The meaning of each run parameter is defined by :mod:`crane_pin.sweep.task`. Every run has a
stable id, the hash of its complete parameter set (:func:`run_id`), so a re-run of the same sweep
finds the runs already in its results file.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crane_pin.description.yamlio import read_yaml
from crane_pin.exceptions import SweepError

#: Column holding the run id in every results row.
RUN_ID = "run_id"
_TOP_KEYS = {"name", "base", "grid", "random", "envelope"}
#: Most runs a design may have: a million 0.1-s runs is a day on one core; larger designs are
#: refused with their size before anything is allocated.
MAX_RUNS = 10**6
_DISTRIBUTIONS = ("uniform", "integers", "choice", "loguniform")


def _scalar(value: Any, where: str) -> Any:
    """A YAML value usable as a run parameter (CSV cell): str, bool, int or finite float."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise SweepError(f"{where}: non-finite value {value!r}")
        return value
    if value is None:
        return "none"
    raise SweepError(f"{where}: a parameter value must be a number or a string, got {value!r}")


def _is_finite_number(value: Any) -> bool:
    """True for an int or float (not a bool) that is finite."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def run_id(params: dict[str, Any]) -> str:
    """Stable id of a run: the first 16 hex digits of SHA-256 of its parameters as sorted JSON.

    ``2`` and ``2.0`` are different values (and ids), as they format differently in a wind spec.
    """
    text = json.dumps(params, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _values(name: str, spec: Any, where: str) -> list[Any]:
    """The values of one grid axis (a list, ``{range: ...}`` or ``{linspace: [a, b, n]}``)."""
    where = f"{where} {name}"
    if isinstance(spec, list):
        if not spec:
            raise SweepError(f"{where}: empty list of values")
        return [_scalar(v, where) for v in spec]
    if isinstance(spec, dict) and len(spec) == 1:
        (kind, arg), = spec.items()
        if kind == "range":
            args = arg if isinstance(arg, list) else [arg]
            if not (1 <= len(args) <= 3 and all(isinstance(a, int) for a in args)):
                raise SweepError(f"{where}: range takes 1 to 3 integers, got {arg!r}")
            span = range(*args)
            if len(span) > MAX_RUNS:
                raise SweepError(f"{where}: range {arg!r} has {len(span):.3g} values; a sweep "
                                 f"has at most {MAX_RUNS:.0e} runs")
            values = list(span)
            if not values:
                raise SweepError(f"{where}: range {arg!r} is empty")
            return values
        if kind == "linspace":
            if not (isinstance(arg, list) and len(arg) == 3 and isinstance(arg[2], int)
                    and 1 <= arg[2] <= MAX_RUNS):
                raise SweepError(f"{where}: linspace takes [start, stop, count], got {arg!r}")
            if not all(_is_finite_number(a) for a in arg[:2]):
                raise SweepError(f"{where}: linspace start and stop must be finite numbers, "
                                 f"got {arg!r}")
            return [float(v) for v in np.linspace(float(arg[0]), float(arg[1]), arg[2])]
    if isinstance(spec, (str, int, float)):
        return [_scalar(spec, where)]
    raise SweepError(f"{where}: expected a list, {{range: ...}} or {{linspace: [a, b, n]}}, "
                     f"got {spec!r}")


def _envelope(section: Any, where: str) -> dict[str, Any]:
    """The ``envelope`` defaults: ``tolerance`` [rad] > 0, ``weibull`` {k > 0, c > 0 [m/s]}."""
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise SweepError(f"{where}: must be a mapping with tolerance and weibull, got "
                         f"{section!r}")
    unknown = set(section) - {"tolerance", "weibull"}
    if unknown:
        raise SweepError(f"{where}: unknown key(s) {sorted(unknown)}; known: tolerance, weibull")
    if "tolerance" in section and not (_is_finite_number(section["tolerance"])
                                       and section["tolerance"] > 0):
        raise SweepError(f"{where}.tolerance: expected a number > 0 [rad], got "
                         f"{section['tolerance']!r}")
    weibull = section.get("weibull")
    if weibull is not None:
        ok = (isinstance(weibull, dict) and set(weibull) == {"k", "c"}
              and all(_is_finite_number(v) and v > 0 for v in weibull.values()))
        if not ok:
            raise SweepError(f"{where}.weibull: expected {{k: SHAPE, c: SCALE [m/s]}}, both > 0, "
                             f"got {weibull!r}")
    return dict(section)


@dataclass(frozen=True)
class Distribution:
    """One random-design parameter: ``uniform``/``loguniform`` [low, high], ``integers`` [low,
    high) or ``choice`` [values]."""

    kind: str
    args: tuple[Any, ...]

    @classmethod
    def parse(cls, name: str, spec: Any, where: str) -> Distribution:
        where = f"{where} {name}"
        if not (isinstance(spec, dict) and len(spec) == 1):
            raise SweepError(f"{where}: expected one of {{{': ..., '.join(_DISTRIBUTIONS)}: ...}}, "
                             f"got {spec!r}")
        (kind, arg), = spec.items()
        if kind not in _DISTRIBUTIONS:
            raise SweepError(f"{where}: unknown distribution {kind!r}; expected one of "
                             f"{', '.join(_DISTRIBUTIONS)}")
        if not isinstance(arg, list) or not arg:
            raise SweepError(f"{where}: {kind} needs a list, got {arg!r}")
        if kind == "choice":
            return cls(kind, tuple(_scalar(v, where) for v in arg))
        if len(arg) != 2 or not all(isinstance(a, (int, float)) for a in arg) or arg[0] >= arg[1]:
            raise SweepError(f"{where}: {kind} needs [low, high] with low < high, got {arg!r}")
        if not all(_is_finite_number(a) for a in arg):
            raise SweepError(f"{where}: {kind} bounds must be finite numbers, got {arg!r}")
        if kind == "integers" and not all(isinstance(a, int) for a in arg):
            raise SweepError(f"{where}: integers needs integer bounds, got {arg!r}")
        if kind == "loguniform" and arg[0] <= 0:
            raise SweepError(f"{where}: loguniform needs low > 0, got {arg!r}")
        return cls(kind, tuple(arg))

    def draw(self, rng: np.random.Generator) -> Any:
        if self.kind == "uniform":
            return float(rng.uniform(*self.args))
        if self.kind == "loguniform":
            return float(np.exp(rng.uniform(math.log(self.args[0]), math.log(self.args[1]))))
        if self.kind == "integers":
            return int(rng.integers(*self.args))
        return self.args[int(rng.integers(len(self.args)))]


@dataclass
class SweepSpec:
    """A parsed sweep: ``base`` parameters and a grid or random design.

    Attributes
    ----------
    name : str
    base : dict
        Parameters of every run.
    grid : dict of list, optional
        Axis name → values (full factorial design).
    random : dict of Distribution, optional
        Parameter → distribution, drawn ``n`` times with ``numpy.random.default_rng(seed)``.
    n, seed : int
        Size and seed of a random design.
    envelope : dict
        Defaults for the envelope (``tolerance`` [rad], ``weibull`` {k, c [m/s]}).
    """

    name: str = "sweep"
    base: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] | None = None
    random: dict[str, Distribution] | None = None
    n: int = 0
    seed: int = 0
    envelope: dict[str, Any] = field(default_factory=dict)
    source: str = "<sweep>"

    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> SweepSpec:
        """Validate and build a spec from the YAML mapping; errors name ``source`` and the key."""
        if not isinstance(data, dict):
            raise SweepError(f"{source}: a sweep file must be a mapping, got {type(data).__name__}")
        unknown = set(data) - _TOP_KEYS
        if unknown:
            raise SweepError(f"{source}: unknown key(s) {sorted(unknown)}; known: "
                             f"{sorted(_TOP_KEYS)}")
        if ("grid" in data) == ("random" in data):
            raise SweepError(f"{source}: give exactly one of 'grid' or 'random'")
        base = data.get("base") or {}
        if not isinstance(base, dict):
            raise SweepError(f"{source} base: must be a mapping, got {base!r}")
        spec = cls(name=str(data.get("name", Path(source).stem)),
                   base={str(k): _scalar(v, f"{source} base.{k}") for k, v in base.items()},
                   envelope=_envelope(data.get("envelope"), f"{source} envelope"), source=source)
        if "grid" in data:
            grid = data["grid"]
            if not isinstance(grid, dict) or not grid:
                raise SweepError(f"{source} grid: must be a non-empty mapping of parameter: values")
            spec.grid = {str(k): _values(str(k), v, f"{source} grid") for k, v in grid.items()}
            size = math.prod(len(v) for v in spec.grid.values())
            if size > MAX_RUNS:
                raise SweepError(f"{source} grid: {size:.3g} runs "
                                 f"({' x '.join(str(len(v)) for v in spec.grid.values())}); a "
                                 f"sweep has at most {MAX_RUNS:.0e}")
        else:
            rnd = data["random"]
            if not isinstance(rnd, dict) or set(rnd) - {"n", "seed", "parameters"}:
                raise SweepError(f"{source} random: expected keys n, seed, parameters; got {rnd!r}")
            n, seed = rnd.get("n"), rnd.get("seed", 0)
            if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_RUNS:
                raise SweepError(f"{source} random.n: expected an integer from 1 to "
                                 f"{MAX_RUNS:.0e}, got {n!r}")
            if not isinstance(seed, int):
                raise SweepError(f"{source} random.seed: expected an integer, got {seed!r}")
            params = rnd.get("parameters")
            if not isinstance(params, dict) or not params:
                raise SweepError(f"{source} random.parameters: must be a non-empty mapping")
            spec.random = {str(k): Distribution.parse(str(k), v, f"{source} random.parameters")
                           for k, v in params.items()}
            spec.n, spec.seed = n, seed
        return spec

    @classmethod
    def from_yaml(cls, path: str | Path) -> SweepSpec:
        return cls.from_dict(read_yaml(path, SweepError, "sweep file"), source=str(path))

    @property
    def varied(self) -> list[str]:
        """Names of the parameters the design varies."""
        return list(self.grid or self.random or {})

    def runs(self) -> list[dict[str, Any]]:
        """Every run's complete parameters (``base`` overridden by the design) with its
        ``run_id``, in design order (grid: last axis fastest), repeated points once."""
        if self.grid is not None:
            names = list(self.grid)
            points = [dict(zip(names, combo, strict=True))
                      for combo in itertools.product(*self.grid.values())]
        else:
            rng = np.random.default_rng(self.seed)
            points = [{k: d.draw(rng) for k, d in self.random.items()} for _ in range(self.n)]
        runs: dict[str, dict[str, Any]] = {}
        for point in points:
            params = {**self.base, **point}
            rid = run_id(params)
            runs.setdefault(rid, {RUN_ID: rid, **params})  # a repeated point is one run
        return list(runs.values())

    def __repr__(self) -> str:
        size = (math.prod(len(v) for v in self.grid.values()) if self.grid is not None
                else self.n)
        kind = "grid" if self.grid is not None else "random"
        return f"SweepSpec({self.name!r}, {kind}, runs={size}, varied={self.varied})"
