"""Frequency- and time-domain figures of an :class:`AnalysisReport`, as PNG (matplotlib Agg).

- ``bode.png``: sway over wind (axes held) and sway over the travel input (python-control
  ``bode_plot``).
- ``nichols.png``: the LQR loop broken at the travel input (``nichols_plot``).
- ``pole_zero.png``: poles and zeros of sway over the travel input, and the LQR closed-loop poles.
- ``step.png``: closed-loop hook response to a unit step of the travel set point, with rise and
  settling times marked.

Every axis names its unit in brackets and the legends sit outside the data. ``bode``,
``nichols``, ``pole_zero`` and ``step`` return the pyplot figure (the caller closes it);
``*_figure`` write and close it.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display; must precede pyplot

import control as ct  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from crane_pin.analysis.lqr import closed_loop, loop_transfer  # noqa: E402
from crane_pin.analysis.report import AnalysisReport  # noqa: E402
from crane_pin.analysis.transfer import channel  # noqa: E402

#: A zero farther out than this many times the largest pole radius is round-off [-].
ZERO_AT_INFINITY = 1e6


def _omega(report: AnalysisReport) -> np.ndarray:
    radii = np.abs(report.sys.poles())
    radii = radii[radii > 1e-9] if np.any(radii > 1e-9) else np.array([1.0])
    return np.logspace(np.log10(radii.min() / 30), np.log10(radii.max() * 30), 1500)


def _sway_input(report: AnalysisReport) -> tuple[str, str]:
    role = report.travel_role
    return ("sway_y" if role == "trolley" else "sway_x"), report.loop_input


def signal_unit(name: str) -> str:
    """SI unit of a model input or output by its name: ``sway_*`` [rad], ``hook_*`` and
    ``r_*`` (set points) [m], ``wind_*`` [m/s], ``F_*`` [N], ``a_*`` [m/s²]."""
    for prefix, unit in (("sway_", "rad"), ("hook_", "m"), ("r_", "m"), ("wind_", "m/s"),
                         ("F_", "N"), ("a_", "m/s²")):
        if name.startswith(prefix):
            return unit
    raise ValueError(f"no unit known for signal {name!r}")


def gain_unit(out: str, inp: str) -> str:
    """Unit of the gain ``out/inp``, e.g. ``rad/(m/s)``."""
    den = signal_unit(inp)
    return f"{signal_unit(out)}/({den})" if "/" in den else f"{signal_unit(out)}/{den}"


def _legend_outside(ax) -> None:
    """Legend right of the axes, not over the data (the figure is saved with a tight box)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
              fontsize="small")


def bode_figure(report: AnalysisReport, path: Path) -> Path:
    """Bode plot of sway/wind and sway/travel input, written to ``path``."""
    return _save(bode(report), path)


def bode(report: AnalysisReport) -> Figure:
    """Bode plot of sway/wind (axes held, when nonzero) and sway/travel input."""
    omega = _omega(report)
    systems, labels, units = [], [], []
    for out, inp in (("sway_x", "wind_x"), ("sway_y", "wind_y")):
        g = channel(report.held, out, inp)
        if g.nstates:
            systems.append(g)
            units.append(gain_unit(out, inp))
            labels.append(f"{out}/{inp} [{units[-1]}], axes held")
    out, inp = _sway_input(report)
    systems.append(channel(report.sys, out, inp))
    units.append(gain_unit(out, inp))
    labels.append(f"{out}/{inp} [{units[-1]}]")
    plt.figure(figsize=(10, 6))
    ct.bode_plot(systems, omega, label=labels,
                 title=f"{report.crane.name}: Bode ({report.inputs} input)")
    mag, phase = plt.gcf().axes[:2]
    mag.set_ylabel(f"magnitude [{', '.join(dict.fromkeys(units))}]")
    phase.set_ylabel("phase [deg]")
    phase.set_xlabel("frequency [rad/s]")
    for ax in (mag, phase):
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    _legend_outside(mag)
    return plt.gcf()


def nichols_figure(report: AnalysisReport, path: Path) -> Path:
    """Nichols chart of the LQR loop transfer at the travel input, written to ``path``."""
    return _save(nichols(report), path)


def nichols(report: AnalysisReport) -> Figure:
    """Nichols chart of the LQR loop transfer at the travel input."""
    loop = loop_transfer(report.lqr, report.loop_input)
    plt.figure(figsize=(7, 6))
    ct.nichols_plot(loop, _omega(report), title=f"{report.crane.name}: LQR loop at "
                    f"{report.loop_input} (PM {report.margins.phase_margin_deg:.1f} deg)")
    ax = plt.gca()
    ax.set_xlabel("open-loop phase [deg]")
    ax.set_ylabel("open-loop gain [dB]")  # the loop gain is dimensionless
    return plt.gcf()


def pole_zero_figure(report: AnalysisReport, path: Path) -> Path:
    """Pole-zero map of sway/travel input with the LQR closed-loop poles, written to ``path``."""
    return _save(pole_zero(report), path)


def pole_zero(report: AnalysisReport) -> Figure:
    """Pole-zero map of sway/travel input with the LQR closed-loop poles."""
    out, inp = _sway_input(report)
    open_loop = channel(report.sys, out, inp)
    poles, zeros = open_loop.poles(), open_loop.zeros()
    # Round-off in a numerator coefficient that should be 0 puts a zero near 1e15: it is a
    # zero at infinity, left out (and counted) so that it does not squash the map.
    far = np.abs(zeros) > ZERO_AT_INFINITY * max(float(np.abs(poles).max(initial=0.0)), 1.0)
    fig, ax = plt.subplots(figsize=(8, 6))
    ax.plot(poles.real, poles.imag, "x", c="C0", ms=8, label=f"{out}/{inp} poles (open loop)")
    if np.any(~far):
        ax.plot(zeros[~far].real, zeros[~far].imag, "o", mfc="none", c="C0",
                label=f"{out}/{inp} zeros")
    cl = report.lqr.poles
    ax.plot(cl.real, cl.imag, "s", mfc="none", c="C3", label="LQR closed-loop poles")
    if np.any(far):
        ax.plot([], [], " ", label=f"{int(far.sum())} zero(s) at infinity (round-off) left out")
    ax.axhline(0.0, c="0.7", lw=0.8)
    ax.axvline(0.0, c="0.7", lw=0.8)
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.set_title(f"{report.crane.name}: poles and zeros")
    ax.grid(alpha=0.3)
    _legend_outside(ax)
    return fig


def step_figure(report: AnalysisReport, path: Path) -> Path:
    """Closed-loop hook step response with rise/settling times, written to ``path``."""
    return _save(step(report), path)


def step(report: AnalysisReport) -> Figure:
    """Closed-loop hook step response with rise/settling times."""
    out, ref = report.step_channel
    cl = closed_loop(report.lqr)[[out], [ref]]
    resp = ct.step_response(cl)
    info = report.step
    fig, ax = plt.subplots(figsize=(9, 4.5))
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
    _legend_outside(ax)
    return plt.gcf()


def write_figures(report: AnalysisReport, directory: str | Path) -> list[Path]:
    """Write ``bode.png``, ``nichols.png``, ``pole_zero.png`` and ``step.png`` to ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    makers = {"bode": bode_figure, "nichols": nichols_figure, "pole_zero": pole_zero_figure,
              "step": step_figure}
    return [make(report, directory / f"{name}.png") for name, make in makers.items()]


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # the box takes in the outside legends
    plt.close(fig)
    return path
