"""A closed-loop case: a crane, a wind, a hook target, a duration -- the one ``Scenario`` of the
core, the forecast study and the scenarios of :mod:`mpc.crane.scenarios`.

A scenario starts the hook at rest in its drag equilibrium (the wind has been blowing before
``t = 0``: :func:`crane_pin.analysis.equilibrium_start`, the start of ``crane-pin simulate --start
equilibrium``), so its sway figures measure what the controller does, not the initial condition.
The core cannot name the controllers (they live in ``mpc``, which the core never imports): a
scenario that runs controllers by name is given their factory (``controllers``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crane_pin.exceptions import ControllerError
from crane_pin.model.crane import Crane
from crane_pin.simulation.controller import CraneController
from crane_pin.simulation.metrics import closed_loop_stats
from crane_pin.simulation.simulate import simulate
from crane_pin.simulation.trajectory import Trajectory
from crane_pin.wind.base import WindField

#: ``factory(name, crane, target, forecast=..., **options) -> controller`` (e.g.
#: ``mpc.make_controller``).
ControllerFactory = Callable[..., CraneController]


@dataclass
class Scenario:
    """A crane, a wind, a hook target ``(x, y)`` [m] and a duration [s].

    Attributes
    ----------
    dt : float or None
        Plant step [s] of :func:`~crane_pin.simulation.simulate` (``None``: its default).
    window : float or None
        Length [s] of the end window a study reads its hook error over (``None``: not used).
    controllers : callable, optional
        :data:`ControllerFactory` of :meth:`run` by name.
    settle_time : callable, optional
        ``settle_time(controller)`` [s]: the planned end of its move, the start of the
        after-arrival window if the hook never arrives
        (:func:`~crane_pin.simulation.metrics.closed_loop_stats` ``settle_from``).
    """

    name: str
    crane: Crane
    wind: WindField
    target: np.ndarray
    duration: float
    dt: float | None = field(default=0.05, kw_only=True)
    window: float | None = field(default=None, kw_only=True)
    controllers: ControllerFactory | None = field(default=None, kw_only=True, repr=False)
    settle_time: Callable[[Any], float | None] | None = field(default=None, kw_only=True,
                                                               repr=False)

    def initial_state(self) -> dict[str, float]:
        """Rope angles [rad] (and a multi-rope block's joints) of the drag equilibrium in the
        wind at ``t = 0``, solved on the nonlinear model
        (:func:`crane_pin.analysis.equilibrium_start`)."""
        from crane_pin.analysis import equilibrium_start  # the package loads python-control

        return equilibrium_start(self.crane, self.wind)

    def simulate(self, controller: CraneController | None) -> Trajectory:
        """The run of ``controller`` from :meth:`initial_state`."""
        return simulate(self.crane, controller, self.wind, duration=self.duration, dt=self.dt,
                        q0=self.initial_state())

    def run(self, controller: str | CraneController, forecast: str = "perfect",
            **options: Any) -> tuple[Trajectory, dict]:
        """Simulate one controller; the trajectory and its closed-loop statistics
        (:func:`~crane_pin.simulation.metrics.closed_loop_stats`, reported as ``name``, or
        ``mpc[FORECAST]`` for the MPC).

        Parameters
        ----------
        controller : str or CraneController
            A name for :attr:`controllers` (with ``forecast`` and ``options``), or a controller.

        Raises
        ------
        ControllerError
            A name without a :attr:`controllers` factory.
        """
        label = None
        if isinstance(controller, str):
            if self.controllers is None:
                raise ControllerError(f"scenario {self.name!r} runs controllers by name only "
                                      "with a controller factory (controllers=, e.g. "
                                      "mpc.make_controller); pass a controller instead")
            label = controller if controller != "mpc" else f"mpc[{forecast}]"
            controller = self.controllers(controller, self.crane, self.target,
                                          forecast=forecast, **options)
        traj = self.simulate(controller)
        end = self.settle_time(controller) if self.settle_time is not None else None
        return traj, closed_loop_stats(traj, self.crane, self.target, settle_from=end,
                                       controller=label)
