"""How the simulator reads a wind field: once per time for all points when it is uniform; and
whether a spatial field's memory fits the run before it starts."""

from __future__ import annotations

import math
import weakref

import numpy as np
import pinocchio as pin

from crane_pin.exceptions import WindSpecError
from crane_pin.model.crane import Crane
from crane_pin.wind.base import UniformWind, WindField
from crane_pin.wind.composite import CompositeWind
from crane_pin.wind.constant import ConstantWind


def is_height_independent(wind: WindField | None) -> bool:
    """True if ``wind`` is the same at every point (a function of time only).

    The field's own ``spatially_uniform`` flag where it has one; otherwise a field counts only
    if it keeps the height-only spatial interface of :class:`WindField` (a field varying along x
    or y overrides :meth:`WindField.velocity_at`), and a sum if every term does.
    """
    if wind is None:
        return True
    flag = getattr(wind, "spatially_uniform", None)
    if flag is not None:
        return bool(flag)
    if isinstance(wind, CompositeWind):
        return all(is_height_independent(f) for f in wind.fields)
    return (isinstance(wind, (UniformWind, ConstantWind))
            and type(wind).velocity_at is WindField.velocity_at)


def wind_along(wind: WindField, t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Horizontal wind [m/s] at times ``t`` (m,) [s], each at its own point ``points[k]`` (m, 3)
    [m] → ``(m, 2)``; one vectorised call for a uniform field."""
    t = np.asarray(t, dtype=float)
    if is_height_independent(wind):
        return np.asarray(wind.sample(t), dtype=float).reshape(len(t), 2)
    if hasattr(wind, "velocity_along"):
        return np.asarray(wind.velocity_along(t, points), dtype=float).reshape(len(t), 2)
    return np.array([np.asarray(wind.velocity_at(float(tk), p[None, :]), dtype=float)[0]
                     for tk, p in zip(t, np.asarray(points, dtype=float))]).reshape(len(t), 2)


def reach_path(crane: Crane, q0: np.ndarray, duration: float, spacing: float) -> np.ndarray:
    """World positions ``(m, 3)`` [m] of the drag bodies as each actuated joint (carriages,
    hoist) alone travels from ``q0`` to both ends of its reach in ``duration`` [s]: its joint
    limits or its velocity limit times the duration, whichever is nearer; sampled every
    ``spacing / 2`` [m] of joint travel. The bodies' box of a transport, and the nodes along
    its straight legs (sway and diagonal legs add little to either)."""
    model = crane.model
    data = model.createData()
    q0 = np.asarray(q0, dtype=float)
    bodies = crane.drag_bodies
    legs = [q0]
    for role in crane.actuators:
        joint = crane.roles.joints[role]
        iq, iv = crane.q_index(joint), crane.v_index(joint)
        travel = float(model.velocityLimit[iv]) * float(duration)
        lo = max(float(model.lowerPositionLimit[iq]), q0[iq] - travel)
        hi = min(float(model.upperPositionLimit[iq]), q0[iq] + travel)
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
            continue  # no bound on this joint's travel (or none at all): its start only
        for value in np.linspace(lo, hi, int(math.ceil(2.0 * (hi - lo) / spacing)) + 1):
            q = q0.copy()
            q[iq] = value
            legs.append(q)
    offsets = [np.asarray(b.point, dtype=float) for b in bodies]
    points = []
    for q in legs:
        pin.forwardKinematics(model, data, q)
        points += [data.oMi[b.joint].act(p) for b, p in zip(bodies, offsets, strict=True)]
    return np.array(points).reshape(-1, 3)


def check_wind_memory(crane: Crane, wind: WindField, q0: np.ndarray, duration: float,
                      spec: str | None = None) -> int:
    """The estimated memory [bytes] of ``wind`` over a run of ``duration`` [s] from ``q0``
    (:meth:`WindField.lattice_bytes` along :func:`reach_path`); raise
    :class:`~crane_pin.exceptions.WindSpecError` naming the spec and the figure if it exceeds
    the turbulence lattice's cap, instead of failing when the run gets there."""
    from crane_pin.wind.coherence import MAX_LATTICE_BYTES
    from crane_pin.wind.turbulence import LATTICE_SPACING

    if not crane.drag_bodies or is_height_independent(wind):
        return 0
    # a few ms; a field driven through many runs (a study) is estimated once per start
    try:
        known = _ESTIMATES.setdefault(wind, {})
    except TypeError:  # an unhashable field (e.g. a user's dataclass): estimated every time
        known = {}
    # keyed on the crane's identity, kept with a weak reference to the crane itself: an id alone
    # could be reused by another crane once the first is collected
    key = (id(crane), np.asarray(q0, dtype=float).tobytes(), float(duration))
    entry = known.get(key)
    if entry is None or entry[0]() is not crane:
        spacing = min([LATTICE_SPACING,
                       *(f.spacing for f in _terms(wind) if hasattr(f, "spacing"))])
        entry = known[key] = (weakref.ref(crane),
                              wind.lattice_bytes(reach_path(crane, q0, duration, spacing)))
    size = entry[1]
    if size > MAX_LATTICE_BYTES:
        raise WindSpecError(
            f"wind {spec or repr(wind)!r}: the turbulence lattice for a {duration:g} s run of "
            f"'{crane.name}' (its carriages' reach from the start) would take about "
            f"{size / 2**20:.0f} MB > {MAX_LATTICE_BYTES / 2**20:.0f} MB; use a coarser lattice "
            f"(h=), a shorter turbulence duration= or a shorter run"
        )
    return size


#: Estimates of :func:`check_wind_memory` per field and (crane, start, duration).
_ESTIMATES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _terms(wind: WindField) -> list[WindField]:
    """The fields a sum or a height profile is made of, down to the leaves."""
    if isinstance(wind, CompositeWind):
        return [leaf for f in wind.fields for leaf in _terms(f)]
    base = getattr(wind, "base", None)
    return _terms(base) if isinstance(base, WindField) else [wind]
