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
from crane_pin.simulation.integrators import default_step, rk4_step
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.wind.base import WindField
from crane_pin.wind.constant import ConstantWind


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
        raise SimulationError(f"q0: joint '{crane.joint_names[i]}' = {q[i]!r} lies outside its "
                              f"limits [{lo[i]}, {hi[i]}]")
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
                              f"{out[i]!r}")
    return out


def simulate(crane: Crane, controller: Controller | None = None,
             wind: WindField | None = None, duration: float = 20.0, dt: float | None = None,
             q0: np.ndarray | dict[str, float] | None = None,
             v0: np.ndarray | dict[str, float] | None = None, control_dt: float | None = None,
             dynamics: CraneDynamics | None = None) -> Trajectory:
    """Simulate a crane with fixed-step RK4.

    Parameters
    ----------
    crane : Crane
    controller : Controller, optional
        ``u = controller(t, q, v, wind_at_hook)``; ``None`` applies zero motor force.
    wind : WindField, optional
        Wind field; ``None`` is still air (moving bodies still feel drag).
    duration : float
        Simulated time [s].
    dt : float, optional
        Integration step [s]; default from the crane's fastest mode
        (:func:`crane_pin.simulation.integrators.default_step`).
    q0, v0 : array or dict, optional
        Initial state, full vectors or ``{joint_name: value}`` over the crane's default.
    control_dt : float, optional
        Controller sample time [s]; default ``controller.control_dt`` or every step. It is
        rounded to a whole number of steps.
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
    wind_field = wind or ConstantWind(0.0)
    ctrl = controller or ConstantForce(np.zeros(dyn.nu))
    x = np.concatenate([q, v])
    if dt is None:
        dt = default_step(lambda s: dyn.rhs(0.0, s, np.zeros(dyn.nu), None), x)
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise SimulationError(f"dt must be finite and > 0, got {dt!r}")
    control_dt = control_dt or getattr(ctrl, "control_dt", None) or dt
    if not (math.isfinite(control_dt) and control_dt > 0):
        raise SimulationError(f"control_dt must be finite and > 0, got {control_dt!r}")
    every = max(1, round(control_dt / dt))
    n = int(round(duration / dt))
    if hasattr(ctrl, "reset"):
        ctrl.reset(crane, wind_field)

    limits = crane.force_limits
    nq = crane.nq
    ts = np.arange(n + 1) * dt
    xs = np.empty((n + 1, 2 * nq))
    us = np.zeros((n + 1, dyn.nu))
    hook_z = crane.hook_position(q)[2]
    wall0 = time.perf_counter()
    u = np.zeros(dyn.nu)
    xs[0] = x
    for k in range(n):
        t = ts[k]
        if k % every == 0:
            w_hook = wind_field.velocity(t, hook_z)
            u = np.clip(np.asarray(ctrl(t, x[:nq], x[nq:], w_hook), dtype=float),
                        -limits, limits)
            if not np.all(np.isfinite(u)):
                raise SimulationError(f"controller returned non-finite forces {u} at t = {t} s")
            hook_z = crane.hook_position(x[:nq])[2]
        us[k] = u
        x = rk4_step(lambda s, y, u=u: dyn.rhs(s, y, u, wind_field), t, x, dt)
        if not np.all(np.isfinite(x)):
            raise SimulationError(f"the state became non-finite at t = {ts[k + 1]} s "
                                  f"(dt = {dt} s may be too large)")
        xs[k + 1] = x
    us[n] = u
    wall = time.perf_counter() - wall0

    traj = _trajectory(crane, ts, xs, us, wind_field)
    traj.info.update({"crane": crane.name, "source": crane.source, "dt": dt,
                      "control_dt": every * dt, "wind": repr(wind_field),
                      "controller": repr(ctrl), "wall_time_s": wall,
                      "real_time_factor": duration / wall if wall > 0 else math.inf})
    if hasattr(ctrl, "summary"):
        traj.info["controller_stats"] = ctrl.summary()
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
