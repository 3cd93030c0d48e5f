"""Banded symmetric storage, Cholesky factor and solves, for Taichi kernels and numpy.

Storage (``PAD`` zero rows before and after, so no branch tests the ends):

* full band: ``A[(i + PAD) * BW + k + HB] = A[i, i + k]`` for ``k = -HB..HB``;
* Cholesky factor ``A = L L^T``: ``F[(i + PAD) * W + k] = L[i, i - k]`` for ``k = 1..HB`` and
  ``F[(i + PAD) * W] = 1 / L[i, i]``.

The solves split each row's sum into independent partial sums so that only
one multiply-add per row waits for the previous row (the loops are latency-bound).
"""


import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import taichi as ti

HB = 5  #: half-bandwidth
BW = 2 * HB + 1  #: full band width
W = HB + 1  #: factor row width
PAD = HB + 1  #: zero rows before and after


def full_band(a: sp.spmatrix) -> np.ndarray:
    """Flat padded full-band storage of a (symmetric) sparse matrix."""
    coo = sp.coo_matrix(a)
    n = a.shape[0]
    k = coo.col - coo.row
    if np.any(np.abs(k) > HB):
        raise ValueError(f"matrix bandwidth exceeds {HB}")
    out = np.zeros((n + 2 * PAD, BW))
    np.add.at(out, (coo.row + PAD, k + HB), coo.data)
    return out.ravel()


def cholesky_band(a: sp.spmatrix) -> np.ndarray:
    """Flat padded Cholesky factor storage of an SPD banded matrix."""
    n = a.shape[0]
    dense_band = np.zeros((HB + 1, n))  # scipy lower form: ab[k, j] = A[j + k, j]
    coo = sp.coo_matrix(a)
    low = coo.row >= coo.col
    np.add.at(dense_band, (coo.row[low] - coo.col[low], coo.col[low]), coo.data[low])
    c = sla.cholesky_banded(dense_band, lower=True)  # c[k, j] = L[j + k, j]
    out = np.zeros((n + 2 * PAD, W))
    out[PAD:PAD + n, 0] = 1.0 / c[0]
    for k in range(1, HB + 1):
        out[PAD + k:PAD + n, k] = c[k, : n - k]
    return out.ravel()


def solve_numpy(factor: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Plain-numpy solve with the factor storage (the reference for the kernels)."""
    n = len(rhs)
    f = factor.reshape(-1, W)
    y = np.zeros(n + 2 * PAD)
    y[PAD:PAD + n] = rhs
    for i in range(PAD, PAD + n):
        y[i] = (y[i] - sum(f[i, k] * y[i - k] for k in range(1, HB + 1))) * f[i, 0]
    for i in range(PAD + n - 1, PAD - 1, -1):
        y[i] = (y[i] - sum(f[i + k, k] * y[i + k] for k in range(1, HB + 1))) * f[i, 0]
    return y[PAD:PAD + n]


@ti.func
def forward(f: ti.template(), y: ti.template(), i0: ti.i32, i1: ti.i32):
    """Forward substitution ``y <- L^-1 y`` over padded rows [i0, i1), without the diagonal."""
    for i in range(i0, i1):
        o = i * W
        p = (f[o + 2] * y[i - 2] + f[o + 3] * y[i - 3]) + (f[o + 4] * y[i - 4] + f[o + 5] * y[i - 5])
        y[i] = ((y[i] - p) - f[o + 1] * y[i - 1]) * f[o]


@ti.func
def backward(f: ti.template(), y: ti.template(), i0: ti.i32, i1: ti.i32):
    """Backward substitution ``y <- L^-T y`` over padded rows [i0, i1), last row first."""
    for r in range(i1 - i0):
        i = i1 - 1 - r
        p = (f[(i + 2) * W + 2] * y[i + 2] + f[(i + 3) * W + 3] * y[i + 3]) \
            + (f[(i + 4) * W + 4] * y[i + 4] + f[(i + 5) * W + 5] * y[i + 5])
        y[i] = ((y[i] - p) - f[(i + 1) * W + 1] * y[i + 1]) * f[i * W]


@ti.func
def band_row(a: ti.template(), x: ti.template(), i: ti.i32) -> ti.f64:
    """Row i (padded) of the full-band product ``A x``."""
    o = i * BW + HB
    s0 = a[o] * x[i] + (a[o - 1] * x[i - 1] + a[o + 1] * x[i + 1])
    s1 = (a[o - 2] * x[i - 2] + a[o + 2] * x[i + 2]) + (a[o - 3] * x[i - 3] + a[o + 3] * x[i + 3])
    s2 = (a[o - 4] * x[i - 4] + a[o + 4] * x[i + 4]) + (a[o - 5] * x[i - 5] + a[o + 5] * x[i + 5])
    return (s0 + s1) + s2


@ti.kernel
def solve_kernel(f: ti.template(), y: ti.template(), n: ti.i32):
    """Solve ``A y = y`` in place on a padded field (test and benchmark entry point)."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        forward(f, y, PAD, PAD + n)
        backward(f, y, PAD, PAD + n)


@ti.kernel
def matvec_kernel(a: ti.template(), x: ti.template(), y: ti.template(), n: ti.i32):
    """``y = A x`` on padded fields (test and benchmark entry point)."""
    for i in range(PAD, PAD + n):
        y[i] = band_row(a, x, i)
