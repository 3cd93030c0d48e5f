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


@ti.kernel
def _full_and_band_products(u: ti.template(), f: ti.template(), o: ti.template(),
                            x: ti.template(), y_band: ti.template(), y_full: ti.template(),
                            n: ti.i32, hb: ti.template()):
    for i in range(hb + 1, hb + 1 + n):
        w = ti.Vector([x[i - hb + k] for k in ti.static(range(2 * hb + 1))], dt=ti.f64)
        y_band[i] = banded.window_row(u, i, w, hb + 1)
        y_full[i] = banded.full_row(f, banded.row(o[i]), w)


@pytest.mark.parametrize("hb", [HB, STITCHED_HB])
def test_full_row_tables_hold_every_row_once_and_give_the_bands_products(taichi, hb):
    """banded.full_rows: each distinct row of M, K, C stored once in full; every row's entries
    are the band's (its left ones as the band stores them), and a product from them equals the
    band's (bit for bit with the hand-written sums of the two-wire band)."""
    n, pad = 40, hb + 1
    periodic = sp.block_diag([_random_band(10, seed=3, hb=2)] * 4, format="csr")  # repeats
    bands = [banded.sym_band(m, hb) for m in (periodic, 2.0 * periodic, _random_band(n, 4, hb))]
    row_hb = np.zeros(n + 2 * pad, dtype=np.int64)
    row_hb[pad:pad + n] = hb
    row_hb[pad + 10:pad + 20] = min(hb, HB)  # a narrower run: stored narrower
    tables, offsets = banded.full_rows(bands[:2], row_hb, hb)
    assert len(tables[0]) < (n + 1) * (2 * hb + 1)  # the repeated rows once
    for band, table in zip(bands[:2], tables, strict=True):
        u = band.reshape(-1, hb + 1)
        for i in range(pad, pad + n):
            h, c = row_hb[i], offsets[i] + row_hb[i]
            assert [table[c + k] for k in range(h + 1)] == list(u[i, :h + 1])
            assert [table[c - k] for k in range(1, h + 1)] == [u[i - k, k] for k in range(1, h + 1)]
    tables, offsets = banded.full_rows([bands[2]], np.where(row_hb > 0, hb, 0), hb)
    fields = {}
    for name, arr in (("u", bands[2]), ("f", tables[0])):
        fields[name] = ti.field(ti.f64, shape=len(arr))
        fields[name].from_numpy(arr)
    o = ti.field(ti.i32, shape=n + 2 * pad)
    o.from_numpy(offsets.astype(np.int32))
    x, y1, y2 = (ti.field(ti.f64, shape=n + 2 * pad) for _ in range(3))
    x.from_numpy(np.random.default_rng(5).normal(size=n + 2 * pad))
    _full_and_band_products(fields["u"], fields["f"], o, x, y1, y2, n, hb)
    if hb == HB:  # the hand-written sums: the same bit for bit
        assert np.array_equal(y1.to_numpy(), y2.to_numpy())
    else:  # the generic sums: Taichi's fast math may reassociate them, to the last bit
        assert np.allclose(y1.to_numpy(), y2.to_numpy(), rtol=1e-14, atol=1e-14)
