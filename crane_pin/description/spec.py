"""Parametric crane description: the dataclasses a URDF is generated from.

A :class:`CraneSpec` describes a gantry crane the way a crane engineer would give it: travel axes
with their limits and friction, a rope of ``n_links`` rigid links, an optional hoist, and a hook
block with its wind area. It loads from YAML (:meth:`CraneSpec.from_yaml`) and is validated on
construction, so an impossible value is reported with the field that holds it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from crane_pin.description.reeving import ReevingSpec
from crane_pin.description.yamlio import read_yaml
from crane_pin.exceptions import DescriptionError

#: Most rope links of a spec (2 joints each: the URDF stays under its joint cap).
MAX_ROPE_LINKS = 60


def _check_positive(where: str, name: str, value: float, allow_zero: bool = False) -> None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise DescriptionError(f"{where}: field '{name}' must be a number, got {value!r}") from None
    ok = math.isfinite(number) and (number >= 0.0 if allow_zero else number > 0.0)
    if not ok:
        need = ">= 0" if allow_zero else "> 0"
        raise DescriptionError(f"{where}: field '{name}' must be finite and {need}, got {value!r}")


def _check_drive(where: str, drive: AxisSpec | HoistSpec) -> None:
    """The motor and friction fields every driven joint has."""
    _check_positive(where, "force_limit", drive.force_limit)
    _check_positive(where, "speed_limit", drive.speed_limit)
    _check_positive(where, "viscous", drive.viscous, allow_zero=True)
    _check_positive(where, "coulomb", drive.coulomb, allow_zero=True)


@dataclass
class AxisSpec:
    """A driven travel axis (gantry along x, trolley along y).

    Attributes
    ----------
    mass : float
        Moving mass of this axis alone [kg] (the gantry's mass excludes the trolley).
    lower, upper : float
        Travel limits [m].
    force_limit : float
        Motor force limit [N].
    speed_limit : float
        Travel speed limit [m/s].
    viscous : float
        Viscous friction coefficient [N·s/m] (URDF ``<dynamics damping>``).
    coulomb : float
        Coulomb friction force [N] (URDF ``<dynamics friction>``).
    """

    mass: float
    lower: float
    upper: float
    force_limit: float
    speed_limit: float
    viscous: float = 0.0
    coulomb: float = 0.0

    def validate(self, where: str) -> None:
        _check_positive(where, "mass", self.mass)
        _check_drive(where, self)
        finite = math.isfinite(self.lower) and math.isfinite(self.upper)
        if not (finite and self.lower < self.upper):
            raise DescriptionError(
                f"{where}: travel limits need lower < upper, got lower={self.lower!r}, "
                f"upper={self.upper!r}"
            )


@dataclass
class RopeSpec:
    """The rope, modelled as ``n_links`` rigid links hung by two revolute joints each.

    Attributes
    ----------
    length : float
        Rope length from the trolley sheave to the hook's centre of mass [m] (the initial length
        when there is a hoist).
    n_links : int
        Number of rigid links.
    mass_per_length : float
        Rope mass per metre [kg/m], spread over the links as uniform rods.
    diameter : float
        Rope diameter [m]; its wind area per link is ``diameter · link length``.
    drag_coefficient : float
        Drag coefficient of the rope cross-section [-] (about 1.2 for a stranded rope).
    pivot_damping : float
        Viscous damping of the two sway joints at the suspension point [N·m·s/rad] (the
        ``k·θ'`` term of the damped hook).
    internal_damping : float
        Viscous damping of the sway joints between rope links [N·m·s/rad] (rope bending
        losses; small, since a large value on light links makes the ODE stiff).
    swing_limit : float
        Mechanical swing limit of each sway joint [rad].
    """

    length: float
    n_links: int = 1
    mass_per_length: float = 0.0
    diameter: float = 0.0
    drag_coefficient: float = 1.2
    pivot_damping: float = 0.0
    internal_damping: float = 0.0
    swing_limit: float = 1.5

    def validate(self, where: str) -> None:
        _check_positive(where, "length", self.length)
        if not (isinstance(self.n_links, int) and 1 <= self.n_links <= MAX_ROPE_LINKS):
            raise DescriptionError(f"{where}: field 'n_links' must be an integer from 1 to "
                                   f"{MAX_ROPE_LINKS}, got {self.n_links!r} (memory grows faster "
                                   "than the link count: 100 links take 0.6 GB to load)")
        _check_positive(where, "mass_per_length", self.mass_per_length, allow_zero=True)
        if self.n_links > 1 and not self.mass_per_length > 0:
            # Massless links between sway joints leave their angles undetermined: the mass
            # matrix is singular (ABA returns NaN) once the joints outnumber the hook's DOF.
            raise DescriptionError(f"{where}: a rope of n_links={self.n_links} needs "
                                   f"mass_per_length > 0, got {self.mass_per_length!r}")
        _check_positive(where, "diameter", self.diameter, allow_zero=True)
        _check_positive(where, "drag_coefficient", self.drag_coefficient, allow_zero=True)
        _check_positive(where, "pivot_damping", self.pivot_damping, allow_zero=True)
        _check_positive(where, "internal_damping", self.internal_damping, allow_zero=True)
        _check_positive(where, "swing_limit", self.swing_limit)


@dataclass
class HoistSpec:
    """Hoist: the top rope link's length becomes a prismatic joint (positive pays rope out).

    Attributes
    ----------
    min_length, max_length : float
        Limits of the hoisted segment's length [m].
    force_limit : float
        Winch force limit along the rope [N].
    speed_limit : float
        Hoisting speed limit [m/s].
    viscous, coulomb : float
        Line friction [N·s/m] and [N].
    """

    min_length: float
    max_length: float
    force_limit: float
    speed_limit: float
    viscous: float = 0.0
    coulomb: float = 0.0

    def validate(self, where: str) -> None:
        _check_positive(where, "min_length", self.min_length)
        _check_drive(where, self)
        if not self.max_length > self.min_length:
            raise DescriptionError(f"{where}: need max_length > min_length, got "
                                   f"{self.max_length!r} <= {self.min_length!r}")


@dataclass
class HookSpec:
    """Hook block (with its load).

    Attributes
    ----------
    mass : float
        Hook block plus load mass [kg].
    size : tuple of float
        Block dimensions (x, y, z) [m], used for inertia and visuals.
    cda : float
        Drag coefficient times projected wind area ``C_D·A`` [m²].
    point_mass : bool
        Give the block no rotational inertia (the textbook point-mass pendulum).
    """

    mass: float
    size: tuple[float, float, float] = (1.0, 1.0, 1.0)
    cda: float = 0.0
    point_mass: bool = False

    def validate(self, where: str) -> None:
        _check_positive(where, "mass", self.mass)
        if len(self.size) != 3:
            raise DescriptionError(f"{where}: field 'size' needs 3 values, got {self.size!r}")
        for s in self.size:
            _check_positive(where, "size", s)
        _check_positive(where, "cda", self.cda, allow_zero=True)


@dataclass
class CraneSpec:
    """Whole-crane description; :func:`crane_pin.description.to_urdf` turns it into URDF.

    Attributes
    ----------
    name : str
        Crane (and URDF robot) name.
    height : float
        Height of the rope's suspension point on the trolley above the rails [m].
    gantry, trolley : AxisSpec
        Gantry travel along x and trolley travel along y.
    rope : RopeSpec
    hook : HookSpec
    hoist : HoistSpec or None
    span : float
        Distance between the gantry legs [m] (visuals; the trolley limits are the travel).
    ropes : ReevingSpec or None
        Multi-rope reeving of the block (:mod:`crane_pin.description.reeving`); ``None`` is one
        rope. With more than one rope, ``rope`` describes each rope (``length`` is the depth of
        the block's centre of mass below the sheaves, ``pivot_damping`` the total over all
        ropes) and ``hook.size`` sets where the ropes attach.
    """

    name: str
    height: float
    gantry: AxisSpec
    trolley: AxisSpec
    rope: RopeSpec
    hook: HookSpec
    hoist: HoistSpec | None = None
    span: float = 0.0
    ropes: ReevingSpec | None = None
    source: str = field(default="<spec>", repr=False, compare=False)

    def __post_init__(self) -> None:
        self.hook.size = tuple(float(s) for s in self.hook.size)  # type: ignore[assignment]
        self.validate()

    def validate(self) -> None:
        where = f"{self.source} ({self.name})"
        _check_positive(where, "height", self.height)
        self.gantry.validate(f"{where} gantry")
        self.trolley.validate(f"{where} trolley")
        self.rope.validate(f"{where} rope")
        self.hook.validate(f"{where} hook")
        if self.hoist is not None:
            self.hoist.validate(f"{where} hoist")
            first = self.rope.length / self.rope.n_links
            if not self.hoist.min_length <= first <= self.hoist.max_length:
                raise DescriptionError(
                    f"{where} hoist: initial hoisted segment length {first!r} m lies outside "
                    f"[{self.hoist.min_length}, {self.hoist.max_length}]"
                )
        if self.ropes is not None:
            self._validate_ropes(where)
        if self.rope.length >= self.height:
            raise DescriptionError(f"{where}: rope length {self.rope.length!r} m must be less "
                                   f"than the suspension height {self.height!r} m")

    def _validate_ropes(self, where: str) -> None:
        self.ropes.validate(f"{where} ropes")
        if not self.ropes.multi:
            return
        if self.hoist is not None or self.rope.n_links != 1:
            raise DescriptionError(f"{where} ropes: {self.ropes.count} ropes need rope.n_links = 1"
                                   " and no hoist (each rope is one link between ball joints)")
        sx, sy, sz = self.hook.size
        bx, by = self.ropes.block_spread
        if bx > sx or by > sy:
            raise DescriptionError(f"{where} ropes: block_spread {list(self.ropes.block_spread)} "
                                   f"m does not fit on the block (size {list(self.hook.size)})")
        if self.rope.length <= sz / 2:
            raise DescriptionError(f"{where} ropes: rope length {self.rope.length} m must exceed "
                                   f"half the block height {sz / 2} m")

    # -- YAML round trip -------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> CraneSpec:
        """Build a spec from nested dictionaries (as read from YAML)."""
        if not isinstance(data, dict):
            raise DescriptionError(f"{source}: a crane spec must be a mapping, got "
                                   f"{type(data).__name__}")
        sections = {"gantry": AxisSpec, "trolley": AxisSpec, "rope": RopeSpec, "hook": HookSpec,
                    "hoist": HoistSpec, "ropes": ReevingSpec}
        known = {f.name for f in dataclasses.fields(cls)} - {"source"}
        unknown = set(data) - known
        if unknown:
            raise DescriptionError(f"{source}: unknown field(s) {sorted(unknown)}; "
                                   f"known: {sorted(known)}")
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key in sections and value is not None:
                kwargs[key] = _section(sections[key], value, f"{source} {key}")
            else:
                kwargs[key] = value
        missing = [f.name for f in dataclasses.fields(cls)
                   if f.default is dataclasses.MISSING and f.name not in kwargs]
        if missing:
            raise DescriptionError(f"{source}: missing field(s) {missing}")
        _typed(cls, {k: v for k, v in kwargs.items() if k not in sections}, source)
        return cls(**kwargs, source=source)

    @classmethod
    def from_yaml(cls, path: str | Path) -> CraneSpec:
        """Load a spec from a YAML file; errors name the file and the field."""
        return cls.from_dict(read_yaml(path, DescriptionError, "crane spec"), source=str(path))

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data.pop("source")
        data["hook"]["size"] = list(self.hook.size)
        if self.ropes is None:
            data.pop("ropes")
        else:
            data["ropes"] = {k: list(v) if isinstance(v, tuple) else v
                             for k, v in data["ropes"].items()}
        return data

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)


def _typed(kind: type, values: dict[str, Any], where: str) -> None:
    """Check each value against its field's annotation before the dataclass is built, so text
    where a number goes (``size: big``) or a string boolean (``'no'``, which Python reads as
    true) is named instead of crashing or being misread."""
    for f in dataclasses.fields(kind):
        if f.name not in values or values[f.name] is None and f.default is None:
            continue
        value, annotation = values[f.name], str(f.type)
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if annotation == "bool" and not isinstance(value, bool):
            raise DescriptionError(f"{where}: field '{f.name}' must be true or false, got "
                                   f"{value!r}")
        if annotation == "int" and not (number and isinstance(value, int)):
            raise DescriptionError(f"{where}: field '{f.name}' must be an integer, got {value!r}")
        if annotation == "float" and not number:
            raise DescriptionError(f"{where}: field '{f.name}' must be a number, got {value!r}")
        if annotation == "str" and not isinstance(value, str):
            raise DescriptionError(f"{where}: field '{f.name}' must be text, got {value!r}")
        if annotation.startswith("tuple[float"):
            count = annotation.count("float")
            ok = (isinstance(value, (list, tuple)) and len(value) == count
                  and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
            if not ok:
                raise DescriptionError(f"{where}: field '{f.name}' must be a list of {count} "
                                       f"numbers, got {value!r}")


def _section(kind: type, value: Any, where: str) -> Any:
    if not isinstance(value, dict):
        raise DescriptionError(f"{where}: must be a mapping, got {value!r}")
    names = {f.name for f in dataclasses.fields(kind)}
    unknown = set(value) - names
    if unknown:
        raise DescriptionError(f"{where}: unknown field(s) {sorted(unknown)}; known: "
                               f"{sorted(names)}")
    _typed(kind, value, where)
    try:
        return kind(**value)
    except TypeError as exc:
        raise DescriptionError(f"{where}: {exc}") from exc
