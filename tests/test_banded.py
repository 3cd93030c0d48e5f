"""The banded Taichi kernels against numpy/scipy on a small random SPD band matrix."""

import numpy as np
import scipy.sparse as sp
import taichi as ti

from taichi_ocl import banded
from taichi_ocl.banded import HB, PAD


def _random_band(n, seed=1):
    rng = np.random.default_rng(seed)
    a = sp.diags([rng.uniform(-1, 1, n - k) for k in range(1, HB + 1)], list(range(1, HB + 1)),
                 shape=(n, n))
    a = a + a.T + sp.diags(np.full(n, 12.0))
    return sp.csr_matrix(a)


def test_banded_solve_and_matvec_kernels(taichi):
    n = 23
    a = _random_band(n)
    rhs = np.random.default_rng(2).normal(size=n)
    fwd, bwd = banded.cholesky_band(a)
    expected = np.linalg.solve(a.toarray(), rhs)
    assert np.allclose(banded.solve_numpy((fwd, bwd), rhs), expected, rtol=1e-12)
    g = ti.field(ti.f64, shape=len(fwd))
    g.from_numpy(fwd)
    h = ti.field(ti.f64, shape=len(bwd))
    h.from_numpy(bwd)
    y = ti.field(ti.f64, shape=(2, n + 2 * PAD))  # two lanes share the factor
    buf = np.zeros((2, n + 2 * PAD))
    buf[0, PAD:PAD + n] = rhs
    buf[1, PAD:PAD + n] = 2.0 * rhs[::-1]
    y.from_numpy(buf)
    banded.solve_kernel(g, h, y, n)
    assert np.allclose(y.to_numpy()[0, PAD:PAD + n], expected, rtol=1e-12)
    second = np.linalg.solve(a.toarray(), 2.0 * rhs[::-1])
    assert np.allclose(y.to_numpy()[1, PAD:PAD + n], second, rtol=1e-12)
    buf = buf[0]
    band = ti.field(ti.f64, shape=len(banded.sym_band(a)))
    band.from_numpy(banded.sym_band(a))
    x = ti.field(ti.f64, shape=n + 2 * PAD)
    x.from_numpy(buf)
    out = ti.field(ti.f64, shape=n + 2 * PAD)
    banded.matvec_kernel(band, x, out, n)
    assert np.allclose(out.to_numpy()[PAD:PAD + n], a @ rhs, rtol=1e-13)
