"""The compiled engine of the simulator: the Dormand–Prince loop of the CasADi twin, in C.

The twin ``ẋ = f(x, u, w)`` of :func:`crane_pin.symbolic.casadi_crane_dynamics`, the drag-point
probe and the outputs are generated as C by CasADi; a hand-written C driver
(:func:`_driver_source`, generated from the tableau and the step control of
:mod:`crane_pin.simulation.dopri`, so the numbers have one source) runs the trial steps of
:func:`crane_pin.simulation.dopri.integrate` — the six stages, the scaled error, the accept/reject
decision and the PI controller, the continuous extension (each row of the trajectory is written
from it as the step that holds it is accepted) — up to the next controller instant in one call,
with no Python in the step loop. All of a crane's code is one library, compiled once
and cached on disk (:func:`crane_pin.symbolic.codegen.compile_library`), the driver loaded with
``ctypes``, the CasADi functions through their zero-copy buffers (a few µs a call, where an
ordinary call of a CasADi Function from Python costs 40–200 µs).

The wind enters as a parameter: for each stage, the horizontal wind at each drag body. A steady
uniform wind is written once. Any other field is evaluated in Python (turbulence through its C
lattice lookup, :mod:`crane_pin.wind.kernel`) by :meth:`WindField.velocity_at` (through
:func:`~crane_pin.simulation.winds.wind_along`) from a
callback the driver makes once per trial step, at the stages' times and at the bodies' positions
extrapolated from the start of the step (``p + c_i h ṗ + ½ (c_i h)² p̈``,
:func:`drag_accelerations_sx`; the Pinocchio path evaluates it at the stage's own position, the
two differ by ``O(h³)`` in position, which only a spatially varying field notices). A field that
is the same everywhere is sampled at the stages' times only.
"""

from __future__ import annotations

import ctypes
import hashlib
import platform
import weakref
from pathlib import Path

import casadi as ca
import numpy as np

from crane_pin import laws
from crane_pin.dynamics.carriages import Carriages
from crane_pin.exceptions import SimulationError
from crane_pin.model.crane import Crane
from crane_pin.simulation import dopri
from crane_pin.simulation.winds import is_height_independent, wind_along
from crane_pin.symbolic.aba import kinematics_sx
from crane_pin.symbolic.buffered import BufferedFunction
from crane_pin.symbolic.codegen import (
    compile_library,
    known_library,
    remember_library,
)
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
    return ca.vertcat(hook, laws.sway_angles(d), energy)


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


def drag_accelerations_sx(crane: Crane, x: ca.SX, xdot: ca.SX) -> ca.SX:
    """``p̈_b`` (3 n_b): the world accelerations [m/s²] of the drag points at ``x`` moving with
    ``ẋ = xdot``, the directional derivative of :func:`drag_points_sx`'s velocities along it
    (forward mode, ``casadi.jtimes``)."""
    nb = len(crane.drag_bodies)
    return ca.jtimes(drag_points_sx(crane, x)[3 + 3 * nb:], x, xdot)


class CompiledStepper:
    """The Dormand–Prince loop of the compiled twin (an
    :class:`~crane_pin.simulation.dopri.IntervalStepper`), with the wind of a :class:`WindField`
    at the drag bodies.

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
    carriages : Carriages, optional
        The run's brakes and drives (:class:`~crane_pin.dynamics.carriages.Carriages`): their
        modes are part of the library (:func:`_engine_key`), the positions they hold
        (:meth:`~crane_pin.dynamics.carriages.Carriages.hold_positions`, read now) an input
        of it; without braked or driven axes it is the free crane's library.

    Raises
    ------
    crane_pin.exceptions.SymbolicError
        If the twin cannot be built (joint types, ``nq != nv``) or compiled (no C compiler).
    """

    def __init__(self, crane: Crane, wind: WindField | None, rtol: float, atol: float,
                 rho: float, coulomb_velocity: float,
                 cache_dir: str | Path | None = None, *,
                 carriages: Carriages | None = None) -> None:
        self.crane, self.wind = crane, wind
        self.rtol, self.atol = rtol, atol
        held = carriages.held if carriages is not None else ()
        modes = tuple((a.role, a.mode) for a in held)
        f, probe, lib = _kernels(crane, rho, coulomb_velocity, cache_dir, modes)
        self._f, self._probe = BufferedFunction(f), BufferedFunction(probe)
        self._drive, self._outputs_many = lib.crane_dopri_drive, lib.crane_outputs_many
        nb = len(crane.drag_bodies)
        self.nx, self.nu, self.nb = crane.nq + crane.nv, len(crane.actuator_v_indices), nb
        self._nf = self.nu + len(held)  # the twin's input [u; x_h], the hold positions after u
        self._uniform = is_height_independent(wind)
        # the driver's parameters [u; x_h; w (2 n_b); t_stop; rtol; atol; max_step], the state
        # array it was last given (and its address), the rows of accepted steps, the counts
        nf = self._nf
        self._p = np.zeros(nf + 2 * nb + 4)
        self._p[nf + 2 * nb + 1: nf + 2 * nb + 3] = rtol, atol
        if held:  # held for the whole run, as the numeric carriages hold them
            self._p[self.nu:nf] = self._f.args[1][self.nu:] = carriages.hold_positions()
        self._bound = None
        # rows are written into a buffer after the ones already handed out, and a full buffer is
        # replaced by a fresh one, so the views :meth:`segment` returns stay valid (no copies)
        self._width = 2 + 5 * self.nx  # [t, h, r_1 … r_5]; [t, h] once the driver samples
        self._rows = np.empty((0, self._width))
        self._used = 0
        self._sample_times = self._samples = None
        # the driver's one argument (a ctypes call costs ~0.3 µs an argument): the control block
        # [s, p, rows, capacity, max_trials, one_step, fresh, exchange, wind, accepted, trials,
        # sample times, their number, the next one, samples] of addresses and counts (the
        # layout of ``crane_dopri_drive``)
        self._ctl = (ctypes.c_longlong * 15)()
        self._ctl_at = ctypes.addressof(self._ctl)
        # a steady uniform wind is written into the parameters once; any other is asked for by
        # the driver at every trial step (:meth:`_stage_winds`) through this exchange buffer:
        # [t; h; points (6, n_b, 3) [m]; winds (6, n_b, 2) [m/s]] of stages 2 … 7
        self._steady = wind is None or (self._uniform and isinstance(wind, ConstantWind))
        self._exchange = np.zeros(2 + 30 * nb)
        self._stage_points = self._exchange[2: 2 + 18 * nb].reshape(6, nb, 3)
        self._stage_wind = self._exchange[2 + 18 * nb:].reshape(6, nb, 2)
        self._c = np.array(dopri.C[1:])
        self._callback = None
        self._callback_error: BaseException | None = None
        if self._steady:
            steady = np.zeros(2) if wind is None else np.asarray(wind.velocity(0.0, 10.0), float)
            self._p[nf: nf + 2 * nb] = np.tile(steady, nb)
            self._f.args[2].reshape(nb, 2)[:] = steady
        else:
            self._callback = _WIND_CALLBACK(self._stage_winds)
        callback = None if self._callback is None else ctypes.cast(self._callback,
                                                                   ctypes.c_void_p).value
        self._ctl[1], self._ctl[7], self._ctl[8] = (self._p.ctypes.data,
                                                    self._exchange.ctypes.data, callback or 0)
        # positions of the drag points at the current state (for the wind of k1)
        self._points = np.zeros((nb, 3))

    def _look(self, x: np.ndarray) -> None:
        probe = self._probe
        probe.args[0][:] = x
        probe()
        r = probe.res[0]
        self._points[:] = r[3:3 + 3 * self.nb].reshape(-1, 3)

    def hook(self, x: np.ndarray) -> np.ndarray:
        """Hook position [m] at ``x``."""
        self._look(x)
        return self._probe.res[0][:3].copy()

    def derivative(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        f = self._f
        f.args[0][:] = x
        f.args[1][:self.nu] = u
        if not self._steady:
            if self._uniform:
                w = self.wind.sample(np.array([t]))[0]
            else:
                self._look(x)
                w = self.wind.velocity_at(t, self._points)
            f.args[2].reshape(self.nb, 2)[:] = w
        f()
        return f.res[0].copy()

    def _stage_winds(self) -> int:
        """The driver's callback: the winds of stages 2 … 7 of the trial step from ``t`` with
        ``h`` at the extrapolated drag points (all in the exchange buffer); 1 on an error (kept
        for :meth:`segment` to raise)."""
        try:
            t, h = self._exchange[0], self._exchange[1]
            times = t + self._c * h
            if self._uniform:
                self._stage_wind[:] = np.asarray(self.wind.sample(times), float)[:, None, :]
            else:
                self._stage_wind[:] = wind_along(self.wind, np.repeat(times, self.nb),
                                                 self._stage_points.reshape(-1, 3)
                                                 ).reshape(6, self.nb, 2)
            return 0
        except BaseException as exc:  # noqa: BLE001 - re-raised by segment, outside the C frame
            self._callback_error = exc
            return 1

    def segment(self, state: np.ndarray, u: np.ndarray, t_stop: float, max_step: float,
                max_trials: int, one_step: bool,
                fresh: bool = False) -> tuple[np.ndarray, int, int]:
        """Trial steps from ``state`` (``[x; k1; t; h; err_prev; last_rejected]``, a contiguous
        float array updated in place) up to ``t_stop`` [s], ``k1`` first computed at ``x`` and
        ``u`` if ``fresh`` (a new controller instant): the accepted steps' rows
        ``[t, h, r_1 … r_5]`` (``[t, h]`` after :meth:`bind_samples`; a view of the engine's
        buffer, never written again), the number of trials made and the driver's status
        (:data:`~crane_pin.simulation.dopri.LANDED` …).
        """
        nx, nu, nb = self.nx, self._nf, self.nb
        if state is not self._bound:
            # the driver reads and writes the array by address: refuse any other layout
            if not (isinstance(state, np.ndarray) and state.dtype == np.float64
                    and state.flags.c_contiguous and state.flags.writeable
                    and state.shape == (2 * nx + 4,)):
                raise SimulationError(f"compiled engine: the state must be a writable contiguous "
                                      f"float64 array of {2 * nx + 4} values, got "
                                      f"{getattr(state, 'dtype', type(state).__name__)} "
                                      f"{getattr(state, 'shape', '')}")
            self._bound, self._ctl[0] = state, state.ctypes.data
        if fresh and not self._steady:  # the wind at the bodies' own positions, from Python
            state[nx:2 * nx] = self.derivative(float(state[2 * nx]), state[:nx], u)
        used = self._used
        if used == len(self._rows):
            self._rows, self._used, used = np.empty((ROWS_PER_BUFFER, self._width)), 0, 0
            self._rows_at, self._row_bytes = self._rows.ctypes.data, self._rows.strides[0]
        p, ctl = self._p, self._ctl
        p[:self.nu] = u
        p[nu + 2 * nb], p[nu + 2 * nb + 3] = t_stop, max_step
        ctl[2], ctl[3] = self._rows_at + used * self._row_bytes, ROWS_PER_BUFFER - used
        ctl[4], ctl[5], ctl[6] = max_trials, one_step, fresh and self._steady
        status = self._drive(self._ctl_at)
        if status == dopri.CALLBACK_FAILED:
            error, self._callback_error = self._callback_error, None
            if not isinstance(error, Exception):  # Ctrl-C or an exit: not a wind error
                raise error
            raise SimulationError(f"the wind could not be evaluated at t = "
                                  f"{state[2 * nx]:.6g} s: {error}") from error
        accepted, trials = ctl[9], ctl[10]
        self._used = used + accepted
        return self._rows[used:used + accepted], trials, status

    def bind_samples(self, times: np.ndarray) -> np.ndarray:
        """Have the driver write the states at ``times`` [s] (increasing) from each accepted
        step's continuous extension as it goes, the rule of
        :meth:`~crane_pin.simulation.dopri.AdaptiveRun.sample` in the same arithmetic, instead of
        keeping every step's dense coefficients (``5 nx`` values a step: for the 8-link chain
        5 MB per 20 s, written, copied and read back once); :meth:`segment`'s rows are then
        ``[t, h]``. Returns the ``(len(times), nx)`` array it fills, :attr:`sampled` rows so
        far."""
        times = np.array(times, dtype=float)  # a contiguous copy, kept while the driver reads it
        samples = np.full((len(times), self.nx), np.nan)
        self._sample_times, self._samples = times, samples
        ctl = self._ctl
        ctl[11], ctl[12], ctl[13], ctl[14] = (times.ctypes.data, len(times), 0,
                                              samples.ctypes.data)
        self._width = 2
        self._rows, self._used = np.empty((0, 2)), 0
        return samples

    @property
    def sampled(self) -> int:
        """Rows of the :meth:`bind_samples` array written so far."""
        return self._ctl[13]

    def outputs(self, xs: np.ndarray) -> np.ndarray:
        """``(len(xs), 6)``: hook (3) [m], sway_x, sway_y [rad], energy [J] of each state."""
        xs = np.ascontiguousarray(xs, dtype=float)
        if xs.ndim != 2 or xs.shape[1] != self.nx:
            raise SimulationError(f"compiled engine: outputs need states (n, {self.nx}), got "
                                  f"{xs.shape}")
        out = np.empty((len(xs), 6))
        if self._outputs_many(xs.ctypes.data, len(xs), out.ctypes.data) != 0:
            raise SimulationError("compiled engine: out of memory evaluating the outputs")
        return out


#: Rows of accepted steps per buffer (a full one makes the driver return; it is called again).
ROWS_PER_BUFFER = 1024

#: ``int wind(void)``: the driver's wind callback.
_WIND_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int)

#: Kernels built in this process, per crane object and physics constants.
_BUILT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _kernels(crane: Crane, rho: float, coulomb_velocity: float,
             cache_dir: str | Path | None, modes: tuple[tuple[str, str], ...] = ()) -> tuple:
    """The compiled kernels of a crane, built or loaded from the disk cache once per process
    (``modes``: :func:`_build_kernels`)."""
    key = (float(rho), float(coulomb_velocity), None if cache_dir is None else str(cache_dir),
           modes)
    built = _BUILT.setdefault(crane, {})
    if key not in built:
        built[key] = _build_kernels(crane, rho, coulomb_velocity, cache_dir, modes)
    return built[key]


def _c_array(values: list[float] | tuple[float, ...]) -> str:
    return "{" + ", ".join(repr(float(v)) for v in values) + "}"


def _c_sum(terms: list[tuple[str, int]], first: str | None = None) -> str:
    """C of ``first + c_1 k_j1[n] + c_2 k_j2[n] + …`` summed left to right (the order of the
    numpy code; C's ``+`` associates to the left), ``terms`` the ``(coefficient, j)`` pairs."""
    parts = ([first] if first else []) + [f"{c} * k{j}[n]" for c, j in terms]
    return " + ".join(parts)


def _trial_source() -> tuple[str, str, str]:
    """C of one trial's six stages and error sum, of its dense-output row and of one sample of
    its continuous extension at ``th`` (``th1 = 1 − th``), unrolled from the tableau:
    the zero coefficients of :data:`dopri.A`, :data:`dopri.E`, :data:`dopri.D` are left out at
    generation time and the others are constants, so each stage is one loop over the state
    (the compiler vectorises it) instead of a loop over a coefficient table per element."""
    lines = []
    for i in range(1, 7):
        terms = [(f"ha{i}{j}", j) for j, a in enumerate(dopri.A[i]) if a != 0.0]
        decl = ", ".join(f"ha{i}{j} = h_try * {a!r}" for j, a in enumerate(dopri.A[i])
                         if a != 0.0)
        target = "xn" if i == 6 else "xi"  # the argument of stage 7 is the 5th-order solution
        wind = f"wind ? winds + {(i - 1) * 2} * CP_NB : w_steady"
        lines += [f"    {{ const casadi_real {decl};",
                  f"      for (n = 0; n < CP_NX; ++n) {target}[n] = {_c_sum(terms, 'x[n]')}; }}",
                  f"    cp_eval(crane_dynamics, &m->wk, {target}, u, {wind}, k{i});"]
    e_terms = [(f"he{j}", j) for j, c in enumerate(dopri.E) if c != 0.0]
    e_decl = ", ".join(f"he{j} = h_try * {c!r}" for j, c in enumerate(dopri.E) if c != 0.0)
    d_terms = [(repr(d), j) for j, d in enumerate(dopri.D) if d != 0.0]
    lines += [f"    {{ const casadi_real {e_decl};",
              "      sum = 0.0;",
              "      for (n = 0; n < CP_NX; ++n) {",
              f"        casadi_real e = {_c_sum(e_terms)};",
              "        casadi_real q = e / (atol + rtol * fmax(fabs(x[n]), fabs(xn[n])));",
              "        sum += q * q;",
              "      } }"]
    trial = "\n".join(lines)
    dense = "\n".join([
        "      for (n = 0; n < CP_NX; ++n) {",
        "        casadi_real diff = xn[n] - x[n], spline = h_try * k0[n] - diff;",
        f"        casadi_real r5 = {_c_sum(d_terms)};",
        "        row[2 + n] = x[n];",
        "        row[2 + CP_NX + n] = diff;",
        "        row[2 + 2 * CP_NX + n] = spline;",
        "        row[2 + 3 * CP_NX + n] = diff - h_try * k6[n] - spline;",
        "        row[2 + 4 * CP_NX + n] = h_try * r5;",
        "      }"])
    # dopri.dense_value of the same coefficients: r_1 + θ (r_2 + (1 − θ) (r_3 + θ (r_4 + …)))
    sample = "\n".join([
        "          for (n = 0; n < CP_NX; ++n) {",
        "            casadi_real diff = xn[n] - x[n], spline = h_try * k0[n] - diff;",
        f"            casadi_real r5 = h_try * ({_c_sum(d_terms)});",
        "            casadi_real r4 = diff - h_try * k6[n] - spline;",
        "            out[n] = x[n] + th * (diff + th1 * (spline + th * (r4 + th1 * r5)));",
        "          }"])
    return trial, dense, sample


def _driver_source(nx: int, nu: int, nb: int, functions: list[ca.Function]) -> str:
    """C of the Dormand–Prince driver and the batched outputs, calling the generated
    ``crane_dynamics``, ``crane_probe`` and ``crane_outputs`` (``functions``, for their work
    sizes).

    ``int crane_dopri_drive(ctl)``, ``ctl`` the control block ``[s, p, rows, capacity,
    max_trials, one_step, fresh, exchange, wind, accepted, trials, sample times, their number,
    the next one, samples]`` (addresses and counts as 64-bit integers; ``fresh``: first
    ``k1 = f(x, u, w)`` in the steady wind; the driver writes ``accepted``, ``trials`` and the
    next sample; no samples address: rows of dense coefficients), does what the trial loop
    of :func:`crane_pin.simulation.dopri.integrate` does (land on ``t_stop``, the error test,
    :func:`~crane_pin.simulation.dopri.next_steps`) until it lands,
    until one step is accepted (``one_step``), or until ``capacity`` rows or ``max_trials``
    trials; it returns the status (:data:`crane_pin.simulation.dopri.LANDED` …). The arithmetic
    is in the order of the numpy code, so the two loops agree to rounding (the error's sum of
    squares aside, which numpy's ``dot`` may add in another order).
    """
    expo = 0.2 - 0.75 * dopri.BETA
    size = {k: max(getattr(f, f"sz_{k}")() for f in functions) for k in ("arg", "res", "iw", "w")}
    trial, dense, sample = _trial_source()
    return f"""
/* ---- crane_pin.simulation.compiled: the Dormand-Prince driver ---- */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
/* the twin above may fuse multiply-adds; the driver keeps the numpy loop's roundings (the
   first pragma for gcc, the second for compilers that follow C99's) */
#pragma GCC optimize ("fp-contract=off")
#pragma STDC FP_CONTRACT OFF
#define CP_NX {nx}
#define CP_NU {nu}
#define CP_NB {nb}
static const casadi_real cp_c[7] = {_c_array(dopri.C)};

typedef struct {{
  const casadi_real* arg[{size["arg"] + 3}];
  casadi_real* res[{size["res"] + 1}];
  casadi_int iw[{size["iw"] + 1}];
  casadi_real w[{size["w"] + 1}];
}} cp_work;

typedef int (*cp_fun)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);

static int cp_eval(cp_fun fn, cp_work* wk, const casadi_real* a0, const casadi_real* a1,
                   const casadi_real* a2, casadi_real* r0) {{
  wk->arg[0] = a0; wk->arg[1] = a1; wk->arg[2] = a2; wk->res[0] = r0;
  return fn(wk->arg, wk->res, wk->iw, wk->w, 0);
}}

CASADI_SYMBOL_EXPORT long long crane_driver_abi(void) {{ return {engine_abi()}LL; }}

CASADI_SYMBOL_EXPORT int crane_outputs_many(const casadi_real* xs, casadi_int n,
                                            casadi_real* out) {{
  cp_work* wk = (cp_work*) malloc(sizeof(cp_work));
  casadi_int i;
  if (!wk) return 1;
  for (i = 0; i < n; ++i) cp_eval(crane_outputs, wk, xs + i * CP_NX, 0, 0, out + i * 6);
  free(wk);
  return 0;
}}

CASADI_SYMBOL_EXPORT int crane_dopri_drive(casadi_int* ctl) {{
  casadi_real* s = (casadi_real*) (intptr_t) ctl[0];
  const casadi_real* p = (const casadi_real*) (intptr_t) ctl[1];
  casadi_real* rows = (casadi_real*) (intptr_t) ctl[2];
  const casadi_int capacity = ctl[3], max_trials = ctl[4], one_step = ctl[5], fresh = ctl[6];
  casadi_real* exchange = (casadi_real*) (intptr_t) ctl[7];
  int (*wind)(void) = (int (*)(void)) (intptr_t) ctl[8];
  const casadi_real* ts = (const casadi_real*) (intptr_t) ctl[11];
  const casadi_int n_samples = ctl[12];
  casadi_int cursor = ctl[13];
  casadi_real* xs = (casadi_real*) (intptr_t) ctl[14];
  typedef struct {{
    cp_work wk; casadi_real k[6][CP_NX], xi[CP_NX], xn[CP_NX], look[3 + 9 * CP_NB];
  }} mem_t;
  mem_t* m = (mem_t*) malloc(sizeof(mem_t));
  /* x, k1 (k0 here: the stages count from 0) and the buffers never overlap */
  casadi_real *restrict x = s, *restrict k0 = s + CP_NX;
  casadi_real *restrict k1, *restrict k2, *restrict k3, *restrict k4, *restrict k5;
  casadi_real *restrict k6, *restrict xi, *restrict xn;
  casadi_real t = s[2 * CP_NX], h = s[2 * CP_NX + 1], err_prev = s[2 * CP_NX + 2];
  int last_rejected = s[2 * CP_NX + 3] > 0.5, status = -1, landed, i, b, c, n;
  const casadi_real *u = p, *w_steady = p + CP_NU;
  const casadi_real t_stop = p[CP_NU + 2 * CP_NB], rtol = p[CP_NU + 2 * CP_NB + 1];
  const casadi_real atol = p[CP_NU + 2 * CP_NB + 2], max_step = p[CP_NU + 2 * CP_NB + 3];
  casadi_real *points = exchange + 2, *winds = exchange + 2 + 18 * CP_NB;
  casadi_int accepted = 0, trials = 0;
  ctl[9] = 0; ctl[10] = 0;
  if (!m) return {dopri.NO_MEMORY};
  k1 = m->k[0]; k2 = m->k[1]; k3 = m->k[2]; k4 = m->k[3]; k5 = m->k[4]; k6 = m->k[5];
  xi = m->xi; xn = m->xn;
  if (fresh) cp_eval(crane_dynamics, &m->wk, x, u, w_steady, k0);  /* k1 after new forces */
  if (wind) {{  /* [hook; p; dp/dt] and d2p/dt2 of the drag points at the step's start */
    cp_eval(crane_probe, &m->wk, x, 0, 0, m->look);
    cp_eval(crane_probe_acc, &m->wk, x, k0, 0, m->look + 3 + 6 * CP_NB);
  }}
  while (status < 0) {{
    casadi_real h_try, h_free, err, sum, grow, h_accept, h_reject, *row;
    if (accepted >= capacity) {{ status = {dopri.ROWS_FULL}; break; }}
    if (trials >= max_trials) {{ status = {dopri.TOO_MANY_STEPS}; break; }}
    h_try = h_free = fmin(h, max_step);
    landed = t + 1.01 * h_try >= t_stop;  /* land on the boundary, no sliver step after it */
    if (landed) h_try = t_stop - t;
    if (!(h_try > 1e-12 * fmax(1.0, fabs(t)))) {{ status = {dopri.UNDERFLOW}; break; }}
    if (wind) {{
      exchange[0] = t; exchange[1] = h_try;
      for (i = 0; i < 6; ++i)
        for (b = 0; b < CP_NB; ++b)
          for (c = 0; c < 3; ++c)
            points[(i * CP_NB + b) * 3 + c] = m->look[3 + 3 * b + c]
              + (cp_c[i + 1] * h_try) * m->look[3 + 3 * CP_NB + 3 * b + c]
              + (0.5 * (cp_c[i + 1] * h_try) * (cp_c[i + 1] * h_try))
                * m->look[3 + 6 * CP_NB + 3 * b + c];
      if (wind()) {{ status = {dopri.CALLBACK_FAILED}; break; }}
    }}
{trial}
    err = sqrt(sum / CP_NX);
    if (!isfinite(err)) err = 1e10;  /* non-finite trial: reject and shrink hard */
    grow = pow(fmax(err, 1e-10), {expo!r});
    h_accept = h_try / fmin({1 / dopri.FAC_MIN!r}, fmax({1 / dopri.FAC_MAX!r},
                                grow / pow(err_prev, {dopri.BETA!r}) / {dopri.SAFETY!r}));
    if (last_rejected) h_accept = fmin(h_accept, h_try);
    h_reject = h_try / fmin({1 / dopri.FAC_MIN!r}, grow / {dopri.SAFETY!r});
    ++trials;
    if (err <= 1.0) {{
      casadi_real t_new = landed ? t_stop : t + h_try;
      if (!xs) {{
        row = rows + accepted * (2 + 5 * CP_NX);
        row[0] = t; row[1] = h_try;
{dense}
      }} else {{  /* the samples in [t, t_new) (the last one in [t, t_new]) */
        row = rows + accepted * 2;
        row[0] = t; row[1] = h_try;
        while (cursor < n_samples
               && (ts[cursor] < t_new || (cursor == n_samples - 1 && ts[cursor] <= t_new))) {{
          const casadi_real th = fmin(fmax((ts[cursor] - t) / h_try, 0.0), 1.0), th1 = 1 - th;
          casadi_real *restrict out = xs + cursor * CP_NX;
{sample}
          ++cursor;
        }}
      }}
      ++accepted;
      t = t_new;
      memcpy(x, xn, sizeof(m->xn));
      memcpy(k0, k6, sizeof(m->k[5]));
      h = landed ? fmax(h_accept, h_free) : h_accept;  /* a cut step says nothing against h */
      /* nor does its error: the PI memory keeps the last full step's */
      if (!landed || h_try >= h_free) err_prev = fmax(err, 1e-4);
      last_rejected = 0;
      if (wind) {{
        cp_eval(crane_probe, &m->wk, x, 0, 0, m->look);
        cp_eval(crane_probe_acc, &m->wk, x, k0, 0, m->look + 3 + 6 * CP_NB);
      }}
      if (landed) status = {dopri.LANDED};
      else if (one_step) status = {dopri.ONE_STEP};
    }} else {{
      h = h_reject;
      last_rejected = 1;
    }}
  }}
  s[2 * CP_NX] = t; s[2 * CP_NX + 1] = h; s[2 * CP_NX + 2] = err_prev;
  s[2 * CP_NX + 3] = last_rejected;
  ctl[9] = accepted; ctl[10] = trials; ctl[13] = cursor;
  free(m);
  return status;
}}
"""


def _build_kernels(crane: Crane, rho: float, coulomb_velocity: float,
                   cache_dir: str | Path | None,
                   modes: tuple[tuple[str, str], ...] = ()) -> tuple:
    """The compiled ``f(x, u, w)`` and drag-point probe of a crane (CasADi), and its library
    (``ctypes``) with the driver and the batched outputs. ``modes``: ``(role, mode)`` of the
    braked or driven axes, whose brakes and drives the twin then has, ``u`` extended by the
    positions they hold (:func:`~crane_pin.symbolic.twin.casadi_crane_dynamics`); none: the
    free crane's library."""
    # the code that writes the C, as loaded in this process, is part of the key, and the library
    # says which code wrote it: a record written by other code (an older twin or driver, or a
    # key collision) is rebuilt, never driven with another layout
    abi = engine_abi()
    key = _library_key(crane, rho, coulomb_velocity, modes)
    library = known_library(key, cache_dir)
    lib = None if library is None else ctypes.CDLL(str(library))
    if lib is not None and _library_abi(lib) != abi:
        lib = None  # written by other code: build (the source-keyed cache is right by content)
    if lib is None:
        carriages = Carriages(crane, dict(modes)) if modes else None
        f_sx = casadi_crane_dynamics(crane, rho, coulomb_velocity, wind_per_body=True,
                                     carriages=carriages)
        nx, nu, nb = crane.nq + crane.nv, f_sx.nnz_in(1), len(crane.drag_bodies)
        xs = ca.SX.sym("x", nx)
        probe_sx = ca.Function("crane_probe", [xs], [drag_points_sx(crane, xs)])
        outputs_sx = ca.Function("crane_outputs", [xs], [crane_outputs_sx(crane, xs)])
        xdot = ca.SX.sym("xdot", nx)
        accelerations_sx = ca.Function("crane_probe_acc", [xs, xdot],
                                       [drag_accelerations_sx(crane, xs, xdot)])
        functions = [f_sx, probe_sx, outputs_sx, accelerations_sx]
        # one library, one compiler run, named after the twin
        library = compile_library(functions, cache_dir, flags=DRIVER_FLAGS,
                                  extra_source=_driver_source(nx, nu, nb, functions))
        remember_library(key, library, cache_dir)
        lib = ctypes.CDLL(str(library))
    pointer, size = ctypes.c_void_p, ctypes.c_longlong
    lib.crane_dopri_drive.argtypes = [pointer]
    lib.crane_dopri_drive.restype = ctypes.c_int
    lib.crane_outputs_many.argtypes = [pointer, size, pointer]
    lib.crane_outputs_many.restype = ctypes.c_int
    f, probe = (ca.external(name, str(library)) for name in ("crane_dynamics", "crane_probe"))
    return f, probe, lib


#: The modules whose code writes the engine's C (all imported with this one): the twin, its
#: laws, the carriages and buffers, the crane's joint lookups, the tableau, the code generation
#: and the driver. A change to any of them gives new keys (:func:`engine_abi`).
ABI_MODULES = ("crane_pin.laws", "crane_pin.symbolic.aba", "crane_pin.symbolic.joints",
               "crane_pin.symbolic.spatial", "crane_pin.symbolic.twin",
               "crane_pin.symbolic.codegen", "crane_pin.dynamics.carriages",
               "crane_pin.model.crane", "crane_pin.simulation.dopri",
               "crane_pin.simulation.compiled")


def engine_abi() -> int:
    """A 60-bit digest of the CasADi version and of the byte code and constants of every
    function and method of :data:`ABI_MODULES` as loaded in this process (the code that runs,
    not the files on disk); the library returns it from ``crane_driver_abi()``."""
    global _ABI
    if _ABI is None:
        import importlib
        import marshal

        def codes(owner: object, module: str, prefix: str) -> list[tuple[str, bytes]]:
            found = []
            for name, obj in sorted(vars(owner).items()):
                obj = getattr(obj, "__func__", obj)  # classmethods, staticmethods
                if getattr(obj, "__module__", None) != module:
                    continue
                if hasattr(obj, "__code__"):
                    found.append((prefix + name, marshal.dumps(obj.__code__)))
                elif isinstance(obj, type):
                    found += codes(obj, module, f"{prefix}{name}.")
            return found

        digest = hashlib.sha256(ca.__version__.encode())
        for module in ABI_MODULES:
            loaded = importlib.import_module(module)
            for name, code in codes(loaded, module, f"{module}."):
                digest.update(name.encode() + code)
            # the tables and constants the C is written from (the tableau, step control)
            digest.update(repr(sorted((k, v) for k, v in vars(loaded).items()
                                      if k.isupper() and isinstance(v, (int, float, tuple)))
                               ).encode())
        _ABI = int(digest.hexdigest()[:15], 16)
    return _ABI


_ABI: int | None = None


def _library_key(crane: Crane, rho: float, coulomb_velocity: float,
                 modes: tuple[tuple[str, str], ...] = ()) -> str:
    """:func:`_engine_key` and :func:`engine_abi`: the key the engine's library is recorded
    under."""
    return f"{_engine_key(crane, rho, coulomb_velocity, modes)}|{engine_abi()}"


def _library_abi(lib: ctypes.CDLL) -> int | None:
    """What ``crane_driver_abi()`` of a loaded library returns (``None``: it has none)."""
    try:
        function = lib.crane_driver_abi
    except AttributeError:
        return None
    function.restype = ctypes.c_longlong
    return int(function())


def _engine_key(crane: Crane, rho: float, coulomb_velocity: float,
                modes: tuple[tuple[str, str], ...] = ()) -> str:
    """The key of a crane's engine library in the compile cache: a digest of every number the
    twin is built from (the pickled ``pin.Model`` with its inertias, placements, limits, friction
    and damping, and the crane's drag bodies, hook, roles and loop closures), the physics
    constants, the machine and the compiler flags (the code is :func:`engine_abi`, which
    :func:`_library_key` adds); a model changed in
    place gives a new key on disk (within one process the kernels are kept per crane object: load
    the crane again after changing its model in place). The ``(role, mode)`` of braked or
    driven axes (:func:`_build_kernels`) are part of it, their hold positions not (an input);
    without them the key is the free crane's."""
    import os
    import pickle

    numbers = pickle.dumps((crane.model, crane.drag_bodies, crane.hook_point, crane.roles,
                            crane.closures, crane.suspension_anchor))
    parts = ["crane_engine", hashlib.sha256(numbers).hexdigest(), repr(float(rho)),
             repr(float(coulomb_velocity)), platform.machine(), " ".join(DRIVER_FLAGS),
             os.environ.get("CC", "")]
    if modes:
        parts.append("carriages " + " ".join(f"{role}={mode}" for role, mode in modes))
    return "|".join(parts)


def _cpu_flags(cpuinfo: str = "/proc/cpuinfo") -> tuple[str, ...]:
    """``-mavx2 -mfma`` where this x86-64 CPU has both (read from ``cpuinfo``), else nothing.

    Fused multiply-adds make the twin ~30 % faster. The flags are part of the library's cache
    key, so a cache shared with a CPU without them holds a separate, baseline library for it;
    the driver's own arithmetic is compiled without contraction (``fp-contract=off``) so that it
    stays in the numpy loop's order.
    """
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return ()
    try:
        with open(cpuinfo) as file:
            flags = next((line.split(":", 1)[1].split() for line in file
                          if line.startswith("flags")), [])
    except OSError:
        return ()
    return ("-mavx2", "-mfma") if {"avx2", "fma"} <= set(flags) else ()


#: Compiler flags of the engine's library: the twin is small enough for -O2.
DRIVER_FLAGS = ("-O2", "-fPIC", "-shared", *_cpu_flags())
