"""The compiled engine of the simulator: Dormand–Prince steps of the CasADi twin, in C.

One trial step of :mod:`crane_pin.simulation.dopri` (six stages of the twin
``ẋ = f(x, u, w)`` of :func:`crane_pin.symbolic.casadi_crane_dynamics`, the 5th-order solution,
the scaled error and the dense-output coefficients) is generated as C, and in a steady wind so is
a whole batch of trial steps with the step control (:func:`_segment_function`), which runs a
control interval with no Python in the step loop. All of a crane's kernels are one library,
compiled once and cached on disk (:func:`crane_pin.symbolic.codegen.compile_functions`). Python
keeps the controller and the wind (and, in a varying wind, the step control), and calls the
library through CasADi's zero-copy buffers (a few µs a call, where an ordinary call of a CasADi
Function from Python costs 40–200 µs).

The wind enters as a parameter: for each stage, the horizontal wind at each drag body, evaluated
in numpy by :meth:`WindField.velocity_at` at the stage's time and at the body's position
extrapolated from the start of the step (``p + c_i h ṗ``; the Pinocchio path evaluates it at the
stage's own position, the two differ by ``O(h²)`` in position, which only a spatially varying
field notices). A field that is the same everywhere is sampled once per step for all stages.
"""

from __future__ import annotations

import weakref
from pathlib import Path

import casadi as ca
import numpy as np

from crane_pin.model.crane import Crane
from crane_pin.simulation.dopri import C, dopri_stages, error_and_dense, next_steps
from crane_pin.simulation.winds import is_height_independent, wind_along
from crane_pin.symbolic.aba import kinematics_sx
from crane_pin.symbolic.codegen import compile_functions
from crane_pin.symbolic.twin import casadi_crane_dynamics
from crane_pin.wind.base import WindField
from crane_pin.wind.constant import ConstantWind


def crane_outputs_sx(crane: Crane, x: ca.SX) -> ca.SX:
    """``[hook (3) [m]; sway_x, sway_y [rad]; energy [J]]`` of the state ``x = [q; v]`` in SX.

    The symbolic equal of :meth:`Crane.hook_position`, :meth:`Crane.sway_angles` and
    :meth:`Crane.energy`: ``E = Σ_i ½ v_iᵀ I_i v_i − Σ_i m_i gᵀ c_i`` over the bodies, with
    ``v_i`` the spatial velocity and ``I_i`` the spatial inertia of body i in its joint frame
    and ``c_i`` its centre of mass in the world.
    """
    model = crane.model
    q, v = x[: model.nq], x[model.nq:]
    kin = kinematics_sx(model, q, v)
    hook = kin.world[crane.hook_joint - 1].act_point(ca.SX(ca.DM(crane.hook_point)))
    d = hook - kin.world[crane.suspension_joint - 1].translation
    gravity = ca.DM(model.gravity.linear)
    energy = ca.SX(0)
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        vi = kin.velocity[i - 1]
        energy += 0.5 * ca.dot(vi, ca.DM(inertia.matrix()) @ vi)
        com = kin.world[i - 1].act_point(ca.SX(ca.DM(inertia.lever)))
        energy -= inertia.mass * ca.dot(gravity, com)
    return ca.vertcat(hook, ca.atan2(d[0], -d[2]), ca.atan2(d[1], -d[2]), energy)


def drag_points_sx(crane: Crane, x: ca.SX) -> ca.SX:
    """``[hook (3); p_b (3 n_b); ṗ_b (3 n_b)]``: the hook and the world positions [m] and
    velocities [m/s] of the drag points, ``b`` in :attr:`Crane.drag_bodies` order."""
    model = crane.model
    kin = kinematics_sx(model, x[: model.nq], x[model.nq:])
    hook = kin.world[crane.hook_joint - 1].act_point(ca.SX(ca.DM(crane.hook_point)))
    pos, vel = [], []
    for body in crane.drag_bodies:
        k, point = body.joint - 1, ca.SX(ca.DM(np.asarray(body.point, dtype=float)))
        pos.append(kin.world[k].act_point(point))
        local = kin.velocity[k]
        vel.append(kin.world[k].rotation @ (local[:3] + ca.cross(local[3:], point)))
    return ca.vertcat(hook, *pos, *vel)


class _Buffered:
    """A CasADi Function called through preallocated numpy arrays (zero-copy buffers)."""

    def __init__(self, f: ca.Function) -> None:
        self._buffer, self._call = f.buffer()
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self._buffer.set_res(i, memoryview(r))

    def __call__(self) -> None:
        self._call()


class CompiledStepper:
    """Dormand–Prince trial steps of the compiled twin (a :class:`~crane_pin.simulation.dopri.
    Stepper`), with the wind of a :class:`WindField` at the drag bodies.

    Parameters
    ----------
    crane : Crane
    wind : WindField or None
        ``None``: still air.
    rtol, atol : float
        Tolerances of the error test.
    rho, coulomb_velocity : float
        Air density [kg/m³] and Coulomb smoothing velocity, as in :class:`CraneDynamics`.
    cache_dir : str or Path, optional
        Library cache (default :func:`crane_pin.symbolic.codegen.default_cache_dir`).

    Raises
    ------
    crane_pin.exceptions.SymbolicError
        If the twin cannot be built (joint types, ``nq != nv``) or compiled (no C compiler).
    """

    def __init__(self, crane: Crane, wind: WindField | None, rtol: float, atol: float,
                 rho: float, coulomb_velocity: float,
                 cache_dir: str | Path | None = None) -> None:
        self.crane, self.wind = crane, wind
        self.rtol, self.atol = rtol, atol
        kernels = _kernels(crane, rho, coulomb_velocity, cache_dir)
        self._f, self._step, self._probe, self._outputs = (_Buffered(k) for k in kernels[:4])
        nb = len(crane.drag_bodies)
        self.nx, self.nu, self.nb = crane.nq + crane.nv, len(crane.actuator_v_indices), nb
        self._uniform = is_height_independent(wind)
        p = self._step.args[2]
        p[self.nu + 1], p[self.nu + 2] = rtol, atol
        self._stage_wind = p[self.nu + 3:].reshape(6, nb, 2)
        # a steady uniform wind is written into the parameters once
        self._steady = wind is None or (self._uniform and isinstance(wind, ConstantWind))
        if self._steady:
            steady = np.zeros(2) if wind is None else np.asarray(wind.velocity(0.0, 10.0), float)
            self._stage_wind[:] = steady
            self._f.args[2].reshape(nb, 2)[:] = steady
        # in a steady wind whole batches of trial steps run in C (:meth:`segment`)
        self.segment = None
        if self._steady:
            self._segment = _Buffered(kernels[4])
            q = self._segment.args[1]
            q[self.nu + 1], q[self.nu + 2] = rtol, atol
            q[self.nu + 4:] = np.tile(steady, nb)
            self.segment = self._run_segment
        self._c = np.array(C[1:])
        self._dense = self._step.res[3].reshape(5, -1)
        # positions and velocities of the drag points at the current state (for the wind)
        self._points = np.zeros((nb, 3))
        self._velocities = np.zeros((nb, 3))

    def _look(self, x: np.ndarray) -> None:
        probe = self._probe
        probe.args[0][:] = x
        probe()
        r = probe.res[0]
        self._points[:] = r[3:3 + 3 * self.nb].reshape(-1, 3)
        self._velocities[:] = r[3 + 3 * self.nb:].reshape(-1, 3)

    def hook(self, x: np.ndarray) -> np.ndarray:
        """Hook position [m] at ``x``."""
        self._look(x)
        return self._probe.res[0][:3].copy()

    def derivative(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        self._look(x)
        f = self._f
        f.args[0][:] = x
        f.args[1][:] = u
        if not self._steady:
            w = (self.wind.sample(np.array([t]))[0] if self._uniform
                 else self.wind.velocity_at(t, self._points))
            f.args[2].reshape(self.nb, 2)[:] = w
        f()
        return f.res[0].copy()

    def attempt(self, t: float, x: np.ndarray, k1: np.ndarray, u: np.ndarray,
                h: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        step = self._step
        step.args[0][:] = x
        step.args[1][:] = k1
        p = step.args[2]
        p[: self.nu] = u
        p[self.nu] = h
        if not self._steady:
            times = t + self._c * h
            if self._uniform:
                self._stage_wind[:] = np.asarray(self.wind.sample(times), float)[:, None, :]
            else:
                points = self._points + (self._c * h)[:, None, None] * self._velocities
                self._stage_wind[:] = wind_along(self.wind, np.repeat(times, self.nb),
                                                 points.reshape(-1, 3)).reshape(6, self.nb, 2)
        step()
        res = step.res  # views of the output buffers: the driver copies what it keeps
        return res[0], res[1], float(res[2][0]), self._dense

    def _run_segment(self, state: np.ndarray, u: np.ndarray, t_stop: float,
                     max_step: float) -> tuple[np.ndarray, np.ndarray, int]:
        """One batch of trial steps (:func:`_segment_function`): the new driver state, the accepted
        steps' rows ``[t, h, r_1 … r_5]`` and the number of trials made."""
        seg = self._segment
        seg.args[0][:] = state
        p = seg.args[1]
        p[: self.nu] = u
        p[self.nu], p[self.nu + 3] = t_stop, max_step
        seg()
        rows = seg.res[1].reshape(SEGMENT_TRIALS, -1)
        kept = rows[:, 1] > 0.5
        return seg.res[0].copy(), rows[kept, 2:].copy(), int(np.count_nonzero(rows[:, 0] > 0.5))

    def accept(self) -> None:
        """The drag points of the accepted ``x⁺`` come with the step (for the next winds)."""
        if self._uniform:
            return
        r = self._step.res[4]
        self._points[:] = r[3:3 + 3 * self.nb].reshape(-1, 3)
        self._velocities[:] = r[3 + 3 * self.nb:].reshape(-1, 3)

    def outputs(self, xs: np.ndarray) -> np.ndarray:
        """``(len(xs), 6)``: hook (3) [m], sway_x, sway_y [rad], energy [J] of each state."""
        out = np.empty((len(xs), 6))
        f = self._outputs
        for i, x in enumerate(xs):
            f.args[0][:] = x
            f()
            out[i] = f.res[0]
        return out


#: Trial steps per call of the compiled segment (a call past the boundary idles the rest).
SEGMENT_TRIALS = 16

#: Kernels built in this process, per crane object and physics constants.
_BUILT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _kernels(crane: Crane, rho: float, coulomb_velocity: float,
             cache_dir: str | Path | None) -> tuple[ca.Function, ...]:
    """The compiled kernels of a crane, built or loaded from the disk cache once per process."""
    key = (float(rho), float(coulomb_velocity), None if cache_dir is None else str(cache_dir))
    built = _BUILT.setdefault(crane, {})
    if key not in built:
        built[key] = _build_kernels(crane, rho, coulomb_velocity, cache_dir)
    return built[key]


def _segment_function(f_sx: ca.Function, crane: Crane) -> ca.Function:
    """Up to :data:`SEGMENT_TRIALS` trial steps with step control in a steady wind, in C.

    ``segment(s, p) -> (s⁺, rows)`` with the driver's state ``s = [x; k1; t; h; err_prev;
    last_rejected; done]`` and ``p = [u; t_stop; rtol; atol; max_step; w (2 n_b)]``; each trial
    does what one pass of the Python loop of :func:`crane_pin.simulation.dopri.integrate` does
    (land on ``t_stop``, accept or reject, :func:`~crane_pin.simulation.dopri.next_steps`), and
    once ``t_stop`` is reached the remaining trials leave ``s`` unchanged. ``rows`` holds per
    trial ``[active; accepted; t; h; r_1 … r_5]``.
    """
    nx, nu, nb = crane.nq + crane.nv, len(crane.actuator_v_indices), len(crane.drag_bodies)
    s = ca.MX.sym("s", 2 * nx + 5)
    p = ca.MX.sym("p", nu + 4 + 2 * nb)
    x, k1 = s[:nx], s[nx:2 * nx]
    t, h, err_prev, last_rejected, done = (s[2 * nx + i] for i in range(5))
    u, t_stop, rtol, atol, max_step = p[:nu], p[nu], p[nu + 1], p[nu + 2], p[nu + 3]
    w = ca.reshape(p[nu + 4:], 2, nb)
    h_try = ca.fmin(h, max_step)
    landed = t + 1.01 * h_try >= t_stop
    h_try = ca.if_else(landed, t_stop - t, h_try)
    x_new, ks = dopri_stages(lambda i, xi: f_sx(xi, u, w), x, k1, h_try)
    err, r = error_and_dense(x, x_new, ks, h_try, ca.sumsqr,
                             lambda a, b: ca.fmax(ca.fabs(a), ca.fabs(b)), rtol, atol, nx)
    err = ca.if_else(err <= 1e10, err, 1e10)  # NaN or inf: reject and shrink hard
    h_accept, h_reject, err_accept = next_steps(h_try, err, err_prev, last_rejected, ca.fmin,
                                                ca.fmax, ca.if_else)
    active = 1 - done
    accepted = (err <= 1) * active
    s_next = ca.vertcat(
        ca.if_else(accepted, x_new, x), ca.if_else(accepted, ks[6], k1),
        ca.if_else(accepted, ca.if_else(landed, t_stop, t + h_try), t),
        ca.if_else(active, ca.if_else(accepted, h_accept, h_reject), h),
        ca.if_else(accepted, err_accept, err_prev),
        ca.if_else(active, 1 - accepted, last_rejected), ca.fmax(done, accepted * landed))
    trial = ca.Function("crane_dopri_trial", [s, p],
                        [s_next, ca.vertcat(active, accepted, t, h_try, *r)])
    states, rows = trial.mapaccum("crane_dopri_trials", SEGMENT_TRIALS)(
        s, ca.repmat(p, 1, SEGMENT_TRIALS))
    return ca.Function("crane_dopri_segment", [s, p], [states[:, -1], rows])


def _build_kernels(crane: Crane, rho: float, coulomb_velocity: float,
                   cache_dir: str | Path | None) -> tuple[ca.Function, ...]:
    """The compiled ``f(x, u, w)``, trial step, drag-point probe, outputs and segment of a
    crane."""
    f_sx = casadi_crane_dynamics(crane, rho, coulomb_velocity, wind_per_body=True)
    nx, nu, nb = crane.nq + crane.nv, len(crane.actuator_v_indices), len(crane.drag_bodies)
    xs = ca.SX.sym("x", nx)
    probe_sx = ca.Function("crane_probe", [xs], [drag_points_sx(crane, xs)])
    outputs_sx = ca.Function("crane_outputs", [xs], [crane_outputs_sx(crane, xs)])

    x, k1 = ca.MX.sym("x", nx), ca.MX.sym("k1", nx)
    p = ca.MX.sym("p", nu + 3 + 12 * nb)  # u, h, rtol, atol, wind (2 nb) at stages 2…7
    u, h, rtol, atol = p[:nu], p[nu], p[nu + 1], p[nu + 2]

    def stage(i: int, xi: ca.MX) -> ca.MX:
        w = ca.reshape(p[nu + 3 + 2 * nb * (i - 1): nu + 3 + 2 * nb * i], 2, nb)
        return f_sx(xi, u, w)

    x_new, ks = dopri_stages(stage, x, k1, h)
    err, r = error_and_dense(x, x_new, ks, h, ca.sumsqr,
                             lambda a, b: ca.fmax(ca.fabs(a), ca.fabs(b)), rtol, atol, nx)
    step = ca.Function("crane_dopri_step", [x, k1, p],
                       [x_new, ks[6], err, ca.vertcat(*r), probe_sx(x_new)])
    segment = _segment_function(f_sx, crane)
    # one library, one compiler run: the twin is generated once and called by the others
    step, f, probe, outputs, segment = compile_functions(
        [step, f_sx, probe_sx, outputs_sx, segment], cache_dir)
    return f, step, probe, outputs, segment
