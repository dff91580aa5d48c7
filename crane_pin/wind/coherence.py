"""Spatially coherent turbulence on a lazily grown lattice (the Veers/Sandia method, separable).

The Veers (1988) method gives the Fourier coefficients of the turbulence at several points as
``X(f) = H(f) Z(f)``, with ``H Hᴴ`` the cross-spectral matrix and ``Z`` independent unit phasors
``e^{iφ}``. Here the points are the nodes ``(i, j, k)`` of a regular lattice with spacing ``h``
in the *wind frame* (``ξ`` along the mean wind, ``η`` across it, ``ζ`` up, relative to the
reference point), and the coherence between two nodes is the separable Davenport form

    coh(Δ, f) = exp(−f (a_ξ |Δξ| + a_η |Δη| + a_ζ |Δζ|) / U),

which is exactly ``exp(−a f Δ / U)`` (Davenport; IEC 61400-1 uses ``a = 12``) for two points
separated along one axis, and the product of the three factors for a diagonal separation (a
Euclidean distance in the exponent would decay up to √3 times slower there). Along one axis the
exponential coherence is a Markov chain in space, so its Cholesky factor, started at the reference
node and run outwards, is the recursion ``X_m = ρ X_{m∓1} + √(1 − ρ²) Z_m`` with
``ρ = exp(−a f h / U)``; the three axes factor as a Kronecker product. Synthesis therefore costs
``O(nodes × frequencies)`` (no per-frequency Cholesky of a dense matrix) plus one inverse FFT per
node, and the reference node is ``X_0 = Z_0``: its series is the point series drawn from the seed.

Between nodes and samples the field is C2, so the simulator's error-controlled integrator meets
no kinks (a piecewise-linear field has one at every sample and every cell face, where the step
control rejects steps and its error estimate fails): in time the interpolating cubic spline
through the samples (periodic; a cubic B-spline whose coefficients are the series filtered by
``3 / (2 + cos 2πk/n)``, applied to the spectrum before the inverse FFT, so it costs nothing;
Unser, Aldroubi & Eden 1991), as the point series; in space the 8 corners of the cell weighted
by the quintic fraction ``s(θ) = θ³(10 − 15θ + 6θ²)`` on each axis (C2 with the cell's own
nodes only, so a point needs the nodes it did with linear weights; the slope across the wind
vanishes on the node planes, a modelling choice below the spacing the lattice resolves).

Each node's phases come from its own generator (SplitMix64, Steele, Lea & Flood 2014, started at a
hash of the seed and the node's index), so a node's series depends only on the seed and its
index, not on which nodes were asked for first: the lattice is infinite and is
materialised on demand, as a box around the reference node grown one plane at a time, keeping
the recursion stages only on the box's faces and the series only near the points asked for
(:meth:`CoherentLattice.materialise`).
"""

from __future__ import annotations

import copy

import numpy as np

from crane_pin.exceptions import WindSpecError
from crane_pin.wind import kernel

#: Largest memory [bytes] the nodes of one lattice may take (series and recursion stages).
MAX_LATTICE_BYTES = 2**30
#: Corner offsets of a lattice cell, (8, 3).
_CORNERS = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], dtype=bool)
#: The 8 subsets of the 3 spatial axes (ξ, η, ζ), in the order the compiled lookup's variance
#: correction walks them (crane_pin.wind.kernel): subset s holds axis a if bit a of s is set.
_SUBSETS = np.array([[(s >> a) & 1 for a in range(3)] for s in range(8)], dtype=bool)
#: Offsets of the four spline coefficients a cubic B-spline on ``[0, 1)`` weights.
TAPS = np.array([-1, 0, 1, 2])
#: Node index range of the keys of :func:`_unique_nodes`: |index| < 2**19.
_KEY_BASE = 2**20
_KEY_HALF = 2**19
#: Offset that keeps the lattice indices non-negative in a node's key (:func:`node_key`).
_INDEX_OFFSET = 2**31
#: Nodes within this many spacings (on every axis) of a node asked for get their series too: a
#: point that moves on meets them next, so a path rarely needs a node the box left without one.
NEIGHBOURHOOD = 2
_AROUND = np.array([[a, b, c] for a in range(-NEIGHBOURHOOD, NEIGHBOURHOOD + 1)
                    for b in range(-NEIGHBOURHOOD, NEIGHBOURHOOD + 1)
                    for c in range(-NEIGHBOURHOOD, NEIGHBOURHOOD + 1)], dtype=np.int64)


def bspline(theta: np.ndarray) -> np.ndarray:
    """Cubic B-spline weights ``(..., 4)`` [-] of the coefficients at offsets :data:`TAPS` for
    the fractions ``theta`` ``(...)`` in ``[0, 1)``: they sum to 1 and give a C2 curve, which
    passes through the samples when the coefficients are :func:`spline_prefilter`-ed. The C
    lookup (:mod:`crane_pin.wind.kernel`) evaluates the same expressions in the same order."""
    t2 = theta * theta
    t3 = t2 * theta
    r = 1.0 - theta
    return np.stack([r * r * r / 6.0, ((3.0 * t3 - 6.0 * t2) + 4.0) / 6.0,
                     (((3.0 * t2 - 3.0 * t3) + 3.0 * theta) + 1.0) / 6.0, t3 / 6.0], axis=-1)


def spline_prefilter(n: int) -> np.ndarray:
    """``3 / (2 + cos(2π k / n))`` [-] on the ``n // 2 + 1`` real-FFT bins: the DFT of the
    periodic cubic B-spline coefficients of a series is its DFT times this (the spline at the
    samples is ``(c_{k−1} + 4 c_k + c_{k+1}) / 6``; Unser, Aldroubi & Eden 1991)."""
    return 3.0 / (2.0 + np.cos(2.0 * np.pi * np.arange(n // 2 + 1) / n))


def spline_coefficients(series: np.ndarray) -> np.ndarray:
    """Periodic cubic B-spline coefficients of ``series`` ``(..., n)`` (float64): the curve
    :func:`bspline` weights passes through its samples (to rounding)."""
    n = series.shape[-1]
    return np.fft.irfft(np.fft.rfft(series) * spline_prefilter(n), n)


def smootherstep(theta: np.ndarray) -> np.ndarray:
    """The C2 cell fraction ``s = θ³(10 − 15θ + 6θ²)`` [-] of fractions ``θ`` in ``[0, 1)``:
    0 and 1 at the cell's faces with zero first and second derivatives there, so the weights
    ``1 − s, s`` of a face's nodes join their neighbours' smoothly."""
    return theta * theta * theta * (theta * (6.0 * theta - 15.0) + 10.0)


def _mix(part: np.ndarray, parent: np.ndarray, rho: np.ndarray, sig: np.ndarray) -> None:
    """The recursion step ``part = part · sig + parent · rho`` in place (float32 views of equal
    shape, at most 4-D, contiguous along the last axis, as ``rho`` and ``sig``): one pass of the
    compiled routine (:func:`crane_pin.wind.kernel.lattice_mix`) or, without a compiler, three
    numpy ones; the same roundings, so the same bits."""
    mix = kernel.lattice_mix()
    if mix is None:
        part *= sig
        part += parent * rho
        return
    shape = (1,) * (4 - part.ndim) + part.shape
    strides = [np.array((0,) * (4 - a.ndim) + a.strides[:-1], dtype=np.int64) // 4
               for a in (part, parent)]
    mix(*shape, part.ctypes.data, strides[0].ctypes.data, parent.ctypes.data,
        strides[1].ctypes.data, rho.ctypes.data, sig.ctypes.data)


#: SplitMix64's increment and multipliers (Steele, Lea & Flood 2014).
_GOLDEN, _MIX1, _MIX2 = 0x9E3779B97F4A7C15, 0xBF58476D1CE4E5B9, 0x94D049BB133111EB
_MASK64 = 2**64 - 1
#: float(π/2) and the Taylor coefficients of sin (x³ … x⁹) and cos (x² … x¹⁰), as floats: the
#: numbers of the compiled kernel's PHASOR_* (crane_pin.wind.kernel), written exactly.
PHASOR_HALF_PI = np.float32(float.fromhex("0x1.921fb6p+0"))
PHASOR_S = [np.float32(float.fromhex(h)) for h in
            ("-0x1.555556p-3", "0x1.111112p-7", "-0x1.a01a02p-13", "0x1.71de3ap-19")]
PHASOR_C = [np.float32(float.fromhex(h)) for h in
            ("-0x1p-1", "0x1.555556p-5", "-0x1.6c16c2p-10", "0x1.a01a02p-16", "-0x1.27e4fcp-22")]


def _mix64(z: int) -> int:
    """SplitMix64's output function of ``z`` [0, 2⁶⁴), after its increment."""
    z = (z + _GOLDEN) & _MASK64
    z = ((z ^ (z >> 30)) * _MIX1) & _MASK64
    z = ((z ^ (z >> 27)) * _MIX2) & _MASK64
    return z ^ (z >> 31)


def node_key(seed: int, node: tuple[int, int, int]) -> int:
    """The 64-bit start of node ``(i, j, k)``'s generator under ``seed``: the seed and the three
    indices chained through SplitMix64's output function, so each node's numbers depend on the
    seed and its index only."""
    key = _mix64(int(seed) & _MASK64)
    for index in node:
        key = _mix64(key ^ ((int(index) + _INDEX_OFFSET) & _MASK64))
    return key


def _phasors(keys: np.ndarray, scale: np.ndarray, out: np.ndarray) -> None:
    """``out[g, e] = scale[e] e^{2πi u}`` (complex64, ``(len(keys), width)`` with ``width =
    scale.size``), ``u = (x_e >> 40) 2⁻²⁴`` for ``x_e`` the ``e``-th SplitMix64 output from
    ``keys[g]``: the compiled kernel (:func:`crane_pin.wind.kernel.lattice_phasors`), or without
    a compiler the same float arithmetic in numpy (the same bits): the angle reduced exactly to
    its quadrant ``k = round(4u)``, ``x = (4u − k) π/2`` in ``[−π/4, π/4]``, Taylor polynomials
    of sin and cos there (their error is below float's rounding), turned by ``k`` quarters."""
    compiled = kernel.lattice_phasors()
    width = scale.size
    if compiled is not None:
        compiled(len(keys), width, keys.ctypes.data, scale.ctypes.data, out.ctypes.data)
        return
    step = np.arange(1, width + 1, dtype=np.uint64) * np.uint64(_GOLDEN)
    z = keys[:, None] + step  # wraps modulo 2⁶⁴, as the C arithmetic
    z = (z ^ (z >> np.uint64(30))) * np.uint64(_MIX1)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(_MIX2)
    z ^= z >> np.uint64(31)
    q = (z >> np.uint64(40)).astype(np.float32) * np.float32(2.0**-22)  # 4u
    kf = (q + np.float32(0.5)).astype(np.int32).astype(np.float32)
    k = kf.astype(np.int32)
    x = (q - kf) * PHASOR_HALF_PI
    x2 = x * x
    S, C = PHASOR_S, PHASOR_C
    sin = x + x * x2 * (S[0] + x2 * (S[1] + x2 * (S[2] + x2 * S[3])))
    cos = np.float32(1.0) + x2 * (C[0] + x2 * (C[1] + x2 * (C[2] + x2 * (C[3] + x2 * C[4]))))
    odd = (k & 1).astype(np.float32)
    half = ((k >> 1) & 1).astype(np.float32)
    one, two = np.float32(1.0), np.float32(2.0)
    scale = scale.reshape(-1)
    a = odd * sin + (one - odd) * cos
    b = odd * cos + (one - odd) * sin
    sign_a = one - two * ((k ^ (k >> 1)) & 1).astype(np.float32)
    pairs = out.view(np.float32).reshape(len(keys), width, 2)
    pairs[..., 0] = (sign_a * a) * scale
    pairs[..., 1] = ((one - two * half) * b) * scale


def _keys(nodes: np.ndarray) -> np.ndarray:
    """One int64 key per row of an integer ``(m, 3)`` array of node indices."""
    shifted = nodes + _KEY_HALF
    return (shifted[:, 0] * _KEY_BASE + shifted[:, 1]) * _KEY_BASE + shifted[:, 2]


def _unique_nodes(nodes: np.ndarray) -> np.ndarray:
    """The distinct rows of an integer ``(m, 3)`` array, sorted (via one int64 key: sorting rows
    with ``np.unique(axis=0)`` is two orders of magnitude slower, and on the keys a sort and a
    comparison are several times faster than ``np.unique``'s hashing)."""
    keys = np.sort(_keys(nodes))
    keys = keys[np.concatenate(([True], keys[1:] != keys[:-1]))]
    return np.column_stack([keys // _KEY_BASE**2, (keys // _KEY_BASE) % _KEY_BASE,
                            keys % _KEY_BASE]) - _KEY_HALF


class CoherentLattice:
    """Fluctuation series of the along-wind and cross-wind components at lattice nodes.

    Parameters
    ----------
    amplitudes : numpy.ndarray, shape (2, n // 2 + 1)
        Cosine amplitudes [m/s] of the along-wind (``u``) and cross-wind (``v``) spectra.
    reference_phases : numpy.ndarray, shape (2, n // 2 + 1)
        Phases [rad] of the reference node (those of the point series).
    n, dt : int, float
        Samples and sample spacing [s] of one period.
    seed : int
        Seed of the per-node coefficients.
    rho : numpy.ndarray, shape (3, n // 2 + 1)
        Coherence between neighbouring nodes along ξ, η, ζ at each frequency [-].
    spacing : float
        Node spacing ``h`` [m].
    mean_speed : float
        ``U`` [m/s], added to the along-wind component of every node.
    axes : numpy.ndarray, shape (2, 2)
        Rows ``e`` and ``n``: the world directions of the ``u`` and ``v`` components.
    """

    def __init__(self, amplitudes: np.ndarray, reference_phases: np.ndarray, n: int, dt: float,
                 seed: int, rho: np.ndarray, spacing: float, mean_speed: float,
                 axes: np.ndarray) -> None:
        self.amplitudes = amplitudes
        self.reference_phases = reference_phases
        self.n, self.dt, self.seed = int(n), float(dt), int(seed)
        self.rho = rho
        self.sigma_factor = np.sqrt(1.0 - rho**2)
        self.spacing = float(spacing)
        self.mean_speed = float(mean_speed)
        self.axes = np.asarray(axes, dtype=float)
        self.nodes: list[tuple[int, int, int]] = []
        # (capacity, 2, n + 3): the cubic B-spline coefficients in time of U + u' and v' [m/s]
        # of each node, padded periodically (the last first, the first two at the end: column
        # j holds coefficient (j − 1) mod n) so that the four of a cubic never wrap; float32
        # halves the memory of a big lattice. Grown by doubling, so adding nodes does not copy
        # the old ones every time.
        self._stride = self.n + 3
        self._store = np.empty((0, 2, self._stride), dtype=np.float32)
        self._flat = self._store.reshape(-1)
        # The recursion of axis a only mixes over the band where neighbours along it are
        # correlated (ρ >= 1e-4, far below the sampling error of any coherence estimate; above
        # it a node's stage is its own coefficient). Only the box's six faces keep their stages
        # (W on the ζ faces, Y on the η faces, X on the ξ faces): a new plane of nodes needs
        # nothing else, so the stages take memory in proportion to the box's surface.
        self._bands = [int(np.searchsorted(-rho[axis], -1e-4)) for axis in range(3)]
        # the recursion and the scaling multiply complex phasors by real factors: done on the
        # float32 view (re, im interleaved) with each factor repeated twice, which gives the
        # same bits as the complex product at half its arithmetic
        self._rho32 = np.repeat(rho.astype(np.float32), 2, axis=1)
        self._sig32 = np.repeat(self.sigma_factor.astype(np.float32), 2, axis=1)
        # the irfft's scale, the amplitudes and the spline prefilter in one factor (2, n_f)
        self._scale_uv = ((0.5 * self.n) * self.amplitudes * spline_prefilter(self.n)
                          ).astype(np.float32)
        self._series_bytes = 2 * self._stride * 4
        self._index: dict[tuple[int, int, int], int] = {}
        self._work = np.empty(0, dtype=np.complex64)  # see _scratch
        #: (2, 8) variance moments of u and v (see :meth:`_variance_moments`)
        self.variance_moments = self._variance_moments(rho)
        self._moments_t = self.variance_moments.T.copy()
        self._mean_uv = np.array([self.mean_speed, 0.0])

        # the box [lo, hi] (inclusive, in node indices) holds every node built so far
        self._lo = np.zeros(3, dtype=np.int64)
        self._hi = np.zeros(3, dtype=np.int64)
        self._faces: list[list[np.ndarray] | None] = []
        self._rows = np.full((1, 1, 1), -1, dtype=np.int64)
        self._last_key = b""
        self._last_base = np.empty((0, 64), dtype=np.int64)
        self._component_offsets = np.array([0, self._stride])[:, None, None]
        self._box = np.zeros(6, dtype=np.int64)
        self._address()

    def _address(self) -> None:
        """Refresh :attr:`addresses` after the store or the row table was replaced."""
        self._box[:3] = self._lo
        self._box[3:] = self._rows.shape
        #: Addresses of the series store (float32), the row of each node of the box (int64,
        #: -1 if it has no series) and the box ``[lo (3), shape (3)]`` for the compiled lookup
        #: (:mod:`crane_pin.wind.kernel`); always those of the current arrays.
        self.addresses = (self._store.ctypes.data, self._rows.ctypes.data, self._box.ctypes.data)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        del state["addresses"]  # a copy's arrays live elsewhere
        state["_work"] = None  # scratch: not worth its tens of MB in a pickle
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._work = np.empty(0, dtype=np.complex64)
        self._address()

    def __copy__(self) -> CoherentLattice:
        # a shallow copy would share the node index, the store and the row table, which grow
        # in place as nodes are built: the two would corrupt each other
        return copy.deepcopy(self)

    def _variance_moments(self, rho: np.ndarray) -> np.ndarray:
        """``M`` (2 components × 8 subsets of the axes ξ, η, ζ): the weights ``1 − s, s`` of
        two nodes of coherence ``ρ(f)`` (``s`` the C2 fraction :func:`smootherstep`) keep
        ``1 − 2s(1 − s)(1 − ρ(f))`` of the variance at ``f``; over the axes and the spectrum the
        kept fraction is ``Σ_A Π_{a∈A} (−2 s_a(1 − s_a)) M_A`` with
        ``M_A = Σ S Π_{a∈A} (1 − ρ_a) / Σ S``, exactly. It is divided out at evaluation, so σ
        is the point series' everywhere (and the correction is C2 too: its derivatives vanish
        at the faces with those of ``s``); between nodes the highest resolved frequencies stay
        a little low and the lowest a little high. (Time is interpolated by the same spline as
        the point series, without correction.)"""
        power = self.amplitudes**2  # ∝ S(f) Δf
        total = np.maximum(power.sum(axis=1, keepdims=True), np.finfo(float).tiny)
        products = np.ones((8, rho.shape[1]))
        for axis in range(3):
            products[_SUBSETS[:, axis]] *= 1.0 - rho[axis]
        return (power @ products.T) / total

    def __len__(self) -> int:
        return len(self.nodes)

    def _grow(self, capacity: int) -> None:
        """Reallocate the series store for ``capacity`` nodes, keeping the nodes so far."""
        store = np.empty((capacity, 2, self._stride), dtype=np.float32)
        store[: len(self.nodes)] = self._store[: len(self.nodes)]
        self._store, self._flat = store, store.reshape(-1)
        self._address()

    @property
    def series(self) -> np.ndarray:
        """``(nodes, 2, n + 3)`` cubic B-spline coefficients (:func:`bspline`) of the along-wind
        (with the mean) and cross-wind series [m/s], padded periodically: column ``j`` is
        coefficient ``(j − 1) mod n``."""
        return self._store[: len(self.nodes)]

    @property
    def nbytes(self) -> int:
        """Memory [bytes] of the node series and the face stages."""
        return int(self._store.nbytes + sum(f.nbytes for pair in self._faces if pair for f in pair))

    def box_bytes(self, lo: np.ndarray, hi: np.ndarray, stored: int) -> int:
        """Memory [bytes] of a box of nodes ``lo``..``hi`` (inclusive node indices along ξ, η,
        ζ) with ``stored`` node series: the series and the stages of the box's six faces."""
        shape = np.asarray(hi, dtype=np.int64) - np.asarray(lo, dtype=np.int64) + 1
        volume = int(np.prod(shape))
        # the ζ faces (W) are dropped once the box has its height (see materialise)
        faces = sum(2 * (volume // int(shape[a])) * 2 * self._bands[a] * 8 for a in range(2))
        return stored * self._series_bytes + faces

    def _coefficients(self, nodes: list[tuple[int, int, int]], out: np.ndarray) -> None:
        """Write the independent phasors ``Z = e^{iφ}`` of ``nodes``, already multiplied by the
        synthesis' scale (the recursion is linear and its factors real, so scaling the phasors
        scales the nodes' series alike), into ``out`` ``(len(nodes), 2, n_f)`` (complex64); each
        node's phases come from its own generator (:func:`node_key`), the reference node's are
        the point series'."""
        keys = np.array([node_key(self.seed, node) for node in nodes], dtype=np.uint64)
        _phasors(keys, self._scale_uv, out.reshape(len(nodes), -1))
        if (0, 0, 0) in nodes:  # the point series' phasors, from its float64 phases
            reference = out[nodes.index((0, 0, 0))]
            reference.real = np.cos(self.reference_phases).astype(np.float32) * self._scale_uv
            reference.imag = np.sin(self.reference_phases).astype(np.float32) * self._scale_uv

    def _scratch(self, shape: tuple[int, ...]) -> np.ndarray:
        """A complex64 work array of ``shape`` for one plane's stages, reused from plane to
        plane: a fresh array of tens of MB would be page-faulted (zeroed by the kernel) at its
        first write on every plane, ~15 % of the synthesis. Nothing keeps a view of it, and
        :meth:`materialise` lets it go when its sweep is done."""
        size = int(np.prod(shape))
        if self._work.size < size:
            self._work = np.empty(size + size // 2, dtype=np.complex64)
        return self._work[:size].reshape(shape)

    def _append(self, nodes: list[tuple[int, int, int]], stage: np.ndarray) -> None:
        """Store the series of ``nodes`` from their final (scaled) stages ``X``
        ``(m, 2, n_f)``."""
        first = len(self.nodes)
        count = first + len(nodes)
        if count > len(self._store):
            self._grow(count)
        block = self._store[first:count]
        n = self.n
        np.fft.irfft(stage, n, axis=2, out=block[:, :, 1 : n + 1])  # float32 coefficients
        block[:, 0, 1 : n + 1] += np.float32(self.mean_speed)
        block[:, :, 0] = block[:, :, n]
        block[:, :, n + 1 : n + 3] = block[:, :, 1:3]
        for r, node in enumerate(nodes, start=first):
            self._index[node] = r
        self.nodes = self.nodes + nodes

    def _start(self, keep: set[tuple[int, int, int]]) -> None:
        """Reset the box to the reference node: ``X = Y = W = Z``, the point series' phasors
        (its series stored if it is in ``keep``)."""
        self._lo[:] = 0
        self._hi[:] = 0
        z = np.empty((1, 1, 2, self.amplitudes.shape[1]), dtype=np.complex64)
        self._coefficients([(0, 0, 0)], z[0])
        self._faces = [[z[..., :band].copy(), z[..., :band].copy()] for band in self._bands]
        if (0, 0, 0) in keep:
            self._append([(0, 0, 0)], z[0])

    def _extend(self, axis: int, direction: int, keep: set[tuple[int, int, int]]) -> None:
        """Add the plane of nodes just beyond the box along ``axis`` (``direction`` ±1), storing
        the series of those in ``keep``.

        A node's stages are, with ``p_a`` its parent one step nearer the reference node along
        axis ``a`` (none on ``a``'s zero plane): ``W = ρ_ζ W(p_ζ) + √(1−ρ_ζ²) Z``, then
        ``Y = ρ_η Y(p_η) + √(1−ρ_η²) W`` and ``X = ρ_ξ X(p_ξ) + √(1−ρ_ξ²) Y``. For the new plane
        the parents along ``axis`` are on the box's face; along the other two axes they are in
        the plane itself, so those recursions run outwards from the plane's zero line.
        """
        c = int(self._hi[axis] + 1 if direction > 0 else self._lo[axis] - 1)
        side = 1 if direction > 0 else 0
        others = [a for a in range(3) if a != axis]
        ranges = [np.arange(self._lo[a], self._hi[a] + 1) for a in others]
        coords = np.empty((len(ranges[0]), len(ranges[1]), 3), dtype=np.int64)
        coords[..., axis] = c
        coords[..., others[0]] = ranges[0][:, None]
        coords[..., others[1]] = ranges[1][None, :]
        nodes = [tuple(node) for node in coords.reshape(-1, 3).tolist()]
        stage = self._scratch((*coords.shape[:2], 2, self.amplitudes.shape[1]))
        flat = stage.reshape(-1, *stage.shape[2:])
        self._coefficients(nodes, flat)
        real = stage.view(np.float32)  # (re, im) interleaved: the factors are real
        for a in (2, 1, 0):  # Z → W → Y → X, in place
            band = self._bands[a]
            rho, sig = self._rho32[a][: 2 * band], self._sig32[a][: 2 * band]
            if a == axis:
                # the parents' stages are the face's, which then takes the new plane's
                _mix(real[..., : 2 * band], self._faces[a][side].view(np.float32), rho, sig)
                self._faces[a][side][...] = stage[..., :band]
                continue
            d = others.index(a)
            along = np.moveaxis(real, d, 0)  # a view: the plane's lines along axis a
            zero = int(-ranges[d][0])
            for pos in (*range(zero + 1, len(ranges[d])), *range(zero - 1, -1, -1)):
                parent = along[pos - 1 if pos > zero else pos + 1, ..., : 2 * band]
                _mix(along[pos, ..., : 2 * band], parent, rho, sig)
            if self._faces[a] is None:
                continue
            e = [b for b in range(3) if b != a].index(axis)  # where `axis` is in a's faces
            lines = np.moveaxis(stage, d, 0)
            for s, pos in ((0, 0), (1, len(ranges[d]) - 1)):
                line = np.expand_dims(lines[pos, ..., :band], e)
                pair = [self._faces[a][s], line] if direction > 0 else [line, self._faces[a][s]]
                self._faces[a][s] = np.concatenate(pair, axis=e)
        chosen = [g for g, node in enumerate(nodes) if node in keep]
        if len(chosen) == len(nodes):
            self._append(nodes, flat)
        elif chosen:
            self._append([nodes[g] for g in chosen], flat[chosen])
        if direction > 0:
            self._hi[axis] = c
        else:
            self._lo[axis] = c

    def materialise(self, wanted: np.ndarray) -> None:
        """Give the nodes ``wanted`` ``(m, 3)`` and their neighbours (:data:`NEIGHBOURHOOD`)
        their series, growing the box of nodes (which holds the reference node) one plane at a
        time.

        Only the box's faces keep recursion stages, so memory is the stored series plus the faces
        (:meth:`box_bytes`), whatever the volume a travelling point sweeps out; beyond
        :data:`MAX_LATTICE_BYTES` it refuses before building anything. A node inside the box
        that was built without its series (far from every point asked for until then) is rebuilt
        by sweeping the box again from the reference node, and so is a box that needs a new
        height range (the ζ faces are as wide as the box's plan, so they are not kept; heights
        are bounded for a crane, which travels across and along the wind).
        """
        lo, hi, near = self._plan(wanted)
        keep = {tuple(node) for node in near.tolist()}.difference(self._index)
        grows = not self.nodes or (lo != self._lo).any() or (hi != self._hi).any()
        if not keep and not grows:
            return
        size = self.box_bytes(lo, hi, len(self.nodes) + len(keep))
        if size > MAX_LATTICE_BYTES:
            far = float(np.abs(np.concatenate([lo, hi])).max()) * self.spacing
            raise WindSpecError(
                f"the turbulence field would need {len(self.nodes) + len(keep)} node series "
                f"({size / 2**20:.0f} MB > {MAX_LATTICE_BYTES / 2**20:.0f} MB) to reach points "
                f"{far:g} m from its reference point; use a coarser lattice (h=), a shorter "
                f"duration or points closer to the reference point"
            )
        need = len(self.nodes) + len(keep)
        if need > len(self._store):  # doubling (within the cap): few copies as a path goes on
            room = (MAX_LATTICE_BYTES - (size - need * self._series_bytes)) // self._series_bytes
            self._grow(max(need, min(2 * len(self._store), room)))
        inside = [node for node in keep if self._faces
                  and all(a <= c <= b for a, c, b in zip(self._lo, node, self._hi, strict=True))]
        if inside or not self._faces or lo[2] != self._lo[2] or hi[2] != self._hi[2]:
            # sweep the box again: for the nodes it holds without series, or to a new height
            # range, which comes first so that the ζ faces (W, as wide as the box's plan) are
            # dropped before the box spreads across and along the wind
            self._start(keep)
            while self._hi[2] < hi[2]:
                self._extend(2, +1, keep)
            while self._lo[2] > lo[2]:
                self._extend(2, -1, keep)
            self._faces[2] = None
        for axis in (1, 0):
            while self._hi[axis] < hi[axis]:
                self._extend(axis, +1, keep)
            while self._lo[axis] > lo[axis]:
                self._extend(axis, -1, keep)
        arr = np.array(self.nodes)
        local = arr - self._lo
        self._rows = np.full(tuple(self._hi - self._lo + 1), -1, dtype=np.int64)
        self._rows[local[:, 0], local[:, 1], local[:, 2]] = np.arange(len(arr))
        self._last_key = b""
        self._address()
        self._work = np.empty(0, dtype=np.complex64)  # the sweep's scratch, not kept beyond it

    def _plan(self, wanted: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What :meth:`materialise` of ``wanted`` ``(m, 3)`` needs: the box ``lo``, ``hi`` it
        grows to and the distinct nodes ``(k, 3)`` near the wanted ones that need a series
        (some may have one already)."""
        wanted = _unique_nodes(np.asarray(wanted, dtype=np.int64).reshape(-1, 3))
        lo = np.minimum(self._lo, wanted.min(axis=0))
        hi = np.maximum(self._hi, wanted.max(axis=0))
        near = _unique_nodes((wanted[:, None, :] + _AROUND).reshape(-1, 3))
        return lo, hi, near[np.all((near >= lo) & (near <= hi), axis=1)]

    def required_bytes(self, cells: np.ndarray) -> int:
        """Size [bytes] (:meth:`box_bytes`) the lattice would have once the cells ``(m, 3)``
        (lower corner indices) were looked up, without building anything."""
        corners = np.asarray(cells, dtype=np.int64)[:, None, :] + _CORNERS.astype(np.int64)
        lo, hi, near = self._plan(corners.reshape(-1, 3))
        new = len(near)
        if self.nodes:
            new -= int(np.count_nonzero(np.isin(_keys(near), _keys(np.array(self.nodes)))))
        return self.box_bytes(lo, hi, len(self.nodes) + new)

    def cell_rows(self, cell: np.ndarray) -> np.ndarray:
        """Row of each corner of each cell ``(m, 3)`` (lower corner index) → ``(m, 8)``,
        materialising missing nodes."""
        corners = cell[:, None, :] + _CORNERS.astype(np.int64)
        local = corners - self._lo
        inside = self.nodes and np.all((local >= 0) & (local < self._rows.shape))
        if not (inside and (self._rows[local[..., 0], local[..., 1], local[..., 2]] >= 0).all()):
            self.materialise(corners.reshape(-1, 3))
            local = corners - self._lo
        return self._rows[local[..., 0], local[..., 1], local[..., 2]]

    def wind(self, grid: np.ndarray) -> np.ndarray:
        """World wind ``(m, 2)`` [m/s] at ``grid`` ``(m, 4)``: the wind-frame position in node
        spacings (ξ/h, η/h, ζ/h) and the frozen time ``τ/dt`` of each point; the cell's corners
        weighted by the C2 fractions :func:`smootherstep` in space, the cubic spline in time,
        periodic. The numpy form of the compiled lookup (:mod:`crane_pin.wind.kernel`), used
        without a C compiler: one gather of the 64 samples per point (2 components × 8 corners
        × 4 times), the corner and variance weights as products over the axes, matmuls."""
        cell = np.floor(grid)
        frac = grid - cell
        index = cell.astype(np.int64)
        m = len(grid)
        key = index[:, :3].tobytes()
        if key != self._last_key:  # a point stays in its cell for many integration stages
            base = self.cell_rows(index[:, :3]) * (2 * self._stride)  # (m, 8)
            self._last_base = (base[:, None, :, None] + self._component_offsets
                               + (TAPS + 1)).reshape(m, 64)  # (m, 2 × 8 × 4)
            self._last_key = key
        values = self._flat[self._last_base + (index[:, 3] % self.n)[:, None]].astype(float)
        at_t = np.matmul(values.reshape(m, 16, 4), bspline(frac[:, 3])[:, :, None])
        fs = smootherstep(frac[:, None, :3])
        weights = np.where(_CORNERS, fs, 1.0 - fs).prod(axis=2)  # (m, 8)
        uv = np.matmul(at_t.reshape(m, 2, 8), weights[:, :, None])[:, :, 0]  # (m, 2): U + u', v'
        # restore the variance the interpolation took (see _variance_moments)
        terms = np.where(_SUBSETS, 2.0 * fs * (fs - 1.0), 1.0).prod(axis=2)  # (m, 8)
        uv -= self._mean_uv
        uv /= np.sqrt(terms @ self._moments_t)
        uv += self._mean_uv
        return uv @ self.axes  # (u, v) → world
