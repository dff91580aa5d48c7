"""The re-simulation of a record as one CasADi function, with its exact Jacobian.

For a tree crane the output-error objective needs hundreds of re-simulations; the numeric
(``pin.aba``) simulator spends them in Python overhead. Here the whole rollout is one CasADi
``mapaccum`` of the project's RK4 step (:func:`crane_pin.symbolic.integrators.rk4_step`) of the
symbolic twin (:func:`crane_pin.symbolic.crane_acceleration_sx`, verified against ``pin.aba``),
with the friction coefficients ``dc = (d, c)`` of the twin's ``τ = S u − d v − c tanh(v / v_s)``
as inputs: joint ``i`` of parameter ``p`` gets ``d_i = s_i θ_p`` (viscous) or ``c_i = s_i θ_p``
(Coulomb), ``s_i`` its share (:meth:`FrictionParameters.slot`), the others the URDF's. The
Jacobian with respect to ``(x_0, θ)`` comes from AD instead of finite differences: each RK4
substep carries the sensitivities ``∂x/∂(x_0, dc)`` forward through its own Jacobian, and
``∂dc/∂θ`` (the shares) maps them onto ``θ``. The substep, with and without the sensitivities,
is compiled to C once per crane (:func:`substep_kernels`).

The wind is linear between the record's samples, so the mid-step wind is their mean. It is given
per drag body (each body's own wind, e.g. replayed from the run's wind field at the recorded body
positions) or once for all bodies (the wind measured at the hook).
"""

from __future__ import annotations

import functools
import logging
import math

import casadi as ca
import numpy as np

from crane_pin.dynamics.friction import COULOMB_VELOCITY
from crane_pin.exceptions import IdentificationError, SymbolicError
from crane_pin.identify.parameters import FrictionParameters, available_parameters
from crane_pin.model.crane import Crane
from crane_pin.symbolic.codegen import compile_functions
from crane_pin.symbolic.integrators import rk4_step
from crane_pin.symbolic.twin import crane_acceleration_sx

log = logging.getLogger(__name__)

#: Longest RK4 substep of the rollout [s]. A record sampled every 0.05 s replayed in one RK4
#: step per sample carries RK4's own error (~1e-6 of the swing on the shipyard gantry), which a
#: noise-free record shows as a bias of the weakly excited parameters (measured: gantry viscous
#: 4363 vs 5000 N·s/m on the README's Kaimal run); 0.0125 s substeps make it negligible.
MAX_SUBSTEP = 0.0125

#: Each RK4 substep of a refined interval (:func:`buffer_contact_intervals`) is split into this
#: many. A rail-end buffer's force has kinks (contact, the damper's saturation, the clip to
#: push only) that fixed steps cross with an error falling only as ~h^2.3: the free trolley
#: bounced off its buffer (tests/test_identify.py) ends 54 µm off a converged record with
#: 0.0125-s substeps, 17 µm at 8× finer, 0.7 µm at 32×. On the README's Kaimal run the plain
#: substeps put the fitted trolley friction 0.3 % off the URDF's, outside its ±0.03 % interval;
#: refined there, every interval holds the truth.
REFINE = 16
#: Margin [m] before a travel limit within which a recorded interval counts as in contact,
#: beyond the distance the axis covers in one interval: five times a 1-mm encoder's noise. The
#: force is zero inside the travel, so only intervals that cross a limit or lie past it (where
#: the damper saturates at 2 cm, another kink) need the finer substeps.
CONTACT_MARGIN = 0.005
#: Largest sensitivity substep (:func:`substep_kernels`) [CasADi instructions] compiled to C:
#: gcc -O1 takes 7-12 s for the shipyard gantry's 23k and ~25 s per 90k
#: (:data:`crane_pin.symbolic.codegen.DEFAULT_FLAGS`), while the 36-state chain crane's 1.06M
#: had not compiled after 14 minutes; a larger one runs in CasADi's virtual machine, as the
#: whole rollout did before.
MAX_COMPILED_INSTRUCTIONS = 150_000


def substeps_for(dt: float) -> int:
    """RK4 substeps per sample interval of ``dt`` [s] (none longer than :data:`MAX_SUBSTEP`)."""
    return max(1, math.ceil(dt / MAX_SUBSTEP - 1e-9))


def stage_times(dt: float, substeps: int | None = None) -> np.ndarray:
    """Offsets [s] within a sample interval of the RK4 stage times of its ``substeps``
    (default :func:`substeps_for`), ``(2 S + 1,)``: ``0, h/2, h, …, S h``."""
    return np.linspace(0.0, dt, 2 * (substeps or substeps_for(dt)) + 1)


def buffer_contact_intervals(buffers: tuple, q: np.ndarray, v: np.ndarray,
                             dt: float) -> np.ndarray:
    """Which sample intervals of a record touch a rail-end buffer, ``(n − 1,)`` bool.

    An interval is in contact if at either of its samples an axis is within
    :data:`CONTACT_MARGIN` plus one interval's travel (``|v| dt``) of a travel limit, or past
    it; the mask is widened by one interval on each side.

    Parameters
    ----------
    buffers : tuple of Buffer
        :func:`crane_pin.dynamics.carriages.rail_buffers` of the crane.
    q, v : numpy.ndarray
        Recorded configurations and velocities ``(n, nq)``, ``(n, nv)``.
    dt : float
        Sample interval [s].
    """
    n = len(q)
    near = np.zeros(n, dtype=bool)
    for b in buffers:
        x, reach = q[:, b.q_index], CONTACT_MARGIN + np.abs(v[:, b.v_index]) * dt
        near |= (x > b.upper - reach) | (x < b.lower + reach)
    touched = near[:-1] | near[1:]
    widened = touched.copy()
    widened[1:] |= touched[:-1]
    widened[:-1] |= touched[1:]
    return widened


def _segments(refined: np.ndarray | None, n: int) -> tuple[tuple[int, int, bool], ...]:
    """``refined`` as runs ``(start, stop, refined)`` covering ``0 … n``."""
    if refined is None or not np.any(refined):
        return ((0, n, False),)
    flags = np.asarray(refined, dtype=bool)
    edges = [0, *(np.flatnonzero(flags[1:] != flags[:-1]) + 1).tolist(), n]
    return tuple((a, b, bool(flags[a])) for a, b in zip(edges[:-1], edges[1:]))


class Rollout:
    """``X(x_0, θ) = [x_1 … x_N]`` under recorded inputs, and ``∂X/∂(x_0, θ)``.

    Parameters
    ----------
    crane : Crane
        A crane without loop closures.
    parameters : FrictionParameters
    u : numpy.ndarray
        Motor forces over each step ``(N, nu)`` [N].
    wind : numpy.ndarray
        Horizontal wind [m/s]: ``(N + 1, 2)`` at the sample times, the same at every drag body
        and linear in between; or ``(N, 2 S + 1, n_bodies, 2)`` at each of
        ``crane.drag_bodies`` at every RK4 stage time of the ``S`` substeps of each sample
        interval (:func:`stage_times`), as replayed from a wind field.
    dt : float
        Step [s].
    coulomb_velocity : float
        Smoothing velocity of the Coulomb friction [m/s or rad/s].
    substeps : int, optional
        RK4 substeps per sample interval; default :func:`substeps_for` (``1`` replays
        ``simulate(..., integrator="rk4", dt=dt)`` step for step).
    refined : numpy.ndarray, optional
        ``(N,)`` bool: intervals whose substeps are each split into :data:`REFINE` (those that
        cross a buffer contact, :func:`buffer_contact_intervals`), the wind at their stage times
        linear between the given ones.
    compiled : bool
        Run the compiled substep (:func:`substep_kernels`); false: CasADi's virtual machine
        (the same arithmetic, ~7x slower on the Jacobian).
    """

    def __init__(self, crane: Crane, parameters: FrictionParameters, u: np.ndarray,
                 wind: np.ndarray, dt: float, coulomb_velocity: float = COULOMB_VELOCITY,
                 substeps: int | None = None, refined: np.ndarray | None = None,
                 compiled: bool = True) -> None:
        wind = np.asarray(wind, dtype=float)
        nb = max(len(crane.drag_bodies), 1)
        n = len(u)
        substeps = substeps or substeps_for(dt)
        if not (isinstance(substeps, int) and substeps >= 1):
            raise IdentificationError(f"rollout substeps must be a whole number >= 1, got "
                                      f"{substeps!r}")
        stages = 2 * substeps + 1
        if wind.ndim == 2:  # uniform, linear between the samples
            frac = np.linspace(0.0, 1.0, stages)
            per_stage = (wind[:-1, None, :] * (1 - frac)[None, :, None]
                         + wind[1:, None, :] * frac[None, :, None])
            wind = np.repeat(per_stage[:, :, None, :], nb, axis=2)
        if wind.shape != (n, stages, nb, 2):
            raise IdentificationError(f"rollout wind: expected ({n}, {stages}, {nb}, 2) (steps, "
                                      f"stage times of {substeps} substeps, drag bodies, x/y), "
                                      f"got {wind.shape}")
        if refined is not None and np.shape(refined) != (n,):
            raise IdentificationError(f"rollout refined: expected ({n},) (one flag per step), "
                                      f"got {np.shape(refined)}")
        self.segments = _segments(refined, n)
        self._f, self._jac = _rollout_functions(crane, n, float(dt), float(coulomb_velocity),
                                                nb, substeps, self.segments, REFINE, compiled)
        # rows: stage s, body b at (s nb + b) 2 + (0, 1), as the twin's (2, n_bodies) input
        flat = wind.reshape(n, stages * nb * 2).T
        self._inputs = (ca.DM(np.asarray(u, dtype=float).T), ca.DM(flat))
        model = crane.model
        self.nx, self.n, nv = model.nq + model.nv, n, model.nv
        # dc = (d, c) of the twin: the URDF's, with entry i of parameter p set to s_i θ_p;
        # d dc_F / dθ maps the sensitivities to the fitted entries F onto θ
        self._dc = np.concatenate([np.asarray(model.damping, dtype=float),
                                   np.asarray(model.friction, dtype=float)])
        self._slots = []
        entries = fitted_entries(crane).tolist()
        self._dc_dtheta = np.zeros((len(entries), len(parameters.names)))
        for p, name in enumerate(parameters.names):
            kind, idx, share = parameters.slot(name)
            rows = [int(i) + (nv if kind == "coulomb" else 0) for i in idx]
            self._slots.append((rows, share))
            self._dc_dtheta[[entries.index(r) for r in rows], p] = share

    def coefficients(self, theta: np.ndarray) -> np.ndarray:
        """``dc = (d, c)`` ``(2 nv,)`` of the twin at ``θ`` (:func:`substep_kernels`)."""
        dc = self._dc.copy()
        for (rows, share), value in zip(self._slots, np.asarray(theta, dtype=float)):
            dc[rows] = share * value
        return dc

    def states(self, x0: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """States ``(N + 1, nx)`` including ``x_0``."""
        xs = np.asarray(self._f(x0, self.coefficients(theta), *self._inputs))
        return np.vstack([x0, xs.reshape(self.n, self.nx)])

    def jacobian(self, x0: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States ``(N + 1, nx)`` and ``∂vec(x_1 … x_N)/∂(x_0, θ)`` ``(N·nx, nx + p)``."""
        flat, sens = self._jac(x0, self.coefficients(theta), *self._inputs)
        xs = np.asarray(flat).reshape(self.n, self.nx)
        nx, m = self.nx, sens.size2() // self.n
        # [S_1 … S_N] (nx, N m) -> rows k nx + r of x_{k+1}, as vec(x_1 … x_N)
        blocks = np.asarray(sens).reshape(nx, self.n, m).transpose(1, 0, 2).reshape(-1, m)
        jac = np.hstack([blocks[:, :nx], blocks[:, nx:] @ self._dc_dtheta])
        return np.vstack([x0, xs]), jac


@functools.lru_cache(maxsize=8)
def substep_kernels(crane: Crane, coulomb_velocity: float,
                    compiled: bool = True) -> tuple[ca.Function, ca.Function]:
    """One RK4 substep of the twin and the same substep carrying forward sensitivities, compiled
    to C through the project's compile cache (:func:`crane_pin.symbolic.codegen.compile_functions`)
    unless ``compiled`` is false or no compiler is at hand.

    ``rk4(x, u, w0, wm, w1, dc, h) -> x⁺`` takes the winds at ``t, t + h/2, t + h``
    (``(2 n_bodies,)`` each, body ``b`` at rows ``2b, 2b + 1``), the viscous and Coulomb
    coefficients ``dc = (d, c)`` ``(2 nv,)`` and the substep ``h`` [s] as inputs, so one library
    serves every parameter set, record length and step; ``rk4_sens(x, S, u, w0, wm, w1, dc, h)
    -> (x⁺, S⁺)`` also maps the sensitivities ``S = ∂x/∂(x_0, dc_F)`` ``(nx, nx + |F|)`` of the
    state to those of ``x⁺`` by the chain rule through the substep's AD Jacobian, ``F`` the
    entries of ``dc`` any parameter of the crane can set (:func:`fitted_entries`).

    Why compiled: CasADi's virtual machine spent ~0.3 s per Jacobian of a 150-sample shipyard
    record (4800 twin evaluations with 13 directions each, 85 % of an identification); the C
    of the substep is compiled once per crane and kept on disk.
    """
    model = crane.model
    nq, nv, nu = model.nq, model.nv, len(crane.actuators)
    nx, nb = nq + nv, max(len(crane.drag_bodies), 1)
    x, uu, dc = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("dc", 2 * nv)
    w = ca.SX.sym("w", 2 * nb)
    wind = ca.reshape(w, 2, nb) if crane.drag_bodies else w[:2]
    vdot = crane_acceleration_sx(crane, x[:nq], x[nq:], uu, wind,
                                 coulomb_velocity=coulomb_velocity, damping=dc[:nv],
                                 friction=dc[nv:])
    f = ca.Function("f", [x, uu, w, dc], [ca.vertcat(x[nq:], vdot)])
    at = tuple(ca.SX.sym(name, 2 * nb) for name in ("w0", "wm", "w1"))
    h = ca.SX.sym("h")
    x_next = rk4_step(lambda xs, us, ww: f(xs, us, ww, dc), x, uu, at, h)
    entries = fitted_entries(crane)
    sens = ca.SX.sym("S", nx, nx + len(entries))
    # S⁺ = ∂x⁺/∂x S + [0, ∂x⁺/∂dc_F]: the substep's Jacobian (nx × (nx + |F|), CasADi picks
    # the AD mode) and one product take 22 % fewer operations than carrying all nx + |F|
    # directions of S through the substep by forward AD (0.025 against 0.033 s per Jacobian
    # of the 150-sample coverage record)
    jac = ca.jacobian(x_next, ca.vertcat(x, dc[entries.tolist()]))
    s_next = ca.mtimes(jac[:, :nx], sens) + ca.horzcat(ca.SX(nx, nx), jac[:, nx:])
    kernels = [ca.Function("crane_identify_rk4", [x, uu, *at, dc, h], [x_next]),
               ca.Function("crane_identify_rk4_sens", [x, sens, uu, *at, dc, h],
                           [x_next, s_next])]
    size = kernels[1].n_instructions()
    if compiled and size > MAX_COMPILED_INSTRUCTIONS:
        log.info("identify: the rollout runs in CasADi's virtual machine, not compiled: its "
                 "sensitivity substep has %d instructions (compiled up to %d)", size,
                 MAX_COMPILED_INSTRUCTIONS)
    elif compiled:
        try:
            return tuple(compile_functions(kernels))
        except (SymbolicError, OSError) as exc:  # no compiler, an unwritable cache
            log.info("identify: the rollout runs in CasADi's virtual machine, not compiled: %s",
                     str(exc).splitlines()[0])
    return tuple(kernels)


def fitted_entries(crane: Crane) -> np.ndarray:
    """Indices into ``dc = (d, c)`` ``(2 nv,)`` (:func:`substep_kernels`) of the coefficients
    some parameter of :data:`~crane_pin.identify.parameters.PARAMETERS` sets on ``crane``."""
    names = available_parameters(crane)
    parameters = FrictionParameters(names, crane) if names else None
    out = set()
    for name in names:
        kind, idx, _ = parameters.slot(name)
        out.update(int(i) + (crane.model.nv if kind == "coulomb" else 0) for i in idx)
    return np.array(sorted(out), dtype=int)


@functools.lru_cache(maxsize=8)
def _rollout_functions(crane: Crane, n: int, dt: float, coulomb_velocity: float, nb: int,
                       substeps: int, segments: tuple[tuple[int, int, bool], ...] = (),
                       refine: int = REFINE,
                       compiled: bool = True) -> tuple[ca.Function, ca.Function]:
    """The rollout ``(x_0, dc, u, ws) -> vec(x_1 … x_N)`` and the same with the sensitivities
    ``[S_1 … S_N]`` ``(nx, N (nx + |F|))`` (:func:`substep_kernels`), for ``n`` steps, with the
    inputs and winds as arguments, so records of one length (a coverage study over seeds) share
    one build; ``segments`` are the runs of plain and refined steps (:func:`_segments`), a
    refined substep split into ``refine``."""
    rk4, rk4_sens = substep_kernels(crane, coulomb_velocity, compiled)
    model = crane.model
    nx, nu, ndc = model.nq + model.nv, len(crane.actuators), 2 * model.nv
    m = rk4_sens.size2_in(1)
    stages = 2 * substeps + 1
    x, sens, uu = ca.MX.sym("x", nx), ca.MX.sym("S", nx, m), ca.MX.sym("u", nu)
    ws, dc = ca.MX.sym("ws", 2 * nb * stages), ca.MX.sym("dc", ndc)
    h = dt / substeps

    def stage_wind(j: int, c: float) -> ca.MX:
        """Wind at ``t_j + c h`` of substep ``j``: linear between its three stage winds."""
        at = [ws[2 * nb * (2 * j + k): 2 * nb * (2 * j + k + 1)] for k in range(3)]
        if c in (0.0, 0.5, 1.0):  # a given stage wind, as it is (plain steps unchanged)
            return at[int(2 * c)]
        return (at[0] + 2 * c * (at[1] - at[0]) if c < 0.5
                else at[1] + (2 * c - 1) * (at[2] - at[1]))

    def step_function(name: str, split: int, with_sens: bool) -> ca.Function:
        x_next, s_next = x, sens
        for j in range(substeps):  # RK4 substeps with the wind at each stage time
            for i in range(split):
                at = tuple(stage_wind(j, (i + c) / split) for c in (0.0, 0.5, 1.0))
                if with_sens:
                    x_next, s_next = rk4_sens(x_next, s_next, uu, *at, dc, h / split)
                else:
                    x_next = rk4(x_next, uu, *at, dc, h / split)
        if with_sens:
            return ca.Function(name, [x, sens, uu, ws, dc], [x_next, s_next])
        return ca.Function(name, [x, uu, ws, dc], [x_next])

    x0s, dcs = ca.MX.sym("x0", nx), ca.MX.sym("dc", ndc)
    us, wss = ca.MX.sym("u", nu, n), ca.MX.sym("ws", 2 * nb * stages, n)
    args = [x0s, dcs, us, wss]
    functions = []
    for with_sens in (False, True):
        steps = {False: step_function("step", 1, with_sens)}
        if any(r for _, _, r in segments):
            steps[True] = step_function("step_refined", refine, with_sens)
        # S_0 = ∂x_0/∂(x_0, dc_F) = [I 0]
        pieces, starts = [], [x0s, ca.MX(ca.horzcat(ca.DM.eye(nx), ca.DM(nx, m - nx)))]
        for a, b, fine in segments or ((0, n, False),):  # (not `refine`: the split, used above)
            roll = steps[fine].mapaccum(f"roll_{a}", b - a, 1 + with_sens)
            piece = roll(*starts[: 1 + with_sens], us[:, a:b], wss[:, a:b],
                         ca.repmat(dcs, 1, b - a))
            piece = piece if with_sens else [piece]
            pieces.append(piece)
            starts = [piece[0][:, -1]] + ([piece[1][:, -m:]] if with_sens else [])
        flat = ca.vec(ca.horzcat(*(p[0] for p in pieces)))
        outputs = [flat, ca.horzcat(*(p[1] for p in pieces))] if with_sens else [flat]
        functions.append(ca.Function("rollout_sens" if with_sens else "rollout", args, outputs))
    return functions[0], functions[1]
