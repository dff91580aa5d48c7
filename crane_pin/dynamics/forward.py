"""Forward dynamics of a crane in wind, with ``pin.aba``.

    M(q) v̇ + h(q, v) = S u + τ_f(v) + Σ_b J_b(q)ᵀ F_b(q, v, w)

``S`` places the motor forces ``u`` (in :attr:`Crane.actuators` order) on their joints, ``τ_f``
is the URDF joint friction and pivot damping (:mod:`crane_pin.dynamics.friction`), and ``F_b`` is
the wind drag on each drag body (:mod:`crane_pin.dynamics.drag`), passed to ABA as external forces.
The state is ``x = [q; v]`` (every crane joint has ``nq = nv``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from crane_pin.dynamics.carriages import Carriages
from crane_pin.dynamics.drag import AIR_DENSITY, WindDrag
from crane_pin.dynamics.friction import COULOMB_VELOCITY, JointFriction
from crane_pin.model.crane import Crane
from crane_pin.wind.base import WindField


class CraneDynamics:
    """``ẋ = f(t, x, u)`` of a crane in a wind field.

    Parameters
    ----------
    crane : Crane
    rho : float
        Air density [kg/m³].
    coulomb_velocity : float
        Coulomb friction smoothing velocity [m/s or rad/s].
    carriages : str, dict or Carriages, optional
        ``free`` (default), ``braked`` or ``driven`` travel axes, or ``{role: mode}``
        (:class:`~crane_pin.dynamics.carriages.Carriages`; brakes and drives hold
        ``crane.q0`` unless engaged elsewhere). Every mode has the rail-end buffers at the URDF
        travel limits; inside them free carriages feel only ``u`` and the friction.

    Examples
    --------
    >>> from crane_pin import load
    >>> dyn = CraneDynamics(load("shipyard_gantry"))
    >>> a = dyn.acceleration(dyn.crane.q0, np.zeros(4), np.zeros(2))
    """

    def __init__(self, crane: Crane, rho: float = AIR_DENSITY,
                 coulomb_velocity: float = COULOMB_VELOCITY,
                 carriages: str | dict[str, str] | Carriages | None = None) -> None:
        self.crane = crane
        self.model = crane.model
        self.data = crane.model.createData()
        self.friction = JointFriction(crane.model, coulomb_velocity)
        self.drag = WindDrag(crane, rho)
        self.actuated = crane.actuator_v_indices
        self.nq, self.nv, self.nu = crane.nq, crane.nv, len(self.actuated)
        if not isinstance(carriages, Carriages):
            carriages = Carriages(crane, carriages or "free")
        #: Brakes, drives and rail-end buffers (:mod:`crane_pin.dynamics.carriages`); with
        #: every carriage free and inside its travel the dynamics are exactly the URDF's.
        self.carriages = carriages

    def joint_torques(self, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Motor forces plus friction as a generalised force ``S u + τ_f(v)``."""
        tau = self.friction.torque(v)
        tau[self.actuated] += u
        return tau

    def wind_at_bodies(self, wind: WindField | np.ndarray | None, t: float,
                       positions: np.ndarray) -> np.ndarray:
        """Horizontal wind at the drag points' world positions ``(n, 3)`` [m], ``(n, 2)`` [m/s]."""
        n = len(self.drag)
        if wind is None:
            return np.zeros((n, 2))
        if isinstance(wind, WindField):
            if wind.spatially_uniform:
                out = np.empty((n, 2))  # filling beats np.broadcast_to (~10 µs) at this size
                out[:] = wind.velocity(t, 0.0)
                return out
            return wind.velocity_at(t, positions)
        return np.broadcast_to(np.asarray(wind, dtype=float), (n, 2))

    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                     wind: WindField | np.ndarray | None = None, t: float = 0.0) -> np.ndarray:
        """Joint accelerations ``v̇`` [m/s² or rad/s²].

        Parameters
        ----------
        q, v : numpy.ndarray
            Configuration and velocity.
        u : numpy.ndarray
            Motor forces in :attr:`Crane.actuators` order [N].
        wind : WindField, array of shape (2,) or (n_bodies, 2), or None
            Horizontal wind [m/s]; a field is evaluated at each drag point's position at time
            ``t``.
        t : float
            Time [s], for a wind field.
        """
        tau = self.joint_torques(v, u)
        self.carriages.add_torque(q, v, tau)
        if len(self.drag) == 0:
            return pin.aba(self.model, self.data, q, v, tau)
        pin.forwardKinematics(self.model, self.data, q, v)
        kin = self.drag.kinematics(self.data)
        w = self.wind_at_bodies(wind, t, kin[1])
        fext, _ = self.drag.external_forces(self.data, w, kin, world=False)
        return pin.aba(self.model, self.data, q, v, tau, fext)

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray,
            wind: WindField | np.ndarray | None = None) -> np.ndarray:
        """State derivative ``ẋ = [v; v̇]``."""
        q, v = x[: self.nq], x[self.nq:]
        return np.concatenate([v, self.acceleration(q, v, u, wind, t)])

    def drag_forces(self, q: np.ndarray, v: np.ndarray,
                    wind: WindField | np.ndarray | None = None, t: float = 0.0) -> np.ndarray:
        """World-frame drag force on each drag body, ``(n, 3)`` [N]."""
        pin.forwardKinematics(self.model, self.data, q, v)
        kin = self.drag.kinematics(self.data)
        w = self.wind_at_bodies(wind, t, kin[1])
        return self.drag.external_forces(self.data, w, kin)[1]

    def __repr__(self) -> str:
        return f"CraneDynamics({self.crane.name!r}, nu={self.nu}, drag={self.drag!r})"
