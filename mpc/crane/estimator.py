"""State and wind estimation from the crane's sensors: an EKF on the MPC's prediction model.

:class:`CraneEKF` is an extended Kalman filter on the augmented state

    z = [x, w, b]:   x the prediction model's state (:mod:`mpc.crane.model`, derived from the
                     ``pin.Model``: the twin's ``[q; v]``), w the horizontal wind at the hook
                     [m/s] (random walk), b the sway sensor's bias [rad] (random walk),

with the model's RK4 transition over one control period (inputs held, the substeps of the MPC's
stability rule) and its exact Jacobian from CasADi (docs/physics.md §3.6:
the standard estimator for a crane, wind as a random-walk state). The measurements are those of
:class:`crane_pin.sensors.SensorSuite`: the axis encoders, the sway angles
``sway(x) − latency · sway_rate(x) + b`` (the sensor's latency to first order) and the
anemometer ``w``. The current wind force on the hook is ``½ ρ (C_D A) |w − v_hook| (w − v_hook)``
with the model's drag area.

:class:`EstimatingController` wraps any controller of the simulator's protocol ``ctrl(t, q, v,
wind)``: at each sample it measures the true plant with the sensors, runs one EKF step and calls
the inner controller with the estimated ``(q̂, v̂)`` and wind ``ŵ``. Its ``summary()`` carries the
estimates (``estimate``: the ``est_<state>`` columns of the trajectory file) and the EKF's step
time.
"""

from __future__ import annotations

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
from mpc.crane.model import PREDICTION_COULOMB_VELOCITY, PredictionModel, make_model

#: ``h ρ`` bound of the RK4 substeps (as the MPC's prediction,
#: :data:`mpc.crane.controller.RK4_STEP_RHO`).
RK4_STEP_RHO = 2.0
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


class CraneEKF:
    """Extended Kalman filter on a :class:`~mpc.crane.model.PredictionModel` plus wind and bias.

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
        Random-walk intensity of the wind [m/s per √s].
    bias_walk : float
        Random-walk intensity of the sway bias [rad per √s].
    bias_std : float
        Prior standard deviation of the sway bias [rad].
    rho : float
        Air density [kg/m³].
    compiled : bool
        Compile the filter step with gcc (:func:`crane_pin.symbolic.codegen.compile_function`,
        cached on disk); without a compiler it runs in the CasADi VM (logged).
    """

    def __init__(self, crane: Crane, dt: float, measurement_std: np.ndarray, *,
                 latency: float = 0.0, model: PredictionModel | None = None,
                 accel_std: float = 1e-3, wind_walk: float = 1.0, bias_walk: float = 1e-5,
                 bias_std: float = 0.01, rho: float = AIR_DENSITY,
                 compiled: bool = True) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ControllerError(f"EKF period must be finite and > 0 s, got {dt!r}")
        self.crane, self.dt = crane, float(dt)
        self.model = model or make_model("twin", crane, rho=rho,
                                         coulomb_velocity=PREDICTION_COULOMB_VELOCITY)
        m = self.model
        self.nx = m.nx
        self.nz = m.nx + 4
        self.ny = len(m.axis_q) + 4
        std = np.asarray(measurement_std, dtype=float).ravel()
        if std.size != self.ny:
            raise ControllerError(f"EKF: {std.size} measurement deviations for {self.ny} "
                                  "channels (encoders, sway x/y, anemometer x/y)")
        floor = np.array([MIN_STD[0]] * len(m.axis_q) + [MIN_STD[1]] * 2 + [MIN_STD[2]] * 2)
        self.R = np.diag(np.maximum(std, floor) ** 2)
        self.latency = float(latency)
        # drag area whose law force is the equilibrium's m g tan θ_qs = m g k |w| w: the gain
        # over the law's force per m² at 1 m/s (½ ρ), so the area does not depend on the law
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
        q[m.nx:m.nx + 2] = wind_walk ** 2 * self.dt
        q[m.nx + 2:] = bias_walk ** 2 * self.dt
        self.Q = np.diag(q)
        self.bias_std = float(bias_std)
        self._build(crane, rho, compiled)
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None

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
        x, w, b = z[:m.nx], z[m.nx:m.nx + 2], z[m.nx + 2:]
        wp = _wind_parameter(m, w)
        jac = ca.Function("fx", [z, us], [ca.jacobian(m.f(x, us, wp), x)])
        rest = np.concatenate([m.state(crane.q0, np.zeros(crane.nv)), np.zeros(4)])
        rho_j = np.abs(np.linalg.eigvals(jac(rest, np.zeros(m.nu)).full())).max()
        self.substeps = max(1, int(math.ceil(self.dt * rho_j / RK4_STEP_RHO)))
        h = self.dt / self.substeps
        xs = x
        for _ in range(self.substeps):
            xs = rk4_step(m.f, xs, us, wp, h)
        z_pred = ca.vertcat(xs, w, b)
        F = ca.jacobian(z_pred, z)
        P_pred = F @ P @ F.T + Qs
        # measurement model at the prediction
        zp = ca.SX.sym("zp", nz)
        xp, wpred, bp = zp[:m.nx], zp[m.nx:m.nx + 2], zp[m.nx + 2:]
        sway = m.sway(xp)
        lat_p = ca.SX.sym("lat")
        y_of = ca.vertcat(xp[m.axis_q.tolist()], sway[:2] - lat_p * sway[2:] + bp, wpred)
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
        step = ca.Function("ekf_step", [z, P, us, y_meas, Qs, Rs, lat],
                           [z_new, P_new, innovation, S, force_of(z_new)],
                           ["z", "P", "u", "y", "Q", "R", "latency"],
                           ["z_new", "P_new", "innovation", "S", "force"])
        #: ``transition(z, u_s) -> z⁺`` and ``measure(z, latency) -> (y, H)``: the filter's
        #: model (e.g. to simulate a truth that follows it exactly)
        self.transition = ca.Function("ekf_transition", [z, us], [z_pred])
        self.measure = measure
        self.compiled = False
        if compiled:
            try:
                step = compile_function(step)
                self.compiled = True
            except SymbolicError as exc:
                log.info("EKF runs in the CasADi VM, not compiled: %s", str(exc).splitlines()[0])
        self._step = step
        # zero-copy evaluation on preallocated arrays: converting a 12×12 covariance to a DM and
        # back costs more than the compiled step itself
        self._buffers = [np.zeros(step.numel_in(i)) for i in range(step.n_in())]
        self._outputs = [np.zeros(step.numel_out(i)) for i in range(step.n_out())]
        buf, self._eval = step.buffer()
        for i, a in enumerate(self._buffers):
            buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self._outputs):
            buf.set_res(i, memoryview(r))
        self._buffer = buf
        self._force = force_of

    # -- filter ----------------------------------------------------------------------------------
    def initialize(self, x0: np.ndarray, w0: np.ndarray, P0: np.ndarray | None = None) -> None:
        """Start from the model state ``x0``, wind ``w0`` [m/s] and zero bias; ``P0`` default:
        the measurement variances on the measured coordinates, the rest as documented in
        :meth:`default_covariance`."""
        self.x = np.concatenate([np.asarray(x0, float), np.asarray(w0, float), np.zeros(2)])
        self.P = self.default_covariance() if P0 is None else np.array(P0, dtype=float)
        self.force = self._force(self.x).full().ravel()

    def default_covariance(self) -> np.ndarray:
        """Initial covariance: encoder variance on the axes, sway variance plus the bias prior on
        the rope angles, (0.05 m/s)² and (0.01 rad/s)² on the speeds, the anemometer variance
        plus (1 m/s)² on the wind, ``bias_std²`` on the bias."""
        m = self.model
        nq = m.nx // 2
        r = np.diag(self.R)
        p = np.zeros(self.nz)
        n_ax = len(m.axis_q)
        p[:nq] = r[n_ax] + self.bias_std ** 2
        p[m.axis_q] = r[:n_ax]
        p[nq:m.nx] = 0.01 ** 2
        p[nq + m.axis_q] = 0.05 ** 2
        p[m.nx:m.nx + 2] = r[n_ax + 2:] + 1.0
        p[m.nx + 2:] = self.bias_std ** 2
        return np.diag(p)

    def step(self, u_scaled: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One period: predict with the scaled input ``u / u_scale`` held, then fuse the
        measurement ``y``; returns the state estimate. :attr:`innovation` is ``y − h(ẑ⁻)``
        and :attr:`S` its covariance."""
        z_in, p_in, u_in, y_in, q_in, r_in, lat_in = self._buffers
        q_in[:] = self.Q.ravel(order="F")
        r_in[:] = self.R.ravel(order="F")
        lat_in[:] = self.latency
        z_in[:] = self.x
        p_in[:] = self.P.ravel(order="F")
        u_in[:] = u_scaled
        y_in[:] = y
        self._eval()
        z, P, innovation, S, force = self._outputs
        self.x = z.copy()
        self.P = P.reshape(self.nz, self.nz, order="F").copy()
        self.innovation, self.S = innovation.copy(), S.reshape(self.ny, self.ny, order="F").copy()
        self.force = force.copy()
        return self.x

    # -- outputs ---------------------------------------------------------------------------------
    @property
    def wind(self) -> np.ndarray:
        """Estimated wind at the hook [m/s]."""
        return self.x[self.nx:self.nx + 2].copy()

    @property
    def bias(self) -> np.ndarray:
        """Estimated sway sensor bias [rad]."""
        return self.x[self.nx + 2:].copy()



class EstimatingController:
    """Measure, estimate, control: an inner controller fed the EKF's estimate.

    Implements the simulator's protocol (``control_dt``, ``reset``, ``__call__``, ``summary``).
    The inner controller receives ``(q̂, v̂)`` mapped from the EKF's model state (the twin's state
    is ``[q; v]`` itself) and the estimated hook wind ``ŵ`` in place of the measured one.

    Parameters
    ----------
    inner : controller
        E.g. :class:`mpc.crane.controller.CraneMPC` or :class:`mpc.crane.baselines.LQRController`.
    crane : Crane
    sensors : SensorConfig
    ekf_options : dict, optional
        Keyword arguments of :class:`CraneEKF`.
    """

    def __init__(self, inner, crane: Crane, sensors: SensorConfig,
                 ekf_options: dict | None = None) -> None:
        if not hasattr(inner, "control_dt"):
            raise ControllerError(f"the estimator needs a sampled controller (control_dt); "
                                  f"{inner!r} has none")
        self.inner, self.crane, self.config = inner, crane, sensors
        self.task = getattr(inner, "task", None)  # the move, for the closed-loop statistics
        self.control_dt = float(inner.control_dt)
        model = getattr(inner, "model", None)
        twin = model if isinstance(model, PredictionModel) and model.name.startswith("twin") \
            else None
        links = len(crane.roles.rope_joints) // 2
        if crane.closures or links > 1 or (isinstance(model, PredictionModel) and twin is None):
            # refused before anything is compiled: the filter's state maps to (q, v) only on the
            # one-link twin; a chain's twin is too large to compile, a multi-rope block has none
            what = (f"hangs its block from {len(crane.closures)} ropes" if crane.closures
                    else f"has a {links}-link rope" if links > 1
                    else f"is predicted with the {model.name} model")
            raise ControllerError(
                f"sensors {sensors.name!r}: crane {crane.name!r} {what}; the EKF runs on the "
                "one-link twin only (its state maps to the joints' q, v). Use --sensors ideal "
                "for this crane")
        self.suite = SensorSuite(crane, sensors)
        self.ekf = CraneEKF(crane, self.control_dt, self.suite.noise_std,
                            latency=sensors.sway.latency, model=twin,
                            bias_std=max(float(np.max(np.abs(sensors.sway.bias))), 1e-4),
                            **(ekf_options or {}))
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
        the measured sway angles shared out over the links, at rest."""
        crane, m = self.crane, self.ekf.model
        q = crane.q0.astype(float).copy()
        n_ax = len(m.axis_q)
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
        nq = self.crane.nq
        q_hat, v_hat = ekf.x[:nq].copy(), ekf.x[nq:2 * nq].copy()
        u = np.clip(np.asarray(self.inner(t, q_hat, v_hat, ekf.wind), dtype=float),
                    -self.crane.force_limits, self.crane.force_limits)
        self._u = u / m.u_scale
        self._log_t.append(float(t))
        self._log.append(np.concatenate([ekf.x[:2 * nq], ekf.wind, ekf.force, ekf.bias]))
        return u

    @property
    def estimate_columns(self) -> list[str]:
        """Names of the logged estimates: ``q_<joint>``, ``v_<joint>``, ``wind_x``, ``wind_y``,
        ``wind_force_x``, ``wind_force_y`` [N], ``sway_bias_x``, ``sway_bias_y`` [rad]."""
        names = self.crane.joint_names
        return ([f"q_{j}" for j in names] + [f"v_{j}" for j in names]
                + ["wind_x", "wind_y", "wind_force_x", "wind_force_y", "sway_bias_x",
                   "sway_bias_y"])

    def summary(self) -> dict:
        """The inner controller's summary plus ``estimator`` (EKF step time [ms], median and
        max; sensors) and ``estimate`` ``{"t": [s], "columns": [...], "values": [[...], ...]}``:
        the estimates after each sample's update."""
        s = dict(self.inner.summary()) if hasattr(self.inner, "summary") else {}
        steps = np.asarray(self._step_s[1:] or [0.0]) * 1e3
        s["controller"] = self.name
        s["estimator"] = {"kind": "ekf", "model": self.ekf.model.name,
                          "substeps": self.ekf.substeps, "sensors": self.config.to_dict(),
                          "step_ms_median": float(np.median(steps)),
                          "step_ms_max": float(np.max(steps))}
        s["estimate"] = {"t": list(self._log_t), "columns": self.estimate_columns,
                         "values": [row.tolist() for row in self._log]}
        return s

    def __repr__(self) -> str:
        return f"EstimatingController({self.inner!r}, sensors={self.config.name!r})"
