"""The closed-loop scenarios of the examples, the demo, the tests and the benchmark.

Each scenario starts the hook at rest in its drag equilibrium (the wind has been blowing before
``t = 0``), so the sway figures measure what the controllers do, not the initial condition.

* ``transport`` -- shipyard gantry, move the hook 20 m along x; wind 12 m/s along x plus a
  1-cos gust (+6 m/s, 8 s rise) during the move, or Kaimal turbulence (``turbulent=True``,
  intensity 15 %) on top.
* ``resonant_hold`` -- shipyard gantry holds the hook at the origin; wind 12 m/s with a ±4 m/s
  oscillation at the pendulum frequency (0.1 Hz).
* ``inteco`` -- INTECO lab crane, point-to-point move (0.4 m, 0.2 m) in still air.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crane_pin.analysis import equilibrium_start
from crane_pin.model import load
from crane_pin.model.crane import Crane
from crane_pin.simulation import simulate
from crane_pin.simulation.metrics import closed_loop_stats
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.wind import ConstantWind, GustWind, HarmonicWind, TurbulentWind
from crane_pin.wind.base import WindField
from mpc.crane.baselines import make_controller
from mpc.crane.model import pendulum_period


@dataclass
class Scenario:
    """A crane, a wind, a hook target, a duration [s] and the plant step [s]."""

    name: str
    crane: Crane
    wind: WindField
    target: np.ndarray
    duration: float
    dt: float = 0.05

    def initial_state(self) -> dict[str, float]:
        """Rope angles of the drag equilibrium in the wind at ``t = 0``, solved on the nonlinear
        model; a multi-rope block (whose loops the tree equilibrium cannot close) starts hanging
        at rest, ``{}`` (:func:`crane_pin.analysis.equilibrium_start`, one source with
        ``crane-pin simulate --start equilibrium``)."""
        return equilibrium_start(self.crane, self.wind)

    def run(self, controller: str, forecast: str = "perfect", **kw) -> tuple[Trajectory, dict]:
        """Simulate one controller; returns the trajectory and its closed-loop stats."""
        ctrl = make_controller(controller, self.crane, self.target, forecast=forecast, **kw)
        traj = simulate(self.crane, ctrl, self.wind, duration=self.duration, dt=self.dt,
                        q0=self.initial_state())
        end = ctrl.task.profile(0.0, ctrl.task.crane.q0[ctrl.task.iq]).end_time
        stats = closed_loop_stats(traj, self.crane, self.target, settle_from=end,
                                  controller=controller if controller != "mpc"
                                  else f"mpc[{forecast}]")
        return traj, stats


def transport(turbulent: bool = False, distance: float = 20.0, duration: float = 60.0,
              seed: int = 1) -> Scenario:
    """Shipyard gantry, 20 m move in 12 m/s wind with a gust (or turbulence)."""
    wind = (TurbulentWind(12.0, 0.15, seed=seed, duration=duration + 30.0) if turbulent
            else GustWind(12.0, 6.0, t0=20.0, rise=8.0))
    return Scenario("transport" + ("-turbulent" if turbulent else ""), load("shipyard_gantry"),
                    wind, np.array([distance, 0.0]), duration)


def resonant_hold(duration: float = 40.0) -> Scenario:
    """Shipyard gantry holding the hook at the origin in a wind oscillating at resonance."""
    crane = load("shipyard_gantry")
    wind = HarmonicWind(12.0, 4.0, 1.0 / pendulum_period(crane))
    return Scenario("resonant-hold", crane, wind, np.zeros(2), duration)


def inteco(duration: float = 8.0) -> Scenario:
    """INTECO lab crane point-to-point move in still air."""
    return Scenario("inteco", load("inteco_3d_crane"), ConstantWind(0.0),
                    np.array([0.2, 0.15]), duration, dt=0.002)
