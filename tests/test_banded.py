"""The banded Taichi kernels against numpy/scipy on a small random SPD band matrix."""

import numpy as np
import pytest
import scipy.sparse as sp
import taichi as ti

from taichi_ocl import banded
from taichi_ocl.banded import HB, STITCHED_HB


def _random_band(n, seed=1, hb=HB):
    rng = np.random.default_rng(seed)
    a = sp.diags([rng.uniform(-1, 1, n - k) for k in range(1, hb + 1)], list(range(1, hb + 1)),
                 shape=(n, n))
    a = a + a.T + sp.diags(np.full(n, 12.0))
    return sp.csr_matrix(a)


@pytest.mark.parametrize("hb", [HB, STITCHED_HB])
def test_banded_solve_and_matvec_kernels(taichi, hb):
    """For the two-wire band (hand-written sums) and the stitched one (the generic sums)."""
    n, pad = 23, hb + 1
    a = _random_band(n, hb=hb)
    rhs = np.random.default_rng(2).normal(size=n)
    fwd, bwd = banded.cholesky_band(a, hb)
    expected = np.linalg.solve(a.toarray(), rhs)
    assert np.allclose(banded.solve_numpy((fwd, bwd), rhs, hb), expected, rtol=1e-12)
    g = ti.field(ti.f64, shape=len(fwd))
    g.from_numpy(fwd)
    h = ti.field(ti.f64, shape=len(bwd))
    h.from_numpy(bwd)
    y = ti.field(ti.f64, shape=(2, n + 2 * pad))  # two lanes share the factor
    buf = np.zeros((2, n + 2 * pad))
    buf[0, pad:pad + n] = rhs
    buf[1, pad:pad + n] = 2.0 * rhs[::-1]
    y.from_numpy(buf)
    banded.solve_kernel(g, h, y, n, hb)
    assert np.allclose(y.to_numpy()[0, pad:pad + n], expected, rtol=1e-12)
    second = np.linalg.solve(a.toarray(), 2.0 * rhs[::-1])
    assert np.allclose(y.to_numpy()[1, pad:pad + n], second, rtol=1e-12)
    buf = buf[0]
    band = ti.field(ti.f64, shape=len(banded.sym_band(a, hb)))
    band.from_numpy(banded.sym_band(a, hb))
    x = ti.field(ti.f64, shape=n + 2 * pad)
    x.from_numpy(buf)
    out = ti.field(ti.f64, shape=n + 2 * pad)
    banded.matvec_kernel(band, x, out, n, hb)
    assert np.allclose(out.to_numpy()[pad:pad + n], a @ rhs, rtol=1e-13)
