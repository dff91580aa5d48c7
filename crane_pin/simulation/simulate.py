"""``crane_pin.simulate``: integrate a crane in wind under a controller."""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np

from crane_pin import laws
from crane_pin.dynamics.carriages import Carriages, carriage_events
from crane_pin.dynamics.constrained import Assembly, assemble_state, dynamics_for
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.exceptions import SimulationError, SymbolicError
from crane_pin.model.crane import Crane
from crane_pin.simulation.controller import ConstantForce, CraneController
from crane_pin.simulation.dopri import NumpyStepper, integrate
from crane_pin.simulation.integrators import default_step
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.simulation.winds import check_wind_memory, is_height_independent, wind_along
from crane_pin.wind.base import WindField
from crane_pin.wind.constant import ConstantWind
from crane_pin.wind.spec import parse_wind_spec

#: Most RK4 steps one run may take (the trajectory is held in memory).
MAX_STEPS = 20_000_000
#: Integrators of :func:`simulate`.
INTEGRATORS = ("dopri5", "rk4")
#: Engines of the dopri5 integrator.
ENGINES = ("auto", "compiled", "pinocchio")
#: Default tolerances of the dopri5 step control (README: the accuracy they give).
RTOL, ATOL = 1e-7, 1e-8
#: Default spacing of a dopri5 trajectory's rows [s].
SAMPLE_DT = 0.05
#: Longest dopri5 step [s].
MAX_STEP = 0.1
#: Widest spacing [s] at which the rail-end and speed-limit checks (``info["carriage_events"]``)
#: read a dopri5 run, whatever its rows: a buffer contact lasts about π/ω_d ≈ 0.36 s
#: (ω_s = 10 rad/s, ζ = 0.5, :mod:`crane_pin.dynamics.carriages`), which rows 1 s apart step
#: over (measured: a 0.087 m run-in at t = 0.3 s reported as 0.012 m at t = 4 s).
EVENT_DT = SAMPLE_DT

log = logging.getLogger(__name__)


def initial_state(crane: Crane, q0: np.ndarray | dict[str, float] | None,
                  v0: np.ndarray | dict[str, float] | None) -> tuple[np.ndarray, np.ndarray]:
    """Full ``q0``, ``v0`` from arrays or ``{joint: value}`` maps over :attr:`Crane.q0` / zero.

    Raises :class:`SimulationError` naming the joint for unknown names or non-finite values.
    """
    q, v, _ = assembled_start(crane, q0, v0)
    return q, v


def assembled_start(crane: Crane, q0: np.ndarray | dict[str, float] | None,
                    v0: np.ndarray | dict[str, float] | None
                    ) -> tuple[np.ndarray, np.ndarray, Assembly | None]:
    """:func:`initial_state` and, for a closed-loop (multi-rope) crane, how the start was put
    on the loop constraints (:func:`crane_pin.dynamics.constrained.assemble_state`: the
    coordinates named in ``q0``/``v0`` are held, the others solved), else ``None``.

    Raises :class:`~crane_pin.exceptions.AssemblyError` (a :class:`SimulationError`) for a start
    whose loops cannot be closed.
    """
    q = _state_vector(crane, q0, crane.q0, "q0")
    v = _state_vector(crane, v0, np.zeros(crane.nv), "v0")
    lo, hi = crane.model.lowerPositionLimit, crane.model.upperPositionLimit
    outside = np.flatnonzero((q < lo - 1e-12) | (q > hi + 1e-12))
    if len(outside):
        i = int(outside[0])
        raise SimulationError(f"q0: joint '{crane.joint_names[i]}' = {float(q[i])!r} lies outside "
                              f"its limits [{float(lo[i])}, {float(hi[i])}]")
    if not crane.closures:
        return q, v, None
    start = assemble_state(crane, q, v, given_q=tuple(q0) if isinstance(q0, dict) else (),
                           given_v=tuple(v0) if isinstance(v0, dict) else ())
    return start.q, start.v, start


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


def simulate(crane: Crane, controller: CraneController | None = None,
             wind: WindField | str | None = None, duration: float = 20.0, dt: float | None = None,
             q0: np.ndarray | dict[str, float] | None = None,
             v0: np.ndarray | dict[str, float] | None = None, control_dt: float | None = None,
             dynamics: CraneDynamics | None = None, *, integrator: str | None = None,
             rtol: float | None = None, atol: float | None = None,
             sample_dt: float | None = None, engine: str = "auto",
             max_step: float = MAX_STEP) -> Trajectory:
    """Simulate a crane in wind under a controller.

    By default with error control: the Dormand–Prince 5(4) pair with a PI step controller
    (:mod:`crane_pin.simulation.dopri`), run in the compiled CasADi twin of the crane
    (:mod:`crane_pin.simulation.compiled`) where it reaches, in Pinocchio otherwise. The defaults
    :data:`RTOL`, :data:`ATOL` keep the hook within 0.1 mm and every joint within 0.1 mrad of a
    converged run over 20 s (README, *Loading, dynamics, simulation*). ``integrator="rk4"`` is the
    fixed-step classic Runge–Kutta loop over :class:`CraneDynamics` (what a given ``dt`` selects).

    Parameters
    ----------
    crane : Crane
    controller : CraneController, optional
        ``u = controller(t, q, v, wind_at_hook)``; ``None`` applies zero motor force.
    wind : WindField or str, optional
        Wind field, or a wind SPEC string (``"const:12@90"``, see
        :func:`crane_pin.wind.parse_wind_spec`); ``None`` is still air (moving bodies still feel
        drag). It is evaluated at each drag body's position (:meth:`WindField.velocity_at`).
    duration : float
        Simulated time [s].
    dt : float, optional
        RK4 step [s] (and it selects ``integrator="rk4"``); default from the crane's modes
        (:func:`crane_pin.simulation.integrators.default_step`). It is shortened, if needed, to
        divide the control sample time (or, without one, the duration) into whole steps.
    q0, v0 : array or dict, optional
        Initial state, full vectors or ``{joint_name: value}`` over the crane's default.
    control_dt : float, optional
        Controller sample time [s]; default ``controller.control_dt``, else every step. Every
        controller instant is a step boundary; the forces are held in between.
    dynamics : CraneDynamics, optional
        Reuse a dynamics object (e.g. with another air density, or braked or driven carriages,
        which the compiled twin has too, holding where ``dynamics.carriages`` holds when the run
        starts). A subclass (constraint dynamics) runs on the Pinocchio path.
    integrator : {"dopri5", "rk4"}, optional
        Default ``"rk4"`` if ``dt`` is given, else ``"dopri5"``.
    rtol, atol : float, optional
        Relative and absolute tolerance of the step-size control (dopri5) [-, SI units of the
        state]; default :data:`RTOL`, :data:`ATOL`.
    sample_dt : float, optional
        Spacing of the trajectory's rows [s], shortened to divide the run (and the control sample
        time) into whole samples. dopri5 interpolates its steps (dense output), so the rows cost
        no extra steps; default :data:`SAMPLE_DT` or the control sample time if shorter. rk4
        records every step unless given (then the nearest whole number of steps).
    engine : {"auto", "compiled", "pinocchio"}
        Where dopri5 evaluates the dynamics: the compiled twin, or ``dynamics.rhs`` in Python.
        ``"auto"`` takes the twin unless the crane has loop closures (constraint dynamics), the
        dynamics object is not a plain :class:`CraneDynamics`, or no C compiler is found; the
        reason is logged and kept in ``info["engine_note"]``.
    max_step : float
        Longest dopri5 step [s] (so that no wind event between steps goes unseen).

    Returns
    -------
    Trajectory
        ``info`` holds ``integrator``, ``engine``, ``dt`` (row spacing), ``steps``,
        ``rejected_steps``, ``rtol``/``atol``, ``wall_time_s`` and ``real_time_factor`` (of the
        integration), ``setup_time_s`` (building or loading the compiled twin) and
        ``carriage_events`` (rail-end buffers reached, speed limits exceeded, brakes slipping:
        one sentence each, read at least every :data:`EVENT_DT` whatever the rows).
    """
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise SimulationError(f"duration must be finite and > 0, got {duration!r}")
    integrator = integrator or ("rk4" if dt is not None else "dopri5")
    if integrator not in INTEGRATORS:
        raise SimulationError(f"integrator {integrator!r}: choose one of {', '.join(INTEGRATORS)}")
    if engine not in ENGINES:
        raise SimulationError(f"engine {engine!r}: choose one of {', '.join(ENGINES)}")
    for label, value in (("sample_dt", sample_dt), ("rtol", rtol), ("atol", atol),
                         ("max_step", max_step)):
        if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value)
                                      and value > 0):
            raise SimulationError(f"{label} must be finite and > 0, got {value!r}")
    if integrator == "rk4" and (rtol is not None or atol is not None):
        raise SimulationError("rtol/atol set the error control of integrator 'dopri5'; "
                              "'rk4' takes a fixed step dt")
    if integrator == "dopri5" and dt is not None:
        raise SimulationError(f"dt = {dt!r} is the fixed step of integrator 'rk4'; 'dopri5' "
                              "chooses its steps by rtol/atol (the rows come every sample_dt)")
    if integrator == "rk4" and engine == "compiled":
        raise SimulationError("engine 'compiled' runs integrator 'dopri5'; 'rk4' runs on "
                              "Pinocchio (for compiled RK4 runs see crane_pin.sweep.FastSimulator)")
    q, v = initial_state(crane, q0, v0)
    dyn = dynamics or dynamics_for(crane)
    spec = wind if isinstance(wind, str) else None
    if isinstance(wind, str):
        wind = parse_wind_spec(wind)
    if wind is not None and not isinstance(wind, WindField):
        raise SimulationError(f"wind must be a WindField or a wind spec string, got "
                              f"{type(wind).__name__} {wind!r}")
    wind_field = wind or ConstantWind(0.0)
    check_wind_memory(crane, wind_field, q, duration, spec)  # refuse now, not mid-run
    ctrl = controller or ConstantForce(np.zeros(dyn.nu))
    control_dt = control_dt or getattr(ctrl, "control_dt", None)
    if control_dt is not None and not (math.isfinite(control_dt) and control_dt > 0):
        raise SimulationError(f"control_dt must be finite and > 0, got {control_dt!r}")
    if integrator == "rk4":
        return _simulate_rk4(crane, ctrl, wind_field, duration, dt, q, v, control_dt, dyn,
                             sample_dt)
    return _simulate_dopri(crane, ctrl, wind_field, duration, q, v, control_dt, dyn,
                           rtol or RTOL, atol or ATOL, sample_dt, engine, max_step,
                           constant=isinstance(ctrl, ConstantForce))


def compiled_engine_reason(crane: Crane, dynamics: CraneDynamics) -> str | None:
    """Why the compiled twin cannot run ``dynamics`` (``None`` if it can).

    The twin holds the physics of a plain :class:`CraneDynamics` on an open chain, its
    carriages in every mode included (free, braked, driven: the hold positions are an input of
    the twin): loop closures (constraint dynamics) and subclasses (other physics) stay on the
    Pinocchio path.
    """
    if crane.closures:
        return f"crane '{crane.name}' has loop closures (constraint dynamics)"
    if type(dynamics) is not CraneDynamics:
        return f"the dynamics are a {type(dynamics).__name__}, not a plain CraneDynamics"
    if type(dynamics.carriages) is not Carriages:
        return (f"the carriages are a {type(dynamics.carriages).__name__}, not the Carriages "
                "the twin has")
    if crane.nq != crane.nv:
        return f"crane '{crane.name}' has nq = {crane.nq} != nv = {crane.nv}"
    return None


def _compiled_stepper(crane: Crane, dyn: CraneDynamics, wind: WindField, rtol: float,
                      atol: float, required: bool) -> tuple[Any, str | None]:
    """The compiled stepper, or ``None`` and the reason it is not used."""
    reason = compiled_engine_reason(crane, dyn)
    if reason is None:
        try:
            from crane_pin.simulation.compiled import CompiledStepper  # loads CasADi on demand

            return CompiledStepper(crane, wind, rtol, atol, dyn.drag.rho,
                                   dyn.friction.coulomb_velocity,
                                   carriages=dyn.carriages), None
        except (SymbolicError, OSError) as exc:  # no compiler, an unwritable cache, no library
            reason = str(exc).splitlines()[0]
    if required:
        raise SimulationError(f"engine 'compiled' is not available: {reason}")
    log.info("simulate: Pinocchio path, not the compiled twin: %s", reason)
    return None, reason


def _simulate_dopri(crane: Crane, ctrl: CraneController, wind: WindField, duration: float,
                    q: np.ndarray, v: np.ndarray, control_dt: float | None,
                    dyn: CraneDynamics, rtol: float, atol: float, sample_dt: float | None,
                    engine: str, max_step: float, constant: bool) -> Trajectory:
    setup0 = time.perf_counter()
    stepper, note = (None, "engine 'pinocchio' requested") if engine == "pinocchio" else \
        _compiled_stepper(crane, dyn, wind, rtol, atol, engine == "compiled")
    if stepper is None:
        stepper = NumpyStepper(lambda t, x, u: dyn.rhs(t, x, u, wind), rtol, atol)
    setup = time.perf_counter() - setup0
    if hasattr(ctrl, "reset"):
        ctrl.reset(crane, wind)
    nq, limits = crane.nq, crane.force_limits
    hook = stepper.hook if hasattr(stepper, "hook") else (lambda x: crane.hook_position(x[:nq]))

    # a steady uniform wind is the same at the hook at every instant
    steady = (np.asarray(wind.velocity_at(0.0, np.zeros((1, 3))), dtype=float)[0]
              if isinstance(wind, ConstantWind) and is_height_independent(wind) else None)

    lower = -limits

    def finite(a: np.ndarray) -> bool:
        # a sum of floats is finite if every term is (an inf or a nan makes it inf or nan), and
        # summing a short list in Python costs a fraction of a numpy reduction; only a sum that
        # overflowed needs the entry-by-entry test
        return math.isfinite(sum(a.tolist())) or bool(np.isfinite(a).all())

    def check(t: float, x: np.ndarray) -> None:
        if not finite(x):
            raise SimulationError(f"the state became non-finite before t = {t} s")

    def policy(t: float, x: np.ndarray) -> np.ndarray:
        w_hook = (steady.copy() if steady is not None
                  else np.asarray(wind.velocity_at(t, hook(x)[None, :]), dtype=float)[0])
        u = np.minimum(np.maximum(np.asarray(ctrl(t, x[:nq], x[nq:], w_hook), dtype=float),
                                  lower), limits)
        if not finite(u):
            raise SimulationError(f"controller returned non-finite forces {u} at t = {t} s")
        return u

    spacing = sample_dt or (SAMPLE_DT if control_dt is None else min(SAMPLE_DT, control_dt))
    if control_dt is not None and spacing <= control_dt:
        spacing = control_dt / math.ceil(control_dt / spacing - 1e-9)  # instants are rows
    n = max(1, math.ceil(duration / spacing - 1e-9))
    ts = np.arange(n + 1) * (duration / n)
    ts[-1] = duration

    # the checks' times: every row and, between rows wider than EVENT_DT, evenly spaced ones
    # (the rows are every k-th of them, exactly)
    k = max(1, math.ceil((duration / n) / EVENT_DT - 1e-9))
    probe = np.r_[(ts[:-1, None] + np.arange(k) * (duration / n / k)).ravel(), ts[-1]]

    every_step = control_dt is None and not constant
    wall0 = time.perf_counter()
    run = integrate(stepper, np.concatenate([q, v]), duration, policy, control_dt, every_step,
                    rtol, atol, max_step, on_instant=check, sample_times=probe)
    wall = time.perf_counter() - wall0
    if not np.all(np.isfinite(run.x_end)):
        raise SimulationError(f"the state became non-finite by t = {duration} s")
    events = _carriage_events(crane, dyn, probe, run.samples, run.inputs(probe))
    xs = run.samples[::k]
    us = run.inputs(ts)
    if hasattr(stepper, "outputs"):
        out = stepper.outputs(xs)
        traj = _trajectory(crane, ts, xs, us, wind, hook=out[:, :3], sway=out[:, 3:5],
                           energy=out[:, 5])
    else:
        traj = _trajectory(crane, ts, xs, us, wind)
    traj.info.update({"crane": crane.name, "source": crane.source, "dt": duration / n,
                      "integrator": "dopri5", "rtol": rtol, "atol": atol,
                      "engine": "compiled" if hasattr(stepper, "outputs") else "pinocchio",
                      "steps": len(run.t), "rejected_steps": run.rejected,
                      "evaluations": run.evaluations,
                      "step_min": float(run.h.min()), "step_max": float(run.h.max()),
                      "control_dt": control_dt, "wind": repr(wind),
                      "controller": repr(ctrl), "wall_time_s": wall, "setup_time_s": setup,
                      "real_time_factor": duration / wall if wall > 0 else math.inf})
    traj.info["carriage_events"] = events
    if note is not None:
        traj.info["engine_note"] = note
    _controller_info(traj, ctrl)
    return traj


def _carriage_events(crane: Crane, dyn: CraneDynamics, ts: np.ndarray, xs: np.ndarray,
                     us: np.ndarray) -> list[str]:
    """:func:`~crane_pin.dynamics.carriages.carriage_events` of the run's states ``xs`` at
    ``ts`` [s] (finer than the rows where they are wide), with the run's own carriages."""
    nq = crane.nq
    return carriage_events(crane, ts, xs[:, :nq], xs[:, nq:], us,
                           getattr(dyn, "carriages", None))


def _controller_info(traj: Trajectory, ctrl: CraneController) -> None:
    if hasattr(ctrl, "summary"):
        traj.info["controller_stats"] = ctrl.summary()
        if "wind_forecast" in traj.info["controller_stats"]:  # the wind plot reads it here
            traj.info["wind_forecast"] = traj.info["controller_stats"]["wind_forecast"]


def _simulate_rk4(crane: Crane, ctrl: CraneController, wind_field: WindField, duration: float,
                  dt: float | None, q: np.ndarray, v: np.ndarray, control_dt: float | None,
                  dyn: CraneDynamics, sample_dt: float | None) -> Trajectory:
    x = np.concatenate([q, v])
    if dt is None:
        # Modes of the crane hanging at rest where it starts (a large initial swing would
        # linearise to an unstable, non-oscillatory point).
        rest = np.concatenate([q, np.zeros(crane.nv)])
        rest[[crane.q_index(j) for j in crane.roles.rope_joints]] = 0.0
        dt = default_step(lambda s: dyn.rhs(0.0, s, np.zeros(dyn.nu), None), rest)
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise SimulationError(f"dt must be finite and > 0, got {dt!r}")
    if control_dt is None:
        # No sample time: shrink the step so that whole steps end exactly at ``duration``.
        n = max(1, math.ceil(duration / dt - 1e-9))
        dt, every = duration / n, 1
    else:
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
    rhs = dyn.rhs

    def stage(c: float, y: np.ndarray) -> np.ndarray:  # reads this step's t and u
        return rhs(t + c * dt, y, u, wind_field)

    wall0 = time.perf_counter()
    u = np.zeros(dyn.nu)
    xs[0] = x
    for k in range(n):
        t = ts[k]
        if k % every == 0:
            if not np.all(np.isfinite(x)):
                raise SimulationError(f"the state became non-finite before t = {t} s "
                                      f"(dt = {dt} s may be too large)")
            w_hook = np.asarray(wind_field.velocity_at(t, crane.hook_position(x[:nq])[None, :]),
                                dtype=float)[0]
            u = np.clip(np.asarray(ctrl(t, x[:nq], x[nq:], w_hook), dtype=float),
                        -limits, limits)
            if not np.all(np.isfinite(u)):
                raise SimulationError(f"controller returned non-finite forces {u} at t = {t} s")
        us[k] = u
        x = laws.rk4_step(stage, x, dt)
        xs[k + 1] = x
    us[n] = u
    wall = time.perf_counter() - wall0
    if not np.all(np.isfinite(xs[-1])):
        raise SimulationError(f"the state became non-finite by t = {ts[-1]} s "
                              f"(dt = {dt} s may be too large)")
    stride = 1 if sample_dt is None else max(1, round(sample_dt / dt))
    rows = np.unique(np.r_[np.arange(0, n + 1, stride), n])
    traj = _trajectory(crane, ts[rows], xs[rows], us[rows], wind_field)
    traj.info.update({"crane": crane.name, "source": crane.source, "dt": dt * stride,
                      "integrator": "rk4", "engine": "pinocchio", "step": dt, "steps": n,
                      "control_dt": every * dt, "wind": repr(wind_field),
                      "controller": repr(ctrl), "wall_time_s": wall,
                      "real_time_factor": duration / wall if wall > 0 else math.inf,
                      "carriage_events": _carriage_events(crane, dyn, ts, xs, us)})
    _controller_info(traj, ctrl)
    return traj


def _trajectory(crane: Crane, ts: np.ndarray, xs: np.ndarray, us: np.ndarray,
                wind: WindField, hook: np.ndarray | None = None, sway: np.ndarray | None = None,
                energy: np.ndarray | None = None) -> Trajectory:
    nq = crane.nq
    if hook is None:
        hook = np.array([crane.hook_position(x[:nq]) for x in xs])
        sway = np.array([crane.sway_angles(x[:nq]) for x in xs])
        energy = np.array([crane.energy(x[:nq], x[nq:]) for x in xs])
    w = wind_along(wind, ts, hook)
    return Trajectory(t=ts, q=xs[:, :nq].copy(), v=xs[:, nq:].copy(), u=us, wind=w, hook=hook,
                      sway=sway, energy=energy, joint_names=crane.joint_names,
                      actuators=list(crane.actuators))
