"""Fast path for large open-loop sweeps: the compiled CasADi twin integrated in C over a whole run.

One RK4 step (:func:`crane_pin.symbolic.integrators.rk4_step`) of the twin ``ẋ = f(x, u, w)``
(:func:`crane_pin.symbolic.casadi_crane_dynamics`),

    k1 = f(x, u, w(t)),          k2 = f(x + h/2 k1, u, w(t + h/2)),
    k3 = f(x + h/2 k2, u, w(t + h/2)),   k4 = f(x + h k3, u, w(t + h)),
    x⁺ = x + h/6 (k1 + 2 k2 + 2 k3 + k4),

together with the outputs of ``x⁺`` (hook position, sway angles, mechanical energy), is repeated
``chunk`` times by ``casadi.Function.mapaccum`` and the whole loop is generated as C and compiled
(:func:`crane_pin.symbolic.compile_function`, cached on disk). A run is a few calls of that
library, one per ``chunk`` steps, with no Python in the step loop.

This is the same scheme, step and wind sampling as ``crane_pin.simulate(integrator="rk4")``
(the fixed-step Pinocchio path): the input ``u`` must be known in advance (open loop: zero,
constant or one value per step), and the wind is sampled on the half-step grid before the run,
each drag body's column of ``w`` at its own point. In a wind that is the same at every point
(constant, gust, sine or recorded wind, or a sum of them) both paths agree to rounding error.

A wind that varies in space (spatial turbulence travelling with the mean wind, a height profile)
cannot be read inside the compiled loop, so it is sampled before each run, at stage points
guessed from a run before: the first run has every drag body at its nominal rest position (the
initial configuration with the ropes hanging straight, :meth:`FastSimulator.rest_points`), each
further one the bodies' path of the run before (at the steps and, for the midpoint stages,
halfway between them), until the sampled wind changes by less than :data:`SPATIAL_WIND_TOL`
from one run to the next (at most :data:`MAX_SPATIAL_PASSES` runs; ``info`` records the passes
and the last change). The wind depends only weakly on the position (a carriage drifting tens of
metres changes it; sway of decimetres barely does, against turbulence length scales of tens to
hundreds of metres and the 5 m lattice), so the passes converge fast; what is left is the
difference between the interpolated path and the RK4 stage states. A fixed count of passes is
not enough: a run whose carriage meets its rail-end buffer is more sensitive to where the wind
was read (the kaimal case below: three passes left 1.3e-4 rad of sway, the converged passes
1.2e-5 rad). ``tests/test_sweep_fastpath.py`` holds the result to the full
``simulate(integrator="rk4")`` path on a turbulent case in which the trolley drifts 25 m onto
its buffer: hook within 1 cm over 60 s, sway within 1e-4 rad. The cost is one run of the loop
and field evaluations at ``2 n + 1`` stage times per body per pass.
(``crane_pin.simulate`` by default runs the same compiled twin with error control and a
controller: :mod:`crane_pin.simulation.compiled`.)
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import casadi as ca
import numpy as np

from crane_pin.dynamics.drag import AIR_DENSITY
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.dynamics.friction import COULOMB_VELOCITY
from crane_pin.exceptions import SimulationError
from crane_pin.model.crane import Crane
from crane_pin.simulation.compiled import crane_outputs_sx, drag_points_sx
from crane_pin.simulation.integrators import default_step
from crane_pin.simulation.simulate import initial_state
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.simulation.winds import is_height_independent, wind_along
from crane_pin.symbolic.codegen import compile_function
from crane_pin.symbolic.integrators import rk4_step
from crane_pin.symbolic.twin import casadi_crane_dynamics
from crane_pin.wind.base import WindField

log = logging.getLogger(__name__)

#: Steps per call of the compiled loop; the last chunk of a run is padded and cut.
DEFAULT_CHUNK = 200
#: Runs in a wind that varies in space: the first with the drag bodies at rest, each further one
#: with the wind sampled along the bodies' path of the run before (see the module docstring),
#: until the sampled wind changes by less than SPATIAL_WIND_TOL [m/s] between two runs.
SPATIAL_WIND_TOL = 1e-3
MAX_SPATIAL_PASSES = 8


class FastSimulator:
    """Open-loop RK4 runs of a crane in the compiled CasADi twin (see the module docstring).

    Parameters
    ----------
    crane : Crane
    dt : float, optional
        Longest RK4 step [s]; default, per run, the step ``simulate(integrator="rk4")``
        picks (:func:`crane_pin.simulation.integrators.default_step`). As in
        :func:`crane_pin.simulation.simulate`, each run shortens it to divide its duration into
        whole steps (the step is an input of the compiled loop, so one library serves all).
    chunk : int
        Steps per compiled call.
    compiled : bool
        Compile to C (default); ``False`` runs the same loop in CasADi's virtual machine.
    cache_dir : str or Path, optional
        Library cache (default :func:`crane_pin.symbolic.codegen.default_cache_dir`).
    rho, coulomb_velocity : float
        Air density [kg/m³] and Coulomb smoothing velocity, as in :class:`CraneDynamics`.
    """

    def __init__(self, crane: Crane, dt: float | None = None, chunk: int = DEFAULT_CHUNK,
                 compiled: bool = True, cache_dir: str | Path | None = None,
                 rho: float = AIR_DENSITY, coulomb_velocity: float = COULOMB_VELOCITY) -> None:
        self.crane = crane
        self.nx, self.nu = crane.nq + crane.nv, len(crane.actuator_v_indices)
        if getattr(crane, "closures", None):
            raise SimulationError(f"crane '{crane.name}' has loop closures; the fast path "
                                  "integrates open chains only (use crane_pin.simulate)")
        if dt is not None and not (math.isfinite(dt) and dt > 0):
            raise SimulationError(f"dt must be finite and > 0, got {dt!r}")
        if chunk < 1:
            raise SimulationError(f"chunk must be >= 1 step, got {chunk!r}")
        self.dt = None if dt is None else float(dt)
        self.chunk, self.compiled = int(chunk), compiled
        self._dynamics = CraneDynamics(crane, rho, coulomb_velocity)
        self._default_steps: dict[bytes, float] = {}
        f = casadi_crane_dynamics(crane, rho, coulomb_velocity, wind_per_body=True)
        self.nb = len(crane.drag_bodies)
        x = ca.SX.sym("x", self.nx)
        nw = 2 * self.nb  # the wind at each drag body, (x, y) per body
        p = ca.SX.sym("p", self.nu + 3 * nw + 1)  # u, w(t), w(t + h/2), w(t + h), h
        u = p[: self.nu]
        w0, wm, w1 = (ca.reshape(p[self.nu + k * nw:self.nu + (k + 1) * nw], 2, self.nb)
                      for k in range(3))
        x_next = rk4_step(f, x, u, (w0, wm, w1), p[-1])
        y = ca.SX.sym("y", self.nx)
        self._outputs = ca.Function("crane_outputs", [y], [crane_outputs_sx(crane, y)])
        points = drag_points_sx(crane, y)[3:3 + 3 * self.nb]
        self._points = ca.Function("drag_points", [y], [ca.reshape(points, 3, self.nb).T])
        # called with the states as columns, CasADi maps it over them
        self._points_map = ca.Function("drag_points_flat", [y], [points])
        step = ca.Function("rk4_step", [x, p], [x_next, crane_outputs_sx(crane, x_next)])
        loop = step.mapaccum("rk4_run", self.chunk)
        self._loop = compile_function(loop, cache_dir) if compiled else loop

    def simulate(self, wind: WindField | None = None, duration: float = 20.0,
                 u: np.ndarray | None = None, q0: np.ndarray | dict[str, float] | None = None,
                 v0: np.ndarray | dict[str, float] | None = None) -> Trajectory:
        """One open-loop run; the same arguments and result as :func:`simulate`.

        Parameters
        ----------
        wind : WindField, optional
            Wind field (``None``: still air); one that varies in space is sampled along the
            drag bodies' path of a run before (see the module docstring).
        duration : float
            Simulated time [s]; the step is shortened to divide it into whole steps.
        u : array, optional
            Motor forces [N]: ``(nu,)`` held over the run or ``(n_steps, nu)`` one per step;
            clipped to the force limits like the Pinocchio path. Default zero. The number of
            steps is ``ceil(duration / dt)``.
        q0, v0 : array or dict, optional
            Initial state (see :func:`crane_pin.simulation.simulate`).
        """
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise SimulationError(f"duration must be finite and > 0, got {duration!r}")
        spatial = wind is not None and not is_height_independent(wind)
        q, v = initial_state(self.crane, q0, v0)
        x0 = np.concatenate([q, v])
        n = max(1, math.ceil(duration / self.step(x0) - 1e-9))  # the rule of crane_pin.simulate
        dt = duration / n
        ts = np.arange(n + 1) * dt
        us = self._inputs(u, n)
        stage = np.empty(2 * n + 1)  # t_k and t_k + h/2, computed as the Pinocchio path does
        stage[0::2], stage[1::2] = ts, ts[:-1] + 0.5 * dt
        w = np.zeros((2 * n + 1, self.nb, 2))  # (stage, body, x/y)

        def at(path: np.ndarray) -> np.ndarray:  # the wind at the bodies' stage points
            return wind_along(wind, np.repeat(stage, self.nb), path.reshape(-1, 3)).reshape(
                len(stage), self.nb, 2)

        if wind is not None and not spatial:
            w[:] = np.asarray(wind.sample(stage), float)[:, None, :]
        elif spatial:  # pass 1: every body at its rest position all along
            w[:] = at(np.broadcast_to(self.rest_points(x0), (len(stage), self.nb, 3)))
        wall0 = time.perf_counter()
        X, Y = self._run(x0, self._params(us, w, dt))
        passes, change = 1, math.inf
        while spatial and change >= SPATIAL_WIND_TOL and passes < MAX_SPATIAL_PASSES:
            # the bodies' path of the pass before, midpoints between
            p_steps = np.asarray(self._points_map(X.T), dtype=float).T.reshape(n + 1, self.nb, 3)
            path = np.empty((len(stage), self.nb, 3))
            path[0::2] = p_steps
            path[1::2] = 0.5 * (p_steps[:-1] + p_steps[1:])
            w_new = at(path)
            change = float(np.max(np.abs(w_new - w)))
            w[:] = w_new
            X, Y = self._run(x0, self._params(us, w, dt))
            passes += 1
        if spatial and change >= SPATIAL_WIND_TOL:
            log.warning("fast path: the wind sampled along the path still changed by %.3g m/s "
                        "after %d passes (tolerance %.3g m/s)", change, passes, SPATIAL_WIND_TOL)
        wall = time.perf_counter() - wall0
        if not np.all(np.isfinite(X)):
            k = int(np.argwhere(~np.isfinite(X))[0, 0])
            raise SimulationError(f"the state became non-finite at t = {ts[k]} s "
                                  f"(dt = {self.dt} s may be too large)")
        nq = self.crane.nq
        hook = Y[:, :3].copy()
        # the wind at the hook, as crane_pin.simulate reports it
        w_hook = np.zeros((n + 1, 2)) if wind is None else wind_along(wind, ts, hook)
        traj = Trajectory(t=ts, q=X[:, :nq].copy(), v=X[:, nq:].copy(), u=us, wind=w_hook,
                          hook=hook, sway=Y[:, 3:5].copy(), energy=Y[:, 5].copy(),
                          joint_names=self.crane.joint_names, actuators=list(self.crane.actuators))
        traj.info.update({"crane": self.crane.name, "source": self.crane.source, "dt": dt,
                          "control_dt": dt, "wind": repr(wind), "controller": "open loop",
                          "engine": "fast" if self.compiled else "casadi-vm",
                          "spatial_passes": passes,
                          "spatial_wind_change": change if spatial else 0.0,
                          "wall_time_s": wall,
                          "real_time_factor": duration / wall if wall > 0 else math.inf})
        return traj

    @staticmethod
    def _params(us: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
        """Loop parameters ``(n_p, n)``: per step ``u``, the winds ``(2 n_bodies)`` at ``t``,
        ``t + h/2`` and ``t + h`` from the stage winds ``w`` ``(2 n + 1, n_bodies, 2)``, ``h``."""
        flat = w.reshape(len(w), -1)
        n = len(us) - 1
        return np.hstack([us[:n], flat[0:-1:2], flat[1::2], flat[2::2], np.full((n, 1), dt)]).T

    def _run(self, x: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States ``(n + 1, nx)`` and outputs ``(n + 1, 6)`` of the steps of ``params``
        ``(n_p, n)`` from ``x``, ``chunk`` steps per compiled call."""
        n = params.shape[1]
        xs, ys = [x[:, None]], [self._outputs(x).full()]
        for start in range(0, n, self.chunk):
            block = params[:, start:start + self.chunk]
            used = block.shape[1]
            if used < self.chunk:  # pad with the last column; the extra steps are cut
                block = np.hstack([block, np.repeat(block[:, -1:], self.chunk - used, axis=1)])
            X, Y = self._loop(x, block)
            X, Y = X.full()[:, :used], Y.full()[:, :used]
            xs.append(X)
            ys.append(Y)
            x = X[:, -1]
        return np.hstack(xs).T, np.hstack(ys).T

    def rest_points(self, x: np.ndarray) -> np.ndarray:
        """World positions ``(n_bodies, 3)`` [m] of the drag bodies at rest in the configuration
        of ``x``: the ropes hanging straight (rope joints zero) and no motion; where a wind that
        varies in space is sampled."""
        rest = np.concatenate([x[: self.crane.nq], np.zeros(self.crane.nv)])
        rest[[self.crane.q_index(j) for j in self.crane.roles.rope_joints]] = 0.0
        return np.asarray(self._points(rest), dtype=float).reshape(self.nb, 3)

    def step(self, x: np.ndarray) -> float:
        """Longest step [s] of a run from ``x``: ``dt``, or the default step as
        :func:`crane_pin.simulation.simulate` computes it, at rest with the rope hanging
        (cached per configuration)."""
        if self.dt is not None:
            return self.dt
        rest = np.concatenate([x[: self.crane.nq], np.zeros(self.crane.nv)])
        rest[[self.crane.q_index(j) for j in self.crane.roles.rope_joints]] = 0.0
        key = rest.tobytes()
        if key not in self._default_steps:
            dyn, zero = self._dynamics, np.zeros(self.nu)
            self._default_steps[key] = default_step(lambda s: dyn.rhs(0.0, s, zero, None), rest)
        return self._default_steps[key]

    def _inputs(self, u: np.ndarray | None, n: int) -> np.ndarray:
        """``(n + 1, nu)`` motor forces, clipped to the limits (the last row repeats)."""
        if u is None:
            return np.zeros((n + 1, self.nu))
        arr = np.asarray(u, dtype=float)
        if arr.shape == (self.nu,):
            arr = np.tile(arr, (n, 1))
        if arr.shape != (n, self.nu):
            raise SimulationError(f"u: expected ({self.nu},) or ({n}, {self.nu}) forces, got "
                                  f"{arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise SimulationError("u: non-finite motor force")
        arr = np.clip(arr, -self.crane.force_limits, self.crane.force_limits)
        return np.vstack([arr, arr[-1:]])

    def __repr__(self) -> str:
        dt = "default" if self.dt is None else f"{self.dt:.4g} s"
        return (f"FastSimulator({self.crane.name!r}, dt={dt}, chunk={self.chunk}, "
                f"compiled={self.compiled})")
