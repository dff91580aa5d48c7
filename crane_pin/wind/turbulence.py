"""Turbulent wind synthesised from a spectrum by the spectral representation method.

docs/physics.md §3.4 (Shinozuka; Branlard 2010): a zero-mean series with one-sided PSD ``S(f)`` is

    u(t) = Σ_{k=1}^{N/2-1} √(2 S(f_k) Δf) cos(2π f_k t + φ_k),   f_k = k Δf,  Δf = 1 / (N Δt),

with independent phases ``φ_k`` uniform on ``[0, 2π)``. It is evaluated with one inverse real FFT
(complex amplitudes ``(N/2) √(2 S Δf) e^{iφ}``), so an hour at 10 Hz takes milliseconds. The series
is periodic with period ``N Δt`` (the ``duration``) and is repeated seamlessly beyond it.

The sample variance is exactly ``Σ S(f_k) Δf``, which misses the spectral content below
``1/duration`` and above the Nyquist frequency (about 1-3 % of σ² for an hour at 10 Hz). By default
the amplitudes are scaled so that the series has exactly the requested σ (``match_std=True``).

In space (:meth:`TurbulentWind.velocity_at`) the series above is the one at the field's
``reference_point``; around it the turbulence is a spatially coherent field
(:mod:`crane_pin.wind.coherence`: Veers' method with the Davenport coherence
``exp(−a f Δ / U)``, ``a = coh`` across the wind and ``cohx`` along it, on a lattice of spacing
``h``) that is advected with the mean wind (Taylor's frozen turbulence):

    w(t, p) = U e + u'(ξ, η, ζ; t − ξ/U) e + v'(ξ, η, ζ; t − ξ/U) n,

with ``ξ, η`` the along-wind and cross-wind distances of ``p`` from the reference point and ``ζ``
its height above it. A point ``D`` upwind sees the reference point's wind ``D/U`` earlier, decayed
by the along-wind coherence (``cohx=0`` gives the pure frozen limit, coherence 1). The field
and the point series are C2 (no kinks for an error-controlled integrator): in time the
interpolating cubic spline through the samples, in space the corners of a cell weighted by a
quintic fraction (:mod:`crane_pin.wind.coherence`), with the variance the spatial interpolation
loses at the frequencies whose coherence across one spacing is low restored exactly.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind import kernel
from crane_pin.wind.base import (
    MIN_ADVECTION_SPEED,
    DirectionalWind,
    advection_lead,
    as_points,
    check_number,
)
from crane_pin.wind.coherence import CoherentLattice, spline_coefficients
from crane_pin.wind.spectra import make_spectrum

#: Davenport decay constant ``a`` of the coherence ``exp(−a f Δ / U)`` across the wind
#: (lateral and vertical separations), the IEC 61400-1 value for the Kaimal model.
COHERENCE_DECAY = 12.0
#: ``a`` for along-wind separations: frozen eddies decorrelate more slowly as they travel than
#: across the wind; the low end of the 4-12 usually quoted for it.
ALONG_WIND_DECAY = 4.0
#: Node spacing [m] of the lattice the spatial field is synthesised on.
LATTICE_SPACING = 5.0


def spectral_amplitudes(
    psd: Callable[[np.ndarray], np.ndarray], n: int, dt: float, sigma: float | None = None
) -> np.ndarray:
    """Cosine amplitudes ``√(2 S(f_k) Δf)`` on ``rfftfreq(n, dt)`` [unit], with the mean and the
    Nyquist bin zeroed and, if ``sigma`` is given, scaled so the series has exactly that standard
    deviation (see :func:`synthesise`)."""
    f = np.fft.rfftfreq(n, dt)
    amp = np.sqrt(2.0 * psd(f) * (1.0 / (n * dt)))
    amp[0] = 0.0  # the mean is added by the caller
    if n % 2 == 0:
        amp[-1] = 0.0  # the Nyquist bin has no phase freedom
    if sigma is not None:
        resolved = np.sqrt(0.5 * np.sum(amp**2))  # the exact sample std of the cosine sum
        if resolved > 0.0:
            amp *= sigma / resolved
    return amp


def synthesise(
    psd: Callable[[np.ndarray], np.ndarray],
    n: int,
    dt: float,
    rng: np.random.Generator,
    sigma: float | None = None,
) -> np.ndarray:
    """Zero-mean series of ``n`` samples at spacing ``dt`` [s] with one-sided PSD ``psd(f)``.

    Parameters
    ----------
    psd : callable
        ``S(f)`` [unit²/Hz] for an array of frequencies ``f`` [Hz].
    n, dt : int, float
        Number of samples and sample spacing [s]; the series is periodic with period ``n dt``.
    rng : numpy.random.Generator
        Source of the random phases (``n // 2 + 1`` uniform draws).
    sigma : float, optional
        If given, scale the amplitudes so that the sample standard deviation is exactly ``sigma``.
    """
    amp = spectral_amplitudes(psd, n, dt, sigma)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=amp.size)
    return np.fft.irfft(0.5 * n * amp * np.exp(1j * phases), n)


class TurbulentWind(DirectionalWind):
    """Mean wind plus synthesised along-wind and cross-wind turbulence, reproducible per seed.

    Parameters
    ----------
    mean_speed : float
        Mean speed ``V`` [m/s], > 0.
    turbulence_intensity : float
        ``I = σ_u / V`` [-]; ignored if ``sigma`` is given.
    spectrum : {"kaimal", "davenport", "vonkarman"}
        Target spectrum (see :mod:`crane_pin.wind.spectra`).
    sigma : float, optional
        Along-wind standard deviation ``σ_u`` [m/s].
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same series bit for bit.
    duration, dt : float
        Length [s] and sample spacing [s] of the synthesised series (repeated beyond ``duration``,
        interpolated between samples by the periodic cubic spline through them, C2). Resolved
        band: ``1/duration`` to ``1/(2 dt)`` [Hz].
    z : float
        Height [m] that sets the IEC length scale ``Λ = 0.7 min(z, 60 m)``.
    length_scale : float, optional
        Longitudinal length scale ``L_u`` [m], overriding the default of the spectrum.
    lateral_ratio : float
        ``σ_v / σ_u`` of the cross-wind component (IEC Kaimal: 0.8); 0 gives along-wind only.
    direction_deg : float
        Mean direction the wind blows towards [deg from +x towards +y].
    match_std : bool
        Scale the resolved band so the series standard deviations are exactly ``σ_u``, ``σ_v``.
    coherence_decay : float
        Davenport ``a`` [-] for cross-wind and vertical separations (>= 0).
    along_wind_decay : float
        Davenport ``a`` [-] for along-wind separations (>= 0; 0 = frozen, no decay).
    spacing : float
        Lattice node spacing ``h`` [m] of the spatial field.
    reference_point : array (3,), optional
        ``p_ref`` [m], where the field equals the point series; default ``(0, 0, z)``.

    Attributes
    ----------
    u, v : numpy.ndarray
        Along-wind (with the mean) and cross-wind series [m/s] at the reference point, the
        samples; read only (their spline coefficients are taken once, and the compiled lookup
        reads those in place).
    mean_speed : float
        ``U`` [m/s], the advection speed; the mean direction is ``direction_deg``.
    lattice : CoherentLattice or None
        The spatial field's nodes, built on the first call away from the reference point.
    """

    def __init__(
        self,
        mean_speed: float,
        turbulence_intensity: float = 0.15,
        *,
        spectrum: str = "kaimal",
        sigma: float | None = None,
        seed: int = 0,
        duration: float = 3600.0,
        dt: float = 0.1,
        z: float = 10.0,
        length_scale: float | None = None,
        lateral_ratio: float = 0.8,
        direction_deg: float = 0.0,
        match_std: bool = True,
        coherence_decay: float = COHERENCE_DECAY,
        along_wind_decay: float = ALONG_WIND_DECAY,
        spacing: float = LATTICE_SPACING,
        reference_point: np.ndarray | None = None,
    ) -> None:
        super().__init__(direction_deg)
        self.mean_speed = check_number("mean wind speed [m/s]", mean_speed, positive=True)
        if sigma is None:
            ti = check_number("turbulence intensity", turbulence_intensity, minimum=0.0)
            sigma = ti * self.mean_speed
        self.sigma = check_number("turbulence sigma [m/s]", sigma, minimum=0.0)
        self.dt = check_number("turbulence dt [s]", dt, positive=True)
        self.duration = check_number("turbulence duration [s]", duration, positive=True)
        self.n = int(round(self.duration / self.dt))
        if self.n < 4:
            raise WindSpecError(
                f"turbulence duration {duration} s must span at least 4 samples of dt={dt} s"
            )
        self.period = self.n * self.dt
        self.lateral_ratio = check_number(
            "lateral ratio sigma_v/sigma_u", lateral_ratio, minimum=0.0
        )
        self.seed = int(seed)
        self.spectrum_name = spectrum
        self.spectrum_u = make_spectrum(
            spectrum, self.sigma, self.mean_speed, z=z, length_scale=length_scale
        )
        self.spectrum_v = make_spectrum(
            spectrum,
            self.lateral_ratio * self.sigma,
            self.mean_speed,
            z=z,
            length_scale=length_scale,
            component="v",
        )
        rng = np.random.default_rng(self.seed)
        target_u = self.sigma if match_std else None
        target_v = self.lateral_ratio * self.sigma if match_std else None
        # the same draws and arithmetic as synthesise(), keeping the phases for the lattice
        amp_u = spectral_amplitudes(self.spectrum_u.psd, self.n, self.dt, target_u)
        phases_u = rng.uniform(0.0, 2.0 * np.pi, size=amp_u.size)
        amp_v = spectral_amplitudes(self.spectrum_v.psd, self.n, self.dt, target_v)
        phases_v = rng.uniform(0.0, 2.0 * np.pi, size=amp_v.size)
        self.u = self.mean_speed + np.fft.irfft(
            0.5 * self.n * amp_u * np.exp(1j * phases_u), self.n
        )
        self.v = np.fft.irfft(0.5 * self.n * amp_v * np.exp(1j * phases_v), self.n)
        self._fit_spline()
        self._amplitudes = np.array([amp_u, amp_v])
        self._phases = np.array([phases_u, phases_v])
        self.coherence_decay = check_number("coherence decay coh", coherence_decay, minimum=0.0)
        self.along_wind_decay = check_number(
            "along-wind coherence decay cohx", along_wind_decay, minimum=0.0
        )
        self.spacing = check_number("lattice spacing h [m]", spacing, positive=True)
        self.z = check_number("turbulence height z [m]", z, positive=True)
        self._reference = as_points(
            (0.0, 0.0, self.z) if reference_point is None else reference_point
        )[0].copy()
        self.lattice: CoherentLattice | None = None
        # [Δx, Δy, Δz, t] → [ξ/h, η/h, ζ/h, τ/dt] with the frozen time τ = t − ξ/U
        self._drift = self.mean_velocity()
        h = self.spacing
        self._to_grid_untimed = np.array(
            [
                [self._e[0] / h, self._n[0] / h, 0.0, 0.0],
                [self._e[1] / h, self._n[1] / h, 0.0, 0.0],
                [0.0, 0.0, 1.0 / h, 0.0],
                [0.0, 0.0, 0.0, 1.0 / self.dt],
            ]
        )
        self._to_grid = self._to_grid_untimed.copy()
        if self.mean_speed >= MIN_ADVECTION_SPEED:
            self._to_grid[:2, 3] = -self._e / (self.mean_speed * self.dt)
        # the parameters of the compiled lookup (kernel.SOURCE) with either transform, and the
        # buffers it reads and writes (addresses refreshed whenever the lattice grows)
        self._parameters = np.zeros((2, kernel.P_SIZE))
        for prm, grid in zip(self._parameters, (self._to_grid, self._to_grid_untimed),
                             strict=True):
            prm[kernel.P_GRID:kernel.P_N] = grid.reshape(-1)
            prm[kernel.P_N], prm[kernel.P_DT] = self.n, self.dt
            prm[kernel.P_MEAN] = self.mean_speed
            prm[kernel.P_E:kernel.P_E + 2] = self._e
            prm[kernel.P_NORMAL:kernel.P_NORMAL + 2] = self._n
        self._parameters[:, :3] = self._reference
        self._no_box = np.zeros(6, dtype=np.int64)  # an empty box: every cell lacks its nodes
        # the lookup's buffers are per field: one call at a time may use them (threads sharing
        # a field wait; copies and unpickled fields get their own buffers and lock)
        self._lock = threading.Lock()
        self._scratch(8)

    def _fit_spline(self) -> None:
        """Take the periodic cubic spline through the point series :attr:`u`, :attr:`v` (after
        they were set) as a polynomial per sample interval, ``(n, 2, 4)`` (u and v): the
        sample, then the coefficients of ``θ``, ``θ²``, ``θ³`` (from the B-spline coefficients
        ``c``: ``(c_{k+1} − c_{k−1})/2``, ``(c_{k−1} − 2c_k + c_{k+1})/2``,
        ``(c_{k+2} − c_{k−1} + 3(c_k − c_{k+1}))/6``), so that a sample time gives the sample
        itself and a time in between costs one gather and a Horner step. The compiled lookup
        reads the table by address, so it is held here."""
        samples = np.column_stack([self.u, self.v])  # (n, 2)
        c = spline_coefficients(samples.T).T
        before, after, second = (np.roll(c, k, axis=0) for k in (1, -1, -2))
        poly = np.empty((self.n, 2, 4))
        poly[..., 0] = samples
        poly[..., 1] = 0.5 * (after - before)
        poly[..., 2] = 0.5 * (before + after) - c
        poly[..., 3] = (second - before + 3.0 * (c - after)) / 6.0
        self._spline = poly
        if hasattr(self, "_inputs"):
            self._address()

    def _address(self) -> None:
        """Take the addresses of the arrays the compiled lookup reads and writes (again after a
        copy or unpickling, whose arrays live elsewhere)."""
        self._addresses = [self._parameters[0].ctypes.data, self._parameters[1].ctypes.data]
        # u's table and v's, interleaved: (n, 2, 4), stride 8 (kernel.SOURCE)
        base = self._spline.ctypes.data
        self._series_addresses = (base, base + 4 * self._spline.itemsize)
        self._no_lattice = (None, None, self._no_box.ctypes.data)
        self._inputs = (self._times.ctypes.data, self._points.ctypes.data)
        self._outputs = (self._out.ctypes.data, self._cells.ctypes.data,
                         self._missing.ctypes.data)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in ("_addresses", "_series_addresses", "_no_lattice", "_inputs", "_outputs",
                    "_lock", "_times", "_points", "_out", "_cells", "_missing"):
            del state[key]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()
        self._scratch(self._capacity)  # a copy's own buffers, not the original's

    def _scratch(self, capacity: int) -> None:
        """(Re)allocate the lookup's buffers for ``capacity`` points: inputs are copied in and
        the output copied out, cheaper than taking the address of every caller's array."""
        self._times = np.empty(capacity)
        self._points = np.empty((capacity, 3))
        self._out = np.empty((capacity, 2))
        self._cells = np.empty((capacity, 3), dtype=np.int64)
        self._missing = np.empty(capacity, dtype=np.int8)
        self._capacity = capacity
        self._address()

    @property
    def times(self) -> np.ndarray:
        """Sample times ``k dt`` [s] of one period."""
        return np.arange(self.n) * self.dt

    def components(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # the periodic cubic spline through the samples (_fit_spline) by index arithmetic (no
        # search), O(len(t)); C2, so an error-controlled integrator meets no kink at the
        # samples; the C lookup (kernel.SOURCE) repeats this arithmetic in this order, bit for bit
        s = np.asarray(t, dtype=float) / self.dt
        i0 = np.floor(s)
        th = (s - i0)[..., None]
        a = self._spline[i0.astype(np.int64) % self.n]  # (..., 2, 4)
        uv = ((a[..., 3] * th + a[..., 2]) * th + a[..., 1]) * th + a[..., 0]
        return uv[..., 0], uv[..., 1]

    def coherence(self, separation: float, f: np.ndarray, axis: str = "lateral") -> np.ndarray:
        """Model coherence ``exp(−a f Δ / U)`` [-] (magnitude, not squared) at frequencies ``f``
        [Hz] for a separation ``Δ`` [m] along ``axis`` "along" (the wind), "lateral" or
        "vertical"."""
        if axis not in ("along", "lateral", "vertical"):
            raise WindSpecError(f"axis must be 'along', 'lateral' or 'vertical', got {axis!r}")
        a = self.along_wind_decay if axis == "along" else self.coherence_decay
        return np.exp(-a * np.asarray(f, dtype=float) * abs(separation) / self.mean_speed)

    def coherence_between(self, p: np.ndarray, q: np.ndarray, f: np.ndarray) -> np.ndarray:
        """Model coherence [-] (magnitude) of the field at points ``p`` and ``q`` [m] at the
        frequencies ``f`` [Hz]: ``exp(−f (a_ξ |Δξ| + a |Δη| + a |Δζ|) / U)`` (the lattice's
        separable form; the interpolation between nodes is not in it)."""
        d = np.asarray(q, dtype=float) - np.asarray(p, dtype=float)
        d = d @ self._to_grid_untimed[:3, :3]
        reach = self.spacing * (
            self.along_wind_decay * abs(d[0])
            + self.coherence_decay * (abs(d[1]) + abs(d[2]))
        )
        return np.exp(-np.asarray(f, dtype=float) * reach / self.mean_speed)

    def _reference_moved(self) -> None:
        # the lattice's nodes are laid out around the old reference point: drop it
        self.lattice = None
        self._parameters[:, :3] = self._reference

    def _lattice(self) -> CoherentLattice:
        if self.lattice is None:
            f = np.fft.rfftfreq(self.n, self.dt)
            decay = np.array([self.along_wind_decay, self.coherence_decay, self.coherence_decay])
            rho = np.exp(-np.outer(decay, f) * self.spacing / self.mean_speed)
            self.lattice = CoherentLattice(self._amplitudes, self._phases, self.n, self.dt,
                                           self.seed, rho, self.spacing, self.mean_speed,
                                           np.array([self._e, self._n]))
            moments = self.lattice.variance_moments
            self._parameters[:, kernel.P_MOMENTS_U:kernel.P_MOMENTS_V] = moments[0]
            self._parameters[:, kernel.P_MOMENTS_V:] = moments[1]
        return self.lattice

    def evaluate(self, times: np.ndarray, points: np.ndarray, drift: np.ndarray) -> np.ndarray:
        timed = drift[0] == self._drift[0] and drift[1] == self._drift[1]
        if not timed:  # a term of a sum travels with the sum's mean
            times = times - advection_lead(points, self._reference, drift)
        lookup = kernel.lattice_kernel()
        if lookup is None:
            return self._evaluate_numpy(times, points, timed)
        with self._lock:
            return self._evaluate_compiled(lookup, times, points, timed)

    def _evaluate_compiled(self, lookup: Callable, times: np.ndarray, points: np.ndarray,
                           timed: bool) -> np.ndarray:
        """:meth:`evaluate` through the compiled ``lookup``, in this field's buffers (held
        under its lock)."""
        m = len(points)
        if m > self._capacity:
            self._scratch(max(m, 2 * self._capacity))
        self._times[:m] = times
        self._points[:m] = points
        args = (m, *self._inputs, self._addresses[0 if timed else 1], *self._series_addresses)
        lattice = self.lattice
        status = lookup(*args, *(self._no_lattice if lattice is None else lattice.addresses),
                        *self._outputs)
        while status > 0:  # cells with nodes not built yet: build them, then look again
            lattice = self._lattice()
            lattice.cell_rows(self._cells[:m][self._missing[:m] != 0])
            status = lookup(*args, *lattice.addresses, *self._outputs)
        if status < 0:
            as_points(points)  # raises, naming the problem
            i = -status - 1
            raise WindSpecError(f"wind times and points must be finite and below 1e12 in "
                                f"magnitude, got t = {float(times[i])!r} at {points[i].tolist()!r}")
        return self._out[:m].copy()

    def _evaluate_numpy(self, times: np.ndarray, points: np.ndarray, timed: bool) -> np.ndarray:
        """:meth:`evaluate` without the compiled lookup (no C compiler): the same arithmetic in
        numpy, ``times`` already frozen-shifted unless ``timed``."""
        d = points - self._reference
        x = np.empty((len(d), 4))
        x[:, :3] = d
        x[:, 3] = times
        # with the field's own mean, the frozen time τ = t − ξ/U is in the transform
        grid = x @ (self._to_grid if timed else self._to_grid_untimed)
        off_reference = d.any(axis=1)
        if not off_reference.any():
            return self.series(times)  # τ = t at the reference point
        w = self._lattice().wind(grid)
        if not off_reference.all():  # the point series itself, bit for bit
            w[~off_reference] = self.series(times[~off_reference])
        return w

    def lattice_bytes(self, points: np.ndarray) -> int:
        """Size [bytes] of the lattice (node series and face stages) once the field was
        evaluated at ``points`` ``(n, 3)`` [m], at any times (the frozen advection shifts time,
        not the nodes), without building it (:meth:`CoherentLattice.required_bytes`)."""
        pts = as_points(points)
        d = pts - self._reference
        off = d.any(axis=1)
        if not off.any():
            return 0 if self.lattice is None else self.lattice.nbytes
        cells = np.floor(d[off] @ self._to_grid_untimed[:3, :3]).astype(np.int64)
        return self._lattice().required_bytes(cells)

    def velocity_at(self, t: float, points: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            pts = as_points(pts)  # a single point (3,), or raises naming the shape
        # finiteness is checked in the lookup (the simulator calls this at every stage)
        return self.evaluate(np.full(len(pts), float(t)), pts, self._drift)

    def velocity_along(self, times: np.ndarray, points: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, dtype=float)
        times = np.asarray(times, dtype=float).reshape(-1)
        if pts.ndim != 2 or pts.shape[1] != 3 or times.size != len(pts):
            return super().velocity_along(times, pts)  # raises, naming the mismatch
        return self.evaluate(times, pts, self._drift)

    def __repr__(self) -> str:
        return (
            f"TurbulentWind({self.spectrum_name}, V={self.mean_speed:g} m/s, "
            f"sigma={self.sigma:g} m/s, seed={self.seed}, duration={self.period:g} s, "
            f"dt={self.dt:g} s, direction={self.direction_deg:g} deg)"
        )
