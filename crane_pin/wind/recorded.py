"""A recorded wind series read from CSV and interpolated in time (C2 cubic spline, or linearly).

File format (comma-separated, ``#`` comment lines and blank lines ignored, extra columns ignored):
a header line naming either ``t, speed, direction`` or ``t, wind_x, wind_y``, then one sample per
line. Column names may carry a unit in brackets or parentheses, e.g. ``t [s], speed [km/h],
direction [deg]``; without a unit SI is assumed (s, m/s, deg). Accepted units: time ``s``, ``ms``,
``min``; speed ``m/s``, ``km/h``, ``kn`` (knot), ``mph``; direction ``deg``, ``rad``. ``direction``
is where the wind blows *towards*, from +x (rails) towards +y (bridge), like everywhere in
:mod:`crane_pin.wind` (not the meteorological "from north" convention).

Validation: strictly increasing time, finite values, speed >= 0, every needed column present
(once), every row as wide as the header, at most 200 MB.
Errors name the file and the line. Beyond the record the first/last sample is held
(``extend="hold"``) or the record is repeated with period ``t_last − t_first`` (``"repeat"``).
Speed/direction records are converted to ``(w_x, w_y)`` once, so interpolation never wraps angles.

Between samples the record is the interpolating cubic spline through them (``interp="cubic"``,
the default; not-a-knot ends, periodic when a repeated record ends where it starts): C2, so the
simulator's error-controlled integrator meets no kink at every sample, as it did with linear
interpolation (``interp="linear"``), where each sample cost rejected steps and the error estimate
failed there (a 60 s run of the shipyard gantry in the 10 Hz gust record of
:func:`crane_pin.studies.forecast.gust_record`: 204 rejected steps of 965 and the hook 0.47 mm
off a tight run at the default tolerances, against the 0.1 mm the defaults keep elsewhere). A
spline through noisy samples overshoots them a little between samples, as any C2 interpolant
does; ``interp="linear"`` keeps the record's values within each sample pair.

In space the record is taken as measured at the field's ``reference_point`` (default the origin,
above which a shipped crane's hook starts) and travels as frozen turbulence with its time-mean
velocity :meth:`RecordedWind.mean_velocity`: ``w(t, p) = w_rec(t − (p − p_ref)·e / U)``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind.base import UniformWind, check_number

_ALIASES = {
    "t": "t",
    "time": "t",
    "speed": "speed",
    "wind_speed": "speed",
    "direction": "direction",
    "dir": "direction",
    "wind_direction": "direction",
    "wind_x": "wind_x",
    "wx": "wind_x",
    "wind_y": "wind_y",
    "wy": "wind_y",
}
_UNITS = {
    "t": {"s": 1.0, "ms": 1e-3, "min": 60.0},
    "speed": {
        "m/s": 1.0,
        "km/h": 1 / 3.6,
        "kn": 1852.0 / 3600.0,
        "kt": 1852.0 / 3600.0,
        "mph": 0.44704,
    },
    "direction": {"deg": 1.0, "rad": 180.0 / math.pi},
}
_UNITS["wind_x"] = _UNITS["wind_y"] = _UNITS["speed"]
_HEADER = re.compile(r"^\s*([A-Za-z_]+)\s*(?:[\[(]\s*([^\])]*?)\s*[\])])?\s*$")
EXTEND_MODES = ("hold", "repeat")
INTERPOLATIONS = ("cubic", "linear")


#: Largest wind file read [bytes] (a year of 1 Hz samples is ~15 MB).
MAX_FILE_BYTES = 200 * 10**6


def _quote(text: str, limit: int = 40) -> str:
    """A foreign file's text quoted in a message: at most ``limit`` characters."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + "…"


def _parse_header(fields: list[str], where: str) -> dict[str, tuple[int, float]]:
    """Map canonical column name -> (index, factor to SI)."""
    columns: dict[str, tuple[int, float]] = {}
    for i, raw in enumerate(fields):
        m = _HEADER.match(raw)
        name = _ALIASES.get(m.group(1).lower()) if m else None
        if name is None:
            continue  # extra columns (gusts, temperature, ...) are allowed and ignored
        unit = (m.group(2) or "").lower().replace(" ", "")
        units = _UNITS[name]
        if unit and unit not in units:
            raise WindSpecError(
                f"{where}: column {raw.strip()!r} has unknown unit {unit!r}; "
                f"expected one of {sorted(units)}"
            )
        if name in columns:
            raise WindSpecError(f"{where}: column {name!r} appears twice in the header")
        columns[name] = (i, units[unit] if unit else 1.0)
    for needed in (("t", "speed", "direction"), ("t", "wind_x", "wind_y")):
        if all(c in columns for c in needed):
            return {c: columns[c] for c in needed}
    raise WindSpecError(
        f"{where}: missing column(s); the header {_quote(','.join(f.strip() for f in fields))}"
        " must "
        f"name 't, speed, direction' or 't, wind_x, wind_y'"
    )


class RecordedWind(UniformWind):
    """Wind from recorded samples ``(t_i, w_i)``, interpolated by a C2 cubic spline (or
    linearly).

    Parameters
    ----------
    times : array (n,)
        Strictly increasing sample times [s].
    wind_xy : array (n, 2)
        Wind velocity ``(w_x, w_y)`` [m/s] at the sample times.
    extend : {"hold", "repeat"}
        Behaviour outside ``[t_0, t_{n-1}]``.
    direction_deg : float
        Extra rotation of the whole record [deg, +x towards +y] (0 = as recorded).
    source : str
        Name used in messages and ``repr`` (the file path for :meth:`from_csv`).
    interp : {"cubic", "linear"}
        Between samples: the interpolating cubic spline (C2; see the module docstring) or
        straight lines.
    """

    def __init__(
        self,
        times: np.ndarray,
        wind_xy: np.ndarray,
        *,
        extend: str = "hold",
        direction_deg: float = 0.0,
        source: str = "<array>",
        interp: str = "cubic",
    ) -> None:
        times = np.asarray(times, dtype=float)
        wind_xy = np.asarray(wind_xy, dtype=float)
        if times.ndim != 1 or times.size == 0 or wind_xy.shape != (times.size, 2):
            raise WindSpecError(
                f"{source}: need n >= 1 times and an (n, 2) wind array, got shapes "
                f"{times.shape} and {wind_xy.shape}"
            )
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(wind_xy))):
            raise WindSpecError(f"{source}: times and wind values must be finite")
        bad = np.flatnonzero(np.diff(times) <= 0.0)
        if bad.size:
            raise WindSpecError(
                f"{source}: time must increase strictly; sample {bad[0] + 1} at "
                f"t={times[bad[0] + 1]} s follows t={times[bad[0]]} s"
            )
        if extend not in EXTEND_MODES:
            raise WindSpecError(f"{source}: extend must be one of {EXTEND_MODES}, got {extend!r}")
        if interp not in INTERPOLATIONS:
            raise WindSpecError(f"{source}: interp must be one of {INTERPOLATIONS}, got "
                                f"{interp!r}")
        rad = math.radians(check_number("record rotation [deg]", direction_deg))
        c, s = math.cos(rad), math.sin(rad)
        self.times = times
        self.wind_xy = wind_xy @ np.array([[c, s], [-s, c]])
        # contiguous copies: np.interp would copy a strided column on every call
        self._wx = np.ascontiguousarray(self.wind_xy[:, 0])
        self._wy = np.ascontiguousarray(self.wind_xy[:, 1])
        if times.size == 1:
            self._mean = self.wind_xy[0].copy()
        else:
            half_steps = 0.5 * np.diff(times)[:, None]
            self._mean = (half_steps * (self.wind_xy[1:] + self.wind_xy[:-1])).sum(axis=0) / (
                times[-1] - times[0]
            )
        self.extend = extend
        self.interp = interp
        self.direction_deg = float(direction_deg)
        self.source = source
        #: (n − 1, 4, 2) coefficients of the spline on each sample interval, highest power first
        #: (``None``: linear, or fewer than three samples, where the spline is the line)
        self._cubic = self._spline() if interp == "cubic" and times.size > 2 else None
        self._inner = times[1:-1].copy()

    def _spline(self) -> np.ndarray:
        """The spline's piecewise coefficients (scipy's ``CubicSpline``, imported here: only a
        record needs it, and it costs the start-up of every other run ~0.1 s)."""
        from scipy.interpolate import CubicSpline

        closed = self.extend == "repeat" and np.allclose(self.wind_xy[0], self.wind_xy[-1],
                                                         rtol=0.0, atol=1e-12)
        values = self.wind_xy.copy()
        if closed:
            values[-1] = values[0]  # periodic: scipy wants the ends equal exactly
        spline = CubicSpline(self.times, values, bc_type="periodic" if closed else "not-a-knot")
        return np.ascontiguousarray(spline.c.transpose(1, 0, 2))

    @classmethod
    def from_csv(
        cls, path: str | Path, *, extend: str = "hold", direction_deg: float = 0.0,
        interp: str = "cubic",
    ) -> RecordedWind:
        """Read and validate a wind CSV file (format in the module docstring)."""
        path = Path(path)
        if path.exists() and not path.is_file():
            raise WindSpecError(f"wind file {str(path)!r} is not a regular file")
        if path.is_file() and path.stat().st_size > MAX_FILE_BYTES:
            raise WindSpecError(f"wind file {str(path)!r} has {path.stat().st_size / 1e6:.0f} MB;"
                                f" wind records are read whole, at most {MAX_FILE_BYTES // 10**6}"
                                " MB")
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except OSError as err:
            raise WindSpecError(f"cannot read wind file {str(path)!r}: {err.strerror}") from None
        except UnicodeDecodeError:
            raise WindSpecError(f"wind file {str(path)!r} is not UTF-8 text") from None
        columns = None
        rows: list[tuple[float, float, float]] = []
        previous_t = -math.inf
        for number, line in enumerate(lines, start=1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            fields = text.split(",")
            where = f"{path} line {number}"
            if columns is None:
                columns = _parse_header(fields, where)
                width = len(fields)
                continue
            if len(fields) > width:
                raise WindSpecError(f"{where}: {len(fields)} values, the header has only {width}"
                                    " columns")
            values = []
            for name, (index, factor) in columns.items():
                if index >= len(fields):
                    raise WindSpecError(f"{where}: missing value for column {name!r}: {text!r}")
                try:
                    value = float(fields[index])
                except ValueError:
                    raise WindSpecError(
                        f"{where}: column {name!r} value {fields[index].strip()!r} is not a number"
                    ) from None
                if not math.isfinite(value):
                    raise WindSpecError(
                        f"{where}: column {name!r} value {fields[index].strip()!r} is not finite"
                    )
                values.append(value * factor)
            if values[0] <= previous_t:
                raise WindSpecError(
                    f"{where}: time {values[0]:g} s does not increase (previous sample at "
                    f"{previous_t:g} s); time must be strictly increasing"
                )
            if "speed" in columns and values[1] < 0.0:
                raise WindSpecError(f"{where}: speed {values[1]:g} m/s is negative")
            previous_t = values[0]
            rows.append(tuple(values))
        if columns is None:
            raise WindSpecError(f"wind file {str(path)!r} has no header line")
        if not rows:
            raise WindSpecError(f"wind file {str(path)!r} has a header but no data lines")
        data = np.array(rows)
        if "speed" in columns:
            rad = np.radians(data[:, 2])
            wind_xy = data[:, 1:2] * np.column_stack([np.cos(rad), np.sin(rad)])
        else:
            wind_xy = data[:, 1:3]
        return cls(
            data[:, 0], wind_xy, extend=extend, direction_deg=direction_deg, source=str(path),
            interp=interp,
        )

    def mean_velocity(self) -> np.ndarray:
        """Time average of the record [m/s] (trapezoidal; the one sample if there is one): the
        record travels with it, taken as measured at :attr:`reference_point`."""
        return self._mean.copy()

    def series(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.extend == "repeat" and self.times.size > 1:
            span = self.times[-1] - self.times[0]
            t = self.times[0] + np.mod(t - self.times[0], span)
        if self._cubic is None:
            return np.column_stack(
                [np.interp(t, self.times, self._wx), np.interp(t, self.times, self._wy)]
            )
        # held beyond the record (a repeated one was wrapped into it above); few numpy calls,
        # as the simulator calls this at every step
        t = np.minimum(np.maximum(np.atleast_1d(t), self.times[0]), self.times[-1])
        i = np.searchsorted(self._inner, t, side="right")  # the sample interval, 0 … n − 2
        d = (t - self.times[i])[:, None]
        c = self._cubic[i]
        return ((c[:, 0] * d + c[:, 1]) * d + c[:, 2]) * d + c[:, 3]

    def __repr__(self) -> str:
        return (
            f"RecordedWind({self.source!r}, {self.times.size} samples, "
            f"t={self.times[0]:g}..{self.times[-1]:g} s, extend={self.extend!r}, "
            f"interp={self.interp!r})"
        )
