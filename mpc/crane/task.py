"""A crane move task: hook target, axis goals, reference profile and the per-call timing record.

Shared by the NMPC and the baselines so every controller solves the same task: move the hook
horizontally to ``target = (x, y)`` [m], the gantry along x and the trolley along y (a hoist holds
its length). The reference motion is a trapezoidal move of the axes at ``speed_fraction`` of the
URDF speed limits and ``accel_fraction`` of the acceleration the force limits allow,
``a_max = (F_max − F_coulomb) / M_axis`` with ``M_axis`` all mass the axis moves.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from crane_pin.exceptions import ControllerError
from crane_pin.model.crane import Crane
from crane_pin.simulation.metrics import ControllerSummary, SolveTimes
from crane_pin.symbolic.twin import casadi_crane_dynamics
from mpc.crane.model import pendulum_period
from mpc.crane.profiles import TrapezoidProfile

TRAVEL = ("gantry", "trolley")
# the clocks of CallTimer, looked up once (it runs around every control call)
_wall, _cpu = time.perf_counter, time.process_time


class MoveTask:
    """What to do: the hook target and the reference move of the axes.

    Parameters
    ----------
    crane : Crane
    target : array_like
        Hook target ``(x, y)`` [m], world frame.
    speed_fraction, accel_fraction : float
        Reference cruise speed and acceleration as fractions of the axis limits.
    """

    def __init__(self, crane: Crane, target, speed_fraction: float = 0.9,
                 accel_fraction: float = 0.5) -> None:
        self.crane = crane
        self.target = np.asarray(target, dtype=float).ravel()
        if self.target.size != 2 or not np.all(np.isfinite(self.target)):
            raise ControllerError(f"target must be two finite numbers X,Y [m], got {target!r}")
        missing = [r for r in TRAVEL if r not in crane.roles.joints]
        if missing:
            raise ControllerError(f"crane '{crane.name}' has no {missing} axis")
        model = crane.model
        self.iq = np.array([crane.q_index(crane.roles.joints[r]) for r in TRAVEL])
        self.iv = np.array([crane.v_index(crane.roles.joints[r]) for r in TRAVEL])
        self.act = np.array([list(crane.actuators).index(r) for r in TRAVEL])
        self.hook_offset = crane.hook_position(crane.q0)[:2] - crane.q0[self.iq]
        self.goal = self.target - self.hook_offset
        lo, hi = model.lowerPositionLimit[self.iq], model.upperPositionLimit[self.iq]
        if np.any(self.goal < lo) or np.any(self.goal > hi):
            raise ControllerError(f"target {self.target.tolist()} puts the axes at "
                                  f"{self.goal.tolist()}, outside their travel [{lo}, {hi}]")
        self.axis_mass = np.array([crane.mass_below(crane.roles.joints[r]) for r in TRAVEL])
        self.v_limit = model.velocityLimit[self.iv].copy()
        self.coulomb = model.friction[self.iv].copy()
        self.viscous = model.damping[self.iv].copy()
        f_max = crane.force_limits[self.act]
        self.a_limit = (f_max - self.coulomb) / self.axis_mass
        self.speed_fraction, self.accel_fraction = speed_fraction, accel_fraction
        self.period = pendulum_period(crane)
        self.u_hold = holding_force(crane)

    def profile(self, t0: float, start: np.ndarray) -> TrapezoidProfile:
        """Trapezoidal move of (gantry, trolley) from ``start`` [m] to the goal, from ``t0``."""
        return TrapezoidProfile(start, self.goal, self.speed_fraction * self.v_limit,
                                self.accel_fraction * self.a_limit, t0)

    def __repr__(self) -> str:
        return (f"MoveTask(crane={self.crane.name!r}, target={self.target.tolist()}, "
                f"period={self.period:.2f} s)")


def holding_force(crane: Crane) -> np.ndarray:
    """Motor forces [N] that hold the crane at rest at ``crane.q0`` in still air.

    ``vdot`` is affine in ``u``: ``u = −B_a⁺ a_0`` on the actuated rows, with ``a_0`` the
    acceleration at ``u = 0`` and ``B_a = ∂vdot_a/∂u`` (e.g. the hoist carrying the load).
    """
    f = casadi_crane_dynamics(crane)
    x0 = np.concatenate([crane.q0, np.zeros(crane.nv)])
    u = ca.SX.sym("u", len(crane.actuators))
    xd = f(ca.DM(x0), u, ca.DM.zeros(2))
    rows = crane.nq + crane.actuator_v_indices
    B = ca.Function("B", [u], [ca.jacobian(xd[rows], u)])(0).full()
    a0 = ca.Function("a0", [u], [xd[rows]])(0).full().ravel()
    return -np.linalg.lstsq(B, a0, rcond=None)[0]


class CallTimer:
    """Wall and CPU time of each control call [ms], and the ``summary()`` dict every controller
    gives (``solve_time_ms``: wall; ``solve_cpu_ms``: this process' CPU time, which a loaded
    machine inflates less than the wall time).

    Time the call spends in the simulation's own work -- a forecaster reading the true wind
    field: the oracle's forecast, the simulated upwind anemometer's samples and the lattice a
    spatial field builds for them (:attr:`crane_pin.wind.forecast.Forecaster.field_seconds`) --
    is left out of the call's time and kept apart (:attr:`field_times`, ``field_read_ms`` in
    the summary): a real sensor hands the controller a number.
    """

    def __init__(self) -> None:
        self.times: list[float] = []
        self.cpu_times: list[float] = []
        #: Wall time [ms] of each call spent reading the true field (calls with a ``plant``).
        self.field_times: list[float] = []

    def time(self, fn, *args, plant=None):
        """``fn(*args)``, timed; ``plant``: an object counting its reads of the true field in
        ``field_seconds`` / ``field_cpu_seconds`` [s] (a forecaster), or ``None``."""
        if plant is not None:
            f0, fc0 = plant.field_seconds, plant.field_cpu_seconds
        t0, c0 = _wall(), _cpu()
        out = fn(*args)
        wall, cpu = _wall() - t0, _cpu() - c0
        if plant is not None:
            field = plant.field_seconds - f0
            wall -= field
            cpu -= plant.field_cpu_seconds - fc0
            self.field_times.append(field * 1e3)
        self.times.append(wall * 1e3)
        self.cpu_times.append(cpu * 1e3)
        return out

    @staticmethod
    def _percentiles(values: list[float]) -> dict:
        ms = np.array(values[1:] or values or [0.0])  # the cold first call apart
        return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
                "max": float(ms.max())}

    def summary(self, name: str, fallbacks: int = 0, late: int | None = None,
                backup_qp_calls: int | None = None, **extra) -> dict:
        """The controller's ``summary()`` dict, built as the
        :class:`~crane_pin.simulation.metrics.ControllerSummary` the closed-loop statistics read
        back (``late``, ``backup_qp_calls``: only for a controller with a deadline, a QP)."""
        return ControllerSummary(
            controller=name, solves=len(self.times), fallbacks=int(fallbacks),
            solve_time_ms=SolveTimes(**self._percentiles(self.times)),
            solve_cpu_ms=SolveTimes(**self._percentiles(self.cpu_times)),
            late=None if late is None else int(late),
            backup_qp_calls=None if backup_qp_calls is None else int(backup_qp_calls),
            extra=extra | ({"field_read_ms": self._percentiles(self.field_times)}
                           if self.field_times else {})).to_dict()
