"""The fixed 2-D gantry-crane NMPC benchmark of docs/benchmarks.md.

States ``x = [p, theta, pdot, thetadot]`` (trolley position [m], rope angle from vertical [rad]),
input ``u`` = trolley acceleration [m/s^2], stage parameter ``w`` = wind speed [m/s]::

    v_h = pdot + r cos(theta) thetadot                         hook velocity [m/s]
    F   = 1/2 rho C_DA (w - v_h) |w - v_h|                     drag on the hook [N]
    pddot = u,   thetaddot = (-u cos(theta) - g sin(theta) + F cos(theta) / m) / r

r = 10 m, g = 9.81 m/s^2, m = 1000 kg, rho = 1.2 kg/m^3, C_DA = 2 m^2. Horizon 4 s with N = 40,
one RK4 step per interval; cost ``sum 100 (p - 10)^2 + 1000 theta^2 + pdot^2 + 10 thetadot^2 +
0.1 u^2`` with terminal state weights x10; ``|u| <= 1``, ``|pdot| <= 1.5``. Scenario: start at rest
at p = 0, wind ``w(t) = 8 + 4 sin(2 pi t / 9)``, 30 s at 10 Hz, plant = the same model with RK4 at
1 ms and the continuous ``w(t)``. The forecast gives each stage the wind at the start of its
interval.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from crane_pin import laws
from crane_pin.symbolic.integrators import rk4_step
from mpc.nmpc.problem import OCP
from mpc.nmpc.protocol import StateFeedback

R_ROPE, G, MASS, RHO, CDA = 10.0, 9.81, 1000.0, 1.2, 2.0
P_REF = 10.0
N, DT = 40, 0.1
T_END = 30.0
PLANT_DT = 1e-3


def wind(t):
    """Benchmark wind speed ``8 + 4 sin(2 pi t / 9)`` [m/s] at time(s) ``t`` [s]."""
    return 8.0 + 4.0 * np.sin(2 * np.pi * np.asarray(t) / 9.0)


def _xdot(x, u, w):
    c, s = ca.cos(x[1]), ca.sin(x[1])
    rel = w - (x[2] + R_ROPE * c * x[3])
    drag = laws.drag_force(CDA, rel, RHO)
    return ca.vertcat(x[2], x[3], u, (-u * c - G * s + drag * c / MASS) / R_ROPE)


def dynamics() -> ca.Function:
    """``f(x[4], u[1], w[1]) -> xdot`` of the benchmark crane."""
    x, u, w = ca.SX.sym("x", 4), ca.SX.sym("u"), ca.SX.sym("w")
    return ca.Function("crane2d", [x, u, w], [_xdot(x, u, w)], ["x", "u", "p"], ["xdot"])


def problem() -> OCP:
    """The benchmark OCP: outputs are the states, reference ``[10, 0, 0, 0]``."""
    Q = np.array([100.0, 1000.0, 1.0, 10.0])
    return OCP(dynamics(), N=N, dt=DT, substeps=1, Q=Q, Q_N=10 * Q, R=0.1,
               x_lb=[-np.inf, -np.inf, -1.5, -np.inf], x_ub=[np.inf, np.inf, 1.5, np.inf],
               u_lb=-1.0, u_ub=1.0)


REFERENCE = np.array([P_REF, 0.0, 0.0, 0.0])


def forecast(t: float, n: int = N, dt: float = DT) -> np.ndarray:
    """Perfect wind forecast ``w(t + k dt)``, k = 0..n, shape ``(n + 1, 1)``."""
    return wind(t + dt * np.arange(n + 1))[:, None]


def plant() -> ca.Function:
    """``x(t0 + DT) = plant(x, u, t0)``: RK4 at 1 ms with the continuous wind ``w(t)``."""
    x, u, t0 = ca.SX.sym("x", 4), ca.SX.sym("u"), ca.SX.sym("t0")
    h = PLANT_DT

    def w_sx(t):
        return 8.0 + 4.0 * ca.sin(2 * np.pi * t / 9.0)

    step_x, step_t = ca.SX.sym("xs", 4), ca.SX.sym("ts")
    winds = (w_sx(step_t), w_sx(step_t + h / 2), w_sx(step_t + h))
    xn = rk4_step(_xdot, step_x, u, winds, h)
    rk = ca.Function("rk4_1ms", [step_x, step_t, u], [xn])
    xk = x
    for i in range(int(round(DT / h))):
        xk = rk(xk, t0 + i * h, u)
    return ca.Function("plant", [x, u, t0], [xk], {"cse": True})


@dataclass
class ClosedLoop:
    """A closed-loop run: samples ``t`` [s] (K+1,), states ``x`` (K+1, 4), inputs ``u`` (K,)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray

    @property
    def max_sway_late(self) -> float:
        """max |theta| [rad] over the samples with t >= 15 s (or the last half of a short run)."""
        t_from = min(15.0, 0.5 * self.t[-1])
        return float(np.abs(self.x[self.t >= t_from - 1e-9, 1]).max())

    @property
    def final_error(self) -> float:
        """|p(T) - 10| [m]."""
        return float(abs(self.x[-1, 0] - P_REF))

    def __repr__(self) -> str:
        return (f"ClosedLoop(T={self.t[-1]:.1f} s, max|theta|(late)={self.max_sway_late:.4f} rad, "
                f"final|p-10|={self.final_error:.4f} m)")


def run(controller: StateFeedback | Callable, t_end: float = T_END,
        plant_fn: ca.Function | None = None) -> ClosedLoop:
    """Run the scenario: 10 Hz, start at rest at p = 0, perfect forecast, benchmark plant."""
    plant_fn = plant() if plant_fn is None else plant_fn
    K = int(round(t_end / DT))
    t = DT * np.arange(K + 1)
    x = np.zeros((K + 1, 4))
    u = np.zeros(K)
    if hasattr(controller, "reset"):
        controller.reset()
    for k in range(K):
        u[k] = float(np.asarray(controller(t[k], x[k], forecast(t[k]))).ravel()[0])
        x[k + 1] = plant_fn(x[k], u[k], t[k]).full().ravel()
    return ClosedLoop(t, x, u)
