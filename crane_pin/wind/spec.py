"""The ``--wind SPEC`` mini-language: :func:`parse_wind_spec` and its help text.

A spec is one or more terms joined by ``,`` whose velocities are summed. A term is
``KIND:ARG...:KEY=VALUE...[:profile=PROFILE][@DIR]``; see :data:`WIND_SPEC_HELP`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field

from crane_pin.exceptions import WindSpecError
from crane_pin.wind.base import WindField
from crane_pin.wind.composite import CompositeWind
from crane_pin.wind.constant import ConstantWind
from crane_pin.wind.gust import GustWind
from crane_pin.wind.harmonic import HarmonicWind
from crane_pin.wind.profile import LogProfile, PowerLawProfile, ProfiledWind
from crane_pin.wind.recorded import RecordedWind
from crane_pin.wind.turbulence import TurbulentWind

WIND_SPEC_HELP = """\
Wind SPEC: TERM[,TERM...]  (comma-separated terms are summed)
  TERM = KIND:ARG[:ARG...][:KEY=VALUE...][:profile=PROFILE][@DIR]
  @DIR  direction the wind blows towards [deg], from +x (rails) towards +y (bridge);
        default 0; allowed on every term, applies to that term only.
  Units: speeds [m/s], times [s], frequencies [Hz], heights and lengths [m].
  const:SPEED                       steady wind, e.g. const:12@90 (or just 12@90)
  gust:MEAN:AMP[:t0=10][:rise=4][:hold=0][:shape=1-cos|eog]
        discrete gust on MEAN. 1-cos: reaches MEAN+AMP at t0+rise, holds for 'hold' s
        (inf = stays), falls back in 'rise' s. eog: IEC 61400-1 extreme operating gust,
        V_gust=AMP, T=2*rise (default rise=5.25, T=10.5 s), peak MEAN+0.74*AMP at t0+rise.
        e.g. gust:8:+7:t0=20:rise=4
  eog:MEAN:VGUST[:t0=10][:rise=5.25]   short for gust:MEAN:VGUST:shape=eog
  sine:MEAN:AMP:f=F|period=P[:phase=DEG]     MEAN + AMP*sin(2*pi*F*t + phase)
  sine:MEAN:AMP:f=F:f2=F2[:n=8][:seed=0]     band of n tones over [F, F2], random
        phases, same RMS (AMP/sqrt2) as one tone; e.g. sine:5:2:period=8.5
  kaimal|davenport|vonkarman:MEAN[:ti=0.15|sigma=S][:seed=0][:duration=3600][:dt=0.1]
        [:z=10][:L=LU][:lat=0.8][:coh=12][:cohx=4][:h=5]
        turbulence synthesised by FFT from the spectrum; same seed = same series;
        repeats after 'duration'; 'z' [m] sets the IEC length scale (0.7*min(z,60)),
        'L' [m] overrides it; 'lat' = sigma_v/sigma_u of the cross-wind part (0 = none).
        In space: that series at (0,0,z), a field around it with coherence
        exp(-a*f*d/U), a='coh' across the wind, 'cohx' along it (0 = frozen), on a
        lattice of spacing 'h' [m], carried downwind at the mean speed.
        e.g. kaimal:12:ti=0.15:seed=3
  file:PATH[:extend=hold|repeat][:interp=cubic|linear]
        recorded CSV with header 't,speed,direction' or 't,wind_x,wind_y' (units
        optional, e.g. 'speed [km/h]'); @DIR rotates it; held (or repeated) beyond
        the record; between samples a C2 cubic spline (default) or straight lines.
        e.g. file:wind.csv
  PROFILE (must be the last option of its term; the term is read at zref and scaled):
    power[:ALPHA][:zref=10]    w(z) = w(zref)*(z/zref)^ALPHA, ALPHA default 0.14
    log[:z0=0.03][:zref=10]    w(z) = w(zref)*ln(z/z0)/ln(zref/z0)
  Every term travels with the mean wind of the spec (frozen turbulence): a point D m
  upwind of the origin sees it D/U s earlier.
  Examples: kaimal:12:ti=0.15:seed=3:profile=power:0.14@90
            kaimal:10:ti=0.12,gust:0:+7:t0=20:rise=4     const:8@45,sine:0:1:f=0.17"""

#: Largest mean or gust speed a spec may give [m/s].
MAX_WIND_SPEED = 120.0
#: Most samples a synthesised turbulence series may have (8 bytes each, a few arrays of them).
MAX_TURBULENCE_SAMPLES = 2 * 10**7
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _number(text: str) -> float:
    if not _NUMBER.match(text.strip()):
        raise ValueError("expected a finite number")
    return float(text)


def _number_or_inf(text: str) -> float:
    return math.inf if text.strip().lower() in ("inf", "+inf") else _number(text)


def _integer(text: str) -> int:
    if not re.match(r"^[+-]?\d+$", text.strip()):
        raise ValueError("expected an integer")
    return int(text)


def _seed(text: str) -> int:
    seed = _integer(text)
    if seed < 0:
        raise ValueError("a seed must be an integer >= 0")
    return seed


def _speed(text: str) -> float:
    speed = _number(text)
    if abs(speed) > MAX_WIND_SPEED:
        raise ValueError(f"|{speed:g}| m/s exceeds {MAX_WIND_SPEED:g} m/s (the strongest gust "
                         "ever measured at the surface is 113 m/s)")
    return speed


def _word(*choices: str) -> Callable[[str], str]:
    def convert(text: str) -> str:
        if text not in choices:
            raise ValueError(f"expected one of {', '.join(choices)}")
        return text

    return convert


@dataclass(frozen=True)
class _Kind:
    """Positional argument names (the first ``required`` are mandatory) and keyword options."""

    build: Callable[..., WindField]
    positional: tuple[str, ...]
    required: int
    keys: dict[str, Callable[[str], object]] = field(default_factory=dict)
    positional_type: Callable[[str], object] = _speed


_TURBULENCE_KEYS = {
    "ti": _number,
    "sigma": _number,
    "seed": _seed,
    "duration": _number,
    "dt": _number,
    "z": _number,
    "L": _number,
    "lat": _number,
    "coh": _number,
    "cohx": _number,
    "h": _number,
}


def _turbulence(spectrum: str) -> Callable[..., WindField]:
    def build(mean: float, direction_deg: float, **kw: object) -> WindField:
        renamed = {
            "ti": "turbulence_intensity",
            "L": "length_scale",
            "lat": "lateral_ratio",
            "coh": "coherence_decay",
            "cohx": "along_wind_decay",
            "h": "spacing",
        }
        if "ti" in kw and "sigma" in kw:
            raise WindSpecError("give ti= or sigma=, not both (sigma = ti * mean)")
        duration, dt = float(kw.get("duration", 3600.0)), float(kw.get("dt", 0.1))
        samples = duration / dt if dt > 0 else 0.0  # dt <= 0: TurbulentWind names the field
        if samples > MAX_TURBULENCE_SAMPLES:
            raise WindSpecError(f"duration/dt = {samples:.3g} samples; at most "
                                f"{MAX_TURBULENCE_SAMPLES:.0e} (raise dt or shorten duration)")
        kw = {renamed.get(k, k): v for k, v in kw.items()}
        return TurbulentWind(mean, spectrum=spectrum, direction_deg=direction_deg, **kw)

    return build


def _sine(mean: float, amp: float, direction_deg: float, **kw: object) -> WindField:
    if ("f" in kw) == ("period" in kw):
        raise WindSpecError("sine needs exactly one of f=HZ or period=S")
    if "period" in kw:
        period = kw.pop("period")
        if period <= 0.0:
            raise WindSpecError(f"sine period must be > 0 s, got {period}")
        kw["f"] = 1.0 / period
    renamed = {"f": "frequency", "f2": "frequency_hi", "n": "n_components", "phase": "phase_deg"}
    kw = {renamed[k] if k in renamed else k: v for k, v in kw.items()}
    return HarmonicWind(mean, amp, direction_deg=direction_deg, **kw)


def _file(path: str, direction_deg: float, **kw: object) -> WindField:
    return RecordedWind.from_csv(path, direction_deg=direction_deg, **kw)


_GUST_KEYS = {
    "t0": _number,
    "rise": _number,
    "hold": _number_or_inf,
    "shape": _word("1-cos", "eog"),
}

_KINDS: dict[str, _Kind] = {
    "const": _Kind(lambda speed, direction_deg: ConstantWind(speed, direction_deg), ("SPEED",), 1),
    "gust": _Kind(
        lambda mean, amp, direction_deg, **kw: GustWind(
            mean, amp, direction_deg=direction_deg, **kw
        ),
        ("MEAN", "AMP"),
        2,
        _GUST_KEYS,
    ),
    "eog": _Kind(
        lambda mean, amp, direction_deg, **kw: GustWind(
            mean, amp, shape="eog", direction_deg=direction_deg, **kw
        ),
        ("MEAN", "VGUST"),
        2,
        {"t0": _number, "rise": _number},
    ),
    "sine": _Kind(
        _sine,
        ("MEAN", "AMP"),
        2,
        {
            "f": _number,
            "period": _number,
            "f2": _number,
            "n": _integer,
            "seed": _seed,
            "phase": _number,
        },
    ),
    "kaimal": _Kind(_turbulence("kaimal"), ("MEAN",), 1, _TURBULENCE_KEYS),
    "davenport": _Kind(_turbulence("davenport"), ("MEAN",), 1, _TURBULENCE_KEYS),
    "vonkarman": _Kind(_turbulence("vonkarman"), ("MEAN",), 1, _TURBULENCE_KEYS),
    "file": _Kind(_file, ("PATH",), 1, {"extend": _word("hold", "repeat"),
                                         "interp": _word("cubic", "linear")}, str),
}
_ALIASES = {
    "constant": "const",
    "von_karman": "vonkarman",
    "karman": "vonkarman",
    "harmonic": "sine",
    "csv": "file",
}
_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)=(.*)$")


class _TermParser:
    """Parses one term of ``spec``; every error names the spec and the offending token."""

    def __init__(self, spec: str) -> None:
        self.spec = spec

    def fail(self, token: str, why: str) -> WindSpecError:
        return WindSpecError(f"wind spec {self.spec!r}: bad token {token!r}: {why}")

    def convert(self, token: str, text: str, converter: Callable[[str], object]) -> object:
        try:
            return converter(text)
        except ValueError as err:
            raise self.fail(token, str(err)) from None

    def direction(self, term: str) -> tuple[str, float]:
        body, at, text = term.rpartition("@")
        if not at:
            return term, 0.0
        return body, float(self.convert("@" + text, text, _number))

    def profile(self, tokens: list[str]) -> PowerLawProfile | LogProfile:
        """``tokens`` = ["profile=KIND", args...]."""
        head = tokens[0]
        kind = head.split("=", 1)[1].strip().lower()
        if kind == "power":
            positional, keys, cls = ("alpha",), {"alpha": "alpha", "zref": "z_ref"}, PowerLawProfile
        elif kind == "log":
            positional, keys, cls = ("z0",), {"z0": "z0", "zref": "z_ref"}, LogProfile
        else:
            raise self.fail(head, "unknown profile; expected profile=power or profile=log")
        kw: dict[str, float] = {}
        n_positional = 0
        for token in tokens[1:]:
            m = _KEY.match(token)
            if m:
                if m.group(1) not in keys:
                    raise self.fail(token, f"unknown {kind} profile key; allowed: {sorted(keys)}")
                name, text = keys[m.group(1)], m.group(2)
            else:
                if n_positional >= len(positional):
                    raise self.fail(token, f"too many arguments for profile={kind}")
                name, text = positional[n_positional], token
                n_positional += 1
            kw[name] = float(self.convert(token, text, _number))
        try:
            return cls(**kw)
        except WindSpecError as err:
            raise self.fail(head, str(err)) from None

    def term(self, term: str) -> WindField:
        body, direction = self.direction(term.strip())
        if _NUMBER.match(body.strip()):  # a bare SPEED[@DIR] is short for const:SPEED[@DIR]
            body = "const:" + body
        tokens = [t.strip() for t in body.split(":")]
        name = tokens[0].lower()
        name = _ALIASES.get(name, name)
        if name not in _KINDS:
            raise self.fail(tokens[0], f"unknown wind kind; expected one of {', '.join(_KINDS)}")
        kind = _KINDS[name]
        rest = tokens[1:]
        profile = None
        starts = [i for i, t in enumerate(rest) if t.lower().startswith("profile=")]
        if starts:
            profile = self.profile(rest[starts[0] :])
            rest = rest[: starts[0]]
        if name == "file":
            # a path may itself contain ':' (C:\...): it runs up to the first KEY=VALUE token
            n_path = next((i for i, t in enumerate(rest) if _KEY.match(t)), len(rest))
            positional, options = [":".join(rest[:n_path])] if n_path else [], rest[n_path:]
        else:
            positional = [t for t in rest if not _KEY.match(t)]
            options = [t for t in rest if _KEY.match(t)]
        if len(positional) > len(kind.positional):
            raise self.fail(positional[len(kind.positional)], f"too many arguments for {name}")
        args: list[object] = []
        for token in positional:
            if not token:
                raise self.fail(token, "empty argument")
            args.append(self.convert(token, token, kind.positional_type))
        kw: dict[str, object] = {}
        for token in options:
            key, text = _KEY.match(token).groups()
            if key not in kind.keys:
                allowed = ", ".join(kind.keys) or "none"
                raise self.fail(token, f"unknown key for {name} (allowed: {allowed})")
            kw[key] = self.convert(token, text, kind.keys[key])
        if len(args) < kind.required:
            missing = ":".join(kind.positional[len(args) : kind.required])
            raise self.fail(term.strip(), f"{name} needs {missing}")
        try:
            field_ = kind.build(*args, direction_deg=direction, **kw)
        except WindSpecError as err:
            raise WindSpecError(f"wind spec {self.spec!r}: term {term.strip()!r}: {err}") from None
        return field_ if profile is None else ProfiledWind(field_, profile)


def parse_wind_spec(spec: str) -> WindField:
    """Build the wind field described by ``spec`` (grammar in :data:`WIND_SPEC_HELP`).

    Raises
    ------
    WindSpecError
        Unknown kind, key or profile, a malformed value or an invalid file; the message names the
        spec and the bad token (or the file and line).
    """
    if not isinstance(spec, str) or not spec.strip():
        raise WindSpecError(f"wind spec {spec!r} is empty; e.g. const:12@90")
    parser = _TermParser(spec)
    terms = spec.split(",")
    for term in terms:
        if not term.strip():
            raise parser.fail(term, "empty term (stray ',')")
    fields = [parser.term(term) for term in terms]
    return fields[0] if len(fields) == 1 else CompositeWind(fields)
