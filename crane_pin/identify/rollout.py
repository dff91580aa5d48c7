"""The re-simulation of a record as one CasADi function, with its exact Jacobian.

For a tree crane the output-error objective needs hundreds of re-simulations; the numeric
(``pin.aba``) simulator spends them in Python overhead. Here the whole rollout is one CasADi
``mapaccum`` of the project's RK4 step (:func:`crane_pin.symbolic.integrators.rk4_step`) of the
symbolic twin (:func:`crane_pin.symbolic.crane_acceleration_sx`, verified against ``pin.aba``),
with the fitted friction coefficients as symbols ``θ``: joint ``i`` of parameter ``p`` gets
``d_i = s_i θ_p`` (viscous) or ``c_i = s_i θ_p`` (Coulomb), ``s_i`` its share
(:meth:`FrictionParameters.slot`), in the twin's ``τ = S u − d v − c tanh(v / v_s)``. The
Jacobian with respect to ``(x_0, θ)`` comes from forward-mode AD instead of finite differences.

The wind is linear between the record's samples, so the mid-step wind is their mean. It is given
per drag body (each body's own wind, e.g. replayed from the run's wind field at the recorded body
positions) or once for all bodies (the wind measured at the hook).
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from crane_pin.dynamics.friction import COULOMB_VELOCITY
from crane_pin.exceptions import IdentificationError
from crane_pin.identify.parameters import FrictionParameters
from crane_pin.model.crane import Crane
from crane_pin.symbolic.integrators import rk4_step
from crane_pin.symbolic.twin import crane_acceleration_sx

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
    """

    def __init__(self, crane: Crane, parameters: FrictionParameters, u: np.ndarray,
                 wind: np.ndarray, dt: float, coulomb_velocity: float = COULOMB_VELOCITY,
                 substeps: int | None = None, refined: np.ndarray | None = None) -> None:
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
        self._f, self._jac = _rollout_functions(crane, parameters.names, n, float(dt),
                                                float(coulomb_velocity), nb, substeps,
                                                self.segments, REFINE)
        # rows: stage s, body b at (s nb + b) 2 + (0, 1), as the twin's (2, n_bodies) input
        flat = wind.reshape(n, stages * nb * 2).T
        self._inputs = (ca.DM(np.asarray(u, dtype=float).T), ca.DM(flat))
        self.nx, self.n = crane.model.nq + crane.model.nv, n

    def states(self, x0: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """States ``(N + 1, nx)`` including ``x_0``."""
        xs = np.asarray(self._f(x0, theta, *self._inputs)).reshape(self.n, self.nx)
        return np.vstack([x0, xs])

    def jacobian(self, x0: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States ``(N + 1, nx)`` and ``∂vec(x_1 … x_N)/∂(x_0, θ)`` ``(N·nx, nx + p)``."""
        flat, jac = self._jac(x0, theta, *self._inputs)
        xs = np.asarray(flat).reshape(self.n, self.nx)
        return np.vstack([x0, xs]), np.asarray(jac)


@functools.lru_cache(maxsize=8)
def _rollout_functions(crane: Crane, names: tuple[str, ...], n: int, dt: float,
                       coulomb_velocity: float, nb: int, substeps: int,
                       segments: tuple[tuple[int, int, bool], ...] = (),
                       refine: int = REFINE) -> tuple[ca.Function, ca.Function]:
    """The rollout and its Jacobian for ``n`` steps, with the inputs and winds as arguments,
    so records of one length (a coverage study over seeds) share one build; ``segments`` are
    the runs of plain and refined steps (:func:`_segments`), a refined substep split into
    ``refine``."""
    parameters = FrictionParameters(names, crane)
    model = crane.model
    nx, nu, npar = model.nq + model.nv, len(crane.actuators), len(names)
    x, uu = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    theta = ca.SX.sym("theta", npar)
    damping = ca.SX(ca.DM(np.asarray(model.damping, dtype=float)))
    friction = ca.SX(ca.DM(np.asarray(model.friction, dtype=float)))
    for p, name in enumerate(names):
        kind, idx, share = parameters.slot(name)
        coefficients = damping if kind == "viscous" else friction
        for i in idx:
            coefficients[int(i)] = share * theta[p]
    q, v = x[: model.nq], x[model.nq:]
    w = ca.SX.sym("w", 2 * nb)
    wind = ca.reshape(w, 2, nb) if crane.drag_bodies else w[:2]
    vdot = crane_acceleration_sx(crane, q, v, uu, wind, coulomb_velocity=coulomb_velocity,
                                 damping=damping, friction=friction)
    f = ca.Function("f", [x, uu, w, theta], [ca.vertcat(v, vdot)])
    stages = 2 * substeps + 1
    ws = ca.SX.sym("ws", 2 * nb * stages)
    h = dt / substeps

    def stage_wind(j: int, c: float) -> ca.SX:
        """Wind at ``t_j + c h`` of substep ``j``: linear between its three stage winds."""
        at = [ws[2 * nb * (2 * j + k): 2 * nb * (2 * j + k + 1)] for k in range(3)]
        if c in (0.0, 0.5, 1.0):  # a given stage wind, as it is (plain steps unchanged)
            return at[int(2 * c)]
        return (at[0] + 2 * c * (at[1] - at[0]) if c < 0.5
                else at[1] + (2 * c - 1) * (at[2] - at[1]))

    def step_function(name: str, split: int) -> ca.Function:
        x_next = x
        for j in range(substeps):  # RK4 substeps with the wind at each stage time
            for i in range(split):
                at = tuple(stage_wind(j, (i + c) / split) for c in (0.0, 0.5, 1.0))
                x_next = rk4_step(lambda xs, us, ww: f(xs, us, ww, theta), x_next, uu, at,
                                  h / split)
        return ca.Function(name, [x, uu, ws, theta], [x_next])

    steps = {False: step_function("step", 1)}
    if any(r for _, _, r in segments):
        steps[True] = step_function("step_refined", refine)
    x0s, ths = ca.MX.sym("x0", nx), ca.MX.sym("theta", npar)
    us, wss = ca.MX.sym("u", nu, n), ca.MX.sym("ws", 2 * nb * stages, n)
    pieces, x_start = [], x0s
    for a, b, fine in segments or ((0, n, False),):  # (not `refine`: the split, used above)
        roll = steps[fine].mapaccum(f"roll_{a}", b - a)
        piece = roll(x_start, us[:, a:b], wss[:, a:b], ca.repmat(ths, 1, b - a))
        pieces.append(piece)
        x_start = piece[:, -1]
    traj = ca.horzcat(*pieces)
    flat = ca.vec(traj)
    z = ca.vertcat(x0s, ths)
    args = [x0s, ths, us, wss]
    return (ca.Function("rollout", args, [flat]),
            ca.Function("rollout_jac", args, [flat, ca.jacobian(flat, z)]))
