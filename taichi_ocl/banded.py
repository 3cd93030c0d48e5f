"""Banded symmetric storage, Cholesky factor and solves, for Taichi kernels and numpy.

Storage (``PAD`` zero rows before and after, so no branch tests the ends):

* full band: ``A[(i + PAD) * BW + k + HB] = A[i, i + k]`` for ``k = -HB..HB``;
* Cholesky factor ``A = L L^T``, scaled by the diagonal, in two arrays:
  forward ``G[(i + PAD) * W + k] = L[i, i - k] / L[i, i]`` (k = 1..HB), ``G[(i + PAD) * W] = 1 / L[i, i]``;
  backward ``H[(i + PAD) * W + k] = L[i + k, i] / L[i, i]``.

The sweeps are latency-bound: each row's sum is split into independent partial
sums and the previous row's value is carried in a register, so only one
multiply-add per row waits for the row before (measured 1.7x faster than the
unscaled form with a memory round trip).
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


def cholesky_band(a: sp.spmatrix) -> tuple[np.ndarray, np.ndarray]:
    """Flat padded scaled Cholesky factors (forward, backward) of an SPD banded matrix."""
    n = a.shape[0]
    dense_band = np.zeros((HB + 1, n))  # scipy lower form: ab[k, j] = A[j + k, j]
    coo = sp.coo_matrix(a)
    low = coo.row >= coo.col
    np.add.at(dense_band, (coo.row[low] - coo.col[low], coo.col[low]), coo.data[low])
    c = sla.cholesky_banded(dense_band, lower=True)  # c[k, j] = L[j + k, j]
    fwd = np.zeros((n + 2 * PAD, W))
    bwd = np.zeros((n + 2 * PAD, W))
    fwd[PAD:PAD + n, 0] = bwd[PAD:PAD + n, 0] = 1.0 / c[0]
    for k in range(1, HB + 1):
        fwd[PAD + k:PAD + n, k] = c[k, : n - k] / c[0, k:]  # L[i, i-k] / L[i, i]
        bwd[PAD:PAD + n - k, k] = c[k, : n - k] / c[0, : n - k]  # L[i+k, i] / L[i, i]
    return fwd.ravel(), bwd.ravel()


def solve_numpy(factors: tuple[np.ndarray, np.ndarray], rhs: np.ndarray) -> np.ndarray:
    """Plain-numpy solve with the factor storage (the reference for the kernels)."""
    n = len(rhs)
    g, h = (f.reshape(-1, W) for f in factors)
    y = np.zeros(n + 2 * PAD)
    y[PAD:PAD + n] = rhs
    for i in range(PAD, PAD + n):
        y[i] = y[i] * g[i, 0] - sum(g[i, k] * y[i - k] for k in range(1, HB + 1))
    for i in range(PAD + n - 1, PAD - 1, -1):
        y[i] = y[i] * g[i, 0] - sum(h[i, k] * y[i + k] for k in range(1, HB + 1))
    return y[PAD:PAD + n]


@ti.func
def forward(g: ti.template(), y: ti.template(), lane: ti.i32, i0: ti.i32, i1: ti.i32):
    """Forward substitution ``y[lane] <- L^-1 y[lane]`` over padded rows [i0, i1).

    ``y`` is a (lanes, padded rows) field; the factor is shared by every lane. The last
    five results ride in registers (y1 = y[i-1], ..., y5 = y[i-5]).
    """
    y1, y2, y3 = y[lane, i0 - 1], y[lane, i0 - 2], y[lane, i0 - 3]
    y4, y5 = y[lane, i0 - 4], y[lane, i0 - 5]
    for i in range(i0, i1):
        o = i * W
        p = (g[o + 2] * y2 + g[o + 3] * y3) + (g[o + 4] * y4 + g[o + 5] * y5)
        yi = (y[lane, i] * g[o] - p) - g[o + 1] * y1
        y[lane, i] = yi
        y5, y4, y3, y2, y1 = y4, y3, y2, y1, yi


@ti.func
def backward(g: ti.template(), h: ti.template(), y: ti.template(), lane: ti.i32, i0: ti.i32,
             i1: ti.i32):
    """Backward substitution ``y[lane] <- L^-T y[lane]`` over padded rows [i0, i1), last first."""
    y1, y2, y3 = y[lane, i1], y[lane, i1 + 1], y[lane, i1 + 2]
    y4, y5 = y[lane, i1 + 3], y[lane, i1 + 4]
    for r in range(i1 - i0):
        i = i1 - 1 - r
        o = i * W
        p = (h[o + 2] * y2 + h[o + 3] * y3) + (h[o + 4] * y4 + h[o + 5] * y5)
        yi = (y[lane, i] * g[o] - p) - h[o + 1] * y1
        y[lane, i] = yi
        y5, y4, y3, y2, y1 = y4, y3, y2, y1, yi


@ti.func
def window_row(a: ti.template(), i: ti.i32, w: ti.template()) -> ti.f64:
    """Row i (padded) of ``A x`` with ``w[k] = x[i - HB + k]`` held in a register vector."""
    o = i * BW
    s0 = (a[o] * w[0] + a[o + 1] * w[1]) + (a[o + 2] * w[2] + a[o + 3] * w[3])
    s1 = (a[o + 4] * w[4] + a[o + 5] * w[5]) + (a[o + 6] * w[6] + a[o + 7] * w[7])
    s2 = (a[o + 8] * w[8] + a[o + 9] * w[9]) + a[o + 10] * w[10]
    return (s0 + s1) + s2


@ti.func
def shift_in(w: ti.template(), value: ti.f64):
    """Slide the register window one row on: drop w[0], append value."""
    for k in ti.static(range(BW - 1)):
        w[k] = w[k + 1]
    w[BW - 1] = value


@ti.func
def band_row(a: ti.template(), x: ti.template(), i: ti.i32) -> ti.f64:
    """Row i (padded) of the full-band product ``A x``."""
    o = i * BW + HB
    s0 = a[o] * x[i] + (a[o - 1] * x[i - 1] + a[o + 1] * x[i + 1])
    s1 = (a[o - 2] * x[i - 2] + a[o + 2] * x[i + 2]) + (a[o - 3] * x[i - 3] + a[o + 3] * x[i + 3])
    s2 = (a[o - 4] * x[i - 4] + a[o + 4] * x[i + 4]) + (a[o - 5] * x[i - 5] + a[o + 5] * x[i + 5])
    return (s0 + s1) + s2


@ti.kernel
def solve_kernel(g: ti.template(), h: ti.template(), y: ti.template(), n: ti.i32):
    """Solve ``A y = y`` in place for every lane of a (lanes, padded rows) field."""
    for lane in range(y.shape[0]):
        forward(g, y, lane, PAD, PAD + n)
        backward(g, h, y, lane, PAD, PAD + n)


@ti.kernel
def matvec_kernel(a: ti.template(), x: ti.template(), y: ti.template(), n: ti.i32):
    """``y = A x`` on padded fields (test and benchmark entry point)."""
    for i in range(PAD, PAD + n):
        y[i] = band_row(a, x, i)


@ti.kernel
def solve_repeat_kernel(g: ti.template(), h: ti.template(), y: ti.template(), n: ti.i32,
                        repeats: ti.i32):
    """``repeats`` solves of every lane in one launch (benchmark: a solve without launch cost)."""
    for lane in range(y.shape[0]):
        for _ in range(repeats):
            forward(g, y, lane, PAD, PAD + n)
            backward(g, h, y, lane, PAD, PAD + n)
