"""LQR anti-sway baseline from the linear crane model, its closed loop and its stability margins.

``u = u₀ − K (x − x_ref)`` minimises ``∫ (δxᵀ Q δx + δuᵀ R δu) dt`` (``control.lqr``; ``dlqr`` for a
discrete model). Default weights follow Bryson's rule, ``Q = Cᵀ diag(1/y_max²) C + …``,
``R = diag(1/u_max²)``:

- hook position error ``hook_x``, ``hook_y`` (and ``hook_z`` with a hoist) at most
  ``position_scale`` [m] (default a tenth of the rope length),
- sway ``sway_x``, ``sway_y`` at most ``sway_scale`` [rad] (default 0.05 rad ≈ 3°),
- actuated joint speeds at most their URDF speed limits,
- inputs at most the motor force limits (force input) or ``F_max/m_driven`` (acceleration input,
  ``m_driven`` the mass the axis carries),

plus ``10⁻⁶·max diag(Q)`` on every state so internal rope modes stay detectable.

**Margins.** The loop is broken at one actuator input (the trolley by default) with the other
loops closed: ``L(s) = K_i (sI − A + B_{−i} K_{−i})⁻¹ B_i``, so the closed loop is ``1 + L``.
Gain and phase margins come from ``control.stability_margins`` on the frequency response of
``L`` on a dense grid (an FRD, robust for high-order chains where a polynomial transfer function
is ill-conditioned). With diagonal ``R`` LQR guarantees a phase margin ≥ 60° and an upward gain
margin of ∞ per channel (Safonov & Athans 1977).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from crane_pin.analysis.linearize import WIND_INPUTS
from crane_pin.exceptions import AnalysisError
from crane_pin.model.crane import Crane


@dataclass(frozen=True)
class LQRDesign:
    """An LQR gain and the model it was designed on.

    Attributes
    ----------
    K : numpy.ndarray
        State feedback gain (n_actuators, n_states): ``δu = −K δx``.
    Q, R : numpy.ndarray
        Weights used.
    S : numpy.ndarray
        Riccati solution.
    poles : numpy.ndarray
        Closed-loop poles ``eig(A − B K)``.
    sys : control.StateSpace
        The open-loop model (with wind inputs).
    inputs : tuple of str
        Actuator input names, the rows of ``K``.
    input_joints : tuple of str or None
        The joint each input drives (its position state), from the crane's roles; ``None`` when
        designed without a crane.
    """

    K: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    S: np.ndarray
    poles: np.ndarray
    sys: ct.StateSpace
    inputs: tuple[str, ...]
    input_joints: tuple[str, ...] | None = None

    @property
    def input_indices(self) -> list[int]:
        return [self.sys.input_labels.index(n) for n in self.inputs]

    def __repr__(self) -> str:
        slowest = min(abs(p.real) for p in self.poles)
        return (f"LQRDesign({self.sys.name}, inputs={list(self.inputs)}, "
                f"slowest closed-loop decay={slowest:.3g} 1/s)")


def actuator_inputs(sys: ct.StateSpace) -> list[str]:
    """Input names of ``sys`` that are not wind inputs."""
    return [n for n in sys.input_labels if n not in WIND_INPUTS]


def default_weights(sys: ct.StateSpace, crane: Crane, position_scale: float | None = None,
                    sway_scale: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Bryson-rule ``(Q, R)`` for a crane model (module docstring)."""
    if position_scale is None:
        position_scale = 0.1 * crane.rope_length(crane.q0)
    if not (position_scale > 0 and sway_scale > 0):
        raise AnalysisError(f"LQR scales must be > 0, got position_scale={position_scale!r}, "
                            f"sway_scale={sway_scale!r}")
    scale = {"hook_x": position_scale, "hook_y": position_scale, "sway_x": sway_scale,
             "sway_y": sway_scale}
    if "hoist" in crane.actuators:
        scale["hook_z"] = position_scale
    C = np.asarray(sys.C)
    n = sys.nstates
    Q = np.zeros((n, n))
    for name, y_max in scale.items():
        if name in sys.output_labels:
            row = C[sys.output_labels.index(name)]
            Q += np.outer(row, row) / y_max**2
    for role in crane.actuators:
        joint = crane.model.names[crane.roles.joints[role]]
        k = sys.state_labels.index(joint + "_dot")
        Q[k, k] += 1.0 / crane.model.velocityLimit[crane.v_index(joint)] ** 2
    Q += 1e-6 * np.max(np.diag(Q)) * np.eye(n)
    limits = []
    for name, role, f_max in zip(actuator_inputs(sys), crane.actuators, crane.force_limits):
        if name.startswith("a_"):
            limits.append(f_max / crane.mass_below(crane.roles.joints[role]))
        else:
            limits.append(f_max)
    return Q, np.diag(1.0 / np.array(limits) ** 2)


def design_lqr(sys: ct.StateSpace, Q: np.ndarray | None = None, R: np.ndarray | None = None,
               crane: Crane | None = None, position_scale: float | None = None,
               sway_scale: float = 0.05) -> LQRDesign:
    """LQR gain for the actuator inputs of a crane model (``lqr``, or ``dlqr`` if discrete).

    Parameters
    ----------
    sys : control.StateSpace
        From :func:`crane_pin.analysis.linearize` (or its :func:`discretize` d version).
    Q, R : numpy.ndarray, optional
        Weights; the defaults (:func:`default_weights`) need ``crane``.
    crane : Crane, optional
        For the default weights' limits and scales.
    position_scale, sway_scale : float
        Bryson scales of the default ``Q`` [m], [rad].

    Raises
    ------
    AnalysisError
        If defaults are needed without ``crane``, a weight has the wrong shape, or the Riccati
        equation has no stabilising solution.
    """
    names = actuator_inputs(sys)
    if Q is None or R is None:
        if crane is None:
            raise AnalysisError("design_lqr: default Q/R need crane= (force limits, rope length)")
        Q0, R0 = default_weights(sys, crane, position_scale, sway_scale)
        Q = Q0 if Q is None else Q
        R = R0 if R is None else R
    Q, R = np.atleast_2d(np.asarray(Q, dtype=float)), np.atleast_2d(np.asarray(R, dtype=float))
    if Q.shape != (sys.nstates, sys.nstates) or R.shape != (len(names), len(names)):
        raise AnalysisError(f"design_lqr: Q must be {sys.nstates}x{sys.nstates} and R "
                            f"{len(names)}x{len(names)}, got {Q.shape} and {R.shape}")
    idx = [sys.input_labels.index(n) for n in names]
    B = np.asarray(sys.B)[:, idx]
    solve = ct.dlqr if sys.isdtime(strict=True) else ct.lqr
    try:
        K, S, E = solve(np.asarray(sys.A), B, Q, R)
    except (ValueError, np.linalg.LinAlgError, ct.ControlArgument) as exc:
        raise AnalysisError(f"design_lqr on {sys.name}: no stabilising solution ({exc})") \
            from exc
    joints = None if crane is None else tuple(_joint_of_input(crane, n) for n in names)
    return LQRDesign(K=np.asarray(K), Q=Q, R=R, S=np.asarray(S), poles=np.asarray(E), sys=sys,
                     inputs=tuple(names), input_joints=joints)


def _joint_of_input(crane: Crane, name: str) -> str:
    """The joint an actuator input ``F_<role>`` / ``a_<role>`` drives, from the crane's roles."""
    role = name.split("_", 1)[1]
    if role not in crane.roles.joints:
        raise AnalysisError(f"input '{name}': crane '{crane.name}' has no actuator role "
                            f"'{role}' (roles: {', '.join(crane.actuators)})")
    return crane.model.names[crane.roles.joints[role]]


def closed_loop(design: LQRDesign, crane: Crane | None = None) -> ct.StateSpace:
    """Closed loop ``ẋ = (A − B K) x + B K E r + B_w w`` with references of the actuated joints.

    Inputs are ``r_<role>`` (set point of each actuated joint's position [m], which in
    steady state the hook follows) and the wind inputs; outputs are those of the model. The
    joints come from the crane's roles: ``design.input_joints``, or ``crane`` for a design made
    without one.
    """
    sys = design.sys
    if design.input_joints is not None:
        joints = design.input_joints
    elif crane is not None:
        joints = tuple(_joint_of_input(crane, n) for n in design.inputs)
    else:
        raise AnalysisError("closed_loop: the design has no crane roles; pass crane= (or design "
                            "with design_lqr(..., crane=...))")
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    Bu = B[:, design.input_indices]
    wind = [i for i, n in enumerate(sys.input_labels) if n in WIND_INPUTS]
    E = np.zeros((sys.nstates, len(design.inputs)))
    refs = []
    for k, (name, joint) in enumerate(zip(design.inputs, joints)):
        if joint not in sys.state_labels:
            raise AnalysisError(f"no state '{joint}' for input '{name}' in {sys.name}")
        E[sys.state_labels.index(joint), k] = 1.0
        refs.append("r_" + name.split("_", 1)[1])
    Acl = A - Bu @ design.K
    Bcl = np.hstack([Bu @ design.K @ E, B[:, wind]])
    return ct.ss(Acl, Bcl, sys.C, np.zeros((sys.noutputs, Bcl.shape[1])), sys.dt,
                 states=sys.state_labels, inputs=refs + [sys.input_labels[i] for i in wind],
                 outputs=sys.output_labels, name=f"{sys.name}_lqr")


def loop_transfer(design: LQRDesign, at: str | None = None) -> ct.StateSpace:
    """``L(s) = K_i (sI − A + B_{−i} K_{−i})⁻¹ B_i``: the loop broken at input ``at``.

    ``at`` is an actuator input name (default the trolley's, else the first actuator).
    """
    names = list(design.inputs)
    if at is None:
        at = next((n for n in names if n.endswith("_trolley")), names[0])
    if at not in names:
        raise AnalysisError(f"cannot break the loop at '{at}'; actuator inputs: "
                            f"{', '.join(names)}")
    i = names.index(at)
    sys = design.sys
    Bu = np.asarray(sys.B)[:, design.input_indices]
    others = [k for k in range(len(names)) if k != i]
    A = np.asarray(sys.A) - Bu[:, others] @ design.K[others]
    return ct.ss(A, Bu[:, [i]], design.K[[i]], np.zeros((1, 1)), sys.dt, inputs=[at],
                 outputs=["K" + at[1:]], name=f"L_{at}")


@dataclass(frozen=True)
class Margins:
    """Classical stability margins of a loop ``L`` (closed loop ``1 + L``).

    Attributes
    ----------
    gain_margin_db : float
        ``20 log10 gm`` [dB] (``inf`` if the phase never crosses −180°; negative means the loop
        tolerates a gain *reduction* of that much).
    phase_margin_deg : float
        [deg] (``inf`` if ``|L|`` never crosses 1).
    phase_crossover_rad_s, gain_crossover_rad_s : float
        Frequencies where they are read [rad/s] (``nan`` if none).
    """

    gain_margin_db: float
    phase_margin_deg: float
    phase_crossover_rad_s: float
    gain_crossover_rad_s: float


def frequency_response(sys: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """``G(jω)`` (or ``G(e^{jω dt})``) of a SISO model on ``omega`` [rad/s], batched in numpy.

    One stacked linear solve instead of python-control's point-by-point loop (20× faster for a
    36-state chain).
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    points = np.exp(1j * omega * sys.dt) if sys.isdtime(strict=True) else 1j * omega
    n = A.shape[0]
    pencil = points[:, None, None] * np.eye(n) - A
    x = np.linalg.solve(pencil, np.broadcast_to(B.astype(complex), (len(omega), n, 1)))
    return (C @ x)[:, 0, 0] + D[0, 0]


def margins(loop: ct.StateSpace, omega: np.ndarray | None = None) -> Margins:
    """Gain and phase margins of ``loop`` from its frequency response on ``omega`` [rad/s].

    The default grid spans 1/100 of the slowest to 100× the fastest nonzero pole, 3000 points
    (``stability_margins`` interpolates the crossings between them).
    """
    if omega is None:
        radii = np.abs(loop.poles())
        radii = radii[radii > 1e-9] if np.any(radii > 1e-9) else np.array([1.0])
        omega = np.logspace(np.log10(radii.min() / 100), np.log10(radii.max() * 100), 3000)
        if loop.isdtime(strict=True):
            omega = omega[omega < math.pi / loop.dt]
    response = ct.frd(frequency_response(loop, omega), omega)
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(response)
    gm_db = 20 * math.log10(gm) if np.isfinite(gm) and gm > 0 else math.inf
    return Margins(gain_margin_db=gm_db, phase_margin_deg=float(pm),
                   phase_crossover_rad_s=float(wpc), gain_crossover_rad_s=float(wgc))
