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

Each node's coefficients come from its own seeded generator, so a node's series depends only on the
seed and its index, not on which nodes were asked for first: the lattice is infinite and is
materialised on demand (the nodes between the reference node and each node asked for).
"""

from __future__ import annotations

import math

import numpy as np

from crane_pin.exceptions import WindSpecError

#: Largest memory [bytes] the node series of one lattice may take.
MAX_LATTICE_BYTES = 512 * 2**20
#: Corner offsets of a lattice cell, (8, 3).
_CORNERS = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], dtype=bool)
#: A sample and the next one, for linear interpolation in time.
_NEXT = np.array([0, 1])
#: Node index range of the keys of :func:`_unique_nodes`: |index| < 2**19.
_KEY_BASE = 2**20
_KEY_HALF = 2**19
#: Offset that keeps the lattice indices non-negative in the seed sequence.
_INDEX_OFFSET = 2**31


def _unique_nodes(nodes: np.ndarray) -> np.ndarray:
    """The distinct rows of an integer ``(m, 3)`` array (via one int64 key: sorting rows with
    ``np.unique(axis=0)`` is two orders of magnitude slower)."""
    shifted = nodes + _KEY_HALF
    keys = np.unique((shifted[:, 0] * _KEY_BASE + shifted[:, 1]) * _KEY_BASE + shifted[:, 2])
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
        self._axes_list = self.axes.tolist()
        self._axes_t = self.axes.T.copy()
        self.nodes: list[tuple[int, int, int]] = []
        # (capacity, 2, n + 1): U + u' and v' [m/s] of each node, the first sample repeated at
        # the end so that interpolation never wraps; float32 halves the memory of a big lattice.
        # Grown by doubling, so adding nodes does not copy the old ones every time.
        self._store = np.empty((0, 2, self.n + 1), dtype=np.float32)
        self._flat = self._store.reshape(-1)
        self._lo = np.zeros(3, dtype=np.int64)
        self._rows = np.full((1, 1, 1), -1, dtype=np.int64)
        self._last_key = b""
        self._last_base = np.empty((0, 8, 2, 1), dtype=np.int64)
        self._component_offsets = np.array([0, self.n + 1])[:, None, None]
        self._few_key: tuple = ()
        self._few_base: list[list[int]] = []

    def __len__(self) -> int:
        return len(self.nodes)

    @property
    def series(self) -> np.ndarray:
        """``(nodes, 2, n + 1)`` along-wind (with the mean) and cross-wind series [m/s]."""
        return self._store[: len(self.nodes)]

    @property
    def nbytes(self) -> int:
        return int(self._store.nbytes)

    def _coefficients(self, node: tuple[int, int, int], out: np.ndarray) -> None:
        """Write a node's independent unit phasors ``Z = e^{iφ}`` into ``out`` ``(2, n_f)``."""
        if node == (0, 0, 0):
            phases = self.reference_phases
        else:
            rng = np.random.default_rng([self.seed, *(int(i) + _INDEX_OFFSET for i in node)])
            phases = rng.random(out.shape, dtype=np.float32) * np.float32(2.0 * np.pi)
        out.real = np.cos(phases)
        out.imag = np.sin(phases)

    def materialise(self, wanted: np.ndarray) -> None:
        """Add the nodes ``wanted`` ``(m, 3)`` (and those between them and the reference node).

        Only the boxes between the reference node and the new nodes are recomputed (a node's
        coefficients depend on those in its box), and only the new nodes are transformed.
        """
        have = set(self.nodes)
        closure: set[tuple[int, int, int]] = set()
        for node in {tuple(int(v) for v in row) for row in np.asarray(wanted)}:
            if node in have:
                continue
            ranges = [range(min(0, c), max(0, c) + 1) for c in node]
            closure.update((i, j, k) for i in ranges[0] for j in ranges[1] for k in ranges[2])
        new = sorted(closure - have)
        if not new:
            return
        nodes = self.nodes + new
        size = len(nodes) * (self.n + 1) * 2 * self._store.itemsize
        if size > MAX_LATTICE_BYTES:
            far = max(max(abs(c) for c in node) for node in new) * self.spacing
            raise WindSpecError(
                f"the turbulence field would need {len(nodes)} lattice nodes "
                f"({size / 2**20:.0f} MB > {MAX_LATTICE_BYTES / 2**20:.0f} MB) to reach points "
                f"{far:g} m from its reference point; use a coarser lattice (h=), a shorter "
                f"duration or points closer to the reference point"
            )
        box = sorted(closure)
        index = {node: r for r, node in enumerate(box)}
        arr = np.array(box)
        # (box nodes, 2 components, n_f); a node's coefficients are redrawn from its own seed
        # whenever a box contains it, since keeping them would cost as much as the series
        spec = np.empty((len(box), 2, self.amplitudes.shape[1]), dtype=np.complex64)
        for r, node in enumerate(box):
            self._coefficients(node, spec[r])
        # outwards along ζ, then η, then ξ: the Kronecker product of the three Markov factors;
        # above the frequency where neighbours are uncorrelated (ρ < 1e-4, far below the
        # sampling error of any coherence estimate) a node keeps its Z
        for axis in (2, 1, 0):
            band = int(np.searchsorted(-self.rho[axis], -1e-4))
            level = np.abs(arr[:, axis])
            if band == 0 or not level.any():
                continue
            rho = self.rho[axis, :band].astype(np.float32)
            sig = self.sigma_factor[axis, :band].astype(np.float32)
            for m in range(1, int(level.max()) + 1):
                child = np.flatnonzero(level == m)
                parent_nodes = arr[child]
                parent_nodes[:, axis] -= np.sign(parent_nodes[:, axis])
                parent = [index[tuple(p)] for p in parent_nodes.tolist()]
                mixed = spec[parent, :, :band]
                mixed *= rho
                own = spec[child, :, :band]
                own *= sig
                mixed += own
                spec[child, :, :band] = mixed
        fresh = spec[[index[node] for node in new]]
        fresh *= ((0.5 * self.n) * self.amplitudes).astype(np.float32)
        if len(nodes) > len(self._store):
            grown = np.empty((min(2 * len(nodes), max(len(nodes), MAX_LATTICE_BYTES // (
                (self.n + 1) * 2 * self._store.itemsize))), 2, self.n + 1), dtype=np.float32)
            grown[: len(self.nodes)] = self._store[: len(self.nodes)]
            self._store = grown
            self._flat = self._store.reshape(-1)
        block = self._store[len(self.nodes): len(nodes)]
        block[:, :, : self.n] = np.fft.irfft(fresh, self.n, axis=2)  # float32
        block[:, 0, : self.n] += np.float32(self.mean_speed)
        block[:, :, self.n] = block[:, :, 0]
        self.nodes = nodes
        arr = np.array(nodes)
        self._lo = arr.min(axis=0)
        shape = arr.max(axis=0) - self._lo + 1
        self._rows = np.full(tuple(shape), -1, dtype=np.int64)
        local = arr - self._lo
        self._rows[local[:, 0], local[:, 1], local[:, 2]] = np.arange(len(nodes))
        self._last_key = b""
        self._few_key = ()

    def cell_rows(self, cell: np.ndarray) -> np.ndarray:
        """Row of each corner of each cell ``(m, 3)`` (lower corner index) → ``(m, 8)``,
        materialising missing nodes."""
        corners = cell[:, None, :] + _CORNERS.astype(np.int64)
        local = corners - self._lo
        inside = np.all((local >= 0) & (local < self._rows.shape), axis=2).all()
        if not (inside and (self._rows[local[..., 0], local[..., 1], local[..., 2]] >= 0).all()):
            self.materialise(_unique_nodes(corners.reshape(-1, 3)))
            local = corners - self._lo
        return self._rows[local[..., 0], local[..., 1], local[..., 2]]

    def wind_few(self, grid: list[tuple[float, float, float, float]]) -> list[list[float]]:
        """:meth:`wind` for a few points in plain Python floats: the simulator asks for two to a
        handful of drag bodies per integration stage, where each numpy call would cost more than
        the arithmetic. One numpy gather fetches the 16 samples per point."""
        cells, fracs, steps = [], [], []
        for gx, gy, gz, gt in grid:
            ix, iy, iz, it = math.floor(gx), math.floor(gy), math.floor(gz), math.floor(gt)
            cells.append((ix, iy, iz))
            fracs.append((gx - ix, gy - iy, gz - iz, gt - it))
            steps.append(it % self.n)
        key = tuple(cells)
        if key != self._few_key:
            self._few_base = (self.cell_rows(np.array(cells, dtype=np.int64))
                              * (2 * (self.n + 1))).tolist()
            self._few_key = key
        stride = self.n + 1
        samples = [b + it + k for base, it in zip(self._few_base, steps, strict=True)
                   for b in base for k in (0, 1, stride, stride + 1)]
        values = self._flat[samples].tolist()
        (ex, ey), (nx, ny) = self._axes_list
        out = []
        r = 0
        for fx, fy, fz, ft in fracs:
            u = v = 0.0
            for ax in (1.0 - fx, fx):
                for ay in (1.0 - fy, fy):
                    axy = ax * ay
                    for az in (1.0 - fz, fz):
                        c = axy * az
                        u0, u1, v0, v1 = values[r: r + 4]
                        u += c * (u0 + ft * (u1 - u0))
                        v += c * (v0 + ft * (v1 - v0))
                        r += 4
            out.append([u * ex + v * nx, u * ey + v * ny])
        return out

    def wind(self, grid: np.ndarray) -> np.ndarray:
        """World wind ``(m, 2)`` [m/s] at ``grid`` ``(m, 4)``: the wind-frame position in node
        spacings (ξ/h, η/h, ζ/h) and the frozen time ``τ/dt`` of each point; trilinear in space,
        linear in time, periodic. Called at every integration stage, hence the few numpy calls:
        one gather of the 16 samples per point and one weighted sum."""
        cell = np.floor(grid)
        frac = grid - cell
        index = cell.astype(np.int64)
        key = index[:, :3].tobytes()
        if key != self._last_key:  # a point stays in its cell for many integration stages
            base = self.cell_rows(index[:, :3]) * (2 * (self.n + 1))  # (m, 8)
            self._last_base = base[:, None, :, None] + self._component_offsets  # (m, 2, 8, 1)
            self._last_key = key
        m = len(grid)
        samples = self._last_base + (index[:, 3:] % self.n + _NEXT)[:, None, None, :]
        values = self._flat[samples.reshape(m, 2, 16)]  # components × (8 corners × 2 times)
        a0, a1, a2, at = (np.stack([1.0 - frac, frac], axis=2)).transpose(1, 0, 2)
        w = (a0[:, :, None] * a1[:, None, :]).reshape(m, 4, 1) * a2[:, None, :]
        w = (w.reshape(m, 8, 1) * at[:, None, :]).reshape(m, 16, 1)
        return (self._axes_t @ (values @ w)).reshape(m, 2)  # (u, v) → world
