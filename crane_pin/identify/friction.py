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
``σ_c`` is each channel's noise level, estimated from the record as ``std(Δy_c)/√2``
(sample-to-sample differences of a densely sampled smooth signal are noise). The initial state
is fitted too (for cranes without loop closures), since a noisy first sample would bias the
damping.

Confidence intervals: with the Jacobian ``J`` of the weighted residuals at the optimum and
``s² = SSR/(m − p)``, ``Cov(log θ) = s² (JᵀJ)⁻¹`` and the 95 % interval is
``θ · exp(± 1.96 σ_logθ)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from crane_pin.dynamics.constrained import dynamics_for
from crane_pin.exceptions import IdentificationError
from crane_pin.identify.parameters import PARAMETERS, UNITS, FrictionParameters
from crane_pin.identify.rollout import Rollout
from crane_pin.model.crane import Crane
from crane_pin.simulation.integrators import rk4_step
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.wind.recorded import RecordedWind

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

    def as_dict(self) -> dict[str, dict[str, float | str]]:
        return {n: {"value": float(v), "stderr": float(s), "ci95_low": float(lo),
                    "ci95_high": float(hi), "unit": UNITS[n]}
                for n, v, s, lo, hi in zip(self.names, self.values, self.stderr, self.low,
                                           self.high)}

    def table(self) -> str:
        """Plain-text table of the estimates."""
        rows = [f"{'parameter':<16} {'value':>12} {'± stderr':>11} {'95 % CI':>27}  unit"]
        for n, v, s, lo, hi in zip(self.names, self.values, self.stderr, self.low, self.high):
            rows.append(f"{n:<16} {v:12.5g} {s:11.3g} [{lo:12.5g}, {hi:12.5g}]  {UNITS[n]}")
        rows.append(f"rms normalised residual {self.rms_residual:.3f}, {self.nfev} simulations")
        return "\n".join(rows)

    def __repr__(self) -> str:
        est = ", ".join(f"{n}={v:.4g}" for n, v in zip(self.names, self.values))
        return f"IdentificationResult({est}, rms_residual={self.rms_residual:.3f})"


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
    """

    def __init__(self, crane: Crane, record: Trajectory, parameters: FrictionParameters,
                 fit_initial: bool = True) -> None:
        if record.joint_names != crane.joint_names:
            raise IdentificationError(f"record joints {record.joint_names} do not match crane "
                                      f"{crane.name!r} joints {crane.joint_names}")
        if list(record.actuators) != list(crane.actuators):
            raise IdentificationError(f"record actuators {record.actuators} do not match crane "
                                      f"{crane.name!r} actuators {list(crane.actuators)}")
        steps = np.diff(record.t)
        if len(record) < 20 or not np.allclose(steps, steps[0], rtol=1e-6, atol=1e-9):
            raise IdentificationError("the record needs at least 20 samples on a uniform time "
                                      "grid")
        self.crane, self.record, self.parameters = crane, record, parameters
        self.dt = float(steps[0])
        self.dyn = dynamics_for(crane)
        self.wind = RecordedWind(record.t - record.t[0], record.wind, source="record wind")
        self.measured = np.hstack([record.q, record.v])
        sigma = np.std(np.diff(self.measured, axis=0), axis=0) / np.sqrt(2.0)
        span = np.ptp(self.measured, axis=0)
        self.sigma = np.maximum(sigma, 1e-6 * np.maximum(span, 1e-3))
        self.fit_initial = fit_initial and not crane.closures
        self.n_theta = len(parameters.names)
        self.nx = self.measured.shape[1]
        # Tree cranes get the compiled rollout with an exact Jacobian; closures need pin's
        # constraint dynamics (numeric, finite differences).
        self.rollout = (None if crane.closures else
                        Rollout(crane, parameters, record.u[:-1], record.wind, self.dt,
                                self.dyn.friction.coulomb_velocity))

    def simulate(self, theta: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """States ``(n, nq + nv)`` of the re-simulation with parameters ``theta``."""
        if self.rollout is not None:
            return self.rollout.states(x0, theta)
        self.parameters.apply(self.dyn.friction, theta)
        xs = np.empty_like(self.measured)
        xs[0] = x0
        x, dt, us, rhs, wind = x0, self.dt, self.record.u, self.dyn.rhs, self.wind
        for k in range(len(xs) - 1):
            x = rk4_step(lambda s, y, u=us[k]: rhs(s, y, u, wind), k * dt, x, dt)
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


def identify_friction(crane: Crane, record: Trajectory,
                      parameters: tuple[str, ...] = PARAMETERS,
                      initial: dict[str, float] | None = None,
                      fit_initial: bool = True, max_nfev: int = 200) -> IdentificationResult:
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

    Returns
    -------
    IdentificationResult
    """
    params = FrictionParameters(tuple(parameters), crane)
    problem = OutputError(crane, record, params, fit_initial)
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
    n_state = problem.measured.shape[1] if problem.fit_initial else 0
    z0 = np.concatenate([np.log(start), np.zeros(n_state)])
    jac = problem.jacobian if problem.rollout is not None else "2-point"
    sol = least_squares(problem, z0, jac=jac, method="trf", x_scale=1.0, max_nfev=max_nfev,
                        diff_step=1e-4)
    m, p = sol.fun.size, sol.x.size
    s2 = 2.0 * sol.cost / max(m - p, 1)
    jac = sol.jac
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        raise IdentificationError("the record does not excite the fitted parameters (singular "
                                  "Jacobian); drive both axes back and forth, and let the "
                                  "block sway") from None
    theta, x0 = problem.unpack(sol.x)
    sd_log = np.sqrt(np.diag(cov)[: len(params.names)])
    return IdentificationResult(list(params.names), theta, theta * sd_log,
                                theta * np.exp(-Z95 * sd_log), theta * np.exp(Z95 * sd_log),
                                float(np.sqrt(2.0 * sol.cost / m)), int(sol.nfev), x0)

