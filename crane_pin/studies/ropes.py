"""Rope-count study: hook sway and twist in turbulent wind for 1, 2 and 4 ropes.

Cases: the single-rope ``shipyard_gantry`` and its 2- and 4-rope variants
(``shipyard_gantry_2rope``/``_4rope``) with parallel ropes (top spread = block spread) and with
inclined reeving (top spread ``INCLINED_RATIO`` × the block spread). Each runs in Kaimal turbulence
(intensity 15 %, blowing at ``DIRECTION_DEG``) at a range of mean speeds, uncontrolled and under the
MPC (any controller of a ``controller_factory``, e.g. :func:`mpc.make_controller`, which the
CLI passes: the physics core does not import :mod:`mpc`).

Metrics after a ``SETTLE`` transient: sway (hook angle from the vertical through the trolley
centre) and twist (block yaw) as RMS and peak of the deviation from their mean — the mean is the
quasi-static lean in the mean wind, which no controller should fight — and the smallest rope
tension over the run relative to the static share ``m g / n``.

The MPC is :class:`mpc.crane.controller.CraneMPC` designed on the single-rope crane, built once and
reset for every run; on a multi-rope crane it runs through :class:`EquivalentRopeController`,
which hands it the equivalent single-rope state (travel axes, and the rope angles of a rope from
the trolley centre to the hook).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from crane_pin.description import shipped_spec, to_urdf
from crane_pin.dynamics.constrained import dynamics_for
from crane_pin.exceptions import SimulationError
from crane_pin.io import atomic_path
from crane_pin.model import Crane, load, load_urdf_string
from crane_pin.simulation import CraneController, simulate
from crane_pin.wind.turbulence import TurbulentWind

#: Mean wind speeds of the default study [m/s].
SPEEDS = (10.0, 15.0, 20.0)
#: Direction the wind blows towards [deg from +x towards +y].
DIRECTION_DEG = 45.0
#: Turbulence intensity σ_u / V [-].
INTENSITY = 0.15
#: Top spread / block spread of the inclined reeving [-].
INCLINED_RATIO = 3.0
#: Transient left out of the metrics [s].
SETTLE = 60.0
SINGLE = "shipyard_gantry"
#: ``controller_factory(name, crane, target) -> controller``, e.g. :func:`mpc.make_controller`.
ControllerFactory = Callable[[str, Crane, tuple[float, ...]], CraneController]


def rope_cases() -> dict[str, Crane]:
    """Label → crane of the study: ``1 rope``, ``2 ropes parallel``, ``2 ropes inclined``, …"""
    cases = {"1 rope": load(SINGLE)}
    for n in (2, 4):
        spec = shipped_spec(f"shipyard_gantry_{n}rope")
        cases[f"{n} ropes parallel"] = load(f"shipyard_gantry_{n}rope")
        top = tuple(INCLINED_RATIO * s for s in spec.ropes.block_spread)
        inclined = dataclasses.replace(spec, name=f"{spec.name}_inclined",
                                       ropes=dataclasses.replace(spec.ropes, top_spread=top))
        cases[f"{n} ropes inclined"] = load_urdf_string(to_urdf(inclined), f"{spec.name} inclined")
    return cases


class EquivalentRopeController:
    """Runs a controller designed on a single-rope crane on a multi-rope plant.

    The plant state is reduced to the single-rope model's ``(q, v)``: travel axes as they are,
    and the chord angles ``a = atan2(d_x, −d_z)``, ``b = asin(d_y / |d|)`` of the hook offset ``d``
    from the suspension centre (those of the model's ``rope_1_sway_x``, ``rope_1_sway_y``) with
    their rates, :meth:`~crane_pin.model.Crane.chord_angles`.

    Parameters
    ----------
    inner : callable
        Controller for ``model``.
    plant, model : Crane
    """

    def __init__(self, inner: Callable, plant: Crane, model: Crane) -> None:
        self.inner, self.plant, self.model = inner, plant, model
        self.control_dt = getattr(inner, "control_dt", None)

    def reduce(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Single-rope ``(q, v)`` equivalent to the plant's (:meth:`Crane.chord_angles`)."""
        plant = self.plant
        (a, b), (a_dot, b_dot) = plant.chord_angles(q, v)
        qm, vm = self.model.q0.copy(), np.zeros(self.model.nv)
        for role in ("gantry", "trolley"):
            qm[self.model.q_index(self.model.roles.joints[role])] = q[
                plant.q_index(plant.roles.joints[role])]
            vm[self.model.v_index(self.model.roles.joints[role])] = v[
                plant.v_index(plant.roles.joints[role])]
        sway_x, sway_y = self.model.roles.rope_joints[:2]
        qm[self.model.q_index(sway_x)], qm[self.model.q_index(sway_y)] = a, b
        vm[self.model.v_index(sway_x)], vm[self.model.v_index(sway_y)] = a_dot, b_dot
        return qm, vm

    def reset(self, crane: Crane, wind) -> None:
        if hasattr(self.inner, "reset"):
            self.inner.reset(self.model, wind)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, wind: np.ndarray) -> np.ndarray:
        return self.inner(t, *self.reduce(q, v), wind)

    def summary(self) -> dict:
        return self.inner.summary() if hasattr(self.inner, "summary") else {}

    def __repr__(self) -> str:
        return f"EquivalentRopeController({self.inner!r} on {self.model.name!r})"


def run_case(crane: Crane, speed: float, controller: CraneController | None = None,
             duration: float = 600.0, seed: int = 0,
             single: Crane | None = None) -> dict[str, float]:
    """Sway/twist metrics of one crane at one mean wind speed [m/s] (see module doc).

    Parameters
    ----------
    crane : Crane
        The plant.
    speed : float
        Mean wind speed [m/s].
    controller : CraneController, optional
        Designed on the single-rope crane ``single`` (default ``shipyard_gantry``); on a
        multi-rope plant it runs through :class:`EquivalentRopeController`. ``simulate`` resets
        it, so one controller serves many runs. ``None``: zero motor force.
    duration : float
        Simulated time [s].
    seed : int
        Turbulence seed.

    Returns
    -------
    dict
        ``sway_rms_deg``, ``sway_peak_deg``, ``twist_rms_deg``, ``twist_peak_deg``,
        ``min_tension_ratio`` (NaN for one rope), ``real_time_factor``.
    """
    wind = TurbulentWind(speed, INTENSITY, seed=seed, duration=max(duration, 600.0), dt=0.1,
                         z=crane.hook_position(crane.q0)[2], direction_deg=DIRECTION_DEG)
    dyn = dynamics_for(crane)
    ctrl = controller
    if controller is not None and crane.closures:
        ctrl = EquivalentRopeController(controller, crane, single or load(SINGLE))
    traj = simulate(crane, controller=ctrl, wind=wind, duration=duration, dynamics=dyn)
    keep = traj.t >= min(SETTLE, 0.5 * duration)
    sway = np.degrees(traj.sway[keep])
    dev = np.hypot(*(sway - sway.mean(axis=0)).T)
    twist = np.degrees(np.unwrap([crane.hook_twist(q) for q in traj.q[keep]]))
    tw = np.abs(twist - twist.mean())
    out = {"sway_rms_deg": float(np.sqrt(np.mean(dev ** 2))), "sway_peak_deg": float(dev.max()),
           "twist_rms_deg": float(np.sqrt(np.mean(tw ** 2))), "twist_peak_deg": float(tw.max()),
           "min_tension_ratio": math.nan,
           "real_time_factor": float(traj.info["real_time_factor"])}
    if crane.closures:
        share = crane.model.inertias[crane.hook_joint].mass * 9.81 / len(crane.closures)
        idx = np.flatnonzero(keep)[::10]
        tensions = [dyn.tensions(traj.q[k], traj.v[k], traj.u[k], wind, traj.t[k]) for k in idx]
        out["min_tension_ratio"] = float(np.min(tensions) / share)
    return out


def rope_study(speeds: Sequence[float] = SPEEDS, duration: float = 600.0,
               controllers: Sequence[str] = ("none", "mpc"), seed: int = 0,
               progress: Callable[[str], None] | None = None,
               controller_factory: ControllerFactory | None = None) -> list[dict]:
    """Every case × speed × controller; one row (dict) per run.

    Parameters
    ----------
    controllers : sequence of str
        ``none`` (zero motor force) or names given to ``controller_factory``.
    controller_factory : callable, optional
        ``controller_factory(name, crane, target) -> controller`` with the single-rope crane and
        the hook target ``(x, y)`` [m], e.g. :func:`mpc.make_controller` (the physics core does
        not import :mod:`mpc`; the CLI passes it). Each controller is built once per name and
        target and reset by ``simulate`` for every run. Needed unless every name is ``none``.
    """
    named = sorted({k for k in controllers if k != "none"})
    if named and controller_factory is None:
        raise SimulationError(f"controllers {named} need a controller_factory(name, crane, "
                              "target), e.g. mpc.make_controller")
    single = load(SINGLE)
    built: dict[tuple[str, tuple[float, ...]], CraneController] = {}
    rows = []
    for label, crane in rope_cases().items():
        target = tuple(float(c) for c in crane.hook_position(crane.q0)[:2])
        for speed in speeds:
            for kind in controllers:
                ctrl = None
                if kind != "none":
                    if (kind, target) not in built:
                        built[kind, target] = controller_factory(kind, single, target)
                    ctrl = built[kind, target]
                row = {"case": label, "ropes": max(1, len(crane.closures)),
                       "mean_speed": float(speed), "controller": kind}
                row |= run_case(crane, speed, ctrl, duration, seed, single)
                rows.append(row)
                if progress:
                    progress(f"{label:<18} {speed:5.1f} m/s {kind:<5} sway rms "
                             f"{row['sway_rms_deg']:.3f}° twist rms {row['twist_rms_deg']:.3f}°")
    return rows


def plot_study(rows: list[dict], path) -> None:
    """Sway and twist RMS against mean wind speed, one line per case and controller."""
    from matplotlib.figure import Figure  # no pyplot: works without a display, keeps the backend

    fig = Figure(figsize=(11, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    keys = sorted({(r["case"], r["controller"]) for r in rows})
    for case, kind in keys:
        sel = [r for r in rows if r["case"] == case and r["controller"] == kind]
        style = "-" if kind == "none" else "--"
        for ax, metric in zip(axes, ("sway_rms_deg", "twist_rms_deg")):
            ax.plot([r["mean_speed"] for r in sel], [r[metric] for r in sel], style,
                    marker="o", label=f"{case}, {kind}")
    axes[0].set_ylabel("sway RMS [deg]")
    axes[1].set_ylabel("twist RMS [deg]")
    for ax in axes:
        ax.set_xlabel("mean wind speed [m/s]")
        ax.grid(True, alpha=0.3)
    axes[1].legend(fontsize=7)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)


def table(rows: list[dict]) -> str:
    """Markdown table of the study."""
    head = ("| case | wind [m/s] | control | sway RMS [°] | sway peak [°] | twist RMS [°] | "
            "twist peak [°] | min T / (mg/n) |\n|---|---|---|---|---|---|---|---|\n")
    return head + "".join(
        f"| {r['case']} | {r['mean_speed']:.0f} | {r['controller']} | {r['sway_rms_deg']:.3f} | "
        f"{r['sway_peak_deg']:.3f} | {r['twist_rms_deg']:.3f} | {r['twist_peak_deg']:.3f} | "
        f"{r['min_tension_ratio']:.2f} |\n" for r in rows)
