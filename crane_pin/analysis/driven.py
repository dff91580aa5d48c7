"""Kinematically driven crane: the actuated joints follow prescribed accelerations.

Splitting the joints into actuated ``A`` (gantry, trolley, hoist) and unactuated ``U`` (rope),

    [M_AA M_AU] [a_A]   [b_A]   [S u + τ_A]
    [M_UA M_UU] [a_U] + [b_U] = [    τ_U  ]      b = h(q, v) − Σ_b J_bᵀ F_b  (bias with drag)

When the drives impose ``a_A`` (a stiff speed-controlled drive, the usual industrial case and
the input of most anti-sway papers), the ``U`` rows alone give the rope's motion

    a_U = M_UU⁻¹ (τ_U(v) − b_U − M_UA a_A)

and the ``A`` rows give the motor force that realises it (which the drive supplies, so the
actuated joints' friction drops out). ``M`` is ``pin.crba``; ``b`` is ``pin.rnea(q, v, 0, f_ext)``
with the drag as external forces; ``τ_U`` is the rope joints' pivot damping. This is the
nonlinear reference the acceleration-input linearisation (:mod:`crane_pin.analysis.linearize`) is
checked against.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.wind.base import WindField


class DrivenDynamics:
    """``ẋ = f(t, x, a_A)`` with the actuated joints' accelerations as inputs.

    Parameters
    ----------
    dynamics : CraneDynamics
        The force-driven dynamics (friction, drag, air density) this partitions.
    """

    def __init__(self, dynamics: CraneDynamics) -> None:
        self.dynamics = dynamics
        self.crane = dynamics.crane
        self.model = dynamics.model
        self.data = self.model.createData()
        self.actuated = dynamics.actuated
        self.free = np.setdiff1d(np.arange(self.model.nv), self.actuated)
        self.nu = len(self.actuated)

    def _bias(self, q: np.ndarray, v: np.ndarray,
              wind: WindField | np.ndarray | None, t: float) -> np.ndarray:
        """``h(q, v) − Σ J_bᵀ F_b`` [N or N·m]: ``pin.rnea`` at zero acceleration with drag."""
        zero = np.zeros(self.model.nv)
        drag = self.dynamics.drag
        if len(drag) == 0:
            return pin.rnea(self.model, self.data, q, v, zero)
        pin.forwardKinematics(self.model, self.data, q, v)
        kin = drag.kinematics(self.data)
        w = self.dynamics.wind_at_bodies(wind, t, kin[1])
        fext, _ = drag.external_forces(self.data, w, kin)
        return pin.rnea(self.model, self.data, q, v, zero, fext)

    def _solve(self, q: np.ndarray, v: np.ndarray, a_act: np.ndarray,
               wind: WindField | np.ndarray | None, t: float,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Accelerations, mass matrix and bias at ``(q, v)`` for prescribed ``a_A``."""
        mass = pin.crba(self.model, self.data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle
        bias = self._bias(q, v, wind, t)
        rhs = self.dynamics.friction.torque(v) - bias
        A, U = self.actuated, self.free
        a = np.zeros(self.model.nv)
        a[A] = np.asarray(a_act, dtype=float)
        a[U] = np.linalg.solve(mass[np.ix_(U, U)], rhs[U] - mass[np.ix_(U, A)] @ a[A])
        return a, mass, bias

    def acceleration(self, q: np.ndarray, v: np.ndarray, a_act: np.ndarray,
                     wind: WindField | np.ndarray | None = None, t: float = 0.0) -> np.ndarray:
        """All joint accelerations ``[a_A; a_U]`` for prescribed ``a_A`` [m/s²]."""
        return self._solve(q, v, a_act, wind, t)[0]

    def rhs(self, t: float, x: np.ndarray, a_act: np.ndarray,
            wind: WindField | np.ndarray | None = None) -> np.ndarray:
        """State derivative ``ẋ = [v; a]``."""
        nq = self.model.nq
        q, v = x[:nq], x[nq:]
        return np.concatenate([v, self.acceleration(q, v, a_act, wind, t)])

    def __repr__(self) -> str:
        return f"DrivenDynamics({self.crane.name!r}, driven={list(self.crane.actuators)})"
