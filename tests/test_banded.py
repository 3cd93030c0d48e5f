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


@pytest.mark.parametrize("hb", [HB, STITCHED_HB])
def test_the_unit_factor_solves_by_rows_down_and_columns_up(taichi, hb):
    """``solve_unit_kernel``: the forward sweep reads the rows of ``unit_band``, the backward
    one its columns from the rows after each (``sweep_row`` forms UNIT and AFTER), two lanes."""
    n, pad = 23, hb + 1
    a = _random_band(n, hb=hb)
    rhs = np.random.default_rng(2).normal(size=n)
    u = ti.field(ti.f64, shape=len(banded.unit_band(a, hb)))
    u.from_numpy(banded.unit_band(a, hb))
    y = ti.field(ti.f64, shape=(2, n + 2 * pad))
    buf = np.zeros((2, n + 2 * pad))
    buf[0, pad:pad + n] = rhs
    buf[1, pad:pad + n] = 2.0 * rhs[::-1]
    y.from_numpy(buf)
    banded.solve_unit_kernel(u, y, n, hb)
    for lane, b in enumerate((rhs, 2.0 * rhs[::-1])):
        expected = np.linalg.solve(a.toarray(), b)
        assert np.allclose(y.to_numpy()[lane, pad:pad + n], expected, rtol=1e-12)


@ti.kernel
def _full_and_band_products(u: ti.template(), f: ti.template(), o: ti.template(),
                            x: ti.template(), y_band: ti.template(), y_full: ti.template(),
                            n: ti.i32, hb: ti.template()):
    for i in range(hb + 1, hb + 1 + n):
        w = ti.Vector([x[i - hb + k] for k in ti.static(range(2 * hb + 1))], dt=ti.f64)
        y_band[i] = banded.window_row(u, i, w, hb + 1)
        y_full[i] = banded.full_row(f, banded.row(o[i]), w, ti.static(banded.full_pattern(hb)))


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


def _two_parity_band(n, seed, extra=()):
    """A symmetric matrix with a catenary's two repeating row patterns (even rows reach +4, +5,
    odd ones +3, +4) and a few extra couplings (``extra``: (row, offset)), like droppers."""
    rng = np.random.default_rng(seed)
    a = sp.lil_matrix((n, n))
    for i in range(n):
        a[i, i] = 12.0 + rng.uniform()
        for k in ((4, 5) if i % 2 == 0 else (3, 4)):
            if i + k < n:
                a[i, i + k] = rng.uniform(-1, 1)
    for i, k in extra:
        a[i, i + k] = rng.uniform(-1, 1)
    a = sp.csr_matrix(a)
    return sp.csr_matrix(sp.triu(a, 1) + sp.triu(a, 1).T + sp.diags(a.diagonal()))


@ti.kernel
def _coded_and_full_products(f: ti.template(), g: ti.template(), code: ti.template(),
                             x: ti.template(), y: ti.template(), y_coded: ti.template(),
                             y_full: ti.template(), n: ti.i32, hb: ti.template(),
                             patterns: ti.template(), group: ti.template()):
    for i in range(hb + 1, hb + 1 + n):
        w = ti.Vector([x[i - hb + k] for k in ti.static(range(2 * hb + 1))], dt=ti.f64)
        v = ti.Vector([y[i - hb + k] for k in ti.static(range(2 * hb + 1))], dt=ti.f64)
        y_coded[i] = banded.coded_row(f, code[i], w, g, v, True, patterns, group)
        o = banded.row(code[i] >> (banded.PATTERN_BITS * banded.PATTERN_GROUPS))
        full = ti.static(banded.full_pattern(hb))
        y_full[i] = banded.full_row(f, o, w, full) + banded.full_row(g, o, v, full)


@ti.kernel
def _paired_and_apart(fg: ti.template(), f: ti.template(), g: ti.template(),
                      code: ti.template(), x: ti.template(), y: ti.template(),
                      y_pair: ti.template(), y_apart: ti.template(), n: ti.i32,
                      hb: ti.template(), patterns: ti.template()):
    for i in range(hb + 1, hb + 1 + n):
        w = ti.Vector([x[i - hb + k] for k in ti.static(range(2 * hb + 1))], dt=ti.f64)
        v = ti.Vector([y[i - hb + k] for k in ti.static(range(2 * hb + 1))], dt=ti.f64)
        y_pair[i] = banded.coded_row(fg, code[i], w, fg, v, banded.PAIRED, patterns, 0)
        y_apart[i] = banded.coded_row(f, code[i], w, g, v, True, patterns, 0)


@pytest.mark.parametrize("hb", [HB, STITCHED_HB])
def test_paired_tables_give_the_products_of_the_tables_apart_bit_for_bit(taichi, hb):
    """K and C interleaved in one field (``banded.paired``, the right-hand side's products): each
    row's ``K w + C v``, in full and with patterns, is the sum of the two products read from the
    tables apart, bit for bit (the same terms in the same order)."""
    n, pad = 48, hb + 1
    rng = np.random.default_rng(hb)
    mats = []
    for _ in range(2):
        a = sp.diags([rng.uniform(-1, 1, size=n - abs(k)) for k in range(-hb, hb + 1)],
                     list(range(-hb, hb + 1)), shape=(n, n))
        mats.append(sp.csr_matrix(sp.triu(a, 1) + sp.triu(a, 1).T + sp.diags(a.diagonal()) * 9))
    row_hb = np.zeros(n + 2 * pad, dtype=np.int64)
    row_hb[pad:pad + n] = hb
    (t0, t1), offsets = banded.full_rows([banded.sym_band(m, hb) for m in mats], row_hb, hb)
    patterns = ((-hb, -1, 0, 1, hb), (-2, 0, 2), (0,))
    kinds = np.arange(n + 2 * pad) % (len(patterns) + 1)
    codes = ((offsets << (banded.PATTERN_BITS * banded.PATTERN_GROUPS)) | kinds).astype(np.int32)
    arrays = {"fg": banded.paired(t0, t1), "f": t0, "g": t1, "code": codes,
              "x": rng.normal(size=n + 2 * pad), "y": rng.normal(size=n + 2 * pad),
              "y_pair": np.zeros(n + 2 * pad), "y_apart": np.zeros(n + 2 * pad)}
    fields = {}
    for name, arr in arrays.items():
        fields[name] = ti.field(ti.i32 if name == "code" else ti.f64, shape=len(arr))
        fields[name].from_numpy(arr)
    _paired_and_apart(*fields.values(), n, hb, patterns)
    pair, apart = fields["y_pair"].to_numpy(), fields["y_apart"].to_numpy()
    assert np.array_equal(pair, apart) and np.count_nonzero(pair) == n
    assert np.array_equal(banded.paired(t0, t1)[1::2], t1)


def test_a_row_product_is_written_with_its_patterns_terms_only():
    """``banded.row_product``: the source the front end reads has a term per entry of the
    pattern and no test of the others (it had 11 static tests at each of 51 call sites); one
    function per pattern and process; no entry gives -0.0 (the sum of nothing, as before)."""
    text = "\n".join(banded._row_sum(HB, (-4, -3, 0, 4, 5)))
    assert text.count(" * w[") == 5 and "static" not in text and "w[6]" not in text
    assert text.splitlines()[-1] == "return ((p0 + s1) + s2)"  # s0 = p0: the tree as in full
    wide = "\n".join(banded._row_sum(STITCHED_HB, banded.full_pattern(STITCHED_HB)))
    assert wide.count(" * w[") == 15 and wide.splitlines()[-1] == "return ((a0 + a1) + (a2 + a3))"
    assert banded._row_sum(HB, ()) == ["return -0.0"]
    two = banded._row_sum(HB, (-4, -3, 0, 4, 5), pair=True)  # each statement for both tables
    assert two[:2] == ["p0 = f[c] * w[5]", "p0_ = f[c + 1] * x[5]"]
    assert two[-1] == "return ((p0 + s1) + s2) + ((p0_ + s1_) + s2_)"
    assert banded.row_product(HB, (0, 4)) is banded.row_product(HB, (0, 4))


def test_unique_rows_groups_rows_as_numpy_unique_does():
    """``banded.unique_rows`` (a hash of each row, checked) groups the rows as
    ``np.unique(axis=0)``: equal by value (-0.0 equals 0.0), the first row of each group."""
    rng = np.random.default_rng(3)
    base = rng.normal(size=(40, 7))
    base[5, 2] = 0.0
    rows = base[rng.integers(0, 40, size=500)]
    rows[::7] = rows[::7] * 1.0
    flip = rows[:, 2] == 0.0
    rows[np.flatnonzero(flip)[::2], 2] = -0.0  # the same row with a negative zero
    rows[17, 3] = np.nextafter(rows[17, 3], 1.0)  # a row one bit away from its twins
    first, which = banded.unique_rows(rows)
    _, want_first, want_which = np.unique(rows, axis=0, return_index=True, return_inverse=True)
    assert sorted(first) == sorted(want_first)
    assert np.array_equal(first[which], want_first[np.ravel(want_which)])


@pytest.mark.parametrize("hb", [HB, STITCHED_HB])
def test_products_read_the_row_patterns_and_equal_the_rows_in_full(taichi, hb):
    """banded.row_patterns: one pattern per parity; pattern_codes: a row with other entries (a
    dropper's coupling, here in the second matrix only) is read in full by the products of
    that matrix, and keeps its pattern in the others'; the products that skip the zero entries
    equal the rows in full bit for bit (no fast math: nothing fused or reassociated)."""
    n, pad = 60, hb + 1
    a = _two_parity_band(n, 7)
    b = sp.csr_matrix(2.5 * a + _two_parity_band(n, 8, extra=[(10, 2), (30, 2)])
                      - _two_parity_band(n, 8))  # a's pattern and the couplings
    patterns = banded.row_patterns(abs(a) + abs(b), hb)
    assert patterns[HB] == ((-4, -3, 0, 4, 5), (-5, -4, 0, 3, 4))
    row_hb = np.zeros(n + 2 * pad, dtype=np.int64)
    row_hb[pad:pad + n] = hb
    bands = [banded.sym_band(m, hb) for m in (a, b)]
    tables, offsets = banded.full_rows(bands, row_hb, hb)
    pats = patterns[HB]  # (a wide band may read the narrow patterns too)
    groups = ((0, 1), (0,))  # both matrices; the first alone
    codes = banded.pattern_codes(tables, offsets, row_hb, {hb: pats}, groups)
    bits = banded.PATTERN_BITS
    assert np.array_equal(codes >> (bits * banded.PATTERN_GROUPS), offsets)
    coupled = {pad + 10, pad + 12, pad + 30, pad + 32}  # the extra entries' rows
    for g in range(len(groups)):
        kinds = (codes >> (bits * g)) & ((1 << bits) - 1)
        for i in range(pad, pad + n):
            assert kinds[i] == (0 if g == 0 and i in coupled else 1 + (i - pad) % 2), (g, i)
    fields = {}
    for name, arr in (("f", tables[0]), ("g", tables[1]), ("code", codes.astype(np.int32))):
        fields[name] = ti.field(ti.f64 if name != "code" else ti.i32, shape=len(arr))
        fields[name].from_numpy(arr)
    rng = np.random.default_rng(9)
    x, y, y1, y2 = (ti.field(ti.f64, shape=n + 2 * pad) for _ in range(4))
    x.from_numpy(rng.normal(size=n + 2 * pad))
    y.from_numpy(rng.normal(size=n + 2 * pad))
    _coded_and_full_products(fields["f"], fields["g"], fields["code"], x, y, y1, y2, n, hb,
                             pats, 0)
    assert np.array_equal(y1.to_numpy(), y2.to_numpy())
    xs, ys = x.to_numpy()[pad:pad + n], y.to_numpy()[pad:pad + n]
    assert np.allclose(y1.to_numpy()[pad:pad + n], a @ xs + b @ ys, rtol=1e-13, atol=1e-13)
    # read with the first matrix's kinds, the coupled rows miss the second's couplings
    _coded_and_full_products(fields["f"], fields["g"], fields["code"], x, y, y1, y2, n, hb,
                             pats, 1)
    wrong = np.flatnonzero(y1.to_numpy() != y2.to_numpy())
    assert set(wrong) == coupled


@pytest.mark.parametrize("count", [2, 3, 4, 5, 7])
def test_coded_rows_read_the_pattern_of_their_kind(taichi, count):
    """``banded.coded_row`` with 2 to 7 patterns (a chain of tests up to two, a tree of tests
    on the kind's bits beyond: LLVM made a jump table of a longer chain, see its docstring):
    each row's product reads the pattern its kind names, the row in full for kind 0. The
    patterns here leave out entries that are not zero, so a kind read with another's pattern
    gives another value."""
    hb, n = STITCHED_HB, 64
    pad = hb + 1
    rng = np.random.default_rng(count)
    mats = []
    for _ in range(2):
        a = sp.diags([rng.uniform(-1, 1, size=n - abs(k)) for k in range(-hb, hb + 1)],
                     list(range(-hb, hb + 1)), shape=(n, n)).tolil()
        mats.append(sp.csr_matrix(sp.triu(a, 1) + sp.triu(a, 1).T + sp.diags(a.diagonal()) * 10))
    row_hb = np.zeros(n + 2 * pad, dtype=np.int64)
    row_hb[pad:pad + n] = hb
    tables, offsets = banded.full_rows([banded.sym_band(m, hb) for m in mats], row_hb, hb)
    patterns = []
    while len(patterns) < count:
        pat = tuple(sorted({0} | set(int(k) for k in rng.choice(np.arange(-hb, hb + 1), 6))))
        if pat not in patterns:
            patterns.append(pat)
    patterns = tuple(patterns)
    kinds = np.arange(n + 2 * pad) % (count + 1)
    codes = ((offsets << (banded.PATTERN_BITS * banded.PATTERN_GROUPS)) | kinds).astype(np.int32)
    fields = {}
    for name, arr in (("f", tables[0]), ("g", tables[1]), ("code", codes)):
        fields[name] = ti.field(ti.f64 if name != "code" else ti.i32, shape=len(arr))
        fields[name].from_numpy(arr)
    x, y, y1, y2 = (ti.field(ti.f64, shape=n + 2 * pad) for _ in range(4))
    xv, yv = rng.normal(size=n + 2 * pad), rng.normal(size=n + 2 * pad)
    xv[:pad] = xv[pad + n:] = yv[:pad] = yv[pad + n:] = 0.0
    x.from_numpy(xv)
    y.from_numpy(yv)
    _coded_and_full_products(fields["f"], fields["g"], fields["code"], x, y, y1, y2, n, hb,
                             patterns, 0)
    a, b = (m.toarray() for m in mats)
    got = y1.to_numpy()
    for i in range(n):
        k = kinds[pad + i]
        pat = banded.full_pattern(hb) if k == 0 else patterns[k - 1]
        cols = [i + o for o in pat if 0 <= i + o < n]
        want = a[i, cols] @ xv[pad:pad + n][cols] + b[i, cols] @ yv[pad:pad + n][cols]
        assert got[pad + i] == pytest.approx(want, rel=1e-12, abs=1e-12), (i, k)


def test_row_patterns_of_the_bundled_catenaries():
    """The bundled cases' products read 5-6 of the 11 entries of a row (about 5 of the 15 inside
    a stitch wire's runs), and the patterns are part of the step's structure key."""
    from taichi_ocl.config import load_case
    from taichi_ocl.model import build_model
    from taichi_ocl.solvers.fast import structure_key
    from taichi_ocl.solvers.fast.binding import row_patterns

    plain = build_model(load_case("en50318_250.toml"))
    assert dict(row_patterns(plain)) == {HB: ((-4, -3, 0, 4, 5), (-5, -4, 0, 3, 4))}
    assert structure_key(plain, 100)[0] == row_patterns(plain)
    stitched = dict(row_patterns(build_model(load_case("en50318_2018_stitched_275.toml"))))
    assert stitched[STITCHED_HB][:2] == ((-7, -6, 0, 5, 6), (-6, -5, 0, 6, 7))
    assert all(len(p) <= 6 for p in stitched[HB] + stitched[STITCHED_HB])
