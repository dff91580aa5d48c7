"""Baseline crane controllers behind the simulator's protocol, and :func:`make_controller`.

* :class:`NoControl` -- only the force that holds the crane at rest (a hoist carrying its load);
  the axes run free.
* :class:`TrapezoidalMove` -- the unshaped trapezoidal reference of the axes, tracked by PD with
  feedforward: ``u = M a_ref + d v_ref + c tanh(v_ref/v_s) + K_p (p_ref − p) + K_d (v_ref − v)``,
  ``K_p = M ω²``, ``K_d = 2 ζ M ω`` with ``ω = pd_ratio × 2π/T`` (T the pendulum period). The
  rope angle is not fed back.
* :class:`ShapedMove` -- the same with the reference convolved with a ZV or ZVD shaper tuned to
  the pendulum period (:mod:`mpc.crane.profiles`).
* :class:`LQRController` -- ``u = u_hold + u_ff − K (x − x_ref)`` with ``K`` the infinite-horizon
  LQR gain (:func:`crane_pin.analysis.design_lqr`) of the crane linearised at the goal in still
  air (:func:`crane_pin.analysis.linearize`, Coulomb friction in its sliding regime), tracking
  the trapezoidal reference with zero sway, the axis forces bounded by a speed governor. A
  multi-rope block (loop closures, which the tree linearisation cannot hold) is designed on the
  sway states of its rope-count-aware reduced model (:func:`mpc.crane.model.pendulum_model`);
  so is a chain under the estimator, whose EKF runs on that model (``model="pendulum"``, which
  :func:`make_controller` picks for a baseline with sensors other than ideal on a crane whose
  twin the EKF cannot run on: :func:`mpc.crane.estimator.twin_unfit`), fed its state
  by ``control_state``.

Every controller times its calls and reports ``summary()`` with the keys of
:func:`crane_pin.simulation.metrics.closed_loop_stats`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from crane_pin import laws
from crane_pin.exceptions import AnalysisError, ControllerError
from crane_pin.model.crane import Crane
from crane_pin.sensors import SensorConfig, load_sensor_config
from mpc.crane.profiles import ShapedProfile, shaper
from mpc.crane.task import CallTimer, MoveTask

if TYPE_CHECKING:
    from mpc.crane.model import PredictionModel


#: Design models of the baselines: the joints (``twin``), the reduced model (``pendulum``), or
#: ``auto`` (the class's choice).
MODEL_CHOICES = ("auto", "twin", "pendulum")


class _Baseline:
    """Common plumbing: the task, the timer, the reference profile fixed at the first call.

    With ``model="pendulum"`` the controller carries the reduced model
    (:func:`mpc.crane.model.pendulum_model`, the MPC's Coulomb smoothing) as :attr:`model` and
    takes that model's state through :meth:`control_state`: what an estimator needs on a crane
    whose EKF cannot run on the twin (:func:`mpc.crane.estimator.twin_unfit`). Else
    :attr:`model` is ``None``.
    """

    name = "baseline"

    def __init__(self, crane: Crane, target, task: MoveTask | None = None,
                 control_dt: float | None = None, model: str = "auto") -> None:
        if model not in MODEL_CHOICES:
            raise ControllerError(f"{self.name}: design model {model!r}; expected one of "
                                  f"{MODEL_CHOICES}")
        self.crane = crane
        self.task = task or MoveTask(crane, target)
        # a hundred samples per pendulum period at least
        self.control_dt = float(control_dt or min(0.05, self.task.period / 100))
        self.timer = CallTimer()
        self.profile = None
        self.model: PredictionModel | None = None
        if model == "pendulum":
            self._use_reduced_model()

    def _use_reduced_model(self) -> None:
        from mpc.crane.model import PREDICTION_COULOMB_VELOCITY, pendulum_model

        self.model = pendulum_model(self.crane, coulomb_velocity=PREDICTION_COULOMB_VELOCITY)

    def reset(self, crane: Crane | None = None, wind=None) -> None:
        self.timer = CallTimer()
        self.profile = None

    def _make_profile(self, t: float, start: np.ndarray):
        return self.task.profile(t, start)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, wind: np.ndarray) -> np.ndarray:
        return self.timer.time(self._law, t, np.asarray(q, float), np.asarray(v, float))

    def control_state(self, t: float, x: np.ndarray, wind: np.ndarray) -> np.ndarray:
        """Motor forces [N] for a state ``x`` of :attr:`model` (an estimator's, on the reduced
        model: its state has no map back to the joints); the wind [m/s] is not fed back."""
        if self.model is None:
            raise ControllerError(f"{self.name} on crane '{self.crane.name}' reads the joints; "
                                  "it takes a reduced model's state only with model='pendulum'")
        return self.timer.time(self._law_state, t, np.asarray(x, float))

    def _law_state(self, t: float, x: np.ndarray) -> np.ndarray:
        """The law on the reduced state: the axes' positions and speeds."""
        m = self.model
        return self._axes_law(t, x[m.axis_q], x[m.axis_v])

    def _reference(self, t: float, start: np.ndarray):
        """Reference axis positions, speeds and accelerations at ``t``; the profile starts from
        the axis positions ``start`` at the first call."""
        if self.profile is None:
            self.profile = self._make_profile(t, start)
        return self.profile(t)

    def _keep_start(self, q: np.ndarray) -> None:
        """Keep the joints of the first call (``_q_start``: the hoist holds its rope length)."""
        if self.profile is None:
            self._q_start = q.copy()

    def summary(self) -> dict:
        return self.timer.summary(self.name)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(target={self.task.target.tolist()})"


class NoControl(_Baseline):
    """Zero motor force except what holds the crane at rest (e.g. a hoist carrying the load)."""

    name = "none"

    def _law(self, t, q, v):
        return self.task.u_hold.copy()

    def _axes_law(self, t, p, va):
        return self.task.u_hold.copy()


class TrapezoidalMove(_Baseline):
    """Unshaped trapezoidal move tracked by PD with feedforward (see the module docstring)."""

    name = "trapezoid"

    def __init__(self, crane: Crane, target, task: MoveTask | None = None,
                 pd_ratio: float = 3.0, zeta: float = 0.9, hold_gain: float = 50.0,
                 control_dt: float | None = None, model: str = "auto") -> None:
        super().__init__(crane, target, task, control_dt, model)
        omega = pd_ratio * 2 * np.pi / self.task.period
        m = self.task.axis_mass
        self.kp, self.kd = m * omega ** 2, 2 * zeta * m * omega
        self.hold_gain = hold_gain
        self.v_s = 0.01 * self.task.v_limit

    def _law(self, t, q, v):
        self._keep_start(q)
        u = self._axes_law(t, q[self.task.iq], v[self.task.iv])
        if "hoist" in self.crane.actuators:  # hold the rope length where it started
            k = list(self.crane.actuators).index("hoist")
            j = self.crane.roles.joints["hoist"]
            iq, iv = self.crane.q_index(j), self.crane.v_index(j)
            lim = self.crane.force_limits[k]
            u[k] += lim * (self.hold_gain * (self._q_start[iq] - q[iq]) - 5.0 * v[iv])
        return u

    def _axes_law(self, t, p, va):
        """PD with feedforward for the axis positions ``p`` [m] and speeds ``va`` [m/s]."""
        task = self.task
        p_ref, v_ref, a_ref = self._reference(t, p)
        u = task.u_hold.copy()
        # feedforward of the friction the reference motion meets: −τ_f(v_ref)
        u[task.act] += (task.axis_mass * a_ref
                        - laws.friction_torque(v_ref, task.viscous, task.coulomb, self.v_s)
                        + self.kp * (p_ref - p) + self.kd * (v_ref - va))
        return u


class ShapedMove(TrapezoidalMove):
    """ZV / ZVD input-shaped trapezoidal move with PD tracking.

    Parameters
    ----------
    kind : {"zv", "zvd"}
    zeta : float
        Damping ratio the shaper is tuned to (the crane's rope damping is light: 0).
    """

    name = "shaper"

    def __init__(self, crane: Crane, target, task: MoveTask | None = None, kind: str = "zvd",
                 shaper_zeta: float = 0.0, **kw) -> None:
        super().__init__(crane, target, task, **kw)
        self.kind = kind
        self.impulses = shaper(kind, self.task.period, shaper_zeta)

    def _make_profile(self, t, start):
        return ShapedProfile(self.task.profile(t, start), *self.impulses)


class LQRController(_Baseline):
    """LQR on the crane linearised at the goal, tracking the trapezoidal reference.

    The gain comes from :func:`crane_pin.analysis.linearize` (force inputs, still air, hanging at
    the goal with the holding force; Coulomb friction in its sliding regime) and
    :func:`crane_pin.analysis.design_lqr`. A speed governor keeps the axes within
    ``speed_margin`` × their URDF speed limits: each axis force is clipped to what brings the
    axis speed to that bound within ``governor_tau``,
    ``|u − u_hold − d v − c sgn v| <= M_axis (v_safe ∓ v) / τ`` (the feedback alone, on top of a
    reference cruising at 0.9 × the limit, overshoots it).

    Parameters
    ----------
    q_pos, q_ang, q_vel, q_rate : float
        State weights: axis position [1/m²], rope angle [1/rad²], axis speed, rope rate.
    r : float
        Weight on the scaled input ``u / F_max``.
    speed_margin : float
        Fraction of the speed limits the governor holds the axes under.
    governor_tau : float
        Time constant [s] of the speed governor.
    model : {"auto", "twin", "pendulum"}
        What the gain is designed on: ``"twin"`` the crane's joints (the tree linearisation),
        ``"pendulum"`` the sway states of the reduced model
        (:func:`mpc.crane.model.pendulum_model`; no hoist); ``"auto"`` the reduced model for a
        multi-rope block (the tree cannot hold its loop closures), else the twin.

    Attributes
    ----------
    model : PredictionModel or None
        On the reduced design, the reduced model with the MPC's Coulomb smoothing
        (:data:`mpc.crane.model.PREDICTION_COULOMB_VELOCITY`): the model an estimator runs on
        and whose state :meth:`control_state` takes; ``None`` on the twin.
    """

    name = "lqr"

    def __init__(self, crane: Crane, target, task: MoveTask | None = None,
                 q_pos: float = 1.0, q_ang: float = 1e3, q_vel: float = 1.0,
                 q_rate: float = 1e3, r: float = 1.0, speed_margin: float = 0.97,
                 governor_tau: float = 0.2, control_dt: float | None = None,
                 model: str = "auto") -> None:
        super().__init__(crane, target, task, control_dt, model)
        self.scale = crane.force_limits.astype(float)
        self.v_safe = speed_margin * self.task.v_limit
        self.governor_tau = float(governor_tau)
        if model == "twin" and crane.closures:
            raise ControllerError(f"LQR on crane '{crane.name}': its {len(crane.closures)} "
                                  "ropes close loops the tree linearisation cannot hold; "
                                  "design it on the reduced model (model='pendulum')")
        if model == "auto" and crane.closures:
            self._use_reduced_model()
        if self.model is not None:
            self._reduced_design(q_pos, q_ang, q_vel, q_rate, r)
            return
        nq = crane.nq
        self._state = lambda q, v: np.concatenate([q, v])
        self._ix_q, self._ix_v = self.task.iq, nq + self.task.iv
        q_goal = crane.q0.copy()
        q_goal[self.task.iq] = self.task.goal
        self.x_goal = np.concatenate([q_goal, np.zeros(nq)])
        # imported here: python-control (and matplotlib) cost ~1.5 s, and only the LQR needs them
        from crane_pin.analysis import OperatingPoint, design_lqr, linearize

        at = OperatingPoint(q=q_goal, v=np.zeros(nq), u=self.task.u_hold, wind=np.zeros(2))
        sys = linearize(crane, at, inputs="force", outputs=("hook_x", "hook_y"))
        rope_q = [crane.q_index(j) for j in crane.roles.rope_joints]
        w = np.zeros(2 * nq)
        axes = [crane.q_index(crane.roles.joints[r_]) for r_ in crane.actuators]
        w[axes] = q_pos
        w[rope_q] = q_ang
        w[nq + np.array(axes)] = q_vel
        w[nq + np.array(rope_q)] = q_rate
        scale = crane.force_limits.astype(float)
        try:  # r weighs the scaled input u / F_max
            self.design = design_lqr(sys, np.diag(w), r * np.diag(1.0 / scale ** 2))
        except AnalysisError as err:
            raise ControllerError(f"LQR design failed for crane '{crane.name}': {err}") from None
        self.K = self.design.K

    def _reduced_design(self, q_pos, q_ang, q_vel, q_rate, r) -> None:
        """LQR on the sway states of the rope-count-aware reduced model
        (:func:`mpc.crane.model.pendulum_model`) linearised at the goal in still air; a
        multi-rope block's twist, which no carriage force reaches at first order, is left out
        of the design."""
        import casadi as ca
        from scipy.linalg import solve_continuous_are

        from mpc.crane.model import pendulum_model

        # Coulomb friction in its sliding regime, as on the tree (no slope: v_s → ∞); the
        # estimator's model (:attr:`model`) keeps the MPC's smoothing: it predicts the friction
        pm = pendulum_model(self.crane, coulomb_velocity=1e9)
        ns = pm.nx // 2
        keep = np.r_[0:4, ns:ns + 4]
        x_goal = np.zeros(pm.nx)
        x_goal[pm.axis_q] = self.task.goal
        x, u = ca.SX.sym("x", pm.nx), ca.SX.sym("u", 2)
        xdot = pm.f(x, u, ca.DM.zeros(2))
        jac = ca.Function("lqr_jacobians", [x, u], [ca.jacobian(xdot, x), ca.jacobian(xdot, u)])
        A, B = (m.full() for m in jac(x_goal, self.task.u_hold / pm.u_scale))
        A, B = A[np.ix_(keep, keep)], B[keep] / pm.u_scale
        Q = np.diag([q_pos, q_pos, q_ang, q_ang, q_vel, q_vel, q_rate, q_rate])
        R = r * np.diag(1.0 / self.scale ** 2)
        try:
            P = solve_continuous_are(A, B, Q, R)
        except (np.linalg.LinAlgError, ValueError) as err:
            raise ControllerError(f"LQR design failed for crane '{self.crane.name}' on its "
                                  f"reduced model: {err}") from None
        self.K = np.linalg.solve(R, B.T @ P)
        self.design = None
        self.x_goal = x_goal[keep]
        self._keep = keep
        self._state = lambda q, v: pm.state(q, v)[keep]
        self._ix_q, self._ix_v = np.array([0, 1]), np.array([4, 5])

    def _law_state(self, t, x):
        m = self.model
        p_ref, v_ref, a_ref = self._reference(t, x[m.axis_q])
        return self._feedback(x[self._keep], x[m.axis_v], p_ref, v_ref, a_ref)

    def _law(self, t, q, v):
        self._keep_start(q)
        p_ref, v_ref, a_ref = self._reference(t, q[self.task.iq])
        hold = None
        if "hoist" in self.crane.actuators:  # the rope length where it started
            j = self.crane.q_index(self.crane.roles.joints["hoist"])
            hold = {j: self._q_start[j]}
        return self._feedback(self._state(q, v), v[self.task.iv], p_ref, v_ref, a_ref, hold)

    def _feedback(self, x, va, p_ref, v_ref, a_ref, hold=None):
        """``u`` for the design state ``x`` and axis speeds ``va`` [m/s] on the reference; ``hold``
        maps state indices to the values they are held at (the hoist's rope length)."""
        task = self.task
        x_ref = self.x_goal.copy()
        x_ref[self._ix_q] = p_ref
        x_ref[self._ix_v] = v_ref
        for j, value in (hold or {}).items():
            x_ref[j] = value
        u = task.u_hold - self.K @ (x - x_ref)
        u[task.act] += task.axis_mass * a_ref + task.viscous * v_ref
        # speed governor: the force that brings the axis to ±v_safe within tau, as a bound
        base = task.u_hold[task.act] + task.viscous * va + task.coulomb * np.sign(va)
        gain = task.axis_mass / self.governor_tau
        u[task.act] = np.clip(u[task.act], base + gain * (-self.v_safe - va),
                              base + gain * (self.v_safe - va))
        return u


def make_controller(name: str, crane: Crane, target, forecast: str = "perfect",
                    sensors: SensorConfig | str | None = None, **kw):
    """Controller by name for ``crane_pin.simulate``, fed the true state or, with ``sensors``
    other than ideal (a :class:`~crane_pin.sensors.SensorConfig`, ``"realistic"`` or a sensor
    YAML path), the estimate of :class:`mpc.crane.estimator.EstimatingController` (whose EKF,
    off the one-link twin, runs on the controller's reduced model: a baseline then takes
    ``model="pendulum"``, the LQR designed on that model).

    ``none`` | ``trapezoid`` | ``shaper`` (ZVD, ``kind="zv"`` for ZV) | ``lqr`` | ``mpc`` (wind
    preview from ``forecast``: a spec of :func:`crane_pin.wind.forecast.make_forecaster`, e.g.
    perfect, persistence, smoothing, ar, ``upwind:150``, kalman, none) | ``mpc-nopreview``
    (the MPC with the persistence forecast, whatever ``forecast`` says). ``target`` is the hook
    target ``(x, y)`` [m]; ``kw`` go to the controller class.
    """
    config = sensors if isinstance(sensors, SensorConfig) or sensors is None \
        else load_sensor_config(sensors)
    if config is None or config.ideal:
        return _controller(name, crane, target, forecast, **kw)
    from mpc.crane.estimator import EstimatingController, twin_unfit  # deferred: casadi

    if name in BASELINES and twin_unfit(crane):
        # the EKF cannot run on this crane's twin but on the reduced model: the baseline runs
        # on that model's state (the LQR is designed on it); the MPC picks its model itself
        kw.setdefault("model", "pendulum")
    return EstimatingController(_controller(name, crane, target, forecast, **kw), crane, config)


def _mpc(crane: Crane, target, forecast: str, **kw):
    from mpc.crane.controller import CraneMPC  # deferred: building casadi graphs is not free

    return CraneMPC(crane, target, forecast=forecast, name=f"mpc[{forecast}]", **kw)


def _mpc_nopreview(crane: Crane, target, forecast: str, **kw):
    from mpc.crane.controller import CraneMPC

    return CraneMPC(crane, target, forecast="persistence", name="mpc-nopreview", **kw)


#: The controller registry of :func:`make_controller`: name → factory
#: ``(crane, target, forecast, **kw)``. Every list of controller names (the CLI's choices, the
#: demo's comparison, the sweep's check) is derived from it.
REGISTRY = {
    "none": lambda crane, target, forecast, **kw: NoControl(crane, target, **kw),
    "trapezoid": lambda crane, target, forecast, **kw: TrapezoidalMove(crane, target, **kw),
    "shaper": lambda crane, target, forecast, **kw: ShapedMove(crane, target, **kw),
    "lqr": lambda crane, target, forecast, **kw: LQRController(crane, target, **kw),
    "mpc": _mpc,
    "mpc-nopreview": _mpc_nopreview,
}
#: Names of :data:`REGISTRY`.
CONTROLLERS = tuple(REGISTRY)
#: The controllers of :data:`REGISTRY` built on :class:`_Baseline` (they take ``model``).
BASELINES = ("none", "trapezoid", "shaper", "lqr")


def _controller(name: str, crane: Crane, target, forecast: str, **kw):
    if name not in REGISTRY:
        raise ControllerError(f"unknown controller {name!r}; expected one of {CONTROLLERS}")
    return REGISTRY[name](crane, target, forecast, **kw)
