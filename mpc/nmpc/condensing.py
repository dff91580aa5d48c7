"""Full condensing with move blocking in hand-written C (the dense QP of :mod:`mpc.nmpc.rti`).

The QP data of one Gauss-Newton iteration comes in two parts:

* per stage, a compiled CasADi function mapped over the horizon gives the stage's linearised
  dynamics ``A_k, B_k, b_k`` (augmented state; from the RK4 Jacobian, or from the ``L`` columns
  an external ``linearize`` callback filled), its Gauss-Newton cost blocks ``Q_k = 2 C_xᵀC_x``,
  ``S_k = 2 C_vᵀC_x``, ``R_k = 2 C_vᵀC_v``, gradients ``q_k, r_k`` (the slacks' l1 weight in
  ``r_k``), the linearised path / soft rows ``D_x, D_v, c`` and the bounds of ``v_k`` and of the
  bounded states of ``x̃_{k+1}``, packed in one column per stage;
* :data:`SOURCE`, compiled once for every problem size (:func:`crane_pin.symbolic.codegen.
  compile_source`, cached by its hash) and called through :mod:`ctypes` with one array of
  pointers, condenses them into DAQP's layout; after the solve its ``mpc_expand``
  (:class:`ExpandedStep`) expands the answer to the full trajectory from the same stage columns,
  writes the multipliers back and checks the answer's KKT residual and feasibility.

Condensing (``G_k = ∂Δx̃_k/∂V``, block ``b(k)`` of stage ``k``, ``E_k`` its selection)::

    G_{k+1} = A_k G_k + B_k E_k,          e_{k+1} = A_k e_k + b_k,    e_0 = x̃(t) − x̄_0
    Λ_N = Q_N G_N,  Λ_k = Q_k G_k + S_kᵀE_k + A_kᵀ Λ_{k+1}     (Λ_k = ∂μ_k/∂V, μ the costate)
    H  = Σ_k E_kᵀ (S_k G_k + R_k E_k + B_kᵀ Λ_{k+1}),
    g  = Σ_k E_kᵀ (S_k e_k + r_k + B_kᵀ μ_{k+1}),   μ_k = Q_k e_k + q_k + A_kᵀ μ_{k+1}

in O(N nx² nV) with ``nV = nb nu + nbs ns`` (input blocks, then slack blocks; the slacks
enter neither the dynamics nor ``S_k``, so ``G_k`` and ``Λ_k`` have input columns only, and
``G_k`` only those of the blocks up to ``b(k−1)``; zeros are skipped). ``G_k`` and ``Λ_k`` are
stored transposed, one row per column of ``V``: every product is then one of a single kernel
with the many columns of ``V`` down its vector registers and a stage matrix (or its transpose,
by strides) on the other side, no transposed copy of ``A_k``; the state bounds' rows are
columns of ``G_kᵀ``. Up to four states and inputs (the 2-D crane) a path of its own keeps each
column of ``V`` one 4-vector of states instead (``small_forward`` in :data:`SOURCE`), all of a
stage's products on it sharing its broadcasts: half the instructions there. Zero blocks
found in the stage data (``Q_k``'s coupling of the augmented previous input with the model's
states, ``S_k``'s on the model's states, ``D_x``'s edge columns; ``A_k`` and ``Q_k``
checkerboards, where the two travel axes of a 3-D crane are decoupled) are left out of the
sums: those terms are exact zeros. The generated code of the same recursion as SX is
straight-line: ~3·10⁵ instructions for a 3-D crane's 11 blocks, past what gcc compiles in
reasonable time, and new for every change of a weight; this source (~1000 lines with its small-state
path and the expansion) serves every problem.

DAQP (the dense QP's solver) is called through its C API from the same library
(:data:`DAQP_SOURCE`, :class:`DaqpWorkspace`): one :mod:`ctypes` call condenses (blocked problems)
and updates and solves DAQP's workspace on these arrays, ``x`` and ``lam`` written where the
expansion reads them. casadi ships DAQP (``libdaqp.so`` and its headers); the library is
compiled against those headers, its view of DAQP's structs checked once (in a child process,
cached) on a QP of known answer, and where that fails (or with ``CRANE_PIN_DAQP=python``)
:mod:`mpc.nmpc.rti` solves with the Python ``daqp`` package instead. The LDP transform of
each update (the Hessian's factor and inverse, ``M = A R⁻¹``) and the warm start's working-set
factorisation are done by this file's own loops where DAQP's are scalar dependent chains,
checked against DAQP's own at load time. After the first step DAQP solves on the general rows
that could be active (:attr:`DaqpWorkspace.screen_reach`), the others checked at the answer."""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import json
import math
import os
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from crane_pin.exceptions import ControllerError, SymbolicError

SOURCE = r"""
#include <string.h>
#define INFB 1e30
static double clipb(double v) { return v > INFB ? INFB : (v < -INFB ? -INFB : v); }

/* an FMA (and AVX) clone beside the baseline one, picked at load time (ifunc): x86-64 with glibc
   only (as crane_pin/wind/kernel.py; "arch=haswell" would demand that very CPU model) */
#if defined(__x86_64__) && defined(__GLIBC__)
#define MPC_CLONES __attribute__((target_clones("fma", "default")))
#else
#define MPC_CLONES
#endif

/* O[:, j] (+)= M X[:, j], j < n: M (m, k) column-major with leading dimension ldm, X (k, n) with
   X[c, j] at X[c xs + j xj] (xs = 1, xj its leading dimension for a column-major X; xs its
   leading dimension, xj = 1 for the transpose of one), O (m, n) with leading dimension ldo;
   acc = 0 writes O = M X (O not read). Blocks of 4 columns of O, then a pair, then a single one,
   each down the rows in blocks of 8 rows summed in vector registers over c (GCC's vector types;
   each load of M serves every column of the block), then 4, 2 and a single one (its columns'
   sums as one vector: as scalars gcc vectorised their products alone, without the multiply-add
   of the other paths). Every entry is one chain of multiply-adds in the order of c whichever
   block it falls in, from O (or from 0 with acc = 0): the same numbers as a column-at-a-time
   loop. The condensing calls it with the rows running over the QP's variables (see
   mpc_condense) and a stage matrix, or its transpose, as X. On the 8-link chain twin's 38
   states a column-at-a-time loop alone, reloading and storing O at every c, made the
   condensing 2.6 ms CPU per step (1.5 ms so, load 2) */
typedef double mpc_v4d __attribute__((vector_size(32), aligned(8)));
typedef double mpc_v2d __attribute__((vector_size(16), aligned(8)));
#define MPC_LD(T, p) (acc ? *(T *)(p) : (T){0})
MPC_CLONES
static void gemm_acc(int m, int n, int k, const double *M, int ldm, const double *X, int xs,
                     int xj, double *O, int ldo, int acc)
{
    const size_t s1 = (size_t)xj, s2 = 2 * s1, s3 = 3 * s1;
    int j = 0, c, r;
    for (; j + 4 <= n; j += 4) {
        const double *Xj = X + (size_t)j * xj, *px;
        double *O0 = O + (size_t)j * ldo, *O1 = O0 + ldo, *O2 = O1 + ldo, *O3 = O2 + ldo;
        for (r = 0; r + 8 <= m; r += 8) {
            mpc_v4d a0 = MPC_LD(mpc_v4d, O0 + r), a1 = MPC_LD(mpc_v4d, O0 + r + 4);
            mpc_v4d b0 = MPC_LD(mpc_v4d, O1 + r), b1 = MPC_LD(mpc_v4d, O1 + r + 4);
            mpc_v4d c0 = MPC_LD(mpc_v4d, O2 + r), c1 = MPC_LD(mpc_v4d, O2 + r + 4);
            mpc_v4d d0 = MPC_LD(mpc_v4d, O3 + r), d1 = MPC_LD(mpc_v4d, O3 + r + 4);
            for (c = 0, px = Xj; c < k; c++, px += xs) {
                const double *Mc = M + (size_t)c * ldm + r;
                const mpc_v4d m0 = *(const mpc_v4d *)Mc, m1 = *(const mpc_v4d *)(Mc + 4);
                const double x0 = px[0], x1 = px[s1], x2 = px[s2], x3 = px[s3];
                a0 += m0 * x0; a1 += m1 * x0; b0 += m0 * x1; b1 += m1 * x1;
                c0 += m0 * x2; c1 += m1 * x2; d0 += m0 * x3; d1 += m1 * x3;
            }
            *(mpc_v4d *)(O0 + r) = a0; *(mpc_v4d *)(O0 + r + 4) = a1;
            *(mpc_v4d *)(O1 + r) = b0; *(mpc_v4d *)(O1 + r + 4) = b1;
            *(mpc_v4d *)(O2 + r) = c0; *(mpc_v4d *)(O2 + r + 4) = c1;
            *(mpc_v4d *)(O3 + r) = d0; *(mpc_v4d *)(O3 + r + 4) = d1;
        }
        if (r + 4 <= m) {
            mpc_v4d a0 = MPC_LD(mpc_v4d, O0 + r), b0 = MPC_LD(mpc_v4d, O1 + r);
            mpc_v4d c0 = MPC_LD(mpc_v4d, O2 + r), d0 = MPC_LD(mpc_v4d, O3 + r);
            for (c = 0, px = Xj; c < k; c++, px += xs) {
                const mpc_v4d m0 = *(const mpc_v4d *)(M + (size_t)c * ldm + r);
                a0 += m0 * px[0]; b0 += m0 * px[s1]; c0 += m0 * px[s2]; d0 += m0 * px[s3];
            }
            *(mpc_v4d *)(O0 + r) = a0; *(mpc_v4d *)(O1 + r) = b0;
            *(mpc_v4d *)(O2 + r) = c0; *(mpc_v4d *)(O3 + r) = d0;
            r += 4;
        }
        if (r + 2 <= m) {
            mpc_v2d a0 = MPC_LD(mpc_v2d, O0 + r), b0 = MPC_LD(mpc_v2d, O1 + r);
            mpc_v2d c0 = MPC_LD(mpc_v2d, O2 + r), d0 = MPC_LD(mpc_v2d, O3 + r);
            for (c = 0, px = Xj; c < k; c++, px += xs) {
                const mpc_v2d m0 = *(const mpc_v2d *)(M + (size_t)c * ldm + r);
                a0 += m0 * px[0]; b0 += m0 * px[s1]; c0 += m0 * px[s2]; d0 += m0 * px[s3];
            }
            *(mpc_v2d *)(O0 + r) = a0; *(mpc_v2d *)(O1 + r) = b0;
            *(mpc_v2d *)(O2 + r) = c0; *(mpc_v2d *)(O3 + r) = d0;
            r += 2;
        }
        if (r < m) {
            mpc_v4d a0 = {0, 0, 0, 0};
            if (acc) a0 = (mpc_v4d){O0[r], O1[r], O2[r], O3[r]};
            for (c = 0, px = Xj; c < k; c++, px += xs)
                a0 += M[(size_t)c * ldm + r] * (mpc_v4d){px[0], px[s1], px[s2], px[s3]};
            O0[r] = a0[0]; O1[r] = a0[1]; O2[r] = a0[2]; O3[r] = a0[3];
        }
    }
    if (j + 2 <= n) { /* a pair of columns (B_k's inputs, S_k's) */
        const double *Xj = X + (size_t)j * xj, *px;
        double *O0 = O + (size_t)j * ldo, *O1 = O0 + ldo;
        for (r = 0; r + 8 <= m; r += 8) {
            mpc_v4d a0 = MPC_LD(mpc_v4d, O0 + r), a1 = MPC_LD(mpc_v4d, O0 + r + 4);
            mpc_v4d b0 = MPC_LD(mpc_v4d, O1 + r), b1 = MPC_LD(mpc_v4d, O1 + r + 4);
            for (c = 0, px = Xj; c < k; c++, px += xs) {
                const double *Mc = M + (size_t)c * ldm + r;
                const mpc_v4d m0 = *(const mpc_v4d *)Mc, m1 = *(const mpc_v4d *)(Mc + 4);
                const double x0 = px[0], x1 = px[s1];
                a0 += m0 * x0; a1 += m1 * x0; b0 += m0 * x1; b1 += m1 * x1;
            }
            *(mpc_v4d *)(O0 + r) = a0; *(mpc_v4d *)(O0 + r + 4) = a1;
            *(mpc_v4d *)(O1 + r) = b0; *(mpc_v4d *)(O1 + r + 4) = b1;
        }
        if (r + 4 <= m) {
            mpc_v4d a0 = MPC_LD(mpc_v4d, O0 + r), b0 = MPC_LD(mpc_v4d, O1 + r);
            for (c = 0, px = Xj; c < k; c++, px += xs) {
                const mpc_v4d m0 = *(const mpc_v4d *)(M + (size_t)c * ldm + r);
                a0 += m0 * px[0]; b0 += m0 * px[s1];
            }
            *(mpc_v4d *)(O0 + r) = a0; *(mpc_v4d *)(O1 + r) = b0;
            r += 4;
        }
        if (r + 2 <= m) {
            mpc_v2d a0 = MPC_LD(mpc_v2d, O0 + r), b0 = MPC_LD(mpc_v2d, O1 + r);
            for (c = 0, px = Xj; c < k; c++, px += xs) {
                const mpc_v2d m0 = *(const mpc_v2d *)(M + (size_t)c * ldm + r);
                a0 += m0 * px[0]; b0 += m0 * px[s1];
            }
            *(mpc_v2d *)(O0 + r) = a0; *(mpc_v2d *)(O1 + r) = b0;
            r += 2;
        }
        if (r < m) {
            mpc_v2d a0 = {0, 0};
            if (acc) a0 = (mpc_v2d){O0[r], O1[r]};
            for (c = 0, px = Xj; c < k; c++, px += xs)
                a0 += M[(size_t)c * ldm + r] * (mpc_v2d){px[0], px[s1]};
            O0[r] = a0[0]; O1[r] = a0[1];
        }
        j += 2;
    }
    if (j < n) { /* the last column: a vector, or an odd column count */
        const double *Xj = X + (size_t)j * xj, *px;
        double *O0 = O + (size_t)j * ldo;
        for (r = 0; r + 8 <= m; r += 8) {
            mpc_v4d a0 = MPC_LD(mpc_v4d, O0 + r), a1 = MPC_LD(mpc_v4d, O0 + r + 4);
            for (c = 0, px = Xj; c < k; c++, px += xs) {
                const double *Mc = M + (size_t)c * ldm + r, x0 = *px;
                a0 += *(const mpc_v4d *)Mc * x0;
                a1 += *(const mpc_v4d *)(Mc + 4) * x0;
            }
            *(mpc_v4d *)(O0 + r) = a0; *(mpc_v4d *)(O0 + r + 4) = a1;
        }
        if (r + 4 <= m) {
            mpc_v4d a0 = MPC_LD(mpc_v4d, O0 + r);
            for (c = 0, px = Xj; c < k; c++, px += xs)
                a0 += *(const mpc_v4d *)(M + (size_t)c * ldm + r) * *px;
            *(mpc_v4d *)(O0 + r) = a0;
            r += 4;
        }
        if (r + 2 <= m) {
            mpc_v2d a0 = MPC_LD(mpc_v2d, O0 + r);
            for (c = 0, px = Xj; c < k; c++, px += xs)
                a0 += *(const mpc_v2d *)(M + (size_t)c * ldm + r) * *px;
            *(mpc_v2d *)(O0 + r) = a0;
            r += 2;
        }
        if (r < m) {
            double a = acc ? O0[r] : 0;
            for (c = 0, px = Xj; c < k; c++, px += xs) a += M[(size_t)c * ldm + r] * *px;
            O0[r] = a;
        }
    }
}
#undef MPC_LD

/* the tail of a dot product of length len past its whole blocks of 4 (i = len & ~3, at most 3
   terms, in order), written out: as a loop gcc vectorised it again, ~20 instructions for 2 terms */
#define MPC_TAIL(s, a, b, i, len) do { \
        if ((i) < (len)) { s += (a)[i] * (b)[i]; \
            if ((i) + 1 < (len)) { s += (a)[(i) + 1] * (b)[(i) + 1]; \
                if ((i) + 2 < (len)) s += (a)[(i) + 2] * (b)[(i) + 2]; } } } while (0)

/* sum of a[i] b[i] in four partial sums, lane l of a vector register summing the i = l mod 4,
   the tail into lane 0, then (s0 + s1) + (s2 + s3) (DAQP's dot products are one dependent chain
   of adds; written as four scalar sums, gcc kept them scalar) */
static inline double dot4(const double *a, const double *b, int len)
{
    const int l4 = len & ~3;
    mpc_v4d s = {0, 0, 0, 0};
    int i;
    for (i = 0; i < l4; i += 4) s += *(const mpc_v4d *)(a + i) * *(const mpc_v4d *)(b + i);
    double s0 = s[0];
    MPC_TAIL(s0, a, b, l4, len);
    return (s0 + s[1]) + (s[2] + s[3]);
}

/* o[r s] += v[r], r < n: a column added to a row of a matrix of leading dimension s */
static void add_column(int n, const double *v, double *o, int s)
{
    for (int r = 0; r < n; r++, o += s) *o += v[r];
}

/* o[c] += sum_r A[r, c] v[r] for r, c < n (A column-major, leading dimension lda): each a chain
   of multiply-adds in the order of r, as gemm_acc's (not vectorised: gcc's in-order vector
   reduction multiplies and adds apart); 0.16M instructions of the shipyard gantry's step as
   gemm_acc's single-row path, which packs four entries of X per term */
MPC_CLONES __attribute__((optimize("no-tree-vectorize")))
static void gemv_t(int n, const double *A, int lda, const double *v, double *o)
{
    int c = 0, r;
    for (; c + 4 <= n; c += 4) { /* four chains sharing the loads of v */
        const double *A0 = A + (size_t)c * lda, *A1 = A0 + lda, *A2 = A1 + lda, *A3 = A2 + lda;
        double s0 = o[c], s1 = o[c + 1], s2 = o[c + 2], s3 = o[c + 3];
        for (r = 0; r < n; r++) {
            const double vr = v[r];
            s0 += A0[r] * vr; s1 += A1[r] * vr; s2 += A2[r] * vr; s3 += A3[r] * vr;
        }
        o[c] = s0; o[c + 1] = s1; o[c + 2] = s2; o[c + 3] = s3;
    }
    for (; c < n; c++) {
        const double *Ac = A + (size_t)c * lda;
        double s = o[c];
        for (r = 0; r < n; r++) s += Ac[r] * v[r];
        o[c] = s;
    }
}

/* 1 when M's leading n x n block (leading dimension ld) is a checkerboard, M[r, c] = 0 where
   r + c is odd (the shipped 3-D cranes' A_k and Q_k: their two travel axes decoupled, their
   states interleaved); compared four at a time under a mask (as a scalar loop, strided or
   masked, it cost more than the products it saves) */
typedef long long mpc_v4l __attribute__((vector_size(32), aligned(8)));
MPC_CLONES
static int checkered(const double *M, int ld, int n)
{
    const mpc_v4l odd = {0, -1, 0, -1}, even = {-1, 0, -1, 0};
    mpc_v4l nz = {0, 0, 0, 0};
    int r, c;
    if (n < 2) return 0;
    if (n == 8) { /* the 3-D cranes' eight states: unrolled */
        for (c = 0; c < 8; c++) {
            const double *Mc = M + (size_t)c * ld;
            const mpc_v4l mask = c & 1 ? even : odd;
            nz |= ((*(const mpc_v4d *)Mc != 0.0) | (*(const mpc_v4d *)(Mc + 4) != 0.0)) & mask;
        }
        return !(nz[0] | nz[1] | nz[2] | nz[3]);
    }
    for (c = 0; c < n; c++) {
        const double *Mc = M + (size_t)c * ld;
        const mpc_v4l mask = c & 1 ? even : odd;
        for (r = 0; r + 4 <= n; r += 4) nz |= (*(const mpc_v4d *)(Mc + r) != 0.0) & mask;
        for (; r < n; r++)
            if ((r ^ c) & 1 && Mc[r] != 0.0) return 0;
    }
    return !(nz[0] | nz[1] | nz[2] | nz[3]);
}

/* O (+)= M X for an n x n X (leading dimension ldx; X's transpose with tr), m rows of O: a
   checkered X (chk) in two products, over the even and over the odd indices, a quarter of the
   terms each (those left out are zeros: the same numbers) */
static inline __attribute__((always_inline)) void gemm_sq(
    int m, int n, const double *M, int ldm, const double *X, int ldx, int tr, int chk,
    double *O, int ldo, int acc)
{
    const int xs = tr ? ldx : 1, xj = tr ? 1 : ldx;
    if (!chk) {
        gemm_acc(m, n, n, M, ldm, X, xs, xj, O, ldo, acc);
        return;
    }
    gemm_acc(m, (n + 1) / 2, (n + 1) / 2, M, 2 * ldm, X, 2 * xs, 2 * xj, O, 2 * ldo, acc);
    gemm_acc(m, n / 2, n / 2, M + ldm, 2 * ldm, X + 1 + ldx, 2 * xs, 2 * xj, O + ldo, 2 * ldo,
             acc);
}

/* 1 when Q (nx x nx, column-major, symmetric) couples none of the states below nxd with one
   from nxd on (the shipped cranes' Q_k: the augmented previous input is weighted on its own) */
static int splits(const double *Q, int nx, int nxd)
{
    int r, c, nz = 0;
    for (c = nxd; c < nx; c++)
        for (r = 0; r < nxd; r++) nz |= Q[r + (size_t)c * nx] != 0.0;
    return !nz;
}

/* O[j, :] (+)= G[j, :] Q for j < ng (G and O with leading dimension ldg, Q nx x nx symmetric)
   and o (+)= Q e (e, o of nx): G's columns from nxd on (the augmented states) are zero outside
   its rows pb..pb+nu-1 (the last input block they follow), so a Q that splits (qs, splits())
   is two products, the second on those nu rows alone; the terms left out are zeros: the same
   numbers */
static void gq(int ng, int nx, int nxd, int nu, int pb, int qs, const double *Q,
               const double *G, int ldg, double *O, int acc, const double *e, double *o)
{
    int c;
    if (!qs) {
        if (ng) gemm_acc(ng, nx, nx, G, ldg, Q, 1, nx, O, ldg, acc);
        gemm_acc(nx, 1, nx, Q, nx, e, 1, nx, o, nx, 1);
        return;
    }
    if (ng) gemm_sq(ng, nxd, G, ldg, Q, nx, 0, checkered(Q, nx, nxd), O, ldg, acc);
    gemm_acc(nxd, 1, nxd, Q, nx, e, 1, nx, o, nx, 1);
    if (nxd == nx) return;
    const double *Q2 = Q + nxd + (size_t)nxd * nx;
    if (!acc)
        for (c = nxd; c < nx; c++) memset(O + (size_t)c * ldg, 0, sizeof(double) * (size_t)ng);
    if (ng)
        gemm_acc(nu, nx - nxd, nx - nxd, G + pb + (size_t)nxd * ldg, ldg, Q2, 1, nx,
                 O + pb + (size_t)nxd * ldg, ldg, 1);
    gemm_acc(nx - nxd, 1, nx - nxd, Q2, nx, e + nxd, 1, nx, o + nxd, nx, 1);
}

/* o[i] = 0, i < n, as a loop of stores instead of memset's rep stosb (in valgrind one
   instruction per byte: 9k of the shipyard gantry's expansion and check per step; not checked
   as CPU time) */
__attribute__((noinline, optimize("no-tree-loop-distribute-patterns")))
static void zero(double *o, int n)
{
    const mpc_v2d z0 = {0, 0};
    int i = 0;
    for (; i + 8 <= n; i += 8) {
        *(mpc_v2d *)(o + i) = z0; *(mpc_v2d *)(o + i + 2) = z0;
        *(mpc_v2d *)(o + i + 4) = z0; *(mpc_v2d *)(o + i + 6) = z0;
    }
    for (; i < n; i++) o[i] = 0.0;
}

/* The small-state path (nx <= 4 states, augmented ones included, and nu <= 4 inputs; the 2-D
   crane's 4 states): G_kᵀ and Λ_kᵀ row-major, each column j of V one 4-vector of states
   (padding lanes 0), so that a whole row of every stage product is one vector register and
   all of a stage's products on row j share its broadcasts. On the general path at nx = 4 the
   ~40 short gemm_acc calls per stage (k = 4 terms, 1..40 rows, their 8/4/2/1-row leftovers)
   cost ~2.5x the multiply-adds they do (~155k instructions per step for ~42k multiply-adds on
   the 2-D benchmark with unit blocks). The stage matrices are taken dense over all nx states
   (their structural zeros, which the general path skips, give exact zero terms): every entry
   is the same chain of multiply-adds in the same order as on the general path, so the same
   numbers (bar the sign of a zero). */

/* lanes l < n of p[l s] (the others 0), n <= 4: four lanes written out (as a loop over them
   gcc built the vector in memory, ~40 instructions), fewer through a zeroed array (their
   register form, vmovq from a register, is one valgrind 3.19 cannot run) */
static inline __attribute__((always_inline)) mpc_v4d ld4(const double *p, int n, int s)
{
    if (n == 4) return s == 1 ? *(const mpc_v4d *)p : (mpc_v4d){p[0], p[s], p[2 * s], p[3 * s]};
    double t[4] = {0, 0, 0, 0};
    for (int l = 0; l < n; l++) t[l] = p[(size_t)l * s];
    return *(const mpc_v4d *)t;
}

/* forward: e_{k+1} = b_k + A_k e_k and G_{k+1}ᵀ's rows j < ncn (G[4 j + r] = G_{k+1}[r, j]):
   Σ_c G_k[c, j] A_k[:, c] for the rows of G_kᵀ written, 0 for the new block's, then B_kᵀ */
static inline __attribute__((always_inline)) void small_forward_n(
    int N, int nx, int nu, int ns, int oB, int ob, const int *ublk, const double *st, double *G,
    double *E, int gs)
{
    int k, j, c, a, ncol = 0;
    for (k = 0; k < N; k++) {
        const double *Ak = st + (size_t)k * ns, *Bk = Ak + oB, *bk = Ak + ob;
        const double *Gk = G + (size_t)k * gs, *ek = E + (size_t)k * 4;
        double *Gn = G + (size_t)(k + 1) * gs, *en = E + (size_t)(k + 1) * 4;
        const int off = ublk[k] * nu, ncn = off + nu;
        mpc_v4d ac[4], s = ld4(bk, nx, 1);
        for (c = 0; c < 4; c++) ac[c] = c < nx ? ld4(Ak + (size_t)c * nx, nx, 1)
                                               : (mpc_v4d){0, 0, 0, 0};
        for (c = 0; c < 4; c++) s += ac[c] * ek[c];
        *(mpc_v4d *)en = s;
#pragma GCC unroll 2 /* the loop's counter and pointers: ~6 instructions a row */
        for (j = 0; j < ncol; j++) {
            const double *gj = Gk + 4 * j;
            mpc_v4d o = {0, 0, 0, 0};
            for (c = 0; c < 4; c++) o += ac[c] * gj[c];
            *(mpc_v4d *)(Gn + 4 * j) = o;
        }
        for (; j < ncn; j++) { /* not a memset (gcc made these one or two stores a call) */
            double *gn = Gn + 4 * j;
            gn[0] = gn[1] = gn[2] = gn[3] = 0.0;
        }
        for (a = 0; a < nu; a++) *(mpc_v4d *)(Gn + 4 * (off + a)) += ld4(Bk + a * nx, nx, 1);
        ncol = ncn;
    }
}

__attribute__((optimize("no-tree-loop-distribute-patterns"))) MPC_CLONES
static void small_forward(int N, int nx, int nu, int ns, int oB, int ob, const int *ublk,
                          const double *st, double *G, double *E, int gs)
{
    /* nx = 4 (the 2-D crane) with its loops over the states unrolled */
    if (nx == 4) small_forward_n(N, 4, nu, ns, oB, ob, ublk, st, G, E, gs);
    else small_forward_n(N, nx, nu, ns, oB, ob, ublk, st, G, E, gs);
}

/* rows j0 <= j < j1 of stage k's backward products (see small_stage): Λ_kᵀ's row j, and H's
   entries of row j in the input columns of b(k), from Λ_{k+1}ᵀ's row and, with wg, G_kᵀ's; with
   lo also H's mirror entries (j's block before b(k): copies of these) */
static inline __attribute__((always_inline)) void small_rows(
    int j0, int j1, int wg, int lo, int nu, int off, int nV, const mpc_v4d *ar, const mpc_v4d *qr,
    const double *bt, const double *sq, const double *Lam, const double *Gk, double *Lam2,
    double *H)
{
    double *Hc = H + (size_t)off * nV;
    int j, c, a;
#pragma GCC unroll 2 /* the loop's counter and pointers: ~6 instructions a row */
    for (j = j0; j < j1; j++) {
        const double *lj = Lam + 4 * j, *gj = Gk + 4 * j;
        mpc_v4d o = {0, 0, 0, 0};
        for (c = 0; c < 4; c++) o += ar[c] * lj[c];
        if (wg)
            for (c = 0; c < 4; c++) o += qr[c] * gj[c];
        *(mpc_v4d *)(Lam2 + 4 * j) = o;
        for (a = 0; a < nu; a++) {
            double h = Hc[j + (size_t)a * nV];
            for (c = 0; c < 4; c++) h += bt[4 * a + c] * lj[c];
            if (wg)
                for (c = 0; c < 4; c++) h += sq[4 * a + c] * gj[c];
            Hc[j + (size_t)a * nV] = h;
            if (lo) H[off + a + (size_t)j * nV] = h;
        }
    }
}

/* backward, stage k: Λ_kᵀ's rows j < nl (Lam2) from Λ_{k+1}ᵀ's (Lam) and G_kᵀ's (rows j < nck),
   H's input columns of b(k) on those rows, then S_kᵀ into Λ_kᵀ's rows of b(k), μ_k and g's
   input entries: the sums of the general path (mpc_condense) in its order, per entry
   Λ_{k+1}ᵀ A_k then G_kᵀ Q_k then S_kᵀ, H's entries from their value through Λ_{k+1}ᵀ B_k then
   G_kᵀ S_kᵀ. H's entries in b(k)'s rows left of its block are written with them (where
   mpc_condense's mirror loop copied them, 5 instructions an entry): those of b(k)'s columns
   are final after its last stage (its R_k entries are in the diagonal block) */
static inline __attribute__((always_inline)) void small_stage_n(
    int nx, int nu, int nv, int nl, int nck, int off, int nV, const double *Ak, const double *Bk,
    const double *Qk, const double *Sk, const double *qk, const double *rk, const double *Lam,
    const double *Gk, const double *ek, const double *mu, double *Lam2, double *mu2, double *H,
    double *g)
{
    mpc_v4d ar[4], qr[4], m;
    double bt[16] = {0}, sq[16] = {0}; /* B_k[c, a], S_k[a, c] at 4 a + c, padded with 0 */
    int c, a;
    for (c = 0; c < 4; c++) {
        const int in = c < nx;
        ar[c] = in ? ld4(Ak + c, nx, nx) : (mpc_v4d){0, 0, 0, 0}; /* row c of A_k */
        qr[c] = in ? ld4(Qk + c, nx, nx) : (mpc_v4d){0, 0, 0, 0}; /* row c of Q_k */
    }
    for (a = 0; a < nu; a++)
        for (c = 0; c < nx; c++) {
            bt[4 * a + c] = Bk[c + a * nx];
            sq[4 * a + c] = Sk[a + c * nv];
        }
    /* g's inputs: dot4 of the same numbers as the general path's (S_k's row a is sq's) */
    for (a = 0; a < nu; a++)
        g[off + a] += rk[a] + dot4(Bk + a * nx, mu, nx) + dot4(sq + 4 * a, ek, nx);
    /* H's entries as scalar chains (one vector over the inputs cost a vector built from
       scalars per row, for nu = 1 no fewer multiply-adds); the rows in four runs, with G_kᵀ
       (j < nck) or not, left of b(k) (j < off) or not (tests in the loop, with a loop over a
       variable nu, cost ~14 of a row's ~60 instructions) */
    const int s1 = nck < off ? nck : off, s2 = off < nl ? (off > nck ? off : nck) : nl;
    small_rows(0, s1, 1, 1, nu, off, nV, ar, qr, bt, sq, Lam, Gk, Lam2, H);
    small_rows(s1, nck, 1, 0, nu, off, nV, ar, qr, bt, sq, Lam, Gk, Lam2, H);
    small_rows(nck, s2, 0, 1, nu, off, nV, ar, qr, bt, sq, Lam, Gk, Lam2, H);
    small_rows(s2 > nck ? s2 : nck, nl, 0, 0, nu, off, nV, ar, qr, bt, sq, Lam, Gk, Lam2, H);
    for (a = 0; a < nu; a++) *(mpc_v4d *)(Lam2 + 4 * (off + a)) += ld4(Sk + a, nx, nv);
    /* μ_k = q_k + A_kᵀ μ_{k+1} + Q_k e_k (gemv_t's chains, then gq's) */
    m = ld4(qk, nx, 1);
    for (c = 0; c < 4; c++) m += ar[c] * mu[c];
    for (c = 0; c < nx; c++) m += ld4(Qk + (size_t)c * nx, nx, 1) * ek[c];
    *(mpc_v4d *)mu2 = m;
}

MPC_CLONES
static void small_stage(int nx, int nu, int nv, int nl, int nck, int off, int nV,
                        const double *Ak, const double *Bk, const double *Qk, const double *Sk,
                        const double *qk, const double *rk, const double *Lam, const double *Gk,
                        const double *ek, const double *mu, double *Lam2, double *mu2, double *H,
                        double *g)
{
    /* nx = 4, nu = 1 (the 2-D crane) with its loops over the states and inputs unrolled */
    if (nx == 4 && nu == 1)
        small_stage_n(4, 1, nv, nl, nck, off, nV, Ak, Bk, Qk, Sk, qk, rk, Lam, Gk, ek, mu, Lam2,
                      mu2, H, g);
    else
        small_stage_n(nx, nu, nv, nl, nck, off, nV, Ak, Bk, Qk, Sk, qk, rk, Lam, Gk, ek, mu,
                      Lam2, mu2, H, g);
}

/* backward start: Λ_Nᵀ = G_Nᵀ Q_N (its n rows) and μ_N = q_N + Q_N e_N */
static inline __attribute__((always_inline)) void small_term_n(
    int nx, int n, const double *QN, const double *qN, const double *GN, const double *eN,
    double *Lam, double *mu)
{
    mpc_v4d qr[4], m = ld4(qN, nx, 1);
    int j, c;
    for (c = 0; c < 4; c++) qr[c] = c < nx ? ld4(QN + c, nx, nx) : (mpc_v4d){0, 0, 0, 0};
#pragma GCC unroll 2 /* the loop's counter and pointers: ~6 instructions a row */
    for (j = 0; j < n; j++) {
        const double *gj = GN + 4 * j;
        mpc_v4d o = {0, 0, 0, 0};
        for (c = 0; c < 4; c++) o += qr[c] * gj[c];
        *(mpc_v4d *)(Lam + 4 * j) = o;
    }
    for (c = 0; c < nx; c++) m += ld4(QN + (size_t)c * nx, nx, 1) * eN[c];
    *(mpc_v4d *)mu = m;
}

MPC_CLONES
static void small_term(int nx, int n, const double *QN, const double *qN, const double *GN,
                       const double *eN, double *Lam, double *mu)
{
    /* nx = 4 (the 2-D crane) with its loops over the states unrolled */
    if (nx == 4) small_term_n(4, n, QN, qN, GN, eN, Lam, mu);
    else small_term_n(nx, n, QN, qN, GN, eN, Lam, mu);
}

/* the small path's bounded-state rows of A (row k (nc + nf) + nc + i: state fin[i] of
   x̃_{k+1}, G_{k+1}ᵀ's entries j < ncn of that state, strided by 4, then zeros): the rows zeroed
   in 32-byte stores (cloned for them; the nf rows of a stage are consecutive, and without path
   rows all of A: one run), then the copies two entries a store; not vectorised further (gcc's
   vectorizer split and peeled these loops: ~150 instructions a row of 40 entries on the 2-D
   benchmark, as many as mpc_condense's strided scalar copies and call of zero) */
__attribute__((noinline, optimize("no-tree-loop-distribute-patterns", "no-tree-vectorize")))
MPC_CLONES
static void small_state_rows(int N, int nu, int nV, int nc, int nf, const int *ublk,
                             const int *fin, const double *G, int gs, double *A)
{
    const mpc_v4d z4 = {0, 0, 0, 0};
    const int runs = nc ? N : 1, nz = nc ? nf * nV : N * nf * nV, nz4 = nz & ~3;
    int k, i, j;
    for (k = 0; k < runs; k++) {
        double *Az = A + ((size_t)k * (nc + nf) + nc) * nV;
#pragma GCC unroll 4
        for (j = 0; j < nz4; j += 4) *(mpc_v4d *)(Az + j) = z4;
        for (; j < nz; j++) Az[j] = 0.0;
    }
    for (k = 0; k < N; k++) {
        const int ncn = (ublk[k] + 1) * nu, n2 = ncn & ~1;
        for (i = 0; i < nf; i++) {
            const double *q = G + (size_t)(k + 1) * gs + fin[i];
            double *Ar = A + ((size_t)k * (nc + nf) + nc + i) * nV;
#pragma GCC unroll 2
            for (j = 0; j < n2; j += 2) *(mpc_v2d *)(Ar + j) = (mpc_v2d){q[4 * j], q[4 * j + 4]};
            if (j < ncn) Ar[j] = q[4 * j];
        }
    }
}

/* p: pointers, see mpc/nmpc/condensing.py (CondensedQP._pointers) */
int mpc_condense(void **p)
{
    const int *d = (const int *)p[0];
    const int N = d[0], nx = d[1], nv = d[2], nc = d[4], nf = d[5], nV = d[6], ns = d[8];
    const int nrow = d[7], nu = d[11], nUc = d[12]; /* inputs of v_k, input columns of V */
    /* the states A_k acts on: A_k's other rows and columns are zero (the augmented previous
       input u_{k-1} enters no dynamics and follows from B_k alone) */
    const int nxd = d[3] > 0 && d[3] < nx ? d[3] : nx;
    const int *ublk = (const int *)p[1], *fin = (const int *)p[2], *lamidx = (const int *)p[3];
    const int *scol = (const int *)p[24]; /* column of stage k's first slack */
    const double *st = (const double *)p[4], *term = (const double *)p[5];
    const double *z = (const double *)p[6];
    const double *lbc = (const double *)p[7], *ubc = (const double *)p[8];
    const double *xlb = (const double *)p[9], *xub = (const double *)p[10];
    double *G = (double *)p[11], *E = (double *)p[12], *Lam = (double *)p[13];
    double *Lam2 = (double *)p[14], *mu = (double *)p[15], *mu2 = (double *)p[16];
    double *H = (double *)p[17], *g = (double *)p[18], *A = (double *)p[19];
    double *bu = (double *)p[20], *bl = (double *)p[21];
    int *sense = (int *)p[22];
    double *Ts = (double *)p[23], *cv = (double *)p[25]; /* S_kᵀ's input columns, row constants */
    const int ix0 = d[9], iw0 = d[10];
    const int oB = nx * nx, ob = oB + nx * nv, oQ = ob + nx, oS = oQ + nx * nx;
    const int oR = oS + nv * nx, oq = oR + nv * nv, orr = oq + nx, oDx = orr + nv;
    const int oDv = oDx + nc * nx, oc = oDv + nc * nv, oxf = oc + nc, olv = oxf + nf;
    const int ouv = olv + nv;
    /* the small-state path (see small_forward): G_kᵀ, Λ_kᵀ, e_k and μ_k in 4-vectors */
    const int small = nx <= 4 && nu <= 4, ex = small ? 4 : nx;
    const int gs = ex * nUc; /* one G_kᵀ: the slacks do not enter the dynamics */
    int k, i, j, r, c, a, col[nv];
    char chk[N]; /* A_k checkered */
    /* G_k and Λ_k are kept transposed (nUc x nx, column-major): every product below is one of
       gemm_acc with the QP's columns as its rows and a stage matrix, or its transpose, as X;
       the state bounds' rows are columns of G_kᵀ, and H gets its input blocks' columns */
    /* forward: e_k and G_{k+1}ᵀ = G_kᵀ A_kᵀ + E_kᵀ B_kᵀ (only the rows of the blocks up to
       b(k) are written, the only ones read) */
    for (r = 0; r < nx; r++) E[r] = z[ix0 + r] - z[iw0 + r];
    for (; r < ex; r++) E[r] = 0.0; /* e_0's padding lanes: their terms must be 0 */
    int ncol = 0; /* rows of G_kᵀ (columns of V) written */
    if (small) small_forward(N, nx, nu, ns, oB, ob, ublk, st, G, E, gs);
    for (k = 0; k < N && !small; k++) {
        const double *Ak = st + (size_t)k * ns, *Bk = Ak + oB, *bk = Ak + ob;
        const double *Gk = G + (size_t)k * gs, *ek = E + (size_t)k * nx;
        double *Gn = G + (size_t)(k + 1) * gs, *en = E + (size_t)(k + 1) * nx;
        const int off = ublk[k] * nu, ncn = off + nu;
        for (r = 0; r < nx; r++) en[r] = bk[r];
        /* A_k's leading nxd x nxd block */
        gemm_acc(nxd, 1, nxd, Ak, nx, ek, 1, nx, en, nx, 1);
        chk[k] = (char)checkered(Ak, nx, nxd);
        if (ncol) gemm_sq(ncol, nxd, Gk, nUc, Ak, nx, 1, chk[k], Gn, nUc, 0);
        for (r = 0; r < nx; r++)
            for (j = r < nxd ? ncol : 0; j < ncn; j++) Gn[j + (size_t)r * nUc] = 0.0;
        for (a = 0; a < nu; a++) add_column(nx, Bk + a * nx, Gn + off + a, nUc);
        ncol = ncn;
    }
    /* backward: Λ, μ, H, g (H's input columns of block b(k) from stage k; the lower triangle is
       mirrored below) */
    const double *QN = term, *qN = term + nx * nx;
    if (small) {
        small_term(nx, nUc, QN, qN, G + (size_t)N * gs, E + (size_t)N * ex, Lam, mu);
    } else {
        for (r = 0; r < nx; r++) mu[r] = qN[r];
        gq(nUc, nx, nxd, nu, ublk[N - 1] * nu, splits(QN, nx, nxd), QN, G + (size_t)N * gs,
           nUc, Lam, 0, E + (size_t)N * nx, mu);
    }
    zero(H, nV * nV); /* memset's rep stosb: 13k instructions in valgrind at nV = 40 */
    zero(g, nV);
    /* the small path's stages: R_k's terms and the slacks' r_k here, the rest in small_stage; a
       loop of its own (as a branch of the general one its spills and tests were ~150
       instructions a stage on the 2-D benchmark), one input and no slack written out */
    for (k = N - 1; k >= 0 && small; k--) {
        const double *Ak = st + (size_t)k * ns, *Rk = Ak + oR, *rk = Ak + orr;
        const int off = ublk[k] * nu, nck = k ? (ublk[k - 1] + 1) * nu : 0;
        if (nv == 1 && nu == 1) {
            H[off + (size_t)off * nV] += Rk[0];
        } else {
            for (a = 0; a < nv; a++) col[a] = a < nu ? off + a : scol[k] + a - nu;
            for (a = 0; a < nv; a++) {
                if (a >= nu) g[col[a]] += rk[a];
                for (c = 0; c < nv; c++) H[col[a] + (size_t)col[c] * nV] += Rk[a + c * nv];
            }
        }
        small_stage(nx, nu, nv, off + nu, nck, off, nV, Ak, Ak + oB, Ak + oQ, Ak + oS,
                    Ak + oq, rk, Lam, G + (size_t)k * gs, E + (size_t)k * ex, mu, Lam2, mu2, H,
                    g);
        double *t = Lam; Lam = Lam2; Lam2 = t;
        t = mu; mu = mu2; mu2 = t;
    }
    for (k = N - 1; k >= 0 && !small; k--) {
        const double *Ak = st + (size_t)k * ns, *Bk = Ak + oB, *Qk = Ak + oQ, *Sk = Ak + oS;
        const double *Rk = Ak + oR, *qk = Ak + oq, *rk = Ak + orr;
        const double *Gk = G + (size_t)k * gs, *ek = E + (size_t)k * ex;
        /* only the input columns of the blocks up to b(k) are needed from here on */
        const int off = ublk[k] * nu, nck = k ? (ublk[k - 1] + 1) * nu : 0, nl = off + nu;
        const int pb = k ? ublk[k - 1] * nu : 0;
        for (a = 0; a < nv; a++) col[a] = a < nu ? off + a : scol[k] + a - nu;
        /* S_k's rows as columns (its slack rows are zero), and whether they reach the
           dynamic states */
        int sdyn = 0;
        for (a = 0; a < nu; a++)
            for (r = 0; r < nx; r++) {
                Ts[r + a * nx] = Sk[a + r * nv];
                sdyn |= r < nxd && Ts[r + a * nx] != 0.0;
            }
        /* B_k's slack columns are zero: r_k alone for a slack */
        for (a = 0; a < nv; a++) {
            if (a >= nu) g[col[a]] += rk[a];
            else g[col[a]] += rk[a] + dot4(Bk + a * nx, mu, nx) + dot4(Ts + a * nx, ek, nx);
            for (c = 0; c < nv; c++) H[col[a] + (size_t)col[c] * nV] += Rk[a + c * nv];
        }
        /* H's input columns of b(k), rows j < nl: += Λ_{k+1}ᵀ B_k + G_kᵀ S_kᵀ (G_kᵀ's augmented
           columns only on the rows of b(k-1), see gq) */
        gemm_acc(nl, nu, nx, Lam, nUc, Bk, 1, nx, H + (size_t)off * nV, nV, 1);
        if (nck && sdyn)
            gemm_acc(nck, nu, nx, Gk, nUc, Ts, 1, nx, H + (size_t)off * nV, nV, 1);
        else if (nck && nxd < nx)
            gemm_acc(nu, nu, nx - nxd, Gk + pb + (size_t)nxd * nUc, nUc, Ts + nxd, 1, nx,
                     H + pb + (size_t)off * nV, nV, 1);
        /* Λ_kᵀ = Λ_{k+1}ᵀ A_k + G_kᵀ Q_k + E_kᵀ S_k;  μ_k = A_kᵀ μ_{k+1} + Q_k e_k + q_k */
        gemm_sq(nl, nxd, Lam, nUc, Ak, nx, 0, chk[k], Lam2, nUc, 0);
        for (c = nxd; c < nx; c++) memset(Lam2 + (size_t)c * nUc, 0, sizeof(double) * (size_t)nl);
        for (r = 0; r < nx; r++) mu2[r] = qk[r];
        gemv_t(nxd, Ak, nx, mu, mu2);
        gq(nck, nx, nxd, nu, pb, splits(Qk, nx, nxd), Qk, Gk, nUc, Lam2, 1, ek, mu2);
        for (a = 0; a < nu; a++) add_column(nx, Ts + a * nx, Lam2 + off + a, nUc);
        double *t = Lam; Lam = Lam2; Lam2 = t;
        t = mu; mu = mu2; mu2 = t;
    }
    /* the input part's lower triangle from its upper one; inside a diagonal block, and where
       slacks are involved (their entries are summed in both triangles), the mean of both */
    for (j = 0; j < nV && small && nu == 1 && nV > nUc; j++) {
        /* the small path with one input: no block past j's own entry, the input part written
           by small_stage; the means with the slack columns alone (rows i >= nUc) */
        double *Hj = H + (size_t)j * nV;
        for (i = j + 1 > nUc ? j + 1 : nUc; i < nV; i++)
            Hj[i] = H[j + (size_t)i * nV] = 0.5 * (Hj[i] + H[j + (size_t)i * nV]);
    }
    for (j = 0; j < nV && !(small && nu == 1); j++) {
        /* rows i > j of column j: the mean up to the end of j's block (be), copies up to the
           slacks (ce), the mean from there (a slack column: the mean throughout); split so that
           the loop needs no division (10k of the 2-D benchmark's condensing) */
        const int be = j < nUc ? (j / nu + 1) * nu : j + 1, ce = j < nUc ? nUc : j + 1;
        double *Hj = H + (size_t)j * nV;
        for (i = j + 1; i < be; i++)
            Hj[i] = H[j + (size_t)i * nV] = 0.5 * (Hj[i] + H[j + (size_t)i * nV]);
        if (small) i = ce; /* written by small_stage */
#pragma GCC unroll 4
        for (; i < ce; i++) Hj[i] = H[j + (size_t)i * nV];
        for (; i < nV; i++) Hj[i] = H[j + (size_t)i * nV] = 0.5 * (Hj[i] + H[j + (size_t)i * nV]);
    }
    /* simple bounds: per column the tightest of its stages */
    for (i = 0; i < nV; i++) { bl[i] = -INFB; bu[i] = INFB; }
    for (k = 0; k < N; k++) {
        const double *lv = st + (size_t)k * ns + olv, *uv = st + (size_t)k * ns + ouv;
        double *bli = bl + (size_t)ublk[k] * nu, *bui = bu + (size_t)ublk[k] * nu;
        /* inputs, then slacks: no test per entry of which it is */
        for (a = 0; a < nu; a++) {
            if (lv[a] > bli[a]) bli[a] = lv[a];
            if (uv[a] < bui[a]) bui[a] = uv[a];
        }
        for (; a < nv; a++) {
            const int cl = scol[k] + a - nu;
            if (lv[a] > bl[cl]) bl[cl] = lv[a];
            if (uv[a] < bu[cl]) bu[cl] = uv[a];
        }
    }
    for (i = 0; i < nV; i++) { bl[i] = clipb(bl[i]); bu[i] = clipb(bu[i]); }
    /* general rows, row-major (the columns of a column-major (nV, nrow) matrix): [path and soft
       rows of k, bounded states of k+1] */
    int row = 0;
    if (small) small_state_rows(N, nu, nV, nc, nf, ublk, fin, G, gs, A);
    for (k = 0; k < N; k++) {
        const double *sk = st + (size_t)k * ns, *Dx = sk + oDx, *Dv = sk + oDv, *ck = sk + oc;
        const double *xf = sk + oxf;
        const double *Gk = G + (size_t)k * gs, *ek = E + (size_t)k * ex;
        const double *Gn = G + (size_t)(k + 1) * gs, *en = E + (size_t)(k + 1) * ex;
        const int nck = k ? (ublk[k - 1] + 1) * nu : 0, ncn = (ublk[k] + 1) * nu;
        double *Ar = A + (size_t)row * nV;
        if (nc) {
            /* D_x,k's nonzero columns c0..c1-1 (the terms left out are zeros) */
            int c0 = 0, c1 = nx;
            for (; c0 < nx; c0++) {
                for (r = 0; r < nc && Dx[r + c0 * nc] == 0.0; r++) {}
                if (r < nc) break;
            }
            for (; c1 > c0; c1--) {
                for (r = 0; r < nc && Dx[r + (c1 - 1) * nc] == 0.0; r++) {}
                if (r < nc) break;
            }
            for (a = 0; a < nv; a++) col[a] = a < nu ? ublk[k] * nu + a : scol[k] + a - nu;
            for (r = 0; r < nc; r++) cv[r] = ck[r];
            const int nk = c1 - c0, j0 = nk ? nck : 0;
            if (nk) {
                gemm_acc(nc, 1, nk, Dx + c0 * nc, nc, ek + c0, 1, nx, cv, nc, 1);
                if (nck && !small)
                    gemm_acc(nck, nc, nk, Gk + (size_t)c0 * nUc, nUc, Dx + c0 * nc, nc, 1, Ar, nV,
                             0);
                /* small path: G_kᵀ row-major, gemm_acc's chains entry by entry */
                for (r = 0; r < nc && small; r++)
                    for (j = 0; j < nck; j++) {
                        double s = 0.0;
                        for (c = c0; c < c1; c++) s += Gk[4 * j + c] * Dx[r + c * nc];
                        Ar[(size_t)r * nV + j] = s;
                    }
            }
            for (r = 0; r < nc; r++) {
                double *Arr = Ar + (size_t)r * nV;
                zero(Arr + j0, nV - j0);
                for (a = 0; a < nv; a++) Arr[col[a]] += Dv[r + a * nc];
                bl[nV + row + r] = clipb(lbc[r] - cv[r]);
                bu[nV + row + r] = clipb(ubc[r] - cv[r]);
            }
            row += nc;
        }
        for (i = 0; i < nf; i++, row++) {
            const int s = fin[i];
            if (!small) { /* the small path's in small_state_rows */
                Ar = A + (size_t)row * nV;
                memcpy(Ar, Gn + (size_t)s * nUc, sizeof(double) * (size_t)ncn);
                zero(Ar + ncn, nV - ncn);
            }
            const double c0 = xf[i] + en[s];
            bl[nV + row] = clipb(xlb[i] - c0);
            bu[nV + row] = clipb(xub[i] - c0);
        }
    }
    /* DAQP's working set from the (shifted) multipliers: 1 upper, 3 lower, 0 inactive */
    for (i = 0; i < nV + nrow; i++) {
        const double l = lamidx[i] >= 0 ? z[lamidx[i]] : 0.0;
        sense[i] = l != 0.0 ? (l < 0.0 ? 3 : 1) : 0;
    }
    return row == nrow ? 0 : -1;
}

/* the largest of m and |v|; NaN once either is NaN, whatever comes after (a NaN answer must not
   pass as converged: the caller's isfinite test rejects it) */
static double amax(double m, double v)
{
    v = v < 0 ? -v : v;
    return (v <= m || m != m) ? m : v;
}

/* the dot products of rows r0..r0+3 of A (leading dimension ld) with x (x = NULL: each row with
   itself), each the very sum dot4 forms (lane l of row r's partial sums in lane r of vector t_l,
   the tail into t_0, then (t_0 + t_1) + (t_2 + t_3)): one load of x serves four rows */
static inline __attribute__((always_inline)) void dot4_rows4(const double *A, int ld,
                                                            const double *x, int len, mpc_v4d *o)
{
    const int l4 = len & ~3;
    const double *a0 = A, *a1 = a0 + ld, *a2 = a1 + ld, *a3 = a2 + ld;
    mpc_v4d s0 = {0, 0, 0, 0}, s1 = s0, s2 = s0, s3 = s0;
    int i;
    for (i = 0; i < l4; i += 4) {
        const mpc_v4d b0 = *(const mpc_v4d *)(a0 + i), b1 = *(const mpc_v4d *)(a1 + i);
        const mpc_v4d b2 = *(const mpc_v4d *)(a2 + i), b3 = *(const mpc_v4d *)(a3 + i);
        if (x) {
            const mpc_v4d xv = *(const mpc_v4d *)(x + i);
            s0 += b0 * xv; s1 += b1 * xv; s2 += b2 * xv; s3 += b3 * xv;
        } else {
            s0 += b0 * b0; s1 += b1 * b1; s2 += b2 * b2; s3 += b3 * b3;
        }
    }
    mpc_v4d t0 = {s0[0], s1[0], s2[0], s3[0]}, t1 = {s0[1], s1[1], s2[1], s3[1]};
    mpc_v4d t2 = {s0[2], s1[2], s2[2], s3[2]}, t3 = {s0[3], s1[3], s2[3], s3[3]};
    for (; i < len; i++) {
        const mpc_v4d c = {a0[i], a1[i], a2[i], a3[i]};
        if (x) t0 += c * x[i];
        else t0 += c * c;
    }
    *o = (t0 + t1) + (t2 + t3);
}

/* lanewise max(v, 0), 0 for a NaN lane (as the scalar v > 0 ? v : 0.0) */
#define MPC_POS4(v) ((mpc_v4d)((mpc_v4l)(v) & ((v) > 0.0)))

/* lanewise max of m and v for lanes without NaN (the bound violations: never NaN) */
#define MPC_MAX4(m, v) ((mpc_v4d)(((mpc_v4l)(m) & ~((v) > (m))) | ((mpc_v4l)(v) & ((v) > (m)))))

/* amax(m, v[i] - w[i]) over i < n (w = NULL: amax(m, v[i])), amax's result, NaN-sticky: four
   lanes at a time while no NaN comes (a max of non-negative numbers does not depend on their
   order), the scalar loop from the start once one did (its NaN, whichever comes first) */
static inline __attribute__((always_inline)) double amax_all(double m, const double *v,
                                                             const double *w, int n)
{
    const mpc_v4l abs = {0x7fffffffffffffffLL, 0x7fffffffffffffffLL, 0x7fffffffffffffffLL,
                         0x7fffffffffffffffLL};
    mpc_v4d mv = {0, 0, 0, 0};
    mpc_v4l nan = {0, 0, 0, 0};
    int i;
    for (i = 0; i + 4 <= n; i += 4) {
        mpc_v4d a = *(const mpc_v4d *)(v + i);
        if (w) a -= *(const mpc_v4d *)(w + i);
        nan |= a != a;
        const mpc_v4d b = (mpc_v4d)((mpc_v4l)a & abs);
        mv = MPC_MAX4(mv, b);
    }
    if ((nan[0] | nan[1] | nan[2] | nan[3]) || m != m) {
        for (i = 0; i < n; i++) m = amax(m, w ? v[i] - w[i] : v[i]);
        return m;
    }
    m = amax(amax(amax(amax(m, mv[0]), mv[1]), mv[2]), mv[3]);
    for (; i < n; i++) m = amax(m, w ? v[i] - w[i] : v[i]);
    return m;
}

/* The KKT check of a dense QP's answer in DAQP's layout (H symmetric, A row-major (nrow, nV),
   bounds and multipliers [simple; general]): out[0] = |H x + g + lam_x + Aᵀ lam_a|∞ / (1 +
   |g|∞), out[2] = the largest bound or row violation (stat: nV scratch); inlined into its
   callers, so that dot4 runs in their clone. H's rows and the general rows four at a time
   (dot4_rows4, the violations in vector lanes: a max of non-negative numbers, never NaN, does not
   depend on its order), the Aᵀ lam_a terms row after row as before: the same numbers as
   row-at-a-time dot4 */
static inline __attribute__((always_inline)) void kkt_check(
    int nV, int nrow, const double *H, const double *g, const double *A, const double *bu,
    const double *bl, const double *x, const double *lam, double *stat, double *out)
{
    double kkt = 0.0, gmax, prim = 0.0;
    mpc_v4d pv = {0, 0, 0, 0};
    int i, r, c, q;
    for (i = 0; i + 4 <= nV; i += 4) {
        mpc_v4d hx;
        dot4_rows4(H + (size_t)i * nV, nV, x, nV, &hx);
        const mpc_v4d xi = *(const mpc_v4d *)(x + i);
        *(mpc_v4d *)(stat + i) = (*(const mpc_v4d *)(g + i) + *(const mpc_v4d *)(lam + i)) + hx;
        const mpc_v4d lo = *(const mpc_v4d *)(bl + i) - xi, hi = xi - *(const mpc_v4d *)(bu + i);
        const mpc_v4d plo = MPC_POS4(lo), phi = MPC_POS4(hi);
        pv = MPC_MAX4(pv, plo);
        pv = MPC_MAX4(pv, phi);
    }
    for (; i < nV; i++) {
        stat[i] = g[i] + lam[i] + dot4(H + (size_t)i * nV, x, nV);
        prim = amax(prim, bl[i] - x[i] > 0 ? bl[i] - x[i] : 0.0);
        prim = amax(prim, x[i] - bu[i] > 0 ? x[i] - bu[i] : 0.0);
    }
    gmax = amax_all(0.0, g, NULL, nV);
    for (r = 0; r + 4 <= nrow; r += 4) {
        const double *Ar = A + (size_t)r * nV;
        mpc_v4d ax;
        dot4_rows4(Ar, nV, x, nV, &ax);
        const mpc_v4d l = *(const mpc_v4d *)(lam + nV + r);
        const mpc_v4l act = l != 0.0;
        if (act[0] | act[1] | act[2] | act[3])
            for (q = 0; q < 4; q++)
                if (l[q] != 0.0)
                    for (c = 0; c < nV; c++) stat[c] += Ar[(size_t)q * nV + c] * l[q];
        const mpc_v4d lo = *(const mpc_v4d *)(bl + nV + r) - ax;
        const mpc_v4d hi = ax - *(const mpc_v4d *)(bu + nV + r);
        const mpc_v4d plo = MPC_POS4(lo), phi = MPC_POS4(hi);
        pv = MPC_MAX4(pv, plo);
        pv = MPC_MAX4(pv, phi);
    }
    for (q = 0; q < 4; q++) prim = amax(prim, pv[q]);
    for (; r < nrow; r++) {
        const double *Ar = A + (size_t)r * nV, l = lam[nV + r], ax = dot4(Ar, x, nV);
        if (l != 0.0)
            for (c = 0; c < nV; c++) stat[c] += Ar[c] * l;
        prim = amax(prim, bl[nV + r] - ax > 0 ? bl[nV + r] - ax : 0.0);
        prim = amax(prim, ax - bu[nV + r] > 0 ? ax - bu[nV + r] : 0.0);
    }
    kkt = amax_all(kkt, stat, NULL, nV);
    out[0] = kkt / (1.0 + gmax);
    out[2] = prim;
}

/* rows r .. r + 7 of dn = b + A dx + B v, and with w = 2 or 4 the w rows after them in the same
   pass over the columns (w = 0: none); see stage_step */
static inline __attribute__((always_inline)) void stage_rows8(
    int n, int nv, const double *A, const double *B, const double *b, const double *dx,
    const double *v, double *dn, int r, int w)
{
    mpc_v4d s0 = *(const mpc_v4d *)(b + r), s1 = *(const mpc_v4d *)(b + r + 4), s2 = {0, 0, 0, 0};
    mpc_v2d h2 = {0, 0};
    int c;
    if (w == 4) s2 = *(const mpc_v4d *)(b + r + 8);
    if (w == 2) h2 = *(const mpc_v2d *)(b + r + 8);
    for (c = 0; c < n + nv; c++) {
        const double *Mc = c < n ? A + (size_t)c * n + r : B + (size_t)(c - n) * n + r;
        const double xc = c < n ? dx[c] : v[c - n];
        s0 += *(const mpc_v4d *)Mc * xc; s1 += *(const mpc_v4d *)(Mc + 4) * xc;
        if (w == 4) s2 += *(const mpc_v4d *)(Mc + 8) * xc;
        if (w == 2) h2 += *(const mpc_v2d *)(Mc + 8) * xc;
    }
    *(mpc_v4d *)(dn + r) = s0; *(mpc_v4d *)(dn + r + 4) = s1;
    if (w == 4) *(mpc_v4d *)(dn + r + 8) = s2;
    if (w == 2) *(mpc_v2d *)(dn + r + 8) = h2;
}

/* dn = b + A dx + B v (A (n, n), B (n, nv) column-major): each entry the chain b + A[:, 0] dx_0 +
   .. + B[:, nv-1] v_{nv-1} in the order of the columns, rows in blocks of 8 in vector registers
   (the last with the 2 or 4 rows after it, as the shipyard gantry's 10 and 12 states), then 4,
   2 and 1. The old loop skipped the columns of a zero dx_c or v_a: a term A[r, c] 0 changes
   none of the sums (bar a -0 sum becoming +0, or an infinite A[r, c]) */
static inline __attribute__((always_inline)) void stage_step(
    int n, int nv, const double *A, const double *B, const double *b, const double *dx,
    const double *v, double *dn)
{
    const int w = n % 8 == 2 || n % 8 == 4 ? n % 8 : 0, n8 = n - n % 8;
    int r = 0, c;
    for (; r + 8 < n8; r += 8) stage_rows8(n, nv, A, B, b, dx, v, dn, r, 0);
    if (r + 8 == n8) {
        if (w == 4) stage_rows8(n, nv, A, B, b, dx, v, dn, r, 4);
        else if (w == 2) stage_rows8(n, nv, A, B, b, dx, v, dn, r, 2);
        else stage_rows8(n, nv, A, B, b, dx, v, dn, r, 0);
        r = n8 + w;
    }
    for (; r + 4 <= n; r += 4) {
        mpc_v4d s0 = *(const mpc_v4d *)(b + r);
        for (c = 0; c < n; c++) s0 += *(const mpc_v4d *)(A + (size_t)c * n + r) * dx[c];
        for (c = 0; c < nv; c++) s0 += *(const mpc_v4d *)(B + (size_t)c * n + r) * v[c];
        *(mpc_v4d *)(dn + r) = s0;
    }
    for (; r + 2 <= n; r += 2) {
        mpc_v2d s0 = *(const mpc_v2d *)(b + r);
        for (c = 0; c < n; c++) s0 += *(const mpc_v2d *)(A + (size_t)c * n + r) * dx[c];
        for (c = 0; c < nv; c++) s0 += *(const mpc_v2d *)(B + (size_t)c * n + r) * v[c];
        *(mpc_v2d *)(dn + r) = s0;
    }
    for (; r < n; r++) {
        double s = b[r];
        for (c = 0; c < n; c++) s += A[(size_t)c * n + r] * dx[c];
        for (c = 0; c < nv; c++) s += B[(size_t)c * n + r] * v[c];
        dn[r] = s;
    }
}

/* the stage loop of mpc_expand where order is one run (order[j] = j, shifted: out and z point
   at w's first entry of that run): the copies contiguous, and inlined with the 2-D crane's
   nx = 4, nv = nu = 1 its stage loops unrolled (the scattered loop, counters and index loads, was
   ~200 of a stage's instructions there for 5 entries and 5 multiply-adds) */
static inline __attribute__((always_inline)) void expand_run(
    int N, int nx, int nv, int nu, int ns, const int *ublk, const int *scol, const double *st,
    const double *x, const double *z, double *out, double *dx, double *dn, double *v)
{
    const int oB = nx * nx, ob = oB + nx * nv, n = nx + nv;
    int k, r, a;
    for (k = 0; k < N; k++) {
        const double *Ak = st + (size_t)k * ns, *Bk = Ak + oB, *bk = Ak + ob;
        const double *xu = x + (size_t)ublk[k] * nu, *xs = x + scol[k] - nu;
        const double *zk = z + (size_t)k * n;
        double *ok = out + (size_t)k * n;
        for (r = 0; r < nx; r++) ok[r] = zk[r] + dx[r];
        for (a = 0; a < nu; a++) v[a] = xu[a];
        for (; a < nv; a++) v[a] = xs[a];
        for (a = 0; a < nv; a++) ok[nx + a] = zk[nx + a] + v[a];
        stage_step(nx, nv, Ak, Bk, bk, dx, v, dn);
        double *t = dx; dx = dn; dn = t;
    }
    for (r = 0; r < nx; r++) out[(size_t)N * n + r] = z[(size_t)N * n + r] + dx[r];
}

/* The expansion of a condensed answer (p: see ExpandedStep._pointers): w+ = w + Δw with Δx̃ by
   the forward recursion Δx̃_{k+1} = A_k Δx̃_k + B_k v_k + b_k from the stage columns, the QP's
   multipliers written to those of the NLP, max|Δw|, and the KKT check of the QP answer: out =
   [w+; lam_x+; lam_g+; kkt; max|Δw|; prim] (as the CasADi post of mpc/nmpc/rti.py) */
MPC_CLONES /* its dot4 in vector registers (the baseline clone emulates them) */
int mpc_expand(void **p)
{
    const int *d = (const int *)p[0];
    const int N = d[0], nx = d[1], nv = d[2], nu = d[3], nV = d[4], nrow = d[5], ns = d[6];
    const int nw = d[7], nlam = d[8], npair = d[9], ix0 = d[10];
    const int *ublk = (const int *)p[1], *scol = (const int *)p[2], *order = (const int *)p[3];
    const int *dst = (const int *)p[4], *src = (const int *)p[5];
    const double *st = (const double *)p[6], *z = (const double *)p[7];
    const double *H = (const double *)p[8], *g = (const double *)p[9];
    const double *A = (const double *)p[10], *bu = (const double *)p[11];
    const double *bl = (const double *)p[12], *x = (const double *)p[13];
    const double *lam = (const double *)p[14];
    double *out = (double *)p[15], *dx = (double *)p[16], *dn = dx + nx, *v = dn + nx;
    double *stat = v + nv;
    const int oB = nx * nx, ob = oB + nx * nv, nord = N * (nx + nv) + nx, o0 = order[0];
    int k, r, a, i, j = 0, run = 1;
    double dmax = 0.0;
    /* the transcriptions' w is [x̃_0, v_0, x̃_1, .., x̃_N] in that order: one run of indices */
    for (i = 1; i < nord; i++) run &= order[i] == o0 + i;
    if (!run || o0 != 0 || nord != nw) memcpy(out, z, sizeof(double) * (size_t)nw);
    for (r = 0; r < nx; r++) dx[r] = z[ix0 + r] - z[order[r]];
    if (run && nx == 4 && nv == 1 && nu == 1)
        expand_run(N, 4, 1, 1, ns, ublk, scol, st, x, z + o0, out + o0, dx, dn, v);
    else if (run)
        expand_run(N, nx, nv, nu, ns, ublk, scol, st, x, z + o0, out + o0, dx, dn, v);
    else {
        for (k = 0; k < N; k++) {
            const double *Ak = st + (size_t)k * ns, *Bk = Ak + oB, *bk = Ak + ob;
            const double *xu = x + (size_t)ublk[k] * nu, *xs = x + scol[k] - nu;
#pragma GCC unroll 4 /* as the multipliers' copy below */
            for (r = 0; r < nx; r++, j++) out[order[j]] = z[order[j]] + dx[r];
            for (a = 0; a < nu; a++) v[a] = xu[a];
            for (; a < nv; a++) v[a] = xs[a];
            for (a = 0; a < nv; a++, j++) out[order[j]] = z[order[j]] + v[a];
            stage_step(nx, nv, Ak, Bk, bk, dx, v, dn);
            double *t = dx; dx = dn; dn = t;
        }
        for (r = 0; r < nx; r++, j++) out[order[j]] = z[order[j]] + dx[r];
    }
    dmax = amax_all(dmax, out, z, nw);
    zero(out + nw, nlam);
    /* unrolled: the loop's counter and branch were 2 of its 7 instructions per entry */
#pragma GCC unroll 4
    for (i = 0; i < npair; i++) out[dst[i]] = lam[src[i]];
    kkt_check(nV, nrow, H, g, A, bu, bl, x, lam, stat, out + nw + nlam);
    out[nw + nlam + 1] = dmax;
    return 0;
}

/* kkt_check for a QP condensed by CasADi (mpc/nmpc/rti.py, DAQP's C path), after its answer:
   p = [dims (nV, nrow), H, g, A, bu, bl, x, lam, out (kkt, -, prim), stat (nV scratch)] */
MPC_CLONES
int mpc_kkt(void **p)
{
    const int *d = (const int *)p[0];
    kkt_check(d[0], d[1], (const double *)p[1], (const double *)p[2], (const double *)p[3],
              (const double *)p[4], (const double *)p[5], (const double *)p[6],
              (const double *)p[7], (double *)p[9], (double *)p[8]);
    return 0;
}
"""

#: DAQP through its C API, appended to :data:`SOURCE` in :func:`daqp_library`: one call
#: condenses (when the problem is blocked) and updates and solves DAQP's workspace, so that the
#: QP of an iteration never passes through Python. The library's functions are looked up with
#: ``dlopen``/``dlsym`` in casadi's ``libdaqp.so`` itself (RTLD_LOCAL): the Python ``daqp``
#: package, loaded in the same process, carries another DAQP version under the same symbol
#: names, with another workspace layout.
DAQP_SOURCE = r"""
#include <dlfcn.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include "api.h"
#include "utils.h"

static struct {
    int (*setup)(DAQPProblem *, DAQPWorkspace *, c_float *);
    int (*update)(const int, DAQPWorkspace *);
    void (*solve)(DAQPResult *, DAQPWorkspace *);
    void (*ldp2qp)(DAQPWorkspace *);
    void (*extract)(DAQPResult *, DAQPWorkspace *);
    void (*reset)(DAQPWorkspace *);
    int (*activate)(DAQPWorkspace *);
    void (*free_work)(DAQPWorkspace *);
    void (*free_ldp)(DAQPWorkspace *);
    int (*update_Rinv)(DAQPWorkspace *);
    void (*update_M)(DAQPWorkspace *, const int);
    void (*normalize_M)(DAQPWorkspace *);
    void (*update_v)(c_float *, DAQPWorkspace *, const int);
    void (*normalize_Rinv)(DAQPWorkspace *);
    void (*update_d)(DAQPWorkspace *);
    void (*pivot_last)(DAQPWorkspace *);
    void (*default_settings)(DAQPSettings *);
} api;
static int fast_update; /* update_all and activate, once mpc_daqp_check_update agreed */

/* the functions of the DAQP library at path; 0, or -1 with the reason in err */
int mpc_daqp_load(const char *path, char *err, int nerr)
{
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) { snprintf(err, (size_t)nerr, "%s", dlerror()); return -1; }
#define SYM(f, name) if (!(*(void **)&api.f = dlsym(h, name))) { \
        snprintf(err, (size_t)nerr, "%s: no symbol %s", path, name); return -1; }
    SYM(setup, "setup_daqp") SYM(update, "update_ldp") SYM(solve, "daqp_solve")
    SYM(ldp2qp, "ldp2qp_solution") SYM(extract, "daqp_extract_result")
    SYM(reset, "reset_daqp_workspace") SYM(activate, "activate_constraints")
    SYM(free_work, "free_daqp_workspace") SYM(free_ldp, "free_daqp_ldp")
    SYM(update_Rinv, "update_Rinv") SYM(update_M, "update_M") SYM(normalize_M, "normalize_M")
    SYM(update_v, "update_v") SYM(normalize_Rinv, "normalize_Rinv") SYM(update_d, "update_d")
    SYM(pivot_last, "pivot_last") SYM(default_settings, "daqp_default_settings")
#undef SYM
    return 0;
}

/* the header's exit flags and update masks, for the Python side to check against its own */
void mpc_daqp_constants(int *out)
{
    out[0] = EXIT_OPTIMAL; out[1] = EXIT_SOFT_OPTIMAL; out[2] = EXIT_ITERLIMIT;
    out[3] = UPDATE_Rinv; out[4] = UPDATE_M; out[5] = UPDATE_v; out[6] = UPDATE_d;
    out[7] = UPDATE_sense;
}

/* DAQPSettings in the order of condensing.DAQP_SETTINGS; NaN keeps the library's default */
static void apply_settings(DAQPSettings *s, const double *v)
{
    double *d[] = {&s->primal_tol, &s->dual_tol, &s->zero_tol, &s->pivot_tol,
                   &s->progress_tol, NULL, NULL, &s->fval_bound, &s->eps_prox, &s->eta_prox,
                   &s->rho_soft, &s->rel_subopt, &s->abs_subopt};
    int i;
    for (i = 0; i < 13; i++) {
        if (isnan(v[i])) continue;
        if (i == 5) s->cycle_tol = (int)v[i];
        else if (i == 6) s->iter_limit = (int)v[i];
        else *d[i] = v[i];
    }
}

/* room after a workspace: should the library's struct be larger than the header's (a build
   with SOFT_WEIGHTS), its setup writes there, and the layout check below catches it */
#define WORK_PAD 512

/* MPC_CLONES: see SOURCE */
#define UPDATE_ALL (UPDATE_Rinv | UPDATE_M | UPDATE_v | UPDATE_d | UPDATE_sense)

/* columns c0..c0 + 4 nv - 1 (nv = 1, 2) of 4 rows of M = A U (gemm_upper), summed in vector
   registers over r < the block's last column: each broadcast of A_kr serves nv FMAs, each load of
   U four; the block's columns at and beyond n stored one by one (M's rows are n apart) */
static inline __attribute__((always_inline)) void gemm_upper_block(
    const int nv, const double *const *a, double *const *o, int n, const double *U, int ldu,
    int c0)
{
    const int rend = c0 + 4 * nv < n ? c0 + 4 * nv : n, ncol = rend - c0;
    mpc_v4d s[4][2] = {{{0}}};
    int r, q, v, j;
    for (r = 0; r < rend; r++) {
        const mpc_v4d *u = (const mpc_v4d *)(U + (size_t)r * ldu + c0);
#pragma GCC unroll 4
        for (q = 0; q < 4; q++)
#pragma GCC unroll 2
            for (v = 0; v < nv; v++) s[q][v] += a[q][r] * u[v];
    }
#pragma GCC unroll 4
    for (q = 0; q < 4; q++) {
        if (ncol == 4 * nv) {
#pragma GCC unroll 2
            for (v = 0; v < nv; v++) *(mpc_v4d *)(o[q] + c0 + 4 * v) = s[q][v];
        } else {
            for (j = 0; j < ncol; j++) o[q][c0 + j] = s[q][j >> 2][j & 3];
        }
    }
}

/* M = A U for the general rows, U = Rinv as a dense row-major upper triangle (ldu >= n columns, a
   multiple of 4, zeros below the diagonal and right of column n): blocks of 4 rows x 8 columns,
   then 4 columns where ldu - c0 = 4 (gemm_upper_block); each entry one chain of multiply-adds in
   the order of r. A short last row block repeats its last row (the same values to the same
   place). DAQP's update_M forms each entry by a scalar loop that stores at every term (a 3-D
   crane's 320 x 26 rows: ~60 % of DAQP's time per step); the 2 x 4 blocks of scalar sums this
   replaces gcc vectorised across r (shuffles, no FMA): 60k instructions a call on the 2-D
   crane's 22 x 40 rows, 12 per vector multiply-add. An FMA clone where the CPU has it (ifunc) */
MPC_CLONES
static void gemm_upper(int mA, int n, const double *A, const double *U, int ldu, double *M)
{
    int k, c0, q;
    for (k = 0; k < mA; k += 4) {
        const double *a[4];
        double *o[4];
        for (q = 0; q < 4; q++) {
            const int row = k + q < mA ? k + q : mA - 1;
            a[q] = A + (size_t)row * n;
            o[q] = M + (size_t)row * n;
        }
        for (c0 = 0; c0 + 8 <= ldu; c0 += 8) gemm_upper_block(2, a, o, n, U, ldu, c0);
        if (c0 < n) gemm_upper_block(1, a, o, n, U, ldu, c0);
    }
}

/* columns c..c + 3 of a row h of n entries, those at and beyond n 0 (never read past the row) */
static inline __attribute__((always_inline)) mpc_v4d load_row4(const double *h, int c, int n)
{
    mpc_v4d x = {0, 0, 0, 0};
    int j;
    if (c + 4 <= n) return *(const mpc_v4d *)(h + c);
    for (j = 0; c + j < n; j++) x[j] = h[c + j];
    return x;
}

/* row i of R (own_rinv) in the columns jb..jb + 4 nv - 1, nv <= 8: H_ij (+ eps on the diagonal)
   - sum_k<i R_ki R_kj summed in registers in the order of k, each broadcast of R_ki serving nv
   FMAs, then over R_ii. The block that holds the diagonal (first) comes first and gives R_ii =
   *d, its entries left of the diagonal (vector spill, summed from H's lower triangle) stored as
   0, which the inverse and gemm_upper sum over. -1 at a pivot <= 0 or NaN, the row not stored */
static inline __attribute__((always_inline)) int chol_block(const int nv, double *U, int ldu,
                                                           const double *Hi, int n, int i,
                                                           int jb, int first, double eps,
                                                           double *d)
{
    double *Ui = U + (size_t)i * ldu;
    mpc_v4d a[8];
    int k, v;
    if (jb + 4 * nv <= n) {
#pragma GCC unroll 8
        for (v = 0; v < nv; v++) a[v] = *(const mpc_v4d *)(Hi + jb + 4 * v);
    } else {
#pragma GCC unroll 8
        for (v = 0; v < nv; v++) a[v] = load_row4(Hi, jb + 4 * v, n);
    }
    if (first) a[0][i - jb] += eps;
#pragma GCC unroll 2
    for (k = 0; k < i; k++) {
        const double *Uk = U + (size_t)k * ldu + jb, f = Uk[i - jb];
#pragma GCC unroll 8
        for (v = 0; v < nv; v++) a[v] -= f * *(const mpc_v4d *)(Uk + 4 * v);
    }
    if (first) {
        static const mpc_v4l keep[4] = {{-1, -1, -1, -1}, {0, -1, -1, -1}, {0, 0, -1, -1},
                                        {0, 0, 0, -1}}; /* the lanes from the diagonal on */
        const double p = a[0][i - jb];
        if (!(p > 0)) return -1;
        *d = sqrt(p);
        a[0] = (mpc_v4d)((mpc_v4l)(a[0] / *d) & keep[i - jb]);
        a[0][i - jb] = *d;
    } else {
        a[0] /= *d;
    }
#pragma GCC unroll 8
    for (v = 1; v < nv; v++) a[v] /= *d;
#pragma GCC unroll 8
    for (v = 0; v < nv; v++) *(mpc_v4d *)(Ui + jb + 4 * v) = a[v];
    return 0;
}

/* row i of X = R^-1 (own_rinv) in the columns c0..c0 + 4 nv - 1, nv <= 8, right of the blocks
   still to do in row i (they read R_ik for k < c0 only, so X goes in place): -X_ii sum_k>i R_ik
   X_kj summed in registers in the order of k, each broadcast of R_ik serving every vector whose
   columns it reaches (X_kj = 0 for j < k: the rows k < c0 all of them, then from the s-th group
   of 4 rows on the vectors s..), into U and Ri (row i of the packed Rinv, from its diagonal; a
   vector left of the diagonal spills into row i - 1, written after this one; the entries at and
   beyond n one by one) */
static inline __attribute__((always_inline)) void inv_block(const int nv, double *U, int ldu,
                                                           int n, int i, int c0, double inv,
                                                           double *Ri)
{
    double *Ui = U + (size_t)i * ldu;
    const int inside = c0 + 4 * nv <= n; /* no column at or beyond n: vector stores only */
    mpc_v4d a[8];
    int k, v, s, j;
#pragma GCC unroll 8
    for (v = 0; v < nv; v++) a[v] = (mpc_v4d){0, 0, 0, 0};
#pragma GCC unroll 2
    for (k = i + 1; k < c0; k++) {
        const double f = Ui[k], *Xk = U + (size_t)k * ldu + c0;
#pragma GCC unroll 8
        for (v = 0; v < nv; v++) a[v] += f * *(const mpc_v4d *)(Xk + 4 * v);
    }
#pragma GCC unroll 8
    for (s = 0; s < nv; s++) {
        const int kb = c0 + 4 * s > i + 1 ? c0 + 4 * s : i + 1;
        const int ke = c0 + 4 * s + 4 < n ? c0 + 4 * s + 4 : n;
        if (kb == c0 + 4 * s && ke == kb + 4) { /* a whole group: no loop to count */
#pragma GCC unroll 4
            for (k = kb; k < kb + 4; k++) {
                const double f = Ui[k], *Xk = U + (size_t)k * ldu + c0;
#pragma GCC unroll 8
                for (v = s; v < nv; v++) a[v] += f * *(const mpc_v4d *)(Xk + 4 * v);
            }
        } else {
            for (k = kb; k < ke; k++) {
                const double f = Ui[k], *Xk = U + (size_t)k * ldu + c0;
#pragma GCC unroll 8
                for (v = s; v < nv; v++) a[v] += f * *(const mpc_v4d *)(Xk + 4 * v);
            }
        }
    }
#pragma GCC unroll 8
    for (v = 0; v < nv; v++) {
        const int c = c0 + 4 * v;
        a[v] *= -inv;
        *(mpc_v4d *)(Ui + c) = a[v];
        if (inside || c + 4 <= n) *(mpc_v4d *)(Ri + c - i) = a[v];
        else
            for (j = c > i ? c : i; j < n; j++) Ri[j - i] = a[v][j - c];
    }
}

/* DAQP's update_Rinv for a dense Hessian: R upper with R'R = H + eps_prox I (Cholesky by rows,
   chol_block), X = R^-1 by rows from the last one (inv_block), into U (dense, ldu columns, zero
   below the diagonal and right of column n) and w->Rinv (packed by rows from the diagonal, as
   DAQP keeps it); each entry's terms in the order of the textbook loops' trailing updates:
   R_ij = (H_ij - sum_k<i R_ki R_kj) / R_ii, X_ij = -X_ii sum_k>i R_ik X_kj. A row's blocks of up
   to 8 vectors (32 columns: the fewer blocks, the fewer passes over k, each paying its loads of
   R_ki and loop counting; 8 accumulators and the broadcast fit in AVX's 16 registers) start at
   its column rounded down to 4 in the Cholesky (H read there directly: no copy into U) and at
   the column after the diagonal rounded down in the inverse, whose blocks go from the right.
   EXIT_NONCONVEX at a pivot <= 0 (or NaN), as DAQP, U's rows as they were from that one on.
   -100: left to DAQP's update_Rinv, where H is diagonal (its RinvD case) or Rinv is not
   allocated (a diagonal Hessian before) */
#define MPC_NV_CASES(call) switch (nv) { \
        case 8: call(8); break; case 7: call(7); break; case 6: call(6); break; \
        case 5: call(5); break; case 4: call(4); break; case 3: call(3); break; \
        case 2: call(2); break; default: call(1); break; }
MPC_CLONES
static int own_rinv(DAQPWorkspace *w, double *U, int ldu)
{
    const int n = w->n;
    const double *H = w->qp->H, eps = w->settings->eps_prox;
    int i, j, diagonal = 1;
    for (i = 0; i < n && diagonal; i++)
        for (j = i + 1; j < n; j++)
            if (H[(size_t)i * n + j] > 1e-12 || H[(size_t)i * n + j] < -1e-12) {
                diagonal = 0;
                break;
            }
    if (diagonal || !w->Rinv) return -100;
    for (i = 0; i < n; i++) {
        const double *Hi = H + (size_t)i * n;
        double d = 0;
        int jb = i & ~3, bad = 0;
        while (jb < ldu) {
            const int nv = (ldu - jb) >> 2 > 8 ? 8 : (ldu - jb) >> 2;
#define MPC_CHOL(NV) bad = chol_block(NV, U, ldu, Hi, n, i, jb, jb == (i & ~3), eps, &d)
            MPC_NV_CASES(MPC_CHOL)
#undef MPC_CHOL
            if (bad) return EXIT_NONCONVEX;
            jb += 4 * nv;
        }
    }
    for (i = n - 1; i >= 0; i--) {
        double *Ri = w->Rinv + R_OFFSET(i, n) + i; /* (i, j) at R_OFFSET(i, n) + j */
        const double inv = 1.0 / U[(size_t)i * ldu + i];
        const int vlo = (i + 1) >> 2;
        int ve = ldu >> 2;
        while (ve > vlo) {
            const int nv = ve - vlo > 8 ? 8 : ve - vlo;
#define MPC_INV(NV) inv_block(NV, U, ldu, n, i, 4 * (ve - (NV)), inv, Ri)
            MPC_NV_CASES(MPC_INV)
#undef MPC_INV
            ve -= nv;
        }
        U[(size_t)i * ldu + i] = inv;
        Ri[0] = inv;
    }
    return 1;
}
#undef MPC_NV_CASES

/* DAQP's normalize_M, update_v, normalize_Rinv and update_d (utils.c) for a dense Rinv, in
   vector registers where DAQP runs a scalar chain per entry (~25k of the 2-D benchmark's
   instructions per step): the general rows of M scaled to unit length (a row of length below
   zero_tol made IMMUTABLE, as DAQP), v = Rinv' f as a sum of U's rows (U: Rinv before its rows
   are scaled, dense row-major with ldu columns, zero below the diagonal and right of column
   n), the simple rows' scaling 1/|Rinv_i|_2 and the packed Rinv's rows scaled by it, d = b
   scaling + [Rinv; M] v. The same numbers up to the order of the sums
   (mpc_daqp_check_update compares the whole update with DAQP's) */
MPC_CLONES
static void ldp_vectors(DAQPWorkspace *w, const double *U, int ldu)
{
    const int n = w->n, ms = w->ms, m = w->m;
    const double *f = w->qp->f, *bu = w->qp->bupper, *bl = w->qp->blower;
    double *M = w->M, *R = w->Rinv, *sc = w->scaling, t[ldu];
    int i, j, jb;
    for (i = ms; i < m; i++) {
        double *Mi = M + (size_t)(i - ms) * n;
        const double ss = dot4(Mi, Mi, n);
        if (ss < w->settings->zero_tol) { w->sense[i] = IMMUTABLE; continue; }
        const double si = 1 / sqrt(ss);
        sc[i] = si;
        for (j = 0; j < n; j++) Mi[j] *= si;
    }
    for (jb = 0; jb < ldu; jb += 4) *(mpc_v4d *)(t + jb) = (mpc_v4d){0, 0, 0, 0};
    for (i = 0; i < n; i++) {
        const double fi = f[i], *Ui = U + (size_t)i * ldu;
        for (jb = i & ~3; jb < ldu; jb += 4)
            *(mpc_v4d *)(t + jb) += fi * *(const mpc_v4d *)(Ui + jb);
    }
    for (j = 0; j < n; j++) w->v[j] = t[j];
    for (i = 0; i < ms; i++, R += n - i + 1) {
        const double si = 1 / sqrt(dot4(R, R, n - i));
        sc[i] = si;
        for (j = 0; j < n - i; j++) R[j] *= si;
    }
    w->reuse_ind = 0; /* the right-hand side changed: no intermediate result to reuse */
    for (i = 0; i < m; i++) { w->dupper[i] = bu[i] * sc[i]; w->dlower[i] = bl[i] * sc[i]; }
    for (i = 0, R = w->Rinv; i < ms; i++, R += n - i + 1) {
        const double d = dot4(R, w->v + i, n - i);
        w->dupper[i] += d;
        w->dlower[i] += d;
    }
    for (i = ms; i < m; i++) {
        const double d = dot4(M + (size_t)(i - ms) * n, w->v, n);
        w->dupper[i] += d;
        w->dlower[i] += d;
    }
}

/* update_ldp(UPDATE_ALL, w) of casadi's DAQP (utils.c) step by step with DAQP's own functions,
   but Rinv by own_rinv and M = A Rinv by gemm_upper (U: n x ldu scratch, ldu = n rounded up to
   4; zero below the diagonal and right of column n: calloc'd, and own_rinv writes below the
   diagonal only its vectors' spill, which it stores as 0, so gemm_upper may sum over those
   entries); DAQP's update_M where Rinv is diagonal (RinvD) or absent */
static int update_all(DAQPWorkspace *w, double *U)
{
    const int n = w->n, m = w->m, ldu = (n + 3) & ~3;
    int i, r, c, flag;
    const DAQPProblem *qp = w->qp;
    for (i = 0; i < m; i++) w->sense[i] = qp->sense ? qp->sense[i] : 0;
    flag = own_rinv(w, U, ldu);
    if (flag == -100) {
        flag = api.update_Rinv(w);
        if (flag >= 0 && w->Rinv) {
            const double *R = w->Rinv;
            for (r = 0; r < n; r++, R += n - r + 1) /* packed by rows from the diagonal */
                for (c = r; c < n; c++) U[(size_t)r * ldu + c] = R[c - r];
        }
    }
    if (flag < 0) return flag;
    const int vectors = w->Rinv && w->v && w->scaling && qp->f;
    if (w->Rinv && m > w->ms) {
        gemm_upper(m - w->ms, n, qp->A, U, ldu, w->M);
        api.reset(w); /* as update_M: the factors of the working set are stale */
    } else {
        api.update_M(w, UPDATE_ALL);
    }
    if (vectors) {
        ldp_vectors(w, U, ldu);
    } else { /* a diagonal Hessian (RinvD), or a workspace without v or scaling */
        api.normalize_M(w);
        api.update_v(qp->f, w, UPDATE_ALL);
        api.normalize_Rinv(w);
    }
    for (i = 0; i < m; i++) { /* trivially infeasible rows; equal bounds are equalities */
        double gap;
        if (w->sense[i] & IMMUTABLE) continue;
        gap = qp->bupper[i] - qp->blower[i];
        if (gap < -w->settings->primal_tol) return EXIT_INFEASIBLE;
        if (gap < w->settings->zero_tol) w->sense[i] |= ACTIVE + IMMUTABLE;
    }
    if (!vectors) api.update_d(w);
    return 0;
}


/* the partial sums of dot4 (lane l: the terms i = l mod 4, i < len rounded down to 4) of four
   rows a[0..3] with x, transposed: lane q of t[l] is row q's lane l; one load of x serves four */
static inline __attribute__((always_inline)) void dot4_ptrs4(const double *const *a,
                                                             const double *x, int len,
                                                             mpc_v4d *t)
{
    const int l4 = len & ~3;
    mpc_v4d s0 = {0, 0, 0, 0}, s1 = s0, s2 = s0, s3 = s0;
    int i;
    for (i = 0; i < l4; i += 4) {
        const mpc_v4d xv = *(const mpc_v4d *)(x + i);
        s0 += *(const mpc_v4d *)(a[0] + i) * xv;
        s1 += *(const mpc_v4d *)(a[1] + i) * xv;
        s2 += *(const mpc_v4d *)(a[2] + i) * xv;
        s3 += *(const mpc_v4d *)(a[3] + i) * xv;
    }
    t[0] = (mpc_v4d){s0[0], s1[0], s2[0], s3[0]};
    t[1] = (mpc_v4d){s0[1], s1[1], s2[1], s3[1]};
    t[2] = (mpc_v4d){s0[2], s1[2], s2[2], s3[2]};
    t[3] = (mpc_v4d){s0[3], s1[3], s2[3], s3[3]};
}

/* DAQP's update_LDL_add (factorization.c) for a workspace without soft constraints and with a
   dense Rinv: the new row of L (Mk Mi over the working set, forward substitution) and D, every
   dot product the very sum dot4 forms. The working set's general rows (M's, n - start long)
   four at a time against Mi (dot4_ptrs4: one load of Mi serves four), its simple ones (rows of
   Rinv, each from its own start) alone: on the 2-D crane's warm starts (~18 rows, 40 variables)
   26.8k instructions a step against 27.8k one at a time; the forward substitution blocked by 4
   rows of L (their sums up to the block together, its triangle after) cost more than it saved
   at those lengths */
MPC_CLONES
static void ldl_add(DAQPWorkspace *w, const int add)
{
    const int n = w->n, na = w->n_active, ms = w->ms, new0 = ARSUM(na);
    const double *Mi, *Mk, *p[4];
    double *L = w->L, *D = w->D, *l = L + new0, sum;
    int i, j, q, start, ng = 0, g[4];
    mpc_v4d t[4];
    w->sing_ind = EMPTY_IND;
    if (add < ms) { Mi = w->Rinv + R_OFFSET(add, n); start = add; }
    else { Mi = w->M + (size_t)n * (add - ms); start = 0; }
    D[na] = dot4(Mi + start, Mi + start, n - start);
    if (na == 0) return;
    for (i = 0; i <= na; i++) {
        const int id = i < na ? w->WS[i] : -1;
        if (i < na && id < ms) {
            Mk = w->Rinv + R_OFFSET(id, n);
            j = start > id ? start : id;
            l[i] = dot4(Mk + j, Mi + j, n - j);
            continue;
        }
        if (i < na) g[ng++] = i;
        if (ng == 4 || (i == na && ng > 0)) { /* a short last group repeats its first row */
            const int len = n - start, l4 = len & ~3;
            for (q = 0; q < 4; q++)
                p[q] = w->M + (size_t)n * (w->WS[g[q < ng ? q : 0]] - ms) + start;
            dot4_ptrs4(p, Mi + start, len, t);
            for (j = l4; j < len; j++)
                t[0] += (mpc_v4d){p[0][j], p[1][j], p[2][j], p[3][j]} * Mi[start + j];
            t[0] = (t[0] + t[1]) + (t[2] + t[3]);
            for (q = 0; q < ng; q++) l[g[q]] = t[0][q];
            ng = 0;
        }
    }
    for (i = 0; i < na; i++) l[i] -= dot4(L + ARSUM(i), l, i); /* l <- L \ l, L unit lower */
    sum = D[na];
    for (i = 0; i < na; i++) {
        const double t_ = l[i];
        l[i] /= D[i];
        sum -= t_ * l[i];
    }
    D[na] = sum;
    if (D[na] < w->settings->zero_tol || na >= n) {
        w->sing_ind = na;
        D[na] = 0;
    }
}

/* DAQP's activate_constraints (auxiliary.c, add_constraint inlined) with ldl_add; DAQP's own where
   the workspace has soft constraints or no dense Rinv, or before mpc_daqp_check_update agreed */
static int activate(DAQPWorkspace *w)
{
    const int m = w->m;
    int i;
    if (!fast_update || !w->Rinv) return api.activate(w);
    for (i = 0; i < m; i++)
        if (w->sense[i] & SOFT) return api.activate(w);
    for (i = 0; i < m; i++) {
        if (w->sense[i] & ACTIVE) {
            ldl_add(w, i);
            w->WS[w->n_active] = i;
            w->lam[w->n_active] = (w->sense[i] & LOWER) ? -1.0 : 1.0;
            w->n_active++;
            api.pivot_last(w);
        }
        if (w->sing_ind != EMPTY_IND) {
            for (; i < m; i++) w->sense[i] &= ~ACTIVE;
            return EXIT_OVERDETERMINED_INITIAL;
        }
    }
    return 1;
}

/* update_all against DAQP's update_ldp on a QP with general rows and a dense Hessian, both from
   the same setup, then activate against DAQP's activate_constraints: the largest relative
   difference of Rinv, M, v, d, scaling, sense, the working set, D, L and lam (INFINITY where a
   call failed or the working sets differ in size) */
double mpc_daqp_check_update(void)
{
    enum { n = 7, mA = 9, m = n + mA };
    double H[n * n], f[n], A[mA * n], bu[m], bl[m], U[n * 8], worst = 0;
    int sense[m], i, j, k, s;
    struct { DAQPWorkspace w; char pad[WORK_PAD]; } ws[2];
    DAQPProblem qp[2];
    c_float t = 0;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) H[i * n + j] = (i == j ? 3.0 : 0.0) + 1.0 / (1 + i + j);
    for (i = 0; i < n; i++) f[i] = sin(1.0 + i);
    for (k = 0; k < mA * n; k++) A[k] = cos(0.7 * k + 0.3);
    for (i = 0; i < m; i++) { bu[i] = 1.0 + 0.1 * i; bl[i] = -1.0 - 0.05 * i; sense[i] = 0; }
    bl[n + 2] = bu[n + 2]; /* an equality row */
    memset(ws, 0, sizeof ws);
    memset(U, 0, sizeof U);
    for (s = 0; s < 2; s++) {
        qp[s] = (DAQPProblem){n, m, n, H, f, A, bu, bl, sense};
        if (api.setup(&qp[s], &ws[s].w, &t) < 0) return INFINITY;
    }
    for (k = 0; k < mA * n; k++) A[k] *= 1.0 + 0.01 * sin(k);
    for (i = 0; i < n; i++) { H[i * n + i] += 0.5; f[i] += 0.2; }
    if (api.update(UPDATE_ALL, &ws[0].w) != 0 || update_all(&ws[1].w, U) != 0)
        return INFINITY;
#define DIFF(field, len) for (i = 0; i < (len); i++) { \
        double a_ = ws[0].w.field[i], b_ = ws[1].w.field[i]; \
        double e_ = fabs(a_ - b_) / (1 + fabs(a_)); if (!(e_ <= worst)) worst = e_; }
    DIFF(Rinv, n * (n + 1) / 2) DIFF(M, n * mA) DIFF(v, n) DIFF(dupper, m) DIFF(dlower, m)
    DIFF(scaling, m) DIFF(sense, m)
    /* a working set of simple and general rows at either bound and the equality: DAQP's
       activate_constraints against activate */
    for (s = 0; s < 2; s++) {
        int *sn = ws[s].w.sense, saved = fast_update, flag;
        sn[1] |= ACTIVE; sn[4] |= ACTIVE + LOWER; sn[n] |= ACTIVE; sn[n + 5] |= ACTIVE + LOWER;
        api.reset(&ws[s].w);
        fast_update = s;
        flag = activate(&ws[s].w);
        fast_update = saved;
        if (flag < 0) return INFINITY;
    }
    k = ws[0].w.n_active;
    if (k != ws[1].w.n_active || k < 5 || ws[0].w.sing_ind != ws[1].w.sing_ind) return INFINITY;
    DIFF(WS, k) DIFF(D, k) DIFF(lam, k) DIFF(sense, m)
#undef DIFF
    for (i = 1; i < k; i++) /* L's rows below the diagonal (DAQP never stores its ones) */
        for (j = 0; j < i; j++) {
            const double a_ = ws[0].w.L[ARSUM(i) + j], b_ = ws[1].w.L[ARSUM(i) + j];
            const double e_ = fabs(a_ - b_) / (1 + fabs(a_));
            if (!(e_ <= worst)) worst = e_;
        }
    for (s = 0; s < 2; s++) { api.free_work(&ws[s].w); api.free_ldp(&ws[s].w); }
    return worst;
}

void mpc_daqp_fast_update(int on) { fast_update = on; }

typedef struct {
    DAQPProblem qp;
    DAQPWorkspace work;
    char pad[WORK_PAD];
    DAQPResult res;
    double settings[13];
    /* the workspace's settings, given to setup_daqp (which then keeps, not allocates, them):
       its LDP transform and activation read eps_prox, zero_tol, primal_tol, pivot_tol */
    DAQPSettings daqp_settings;
    char settings_pad[64];
    const double *sense_f; /* the working set as doubles (a CasADi output), or NULL */
    int *info;             /* exit flag, iterations, the part that failed (see below) */
    void **condense;       /* mpc_condense's pointers, or NULL */
    int ready;             /* the workspace is set up */
    double *U;             /* update_all's scratch */
    /* row screening (see screened_solve): the full QP's arrays, the compact QP's, the kept
       rows' indices among the general rows, rows marked violated in this step */
    int m_full;
    double *A_full, *bu_full, *bl_full, *lam_full;
    int *sense_full;
    double *Ac, *buc, *blc, *lamc;
    int *sensec, *keep, *mark;
    int *ws;               /* the working set between rounds (the caller's sense is input) */
    int rounds;            /* screened rounds before the last, which takes every row */
    double reach;          /* the step length factor (<= 0: no screening) */
    double last_step;      /* |x|_2 of the last answer */
} mpc_daqp;

/* both guard against a second free; a failed setup_daqp leaves the LDP part allocated */
static void release(mpc_daqp *d)
{
    d->work.settings = NULL; /* ours, not DAQP's: free_daqp_workspace would free them */
    api.free_work(&d->work);
    api.free_ldp(&d->work);
    memset(&d->work, 0, sizeof d->work);
    d->ready = 0;
}

void mpc_daqp_free(void *h);

/* dims (n, m, ms); p: H, f, A, bupper, blower, sense (int), sense as double or NULL, x, lam,
   info (int, 5), condensing pointers or NULL; settings: 13 doubles */
void *mpc_daqp_new(const int *dims, void **p, const double *settings)
{
    mpc_daqp *d = calloc(1, sizeof *d);
    if (!d) return NULL;
    d->qp.n = dims[0]; d->qp.m = dims[1]; d->qp.ms = dims[2];
    d->qp.H = p[0]; d->qp.f = p[1]; d->qp.A = dims[1] > dims[2] ? p[2] : NULL;
    d->qp.bupper = p[3]; d->qp.blower = p[4]; d->qp.sense = p[5];
    d->sense_f = p[6];
    d->res.x = p[7]; d->res.lam = p[8];
    d->info = p[9];
    d->condense = p[10];
    memcpy(d->settings, settings, sizeof d->settings);
    const size_t n = (size_t)dims[0], m = (size_t)dims[1], mA = m - (size_t)dims[2];
    d->m_full = dims[1];
    d->A_full = d->qp.A; d->bu_full = p[3]; d->bl_full = p[4]; d->sense_full = p[5];
    d->lam_full = p[8];
    d->reach = 0.0;
    d->U = calloc((size_t)n * (size_t)((n + 3) & ~3) + 1, sizeof(double));
    d->Ac = calloc(mA * n + 1, sizeof(double));
    d->buc = calloc(m, sizeof(double)); d->blc = calloc(m, sizeof(double));
    d->lamc = calloc(m, sizeof(double));
    d->sensec = calloc(m, sizeof(int));
    d->keep = calloc(mA + 1, sizeof(int)); d->mark = calloc(mA + 1, sizeof(int));
    d->ws = calloc(m, sizeof(int));
    if (!d->U || !d->Ac || !d->buc || !d->blc || !d->lamc || !d->sensec || !d->keep
        || !d->mark || !d->ws) {
        mpc_daqp_free(d);
        return NULL;
    }
    return d;
}

void mpc_daqp_free(void *h)
{
    mpc_daqp *d = h;
    if (!d) return;
    release(d);
    free(d->U); free(d->Ac); free(d->buc); free(d->blc); free(d->lamc); free(d->sensec);
    free(d->keep); free(d->mark); free(d->ws);
    free(d);
}

/* row screening: the step length factor (<= 0 gives DAQP every row) and the screened rounds
   before the last, which takes every row */
void mpc_daqp_screen(void *h, double reach, int rounds)
{
    ((mpc_daqp *)h)->reach = reach;
    ((mpc_daqp *)h)->rounds = rounds;
}

/* the full QP in d->qp (DAQP's setup always sees it: it sizes the workspace) */
static void use_full(mpc_daqp *d)
{
    d->qp.m = d->m_full;
    d->qp.A = d->A_full;
    d->qp.bupper = d->bu_full; d->qp.blower = d->bl_full; d->qp.sense = d->sense_full;
    d->res.lam = d->lam_full;
}

/* DAQP on d->qp as it stands: set up (the first time, or after a failed factorisation) or
   updated with all of its data, its working set from qp.sense (as the Python daqp's
   Model.update(sense=...)), and solved; 0 with an answer in res, else -1; info as in
   mpc_daqp_step, info[1] this solve's iterations */
static int solve_qp(mpc_daqp *d)
{
    DAQPWorkspace *w = &d->work;
    int *info = d->info, i, flag;
    info[1] = 0;
    if (!d->ready) {
        c_float t = 0;
        api.default_settings(&d->daqp_settings);
        apply_settings(&d->daqp_settings, d->settings);
        w->settings = &d->daqp_settings;
        flag = api.setup(&d->qp, w, &t);
        if (flag < 0) { info[0] = flag; info[2] = 2; release(d); return -1; }
        d->ready = 1;
    } else {
        w->m = d->qp.m; /* a compact QP: the workspace was sized for the full one */
        flag = fast_update ? update_all(w, d->U) : api.update(UPDATE_ALL, w);
        if (flag < 0) { info[0] = flag; info[2] = 3; release(d); return -1; }
        api.reset(w);
        if (activate(w) < 0) {
            /* more active constraints than DAQP can factorise: start from the equalities */
            for (i = 0; i < d->qp.m; i++)
                if (!(w->sense[i] & IMMUTABLE)) w->sense[i] &= ~ACTIVE;
            api.reset(w);
            activate(w);
        }
    }
    api.solve(&d->res, w);
    flag = d->res.exitflag;
    if (flag == EXIT_ITERLIMIT) {
        /* daqp_solve maps only an optimal dual iterate back to the QP's variables: the capped
           one goes through the same map, then to the caller's feasibility check */
        api.ldp2qp(w);
        api.extract(&d->res, w);
    }
    info[0] = flag;
    info[1] = d->res.iter;
    if (flag != EXIT_OPTIMAL && flag != EXIT_SOFT_OPTIMAL && flag != EXIT_ITERLIMIT) {
        info[2] = 4;
        return -1;
    }
    return 0;
}

/* Row screening: DAQP's update forms M = A R^-1 for every general row and its iterations test
   each of them, yet most rows of a crane's horizon (travel, speed and sway limits of 40
   stages) lie far from their bounds. The QP is solved on the rows that (a) are in the warm
   start's working set, (b) are equalities, or (c) could reach a bound within a step of
   reach * |x_prev|_2 (|A_r V| <= |A_r|_2 |V|_2: the slack at V = 0 below |A_r|_2 times that
   length); then every other row is evaluated at the answer, the violated ones (beyond
   primal_tol) join, and the QP is solved again from the answer's working set. An answer that
   violates no screened row is the full QP's answer (the dropped rows inactive, their
   multipliers 0: the KKT conditions of the full QP hold), so screening changes the time,
   not the answer. After d->rounds rounds the last takes every row. The rounds share one
   iteration cap (DAQP's iter_limit): a capped round, or one that leaves no iterations for the
   next, ends the step with the answer it has (exit flag EXIT_ITERLIMIT; the caller's
   feasibility check over every row decides on it). The working set between rounds is kept in
   d->ws: the caller's sense is only read. */
MPC_CLONES /* as mpc_expand */
static int screened_solve(mpc_daqp *d)
{
    DAQPWorkspace *w = &d->work;
    const int n = d->qp.n, ms = d->qp.ms, mA = d->m_full - ms;
    const double *A = d->A_full, *bu = d->bu_full + ms, *bl = d->bl_full + ms;
    const double *x = d->res.x, tol = d->daqp_settings.primal_tol;
    const double zero_tol = d->daqp_settings.zero_tol, reach = d->reach * d->last_step;
    const int cap = d->daqp_settings.iter_limit;
    int *ws = d->ws, *sense = d->ws + ms, *keep = d->keep, *mark = d->mark, *info = d->info;
    int r, j, nk = 0, round, iters = 0, flag = 0, capped = 0;
    memcpy(ws, d->sense_full, sizeof(int) * (size_t)d->m_full);
    for (r = 0; r < mA; r++)
        mark[r] = (sense[r] & (ACTIVE | IMMUTABLE)) || bu[r] - bl[r] < zero_tol;
    /* |A_r|_2 four rows at a time (dot4_rows4: dot4's sums) where one of them needs it */
    for (r = 0; r + 4 <= mA; r += 4) {
        if (mark[r] & mark[r + 1] & mark[r + 2] & mark[r + 3]) continue;
        mpc_v4d n2;
        dot4_rows4(A + (size_t)r * n, n, NULL, n, &n2);
        for (j = 0; j < 4; j++)
            if (!mark[r + j]) {
                const double t = reach * sqrt(n2[j]);
                mark[r + j] = bu[r + j] < t || bl[r + j] > -t;
            }
    }
    for (; r < mA; r++)
        if (!mark[r]) {
            const double t = reach * sqrt(dot4(A + (size_t)r * n, A + (size_t)r * n, n));
            mark[r] = bu[r] < t || bl[r] > -t;
        }
    for (round = 0; ; round++) {
        const int all = round >= d->rounds;
        memcpy(d->buc, d->bu_full, sizeof(double) * (size_t)ms);
        memcpy(d->blc, d->bl_full, sizeof(double) * (size_t)ms);
        memcpy(d->sensec, ws, sizeof(int) * (size_t)ms);
        for (nk = 0, r = 0; r < mA; r++) {
            if (!mark[r] && !all) continue;
            memcpy(d->Ac + (size_t)nk * n, A + (size_t)r * n, sizeof(double) * (size_t)n);
            d->buc[ms + nk] = bu[r]; d->blc[ms + nk] = bl[r]; d->sensec[ms + nk] = sense[r];
            keep[nk++] = r;
        }
        d->qp.m = ms + nk;
        d->qp.A = d->Ac;
        d->qp.bupper = d->buc; d->qp.blower = d->blc; d->qp.sense = d->sensec;
        d->res.lam = d->lamc;
        d->daqp_settings.iter_limit = cap - iters; /* what the earlier rounds left */
        flag = solve_qp(d);
        iters += info[1];
        if (flag != 0) break;
        /* the answer's working set (its ACTIVE and LOWER bits: DAQP's other flags it derives
           from the bounds at each update), for the next round's warm start */
        for (j = 0; j < ms; j++) ws[j] = (ws[j] & ~(ACTIVE | LOWER)) | (w->sense[j] & 3);
        for (j = 0; j < nk; j++)
            sense[keep[j]] = (sense[keep[j]] & ~(ACTIVE | LOWER)) | (w->sense[ms + j] & 3);
        if (all) break;
        int violated = 0;
        for (r = 0; r + 4 <= mA; r += 4) { /* four rows at a time, as for |A_r|_2 */
            if (mark[r] & mark[r + 1] & mark[r + 2] & mark[r + 3]) continue;
            mpc_v4d ax;
            dot4_rows4(A + (size_t)r * n, n, x, n, &ax);
            for (j = 0; j < 4; j++)
                if (!mark[r + j] && (ax[j] > bu[r + j] + tol || ax[j] < bl[r + j] - tol)) {
                    mark[r + j] = 1;
                    violated++;
                }
        }
        for (; r < mA; r++) {
            if (mark[r]) continue;
            const double ax = dot4(A + (size_t)r * n, x, n);
            if (ax > bu[r] + tol || ax < bl[r] - tol) { mark[r] = 1; violated++; }
        }
        if (!violated) break;
        if (info[0] == EXIT_ITERLIMIT || iters >= cap) { capped = 1; break; }
    }
    d->daqp_settings.iter_limit = cap;
    info[1] = iters;
    info[3] = nk;
    info[4] = round + 1;
    if (flag == 0) {
        if (capped) info[0] = EXIT_ITERLIMIT; /* an answer of fewer rows than the QP's */
        memcpy(d->lam_full, d->lamc, sizeof(double) * (size_t)ms);
        zero(d->lam_full + ms, mA);
        for (j = 0; j < nk; j++) d->lam_full[ms + keep[j]] = d->lamc[ms + j];
    }
    use_full(d);
    return flag;
}

/* One QP: condense (blocked problems), then DAQP on it (solve_qp), its general rows screened
   (screened_solve) once the workspace is set up and where d->reach > 0. 0 when x and lam hold
   an answer (optimal, or the iteration cap's), else -1; info = (exit flag, iterations, failed
   part: 0 none, 1 condensing, 2 setup, 3 update, 4 solve; general rows DAQP solved with,
   rounds) */
int mpc_daqp_step(void *h)
{
    mpc_daqp *d = h;
    DAQPWorkspace *w = &d->work;
    int *info = d->info, i, flag;
    info[0] = info[1] = info[2] = info[3] = info[4] = 0;
    if (d->condense && mpc_condense(d->condense) != 0) { info[2] = 1; return -1; }
    if (d->sense_f)
        for (i = 0; i < d->m_full; i++) d->sense_full[i] = (int)d->sense_f[i];
    /* a workspace set up on a diagonal Hessian (DAQP's RinvD, no Rinv): casadi's update_Rinv
       crashes on it (NMPC with N = 1: a 1 x 1 H), so it is set up anew, which is cheap there */
    if (d->ready && !w->Rinv) release(d);
    if (d->ready && d->reach > 0 && d->m_full > d->qp.ms) {
        flag = screened_solve(d);
    } else {
        use_full(d);
        flag = solve_qp(d);
        info[3] = d->m_full - d->qp.ms;
        info[4] = 1;
    }
    if (flag == 0) {
        double s = 0;
        for (i = 0; i < d->qp.n; i++) s += d->res.x[i] * d->res.x[i];
        d->last_step = sqrt(s);
    }
    return flag;
}

/* A compiled CasADi function's C entry (CasADi's code generator, and the lane maps of
   crane_pin/symbolic/lanes.py; casadi_int is long long in both) and one call of it on fixed
   buffers: arg and res hold sz_arg and sz_res pointers (the code uses those past its inputs and
   outputs for the functions it calls), iw and w its work vectors */
typedef int (*mpc_casadi_fn)(const double **arg, double **res, long long *iw, double *w,
                             int mem);
typedef struct { void *f; const double **arg; double **res; long long *iw; double *w; } mpc_call;

/* One RTI iteration of the blocked path (mpc/nmpc/rti.py, _DaqpRuntime) in one call from Python
   instead of five: the compiled CasADi functions before the gather (the stage linearisation
   into L), the gather of every stage's next state x̃_{k+1} (rows of a strided source), the ones
   after it (the stage QP blocks, the terminal ones), then the condensing and DAQP
   (mpc_daqp_step) and the expansion with its KKT check (mpc_expand), all on the runtime's
   buffers. p: [int spec (calls before, calls after, rows, row length, source stride),
   mpc_call calls[], source, destination, the DAQP handle, the expansion's pointers].
   0: expanded; 1: a CasADi function returned an error; 2: the QP step failed (its info says
   where); 3: the expansion failed */
int mpc_rti_iterate(void **p)
{
    const int *s = (const int *)p[0];
    const mpc_call *c = (const mpc_call *)p[1];
    const double *src = (const double *)p[2];
    double *dst = (double *)p[3];
    int i;
    for (i = 0; i < s[0]; i++, c++)
        if (((mpc_casadi_fn)c->f)(c->arg, c->res, c->iw, c->w, 0)) return 1;
    for (i = 0; i < s[2]; i++)
        memcpy(dst + (size_t)i * s[3], src + (size_t)i * s[4], sizeof(double) * (size_t)s[3]);
    for (i = 0; i < s[1]; i++, c++)
        if (((mpc_casadi_fn)c->f)(c->arg, c->res, c->iw, c->w, 0)) return 1;
    if (mpc_daqp_step(p[4]) != 0) return 2;
    return mpc_expand((void **)p[5]) ? 3 : 0;
}

/* The layout check: a QP of known answer set up and solved through this file's view of
   DAQP's structs. out: setup flag, iter_limit and primal_tol of the library's default
   settings (NaN when the settings pointer is not where the header says), exit flag, x (2),
   lam (3). min 1/2 x'[2 1; 1 2]x s.t. x1 <= 0.2, x1 + x2 >= 1: x = (0.2, 0.8), lam = (0.6, 0,
   -1.8) (DAQP's sign: positive at an upper bound, negative at a lower one) */
void mpc_daqp_selftest(double *out)
{
    double H[4] = {2, 1, 1, 2}, f[2] = {0, 0}, A[2] = {1, 1};
    double bu[3] = {0.2, 1e30, 1e30}, bl[3] = {-1e30, -1e30, 1};
    double x[2] = {NAN, NAN}, lam[3] = {NAN, NAN, NAN};
    int sense[3] = {0, 0, 0}, i;
    DAQPProblem qp = {2, 3, 2, H, f, A, bu, bl, sense};
    struct { DAQPWorkspace w; char pad[WORK_PAD]; } ws;
    DAQPWorkspace *w = &ws.w;
    DAQPResult res;
    c_float t = 0;
    for (i = 0; i < 9; i++) out[i] = NAN;
    memset(&ws, 0, sizeof ws);
    memset(&res, 0, sizeof res);
    res.x = x; res.lam = lam;
    out[0] = api.setup(&qp, w, &t);
    if (out[0] < 0) return;
    if (w->settings) { out[1] = w->settings->iter_limit; out[2] = w->settings->primal_tol; }
    api.solve(&res, w);
    out[3] = res.exitflag;
    out[4] = x[0]; out[5] = x[1];
    out[6] = lam[0]; out[7] = lam[1]; out[8] = lam[2];
    api.free_work(w);
    api.free_ldp(w);
}
"""
#: DAQPSettings' fields (casadi's DAQP), in the order of the settings array of
#: :data:`DAQP_SOURCE`: the ``qp_options`` the C path accepts.
DAQP_SETTINGS = ("primal_tol", "dual_tol", "zero_tol", "pivot_tol", "progress_tol", "cycle_tol",
                 "iter_limit", "fval_bound", "eps_prox", "eta_prox", "rho_soft", "rel_subopt",
                 "abs_subopt")

_LIB: ctypes.CDLL | None = None
_LOCK = threading.Lock()


def library() -> ctypes.CDLL:
    """The compiled :data:`SOURCE` (built once per machine, then loaded from the cache); a
    :class:`ControllerError` without a working C compiler."""
    global _LIB
    with _LOCK:
        if _LIB is None:
            from crane_pin.symbolic.codegen import compile_source
            try:
                lib = ctypes.CDLL(str(compile_source("mpc_condense", SOURCE,
                                                     flags=("-O3", "-fPIC", "-shared"))))
            except (SymbolicError, OSError) as exc:
                raise ControllerError(f"the condensing C code could not be built: {exc}; "
                                      "turn move blocking off (move_blocking: none in "
                                      "--mpc-config, NMPC(move_blocking=None)) or use "
                                      "condensing='sparse' or qpsol='qrqp'") from exc
            for fn in (lib.mpc_condense, lib.mpc_expand):
                fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_void_p]
            _LIB = lib
    return _LIB


#: What :data:`DAQP_SOURCE` was written for (casadi 3.8's DAQP, ``constants.h``): the exit flags
#: EXIT_OPTIMAL, EXIT_SOFT_OPTIMAL, EXIT_ITERLIMIT and the masks UPDATE_Rinv, _M, _v, _d, _sense;
#: checked against the headers when the library is loaded.
DAQP_CONSTANTS = (1, 2, -4, 1, 2, 4, 8, 16)
#: The layout check's answer (``mpc_daqp_selftest``): the default settings iter_limit and
#: primal_tol, the exit flag, ``x`` and ``lam`` of its QP (closed form, see the source).
DAQP_SELFTEST = (1000.0, 1e-6, 1.0, 0.2, 0.8, 0.6, 0.0, -1.8)
#: ``mpc_daqp_check_update``'s bound: the own LDP update and working-set factorisation against
#: DAQP's ``update_ldp`` and ``activate_constraints``, largest relative difference of their
#: arrays (their sums run in another order: 1.9e-15 with casadi 3.8.2).
UPDATE_CHECK_TOL = 1e-13
_DAQP: dict = {}


def daqp_dir() -> Path:
    """casadi's package directory: ``libdaqp.so`` and ``include/daqp``."""
    return Path(ca.__file__).resolve().parent


def daqp_library() -> ctypes.CDLL | None:
    """:data:`SOURCE` and :data:`DAQP_SOURCE` compiled against casadi's DAQP headers (cached;
    the key holds casadi's version and the headers' hash) with the DAQP functions loaded, or
    ``None`` with a warning (once per process) when it cannot be built or loaded, or when its
    view of DAQP's structs or constants disagrees with the library (the workspace's layout
    depends on how DAQP was built: the check solves a QP of known answer through that view, in
    a child process, so that a mismatch that crashes it does not crash the caller; its answer
    is cached beside the library, keyed by ``libdaqp.so``'s digest); the caller then solves
    with the Python ``daqp`` package."""
    with _LOCK:
        if "lib" not in _DAQP:
            lib, why = _build_daqp()
            _DAQP["lib"], _DAQP["why"] = lib, why
            if lib is None:
                warnings.warn(f"DAQP through its C API is not available ({why}); solving the "
                              "condensed QP with the Python daqp package", stacklevel=2)
    return _DAQP["lib"]


def _build_daqp() -> tuple[ctypes.CDLL | None, str]:
    """The library and ``""``, or ``None`` and why not."""
    from crane_pin.symbolic.codegen import compile_source
    base = daqp_dir()
    inc, so = base / "include" / "daqp", base / "libdaqp.so"
    if not (inc / "api.h").exists() or not so.exists():
        return None, f"casadi {ca.__version__} ships no DAQP headers or libdaqp.so in {base}"
    digest = hashlib.sha256(b"".join(h.read_bytes() for h in sorted(inc.glob("*.h"))))
    head = f"/* casadi {ca.__version__}, DAQP headers sha256 {digest.hexdigest()} */\n"
    try:
        path = compile_source("mpc_daqp", head + SOURCE + DAQP_SOURCE,
                              flags=("-O3", "-fPIC", "-shared", f"-I{inc}"))
        lib = ctypes.CDLL(str(path))
    except (SymbolicError, OSError) as exc:
        return None, f"the C code could not be built: {exc}"
    checks = _layout_checks(path, so)
    if "error" in checks:
        return None, checks["error"]
    vp = ctypes.c_void_p
    for name, res, args in (("mpc_daqp_load", ctypes.c_int, [ctypes.c_char_p, ctypes.c_char_p,
                                                             ctypes.c_int]),
                            ("mpc_daqp_fast_update", None, [ctypes.c_int]),
                            ("mpc_daqp_new", vp, [vp, vp, vp]),
                            ("mpc_daqp_step", ctypes.c_int, [vp]),
                            ("mpc_daqp_screen", None, [vp, ctypes.c_double, ctypes.c_int]),
                            ("mpc_daqp_free", None, [vp]),
                            ("mpc_kkt", ctypes.c_int, [vp]),
                            ("mpc_rti_iterate", ctypes.c_int, [vp])):
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    err = ctypes.create_string_buffer(512)
    if lib.mpc_daqp_load(str(so).encode(), err, len(err)) != 0:
        return None, f"loading {so}: {err.value.decode(errors='replace')}"
    const = tuple(int(c) for c in checks["constants"])
    if const != DAQP_CONSTANTS:
        return None, (f"DAQP's exit flags / update masks {const} are not the "
                      f"expected {DAQP_CONSTANTS} (constants.h of casadi {ca.__version__})")
    out = np.array(checks["selftest"], dtype=float)
    if not out[0] >= 0 or not np.allclose(out[1:], DAQP_SELFTEST, rtol=1e-9, atol=1e-9):
        return None, (f"the layout check failed (setup flag, iter_limit, primal_tol, exit flag, "
                      f"x, lam = {out.tolist()}, expected a flag >= 0 and {DAQP_SELFTEST}): the "
                      f"DAQPWorkspace of {so} is not that of its headers")
    # the own LDP update and activation only where they give DAQP's numbers
    worst = float(checks["update"])
    lib.mpc_daqp_fast_update(int(worst <= UPDATE_CHECK_TOL))
    if not worst <= UPDATE_CHECK_TOL:
        warnings.warn(f"DAQP's C path: its own LDP update and activation differ from DAQP's "
                      f"by {worst:.1e} (relative; casadi {ca.__version__}); using DAQP's update",
                      stacklevel=3)
    return lib, ""


#: The layout check's child process (argv: our library, libdaqp.so): DAQP's constants, the QP
#: of known answer solved through our view of DAQP's structs, and the own update against
#: DAQP's, printed as JSON. A library whose structs differ from its headers could crash the
#: process that reads them: this one, not the controller's.
_CHECK_CHILD = r"""
import ctypes, json, sys
lib = ctypes.CDLL(sys.argv[1])
lib.mpc_daqp_load.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_int]
lib.mpc_daqp_check_update.restype = ctypes.c_double
err = ctypes.create_string_buffer(512)
if lib.mpc_daqp_load(sys.argv[2].encode(), err, 512) != 0:
    print(json.dumps({"error": "loading " + sys.argv[2] + ": "
                      + err.value.decode(errors="replace")}))
    sys.exit(0)
const, out = (ctypes.c_int * 8)(), (ctypes.c_double * 9)()
lib.mpc_daqp_constants(const)
lib.mpc_daqp_selftest(out)
print(json.dumps({"constants": list(const), "selftest": list(out),
                  "update": lib.mpc_daqp_check_update()}))
"""
#: Seconds the layout check's child may take.
CHECK_TIMEOUT = 60.0


def _layout_checks(path: Path, so: Path) -> dict:
    """The layout check's answers for our library ``path`` on casadi's ``so``, from the cache
    beside ``path`` (keyed by the digest of ``so``) or a child process (:data:`_CHECK_CHILD`);
    ``{"error": why}`` when the child crashed, hung or printed no answer."""
    digest = hashlib.sha256(so.read_bytes()).hexdigest()[:20]
    cache = path.with_name(f"{path.stem}.check_{digest}.json")
    try:
        checks = json.loads(cache.read_text())
        if _valid_checks(checks):
            return checks
    except (OSError, ValueError):
        pass  # no cache, or a damaged one: checked again
    try:  # -I: the child imports nothing from the caller's directory or PYTHON* variables
        run = subprocess.run([sys.executable, "-I", "-c", _CHECK_CHILD, str(path), str(so)],
                             capture_output=True, text=True, timeout=CHECK_TIMEOUT)
    except subprocess.TimeoutExpired:
        return {"error": f"the layout check's child process did not answer within "
                         f"{CHECK_TIMEOUT:g} s"}
    except OSError as exc:
        return {"error": f"the layout check's child process could not start: {exc}"}
    if run.returncode != 0:
        how = (f"signal {-run.returncode}" if run.returncode < 0
               else f"exit status {run.returncode}")
        tail = run.stderr.strip().splitlines()[-1:] or [""]
        return {"error": f"the layout check crashed its child process ({how}; {tail[0]}): "
                         f"DAQP's structs in {so} are not those of its headers"}
    try:
        checks = json.loads(run.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        checks = None
    if not isinstance(checks, dict) or not (_valid_checks(checks) or "error" in checks):
        return {"error": f"the layout check's child printed no answer: {run.stdout[-200:]!r}"}
    if "error" not in checks:  # a verdict of this library on this libdaqp.so: kept
        partial = cache.with_name(f".{cache.name}.{os.getpid()}")
        try:
            partial.write_text(json.dumps(checks))
            os.replace(partial, cache)
        except OSError:  # a read-only cache: checked again in the next process
            with contextlib.suppress(OSError):
                partial.unlink(missing_ok=True)
    return checks


def _valid_checks(checks) -> bool:
    """The layout check's answer has its fields: 8 constants, 9 self-test values, a number."""
    try:
        return (len(checks["constants"]) == len(DAQP_CONSTANTS)
                and len(checks["selftest"]) == 9
                and isinstance(checks["update"], (int, float)))
    except (TypeError, KeyError):
        return False


def daqp_settings(options: dict) -> np.ndarray:
    """The settings array of :data:`DAQP_SOURCE` (``NaN``: DAQP's default) from ``options``
    (names of :data:`DAQP_SETTINGS`); a :class:`ControllerError` names an unknown one."""
    values = np.full(len(DAQP_SETTINGS), np.nan)
    for key, value in options.items():
        if key not in DAQP_SETTINGS:
            hint = (" (casadi's DAQP has no time limit: its iteration cap bounds the time; "
                    "StructuredSQP gives a time_limit the Python daqp package)"
                    if key == "time_limit" else "")
            raise ControllerError(f"qp_options {key!r} is not a setting of DAQP's C API"
                                  f"{hint}; it has {', '.join(DAQP_SETTINGS)} (the Python daqp "
                                  f"package's own settings: {DAQP_ENV}=python)")
        integer = key in ("cycle_tol", "iter_limit")
        try:
            v = float(value)
            ok = not math.isnan(v) and (not integer or (math.isfinite(v) and v == int(v)))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ControllerError(f"qp_options {key!r} must be "
                                  f"{'an integer' if integer else 'a number'}, got {value!r}")
        values[DAQP_SETTINGS.index(key)] = v
    return values


#: Row screening's default step length factor (:attr:`DaqpWorkspace.screen_reach`): rows that
#: a step twice as long as the last one could not take to a bound are left out of DAQP's
#: first solve.
SCREEN_REACH = 2.0
#: Solves of a screened step before the last, which has every row.
SCREEN_ROUNDS = 4

def checked_screen_reach(value) -> float:
    """Row screening's step length factor (:attr:`DaqpWorkspace.screen_reach`, the
    ``qp_options`` key ``screen_reach``) as a float, or a :class:`ControllerError`: it must be
    a finite number >= 0 (0: no screening)."""
    try:
        reach = float(value)
    except (TypeError, ValueError):
        reach = math.nan
    if not (reach >= 0 and math.isfinite(reach)):
        raise ControllerError(f"screen_reach (DAQP's row screening) must be a finite number "
                              f">= 0 (0: no screening), got {value!r}")
    return reach


#: Environment variable selecting the DAQP path: ``c`` (default: :func:`daqp_library`) or
#: ``python`` (the Python daqp package; also the fallback).
DAQP_ENV = "CRANE_PIN_DAQP"


class DaqpWorkspace:
    """One DAQP workspace in C (:data:`DAQP_SOURCE`) on preallocated arrays, set up at the first
    :meth:`step` and updated with all the QP's data at every later one (the working set from
    ``sense``: the warm start); freed with the object.

    Parameters
    ----------
    lib
        :func:`daqp_library`.
    H, f, A, bupper, blower
        The QP in DAQP's layout: ``H`` (n, n), ``A`` row-major (m - n, n), bounds ``[simple (n);
        general]``, float64, contiguous.
    sense
        Constraint states (m,), ``intc``: the warm start (1 active at the upper bound, 3 at the
        lower one, 0 inactive), overwritten by DAQP.
    x, lam
        Outputs (n,), (m,).
    settings
        :func:`daqp_settings`.
    sense_f
        ``sense`` as float64 (a CasADi output), copied into ``sense`` at each step; or ``None``.
    condensed
        A :class:`CondensedQP` writing this QP: condensed in the same call; or ``None``.
    screen_reach
        Row screening's step length factor (:attr:`screen_reach`; ``0``: none).

    The step returns 0 when ``x`` and ``lam`` hold an answer: optimal, or DAQP's iteration cap's
    (:attr:`exitflag` -4; casadi's DAQP has no time limit, the cap bounds the time); the caller
    checks that one for primal feasibility.
    """

    def __init__(self, lib: ctypes.CDLL, H: np.ndarray, f: np.ndarray, A: np.ndarray,
                 bupper: np.ndarray, blower: np.ndarray, sense: np.ndarray, x: np.ndarray,
                 lam: np.ndarray, settings: np.ndarray, sense_f: np.ndarray | None = None,
                 condensed: CondensedQP | None = None,
                 screen_reach: float = SCREEN_REACH) -> None:
        n, m = f.size, bupper.size
        want = {"H": (H, n * n, float), "f": (f, n, float), "A": (A, (m - n) * n, float),
                "bupper": (bupper, m, float), "blower": (blower, m, float),
                "sense": (sense, m, np.intc), "x": (x, n, float), "lam": (lam, m, float),
                "settings": (settings, len(DAQP_SETTINGS), float)}
        if sense_f is not None:
            want["sense_f"] = (sense_f, m, float)
        for name, (a, size, dtype) in want.items():
            if a.size != size or a.dtype != dtype or not a.flags.c_contiguous:
                raise ControllerError(f"DAQP workspace: {name} must be {size} contiguous "
                                      f"{np.dtype(dtype).name}, got {a.size} {a.dtype}")
        self._lib = lib
        self.info = np.zeros(5, dtype=np.intc)
        self._dims = np.array([n, m, n], dtype=np.intc)
        ptr = [H, f, A, bupper, blower, sense, sense_f, x, lam, self.info]
        self._keep = (ptr, settings, condensed)
        ptrs = (ctypes.c_void_p * 11)(*[None if a is None else a.ctypes.data for a in ptr],
                                      None if condensed is None
                                      else ctypes.cast(condensed._ptrs, ctypes.c_void_p))
        self._handle = lib.mpc_daqp_new(self._dims.ctypes.data, ptrs, settings.ctypes.data)
        if not self._handle:
            raise MemoryError("DAQP workspace")
        self._free = lib.mpc_daqp_free
        self.step = functools.partial(lib.mpc_daqp_step, self._handle)
        self.screen_reach = screen_reach

    @property
    def screen_reach(self) -> float:
        """Row screening's step length factor (``0``: DAQP gets every general row).

        After the first step, DAQP solves on the general rows in the warm start's working set,
        the equalities and the rows whose slack at ``V = 0`` is below ``|A_r|₂ · reach ·
        |V_prev|₂`` (``V_prev`` the last answer); every other row is then evaluated at the
        answer and the violated ones join for another solve (at most
        :data:`SCREEN_ROUNDS`, then one with every row; the rounds share DAQP's iteration
        cap). An answer that violates no dropped row is the full QP's answer (the dropped rows
        inactive with zero multipliers), so the factor moves the time, not the answer."""
        return self._screen_reach

    @screen_reach.setter
    def screen_reach(self, value: float) -> None:
        value = checked_screen_reach(value)
        self._screen_reach = value
        self._lib.mpc_daqp_screen(self._handle, value, SCREEN_ROUNDS)

    @property
    def kept_rows(self) -> int:
        """General rows DAQP solved the last step's QP with (after screening)."""
        return int(self.info[3])

    @property
    def rounds(self) -> int:
        """Solves of the last step (``1`` unless a screened row was violated)."""
        return int(self.info[4])

    @property
    def exitflag(self) -> int:
        """DAQP's exit flag of the last step (0 when it failed before the solve)."""
        return int(self.info[0])

    @property
    def iterations(self) -> int:
        """DAQP's iterations in the last step."""
        return int(self.info[1])

    @property
    def failed_part(self) -> str:
        """Where the last step failed: ``""``, ``"condensing"``, ``"setup"`` (e.g. a Hessian
        that is not positive definite), ``"update"`` or ``"solve"``."""
        return ("", "condensing", "setup", "update", "solve")[int(self.info[2])]

    def __del__(self) -> None:
        handle, self._handle = getattr(self, "_handle", None), None
        if handle:
            self._free(handle)


def stage_layout(nx: int, nv: int, nc: int, nf: int) -> int:
    """Length of one stage's packed column (see :data:`SOURCE`)."""
    return 2 * nx * nx + nx * nv + nx + nv * nx + nv * nv + nx + nv + nc * nx + nc * nv + nc \
        + nf + 2 * nv


class CondensedQP:
    """One call of the C condensing on preallocated arrays.

    Parameters
    ----------
    dims
        ``(N, nx, nv, nu, nc, nf, nV, nrow)``: ``nx`` the augmented state, ``v = (u, s)`` of
        ``nu`` inputs and ``nv - nu`` slacks, ``nV`` QP variables (the input blocks' first,
        then the slack blocks'), ``nrow`` general rows.
    input_block, slack_column
        Per stage (N,): its input block, and the column of its first slack in ``V``.
    fin
        Bounded state indices (nf,).
    lamidx
        Per QP constraint (``nV`` simple then ``nrow`` general), the index in ``z`` of the NLP
        multiplier that warm-starts it, -1 for none.
    stages, term, z
        The packed stage columns (ns, N), the terminal ``[Q_N; q_N]``, the iteration input.
    bounds
        ``(lbc, ubc, x_lb[fin], x_ub[fin])``, constant.
    x0_offset, w0_offset
        Where ``x̃(t)`` and ``x̄_0`` start in ``z``.
    H, g, A, bu, bl, sense
        Outputs in DAQP's layout (``A`` row-major (nrow, nV), bounds ``[simple; general]``).
    nx_dynamic
        The leading states ``A_k`` acts on (the model's, before the augmented previous input),
        ``None``: all; ``A_k``'s other rows and columns must be zero (they are skipped).

    The slacks must not enter the dynamics nor couple with the state in the cost (``B_k``'s
    slack columns, ``S_k``'s slack rows zero), as in :class:`mpc.nmpc.transcription.
    Transcription`: ``G_k`` and ``Λ_k`` then have input columns only. ``Q_k`` and ``Q_N`` must be
    symmetric (``2 C_xᵀC_x``): the condensing reads their columns for their rows. The input
    blocks must not decrease over the stages.
    """

    def __init__(self, dims: tuple[int, ...], input_block, slack_column, fin, lamidx,
                 stages: np.ndarray, term: np.ndarray, z: np.ndarray, bounds: tuple,
                 x0_offset: int, w0_offset: int, H: np.ndarray, g: np.ndarray, A: np.ndarray,
                 bu: np.ndarray, bl: np.ndarray, sense: np.ndarray,
                 nx_dynamic: int | None = None) -> None:
        self._lib = library()
        N, nx, nv, nu, nc, nf, nV, nrow = dims
        if nx_dynamic is not None and not 0 < nx_dynamic <= nx:
            raise ControllerError(f"condensing: nx_dynamic must be in 1..{nx}, got {nx_dynamic}")
        n_in = (int(np.max(input_block)) + 1) * nu
        if np.any(np.diff(np.asarray(input_block)) < 0):
            raise ControllerError("condensing: input_block must not decrease over the stages, "
                                  f"got {np.asarray(input_block).tolist()}")
        ns = stage_layout(nx, nv, nc, nf)
        # G, E, Λ and μ hold 4-vectors on the C's small-state path (nx, nu <= 4): at least 4
        nxp = max(nx, 4)
        if stages.shape != (ns, N) or not stages.flags.f_contiguous:
            raise ControllerError(f"condensing: stage data must be ({ns}, {N}) column-major")
        self._keep = [
            np.array([N, nx, nv, nx if nx_dynamic is None else nx_dynamic, nc, nf, nV, nrow,
                      ns, x0_offset, w0_offset, nu, n_in], dtype=np.intc),
            np.ascontiguousarray(input_block, dtype=np.intc),
            np.ascontiguousarray(fin if len(fin) else [0], dtype=np.intc),
            np.ascontiguousarray(lamidx, dtype=np.intc),
            stages, term, z, *(np.ascontiguousarray(b, float) if len(b) else np.zeros(1)
                               for b in bounds),
            # G, E, Λ (two), μ (two)
            np.zeros((N + 1) * nxp * n_in), np.zeros((N + 1) * nxp), np.zeros(nxp * n_in),
            np.zeros(nxp * n_in), np.zeros(nxp), np.zeros(nxp), H, g, A, bu, bl, sense,
            np.zeros(nx * nu),
            np.ascontiguousarray(slack_column, dtype=np.intc), np.zeros(nc + 1)]
        for a in self._keep:
            if not a.flags.c_contiguous and not a.flags.f_contiguous:
                raise ControllerError("condensing: arrays must be contiguous")
        self._ptrs = (ctypes.c_void_p * len(self._keep))(*[a.ctypes.data for a in self._keep])
        self._call = self._lib.mpc_condense

    def __call__(self) -> int:
        """Condense; 0 on success."""
        return self._call(self._ptrs)


class ExpandedStep:
    """One call of the C expansion (``mpc_expand`` of :data:`SOURCE`) on preallocated arrays:
    the condensed QP's answer back to the full trajectory and multipliers, with its KKT check.

    Writes ``out = [w+; lam_x+; lam_g+; kkt; max|Δw|; prim]`` (the layout of the CasADi ``post``
    of :mod:`mpc.nmpc.rti`): ``w+ = w + Δw`` with ``Δx̃_0 = x̃(t) − x̄_0``, ``v_k`` the
    columns of ``V`` of stage ``k`` and ``Δx̃_{k+1} = A_k Δx̃_k + B_k v_k + b_k`` from the same
    stage columns the condensing reads; the multipliers by the pairs ``out[dst] = lam[src]``
    (the rest zero); ``kkt`` the stationarity residual ``|H x + g + λ_x + Aᵀ λ_A|∞ / (1 +
    |g|∞)``, ``prim`` the largest bound or row violation. A NaN answer gives a NaN ``kkt`` and
    ``max|Δw|`` (CasADi's ``fmax`` would drop it).

    Parameters
    ----------
    dims
        ``(N, nx, nv, nu, nV, nrow)`` as :class:`CondensedQP`'s.
    input_block, slack_column
        Per stage (N,): its input block, and the column of its first slack in ``V``.
    order
        Indices into ``w`` of ``[Δx̃_0, v_0, Δx̃_1, v_1, .., Δx̃_N]`` (N (nx + nv) + nx,).
    dst, src
        The multipliers: index into ``out`` (``nw ..``) and into ``lam`` of each pair.
    nw, nlam
        Length of ``w`` and of the multipliers ``[lam_x; lam_g]`` in ``out``.
    stages, z, x0_offset
        The packed stage columns (ns, N) (see :data:`SOURCE`), the iteration input ``z`` (``w``
        first) and where ``x̃(t)`` starts in it.
    H, g, A, bu, bl, x, lam
        The QP in DAQP's layout (``A`` row-major) and its answer.
    out
        ``(nw + nlam + 3,)``.
    """

    def __init__(self, dims: tuple[int, ...], input_block, slack_column, order, dst, src,
                 nw: int, nlam: int, stages: np.ndarray, z: np.ndarray, x0_offset: int,
                 H: np.ndarray, g: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray,
                 x: np.ndarray, lam: np.ndarray, out: np.ndarray) -> None:
        N, nx, nv, nu, nV, nrow = dims
        ns = stages.shape[0]
        if len(order) != N * (nx + nv) + nx or len(dst) != len(src) or \
                out.size != nw + nlam + 3 or stages.shape[1] != N:
            raise ControllerError(f"expansion: order ({len(order)}), multiplier pairs "
                                  f"({len(dst)}, {len(src)}), out ({out.size}) or stages "
                                  f"{stages.shape} do not fit N = {N}, nx = {nx}, nv = {nv}")
        want = {"stages": stages, "z": z, "H": H, "g": g, "A": A, "bu": bu, "bl": bl, "x": x,
                "lam": lam, "out": out}
        for name, a in want.items():
            # the C side reads the stage columns column-major and everything else (A: rows)
            # in C order
            layout = a.flags.f_contiguous if name == "stages" else a.flags.c_contiguous
            if a.dtype != float or not layout:
                raise ControllerError(f"expansion: {name} must be "
                                      f"{'column-major' if name == 'stages' else 'C-contiguous'}"
                                      " float64")
        if H.size != nV * nV or A.size != nrow * nV or lam.size != nV + nrow or x.size != nV:
            raise ControllerError(f"expansion: the QP's arrays do not fit nV = {nV}, "
                                  f"nrow = {nrow}")
        idx = [np.ascontiguousarray(a, dtype=np.intc)
               for a in (input_block, slack_column, order, dst, src)]
        if idx[3].size and (idx[3].min() < nw or idx[3].max() >= nw + nlam):
            raise ControllerError("expansion: a multiplier is written outside [lam_x; lam_g]")
        self._lib = library()
        self._keep = [np.array([N, nx, nv, nu, nV, nrow, ns, nw, nlam, len(dst), x0_offset],
                               dtype=np.intc),
                      *(a if a.size else np.zeros(1, np.intc) for a in idx),
                      stages, z, H, g, A, bu, bl, x, lam, out, np.zeros(2 * nx + nv + nV)]
        self._ptrs = (ctypes.c_void_p * len(self._keep))(*[a.ctypes.data for a in self._keep])
        self._call = self._lib.mpc_expand

    def __call__(self) -> int:
        """Expand; 0 on success."""
        return self._call(self._ptrs)


class KKTCheck:
    """One call of the C KKT check (``mpc_kkt`` of :data:`SOURCE`) of a dense QP's answer in
    DAQP's layout, for a QP that CasADi condensed (whose ``post`` then expands without it):
    ``out[0]`` the stationarity residual ``|H x + g + λ_x + Aᵀ λ_A|∞ / (1 + |g|∞)``, ``out[2]``
    the largest bound or row violation, ``out[1]`` left alone (the caller's ``max|Δw|``). The
    same check as :class:`ExpandedStep`'s, and on finite answers as ``mpc.nmpc.rti._kkt_check``
    on CasADi expressions, with the products in vector registers (the 2-D benchmark's dense
    40 x 40 ``H`` and ``A``: 35k instructions per step as CasADi's sparse loops). A NaN in the
    answer makes ``out[0]`` or ``out[2]`` NaN, so the step rejects it (CasADi's ``fmax`` and
    ``norm_inf`` skip NaN; on the Python daqp package's path DAQP's own exit flag rejects such
    an answer first).

    Parameters
    ----------
    lib
        :func:`daqp_library` (which holds :data:`SOURCE`): the check goes with DAQP's C path.
    H, g, A, bu, bl, x, lam
        The QP in DAQP's layout (``H`` (nV, nV), ``A`` (nrow, nV) row-major, bounds and ``lam``
        ``[simple; general]``) and its answer: C-contiguous float64 arrays, read at each call.
    out
        (3,) float64 view the results go to.
    """

    def __init__(self, lib: ctypes.CDLL, H: np.ndarray, g: np.ndarray, A: np.ndarray,
                 bu: np.ndarray, bl: np.ndarray, x: np.ndarray, lam: np.ndarray,
                 out: np.ndarray) -> None:
        nV = x.size
        nrow = A.size // nV if nV else 0
        arrays = {"H": H, "g": g, "A": A, "bu": bu, "bl": bl, "x": x, "lam": lam, "out": out}
        for name, a in arrays.items():
            if a.dtype != float or not a.flags.c_contiguous:
                raise ControllerError(f"KKT check: {name} must be C-contiguous float64")
        if (H.size != nV * nV or A.size != nrow * nV or g.size != nV or lam.size != nV + nrow
                or bu.size != nV + nrow or bl.size != nV + nrow or out.size != 3):
            raise ControllerError(f"KKT check: the QP's arrays do not fit nV = {nV}, "
                                  f"nrow = {nrow} (out: 3 entries, got {out.size})")
        self._keep = [np.array([nV, nrow], dtype=np.intc), H, g, A, bu, bl, x, lam, out,
                      np.zeros(max(nV, 1))]
        self._ptrs = (ctypes.c_void_p * len(self._keep))(*[a.ctypes.data for a in self._keep])
        self._call = lib.mpc_kkt

    def __call__(self) -> int:
        """Check; 0 on success."""
        return self._call(self._ptrs)


class _Call(ctypes.Structure):
    """``mpc_call`` of :data:`DAQP_SOURCE`: one compiled CasADi function on fixed buffers."""
    _fields_ = [("f", ctypes.c_void_p), ("arg", ctypes.c_void_p), ("res", ctypes.c_void_p),
                ("iw", ctypes.c_void_p), ("w", ctypes.c_void_p)]


class CompiledCall:
    """A compiled CasADi function bound to numpy arrays, for C code to call directly.

    Parameters
    ----------
    f
        An external function of :func:`crane_pin.symbolic.codegen.library_of` (its library
        known).
    args, res
        Its inputs and outputs: contiguous float64 arrays of ``f.nnz_in(i)`` and
        ``f.nnz_out(i)`` entries (``None`` for an output nobody reads: the code skips it).

    The entry is called with ``mem = 0`` and no checkout: right for CasADi's generated code of
    SX functions and maps and for the lane maps, which keep no memory between calls.

    Raises
    ------
    ControllerError
        When ``f``'s library is unknown or an array does not fit.
    """

    def __init__(self, f: ca.Function, args: list[np.ndarray],
                 res: list[np.ndarray | None]) -> None:
        from crane_pin.symbolic.codegen import library_of
        library = library_of(f)
        if library is None:
            raise ControllerError(f"'{f.name()}' is not a compiled function of known library")
        if len(args) != f.n_in() or len(res) != f.n_out():
            raise ControllerError(f"'{f.name()}' takes {f.n_in()} inputs and {f.n_out()} "
                                  f"outputs, got {len(args)} and {len(res)}")
        for kind, arrays, sizes in (("input", args, f.nnz_in), ("output", res, f.nnz_out)):
            for i, a in enumerate(arrays):
                if a is not None and (a.dtype != float or not a.flags.c_contiguous
                                      or a.size != sizes(i)):
                    raise ControllerError(f"'{f.name()}' {kind} {i}: {sizes(i)} contiguous "
                                          f"float64 expected, got {a.size} {a.dtype}")
        self.name = f.name()
        self._lib = ctypes.CDLL(str(library))  # held: the entry must outlive this object
        entry = ctypes.cast(getattr(self._lib, self.name), ctypes.c_void_p).value
        # the generated code uses the pointers past its inputs and outputs (up to sz_arg,
        # sz_res) for the functions it calls
        self._arg = (ctypes.c_void_p * max(f.sz_arg(), 1))(*[a.ctypes.data for a in args])
        self._res = (ctypes.c_void_p * max(f.sz_res(), 1))(
            *[None if a is None else a.ctypes.data for a in res])
        self._iw = np.zeros(max(f.sz_iw(), 1), dtype=np.int64)
        self._w = np.zeros(max(f.sz_w(), 1))
        self._keep = (args, res)
        self.call = _Call(entry, ctypes.addressof(self._arg), ctypes.addressof(self._res),
                          self._iw.ctypes.data, self._w.ctypes.data)


class FusedIteration:
    """One RTI iteration of the blocked path in one C call (``mpc_rti_iterate``): ``before``
    (the stage linearisation), the gather ``dst[i, :] = src[i, :]`` of every stage's next state,
    ``after`` (the stage QP blocks and the terminal ones), the condensing and DAQP step of
    ``workspace``, the ``expansion``; the same work as those calls from Python one by one (five
    calls through ctypes and CasADi's function buffers, ~0.02 ms of the 2-D benchmark's step).

    Parameters
    ----------
    lib
        :func:`daqp_library`.
    before, after
        :class:`CompiledCall` lists.
    src, dst
        The gather: a (rows, n) view with unit column stride (rows strided), and a contiguous
        (rows, n) array.
    workspace, expansion
        :class:`DaqpWorkspace` (with its condensing) and :class:`ExpandedStep`.

    Calling returns 0 when the answer is expanded, 1 when a CasADi function returned an
    error, 2 when the QP step failed (``workspace.failed_part`` says where), 3 when the
    expansion did.
    """

    def __init__(self, lib: ctypes.CDLL, before: list[CompiledCall], after: list[CompiledCall],
                 src: np.ndarray, dst: np.ndarray, workspace: DaqpWorkspace,
                 expansion: ExpandedStep) -> None:
        rows, n = dst.shape
        if (src.shape != dst.shape or src.dtype != float or dst.dtype != float
                or not dst.flags.c_contiguous or (n and src.strides[1] != 8)):
            raise ControllerError(f"fused iteration: the gather needs a contiguous (rows, n) "
                                  f"float64 destination and a source of that shape with unit "
                                  f"column stride, got {src.shape} {src.strides} -> "
                                  f"{dst.shape}")
        calls = [*before, *after]
        self._calls = (_Call * max(len(calls), 1))(*[c.call for c in calls])
        spec = np.array([len(before), len(after), rows, n, src.strides[0] // 8], dtype=np.intc)
        self._keep = (spec, calls, src, dst, workspace, expansion)
        self._ptrs = (ctypes.c_void_p * 6)(spec.ctypes.data, ctypes.addressof(self._calls),
                                           src.ctypes.data, dst.ctypes.data,
                                           workspace._handle,
                                           ctypes.addressof(expansion._ptrs))
        self._call = lib.mpc_rti_iterate

    def __call__(self) -> int:
        """One iteration; see the class."""
        return self._call(self._ptrs)
