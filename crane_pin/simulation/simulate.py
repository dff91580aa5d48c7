"""``crane_pin.simulate``: integrate a crane in wind under a controller."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from crane_pin.dynamics.constrained import dynamics_for
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.exceptions import SimulationError
from crane_pin.model.crane import Crane
from crane_pin.simulation.controller import ConstantForce, Controller
from crane_pin.simulation.integrators import default_step
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.wind.base import WindField
from crane_pin.wind.constant import ConstantWind
from crane_pin.wind.spec import parse_wind_spec

#: Most integration steps one run may take (the trajectory is held in memory).
MAX_STEPS = 20_000_000


def initial_state(crane: Crane, q0: np.ndarray | dict[str, float] | None,
                  v0: np.ndarray | dict[str, float] | None) -> tuple[np.ndarray, np.ndarray]:
    """Full ``q0``, ``v0`` from arrays or ``{joint: value}`` maps over :attr:`Crane.q0` / zero.

    Raises :class:`SimulationError` naming the joint for unknown names or non-finite values.
    """
    q = _state_vector(crane, q0, crane.q0, "q0")
    v = _state_vector(crane, v0, np.zeros(crane.nv), "v0")
    lo, hi = crane.model.lowerPositionLimit, crane.model.upperPositionLimit
    outside = np.flatnonzero((q < lo - 1e-12) | (q > hi + 1e-12))
    if len(outside):
        i = int(outside[0])
        raise SimulationError(f"q0: joint '{crane.joint_names[i]}' = {float(q[i])!r} lies outside "
                              f"its limits [{float(lo[i])}, {float(hi[i])}]")
    return q, v


def _state_vector(crane: Crane, given: Any, default: np.ndarray, label: str) -> np.ndarray:
    out = default.astype(float).copy()
    if given is None:
        return out
    if isinstance(given, dict):
        for name, value in given.items():
            if name not in crane.joint_names:
                raise SimulationError(f"{label}: unknown joint '{name}' (joints: "
                                      f"{', '.join(crane.joint_names)})")
            out[crane.q_index(name)] = value
    else:
        arr = np.asarray(given, dtype=float)
        if arr.shape != out.shape:
            raise SimulationError(f"{label}: expected {out.shape[0]} values, got {arr.shape}")
        out = arr.copy()
    bad = np.flatnonzero(~np.isfinite(out))
    if len(bad):
        i = int(bad[0])
        raise SimulationError(f"{label}: joint '{crane.joint_names[i]}' has non-finite value "
                              f"{float(out[i])!r}")
    return out


def simulate(crane: Crane, controller: Controller | None = None,
             wind: WindField | str | None = None, duration: float = 20.0, dt: float | None = None,
             q0: np.ndarray | dict[str, float] | None = None,
             v0: np.ndarray | dict[str, float] | None = None, control_dt: float | None = None,
             dynamics: CraneDynamics | None = None) -> Trajectory:
    """Simulate a crane with fixed-step RK4.

    Parameters
    ----------
    crane : Crane
    controller : Controller, optional
        ``u = controller(t, q, v, wind_at_hook)``; ``None`` applies zero motor force.
    wind : WindField or str, optional
        Wind field, or a wind SPEC string (``"const:12@90"``, see
        :func:`crane_pin.wind.parse_wind_spec`); ``None`` is still air (moving bodies still feel
        drag).
    duration : float
        Simulated time [s].
    dt : float, optional
        Integration step [s]; default from the crane's modes
        (:func:`crane_pin.simulation.integrators.default_step`). It is shortened, if needed, to
        divide the control sample time (or, without one, the duration) into whole steps.
    q0, v0 : array or dict, optional
        Initial state, full vectors or ``{joint_name: value}`` over the crane's default.
    control_dt : float, optional
        Controller sample time [s]; default ``controller.control_dt`` or every step.
    dynamics : CraneDynamics, optional
        Reuse a dynamics object (e.g. with another air density).

    Returns
    -------
    Trajectory
    """
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise SimulationError(f"duration must be finite and > 0, got {duration!r}")
    q, v = initial_state(crane, q0, v0)
    dyn = dynamics or dynamics_for(crane)
    if isinstance(wind, str):
        wind = parse_wind_spec(wind)
    if wind is not None and not isinstance(wind, WindField):
        raise SimulationError(f"wind must be a WindField or a wind spec string, got "
                              f"{type(wind).__name__} {wind!r}")
    wind_field = wind or ConstantWind(0.0)
    ctrl = controller or ConstantForce(np.zeros(dyn.nu))
    x = np.concatenate([q, v])
    if dt is None:
        # Modes of the crane hanging at rest where it starts (a large initial swing would
        # linearise to an unstable, non-oscillatory point).
        rest = np.concatenate([q, np.zeros(crane.nv)])
        rest[[crane.q_index(j) for j in crane.roles.rope_joints]] = 0.0
        dt = default_step(lambda s: dyn.rhs(0.0, s, np.zeros(dyn.nu), None), rest)
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise SimulationError(f"dt must be finite and > 0, got {dt!r}")
    control_dt = control_dt or getattr(ctrl, "control_dt", None)
    if control_dt is None:
        # No sample time: shrink the step so that whole steps end exactly at ``duration``.
        n = max(1, math.ceil(duration / dt - 1e-9))
        dt, every = duration / n, 1
    else:
        if not (math.isfinite(control_dt) and control_dt > 0):
            raise SimulationError(f"control_dt must be finite and > 0, got {control_dt!r}")
        # Whole steps per control sample, so the controller runs exactly at its rate.
        every = max(1, math.ceil(control_dt / dt - 1e-9))
        dt = control_dt / every
        n = max(1, math.ceil(duration / dt - 1e-9))
    if n > MAX_STEPS:
        raise SimulationError(f"duration {duration} s at dt = {dt:.4g} s needs {n} steps, more "
                              f"than {MAX_STEPS}: shorten the run or lengthen the step")
    if hasattr(ctrl, "reset"):
        ctrl.reset(crane, wind_field)

    limits = crane.force_limits
    nq = crane.nq
    ts = np.arange(n + 1) * dt
    xs = np.empty((n + 1, 2 * nq))
    us = np.zeros((n + 1, dyn.nu))
    rhs, half = dyn.rhs, 0.5 * dt
    wall0 = time.perf_counter()
    u = np.zeros(dyn.nu)
    xs[0] = x
    for k in range(n):
        t = ts[k]
        if k % every == 0:
            if not np.all(np.isfinite(x)):
                raise SimulationError(f"the state became non-finite before t = {t} s "
                                      f"(dt = {dt} s may be too large)")
            w_hook = wind_field.velocity(t, crane.hook_position(x[:nq])[2])
            u = np.clip(np.asarray(ctrl(t, x[:nq], x[nq:], w_hook), dtype=float),
                        -limits, limits)
            if not np.all(np.isfinite(u)):
                raise SimulationError(f"controller returned non-finite forces {u} at t = {t} s")
        us[k] = u
        # Classic RK4, written out: a closure per step would cost as much as the arithmetic.
        k1 = rhs(t, x, u, wind_field)
        k2 = rhs(t + half, x + half * k1, u, wind_field)
        k3 = rhs(t + half, x + half * k2, u, wind_field)
        k4 = rhs(t + dt, x + dt * k3, u, wind_field)
        x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        xs[k + 1] = x
    us[n] = u
    wall = time.perf_counter() - wall0
    if not np.all(np.isfinite(xs[-1])):
        raise SimulationError(f"the state became non-finite by t = {ts[-1]} s "
                              f"(dt = {dt} s may be too large)")

    traj = _trajectory(crane, ts, xs, us, wind_field)
    traj.info.update({"crane": crane.name, "source": crane.source, "dt": dt,
                      "control_dt": every * dt, "wind": repr(wind_field),
                      "controller": repr(ctrl), "wall_time_s": wall,
                      "real_time_factor": duration / wall if wall > 0 else math.inf})
    if hasattr(ctrl, "summary"):
        traj.info["controller_stats"] = ctrl.summary()
        if "wind_forecast" in traj.info["controller_stats"]:  # the wind plot reads it here
            traj.info["wind_forecast"] = traj.info["controller_stats"]["wind_forecast"]
    return traj


def _trajectory(crane: Crane, ts: np.ndarray, xs: np.ndarray, us: np.ndarray,
                wind: WindField) -> Trajectory:
    nq = crane.nq
    hook = np.array([crane.hook_position(x[:nq]) for x in xs])
    sway = np.array([crane.sway_angles(x[:nq]) for x in xs])
    energy = np.array([crane.energy(x[:nq], x[nq:]) for x in xs])
    w = np.array([wind.velocity(t, z) for t, z in zip(ts, hook[:, 2])])
    return Trajectory(t=ts, q=xs[:, :nq].copy(), v=xs[:, nq:].copy(), u=us, wind=w, hook=hook,
                      sway=sway, energy=energy, joint_names=crane.joint_names,
                      actuators=list(crane.actuators))
