"""``CraneMPC``: anti-sway NMPC of a crane with wind preview, behind the simulator's protocol.

The OCP (see :mod:`mpc.nmpc.problem`) on a :mod:`mpc.crane.model` prediction model, scaled inputs
``u_s = u / F_max`` (``|u_s| <= 1``), stage parameter = the forecast wind ``ŵ_k`` [m/s]::

    y(x, ŵ) = [hook_xy,  v_axes,  θ − θ_qs(ŵ − v_s),  θ̇,  (q_hoist)]
    r_k     = [hook reference = trapezoidal move of the axes + hook offset,  v_ref,  0,  0,
               (q_hoist at the start)]

``θ_qs = atan(k |w_rel| w_rel)`` is the drag equilibrium the forecast wind holds the hook at
(the prediction model's ``drag_gain``: :func:`crane_pin.simulation.metrics.drag_equilibrium_gain`
for a single rope, per plane from the reduced model's own equilibrium for a multi-rope block:
:class:`mpc.crane.model.PendulumParameters`), so the controller damps the sway
about it and keeps the hook, not the trolley, on the reference: with a wind preview it leans the
trolley upwind before a gust arrives. Hard bounds: axis travel and ``speed_margin`` × the URDF
speed limits; soft bound ``|θ − θ_qs| <= sway_limit`` (exact l1 penalty); an input-rate weight.

A failed or late solve never stops the loop (:class:`mpc.nmpc.controller.NMPC`): the shifted
previous plan, then a braking law, is applied and the step is counted in ``summary()["fallbacks"]``.
"""

from __future__ import annotations

import gc
import inspect
import logging
import time
from collections.abc import Callable

import casadi as ca
import numpy as np

from crane_pin.dynamics import CraneDynamics
from crane_pin.dynamics.derivatives import DynamicsDerivatives, RK4Linearisation
from crane_pin.dynamics.drag import AIR_DENSITY
from crane_pin.exceptions import ControllerError, SymbolicError
from crane_pin.model.crane import Crane
from crane_pin.simulation.compiled import DRIVER_FLAGS
from crane_pin.symbolic.codegen import compile_function
from crane_pin.wind.base import WindField
from crane_pin.wind.forecast import (
    FORECASTER_NAMES,
    Forecaster,
    PerfectForecaster,
    make_forecaster,
    parse_forecast_spec,
)
from mpc.crane.model import PREDICTION_COULOMB_VELOCITY, PredictionModel, make_model
from mpc.crane.task import CallTimer, MoveTask
from mpc.nmpc.controller import NMPC
from mpc.nmpc.integrators import rk4
from mpc.nmpc.problem import OCP, SoftConstraint
from mpc.nmpc.stats import Progress

log = logging.getLogger("mpc.crane.controller")

#: ``h ρ`` bound of the prediction's RK4 substeps (its stability limit is 2.78 on the real axis,
#: 2.83 on the imaginary one).
RK4_STEP_RHO = 2.0
#: Default solve deadline as a fraction of the control period: a later answer would reach the
#: drives after the step it was computed for, so it is rejected and counted as a fallback.
DEADLINE_FRACTION = 0.5
#: Prediction models of ``CraneMPC(model=...)``; ``auto`` picks one per crane
#: (:func:`choose_model`).
MODEL_CHOICES = ("auto", "twin", "pendulum")
#: Default cost weights, each a factor on a term normalised to cost ~1 at its scale (see
#: :meth:`CraneMPC._problem`): sway and its rate 8× the hook position, the terminal stage 5×.
WEIGHTS = {"hook": 1.0, "speed": 1.0, "sway": 8.0, "sway_rate": 8.0, "hoist": 1.0,
           "twist": 1.0, "input": 1.0, "input_rate": 1.0, "terminal": 5.0}
#: ``auto`` keeps the full twin while its estimated RTI step stays under this share of the
#: deadline (the QP and the packing need the rest).
TWIN_BUDGET = 0.5
#: Jacobian of a chain twin's Pinocchio linearisation
#: (:class:`crane_pin.dynamics.derivatives.RK4Linearisation`): ``"frozen"``, one ABA derivative
#: per interval instead of four per RK4 substep (8-link chain, 4 substeps, drag part compiled,
#: load ~4.8 on 2 cores: 0.62 ms CPU per interval against 3.8 ms exact through the stages;
#: benchmarks/chain_linearisation.py; 0.27 ms per interval when the RTI takes the horizon in
#: one call), the gaps still from the nonlinear RK4 map. An inexact Jacobian (at the midpoint of
#: each interval's step): within 0.4 % of the exact A at a hanging chain under the holding force
#: in 12 m/s wind, 1 % off it, but of the order of A itself at random kinks of 0.03 rad per link
#: (the 64 rad/s link modes turn by 6 rad over an interval); the chain twin's closed loop still
#: arrives (10 m move in 12 m/s wind, no deadline: 41.7 s).
CHAIN_JACOBIAN = "frozen"
#: Jacobians of the chain twin's linearisation over the horizon: ``"move"``, one frozen Jacobian
#: per move block of the QP (at the block's midpoint in time; 11 for N = 40 instead of 40,
#: :attr:`crane_pin.dynamics.derivatives.RK4Linearisation.blocks`), the states still from every
#: interval's nonlinear RK4 step; ``None``: one per interval. An approximation on top of the
#: frozen one. On the horizons the chain twin's MPC linearises moving the hook 10 m in 12 m/s
#: wind (``benchmarks/chain_linearisation.py``, ``accuracy.horizons``), against the exact
#: Jacobian through the RK4 stages: ``max|ΔA| / max|A|`` median 6.6e-5, max 6.4e-4 (one per
#: interval: 1.0e-5, 6.3e-5), ``B`` 1.6e-5, 2.2e-3 (4.7e-6, 3.1e-4), the sensitivities of the
#: horizon's states to the blocked QP inputs 1.9e-5, 1.6e-3 (9.8e-7, 8.2e-5); the horizon's
#: linearisation 6.1 against 11.5 ms CPU (load 3.3). Closed loop on that move (50 s, no
#: deadline, one process, load 3.4-3.7): the same arrival (41.65 s), hook error rms 0.11553
#: against 0.11554 m and residual sway 1.2859e-3 against 1.2860e-3 rad; RTI step 18.2 against
#: 23.0 ms CPU median.
CHAIN_JACOBIAN_BLOCKS = "move"
#: gcc flags of the chain twin's compiled RK4 map (the state part of its linearisation): the
#: simulation engine's, -O2 with AVX2 and FMA where the CPU has them
#: (:data:`crane_pin.simulation.compiled.DRIVER_FLAGS`): 2.10 against 3.05 ms CPU for a horizon
#: of 40 intervals at -O1 (interleaved in one process, load 3.3); gcc ~50 s once per crane.
STATE_MAP_FLAGS = DRIVER_FLAGS
#: ``auto`` hands a chain to the full twin only up to this many states. Past it the twin costs
#: more than it gains: on the 8-link chain (36 states, N = 40; move-blocked C condensing, one
#: Jacobian per move block, DAQP's C API, the expansion in C) its RTI step takes 6.5 ms CPU
#: median, p99 10.7-11.9 ms, against the reduced pendulum's 1.1-1.6 ms in the same runs
#: (``benchmarks/crane_mpc.py``, 20 s 10 m moves in 12 m/s wind, load 0.6-0.8), for the same
#: closed loop (10 m move in 12 m/s wind, 50 s: arrival 41.65 / 41.6 s, hook error rms 0.1155 /
#: 0.1161 m, residual sway 1.286e-3 / 1.286e-3 rad).
TWIN_MAX_STATES = 12


def choose_model(crane: Crane, N: int, dt: float, deadline_ms: float,
                 coulomb_velocity: float = PREDICTION_COULOMB_VELOCITY) -> tuple[str, str]:
    """The prediction model ``auto`` picks, and why (one line, for the console).

    * a multi-rope block: ``pendulum``, the rope-count-aware equivalent pendulum with twist (the
      tree twin cannot hold the loop closures);
    * a hoist: ``twin`` (the reduced pendulum has no hoist);
    * one rope link: ``twin`` (8–10 states, compiled CasADi linearisation);
    * a chain of links: ``pendulum`` past :data:`TWIN_MAX_STATES` states (the twin's step
      costs several times the reduced model's for the same measured closed loop); up to it
      ``twin`` if its linearisation, estimated from the measured time of one Pinocchio
      derivative evaluation times ``N`` (the :data:`CHAIN_JACOBIAN` mode: one per interval),
      fits in :data:`TWIN_BUDGET` × the deadline, else ``pendulum``.
    """
    if crane.closures:
        return "pendulum", (f"{len(crane.closures)} ropes: rope-count-aware equivalent "
                            "pendulum with the twist mode")
    if "hoist" in crane.actuators:
        return "twin", "hoist: the reduced pendulum has none"
    links = len(crane.roles.rope_joints) // 2
    if links <= 1:
        return "twin", "one rope link: the full twin is small"
    nx = 2 * crane.nv
    if nx > TWIN_MAX_STATES:
        return "pendulum", (f"{links}-link chain: reduced pendulum; the full twin's {nx} states "
                            f"(> {TWIN_MAX_STATES}) cost ~4-6x its RTI step for the same measured "
                            "closed loop (--mpc-model twin forces the twin)")
    deriv = DynamicsDerivatives(CraneDynamics(crane, coulomb_velocity=coulomb_velocity))
    q, v, u = crane.q0, np.zeros(crane.nv), np.zeros(len(crane.actuators))
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        deriv(q, v, u, np.array([10.0, 0.0]))
        times.append(time.perf_counter() - t0)
    estimate = float(np.median(times)) * N * 1e3
    if estimate <= TWIN_BUDGET * deadline_ms:
        return "twin", (f"{links}-link chain: full twin, linearisation estimated {estimate:.0f} "
                        f"ms per RTI step within the {deadline_ms:.0f} ms deadline")
    return "pendulum", (f"{links}-link chain: the full twin would miss the deadline, its "
                        f"linearisation alone, ~{estimate:.0f} ms per RTI step, is past "
                        f"{TWIN_BUDGET:g} x the {deadline_ms:.0f} ms deadline; reduced pendulum "
                        "(--mpc-model twin forces the twin)")


#: Forecast names (the registry of :mod:`crane_pin.wind.forecast`; a spec may add options,
#: e.g. ``upwind:150:noise=0.3``); "none" holds the measured wind (no preview).
FORECASTS = FORECASTER_NAMES


class CraneMPC:
    """NMPC of a crane move / hold with a wind forecast.

    Parameters
    ----------
    crane : Crane
    target : array_like
        Hook target ``(x, y)`` [m].
    forecast : str or Forecaster
        A forecast spec of :func:`crane_pin.wind.forecast.make_forecaster` (``"perfect"`` and
        ``"upwind:DIST"`` read the wind field given to :meth:`reset`, ``"perfect"`` along the
        hook's path over the horizon: its position now plus the reference's move; ``"none"``
        holds the measured wind), or a :class:`Forecaster` (its ``predict`` is given the
        same read-only array of lead times [s] at every step).
    model : str
        Prediction model, ``"twin"`` (full), ``"pendulum"`` (reduced; rope-count aware with the
        twist mode on a multi-rope block) or ``"auto"`` (:func:`choose_model`; the choice and
        its reason are ``model`` and ``model_reason`` in :meth:`summary`). A twin with more than
        one rope link is linearised with Pinocchio's derivatives
        (:class:`crane_pin.dynamics.derivatives.RK4Linearisation`, :data:`CHAIN_JACOBIAN`
        Jacobian, one per move block of the QP by :data:`CHAIN_JACOBIAN_BLOCKS`, the compiled
        RK4 map of the twin for the state) when the NMPC takes a ``linearize`` callback.
    N, dt : int, float
        Shooting intervals and interval = control period [s]; default ``dt`` is 0.1 s or a
        fiftieth of the pendulum period, whichever is shorter (rounded to 10 ms).
    solver : str
        NMPC solver (``"sqp-rti"``, ``"sqp"``, ``"ipopt"``, ``"fatrop"``).
    weights : dict, optional
        Scales the default cost terms (:data:`WEIGHTS`): ``hook``, ``speed``, ``sway``,
        ``sway_rate``, ``hoist``, ``twist`` (multi-rope block), ``input``, ``input_rate``,
        ``terminal``.
    sway_limit : float
        Soft bound on ``|θ − θ_qs|`` [rad].
    speed_margin : float
        Fraction of the URDF speed limits used as the hard speed bound.
    task : MoveTask, optional
        The move (built from ``target`` if not given).
    max_wall_ms : float, optional
        Solve deadline [ms]; a later answer is rejected and counted as a fallback (``late`` in
        :meth:`summary`). Default :data:`DEADLINE_FRACTION` × the control period; ``inf`` turns
        it off. The cold first solve after :meth:`reset` (start-up, before the loop runs) is
        exempt.
    name : str
        Name in the statistics.
    nmpc_options : dict, optional
        Extra :class:`NMPC` keyword arguments.
    progress : Progress or callable, optional
        Progress reporter (:class:`mpc.nmpc.stats.Progress`, or where its lines go) called after
        every step.
    """

    def __init__(self, crane: Crane, target, *, forecast: str | Forecaster = "perfect",
                 model: str = "auto", N: int = 40, dt: float | None = None, solver: str = "sqp-rti",
                 weights: dict | None = None, sway_limit: float = 0.08,
                 speed_margin: float = 0.98, task: MoveTask | None = None,
                 max_wall_ms: float | None = None, rho: float = AIR_DENSITY,
                 coulomb_velocity: float = PREDICTION_COULOMB_VELOCITY, name: str = "mpc",
                 nmpc_options: dict | None = None,
                 progress: Progress | Callable[[str], None] | None = None) -> None:
        if not isinstance(forecast, Forecaster):
            parse_forecast_spec(forecast)  # a bad spec fails here, not at the first run
        self.crane, self.name = crane, name
        self.task = task or MoveTask(crane, target)
        self.forecast_spec = forecast
        if dt is None:
            dt = max(0.01, round(min(0.1, self.task.period / 50) / 0.01) * 0.01)
        self.control_dt = float(dt)
        if max_wall_ms is None:
            max_wall_ms = DEADLINE_FRACTION * self.control_dt * 1e3
        if model not in MODEL_CHOICES:
            raise ControllerError(f"unknown prediction model {model!r}; expected one of "
                                  f"{MODEL_CHOICES}")
        self.model_reason = "chosen"
        if model == "auto":
            # real time is set by the control period, also when late answers are not rejected
            budget = (max_wall_ms if np.isfinite(max_wall_ms)
                      else DEADLINE_FRACTION * self.control_dt * 1e3)
            model, self.model_reason = choose_model(crane, N, self.control_dt, budget,
                                                    coulomb_velocity)
        self._coulomb = coulomb_velocity
        self.model: PredictionModel = make_model(model, crane, rho=rho,
                                                 coulomb_velocity=coulomb_velocity)
        self.hoist_q = self._hoist_index()
        self.ocp = self._problem(N, dt, weights or {}, sway_limit, speed_margin)
        # the forecast's lead times [s], built once (two numpy calls of every step); read-only,
        # shared by every step's forecast
        self._leads = self.ocp.dt * np.arange(self.ocp.N + 1)
        self._leads.flags.writeable = False
        nmpc_options = dict(nmpc_options or {})
        params = inspect.signature(NMPC).parameters
        sqp = solver.startswith("sqp")
        qpsol = nmpc_options.get("qpsol", params["qpsol"].default)
        sparse_general = sqp and qpsol in ("qrqp", "osqp")
        opts: dict = {}
        if sparse_general:
            # the input-rate cost couples u_k and u_{k-1}: HPIPM's stage structure cannot take
            # that Hessian there, so the QP backup is osqp
            opts["backup_qpsol"] = "osqp"
        # large twins on the structured path: Pinocchio's analytical derivatives through the RK4
        # stages instead of a dense symbolic Jacobian of ABA (one physics source; the chain's has
        # 4·10^6 SX instructions per stage, too big to compile)
        self.linearisation = "casadi"
        if (model == "twin" and len(crane.roles.rope_joints) > 2 and sqp and not sparse_general
                and "linearize" in params and "linearize" not in nmpc_options):
            compiled = nmpc_options.get("compile_stage") is not False
            opts["linearize"] = RK4Linearisation(
                CraneDynamics(crane, rho, coulomb_velocity), dt, self.ocp.substeps,
                self.model.u_scale, jacobian=CHAIN_JACOBIAN, step=self._state_map(compiled),
                compiled=compiled)
            self.linearisation = f"pinocchio ({CHAIN_JACOBIAN} Jacobian)"
        self.nmpc = NMPC(self.ocp, solver, max_wall_ms=max_wall_ms, fallback=self._brake,
                         **{**opts, **nmpc_options})
        lin = opts.get("linearize")
        if lin is not None and CHAIN_JACOBIAN_BLOCKS == "move":
            # the QP holds its inputs over the move blocks: one frozen Jacobian per block
            lin.blocks = self.nmpc.backend.blocks
            if lin.blocks is not None:
                self.linearisation = f"pinocchio ({CHAIN_JACOBIAN} Jacobian per move block)"
        self.forecaster: Forecaster | None = None
        self.profile = None
        self._hook_call = None
        self.timer = CallTimer()
        self._forecast_log = ([], [])
        self.progress = (progress if isinstance(progress, Progress) or progress is None
                         else Progress(progress))

    # -- problem -------------------------------------------------------------------------------
    def _hoist_index(self) -> int | None:
        if "hoist" not in self.crane.actuators:
            return None
        return int(self.model.axis_q[list(self.crane.actuators).index("hoist")])

    def _outputs(self) -> ca.Function:
        m = self.model
        x = ca.SX.sym("x", m.nx)
        w = ca.SX.sym("w", 2)
        travel = [list(self.crane.actuators).index(r) for r in ("gantry", "trolley")]
        v_s = ca.vertcat(*[x[int(m.axis_v[i])] for i in travel])
        rel = w - v_s
        speed = ca.sqrt(ca.dot(rel, rel) + 1e-6)
        theta_qs = ca.atan(m.drag_gain * speed * rel)
        sway = m.sway(x)
        parts = [m.hook(x)[:2], x[m.axis_v.tolist()], sway[:2] - theta_qs, sway[2:]]
        if self.hoist_q is not None:
            parts.append(x[self.hoist_q])
        if m.twist_v is not None:
            parts.append(x[m.twist_v])
        return ca.Function("y", [x, w], [ca.vertcat(*parts)], ["x", "p"], ["y"])

    def _problem(self, N: int, dt: float, weights: dict, sway_limit: float,
                 speed_margin: float) -> OCP:
        m, task, crane = self.model, self.task, self.crane
        rope = crane.rope_length(crane.q0)
        omega = 2 * np.pi / task.period
        # characteristic sizes: each term costs ~1 at its scale
        s_pos = 0.02 * rope
        s_ang = s_pos / rope
        unknown = sorted(set(weights) - set(WEIGHTS))
        if unknown:
            raise ControllerError(f"unknown MPC weight(s) {unknown}; expected {sorted(WEIGHTS)}")
        w = {**WEIGHTS, **weights}
        v_lim = m.x_ub[m.axis_v]
        q = [w["hook"] / s_pos ** 2] * 2
        q += list(w["speed"] / (0.5 * v_lim) ** 2)
        q += [w["sway"] / s_ang ** 2] * 2 + [w["sway_rate"] / (s_ang * omega) ** 2] * 2
        if self.hoist_q is not None:
            q.append(w["hoist"] / (0.2 * s_pos) ** 2)
        if m.twist_v is not None:  # the block's twist rate, at the sway rate's scale
            q.append(w["twist"] / (s_ang * omega) ** 2)
        Q = np.diag(q) * dt
        x_lb, x_ub = m.x_lb.copy(), m.x_ub.copy()
        x_lb[m.axis_v] *= speed_margin
        x_ub[m.axis_v] *= speed_margin
        out = self._outputs()
        ny = out.size1_out(0)
        sx = ca.SX.sym("x", m.nx)
        sw = ca.SX.sym("w", 2)
        dev = out(sx, sw)[2 + m.nu:4 + m.nu]
        soft = SoftConstraint(ca.Function("sway_dev", [sx, sw], [dev]), -sway_limit, sway_limit,
                              l1=10.0 * q[2 + m.nu] * sway_limit * dt, l2=q[2 + m.nu] * dt)
        self._ny = ny
        return OCP(m.f, N=N, dt=dt, substeps=self._substeps(dt), output=out, Q=Q,
                   Q_N=w["terminal"] * Q,
                   R=1e-2 * w["input"] * dt, R_du=1.0 * w["input_rate"],
                   x_lb=x_lb, x_ub=x_ub, u_lb=-1.0, u_ub=1.0, soft=[soft])

    def _substeps(self, dt: float) -> int:
        """RK4 substeps per interval that keep the prediction stable: ``h ρ <= RK4_STEP_RHO``
        with ``ρ`` the spectral radius of ``∂f/∂x`` at rest (holding force, still air), where the
        smoothed Coulomb slope ``c / v_s`` is steepest (stiff for light axes such as a lab hoist
        carrying 1 kg against 75 N·s/m)."""
        m, crane = self.model, self.crane
        if m.name.startswith("twin") and len(crane.roles.rope_joints) > 2:
            # a chain: Pinocchio's derivatives, not a symbolic Jacobian of its whole ABA
            d = DynamicsDerivatives(CraneDynamics(crane, coulomb_velocity=self._coulomb))(
                crane.q0, np.zeros(crane.nv), self.task.u_hold, np.zeros(2))
            nv = crane.nv
            jac_x = np.block([[np.zeros((nv, nv)), np.eye(nv)], [d.dq, d.dv]])
            rho = np.abs(np.linalg.eigvals(jac_x)).max()
            return max(1, int(np.ceil(dt * rho / RK4_STEP_RHO)))
        x = ca.SX.sym("x", m.nx)
        jac = ca.Function("state_jacobian", [x], [ca.jacobian(m.f(x, self.task.u_hold / m.u_scale,
                                                       ca.DM.zeros(2)), x)])
        rho = np.abs(np.linalg.eigvals(jac(m.state(crane.q0, np.zeros(crane.nv))).full())).max()
        return max(1, int(np.ceil(dt * rho / RK4_STEP_RHO)))

    def _state_map(self, compiled: bool) -> ca.Function:
        """``x⁺ = F(x, u_s, w)``, the prediction's RK4 interval map (the OCP's), compiled with
        gcc (cached on disk) unless ``compiled`` is false or no compiler is found: the state
        part of the chain's frozen-Jacobian linearisation (called through zero-copy
        buffers)."""
        F = rk4(self.model.f, self.ocp.dt, self.ocp.substeps)
        if compiled:
            try:
                F = compile_function(F, flags=STATE_MAP_FLAGS)
            except SymbolicError as exc:
                log.warning("prediction map of %s uncompiled: %s", self.model.name, exc)
        return F

    def _brake(self, x: np.ndarray) -> np.ndarray:
        """Safe braking input: oppose each axis' motion, full force above a third of its limit."""
        m = self.model
        v = x[m.axis_v] / m.x_ub[m.axis_v]
        return np.clip(-3.0 * v, -1.0, 1.0) + self.task.u_hold / m.u_scale

    # -- simulator protocol --------------------------------------------------------------------
    def reset(self, crane: Crane | None = None, wind: WindField | None = None) -> None:
        """Start a run: fresh forecaster (``perfect``, ``upwind`` read ``wind``), solver and
        statistics."""
        spec = self.forecast_spec
        if isinstance(spec, Forecaster):
            self.forecaster = spec
            spec.reset(wind)
        else:
            self.forecaster = make_forecaster(spec, wind=wind)
            if self.forecaster.needs_field:
                if wind is None:
                    raise ControllerError(f"forecast {spec!r} needs the wind field: call "
                                          "reset(crane, wind) (crane_pin.simulate does)")
                self.forecaster.reset(wind)
        self.nmpc.reset(self.task.u_hold / self.model.u_scale)
        # collect cyclic garbage now, not inside a control step: a controller dropped earlier
        # in the process (a benchmark or a sweep builds one per run) frees its CasADi functions
        # when the collector finds it, measured at 50-60 ms, a solve past the deadline
        gc.collect()
        self.profile = None
        self.timer = CallTimer()
        self._forecast_log: tuple[list, list] = ([], [])

    def _reference(self, t: float) -> np.ndarray:
        """Output references ``(N + 1, ny)`` of the stages from ``t``: rows of a table of the
        whole move on the control grid (built at the first step, the profile evaluated once),
        or the profile itself off the grid. The table saves ~0.1-0.3 ms of numpy per step."""
        N, dt = self.ocp.N, self.ocp.dt
        if self._ref_table is None:
            # the move, then N + 1 rows of the rest it ends in
            n = int(np.ceil(max(self.profile.end_time - self._t_start, 0.0) / dt)) + 2 * N + 2
            self._ref_table = self._reference_rows(self._t_start + dt * np.arange(n))
        k = round((t - self._t_start) / dt)
        if abs(t - self._t_start - k * dt) > 1e-9 * max(1.0, abs(t)) or k < 0:
            return self._reference_rows(t + dt * np.arange(N + 1))
        table = self._ref_table
        if k + N + 1 > len(table):  # past the move: at rest
            k = len(table) - N - 1
        return table[k:k + N + 1]

    def _reference_rows(self, times: np.ndarray) -> np.ndarray:
        m = self.model
        pos, vel, _ = self.profile(times)
        ref = np.zeros((len(times), self._ny))
        ref[:, :2] = pos + self.task.hook_offset
        ref[:, 2 + self.task.act] = vel
        if self.hoist_q is not None:
            ref[:, 6 + m.nu] = self._x_start[self.hoist_q]
        return ref

    def _hook(self, x: np.ndarray) -> np.ndarray:
        """The prediction model's hook position (3,) [m] at ``x`` through a preallocated
        buffer (a plain CasADi call converts its argument and result: ~0.1 ms)."""
        if self._hook_call is None:
            buf, call = self.model.hook.buffer()
            self._hook_io = (np.zeros(self.model.nx), np.zeros(self.model.hook.nnz_out(0)))
            buf.set_arg(0, memoryview(self._hook_io[0]))
            buf.set_res(0, memoryview(self._hook_io[1]))
            self._hook_call = (buf, call)
        self._hook_io[0][:] = x
        self._hook_call[1]()
        return self._hook_io[1].copy()

    def _stage_data(self, t: float, x: np.ndarray, wind: np.ndarray):
        N, dt = self.ocp.N, self.ocp.dt
        leads = self._leads
        m = self.model
        if self.profile is None:
            self.profile = self.task.profile(t, x[m.axis_q[self.task.act]])
            self._x_start = x.copy()
            self._t_start, self._ref_table = float(t), None
        ref = self._reference(t)
        fc = self.forecaster
        if fc is None:
            w = np.zeros((N + 1, 2))
        else:
            perfect = isinstance(fc, PerfectForecaster) and fc.wind is not None
            # the hook position only for a forecaster that reads it
            hook = self._hook(x) if perfect or fc.reads_hook else None
            fc.observe(t, np.asarray(wind, dtype=float)[:2], hook_position=hook)
            if perfect:
                # the oracle reads the field where the hook will be: a gust travelling with the
                # mean wind meets a hook moving downwind later than it reaches its present
                # position. The path is the hook now plus the reference's move from now on.
                path = np.empty((N + 1, 3))
                path[:, :2] = hook[:2] + (ref[:, :2] - ref[0, :2])
                path[:, 2] = hook[2]
                w = fc.read_field(fc.wind.velocity_along, t + leads, path)
            else:
                w = fc.predict(t, leads)
        # the one-step-ahead forecast, for the report plots
        self._forecast_log[0].append(float(t + dt))
        self._forecast_log[1].append(w[1].tolist())
        return w, ref

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, wind: np.ndarray) -> np.ndarray:
        """Motor forces [N] for the measured state and the wind measured at the hook [m/s]."""
        u = self.timer.time(self._step, t, q, v, wind, plant=self.forecaster)
        if self.progress is not None:
            self.progress(t, self.nmpc.stats)
        return u

    def control_state(self, t: float, x: np.ndarray, wind: np.ndarray) -> np.ndarray:
        """Motor forces [N] for a state ``x`` of the prediction model itself (an estimator's on
        a reduced model, whose state has no map back to the joints) and the hook wind [m/s]."""
        u = self.timer.time(self._solve_state, t, np.asarray(x, float), wind,
                            plant=self.forecaster)
        if self.progress is not None:
            self.progress(t, self.nmpc.stats)
        return u

    def _step(self, t, q, v, wind):
        return self._solve_state(t, self.model.state(np.asarray(q, float), np.asarray(v, float)),
                                 wind)

    def _solve_state(self, t, x, wind):
        w, ref = self._stage_data(t, x, wind)
        return self.nmpc.solve(x, w, ref) * self.model.u_scale

    def describe(self) -> str:
        """One line for the console: prediction model and why, linearisation, solver, horizon,
        deadline, and what the prediction model is known to leave out (its ``caveats``)."""
        qp = (f" (QP: {self.nmpc.qp_path}; {self.nmpc.qp_reason})" if self.nmpc.qp_path
              else "")
        return (f"{self.name}: prediction model {self.model.name} ({self.model.nx} states; "
                f"{self.model_reason}), {self.linearisation} linearisation, solver "
                f"{self.nmpc.solver_name}{qp}, N = {self.ocp.N} x {self.ocp.dt:g} s "
                f"({self.ocp.substeps} RK4 substeps), deadline {self.nmpc.max_wall_ms:.0f} ms"
                + "".join(f"; caveat: {c}" for c in self.model.caveats))

    def summary(self) -> dict:
        """Solve statistics: ``controller, solves, fallbacks, late`` (solves past the deadline,
        counted in ``fallbacks`` too), ``backup_qp_calls`` (steps whose QP went to the backup
        solver), ``max_wall_ms`` (the deadline), ``solve_time_ms`` (without the time spent
        reading the simulation's true field for the forecaster, which ``field_read_ms`` gives
        when there was any: :class:`mpc.crane.task.CallTimer`), the NMPC's summary
        (``nmpc``), the per-solve ``records`` (:meth:`mpc.nmpc.stats.RunStats.to_list`,
        solve ``k`` at ``t0 + k dt``) and ``wind_forecast``
        ``{"t": [s], "wind": [[w_x, w_y], ...]}``, the one-step-ahead
        forecast [m/s] of each solve (for ``t + dt``)."""
        s = self.nmpc.stats.summary()
        t, wind = self._forecast_log
        return self.timer.summary(self.name, fallbacks=s.get("fallbacks", 0),
                                  late=s.get("late", 0),
                                  backup_qp_calls=self.nmpc.backup_qp_calls,
                                  max_wall_ms=self.nmpc.max_wall_ms, nmpc=s,
                                  model=self.model.name, model_reason=self.model_reason,
                                  caveats=list(self.model.caveats),
                                  linearisation=self.linearisation,
                                  solver=self.nmpc.solver_name, qp=self.nmpc.qp_path,
                                  qp_reason=self.nmpc.qp_reason,
                                  N=self.ocp.N, dt=self.ocp.dt,
                                  forecast=getattr(self.forecaster, "name", "none"),
                                  records=self.nmpc.stats.to_list(),
                                  wind_forecast={"t": list(t), "wind": list(wind)})

    def __repr__(self) -> str:
        return (f"CraneMPC(name={self.name!r}, model={self.model.name!r}, N={self.ocp.N}, "
                f"dt={self.ocp.dt}, forecast={self.forecast_spec!r}, "
                f"solver={self.nmpc.solver_name!r})")
