"""Rail friction and rope-pivot damping from a recorded run, by output-error least squares.

The record (a :class:`~crane_pin.simulation.trajectory.Trajectory`: CSV written by ``simulate``,
or a measurement with the same columns) gives the motor forces ``u_k``, the wind at the hook and
the measured joint states ``y_k = (q_k, v_k)`` on a uniform time grid. For parameters ``θ``
(:mod:`crane_pin.identify.parameters`) and initial state ``x_0`` the crane is re-simulated with
RK4 under the recorded ``u_k`` and wind (uniform, as measured at the hook), and

    min_{θ, x_0}  Σ_k Σ_c ((ŷ_c(t_k; θ, x_0) − y_{c,k}) / σ_c)²

is solved with ``scipy.optimize.least_squares`` (trust-region reflective; exact Jacobian by
CasADi AD of the rollout, :mod:`crane_pin.identify.rollout`, or finite differences for cranes
with loop closures) over ``log θ``, which keeps every coefficient positive and scales them alike.
``σ_c`` is each channel's noise level, estimated from the record as ``std(Δ²y_c)/√6``
(second differences of a densely sampled smooth signal are noise), at least
:data:`NOISE_FLOOR`. The initial state
is fitted too (for cranes without loop closures), since a noisy first sample would bias the
damping.

Confidence intervals: with the Jacobian ``J`` of the weighted residuals at the optimum and
``s² = max(SSR/(m − p), 1)``, ``Cov(log θ) = s² (JᵀJ)⁻¹`` and the 95 % interval is
``θ · exp(± 1.96 σ_logθ)``. A parameter whose ``σ_logθ`` exceeds :data:`EXCITATION_LIMIT` is
reported as not excited and held at its URDF value while the others are refitted.

The wind is replayed as every drag body felt it when the run's wind field is known
(``wind=``, or the ``wind_spec`` a ``.npz`` run keeps): a rope link 12 m above the hook meets
other turbulence (up to 4.5 m/s apart on the README's Kaimal run), and replaying the hook's wind
for it biased the README example's estimates (trolley viscous 946 for 1000 N·s/m). It is
replayed first at the recorded body positions, then, for the final fit, along the fitted
re-simulation: the measured positions carry the sensor noise, which turbulence turns into wind
noise the rollout would take as forcing.

The intervals cover the noise, not the model's or the record's own error: a simulated record
whose integration error approaches the noise (``simulate``'s default tolerances over a long
drift) biases the estimates by that error (README, *Friction identification*).
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from crane_pin.dynamics.carriages import rail_buffers
from crane_pin.dynamics.constrained import dynamics_for
from crane_pin.exceptions import IdentificationError
from crane_pin.identify.parameters import PARAMETERS, UNITS, FrictionParameters
from crane_pin.identify.rollout import Rollout, buffer_contact_intervals, stage_times
from crane_pin.model.crane import Crane
from crane_pin.simulation.integrators import rk4_step
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.wind.base import WindField
from crane_pin.wind.recorded import RecordedWind
from crane_pin.wind.spec import parse_wind_spec

#: Two-sided 95 % quantile of the normal distribution.
Z95 = 1.959963984540054


@dataclass
class IdentificationResult:
    """Fitted parameters with standard errors and 95 % confidence intervals.

    Attributes
    ----------
    names : list of str
    values, stderr : numpy.ndarray
        Estimates and their standard errors [units of :data:`UNITS`].
    low, high : numpy.ndarray
        95 % confidence interval.
    rms_residual : float
        RMS of the noise-normalised residuals (≈ 1 when the model explains the data).
    nfev : int
        Simulations run by the optimiser.
    initial_state : numpy.ndarray
        Fitted ``x_0 = [q_0; v_0]``.
    """

    names: list[str]
    values: np.ndarray
    stderr: np.ndarray
    low: np.ndarray
    high: np.ndarray
    rms_residual: float
    nfev: int
    initial_state: np.ndarray = field(repr=False)
    not_excited: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, dict[str, float | str | bool | None]]:
        """Per parameter ``value``, ``stderr``, ``ci95_low``, ``ci95_high``, ``unit`` and
        ``excited``; a parameter the record does not excite has ``null`` estimates and
        ``held_at`` (the URDF value the fit kept)."""
        out: dict[str, dict[str, float | str | bool | None]] = {
            n: {"value": float(v), "stderr": float(s), "ci95_low": float(lo),
                "ci95_high": float(hi), "unit": UNITS[n], "excited": True}
            for n, v, s, lo, hi in zip(self.names, self.values, self.stderr, self.low,
                                       self.high)}
        for n, value in self.not_excited.items():
            out[n] = {"value": None, "stderr": None, "ci95_low": None, "ci95_high": None,
                      "unit": UNITS[n], "excited": False, "held_at": float(value)}
        return out

    def table(self) -> str:
        """Plain-text table of the estimates."""
        rows = [f"{'parameter':<16} {'value':>12} {'± stderr':>11} {'95 % CI':>27}  unit"]
        for n, v, s, lo, hi in zip(self.names, self.values, self.stderr, self.low, self.high):
            rows.append(f"{n:<16} {v:12.5g} {s:11.3g} [{lo:12.5g}, {hi:12.5g}]  {UNITS[n]}")
        for n, value in self.not_excited.items():
            rows.append(f"{n:<16} not excited by this record: held at the URDF's {value:.5g} "
                        f"{UNITS[n]}")
        rows.append(f"rms normalised residual {self.rms_residual:.3f}, {self.nfev} simulations")
        return "\n".join(rows)

    def __repr__(self) -> str:
        est = ", ".join(f"{n}={v:.4g}" for n, v in zip(self.names, self.values))
        return f"IdentificationResult({est}, rms_residual={self.rms_residual:.3f})"


#: Least noise level assumed on every channel [m, rad, m/s, rad/s]: a good encoder's
#: resolution. A record smoother than that (a simulation) is weighed as if measured at it, so
#: its intervals say what such a measurement would determine; without the floor the
#: intervals of a noise-free record shrink to its integration error (1e-6 of the signal) and
#: exclude the truth for every weakly excited parameter.
NOISE_FLOOR = 1e-4


def noise_level(measured: np.ndarray) -> np.ndarray:
    """Per-channel noise level ``σ_c`` from the record: ``std(Δ²y_c)/√6``, at least
    :data:`NOISE_FLOOR`.

    White noise of variance ``σ²`` gives second differences of variance ``6σ²``, while a smooth
    signal sampled densely contributes only ``ÿ Δt²``; first differences (``std(Δy)/√2``) would
    count the signal's own rate ``ẏ Δt`` as noise and weigh the fast channels down.
    """
    sigma = np.std(np.diff(measured, n=2, axis=0), axis=0) / np.sqrt(6.0)
    return np.maximum(sigma, NOISE_FLOOR)


def body_winds(crane: Crane, record: Trajectory, wind: WindField,
               path: np.ndarray | None = None) -> np.ndarray:
    """The wind of ``wind`` at each drag body at every RK4 stage time of the rollout
    (:func:`~crane_pin.identify.rollout.stage_times`), ``(n − 1, stages, n_bodies, 2)`` [m/s],
    at the body positions of the configurations ``path`` ``(n, nq)`` (default the record's
    ``q``) interpolated linearly between the samples: the run's wind replayed as every body
    felt it."""
    model, data = crane.model, crane.model.createData()
    dt = float(record.t[1] - record.t[0])
    offsets = stage_times(dt)
    points = np.empty((len(record.t), len(crane.drag_bodies), 3))
    for k, q in enumerate(record.q if path is None else path):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        points[k] = [data.oMf[b.frame].translation for b in crane.drag_bodies]
    # every stage time of every interval at once (one lookup instead of one per stage: the
    # per-call overhead was half of an identification with a replayed field)
    frac = (offsets / dt)[None, :, None, None]
    at = (1 - frac) * points[:-1, None] + frac * points[1:, None]
    times = np.broadcast_to((record.t[:-1, None] + offsets[None, :])[:, :, None], at.shape[:3])
    winds = wind.velocity_along(times.reshape(-1), at.reshape(-1, 3))
    return winds.reshape(*at.shape[:3], 2)


def _replay_field(spec: str) -> WindField:
    """The field of a wind SPEC, parsed once per process and only ever read here (never handed
    out), so its turbulence lattice, built lazily where the lookups go, serves every fit of
    records of that run: a coverage study refits one run's record over noise seeds, and a
    fresh field rebuilt the lattice each time (0.16 s of the 0.5 s CPU of a 150-sample fit).
    The last SPEC's field stays alive (the README's 60 s Kaimal run: a 30 MB lattice). A SPEC
    that reads a file (``file:`` / ``csv:``) is parsed every time: its text does not say
    whether the file has changed since."""
    # the parser reads a term's kind case-blind (FILE:, Csv:)
    if re.search(r"(^|[\s,+])(file|csv):", spec, re.IGNORECASE):
        return parse_wind_spec(spec)
    return _parsed_field(spec)


@functools.lru_cache(maxsize=1)
def _parsed_field(spec: str) -> WindField:
    return parse_wind_spec(spec)


def check_record(crane: Crane, record: Trajectory) -> None:
    """Raise :class:`IdentificationError` unless the record has the crane's joints and
    actuators."""
    if record.joint_names != crane.joint_names:
        raise IdentificationError(f"record joints {record.joint_names} do not match crane "
                                  f"{crane.name!r} joints {crane.joint_names}")
    if list(record.actuators) != list(crane.actuators):
        raise IdentificationError(f"record actuators {record.actuators} do not match crane "
                                  f"{crane.name!r} actuators {list(crane.actuators)}")


class OutputError:
    """Weighted residuals of a re-simulation against a record (the least-squares objective).

    Parameters
    ----------
    crane : Crane
    record : Trajectory
    parameters : FrictionParameters
    fit_initial : bool
        Also fit the initial state (ignored for cranes with loop closures, whose initial state
        must satisfy the closures).
    wind : WindField, optional
        The run's wind field, replayed at the drag bodies (default the record's hook wind for
        every body).
    path : numpy.ndarray, optional
        Configurations ``(n, nq)`` along which ``wind`` is replayed (:func:`body_winds`;
        default the record's).
    """

    def __init__(self, crane: Crane, record: Trajectory, parameters: FrictionParameters,
                 fit_initial: bool = True, wind: WindField | None = None,
                 path: np.ndarray | None = None) -> None:
        check_record(crane, record)
        steps = np.diff(record.t)
        if len(record) < 20 or not np.allclose(steps, steps[0], rtol=1e-6, atol=1e-9):
            raise IdentificationError("the record needs at least 20 samples on a uniform time "
                                      "grid")
        self.crane, self.record, self.parameters = crane, record, parameters
        self.dt = float(steps[0])
        self.dyn = dynamics_for(crane)
        # The run's own wind field replays what every drag body felt; the wind measured at the
        # hook is all a measurement has (the rope meets other turbulence higher up).
        self.field = wind
        # (linear between the samples, as the rollout of a tree crane replays them)
        self.wind = wind or RecordedWind(record.t - record.t[0], record.wind,
                                         source="record wind", interp="linear")
        self.measured = np.hstack([record.q, record.v])
        self.sigma = noise_level(self.measured)
        self.fit_initial = fit_initial and not crane.closures
        self.n_theta = len(parameters.names)
        self.nx = self.measured.shape[1]
        # Tree cranes get the compiled rollout with an exact Jacobian; closures need pin's
        # constraint dynamics (numeric, finite differences).
        self.rollout = None
        if not crane.closures:
            replayed = record.wind if wind is None else body_winds(crane, record, wind, path)
            # finer substeps where a carriage meets its rail-end buffer (a kink in the force)
            refined = buffer_contact_intervals(rail_buffers(crane), record.q, record.v, self.dt)
            self.rollout = Rollout(crane, parameters, record.u[:-1], replayed, self.dt,
                                   self.dyn.friction.coulomb_velocity, refined=refined)

    def simulate(self, theta: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """States ``(n, nq + nv)`` of the re-simulation with parameters ``theta``."""
        if self.rollout is not None:
            return self.rollout.states(x0, theta)
        self.parameters.apply(self.dyn.friction, theta)
        xs = np.empty_like(self.measured)
        xs[0] = x0
        x, dt, us, rhs, wind = x0, self.dt, self.record.u, self.dyn.rhs, self.wind
        t0 = float(self.record.t[0]) if self.field is not None else 0.0
        for k in range(len(xs) - 1):
            x = rk4_step(lambda s, y, u=us[k]: rhs(s, y, u, wind), t0 + k * dt, x, dt)
            xs[k + 1] = x
        return xs

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Parameters ``θ = exp(z_θ)`` and initial state ``x_0 = y_0 + σ z_x``."""
        theta = np.exp(z[: self.n_theta])
        x0 = (self.measured[0] + z[self.n_theta:] * self.sigma if self.fit_initial
              else self.measured[0])
        return theta, x0

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Noise-normalised residuals ``(ŷ − y)/σ``, flattened."""
        theta, x0 = self.unpack(z)
        xs = self.simulate(theta, x0)
        if not np.all(np.isfinite(xs)):
            return np.full(self.measured.size, 1e6)
        return ((xs - self.measured) / self.sigma).ravel()

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """Exact ``∂r/∂z`` from the CasADi rollout (tree cranes only)."""
        theta, x0 = self.unpack(z)
        _, jac = self.rollout.jacobian(x0, theta)
        nx = self.nx
        scale = np.tile(1.0 / self.sigma, len(self.measured) - 1)[:, None]
        d_theta = jac[:, nx:] * theta[None, :] * scale
        first = np.zeros((nx, z.size))
        if not self.fit_initial:
            return np.vstack([first, d_theta])
        d_x0 = jac[:, :nx] * self.sigma[None, :] * scale
        first[:, self.n_theta:] = np.eye(nx)
        return np.vstack([first, np.hstack([d_theta, d_x0])])


#: A parameter whose 95 % interval would span more than a factor ``exp(2 · 1.96 · 0.35)`` ≈ 4
#: (``σ`` of its log above this) is not excited by the record: it is held, not reported.
EXCITATION_LIMIT = 0.35


def _fit(crane: Crane, record: Trajectory, names: tuple[str, ...], start: np.ndarray,
         fit_initial: bool, wind: WindField | None, max_nfev: int):
    params = FrictionParameters(names, crane)
    problem = OutputError(crane, record, params, fit_initial, wind)
    n_state = problem.measured.shape[1] if problem.fit_initial else 0
    z0 = np.concatenate([np.log(start), np.zeros(n_state)])
    jac = problem.jacobian if problem.rollout is not None else "2-point"
    replay = problem.field is not None and problem.rollout is not None
    # a first pass that only finds the path to replay the wind along stops early
    tol = 1e-5 if replay else 1e-8
    sol = least_squares(problem, z0, jac=jac, method="trf", x_scale=1.0, max_nfev=max_nfev,
                        diff_step=1e-4, ftol=tol, xtol=tol)
    nfev = sol.nfev
    if replay:
        # Replay the wind once more along the fitted re-simulation instead of the measured
        # positions: their noise (1 mrad of rope angle is 25 mm at the hook) is wind noise in
        # turbulence (0.01 m/s rms at the block on the README's Kaimal run), which the rollout
        # takes as forcing; it biased the trolley by 0.6 of its standard error and widened the
        # scatter beyond the intervals (trolley 44 of 51 seeds covered). Closures replay the
        # field at the simulated positions already.
        theta, x0 = problem.unpack(sol.x)
        problem = OutputError(crane, record, params, fit_initial, wind,
                              path=problem.simulate(theta, x0)[:, : crane.nq])
        sol = least_squares(problem, sol.x, jac=problem.jacobian, method="trf", x_scale=1.0,
                            max_nfev=max_nfev)
        nfev += sol.nfev
    m, p = sol.fun.size, sol.x.size
    # residuals are in units of the noise level: a fit closer than the noise (a noise-free
    # record) does not make the estimates surer than that noise would allow
    s2 = max(2.0 * sol.cost / max(m - p, 1), 1.0)
    # pinv: a parameter the record does not excite leaves JᵀJ singular; its variance then
    # comes out huge (or zero on the null space) and the excitation test below sorts it out
    info = sol.jac.T @ sol.jac
    cov = s2 * np.linalg.pinv(info, rcond=1e-14)
    theta, x0 = problem.unpack(sol.x)
    sd_log = np.sqrt(np.abs(np.diag(cov)[: len(names)]))
    # a direction of JᵀJ below 1e-12 of its largest is no information at all
    weak = np.diag(info)[: len(names)] <= 1e-12 * max(float(np.max(np.diag(info))), 1e-300)
    sd_log[weak] = np.inf
    return theta, sd_log, x0, float(np.sqrt(2.0 * sol.cost / m)), int(nfev)


def identify_friction(crane: Crane, record: Trajectory,
                      parameters: tuple[str, ...] = PARAMETERS,
                      initial: dict[str, float] | None = None,
                      fit_initial: bool = True, max_nfev: int = 200,
                      wind: WindField | str | None = None) -> IdentificationResult:
    """Fit friction and pivot damping to a recorded run.

    Parameters
    ----------
    crane : Crane
        The crane model; its URDF friction values are the starting guess unless ``initial``.
    record : Trajectory
        Recorded run (:meth:`Trajectory.load` reads the CSV).
    parameters : tuple of str
        Which of :data:`~crane_pin.identify.parameters.PARAMETERS` to fit.
    initial : dict, optional
        Starting guesses by name (default: the URDF values, or 1 where those are 0).
    fit_initial : bool
        Fit the initial state as well.
    max_nfev : int
        Limit on the optimiser's residual evaluations.
    wind : WindField or str, optional
        The run's wind field (or its SPEC), replayed at every drag body's recorded position.
        Default: the record's ``info["wind_spec"]`` (``.npz`` runs) if any, else the wind
        measured at the hook for every body (all a measurement has; turbulence that differs up
        the rope then biases the fit).

    Returns
    -------
    IdentificationResult
        Parameters the record does not excite (log-σ above :data:`EXCITATION_LIMIT`) are listed
        in ``not_excited``, held at their URDF values, and the others refitted without them.
    """
    check_record(crane, record)
    if wind is None and record.info.get("wind_spec"):
        wind = str(record.info["wind_spec"])
    if isinstance(wind, str):
        wind = _replay_field(wind)
    names = tuple(parameters)
    params = FrictionParameters(names, crane)
    start = params.values()
    for name, value in (initial or {}).items():
        if name not in params.names:
            raise IdentificationError(f"initial guess for '{name}', which is not fitted "
                                      f"({', '.join(params.names)})")
        start[params.names.index(name)] = value
    if not np.all(start > 0):
        bad = params.names[int(np.argmin(start > 0))]
        raise IdentificationError(f"starting guess of '{bad}' must be > 0, got "
                                  f"{start[params.names.index(bad)]!r}; pass an initial value")
    guess = dict(zip(names, start))
    held: list[str] = []
    active = list(names)
    while True:
        theta, sd_log, x0, rms, nfev = _fit(crane, record, tuple(active),
                                            np.array([guess[n] for n in active]), fit_initial,
                                            wind, max_nfev)
        loose = [n for n, s in zip(active, sd_log) if not s <= EXCITATION_LIMIT]
        if not loose:
            break
        # hold the least determined one and refit: one weak parameter inflates its partners'
        worst = active[int(np.argmax(np.where(np.isfinite(sd_log), sd_log, np.inf)))]
        held.append(worst)
        active.remove(worst)
        if not active:
            raise IdentificationError(f"the record excites none of {', '.join(names)} (95 % "
                                      "intervals wider than a factor 4); drive both axes back "
                                      "and forth, and let the block sway")
    urdf = FrictionParameters(tuple(held), crane).values() if held else np.zeros(0)
    return IdentificationResult(active, theta, theta * sd_log, theta * np.exp(-Z95 * sd_log),
                                theta * np.exp(Z95 * sd_log), rms, nfev, x0,
                                not_excited=dict(zip(held, urdf.tolist())))
