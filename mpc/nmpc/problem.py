"""Description of a tracking optimal control problem (OCP) for the NMPC.

The problem is stated in continuous time and discretised by multiple shooting::

    minimise   sum_{k=0}^{N-1} [ |y_k - r_k|_Q^2 + |u_k|_R^2 + |u_k - u_{k-1}|_{R_du}^2
                                 + w1 . s_k + w2 |s_k|^2 ]
               + |y_N - r_N|_{Q_N}^2
    subject to x_0 = x(t)                      (measured state)
               x_{k+1} = F(x_k, u_k, p_k)     (RK4, M substeps, interval dt)
               x_lb <= x_k <= x_ub,  u_lb <= u_k <= u_ub
               c_lb <= c(x_k, u_k, p_k) <= c_ub            (hard path constraints)
               l - s_k <= h(x_k, p_k) <= u + s_k,  s_k >= 0  (soft constraints)

with ``y_k = y(x_k, p_k)`` the tracked outputs (e.g. hook position and sway angles), ``r_k`` their
references, ``p_k`` the stage parameters (e.g. the wind forecast) and ``u_{-1}`` the input applied
last. The slack penalty ``w1 . s`` is exact: for ``w1`` larger than the constraint's multiplier the
soft constraint holds whenever it can be met.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from crane_pin.exceptions import ControllerError
from mpc.nmpc.integrators import as_xup


def _vector(name: str, value, n: int, default: float) -> np.ndarray:
    """Broadcast ``value`` (None, scalar or length-n sequence) to a float vector of length n."""
    if value is None:
        return np.full(n, default, dtype=float)
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size == 1:
        return np.full(n, float(arr[0]))
    if arr.size != n:
        raise ControllerError(f"OCP field '{name}' must have length {n}, got {arr.size}")
    return arr


def _weight(name: str, value, n: int) -> np.ndarray:
    """Weight as a symmetric positive semidefinite (n, n) matrix from a scalar, vector or matrix."""
    arr = np.asarray(0.0 if value is None else value, dtype=float)
    if arr.ndim <= 1:
        arr = np.diag(_vector(name, arr, n, 0.0))
    if arr.shape != (n, n):
        raise ControllerError(f"OCP weight '{name}' must be ({n}, {n}), got {arr.shape}")
    scale = max(1.0, float(abs(arr).max()))
    if not np.allclose(arr, arr.T) or np.linalg.eigvalsh(arr).min() < -1e-12 * scale:
        raise ControllerError(f"OCP weight '{name}' must be symmetric positive semidefinite")
    return arr


@dataclass
class SoftConstraint:
    """Soft box ``lb - s <= h(x, p) <= ub + s`` with slack ``s >= 0`` on every stage k < N.

    Parameters
    ----------
    expr
        CasADi Function ``h(x, p) -> (nh,)``, e.g. the sway angles.
    lb, ub
        Bounds (scalar or (nh,)); ``±inf`` means no bound on that side.
    l1
        Exact-penalty weight per unit of violation (per stage). Must exceed the constraint's
        Lagrange multiplier for the penalty to be exact, which scales with the tracking weights
        times the error they weigh (the 2-D benchmark needs about 1e6; 1e4 is not exact there).
    l2
        Quadratic slack weight, > 0 so the Gauss-Newton Hessian stays positive definite.
    """

    expr: ca.Function
    lb: float | np.ndarray = -np.inf
    ub: float | np.ndarray = np.inf
    l1: float = 1e5
    l2: float = 1.0

    @property
    def nh(self) -> int:
        """Number of constrained expressions."""
        return int(self.expr.size1_out(0))


@dataclass
class PathConstraint:
    """Hard nonlinear constraint ``lb <= c(x, u, p) <= ub`` on every stage k < N.

    Use it for limits that are not plain boxes, e.g. a motor force ``m_t a + F_rope <= F_max`` [N].
    """

    expr: ca.Function
    lb: float | np.ndarray = -np.inf
    ub: float | np.ndarray = np.inf

    @property
    def nc(self) -> int:
        """Number of constrained expressions."""
        return int(self.expr.size1_out(0))


@dataclass
class OCP:
    """Multiple-shooting tracking problem; see the module docstring for the math.

    Parameters
    ----------
    dynamics
        ``f(x, u, p) -> xdot`` (or ``f(x, u)``) as a CasADi Function; any symbolic twin works.
    N, dt
        Number of shooting intervals and interval length [s]; horizon ``N dt``.
    substeps
        RK4 substeps per interval.
    output
        ``y(x, p) -> (ny,)`` tracked outputs; ``None`` tracks the state itself.
    Q, Q_N
        Stage and terminal output weights (scalar, (ny,) diagonal or (ny, ny)).
    R, R_du
        Input and input-rate weights (scalar, (nu,) or (nu, nu)).
    x_lb, x_ub, u_lb, u_ub
        Box bounds on states (stages 1..N) and inputs; ``±inf`` or ``None`` means free.
    soft, path
        Soft and hard extra constraints.
    """

    dynamics: ca.Function
    N: int
    dt: float
    substeps: int = 1
    output: ca.Function | None = None
    Q: object = 1.0
    Q_N: object = None
    R: object = 0.0
    R_du: object = 0.0
    x_lb: object = None
    x_ub: object = None
    u_lb: object = None
    u_ub: object = None
    soft: list[SoftConstraint] = field(default_factory=list)
    path: list[PathConstraint] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.dynamics = as_xup(self.dynamics)
        if int(self.N) != self.N or self.N < 1:
            raise ControllerError(f"OCP field 'N' must be an integer >= 1, got {self.N!r}")
        self.N = int(self.N)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ControllerError(f"OCP field 'dt' must be > 0 [s], got {self.dt!r}")
        nx, nu, np_ = self.nx, self.nu, self.np
        if self.output is None:
            x = ca.SX.sym("x", nx)
            p = ca.SX.sym("p", np_)
            self.output = ca.Function("y", [x, p], [x], ["x", "p"], ["y"])
        self._check_xp("output", self.output)
        for s in self.soft:
            self._check_xp("soft.expr", s.expr)
            s.lb = _vector("soft.lb", s.lb, s.nh, -np.inf)
            s.ub = _vector("soft.ub", s.ub, s.nh, np.inf)
            if not (s.l1 >= 0 and s.l2 > 0):
                raise ControllerError(
                    f"soft constraint needs l1 >= 0 and l2 > 0, got {s.l1}, {s.l2}"
                )
        for c in self.path:
            if c.expr.n_in() != 3 or c.expr.size1_in(0) != nx or c.expr.size1_in(1) != nu:
                raise ControllerError(
                    f"path constraint '{c.expr.name()}' must be c(x[{nx}], u[{nu}], p[{np_}])"
                )
            c.lb = _vector("path.lb", c.lb, c.nc, -np.inf)
            c.ub = _vector("path.ub", c.ub, c.nc, np.inf)
        ny = self.ny
        self.Q = _weight("Q", self.Q, ny)
        self.Q_N = self.Q.copy() if self.Q_N is None else _weight("Q_N", self.Q_N, ny)
        self.R = _weight("R", self.R, nu)
        self.R_du = _weight("R_du", self.R_du, nu)
        self.x_lb = _vector("x_lb", self.x_lb, nx, -np.inf)
        self.x_ub = _vector("x_ub", self.x_ub, nx, np.inf)
        self.u_lb = _vector("u_lb", self.u_lb, nu, -np.inf)
        self.u_ub = _vector("u_ub", self.u_ub, nu, np.inf)
        for lo, hi, name in ((self.x_lb, self.x_ub, "x"), (self.u_lb, self.u_ub, "u")):
            if np.any(lo > hi):
                i = int(np.argmax(lo > hi))
                raise ControllerError(f"OCP bounds {name}_lb > {name}_ub at index {i}")

    def _check_xp(self, name: str, fn: ca.Function) -> None:
        if fn.n_in() != 2 or fn.size1_in(0) != self.nx or fn.size1_in(1) != self.np:
            raise ControllerError(
                f"OCP field '{name}' ('{fn.name()}') must be a Function of (x[{self.nx}], "
                f"p[{self.np}]), got inputs {[fn.size_in(i) for i in range(fn.n_in())]}"
            )

    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self.dynamics.size1_in(0))

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return int(self.dynamics.size1_in(1))

    @property
    def np(self) -> int:
        """Number of parameters per stage (e.g. 2 for a horizontal wind forecast)."""
        return int(self.dynamics.numel_in(2))

    @property
    def ny(self) -> int:
        """Number of tracked outputs."""
        return int(self.output.size1_out(0))

    @property
    def ns(self) -> int:
        """Number of slack variables per stage."""
        return sum(s.nh for s in self.soft)

    def __repr__(self) -> str:
        return (
            f"OCP(nx={self.nx}, nu={self.nu}, np={self.np}, ny={self.ny}, N={self.N}, "
            f"dt={self.dt}, substeps={self.substeps}, soft={self.ns}, "
            f"path={sum(c.nc for c in self.path)})"
        )
