"""The linear-analysis report of a crane: what ``crane-pin analyze`` prints.

:func:`analyze` runs the whole chain on the Pinocchio model: equilibrium in the steady wind →
linearisation (with the chosen input) → modes, transfer functions, resonance, DC gains → LQR
baseline, its margins and step response → optional zero-order-hold model.

Conventions of the numbers:

- Modes and LQR use the model with the chosen input; friction is linearised without the Coulomb
  slope (sliding regime, see :func:`crane_pin.analysis.jacobians.dynamics_jacobians`).
- Wind→sway DC gains and the wind resonance are read with the travel axes (and hoist) *held*
  (acceleration input with zero acceleration): with free force input a steady wind pushes the
  whole crane away and no static sway exists. In still air the drag ``½ρC_DA|w|w`` has zero
  slope, so these gains are 0 to first order; the resonance then falls back to the slowest sway
  mode.
- Step response: closed LQR loop, hook position after a unit step of the trolley set point
  (the gantry's if there is no trolley).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np
from numpy.typing import ArrayLike

from crane_pin.analysis.discrete import discretize
from crane_pin.analysis.equilibrium import Equilibrium, equilibrium
from crane_pin.analysis.linearize import linearize
from crane_pin.analysis.lqr import (
    LQRDesign,
    Margins,
    closed_loop,
    design_lqr,
    loop_transfer,
    margins,
)
from crane_pin.analysis.transfer import (
    Mode,
    Resonance,
    dc_gain,
    modes,
    resonance,
    transfer_function,
)
from crane_pin.dynamics.constrained import dynamics_for
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.model.crane import Crane
from crane_pin.wind.constant import ConstantWind


@dataclass
class AnalysisReport:
    """Everything :func:`analyze` found (see the module docstring for conventions).

    Attributes
    ----------
    crane : Crane
    inputs : str
        ``"force"`` or ``"acceleration"``.
    equilibrium : Equilibrium
    sys : control.StateSpace
        Linear model with the chosen input.
    held : control.StateSpace
        Acceleration-input model (axes held when its inputs are 0), for the wind channels.
    modes : list of Mode
        Oscillatory modes of ``sys``.
    dc_gain_sway_per_wind : dict
        ``{"x": ∂sway_x/∂w_x, "y": ∂sway_y/∂w_y}`` [rad/(m/s)], axes held.
    wind_resonance : Resonance or None
        Peak of the sway/wind response (axes held), ``None`` in still air.
    lqr : LQRDesign
    loop_input : str
        Actuator input where the loop is broken for the margins.
    margins : Margins
    step : dict
        ``control.step_info`` of the closed-loop hook response (rise, settling, overshoot…).
    step_channel : tuple of str
        (output, reference input) of the step.
    sys_d : control.StateSpace or None
        Zero-order-hold model if a sample time was given.
    transfer_functions : dict
        Name → TransferFunction of the channels shown.
    """

    crane: Crane
    inputs: str
    equilibrium: Equilibrium
    sys: ct.StateSpace
    held: ct.StateSpace
    modes: list[Mode]
    dc_gain_sway_per_wind: dict[str, float]
    wind_resonance: Resonance | None
    lqr: LQRDesign
    loop_input: str
    margins: Margins
    step: dict[str, float]
    step_channel: tuple[str, str]
    sys_d: ct.StateSpace | None = None
    transfer_functions: dict[str, ct.TransferFunction] = field(default_factory=dict)

    @property
    def travel_role(self) -> str:
        """The axis the sway/input channel and the step use: trolley if present."""
        return "trolley" if "trolley" in self.crane.actuators else self.crane.actuators[0]

    @property
    def resonance_rad_s(self) -> float:
        """The frequency the wind must not excite [rad/s]: the wind-response peak, or the
        slowest sway mode if the wind channel is zero (still air)."""
        if self.wind_resonance is not None:
            return self.wind_resonance.frequency
        return self.modes[0].natural_frequency if self.modes else math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (infinite values become ``None``)."""
        eq = self.equilibrium
        data: dict[str, Any] = {
            "crane": self.crane.name,
            "input": self.inputs,
            "wind_m_s": eq.wind.tolist(),
            "states": list(self.sys.state_labels),
            "inputs": list(self.sys.input_labels),
            "outputs": list(self.sys.output_labels),
            "equilibrium_sway_rad": eq.sway.tolist(),
            "equilibrium_q": eq.q.tolist(),
            "equilibrium_motor_forces_N": dict(zip(eq.actuators, eq.u.tolist())),
            "poles": [[p.real, p.imag] for p in np.sort_complex(self.sys.poles())],
            "natural_frequencies_rad_s": [m.natural_frequency for m in self.modes],
            "periods_s": [m.period for m in self.modes],
            "damping_ratios": [m.damping_ratio for m in self.modes],
            "dc_gain_sway_per_wind": self.dc_gain_sway_per_wind,
            "wind_resonance_rad_s": self.resonance_rad_s,
            "wind_resonance_period_s": 2 * math.pi / self.resonance_rad_s,
            "wind_resonance_gain_rad_per_m_s": (self.wind_resonance.gain
                                                if self.wind_resonance else 0.0),
            "lqr_gain": self.lqr.K.tolist(),
            "lqr_inputs": list(self.lqr.inputs),
            "closed_loop_poles": [[p.real, p.imag] for p in np.sort_complex(self.lqr.poles)],
            "loop_broken_at": self.loop_input,
            "gain_margin_db": self.margins.gain_margin_db,
            "phase_margin_deg": self.margins.phase_margin_deg,
            "gain_crossover_rad_s": self.margins.gain_crossover_rad_s,
            "phase_crossover_rad_s": self.margins.phase_crossover_rad_s,
            "step_response": {"output": self.step_channel[0], "input": self.step_channel[1],
                              "rise_time_s": self.step["RiseTime"],
                              "settling_time_s": self.step["SettlingTime"],
                              "overshoot_percent": self.step["Overshoot"]},
            "transfer_functions": {k: _tf_dict(g) for k, g in self.transfer_functions.items()},
        }
        if self.sys_d is not None:
            data["dt_s"] = self.sys_d.dt
            data["discrete_poles"] = [[z.real, z.imag]
                                      for z in np.sort_complex(self.sys_d.poles())]
        return _finite(data)

    def summary(self) -> str:
        """Readable multi-line summary (round-off below 1e-9 of the largest value shown as 0)."""
        eq = self.equilibrium
        wind = _clean(eq.wind)
        sway = _clean(eq.sway, scale=1.0)
        forces = _clean(eq.u)
        lines = [f"crane {self.crane.name}: linear analysis, {self.inputs} input, wind "
                 f"[{wind[0]:.4g}, {wind[1]:.4g}] m/s",
                 f"  equilibrium sway: x {sway[0]:.5g} rad, y {sway[1]:.5g} rad; motor "
                 "forces " + ", ".join(f"{a} {f:.5g} N" for a, f in zip(eq.actuators, forces)),
                 "  oscillatory modes:"]
        for m in self.modes:
            lines.append(f"    wn {m.natural_frequency:9.5g} rad/s  period {m.period:9.5g} s  "
                         f"zeta {m.damping_ratio:.4g}")
        dc = self.dc_gain_sway_per_wind
        lines += [f"  DC gain sway/wind (axes held): x {dc['x']:.5g}, y {dc['y']:.5g} rad/(m/s)",
                  f"  resonance the wind must not excite: {self.resonance_rad_s:.5g} rad/s "
                  f"(period {2 * math.pi / self.resonance_rad_s:.5g} s)",
                  f"  LQR loop at {self.loop_input}: gain margin "
                  f"{self.margins.gain_margin_db:.4g} dB, phase margin "
                  f"{self.margins.phase_margin_deg:.4g} deg",
                  f"  step {self.step_channel[0]}/{self.step_channel[1]}: rise "
                  f"{self.step['RiseTime']:.4g} s, settling {self.step['SettlingTime']:.4g} s, "
                  f"overshoot {self.step['Overshoot']:.3g} %"]
        if self.sys_d is not None:
            lines.append(f"  discrete model (ZOH, dt = {self.sys_d.dt} s): "
                         f"{self.sys_d.nstates} states, max |z| = "
                         f"{np.max(np.abs(self.sys_d.poles())):.6g}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (f"AnalysisReport({self.crane.name!r}, inputs={self.inputs!r}, "
                f"modes={len(self.modes)}, pm={self.margins.phase_margin_deg:.3g} deg)")


def _clean(values: ArrayLike, scale: float | None = None) -> np.ndarray:
    """``values`` with entries below ``1e-9 · scale`` (default: the largest magnitude) set to
    0, so round-off such as ``cos(90°)·10`` prints as 0 (and never as ``-0``)."""
    arr = np.asarray(values, dtype=float)
    ref = float(np.max(np.abs(arr))) if scale is None and arr.size else (scale or 0.0)
    out = np.where(np.abs(arr) <= 1e-9 * ref, 0.0, arr)
    return out + 0.0  # -0.0 + 0.0 == +0.0


def analyze(crane: Crane, wind: ArrayLike | ConstantWind | None = None, inputs: str = "force",
            dt: float | None = None, dynamics: CraneDynamics | None = None) -> AnalysisReport:
    """Linear analysis of ``crane`` in a steady wind (module docstring).

    Parameters
    ----------
    crane : Crane
    wind : (w_x, w_y), ConstantWind or None
        Steady wind [m/s] of the equilibrium.
    inputs : {"force", "acceleration"}
    dt : float, optional
        Sample time [s] of a zero-order-hold model.
    dynamics : CraneDynamics, optional

    Raises
    ------
    AnalysisError
        From :func:`equilibrium`, :func:`linearize`, :func:`discretize` or :func:`design_lqr`.
    """
    dyn = dynamics or dynamics_for(crane)
    eq = equilibrium(crane, wind, dynamics=dyn)
    sys = linearize(crane, at=eq, inputs=inputs, dynamics=dyn)
    held = sys if inputs == "acceleration" else linearize(crane, at=eq, inputs="acceleration",
                                                           dynamics=dyn)
    sys_d = discretize(sys, dt) if dt is not None else None
    dc = {"x": dc_gain(held, "sway_x", "wind_x"), "y": dc_gain(held, "sway_y", "wind_y")}
    peaks = [r for r in (resonance(held, "sway_x", "wind_x"), resonance(held, "sway_y", "wind_y"))
             if r is not None]
    wind_peak = max(peaks, key=lambda r: r.gain) if peaks else None

    design = design_lqr(sys, crane=crane)
    role = "trolley" if "trolley" in crane.actuators else crane.actuators[0]
    prefix = "F_" if inputs == "force" else "a_"
    loop_input = prefix + role
    loop = loop_transfer(design, loop_input)
    hook_out = "hook_y" if role == "trolley" else "hook_x"
    cl = closed_loop(design)
    step = ct.step_info(cl[[hook_out], ["r_" + role]])
    sway_out = "sway_y" if role == "trolley" else "sway_x"
    tfs = {"sway_x/wind_x (held)": transfer_function(held, "sway_x", "wind_x"),
           "sway_y/wind_y (held)": transfer_function(held, "sway_y", "wind_y"),
           "hook_x/wind_x (held)": transfer_function(held, "hook_x", "wind_x")}
    if sys.nstates <= 12:  # polynomial forms of long chains are too ill-conditioned to print
        tfs[f"{sway_out}/{loop_input}"] = transfer_function(sys, sway_out, loop_input)
    return AnalysisReport(crane=crane, inputs=inputs, equilibrium=eq, sys=sys, held=held,
                          modes=modes(sys, oscillatory_only=True), dc_gain_sway_per_wind=dc,
                          wind_resonance=wind_peak, lqr=design, loop_input=loop_input,
                          margins=margins(loop), step={k: float(v) for k, v in step.items()},
                          step_channel=(hook_out, "r_" + role), sys_d=sys_d,
                          transfer_functions=tfs)


def _tf_dict(g: ct.TransferFunction) -> dict[str, list[float]]:
    return {"num": np.asarray(g.num[0][0], dtype=float).tolist(),
            "den": np.asarray(g.den[0][0], dtype=float).tolist()}


def _finite(value: Any) -> Any:
    """Replace inf/nan by None recursively (JSON has no infinities)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value
