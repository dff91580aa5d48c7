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

import numpy as np

from crane_pin.model import load
from crane_pin.model.crane import Crane
from crane_pin.simulation.scenario import Scenario
from crane_pin.wind import ConstantWind, GustWind, HarmonicWind, TurbulentWind
from crane_pin.wind.base import WindField
from mpc.crane.baselines import make_controller
from mpc.crane.model import pendulum_period


def _move_end(ctrl) -> float:
    """Planned end [s] of the controller's move: the after-arrival window if it never arrives."""
    return ctrl.task.profile(0.0, ctrl.task.crane.q0[ctrl.task.iq]).end_time


def _scenario(name: str, crane: Crane, wind: WindField, target: np.ndarray, duration: float,
              **kw) -> Scenario:
    """The core :class:`~crane_pin.simulation.scenario.Scenario`, running this package's
    controllers by name (``scenario.run("mpc")``)."""
    return Scenario(name, crane, wind, target, duration, controllers=make_controller,
                    settle_time=_move_end, **kw)


def transport(turbulent: bool = False, distance: float = 20.0, duration: float = 60.0,
              seed: int = 1) -> Scenario:
    """Shipyard gantry, 20 m move in 12 m/s wind with a gust (or turbulence)."""
    wind = (TurbulentWind(12.0, 0.15, seed=seed, duration=duration + 30.0) if turbulent
            else GustWind(12.0, 6.0, t0=20.0, rise=8.0))
    return _scenario("transport" + ("-turbulent" if turbulent else ""),
                     load("shipyard_gantry"), wind, np.array([distance, 0.0]), duration)


def resonant_hold(duration: float = 40.0) -> Scenario:
    """Shipyard gantry holding the hook at the origin in a wind oscillating at resonance."""
    crane = load("shipyard_gantry")
    wind = HarmonicWind(12.0, 4.0, 1.0 / pendulum_period(crane))
    return _scenario("resonant-hold", crane, wind, np.zeros(2), duration)


def inteco(duration: float = 8.0) -> Scenario:
    """INTECO lab crane point-to-point move in still air."""
    return _scenario("inteco", load("inteco_3d_crane"), ConstantWind(0.0),
                     np.array([0.2, 0.15]), duration, dt=0.002)
