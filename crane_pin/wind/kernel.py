"""The lookup of the spatial turbulence field in C (every point of a call in one pass), and its
synthesis' recursion step.

:meth:`crane_pin.wind.turbulence.TurbulentWind.evaluate` is called at every integration step of a
simulation for all drag bodies and stages; in numpy its dozens of small array operations cost
~100 µs per call, in C the same arithmetic costs well under 1 µs per point. The source below is
compiled once with gcc through the project's compile cache
(:func:`crane_pin.symbolic.codegen.compile_source`) and called with :mod:`ctypes`. It does what
the numpy path (:meth:`crane_pin.wind.coherence.CoherentLattice.wind` plus the reference-point
series, kept as the fallback without a compiler) does, operation for operation:

* the frozen-turbulence transform ``[Δx, Δy, Δz, t] → [ξ/h, η/h, ζ/h, τ/dt]``;
* a point exactly at the reference point gets the point series bit for bit (the same periodic
  cubic spline as :meth:`TurbulentWind.components`, no fused multiply-adds);
* elsewhere, the 8 corner nodes weighted by the C2 fractions ``s = θ³(10 − 15θ + 6θ²)``, each
  node's series by its cubic spline in time, with the variance correction of
  :meth:`CoherentLattice._variance_moments`, rotated to the world frame.

A point whose cell has a corner without a series is reported (its cell is written out) so that
the caller materialises the nodes and calls again.

The same library holds the synthesis' independent phasors (:func:`lattice_phasors`: SplitMix64
numbers, their angle's cosine and sine, scaled) and its recursion step ``x = x·σ + parent·ρ``
(:func:`lattice_mix`, used by :class:`crane_pin.wind.coherence.CoherentLattice`): one pass over
the float32 stages instead of numpy's three, with numpy's roundings, so the nodes are the same
bit for bit with or without a compiler.
"""

from __future__ import annotations

import ctypes
import logging

from crane_pin.exceptions import SymbolicError

log = logging.getLogger(__name__)

#: Layout of the parameter vector (float64) of the C routine.
P_REFERENCE, P_GRID, P_N, P_DT, P_MEAN, P_E, P_NORMAL, P_MOMENTS_U, P_MOMENTS_V = (
    0, 3, 19, 20, 21, 22, 24, 26, 34)
P_SIZE = 42

SOURCE = r"""
#include <math.h>
#include <stdint.h>

/* Layout of prm: reference point (3), the 4x4 transform G (row-major, grid_j = sum_i x_i G_ij),
   n, dt, U, e (2), n (2), variance moments of u (8) and v (8). */
#define P_REFERENCE 0
#define P_GRID 3
#define P_N 19
#define P_DT 20
#define P_MEAN 21
#define P_E 22
#define P_NORMAL 24
#define P_MOMENTS_U 26
#define P_MOMENTS_V 34

/* Cubic B-spline weights of the coefficients at -1, 0, 1, 2 for the fraction th in [0, 1):
   the expressions and their order are those of coherence.bspline (bit for bit). */
static void bspline(double th, double *w)
{
    const double t2 = th * th, t3 = t2 * th, r = 1.0 - th;
    w[0] = r * r * r / 6.0;
    w[1] = ((3.0 * t3 - 6.0 * t2) + 4.0) / 6.0;
    w[2] = (((3.0 * t2 - 3.0 * t3) + 3.0 * th) + 1.0) / 6.0;
    w[3] = t3 / 6.0;
}

/* Returns 0 if every point was evaluated, -(i + 1) if point i is not finite (or beyond 1e12),
   else the number of points whose cell lacks a node (their lower cell corners are in cells,
   flagged in missing). series_u, series_v are the point series' spline as a polynomial per
   sample interval, 4 numbers (the sample and the coefficients of th, th^2, th^3) every 8 (u's
   and v's interleaved, TurbulentWind._fit_spline); the store's rows are the nodes' (u, v)
   B-spline coefficients,
   n + 3 each, column j holding coefficient (j - 1) mod n. */
int64_t crane_pin_lattice_wind(int64_t m, const double *times, const double *points,
                               const double *prm, const double *series_u,
                               const double *series_v, const float *store,
                               const int64_t *rows, const int64_t *box, double *out,
                               int64_t *cells, int8_t *missing)
{
    const int64_t n = (int64_t)prm[P_N];
    const double dt = prm[P_DT], mean = prm[P_MEAN];
    const double *g = prm + P_GRID;
    const double ex = prm[P_E], ey = prm[P_E + 1], nx = prm[P_NORMAL], ny = prm[P_NORMAL + 1];
    const int64_t stride = n + 3;
    int64_t absent = 0;
    for (int64_t i = 0; i < m; ++i) {
        const double t = times[i];
        const double px = points[3 * i], py = points[3 * i + 1], pz = points[3 * i + 2];
        /* finite and small enough that the cell indices fit an int64 (a cast of a larger
           double is undefined behaviour) */
        if (!(fabs(t) < 1e12 && fabs(px) < 1e12 && fabs(py) < 1e12 && fabs(pz) < 1e12))
            return -(i + 1);
        const double dx = px - prm[P_REFERENCE], dy = py - prm[P_REFERENCE + 1],
                     dz = pz - prm[P_REFERENCE + 2];
        missing[i] = 0;
        if (dx == 0.0 && dy == 0.0 && dz == 0.0) {
            /* the point series, as TurbulentWind.components and DirectionalWind.series */
            const double s = t / dt, s0 = floor(s), frac = s - s0;
            int64_t i0 = (int64_t)s0 % n;
            if (i0 < 0)
                i0 += n;
            const double *a = series_u + 8 * i0, *b = series_v + 8 * i0;
            const double u = ((a[3] * frac + a[2]) * frac + a[1]) * frac + a[0];
            const double v = ((b[3] * frac + b[2]) * frac + b[1]) * frac + b[0];
            const double ux = u * ex, uy = u * ey, vx = v * nx, vy = v * ny;
            out[2 * i] = ux + vx;
            out[2 * i + 1] = uy + vy;
            continue;
        }
        double grid[4];
        for (int j = 0; j < 4; ++j)
            grid[j] = dx * g[j] + dy * g[4 + j] + dz * g[8 + j] + t * g[12 + j];
        double f[3];
        int64_t local[3];
        int outside = 0;
        for (int a = 0; a < 3; ++a) {
            const double c = floor(grid[a]), th = grid[a] - c;
            /* the C2 fraction, coherence.smootherstep */
            f[a] = th * th * th * (th * (6.0 * th - 15.0) + 10.0);
            cells[3 * i + a] = (int64_t)c;
            local[a] = (int64_t)c - box[a];
            if (local[a] < 0 || local[a] + 1 >= box[3 + a])
                outside = 1;
        }
        const double tc = floor(grid[3]);
        double wt[4];
        bspline(grid[3] - tc, wt);
        int64_t it = (int64_t)tc % n;
        if (it < 0)
            it += n;
        double u = 0.0, v = 0.0;
        for (int corner = 0; corner < 8 && !outside; ++corner) {
            const int a = (corner >> 2) & 1, b = (corner >> 1) & 1, c = corner & 1;
            const int64_t row = rows[((local[0] + a) * box[4] + local[1] + b) * box[5]
                                     + local[2] + c];
            if (row < 0) {
                outside = 1;
                break;
            }
            /* coefficients it - 1 .. it + 2 are columns it .. it + 3 */
            const float *su = store + row * 2 * stride + it, *sv = su + stride;
            const double w = (a ? f[0] : 1.0 - f[0]) * (b ? f[1] : 1.0 - f[1])
                             * (c ? f[2] : 1.0 - f[2]);
            u += (((wt[0] * su[0] + wt[1] * su[1]) + wt[2] * su[2]) + wt[3] * su[3]) * w;
            v += (((wt[0] * sv[0] + wt[1] * sv[1]) + wt[2] * sv[2]) + wt[3] * sv[3]) * w;
        }
        if (outside) {
            missing[i] = 1;
            ++absent;
            continue;
        }
        /* restore the variance the interpolation took: subset s holds axis a if bit a is set */
        double gu = 0.0, gv = 0.0;
        for (int s = 0; s < 8; ++s) {
            double term = 1.0;
            for (int a = 0; a < 3; ++a)
                if ((s >> a) & 1)
                    term *= 2.0 * f[a] * (f[a] - 1.0);
            gu += term * prm[P_MOMENTS_U + s];
            gv += term * prm[P_MOMENTS_V + s];
        }
        u = mean + (u - mean) / sqrt(gu);
        v = v / sqrt(gv);
        out[2 * i] = u * ex + v * nx;
        out[2 * i + 1] = u * ey + v * ny;
    }
    return absent;
}

/* SplitMix64 (Steele, Lea & Flood, "Fast splittable pseudorandom number generators", OOPSLA
   2014): output e (0, 1, ...) of the generator whose state starts at key. */
static inline uint64_t splitmix64(uint64_t key, uint64_t e)
{
    uint64_t z = key + (e + 1u) * 0x9E3779B97F4A7C15ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* The lattice's independent phasors, scaled: for each of m nodes (generator key keys[g]) and
   each of width entries e (component-major, then frequency), u = (output e >> 40) 2^-24 in
   [0, 1) and out[g][e] = scale[e] (cos 2 pi u, sin 2 pi u) as two floats. The angle is reduced
   exactly to its quadrant k = round(4u) and x = (4u - k) pi/2 in [-pi/4, pi/4], where the Taylor
   polynomials of sin (to x^9) and cos (to x^10) are below float's rounding; everything is float
   arithmetic in a fixed order, so CoherentLattice's numpy fallback (coherence._phasors) gives
   the same bits. One pass instead of numpy's generator, product, cosine and sine, into the
   interleaved complex layout. */
/* float(pi / 2) and the Taylor coefficients (-1)^j / (2j + 1)!, (-1)^j / (2j)!, rounded to
   float, written exactly (hex); coherence.PHASOR_* are the same numbers */
#define PHASOR_HALF_PI 0x1.921fb6p+0f
static const float PHASOR_S[4] = {-0x1.555556p-3f, 0x1.111112p-7f, -0x1.a01a02p-13f,
                                  0x1.71de3ap-19f};
static const float PHASOR_C[5] = {-0x1p-1f, 0x1.555556p-5f, -0x1.6c16c2p-10f, 0x1.a01a02p-16f,
                                  -0x1.27e4fcp-22f};

/* an AVX2 clone beside the baseline one, picked at load time (ifunc): x86-64 with glibc only
   (other targets have no "avx2", musl and MinGW no ifunc) */
#if defined(__x86_64__) && defined(__GLIBC__)
#define PHASOR_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define PHASOR_CLONES
#endif

PHASOR_CLONES
void crane_pin_lattice_phasors(int64_t m, int64_t width, const uint64_t *keys,
                               const float *scale, float *out)
{
    for (int64_t g = 0; g < m; ++g) {
        const uint64_t key = keys[g];
        float *row = out + 2 * g * width;
        for (int64_t e = 0; e < width; ++e) {
            const float q = (float)(uint32_t)(splitmix64(key, (uint64_t)e) >> 40)
                            * 0x1p-22f;  /* 4 u */
            const float kf = (float)(int32_t)(q + 0.5f);
            const int32_t k = (int32_t)kf;
            const float x = (q - kf) * PHASOR_HALF_PI, x2 = x * x;
            const float s = x + x * x2 * (PHASOR_S[0] + x2 * (PHASOR_S[1] + x2 * (PHASOR_S[2]
                            + x2 * PHASOR_S[3])));
            const float c = 1.0f + x2 * (PHASOR_C[0] + x2 * (PHASOR_C[1] + x2 * (PHASOR_C[2]
                            + x2 * (PHASOR_C[3] + x2 * PHASOR_C[4]))));
            /* rotate by k quarter turns: (c, s), (-s, c), (-c, -s), (s, -c) */
            const float odd = (float)(k & 1), half = (float)((k >> 1) & 1);
            const float a = odd * s + (1.0f - odd) * c, b = odd * c + (1.0f - odd) * s;
            const float sign_a = 1.0f - 2.0f * (float)((k ^ (k >> 1)) & 1);
            const float sign_b = 1.0f - 2.0f * half;
            row[2 * e] = (sign_a * a) * scale[e];
            row[2 * e + 1] = (sign_b * b) * scale[e];
        }
    }
}

/* The lattice recursion's step x = x * sig + parent * rho (CoherentLattice._extend) over an
   (n0, n1, n2, width) block of float32, x and parent each with its own strides [floats] on the
   three outer axes and contiguous along width, where rho and sig are: one pass instead of
   numpy's three, with numpy's roundings (each product rounded to float, then the sum). */
void crane_pin_lattice_mix(int64_t n0, int64_t n1, int64_t n2, int64_t width, float *x,
                           const int64_t *xs, const float *parent, const int64_t *ps,
                           const float *rho, const float *sig)
{
    for (int64_t i = 0; i < n0; ++i)
        for (int64_t j = 0; j < n1; ++j)
            for (int64_t k = 0; k < n2; ++k) {
                float *row = x + i * xs[0] + j * xs[1] + k * xs[2];
                const float *from = parent + i * ps[0] + j * ps[1] + k * ps[2];
                for (int64_t m = 0; m < width; ++m) {
                    const float kept = row[m] * sig[m], carried = from[m] * rho[m];
                    row[m] = kept + carried;
                }
            }
}
"""

#: Flags: optimised (-O3 vectorises the phasor loop; without -ffast-math it keeps IEEE
#: arithmetic in the source's order), and no fused multiply-adds, so the reference point, the
#: phasors and the recursion are bit for bit the numpy arithmetic.
FLAGS = ("-O3", "-fPIC", "-shared", "-ffp-contract=off")

_LOADED: list = []


def _library() -> ctypes.CDLL | None:
    """The compiled routines (built or loaded from the cache once per process), or ``None`` if
    no C compiler works (then the numpy paths are used; logged once)."""
    if not _LOADED:
        from crane_pin.symbolic.codegen import compile_source  # loads CasADi on first use

        try:
            library = ctypes.CDLL(str(compile_source("crane_pin_lattice_wind", SOURCE,
                                                     flags=FLAGS)))
        except (SymbolicError, OSError) as exc:
            log.info("wind lattice: numpy lookup, no compiled kernel: %s",
                     str(exc).splitlines()[0])
            _LOADED.append(None)
        else:
            fn = library.crane_pin_lattice_wind
            fn.restype = ctypes.c_int64
            fn.argtypes = [ctypes.c_int64] + [ctypes.c_void_p] * 11
            mix = library.crane_pin_lattice_mix
            mix.restype = None
            mix.argtypes = [ctypes.c_int64] * 4 + [ctypes.c_void_p] * 6
            phasors = library.crane_pin_lattice_phasors
            phasors.restype = None
            phasors.argtypes = [ctypes.c_int64] * 2 + [ctypes.c_void_p] * 3
            _LOADED.append(library)
    return _LOADED[0]


def lattice_kernel() -> ctypes._CFuncPtr | None:
    """The compiled lookup, or ``None`` without a C compiler (the numpy path)."""
    library = _library()
    return None if library is None else library.crane_pin_lattice_wind


def lattice_mix() -> ctypes._CFuncPtr | None:
    """The compiled recursion step ``x = x·σ + parent·ρ``, or ``None`` without a C compiler."""
    library = _library()
    return None if library is None else library.crane_pin_lattice_mix


def lattice_phasors() -> ctypes._CFuncPtr | None:
    """The compiled scaled phasors of the lattice's nodes, or ``None`` without a C compiler."""
    library = _library()
    return None if library is None else library.crane_pin_lattice_phasors
