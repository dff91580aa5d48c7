"""State and wind estimation from the crane's sensors: an EKF on the MPC's prediction model.

:class:`CraneEKF` is an extended Kalman filter on the augmented state

    z = [x, w, s, b]:   x the prediction model's state (:mod:`mpc.crane.model`, derived from the
                        ``pin.Model``: the twin's ``[q; v]``), w the horizontal wind at the hook
                        [m/s], s the horizontal wind at the anemometer (on the trolley, at the
                        suspension point) [m/s], b the sway sensor's bias [rad] (random walk),

with the model's RK4 transition over one control period (inputs held, the substeps of the MPC's
stability rule) and its exact Jacobian from CasADi (docs/physics.md §3.6: the standard
estimator for a crane, wind as a random-walk state). The measurements are those of
:class:`crane_pin.sensors.SensorSuite`: the axis encoders, the sway angles
``sway(x) − latency · sway_rate(x) + b`` (the sensor's latency to first order) and the
anemometer ``s``. The current wind force on the hook is
``½ ρ (C_D A) |w − v_hook| (w − v_hook)`` with the model's drag area.

The hook wind is not the anemometer's: the anemometer rides the trolley (on the shipyard gantry
25 m above the hook), and across that height turbulence is coherent only at its slowest
frequencies (Davenport ``exp(−a f Δz / U)``, ``a`` = :data:`COHERENCE_DECAY`; in the forecast
study's Kaimal field the two winds are 2 m/s RMS apart, correlation 0.37). A filter that takes
the anemometer as the hook's wind holds the sway at the wrong drag equilibrium. So the two are
separate states: ``s`` a random walk that the anemometer measures, and ``w`` the low-passed
``r s`` plus its own random walk,

    w⁺ = w + (1 − e^{−Δt/τ}) (r s − w) + n_w,     τ = c a Δz / max(U, 1 m/s),

with ``r = (z_hook / z_anemometer)^α`` the ratio of the mean wind profile between the two
heights (power law, ``α`` = ``profile_exponent``; 0 = the same mean at both), ``U = |s|`` and
``c = √(e² − 1) / (2π) ≈ 0.40``: the first-order lag whose gain falls to ``1/e`` at the
frequency ``U / (a Δz)`` where the Davenport coherence does. What the lag leaves out, the hook
wind's own gusts, the filter estimates from the sway dynamics (the drag force moves the hook,
the rope's pull on the trolley shows in the encoders against the known drive force).

Which of the two holds is the weather's, not the crane's: a wind uniform in height (a gust
front, a record taken at the hook) makes the anemometer an exact hook-wind sensor. So
:class:`WindModelBank` runs one filter per hypothesis (coherent, ``a = 0``, and Davenport) and
weighs them by the likelihood of their innovations.

:class:`EstimatingController` wraps any controller of the simulator's protocol ``ctrl(t, q, v,
wind)``: at each sample it measures the true plant with the sensors, runs one step of the bank
and calls the inner controller with the estimated ``(q̂, v̂)`` and hook wind ``ŵ`` (on a chain
or a multi-rope block, whose MPC predicts with the reduced pendulum and whose baselines then run
on it (the LQR designed on it), the filter runs on that model and hands the controller the
model's state, which has no map back to the joints). Its
``summary()`` carries the estimates (``estimate``: the ``est_<state>`` columns of the
trajectory file) and the estimator's step time.
"""

from __future__ import annotations

import copy
import logging
import math
import time

import casadi as ca
import numpy as np

from crane_pin import laws
from crane_pin.dynamics.drag import AIR_DENSITY
from crane_pin.exceptions import ControllerError, SymbolicError
from crane_pin.model.crane import Crane
from crane_pin.sensors import SensorConfig, SensorSuite
from crane_pin.symbolic.codegen import compile_function
from crane_pin.symbolic.integrators import rk4_step
from crane_pin.wind.base import WindField
from crane_pin.wind.turbulence import COHERENCE_DECAY
from mpc.crane.model import PREDICTION_COULOMB_VELOCITY, PredictionModel, make_model

#: ``h ρ`` bound of the RK4 substeps (as the MPC's prediction,
#: :data:`mpc.crane.controller.RK4_STEP_RHO`).
RK4_STEP_RHO = 2.0
#: ``c`` of the coherence lag ``τ = c a Δz / U`` (see the module docstring).
LAG_FACTOR = math.sqrt(math.e ** 2 - 1.0) / (2.0 * math.pi)
#: Smallest measurement standard deviations (a noise-free channel still needs ``R > 0``):
#: encoders [m], sway [rad], anemometer [m/s].
MIN_STD = (1e-5, 1e-6, 1e-3)

log = logging.getLogger(__name__)


def _wind_parameter(model: PredictionModel, w: ca.SX) -> ca.SX:
    """The model's wind parameter from one hook wind (repeated if it takes one per body)."""
    n = model.f.numel_in(2)
    if n == 2:
        return w
    return ca.reshape(ca.repmat(w, n // 2, 1), model.f.size_in(2))


def twin_unfit(crane: Crane) -> str | None:
    """Why the EKF cannot run on ``crane``'s twin (then it needs the controller's reduced model,
    :func:`mpc.crane.model.pendulum_model`), or ``None``: a multi-rope block has no tree twin
    (its ropes close loops), and a chain's twin is too large for the filter (its covariance
    and Jacobian over all the links' states at every control step)."""
    links = len(crane.roles.rope_joints) // 2
    if crane.closures:
        return f"hangs its block from {len(crane.closures)} ropes"
    if links > 1:
        return f"has a {links}-link rope"
    return None


class _EstimateParts:
    """The parts of an estimate ``x = [crane state (nx); hook wind (2); anemometer wind (2);
    sway sensor bias]`` (one filter's, or a bank's mixture)."""

    x: np.ndarray | None
    nx: int

    @property
    def wind(self) -> np.ndarray:
        """Estimated wind at the hook [m/s]."""
        return self.x[self.nx:self.nx + 2].copy()

    @property
    def anemometer_wind(self) -> np.ndarray:
        """Estimated wind at the anemometer [m/s]."""
        return self.x[self.nx + 2:self.nx + 4].copy()

    @property
    def bias(self) -> np.ndarray:
        """Estimated sway sensor bias [rad]."""
        return self.x[self.nx + 4:].copy()


class CraneEKF(_EstimateParts):
    """Extended Kalman filter on a :class:`~mpc.crane.model.PredictionModel` plus the hook's
    and the anemometer's wind and the sway bias (the module docstring gives the model).

    Parameters
    ----------
    crane : Crane
    dt : float
        Filter period [s] (the control period).
    measurement_std : array_like
        Standard deviation of each measurement channel (encoders per axis [m], sway x, y [rad],
        anemometer x, y [m/s]); floored at :data:`MIN_STD`.
    latency : float
        Sway sensor latency [s] (compensated to first order in the measurement model).
    model : PredictionModel, optional
        Default: the twin with the MPC's Coulomb smoothing
        (:data:`mpc.crane.model.PREDICTION_COULOMB_VELOCITY`), the MPC's default.
    accel_std : float
        Process noise: white acceleration on every joint, as a fraction of ``g`` per joint
        (axes [m/s²], rope angles [rad/s²] scaled by the rope length) [-].
    wind_walk : float
        Random-walk intensity of the anemometer's wind ``s`` [m/s per √s].
    hook_wind_walk : float
        Random-walk intensity of the hook wind's own part ``n_w`` [m/s per √s]. With the
        Davenport lag (τ ≈ 10 s at 12 m/s on the shipyard gantry) 1.0 gives the stationary
        hook-anemometer difference of the forecast study's Kaimal field (2 m/s RMS); in its
        hold (perfect forecast, realistic sensors, one Davenport filter) 0.5 / 1.0 / 1.5 / 2.0
        held the hook at 0.27 / 0.19 / 0.19 / 0.20 m RMS; 1.5 with the bank: 0.186 m.
    bias_walk : float
        Random-walk intensity of the sway bias [rad per √s].
    bias_std : float
        Prior standard deviation of the sway bias [rad].
    profile_exponent : float
        Power-law exponent ``α`` of the mean wind between the anemometer and the hook [-].
    coherence_decay : float
        Davenport decay ``a`` of the coherence between the two heights [-].
    anemometer_height : float, optional
        Height of the anemometer [m]; default the suspension point's at ``crane.q0``.
    rho : float
        Air density [kg/m³].
    compiled : bool
        Compile the filter step with gcc (:func:`crane_pin.symbolic.codegen.compile_function`,
        cached on disk); without a compiler it runs in the CasADi VM (logged).
    """

    def __init__(self, crane: Crane, dt: float, measurement_std: np.ndarray, *,
                 latency: float = 0.0, model: PredictionModel | None = None,
                 accel_std: float = 1e-3, wind_walk: float = 1.0, hook_wind_walk: float = 1.5,
                 bias_walk: float = 1e-5, bias_std: float = 0.01,
                 profile_exponent: float = 0.0, coherence_decay: float = COHERENCE_DECAY,
                 anemometer_height: float | None = None, rho: float = AIR_DENSITY,
                 compiled: bool = True) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ControllerError(f"EKF period must be finite and > 0 s, got {dt!r}")
        for name, value in (("profile_exponent", profile_exponent),
                            ("coherence_decay", coherence_decay)):
            if not (math.isfinite(value) and value >= 0):
                raise ControllerError(f"EKF {name} must be finite and >= 0, got {value!r}")
        self.crane, self.dt = crane, float(dt)
        self.model = model or make_model("twin", crane, rho=rho,
                                         coulomb_velocity=PREDICTION_COULOMB_VELOCITY)
        m = self.model
        self.nx = m.nx
        self.nz = m.nx + 6
        self.ny = len(m.axis_q) + 4
        std = np.asarray(measurement_std, dtype=float).ravel()
        if std.size != self.ny:
            raise ControllerError(f"EKF: {std.size} measurement deviations for {self.ny} "
                                  "channels (encoders, sway x/y, anemometer x/y)")
        floor = np.array([MIN_STD[0]] * len(m.axis_q) + [MIN_STD[1]] * 2 + [MIN_STD[2]] * 2)
        self.R = np.diag(np.maximum(std, floor) ** 2)
        self.latency = float(latency)
        self.profile_exponent = float(profile_exponent)
        self.anemometer_height = float(crane.suspension_point(crane.q0)[2]
                                       if anemometer_height is None else anemometer_height)
        if not (math.isfinite(self.anemometer_height) and self.anemometer_height > 0):
            raise ControllerError("EKF anemometer_height must be finite and > 0 m, got "
                                  f"{anemometer_height!r}")
        # the coherence lag's length c a Δz [m] (τ = it / U), at the start's hook height
        dz = abs(self.anemometer_height - float(crane.hook_position(crane.q0)[2]))
        self._lag_per_decay = LAG_FACTOR * dz
        self.lag_length = self._lag_per_decay * float(coherence_decay)
        # drag area whose law force is the equilibrium's m g tan θ_qs = m g k |w| w: the gain
        # over the law's force per m² at 1 m/s (½ ρ), so the area does not depend on the law;
        # per plane (k_x, k_y) on a multi-rope block's reduced model
        per_area = float(laws.drag_force(1.0, np.ones(1), rho, laws.NUMPY)[0])
        self._cda = m.drag_gain * crane.suspended_mass * crane.gravity / per_area
        nq = m.nx // 2
        rope = crane.rope_length(crane.q0)
        g = crane.gravity
        acc = np.full(nq, accel_std * g)
        rope_q = [i for i in range(nq) if i not in set(m.axis_q.tolist())]
        acc[rope_q] = accel_std * g / rope
        q = np.zeros(self.nz)
        # white acceleration a over dt: velocity variance a² dt (position follows through F)
        q[nq:m.nx] = acc ** 2 * self.dt
        q[m.nx:m.nx + 2] = hook_wind_walk ** 2 * self.dt
        q[m.nx + 2:m.nx + 4] = wind_walk ** 2 * self.dt
        q[m.nx + 4:] = bias_walk ** 2 * self.dt
        self.Q = np.diag(q)
        self.bias_std = float(bias_std)
        self._build(crane, rho, compiled)
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None

    def _wind_model(self, x: ca.SX, s: ca.SX, lag: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """``(r, a, φ)`` of the hook wind's model for the model state ``x``, anemometer wind
        ``s`` and lag length ``lag`` [m] (``τ = lag / U``): the profile ratio ``r`` (``r s`` is
        what the hook wind relaxes to), the relaxation ``a = 1 − e^{−Δt/τ}`` over one period,
        and the fraction ``φ`` of the own random walk's variance ``q_w² Δt`` that the exact
        discretisation of the Ornstein-Uhlenbeck relaxation keeps, ``φ = τ a (2 − a) / (2 Δt)``
        (1 for ``τ ≫ Δt``; 0 for ``lag = 0``, the coherent model: the hook wind is ``r s``)."""
        if self.profile_exponent == 0.0:
            r = ca.SX(1.0)
        else:
            z_hook = ca.fmax(self.model.hook(x)[2], 1e-3)
            r = (z_hook / self.anemometer_height) ** self.profile_exponent
        speed = ca.sqrt(ca.dot(s, s) + 1.0)  # a smooth max(|s|, 1 m/s)
        # + 1e-9 m: at lag 0 the exponent is −1e8 (a = 1, φ ≈ 0) and its derivative finite
        tau = (lag + 1e-9) / speed
        a = 1.0 - ca.exp(-self.dt / tau)
        return r, a, tau * a * (2.0 - a) / (2.0 * self.dt)

    def _build(self, crane: Crane, rho: float, compiled: bool) -> None:
        """The whole filter step as one CasADi Function (compiled with gcc when available:
        the VM interprets the ~30 k instructions of the RK4 map, its Jacobian and the covariance
        algebra several times slower than the 0.2 ms budget)."""
        m = self.model
        nz, nq = self.nz, m.nx // 2
        z = ca.SX.sym("z", nz)
        us = ca.SX.sym("u", m.nu)
        P = ca.SX.sym("P", nz, nz)
        y_meas = ca.SX.sym("y", self.ny)
        # noise covariances and latency are inputs, so one compiled library serves every sensor set
        Qs = ca.SX.sym("Q", nz, nz)
        Rs = ca.SX.sym("R", self.ny, self.ny)
        lat = ca.SX.sym("latency")
        lag = ca.SX.sym("lag")
        x, w, s, b = z[:m.nx], z[m.nx:m.nx + 2], z[m.nx + 2:m.nx + 4], z[m.nx + 4:]
        wp = _wind_parameter(m, w)
        jac = ca.Function("fx", [z, us], [ca.jacobian(m.f(x, us, wp), x)])
        rest = np.concatenate([m.state(crane.q0, np.zeros(crane.nv)), np.zeros(6)])
        rho_j = np.abs(np.linalg.eigvals(jac(rest, np.zeros(m.nu)).full())).max()
        self.substeps = max(1, int(math.ceil(self.dt * rho_j / RK4_STEP_RHO)))
        h = self.dt / self.substeps
        xs = x
        for _ in range(self.substeps):
            xs = rk4_step(m.f, xs, us, wp, h)
        ratio, relax, own = self._wind_model(x, s, lag)
        z_pred = ca.vertcat(xs, w + relax * (ratio * s - w), s, b)
        F = ca.jacobian(z_pred, z)
        # noise map: the anemometer wind's step reaches the hook wind through the relaxation
        # (a r), the hook wind keeps the part φ of its own walk's variance
        G = ca.SX.eye(nz)
        for i in range(2):
            G[m.nx + i, m.nx + i] = ca.sqrt(own)
            G[m.nx + i, m.nx + 2 + i] = relax * ratio
        Q_eff = G @ Qs @ G.T
        P_pred = F @ P @ F.T + Q_eff
        # measurement model at the prediction
        zp = ca.SX.sym("zp", nz)
        xp, wpred, sp, bp = zp[:m.nx], zp[m.nx:m.nx + 2], zp[m.nx + 2:m.nx + 4], zp[m.nx + 4:]
        sway = m.sway(xp)
        lat_p = ca.SX.sym("lat")
        y_of = ca.vertcat(xp[m.axis_q.tolist()], sway[:2] - lat_p * sway[2:] + bp, sp)
        measure = ca.Function("ekf_measure", [zp, lat_p], [y_of, ca.jacobian(y_of, zp)])
        y_hat, H = measure(z_pred, lat)
        innovation = y_meas - y_hat
        PHt = P_pred @ H.T
        S = H @ PHt + Rs
        K = ca.solve(S, PHt.T).T
        z_new = z_pred + K @ innovation
        IKH = ca.DM.eye(nz) - K @ H
        P_new = IKH @ P_pred @ IKH.T + K @ Rs @ K.T  # Joseph form: symmetric, PSD
        P_new = 0.5 * (P_new + P_new.T)
        # wind force on the hook at the updated estimate
        v_hook = ca.jtimes(m.hook(xp), xp, ca.vertcat(xp[nq:], ca.DM.zeros(nq)))[:2]
        rel = wpred - v_hook
        force_of = ca.Function("ekf_force", [zp], [laws.drag_force(self._cda, rel, rho)])
        # log-likelihood of the innovation, up to the constant −(n_y/2) ln 2π (for the bank)
        loglik = -0.5 * (ca.dot(innovation, ca.solve(S, innovation)) + ca.log(ca.det(S)))
        step = ca.Function("ekf_step", [z, P, us, y_meas, Qs, Rs, lat, lag],
                           [z_new, P_new, innovation, S, force_of(z_new), loglik],
                           ["z", "P", "u", "y", "Q", "R", "latency", "lag"],
                           ["z_new", "P_new", "innovation", "S", "force", "loglik"])
        #: ``transition(z, u_s) -> z⁺`` and ``measure(z, latency) -> (y, H)``: the filter's
        #: model (e.g. to simulate a truth that follows it exactly)
        self.transition = ca.Function("ekf_transition", [z, us, lag], [z_pred])
        self.measure = measure
        #: ``wind_relation(z, lag) -> (r, a, φ)`` of the hook wind's model (:meth:`_wind_model`)
        self.wind_relation = ca.Function("ekf_wind_relation", [z, lag], [ratio, relax, own])
        #: ``process_noise(z, Q, lag) -> G Q Gᵀ``: the covariance of the transition's noise
        self.process_noise = ca.Function("ekf_process_noise", [z, Qs, lag], [Q_eff])
        self.compiled = False
        if compiled:
            try:
                step = compile_function(step)
                self.compiled = True
            except SymbolicError as exc:
                log.info("EKF runs in the CasADi VM, not compiled: %s", str(exc).splitlines()[0])
        self._step = step
        self._force = force_of
        self._bind()

    def _bind(self) -> None:
        """Zero-copy evaluation on preallocated arrays: converting a 14×14 covariance to a DM
        and back costs more than the compiled step itself."""
        step = self._step
        self._buffers = [np.zeros(step.numel_in(i)) for i in range(step.n_in())]
        self._outputs = [np.zeros(step.numel_out(i)) for i in range(step.n_out())]
        buf, self._eval = step.buffer()
        for i, a in enumerate(self._buffers):
            buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self._outputs):
            buf.set_res(i, memoryview(r))
        self._buffer = buf

    def variant(self, coherence_decay: float) -> CraneEKF:
        """The same filter (its compiled step shared) with another coherence decay ``a`` of
        the hook wind's model, e.g. 0: the anemometer's wind is the hook's; not started."""
        if not (math.isfinite(coherence_decay) and coherence_decay >= 0):
            raise ControllerError(f"EKF coherence_decay must be finite and >= 0, got "
                                  f"{coherence_decay!r}")
        other = copy.copy(self)
        other.lag_length = self._lag_per_decay * float(coherence_decay)
        other.x = other.P = None
        other._bind()
        return other

    # -- filter ----------------------------------------------------------------------------------
    def initialize(self, x0: np.ndarray, w0: np.ndarray, P0: np.ndarray | None = None) -> None:
        """Start from the model state ``x0``, the anemometer's wind ``w0`` [m/s] (the hook's
        taken as ``r w0``) and zero bias; ``P0`` default: :meth:`default_covariance`. The
        noise covariances :attr:`Q`, :attr:`R`, the latency and the lag are read here, for
        the whole run."""
        x0 = np.asarray(x0, float)
        s0 = np.asarray(w0, float)
        z0 = np.concatenate([x0, s0, s0, np.zeros(2)])
        ratio = float(self.wind_relation(z0, self.lag_length)[0])
        self.x = np.concatenate([x0, ratio * s0, s0, np.zeros(2)])
        self.P = self.default_covariance() if P0 is None else np.array(P0, dtype=float)
        q_in, r_in, lat_in, lag_in = self._buffers[4:]
        q_in[:] = self.Q.ravel(order="F")
        r_in[:] = self.R.ravel(order="F")
        lat_in[:] = self.latency
        lag_in[:] = self.lag_length
        self.force = self._force(self.x).full().ravel()

    def default_covariance(self) -> np.ndarray:
        """Initial covariance: encoder variance on the axes, sway variance plus the bias prior on
        the rope angles, (0.05 m/s)² and (0.01 rad/s)² on the speeds, the anemometer variance
        plus (1 m/s)² on the anemometer's wind and plus (2 m/s)² more on the hook's (the two
        heights' turbulence differs by about that much), ``bias_std²`` on the bias."""
        m = self.model
        nq = m.nx // 2
        r = np.diag(self.R)
        p = np.zeros(self.nz)
        n_ax = len(m.axis_q)
        p[:nq] = r[n_ax] + self.bias_std ** 2
        p[m.axis_q] = r[:n_ax]
        p[nq:m.nx] = 0.01 ** 2
        p[nq + m.axis_q] = 0.05 ** 2
        p[m.nx + 2:m.nx + 4] = r[n_ax + 2:] + 1.0
        p[m.nx:m.nx + 2] = p[m.nx + 2:m.nx + 4] + (0.0 if self.lag_length == 0.0 else 4.0)
        p[m.nx + 4:] = self.bias_std ** 2
        return np.diag(p)

    def step(self, u_scaled: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One period: predict with the scaled input ``u / u_scale`` held, then fuse the
        measurement ``y``; returns the state estimate. :attr:`innovation` is ``y − h(ẑ⁻)``
        and :attr:`S` its covariance, :attr:`loglik` its Gaussian log-likelihood
        ``−(νᵀ S⁻¹ ν + ln det S) / 2``."""
        z_in, p_in, u_in, y_in = self._buffers[:4]
        z_in[:] = self.x
        p_in[:] = self.P.ravel(order="F")
        u_in[:] = u_scaled
        y_in[:] = y
        self._eval()
        z, P, innovation, S, force, loglik = self._outputs
        self.loglik = float(loglik[0])
        self.x = z.copy()
        self.P = P.reshape(self.nz, self.nz, order="F").copy()
        self.innovation, self.S = innovation.copy(), S.reshape(self.ny, self.ny, order="F").copy()
        self.force = force.copy()
        return self.x


class WindModelBank(_EstimateParts):
    """Two (or more) :class:`CraneEKF` that differ in the hook wind's model only, weighed by how
    well each predicts the measurements: a multiple-model adaptive estimator (Magill 1965;
    Bar-Shalom, Li & Kirubarajan 2001, §11.6).

    Whether the anemometer's wind is the hook's depends on the site and the weather, not on the
    crane: a wind uniform in height (a record taken at the hook, a front's gust) makes the
    anemometer an exact hook-wind sensor, Davenport turbulence across the 25 m between them
    makes it nearly useless above 0.05 Hz. One filter tuned for either is badly wrong in the
    other case (the decorrelated model lags a 9 m/s gust that the anemometer saw at once; the
    coherent one holds the sway at the anemometer's drag equilibrium). So each hypothesis runs
    its own filter (sharing the compiled step), and its probability ``μ_i`` follows the
    Gaussian likelihood of its innovation ``ν_i ~ N(0, S_i)``,

        μ_i ← μ_i N(ν_i; 0, S_i) / Σ_j μ_j N(ν_j; 0, S_j),

    after a switch ``μ ← (1 − p) μ + p / n`` per step (the weather may change: no model's
    probability reaches zero). The estimate is the mixture ``Σ μ_i ẑ_i``.

    Parameters
    ----------
    ekf : CraneEKF
        The filter; its :meth:`CraneEKF.variant` per coherence decay gives the others.
    coherence_decays : sequence of float
        Davenport decays ``a`` of the hypotheses (0 = coherent, the anemometer reads the hook's
        wind).
    switch : float
        Per-step switch probability ``p`` [-]. At 1e-2 the coherent model kept 16 % of the
        weight on average in the forecast study's Kaimal hold (0.203 m hook error RMS with a
        hook-wind walk of 1.0); at 1e-3 0.184 m (walk 1.5).
    """

    def __init__(self, ekf: CraneEKF, coherence_decays=(0.0, COHERENCE_DECAY),
                 switch: float = 1e-3) -> None:
        decays = [float(a) for a in coherence_decays]
        if not decays:
            raise ControllerError("wind model bank: no coherence decay given")
        if not (math.isfinite(switch) and 0.0 <= switch < 1.0):
            raise ControllerError(f"wind model bank: switch probability must be in [0, 1), "
                                  f"got {switch!r}")
        self.coherence_decays = decays
        self.filters = [ekf.variant(a) for a in decays]
        self.switch = float(switch)
        self.model, self.substeps, self.compiled = ekf.model, ekf.substeps, ekf.compiled
        self.nx, self.nz = ekf.nx, ekf.nz
        self.x: np.ndarray | None = None
        self.probabilities = np.full(len(decays), 1.0 / len(decays))
        #: steps at which no filter's likelihood was a finite number (the weights were kept)
        self.degenerate_steps = 0

    def initialize(self, x0: np.ndarray, w0: np.ndarray) -> None:
        """Start every filter (:meth:`CraneEKF.initialize`) at equal probabilities."""
        for f in self.filters:
            f.initialize(x0, w0)
        self.probabilities = np.full(len(self.filters), 1.0 / len(self.filters))
        self._mix()

    def step(self, u_scaled: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One period of every filter, then the probabilities and the mixture."""
        # plain floats: a handful of numpy calls on 2-vectors would cost more than a filter step
        for f in self.filters:
            f.step(u_scaled, y)
        # a singular innovation covariance gives a log-likelihood of ±inf or nan: such a
        # filter gets no weight this step; if none is finite the weights are kept (logged,
        # counted) rather than turned into nan
        usable = [f.loglik if math.isfinite(f.loglik) else None for f in self.filters]
        if all(loglik is None for loglik in usable):
            self.degenerate_steps += 1
            log.warning("wind model bank: no filter has a finite likelihood (step %d of that "
                        "kind); weights kept at %s", self.degenerate_steps,
                        np.round(self.probabilities, 4).tolist())
        else:
            top = max(loglik for loglik in usable if loglik is not None)
            floor = self.switch / len(self.filters)
            mu = [((1.0 - self.switch) * p + floor) * (0.0 if loglik is None
                                                       else math.exp(loglik - top))
                  for p, loglik in zip(self.probabilities, usable)]
            self.probabilities = np.array(mu) / sum(mu)
        self._mix()
        return self.x

    def _mix(self) -> None:
        mu, filters = self.probabilities, self.filters
        x, force = mu[0] * filters[0].x, mu[0] * filters[0].force
        for p, f in zip(mu[1:], filters[1:]):
            x += p * f.x
            force += p * f.force
        self.x, self.force = x, force


class EstimatingController:
    """Measure, estimate, control: an inner controller fed the EKF's estimate.

    Implements the simulator's protocol (``control_dt``, ``reset``, ``__call__``, ``summary``).
    The inner controller receives ``(q̂, v̂)`` mapped from the EKF's model state (the twin's state
    is ``[q; v]`` itself) and the estimated hook wind ``ŵ`` in place of the measured one; off
    the one-link twin (:func:`twin_unfit`) the filter runs on the inner controller's reduced
    ``model`` and hands it that model's state through ``inner.control_state(t, x̂, ŵ)``.

    Parameters
    ----------
    inner : controller
        E.g. :class:`mpc.crane.controller.CraneMPC` or :class:`mpc.crane.baselines.LQRController`.
    crane : Crane
    sensors : SensorConfig
    ekf_options : dict, optional
        Keyword arguments of :class:`CraneEKF`.
    coherence_decays : sequence of float
        The hook wind's models of the :class:`WindModelBank` (one value: a single filter).
    """

    def __init__(self, inner, crane: Crane, sensors: SensorConfig,
                 ekf_options: dict | None = None,
                 coherence_decays=(0.0, COHERENCE_DECAY)) -> None:
        if not hasattr(inner, "control_dt"):
            raise ControllerError(f"the estimator needs a sampled controller (control_dt); "
                                  f"{inner!r} has none")
        self.inner, self.crane, self.config = inner, crane, sensors
        self.task = getattr(inner, "task", None)  # the move, for the closed-loop statistics
        self.control_dt = float(inner.control_dt)
        model = getattr(inner, "model", None)
        twin = model if isinstance(model, PredictionModel) and model.name.startswith("twin") \
            else None
        #: the EKF runs on the inner controller's reduced model (the MPC's, or a baseline's
        #: with ``model="pendulum"``) and hands it that model's state (``control_state``): a
        #: reduced state has no map back to the joints' (q, v)
        self.reduced = (isinstance(model, PredictionModel) and twin is None
                        and hasattr(inner, "control_state"))
        unfit = twin_unfit(crane)
        if not self.reduced and (unfit or twin is None and isinstance(model, PredictionModel)):
            # refused before anything is compiled: without the controller's reduced model the
            # filter needs the one-link twin
            what = unfit or f"is predicted with the {model.name} model"
            raise ControllerError(
                f"sensors {sensors.name!r}: crane {crane.name!r} {what}; the EKF runs on the "
                "one-link twin (its state maps to the joints' q, v) or on the controller's "
                f"reduced model, which {type(inner).__name__} has none of (pass "
                "model='pendulum' to the baseline or the MPC, as make_controller does for "
                "sensors); or use --sensors ideal for this crane")
        self.suite = SensorSuite(crane, sensors)
        ekf = CraneEKF(crane, self.control_dt, self.suite.noise_std,
                       latency=sensors.sway.latency, model=model if self.reduced else twin,
                       bias_std=max(float(np.max(np.abs(sensors.sway.bias))), 1e-4),
                       **{"profile_exponent": sensors.anemometer.profile_exponent,
                          **(ekf_options or {})})
        self.ekf = WindModelBank(ekf, coherence_decays)
        self.name = f"{getattr(inner, 'name', type(inner).__name__)}+ekf[{sensors.name}]"
        self._start()

    def reset(self, crane: Crane | None = None, wind: WindField | None = None) -> None:
        """Start a run in ``wind``: sensors, filter, and the inner controller's own reset."""
        self.suite.reset(wind)
        if hasattr(self.inner, "reset"):
            self.inner.reset(crane, wind)
        self._start()

    def _start(self) -> None:
        self.ekf.x = None
        self._u = None
        self._log_t: list[float] = []
        self._log: list[np.ndarray] = []
        self._step_s: list[float] = []

    def _initial_state(self, y: np.ndarray) -> np.ndarray:
        """Model state from the first measurement: axes from the encoders, every rope joint at
        the measured sway angles shared out over the links (the reduced model: its pendulum
        angles), at rest."""
        crane, m = self.crane, self.ekf.model
        n_ax = len(m.axis_q)
        if self.reduced:
            x = m.state(crane.q0, np.zeros(crane.nv))
            x[m.axis_q] = y[:n_ax]
            x[n_ax:n_ax + 2] = y[n_ax:n_ax + 2]  # [gantry, trolley, θx, θy, (ψ)] + rates
            return x
        q = crane.q0.astype(float).copy()
        q[m.axis_q] = y[:n_ax]
        rope = crane.roles.rope_joints
        links = max(1, len(rope) // 2)
        for j in rope:
            name = crane.model.names[j]
            angle = y[n_ax] if name.endswith("_x") else y[n_ax + 1]
            q[crane.q_index(j)] = angle / links
        return m.state(q, np.zeros(crane.nv))

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, wind: np.ndarray) -> np.ndarray:
        y = self.suite.measure(t, q, v)
        ekf, m = self.ekf, self.ekf.model
        n_ax = len(m.axis_q)
        t0 = time.perf_counter()
        if ekf.x is None:
            ekf.initialize(self._initial_state(y), y[n_ax + 2:])
        else:
            ekf.step(self._u, y)
        self._step_s.append(time.perf_counter() - t0)
        if self.reduced:
            u = self.inner.control_state(t, ekf.x[:m.nx].copy(), ekf.wind)
        else:
            nq = self.crane.nq
            u = self.inner(t, ekf.x[:nq].copy(), ekf.x[nq:2 * nq].copy(), ekf.wind)
        u = np.clip(np.asarray(u, dtype=float), -self.crane.force_limits,
                    self.crane.force_limits)
        self._u = u / m.u_scale
        self._log_t.append(float(t))
        self._log.append(np.concatenate([ekf.x[:m.nx], ekf.wind, ekf.force, ekf.bias,
                                         ekf.anemometer_wind, ekf.probabilities[:1]]))
        return u

    @property
    def estimate_columns(self) -> list[str]:
        """Names of the logged estimates: ``q_<joint>``, ``v_<joint>`` (on the controller's reduced
        model ``q_axis_<role>``, ``q_pendulum_x``/``_y`` [rad], ``q_twist`` [rad] and their
        ``v_``), ``wind_x``, ``wind_y``
        (at the hook), ``wind_force_x``, ``wind_force_y`` [N], ``sway_bias_x``, ``sway_bias_y``
        [rad], ``anemometer_wind_x``, ``anemometer_wind_y`` [m/s], ``wind_model_probability``
        [-] (of the bank's first hook-wind model, by default the coherent one)."""
        if self.reduced:
            # the reduced model's state: the axes, the pendulum's angles (and the block's twist)
            names = [f"axis_{r}" for r in self.crane.actuators] + ["pendulum_x", "pendulum_y",
                                                                  "twist"]
            names = names[:self.ekf.model.nx // 2]
            states = [f"q_{j}" for j in names] + [f"v_{j}" for j in names]
        else:
            names = self.crane.joint_names
            states = [f"q_{j}" for j in names] + [f"v_{j}" for j in names]
        return (states + ["wind_x", "wind_y", "wind_force_x", "wind_force_y", "sway_bias_x",
                   "sway_bias_y", "anemometer_wind_x", "anemometer_wind_y",
                   "wind_model_probability"])

    def summary(self) -> dict:
        """The inner controller's summary plus ``estimator`` (EKF step time [ms], median and
        max; sensors) and ``estimate`` ``{"t": [s], "columns": [...], "values": [[...], ...]}``:
        the estimates after each sample's update."""
        s = dict(self.inner.summary()) if hasattr(self.inner, "summary") else {}
        steps = np.asarray(self._step_s[1:] or [0.0]) * 1e3
        s["controller"] = self.name
        s["estimator"] = {"kind": "ekf", "model": self.ekf.model.name,
                          "coherence_decays": list(self.ekf.coherence_decays),
                          "wind_model_probabilities": self.ekf.probabilities.tolist(),
                          "substeps": self.ekf.substeps, "sensors": self.config.to_dict(),
                          "step_ms_median": float(np.median(steps)),
                          "step_ms_max": float(np.max(steps))}
        s["estimate"] = {"t": list(self._log_t), "columns": self.estimate_columns,
                         "values": [row.tolist() for row in self._log]}
        return s

    def __repr__(self) -> str:
        return f"EstimatingController({self.inner!r}, sensors={self.config.name!r})"
