"""Frequency- and time-domain figures of an :class:`AnalysisReport`, as PNG (matplotlib Agg).

- ``bode.png``: sway over wind (axes held) and sway over the travel input (python-control
  ``bode_plot``).
- ``nichols.png``: the LQR loop broken at the travel input (``nichols_plot``).
- ``pole_zero.png``: poles and zeros of sway over the travel input, and the LQR closed-loop poles.
- ``step.png``: closed-loop hook response to a unit step of the travel set point, with rise and
  settling times marked.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display; must precede pyplot

import control as ct  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from crane_pin.analysis.lqr import closed_loop, loop_transfer  # noqa: E402
from crane_pin.analysis.report import AnalysisReport  # noqa: E402
from crane_pin.analysis.transfer import channel  # noqa: E402


def _omega(report: AnalysisReport) -> np.ndarray:
    radii = np.abs(report.sys.poles())
    radii = radii[radii > 1e-9] if np.any(radii > 1e-9) else np.array([1.0])
    return np.logspace(np.log10(radii.min() / 30), np.log10(radii.max() * 30), 1500)


def _sway_input(report: AnalysisReport) -> tuple[str, str]:
    role = report.travel_role
    return ("sway_y" if role == "trolley" else "sway_x"), report.loop_input


def bode_figure(report: AnalysisReport, path: Path) -> Path:
    """Bode plot of sway/wind (axes held, when nonzero) and sway/travel input."""
    omega = _omega(report)
    systems, labels = [], []
    for out, inp in (("sway_x", "wind_x"), ("sway_y", "wind_y")):
        g = channel(report.held, out, inp)
        if g.nstates:
            systems.append(g)
            labels.append(f"{out}/{inp} [rad/(m/s)], axes held")
    out, inp = _sway_input(report)
    systems.append(channel(report.sys, out, inp))
    labels.append(f"{out}/{inp}")
    plt.figure(figsize=(8, 6))
    ct.bode_plot(systems, omega, label=labels,
                 title=f"{report.crane.name}: Bode ({report.inputs} input)")
    return _save(path)


def nichols_figure(report: AnalysisReport, path: Path) -> Path:
    """Nichols chart of the LQR loop transfer at the travel input."""
    loop = loop_transfer(report.lqr, report.loop_input)
    plt.figure(figsize=(7, 6))
    ct.nichols_plot(loop, _omega(report), title=f"{report.crane.name}: LQR loop at "
                    f"{report.loop_input} (PM {report.margins.phase_margin_deg:.1f} deg)")
    return _save(path)


def pole_zero_figure(report: AnalysisReport, path: Path) -> Path:
    """Pole-zero map of sway/travel input with the LQR closed-loop poles."""
    out, inp = _sway_input(report)
    open_loop = channel(report.sys, out, inp)
    plt.figure(figsize=(7, 6))
    ct.pole_zero_plot(open_loop, label=f"{out}/{inp} (open loop)",
                      title=f"{report.crane.name}: poles and zeros")
    cl = report.lqr.poles
    plt.gca().plot(cl.real, cl.imag, "s", mfc="none", c="C3", label="LQR closed-loop poles")
    plt.gca().legend()
    return _save(path)


def step_figure(report: AnalysisReport, path: Path) -> Path:
    """Closed-loop hook step response with rise/settling times."""
    out, ref = report.step_channel
    cl = closed_loop(report.lqr)[[out], [ref]]
    resp = ct.step_response(cl)
    info = report.step
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(resp.time, np.squeeze(resp.outputs), label=f"{out} after a 1 m step of {ref}")
    ax.axvline(info["RiseTime"], ls="--", c="C1", label=f"rise {info['RiseTime']:.3g} s")
    ax.axvline(info["SettlingTime"], ls=":", c="C2",
               label=f"settling (2 %) {info['SettlingTime']:.3g} s")
    ax.axhline(info["Peak"], ls="-.", c="C3", lw=0.8,
               label=f"overshoot {info['Overshoot']:.2g} %")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{out} [m]")
    ax.set_title(f"{report.crane.name}: LQR step response ({report.inputs} input)")
    ax.grid(True)
    ax.legend()
    return _save(path)


def write_figures(report: AnalysisReport, directory: str | Path) -> list[Path]:
    """Write ``bode.png``, ``nichols.png``, ``pole_zero.png`` and ``step.png`` to ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    makers = {"bode": bode_figure, "nichols": nichols_figure, "pole_zero": pole_zero_figure,
              "step": step_figure}
    return [make(report, directory / f"{name}.png") for name, make in makers.items()]


def _save(path: Path) -> Path:
    fig = plt.gcf()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
