"""Banded symmetric storage, Cholesky factor and solves, for Taichi kernels and numpy.

Storage (``PAD`` zero rows before and after, so no branch tests the ends):

* symmetric band (upper half): ``U[(i + PAD) * W + k] = A[i, i + k]`` for ``k = 0..HB``; row i of
  ``A x`` reads ``A[i, i - k]`` as ``U[(i - k) * W + k]``, from rows a sweep has just read
  (half the matrices' memory; measured on the 10 km run: 5.3x against 4.2x real time, side by side).
  The step reads M, K and C from tables of their distinct rows in full instead (``full_rows``),
  only at the offsets where a row has entries (``row_patterns``, ``coded_row``); the band
  remains the input of the factors and the tables;
* Cholesky factor ``A = L L^T``, scaled by the diagonal, in two arrays:
  forward ``G[(i + PAD) * W + k] = L[i, i - k] / L[i, i]`` (k = 1..HB), ``G[(i + PAD) * W] = 1 / L[i, i]``;
  backward ``H[(i + PAD) * W + k] = L[i + k, i] / L[i, i]``;
* or (a stitched band) the unit factor of ``A = L D L^T`` in one array, ``U[(i + PAD) * W + k] =
  L[i, i - k]`` and ``U[(i + PAD) * W] = 1 / D_i`` (``_unit``): the forward sweep reads row i,
  the backward one column i from the rows after it, which it has just read (half the factors'
  memory; the stitched step 1-4 % faster, measured side by side).

The sweeps are latency-bound: each row's sum is split into independent partial
sums and the previous row's value is carried in a register, so only one
multiply-add per row waits for the row before (measured 1.7x faster than the
unscaled form with a memory round trip).

Twisted (two-sided) factorisation, for two threads on one block ``[r0, r1)``: the block is cut at
``m`` into a top part ``A = [r0, m)``, an interface ``S = [m, m + HB)`` and a bottom part
``C = [m + HB, r1)``; A and C do not touch (S is as wide as the band). With the order A, C
reversed, S, the factor is ``L_A`` (the leading rows of the ordinary factor), ``L_C`` (the
ordinary factor of C taken bottom-up, stored by original row in ``RF``/``RB`` with the roles of
``i - k`` and ``i + k`` swapped), the couplings ``P = L_SA`` and ``Q = L_SC`` (HB x HB each) and
the interface Schur complement ``S~ = D_SS - P P^T - Q Q^T``. A solve sweeps A down and C up
(independently), solves ``S~ x_S = r_S - P y_A - Q y_C`` and sweeps A up and C down
(independently again): the two halves run on two threads with two meeting points per solve.
``L_A`` is the leading rows of the ordinary factor and ``L_C`` the trailing rows of the whole
block's factor taken bottom-up, whatever the cut, so one pair of factors serves every cut;
only P, Q and S~ belong to a cut (``CUTS``: the solver moves the cut of a section to balance
the threads when the second one also sweeps an entering section's rows).
"""


import re

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ._taichi import ti

HB = 5  #: half-bandwidth of a catenary of two wires (4 DOFs per station)
STITCHED_HB = 7  #: half-bandwidth where a stitch wire's DOFs come between the stations' (6 per station)
ROW_BITS = 26  #: rows of a band (padded, all sections) must be below 2**ROW_BITS (``row``)
BW = 2 * HB + 1  #: full band width
W = HB + 1  #: factor row width
PAD = HB + 1  #: zero rows before and after

# Every function takes the half-bandwidth ``hb`` (HB unless said); the storage's row width and
# padding follow from it (``hb + 1`` each). The kernels' functions read it from the size of their
# register vectors, so each solver compiles them for its own band.


def sym_band(a: sp.spmatrix, hb: int = HB) -> np.ndarray:
    """Flat padded upper-band storage of a symmetric sparse matrix."""
    coo = sp.coo_matrix(a)
    n = a.shape[0]
    k = coo.col - coo.row
    if np.any(np.abs(k) > hb):
        raise ValueError(f"matrix bandwidth {np.abs(k).max()} exceeds {hb}")
    asym = abs(a - a.T)
    if asym.nnz and asym.max() > 1e-12 * abs(a).max():
        raise ValueError("matrix is not symmetric")
    up = k >= 0
    out = np.zeros((n + 2 * (hb + 1), hb + 1))
    np.add.at(out, (coo.row[up] + hb + 1, k[up]), coo.data[up])
    return out.ravel()


def _cholesky_lower(a: sp.spmatrix, hb: int = HB) -> np.ndarray:
    """LAPACK's banded Cholesky factor in lower form: ``c[k, j] = L[j + k, j]``."""
    n = a.shape[0]
    dense_band = np.zeros((hb + 1, n))  # scipy lower form: ab[k, j] = A[j + k, j]
    coo = sp.coo_matrix(a)
    low = coo.row >= coo.col
    np.add.at(dense_band, (coo.row[low] - coo.col[low], coo.col[low]), coo.data[low])
    return sla.cholesky_banded(dense_band, lower=True)


def cholesky_band(a: sp.spmatrix, hb: int = HB) -> tuple[np.ndarray, np.ndarray]:
    """Flat padded scaled Cholesky factors (forward, backward) of an SPD banded matrix."""
    return _scaled(_cholesky_lower(a, hb))


def _scaled(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward and backward rows of lower factor ``c`` (``_cholesky_lower``), each row with
    1 / L[i, i] first: a sweep reads one of the two arrays only (``sweep_row``)."""
    hb, n = c.shape[0] - 1, c.shape[1]
    pad = hb + 1
    fwd = np.zeros((n + 2 * pad, hb + 1))
    bwd = np.zeros((n + 2 * pad, hb + 1))
    fwd[pad:pad + n, 0] = bwd[pad:pad + n, 0] = 1.0 / c[0]
    for k in range(1, hb + 1):
        fwd[pad + k:pad + n, k] = c[k, : n - k] / c[0, k:]  # L[i, i-k] / L[i, i]
        bwd[pad:pad + n - k, k] = c[k, : n - k] / c[0, : n - k]  # L[i+k, i] / L[i, i]
    return fwd.ravel(), bwd.ravel()


def unit_band(a: sp.spmatrix, hb: int = HB) -> np.ndarray:
    """Flat padded rows of the unit lower factor of ``A = L D L^T`` (``_unit``)."""
    return _unit(_cholesky_lower(a, hb)).ravel()


def _unit(c: np.ndarray) -> np.ndarray:
    """Rows of the unit lower factor ``L D^-1/2`` of lower Cholesky factor ``c``
    (``_cholesky_lower``): ``U[(i + PAD) * W + k] = L[i, i - k] / L[i - k, i - k]`` (k = 1..hb)
    and ``U[(i + PAD) * W] = 1 / L[i, i]^2`` (1 / D_i). One array serves both sweeps: the forward
    one reads row i's entries, the backward one column i's, ``U[(i + k + PAD) * W + k]``, from the
    hb rows it has just read (``sweep_row``'s forms UNIT and AFTER)."""
    hb, n = c.shape[0] - 1, c.shape[1]
    pad = hb + 1
    u = np.zeros((n + 2 * pad, hb + 1))
    u[pad:pad + n, 0] = 1.0 / (c[0] * c[0])
    for k in range(1, hb + 1):
        u[pad + k:pad + n, k] = c[k, : n - k] / c[0, : n - k]  # L[i, i-k] / L[i-k, i-k]
    return u


CUTS = (0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8)  #: share of a block's rows above each cut


def twisted_split(r0: int, r1: int, share: float = 0.5, hb: int = HB) -> int:
    """First interface row m of block [r0, r1), with ``share`` of the rows above it (one half:
    the two sides get equal rows)."""
    if r1 - r0 < 6 * hb:
        raise ValueError(f"a block of {r1 - r0} rows is too short to split (at least {6 * hb})")
    return r0 + min(max(int((r1 - r0 - hb) * share), hb), r1 - r0 - 2 * hb)


def twisted_factor(a: sp.spmatrix, blocks: list[tuple[int, int]], cuts: tuple = (0.5,),
                   hb: int = HB, unit: bool = False
                   ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
    """The bottom-up factors and interfaces of every block of a block-diagonal SPD band matrix.

    Returns ``(rf, rb, iface, mids)``: flat padded ``RF``/``RB`` (every row of each block: the
    ordinary factor of the whole block taken bottom-up, whose rows from any cut on are the C part's
    own factor), ``iface[b, j] = (P, Q, S~^-1)`` (shape (blocks, cuts, 3, hb, hb)) and the
    interface rows ``mids[b, j]``, one per cut in ``cuts`` (the share of the rows above it).
    The top parts use the ordinary factor (``cholesky_band``) unchanged.

    ``unit``: the unit factors' form instead (``_unit``; the top parts use ``unit_band``): RF is
    the bottom-up unit factor's rows (row i's entry k couples it to row i + k), RB is None, and P
    and Q are the unit couplings ``L_SA D_A^-1/2`` and ``L_SC D_C^-1/2``, which multiply the
    unscaled forward results (``solve_twisted_numpy``).
    """
    a = sp.csr_matrix(a)
    n = a.shape[0]
    w = pad = hb + 1
    c = _cholesky_lower(a, hb)
    rf = np.zeros((n + 2 * pad, w))
    rb = np.zeros((n + 2 * pad, w))
    iface = np.zeros((len(blocks), len(cuts), 3, hb, hb))
    mids = np.zeros((len(blocks), len(cuts)), dtype=np.int64)
    for b, (r0, r1) in enumerate(blocks):
        length = r1 - r0
        cr = _cholesky_lower(a[r0:r1, r0:r1][::-1, ::-1], hb)  # the whole block, bottom-up
        f, g = (x.reshape(-1, w) for x in _scaled(cr))
        if unit:
            f = _unit(cr)
        orig = r0 + length - 1 - np.arange(length)  # original row of reversed row i'
        rf[orig + pad] = f[pad:pad + length]
        rb[orig + pad] = g[pad:pad + length]
        for j, share in enumerate(cuts):
            m = twisted_split(r0, r1, share, hb)
            mids[b, j] = m
            p_ = np.zeros((hb, hb))
            q_ = np.zeros((hb, hb))
            for jj in range(hb):
                for i in range(hb):
                    if i >= jj:  # P[j, i] = L[m + j, m - hb + i]
                        p_[jj, i] = c[hb + jj - i, m - hb + i]
                    if i <= jj:  # Q[j, i] = L_rev[S row j, C row m + hb + i]
                        q_[jj, i] = cr[hb + i - jj, r1 - 1 - (m + hb + i)]
            d_ss = a[m:m + hb, m:m + hb].toarray()
            sinv = np.linalg.inv(d_ss - p_ @ p_.T - q_ @ q_.T)
            if unit:  # the couplings of the unscaled forward results: columns over L_jj
                p_ = p_ / c[0, m - hb:m]
                q_ = q_ / cr[0, r1 - 1 - (m + hb + np.arange(hb))]
            iface[b, j] = p_, q_, sinv
    return rf.ravel(), None if unit else rb.ravel(), iface, mids


def pack_sections(arrays: list[np.ndarray], blocks: list[tuple[int, int]], hb: int = HB
                  ) -> tuple[list[np.ndarray], np.ndarray]:
    """Store the rows of identical diagonal blocks once.

    ``arrays`` are flat padded row-band arrays (rows of width ``W``) of a block-diagonal matrix
    and its factors; a block whose rows equal, in every array and bit for bit, those of an earlier
    block reads that block's rows. Returns the packed arrays (same size, rows after the packed
    ones zero) and per block the shift ``s`` with ``packed[i + s] = array[i]`` (padded rows of the
    block). Rows of different blocks never couple, so a read past a block's first row finds zeros
    in either storage. The ten sections of the bundled 10 km line share one copy; measured, a
    step of two sections then runs 1.2x faster (the shared rows stay in the cores' caches).
    """
    pad = hb + 1
    rows = [a.reshape(-1, hb + 1) for a in arrays]
    packed = [np.zeros_like(r) for r in rows]
    shifts = np.zeros(len(blocks), dtype=np.int64)
    placed: list[tuple[int, int]] = []  # (block index, packed first padded row)
    nxt = pad
    for b, (r0, r1) in enumerate(blocks):
        same = next((q for c, q in placed if blocks[c][1] - blocks[c][0] == r1 - r0
                     and all(np.array_equal(r[blocks[c][0] + pad:blocks[c][1] + pad],
                                            r[r0 + pad:r1 + pad]) for r in rows)), None)
        if same is None:
            same = nxt
            for r, out in zip(rows, packed, strict=True):
                out[nxt:nxt + r1 - r0] = r[r0 + pad:r1 + pad]
            placed.append((b, nxt))
            nxt += r1 - r0
        shifts[b] = same - (r0 + pad)
    return [x.ravel() for x in packed], shifts


def full_rows(bands: list[np.ndarray], row_hb: np.ndarray, hb: int = HB
              ) -> tuple[list[np.ndarray], np.ndarray]:
    """Every row of symmetric bands in full, each distinct row once.

    ``bands`` are flat padded symmetric bands (``sym_band``, rows ``hb + 1`` wide) of the same
    size; ``row_hb`` gives each padded row's half-bandwidth h (at most hb; 0: a row no product
    reads). Row i is stored as ``2 h + 1`` entries, ``A[i, i - h] .. A[i, i + h]``, the left ones
    as the band holds them (``A[i - k, i]``, row i - k's entry k), so a product from them has the
    band's values and sums (``full_row``). A row equal in every band, bit for bit, to one before
    it is not stored again: a catenary has few distinct rows (21 of the EN 50318 case's 4 804 and
    of the 10 km line's 96 040; 513 and 649 in the 2018 cases without and with stitch wire), which
    stay in the core's cache instead of streaming 144 bytes a row each step. Measured side by
    side (``bench_stitched.py --side-by-side``): the stitched case's step on two threads about
    20 % faster (its band and state no longer fit the two cores' caches with the matrices
    beside them), the cases without stitch wire unchanged.

    Returns the tables (one flat array per band, all with the same layout, a zero row first) and
    per padded row the table offset of its first entry (0 for the rows of ``h = 0``).
    """
    rows = [a.reshape(-1, hb + 1) for a in bands]
    npad = rows[0].shape[0]
    offsets = np.zeros(npad, dtype=np.int64)
    tables = [[np.zeros(2 * hb + 1)] for _ in bands]
    size = 2 * hb + 1
    for h in np.unique(row_hb[row_hb > 0]):
        idx = np.flatnonzero(row_hb == h)
        full = np.zeros((len(bands), len(idx), 2 * h + 1))
        for b, r in enumerate(rows):
            full[b, :, h:] = r[idx, : h + 1]  # A[i, i + k]
            for k in range(1, h + 1):
                full[b, :, h - k] = r[idx - k, k]  # A[i - k, i], as the band stores it
        key = np.ascontiguousarray(full.transpose(1, 0, 2).reshape(len(idx), -1))
        first, which = unique_rows(key)
        order = np.argsort(first)  # distinct rows in the order they first occur
        place = np.empty(len(first), dtype=np.int64)
        place[order] = size + (2 * h + 1) * np.arange(len(first))
        offsets[idx] = place[np.ravel(which)]
        for b in range(len(bands)):
            tables[b].append(full[b, first[order]].ravel())
        size += (2 * h + 1) * len(first)
    return [np.concatenate(t) for t in tables], offsets


def unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of a 2-d float array, equal by value (-0.0 equals 0.0), as
    ``np.unique(a, axis=0, return_index=True, return_inverse=True)[1:]`` groups them: the
    first row of each group and each row's group (the groups numbered in another order). A
    hash of each row's words, checked row by row against its group's first row; np.unique
    itself if two distinct rows share a hash. On the 10 km line's 96 000 rows of 33 entries
    that is some 0.05 s against np.unique's 1.5-2.5 s (it sorts rows as records)."""
    words = np.ascontiguousarray(a + 0.0).view(np.uint64)  # + 0.0: -0.0 as 0.0
    mult = np.random.default_rng(0).integers(1, 2**63, size=words.shape[1], dtype=np.uint64) | 1
    h = (words * mult).sum(axis=1, dtype=np.uint64)  # (wraps around: a hash)
    _, first, which = np.unique(h, return_index=True, return_inverse=True)
    which = np.ravel(which)
    if not np.array_equal(a[first[which]], a):  # a collision: the rows themselves
        _, first, which = np.unique(a, axis=0, return_index=True, return_inverse=True)
        which = np.ravel(which)
    return first, which


def solve_twisted_numpy(factors: tuple[np.ndarray, np.ndarray],
                        twisted: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                        blocks: list[tuple[int, int]], rhs: np.ndarray, cut: int = 0,
                        hb: int = HB) -> np.ndarray:
    """Plain-numpy two-sided solve at cut ``cut`` of ``twisted_factor`` (the reference for the
    kernels' two-thread passes)."""
    n, w = len(rhs), hb + 1
    pad = w
    g, h = (f.reshape(-1, w) for f in factors)
    rf, rb, iface, mids = twisted
    rf, rb = rf.reshape(-1, w), rb.reshape(-1, w)
    y = np.zeros(n + 2 * pad)
    y[pad:pad + n] = rhs
    for (r0, r1), m, (p_, q_, sinv) in zip(blocks, mids[:, cut], iface[:, cut], strict=True):
        a0, mp, c0, b1 = r0 + pad, m + pad, m + hb + pad, r1 + pad
        for i in range(a0, mp):  # A down (rows before r0 are another block: no coupling)
            y[i] = y[i] * g[i, 0] - sum(g[i, k] * y[i - k] for k in range(1, hb + 1) if i - k >= a0)
        for i in range(b1 - 1, c0 - 1, -1):  # C up
            y[i] = y[i] * rf[i, 0] - sum(rf[i, k] * y[i + k] for k in range(1, hb + 1)
                                         if i + k < b1)
        t = y[mp:mp + hb] - p_ @ y[mp - hb:mp] - q_ @ y[c0:c0 + hb]
        y[mp:mp + hb] = sinv @ t
        for i in range(mp - 1, a0 - 1, -1):  # A up, from the interface
            y[i] = y[i] * g[i, 0] - sum(h[i, k] * y[i + k] for k in range(1, hb + 1))
        for i in range(c0, b1):  # C down, from the interface
            y[i] = y[i] * rf[i, 0] - sum(rb[i, k] * y[i - k] for k in range(1, hb + 1))
    return y[pad:pad + n]


def solve_twisted_unit_numpy(u: np.ndarray, twisted: tuple, blocks: list[tuple[int, int]],
                             rhs: np.ndarray, cut: int = 0, hb: int = HB) -> np.ndarray:
    """``solve_twisted_numpy`` with the unit factors (``unit_band``, ``twisted_factor(...,
    unit=True)``): the forward sweeps leave ``z = L_u^-1 r`` unscaled, the backward ones read
    each column from the rows after it (A) or before it (C) and scale by 1 / D on the way."""
    n, w = len(rhs), hb + 1
    pad = w
    u = u.reshape(-1, w)
    ru, _, iface, mids = twisted
    ru = ru.reshape(-1, w)
    y = np.zeros(n + 2 * pad)
    y[pad:pad + n] = rhs
    for (r0, r1), m, (p_, q_, sinv) in zip(blocks, mids[:, cut], iface[:, cut], strict=True):
        a0, mp, c0, b1 = r0 + pad, m + pad, m + hb + pad, r1 + pad
        for i in range(a0, mp):  # A down
            y[i] = y[i] - sum(u[i, k] * y[i - k] for k in range(1, hb + 1) if i - k >= a0)
        for i in range(b1 - 1, c0 - 1, -1):  # C up
            y[i] = y[i] - sum(ru[i, k] * y[i + k] for k in range(1, hb + 1) if i + k < b1)
        t = y[mp:mp + hb] - p_ @ y[mp - hb:mp] - q_ @ y[c0:c0 + hb]
        y[mp:mp + hb] = sinv @ t
        for i in range(mp - 1, a0 - 1, -1):  # A up: column i of L_u, from the rows after it
            y[i] = y[i] * u[i, 0] - sum(u[i + k, k] * y[i + k] for k in range(1, hb + 1))
        for i in range(c0, b1):  # C down: column i of the bottom-up one, from the rows before
            y[i] = y[i] * ru[i, 0] - sum(ru[i - k, k] * y[i - k] for k in range(1, hb + 1))
    return y[pad:pad + n]


def solve_numpy(factors: tuple[np.ndarray, np.ndarray], rhs: np.ndarray, hb: int = HB
                ) -> np.ndarray:
    """Plain-numpy solve with the factor storage (the reference for the kernels)."""
    n, w = len(rhs), hb + 1
    pad = w
    g, h = (f.reshape(-1, w) for f in factors)
    y = np.zeros(n + 2 * pad)
    y[pad:pad + n] = rhs
    for i in range(pad, pad + n):
        y[i] = y[i] * g[i, 0] - sum(g[i, k] * y[i - k] for k in range(1, hb + 1))
    for i in range(pad + n - 1, pad - 1, -1):
        y[i] = y[i] * g[i, 0] - sum(h[i, k] * y[i + k] for k in range(1, hb + 1))
    return y[pad:pad + n]


@ti.func
def row(i: ti.i32) -> ti.i32:
    """Row i itself (0 <= i < 2**ROW_BITS), masked so that LLVM knows its range.

    Taichi's i32 index arithmetic carries no no-overflow flags, so with a row or shift known
    only at run time every ``u[(i + shift) * w + k]`` of a pass needed its own address
    (add, sign extension, shift: measured 1.5x slower than with compile-time bounds). The mask
    bounds i, the offsets of every access of the row then fold into one address. A loop bounds
    its first rows and its count once, before it, and counts on from them: bounding each row
    inside the loop cost about 4 of a sweep row's 34 instructions (the pair loop of a stitched
    band's backward passes: 69 instructions for two rows before, 58 after)."""
    return i & ((1 << ROW_BITS) - 1)


ROWS, UNIT, AFTER, BEFORE = 0, 1, 2, 3  #: how ``sweep_row`` reads a factor (its ``form``)


def entry_stride(form: int, w: int) -> int:
    """Storage distance between entries k and k + 1 of a sweep row of ``form`` (rows ``w``
    wide): a row's own entries (ROWS, UNIT), or column i's, entry k in row i + k (AFTER) or in
    row i - k (BEFORE)."""
    return {ROWS: 1, UNIT: 1, AFTER: w + 1, BEFORE: 1 - w}[form]


@ti.func
def sweep_row(diag: ti.template(), off: ti.template(), i: ti.i32, r: ti.f64,
              regs: ti.template(), w: ti.template(), form: ti.template()) -> ti.f64:
    """One row of a triangular sweep: ``y_i = r diag[i] - sum_k off[i, k] y_(i -+ k)``, the
    last hb results in the register vector ``regs`` (regs[0] the row before; its size is the
    half-bandwidth hb of this row), which slides on. The storage's rows are ``w`` wide (at
    least hb + 1: a row of a narrow part of a wider band). ``i`` is the factor's (padded) row,
    which may differ from the vector's (``pack_sections``).

    ``form``: ROWS, the scaled factors' rows (``_scaled``); UNIT, a unit factor's rows
    (``_unit``: no diagonal, ``y_i = r - sum_k``); AFTER and BEFORE, a unit factor's column i
    read from the rows after it or before it (``off[i + k, k]``, ``off[i - k, k]``), the
    diagonal 1 / D_i from row i (``diag`` is ``off``)."""
    hb = ti.static(regs.n)
    o = i * w
    e = ti.static(entry_stride(form, w))
    p = 0.0
    if ti.static(hb == HB):  # the two-wire band as it was first written and measured
        p = (off[o + 2 * e] * regs[1] + off[o + 3 * e] * regs[2]) \
            + (off[o + 4 * e] * regs[3] + off[o + 5 * e] * regs[4])
    else:
        p0, p1 = -0.0, -0.0  # two chains of partial sums, as above (-0.0: the first sum is
        # exact without fast math, and compiled away)
        for k in ti.static(range(2, hb + 1)):
            if ti.static(k % 2 == 0):
                p0 += off[o + k * e] * regs[k - 1]
            else:
                p1 += off[o + k * e] * regs[k - 1]
        p = p0 + p1
    head = r
    if ti.static(form != UNIT):
        head = r * diag[o]
    yi = (head - p) - off[o + e] * regs[0]
    for k in ti.static(range(hb - 1)):
        regs[hb - 1 - k] = regs[hb - 2 - k]
    regs[0] = yi
    return yi


@ti.func
def sweep(diag: ti.template(), off: ti.template(), y: ti.template(), lane: ti.i32, start: ti.i32,
          count: ti.i32, step: ti.template(), shift: ti.i32, hb: ti.template(),
          w: ti.template(), bounded: ti.template(), form: ti.template()):
    """``count`` rows of a triangular sweep on ``y[lane]`` from padded row ``start`` in direction
    ``step`` (+1 / -1), from the values already in the hb rows before ``start``, on storage
    rows ``w`` wide, read as ``form`` says (``sweep_row``). The factor is shared by every lane;
    row i of ``y`` uses its row ``i + shift``. ``bounded``: the rows pass through ``row``
    (start or shift known only at run time)."""
    regs = ti.Vector([y[lane, start - step * (k + 1)] for k in ti.static(range(hb))], dt=ti.f64)
    if ti.static(bounded):  # the bounds once, before the loop (``row``)
        i0, m0 = row(start), row(start + shift)
        for r in range(row(count)):
            i, mi = i0 + step * r, m0 + step * r
            y[lane, i] = sweep_row(diag, off, mi, y[lane, i], regs, w, form)
    else:
        for r in range(count):
            i = start + step * r
            y[lane, i] = sweep_row(diag, off, i + shift, y[lane, i], regs, w, form)


@ti.func
def sweep_pair(h: ti.template(), rb: ti.template(), y: ti.template(), lane: ti.i32, top: ti.i32,
               n_top: ti.i32, bottom: ti.i32, n_bottom: ti.i32, shift: ti.i32, hb: ti.template(),
               w: ti.template(), bounded: ti.template()):
    """The backward sweeps of a block's two halves, interleaved row by row: ``L_A^-T`` on
    ``n_top`` rows from padded row ``top`` down (``backward``) and the bottom-up factor's
    ``L_C^-T`` on ``n_bottom`` rows from ``bottom`` up (``backward_up``). Once the interface is
    solved the two are independent, so on one thread each row's wait for the row before it (a
    multiply and a subtraction) overlaps with the other half's row; the rows and their
    arithmetic are those of the two sweeps one after the other, so the results are the same bit
    for bit. Each half reads its backward factor only (``h``, ``rb``: their rows hold the
    diagonal too)."""
    rt = ti.Vector([y[lane, top + k + 1] for k in ti.static(range(hb))], dt=ti.f64)
    rb_ = ti.Vector([y[lane, bottom - k - 1] for k in ti.static(range(hb))], dt=ti.f64)
    both = ti.min(n_top, n_bottom)
    if ti.static(bounded):  # the bounds once, before the loops (``row``)
        t0, mt0, b0, mb0 = row(top), row(top + shift), row(bottom), row(bottom + shift)
        both, n_top, n_bottom = row(both), row(n_top), row(n_bottom)
        for r in range(both):
            y[lane, t0 - r] = sweep_row(h, h, mt0 - r, y[lane, t0 - r], rt, w, ROWS)
            y[lane, b0 + r] = sweep_row(rb, rb, mb0 + r, y[lane, b0 + r], rb_, w, ROWS)
        for r in range(both, n_top):
            y[lane, t0 - r] = sweep_row(h, h, mt0 - r, y[lane, t0 - r], rt, w, ROWS)
        for r in range(both, n_bottom):
            y[lane, b0 + r] = sweep_row(rb, rb, mb0 + r, y[lane, b0 + r], rb_, w, ROWS)
    else:
        for r in range(both):
            i, mi = top - r, top - r + shift
            j, mj = bottom + r, bottom + r + shift
            y[lane, i] = sweep_row(h, h, mi, y[lane, i], rt, w, ROWS)
            y[lane, j] = sweep_row(rb, rb, mj, y[lane, j], rb_, w, ROWS)
        for r in range(both, n_top):
            i, mi = top - r, top - r + shift
            y[lane, i] = sweep_row(h, h, mi, y[lane, i], rt, w, ROWS)
        for r in range(both, n_bottom):
            j, mj = bottom + r, bottom + r + shift
            y[lane, j] = sweep_row(rb, rb, mj, y[lane, j], rb_, w, ROWS)


@ti.func
def sweep_pair_run(u: ti.template(), ru: ti.template(), y: ti.template(), lane: ti.i32,
                   top: ti.i32, bottom: ti.i32, count: ti.i32, shift_top: ti.i32,
                   shift_bottom: ti.i32, hb_top: ti.template(), hb_bottom: ti.template()):
    """``sweep_pair`` for ``count`` rows of each half in runs of a stitched band, from its unit
    factors (``_unit``): the top half's from padded row ``top`` down in a run of
    half-bandwidth ``hb_top``, reading the columns of ``u`` (AFTER), the bottom half's from
    ``bottom`` up in one of ``hb_bottom``, the columns of the bottom-up ``ru`` (BEFORE; storage
    rows hb + 1 wide, rows through ``row``), each from the values already in the rows before
    it, as ``sweep`` starts a run."""
    rt = ti.Vector([y[lane, top + k + 1] for k in ti.static(range(hb_top))], dt=ti.f64)
    rb_ = ti.Vector([y[lane, bottom - k - 1] for k in ti.static(range(hb_bottom))], dt=ti.f64)
    t0, mt0 = row(top), row(top + shift_top)
    b0, mb0 = row(bottom), row(bottom + shift_bottom)
    for r in range(row(count)):
        i, mi = t0 - r, mt0 - r
        j, mj = b0 + r, mb0 + r
        y[lane, i] = sweep_row(u, u, mi, y[lane, i], rt, hb_top + 1, AFTER)
        y[lane, j] = sweep_row(ru, ru, mj, y[lane, j], rb_, hb_bottom + 1, BEFORE)


@ti.func
def forward(g: ti.template(), y: ti.template(), lane: ti.i32, i0: ti.i32, i1: ti.i32,
            shift: ti.i32, hb: ti.template(), bounded: ti.template()):
    """Forward substitution ``y[lane] <- L^-1 y[lane]`` over padded rows [i0, i1)."""
    sweep(g, g, y, lane, i0, i1 - i0, 1, shift, hb, hb + 1, bounded, ROWS)


@ti.func
def backward(h: ti.template(), y: ti.template(), lane: ti.i32, i0: ti.i32, i1: ti.i32,
             shift: ti.i32, hb: ti.template(), bounded: ti.template()):
    """Backward substitution ``y[lane] <- L^-T y[lane]`` over padded rows [i0, i1), last first,
    from the backward factor alone (its rows hold the diagonal too, ``_scaled``)."""
    sweep(h, h, y, lane, i1 - 1, i1 - i0, -1, shift, hb, hb + 1, bounded, ROWS)


@ti.func
def backward_up(rb: ti.template(), y: ti.template(), lane: ti.i32, i0: ti.i32, i1: ti.i32,
                shift: ti.i32, hb: ti.template(), bounded: ti.template()):
    """The bottom-up factor's ``L_C^-T`` sweep over padded rows [i0, i1), first row first, from
    the values already in the hb rows before i0 (the interface); from ``rb`` alone, whose rows
    hold the diagonal too."""
    sweep(rb, rb, y, lane, i0, i1 - i0, 1, shift, hb, hb + 1, bounded, ROWS)


@ti.func
def window_row(u: ti.template(), i: ti.i32, w: ti.template(), width: ti.template()) -> ti.f64:
    """Row i (padded) of ``A x`` (symmetric band ``u``, storage rows ``width`` wide, at least
    hb + 1) with ``w[k] = x[i - hb + k]`` held in a register vector of 2 hb + 1 entries."""
    hb = ti.static((w.n - 1) // 2)
    o = i * width
    out = 0.0
    if ti.static(hb == HB and width == HB + 1):  # the two-wire band as first written, measured
        s0 = (u[o] * w[5] + u[o + 1] * w[6]) + (u[o + 2] * w[7] + u[o + 3] * w[8])
        s1 = (u[o + 4] * w[9] + u[o + 5] * w[10]) + (u[o - 5] * w[4] + u[o - 10] * w[3])
        s2 = (u[o - 15] * w[2] + u[o - 20] * w[1]) + u[o - 25] * w[0]
        out = (s0 + s1) + s2
    else:  # A[i, i + k] = u[i, k]; A[i, i - k] = u[i - k, k], at o - k (width - 1)
        acc = ti.Vector.zero(ti.f64, 4)  # four chains of partial sums, as above
        for k in ti.static(range(hb + 1)):
            acc[k % 4] += u[o + k] * w[hb + k]
        for k in ti.static(range(1, hb + 1)):
            acc[(k + 1) % 4] += u[o - k * (width - 1)] * w[hb - k]
        out = (acc[0] + acc[1]) + (acc[2] + acc[3])
    return out


def full_pattern(hb: int) -> tuple[int, ...]:
    """Every offset of a row stored in full with half-bandwidth hb (``full_row``'s pattern)."""
    return tuple(range(-hb, hb + 1))


@ti.func
def full_row(f: ti.template(), o: ti.i32, w: ti.template(), pattern: ti.template()) -> ti.f64:
    """Row of ``A x`` from the row stored in full at ``f[o .. o + 2 hb]`` (``full_rows``) with
    ``w[k] = x[i - hb + k]`` (2 hb + 1 registers), reading only the entries at the offsets
    ``pattern`` (``full_pattern(hb)``: all; ``row_patterns``: where the row's entries are not
    zero): the pattern's ``row_product``."""
    return ti.static(row_product((w.n - 1) // 2, tuple(pattern)))(f, o, w)


_ROW_PRODUCTS: dict = {}  #: (hb, pattern) -> its ti.func, made once per process


PAIRED = 2  #: ``coded_row``'s ``two`` for two tables interleaved in one field (``paired``)


def paired(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Tables a and b of the same layout in one array, entry by entry (a's entry e at 2 e, b's
    at 2 e + 1), for the products of both with two windows at once (``coded_row``'s PAIRED)."""
    out = np.empty(2 * len(a))
    out[0::2], out[1::2] = a, b
    return out


def row_product(hb: int, pattern: tuple[int, ...], pair: bool = False):
    """The ``ti.func`` ``(f, o, w) -> f64`` of one pattern's row product (``full_row``).

    The sums are ``window_row``'s, in its order (four chains for a wide band, the two-wire
    band's tree as first written), with the terms outside the pattern left out. A term left out
    stood for -0.0, and ``x + (-0.0)`` is x exactly, so for a pattern that holds every non-zero
    entry of the row the result is the row in full's, bit for bit (``runtime`` starts Taichi
    without fast math: no sum is fused or reassociated behind the source's back). The function
    is written as source with the pattern's terms only: the front end, which runs in every
    process, had 11 static tests and 11 locals to build at each of the 51 calls in the step
    kernel (30 % of its syntax tree, measured), for the same LLVM code.

    ``pair``: ``(f, o, w, x) -> f64``, the products of two tables at once, ``F w + G x`` with F
    and G interleaved in f (``paired``): each term of F's sum written beside G's, then F's sum
    plus G's, each in the order above, so the result is ``F w`` plus ``G x`` bit for bit. Written
    so, LLVM keeps each pair of terms (and the windows' pairs of rows) in one vector register
    and loads each pair of entries at once: the step of the 2018 cases took 0.85-0.90 of its
    time, one thread and two (docs/performance.md); with the tables apart, the windows of a
    stitched band's wide rows no longer fitted the registers.
    """
    key = (hb, pattern, pair)
    func = _ROW_PRODUCTS.get(key)
    if func is None:
        func = _ROW_PRODUCTS[key] = _made_row_product(hb, pattern, pair)
    return func


def _row_sum(hb: int, pattern: tuple[int, ...], pair: bool = False) -> list[str]:
    """The statements of ``row_product``'s body (Taichi source): the terms, then the sums, in the
    order the general form computes them (the order LLVM receives them in matters to the step's
    speed: measured, written as one nested expression the step was 11-16 % slower). ``pair``:
    each statement twice, for the first table (``w``) and then the second (``x``, its names
    with a trailing underscore)."""
    lines: list[str] = []

    def entry(k: int) -> str:
        return "f[c]" if k == 0 else f"f[c + {k}]" if k > 0 else f"f[c - {-k}]"

    def term(name: str, k: int) -> str | None:
        if k not in pattern:
            return None
        if pair:  # the first table's term, then the second's beside it (``paired``)
            lines.append(f"{name} = {entry(2 * k)} * w[{hb + k}]")
            lines.append(f"{name}_ = {entry(2 * k + 1)} * x[{hb + k}]")
        else:
            lines.append(f"{name} = {entry(k)} * w[{hb + k}]")
        return name

    def add(a: str | None, b: str | None) -> str | None:
        return a if b is None else b if a is None else f"({a} + {b})"

    def let(name: str, value: str | None) -> str | None:
        if value is None or value.isidentifier():  # nothing, or one term: no sum to name
            return value
        lines.append(f"{name} = {value}")
        if pair:  # the second table's sum, of the same terms
            lines.append(f"{name}_ = " + re.sub(r"\b([a-z]\w*)\b", r"\1_", value))
        return name

    if hb == HB:  # s0 = (p0 + p1) + (p2 + p3), s1 = (p4 + p5) + (m1 + m2), s2 = (m3 + m4) + m5
        p = [term(f"p{k}", k) for k in range(HB + 1)]
        m = [None] + [term(f"m{k}", -k) for k in range(1, HB + 1)]
        s0 = let("s0", add(add(p[0], p[1]), add(p[2], p[3])))
        s1 = let("s1", add(add(p[4], p[5]), add(m[1], m[2])))
        s2 = let("s2", add(add(m[3], m[4]), m[5]))
        out = add(add(s0, s1), s2)
    else:  # four chains: k into chain k % 4, then -k into chain (k + 1) % 4
        chains: list[str | None] = [None] * 4
        for k in [*range(hb + 1), *range(-1, -hb - 1, -1)]:
            j = k % 4 if k >= 0 else (1 - k) % 4
            t = term(f"t{k}".replace("-", "m"), k)
            if t is not None:
                chains[j] = let(f"a{j}", add(chains[j], t))
        out = add(add(chains[0], chains[1]), add(chains[2], chains[3]))
    if pair:
        second = None if out is None else re.sub(r"\b([a-z]\w*)\b", r"\1_", out)
        return [*lines, f"return {'-0.0' if out is None else out} + "
                        f"{'-0.0' if second is None else second}"]
    return [*lines, f"return {'-0.0' if out is None else out}"]


def _made_row_product(hb: int, pattern: tuple[int, ...], pair: bool):
    import linecache

    name = f"row_product_{hb}_" + "_".join(str(k).replace("-", "m") for k in pattern) \
        + ("_paired" if pair else "")
    if pair:  # (the entries of the row's tables interleaved: ``paired``)
        head = (f"@ti.func\ndef {name}(f: ti.template(), o: ti.i32, w: ti.template(), "
                f"x: ti.template()) -> ti.f64:\n    c = 2 * (o + {hb})\n")
    else:
        head = (f"@ti.func\ndef {name}(f: ti.template(), o: ti.i32, w: ti.template()) -> ti.f64:\n"
                f"    c = o + {hb}\n")
    source = head + "".join(f"    {line}\n" for line in _row_sum(hb, pattern, pair))
    filename = f"<taichi_ocl.banded.{name}>"  # Taichi's front end reads the source by its file
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    namespace = {"ti": ti, "__name__": __name__}
    exec(compile(source, filename, "exec"), namespace)  # noqa: S102 (our own source)
    return namespace[name]


@ti.func
def coded_row(f: ti.template(), code: ti.i32, w: ti.template(), g: ti.template(),
              x: ti.template(), two: ti.template(), patterns: ti.template(),
              group: ti.template()) -> ti.f64:
    """Row of ``F w`` (plus ``G x`` if ``two``) from row tables F and G (``full_rows``) and
    register windows w, x, for the row of table code ``code`` (``pattern_codes``): the pattern
    its kind for the tables of ``group`` names, from ``patterns`` (the solver's
    ``row_patterns`` of this half-bandwidth), or the row in full. ``two`` PAIRED: F holds both
    tables, entry by entry (``paired``; g is not read), for the same sums.

    Up to two patterns, a chain of tests (a kind compared with each); more (the wide rows of a
    stitched band have four), a tree of tests on the kind's bits. LLVM turns a chain of four
    or more into a jump table: an indirect jump a row, whose prediction depended on where the
    code landed (the stitched step 1.2-1.6x the time of the same step compiled with another
    constant elsewhere in the kernel: docs/performance.md)."""
    o = row(code >> (PATTERN_BITS * PATTERN_GROUPS))
    kind = (code >> (PATTERN_BITS * group)) & ((1 << PATTERN_BITS) - 1)
    out = 0.0
    if ti.static(len(patterns) <= 2):
        done = 0
        for j in ti.static(range(len(patterns))):  # (each pattern's product called directly:
            if done == 0 and kind == j + 1:           # full_row around it is 3 % of the front end)
                out = _kind_product(f, o, w, g, x, two, patterns, j + 1)
                done = 1
        if done == 0:
            out = _kind_product(f, o, w, g, x, two, patterns, 0)
    else:
        if kind & 4 == 0:
            out = _four_kinds(f, o, w, g, x, two, patterns, kind, 0)
        else:
            if ti.static(len(patterns) <= 4):
                out = _kind_product(f, o, w, g, x, two, patterns, 4)
            else:
                out = _four_kinds(f, o, w, g, x, two, patterns, kind, 4)
    return out


@ti.func
def _four_kinds(f: ti.template(), o: ti.i32, w: ti.template(), g: ti.template(),
                x: ti.template(), two: ti.template(), patterns: ti.template(), kind: ti.i32,
                first: ti.template()) -> ti.f64:
    """``coded_row``'s tree for the kinds first .. first + 3: the kind's two low bits."""
    out = 0.0
    if kind & 2 == 0:
        if kind & 1 == 0:
            out = _kind_product(f, o, w, g, x, two, patterns, first)
        else:
            out = _kind_product(f, o, w, g, x, two, patterns, first + 1)
    else:
        if kind & 1 == 0:
            out = _kind_product(f, o, w, g, x, two, patterns, first + 2)
        else:
            out = _kind_product(f, o, w, g, x, two, patterns, first + 3)
    return out


def kind_pattern(patterns: tuple[tuple[int, ...], ...], kind: int, hb: int) -> tuple[int, ...]:
    """The pattern a row of ``kind`` is read with (``coded_row``): pattern kind - 1, or the row
    in full (kind 0, or past the patterns)."""
    return patterns[kind - 1] if 0 < kind <= len(patterns) else full_pattern(hb)


@ti.func
def _kind_product(f: ti.template(), o: ti.i32, w: ti.template(), g: ti.template(),
                  x: ti.template(), two: ti.template(), patterns: ti.template(),
                  kind: ti.template()) -> ti.f64:
    """``coded_row``'s product for the rows of one kind: 0, or one past the patterns, the row
    in full; k, pattern k - 1."""
    hb = ti.static((w.n - 1) // 2)
    out = 0.0
    if ti.static(two == PAIRED):  # f holds both tables (``paired``)
        out = ti.static(row_product(hb, kind_pattern(patterns, kind, hb), True))(f, o, w, x)
    else:
        product = ti.static(row_product(hb, kind_pattern(patterns, kind, hb)))
        out = product(f, o, w)
        if ti.static(two):
            out += product(g, o, x)
    return out


PATTERN_SHARE = 0.2  #: an offset enters a row pattern if this share of its rows has an entry there
PATTERN_BITS = 3  #: bits of a row's table code that give a product's pattern (0: the row in full)
PATTERN_GROUPS = 2  #: products with patterns of their own (K and C; M), in the code's low bits


def row_patterns(a: sp.spmatrix, hb: int = HB) -> dict[int, tuple[tuple[int, ...], ...]]:
    """The patterns the products read instead of rows in full (``full_row``), per half-bandwidth
    of a band of half-bandwidth ``hb``; ``a`` has the non-zero structure of the matrices the
    products read (M, K and C together), in band order.

    A catenary's rows have few non-zero entries in their band: the wires are beams, a station's
    DOFs couple to their neighbours' only (5-6 of the band's 11 entries; 5 of the 15 where a
    stitch wire's DOFs come between the stations'), and a displacement row's and a rotation
    row's entries sit at two offset sets that repeat along the line. So the rows of each parity
    give one pattern: the offsets at which at least PATTERN_SHARE of them have an entry (the
    rows of droppers, clamps and runs' edges with others are read in full). Rows reaching at
    most HB either way give the patterns of half-bandwidth HB; wider ones those of hb, which
    may also read the narrow patterns. At most ``2**PATTERN_BITS - 1`` patterns each.
    """
    c = sp.coo_matrix(a)
    off = c.col.astype(np.int64) - c.row
    reach = np.zeros(a.shape[0], dtype=np.int64)
    np.maximum.at(reach, c.row, np.abs(off))

    def patterns(rows: np.ndarray, h: int) -> list[tuple[int, ...]]:
        out = []
        for parity in (0, 1):
            sel = rows & (np.arange(len(rows)) % 2 == parity)
            if not sel.any():
                continue
            count = np.bincount(off[sel[c.row]] + h, minlength=2 * h + 1)
            pat = tuple(int(k) - h for k in np.flatnonzero(count >= PATTERN_SHARE * sel.sum()))
            if 0 < len(pat) < 2 * h + 1 and pat not in out:
                out.append(pat)
        return out

    narrow = patterns(reach <= HB, HB)
    out = {HB: tuple(narrow)}
    if hb > HB:
        wide = patterns(reach > HB, hb)
        out[hb] = tuple((wide + [p for p in narrow if p not in wide])[: (1 << PATTERN_BITS) - 1])
    return out


def _row_offsets(tables: list[np.ndarray], o: int, h: int) -> frozenset:
    """Offsets (-h..h) where any table's row at ``o`` (``full_rows``) has a non-zero entry."""
    nz = np.zeros(2 * h + 1, dtype=bool)
    for t in tables:
        nz |= t[o:o + 2 * h + 1] != 0.0
    return frozenset(int(k) - h for k in np.flatnonzero(nz))


def pattern_codes(tables: list[np.ndarray], offsets: np.ndarray, row_hb: np.ndarray,
                  patterns: dict[int, tuple[tuple[int, ...], ...]],
                  groups: tuple[tuple[int, ...], ...] = ((0, 1),)) -> np.ndarray:
    """Each padded row's table code: its table offset shifted by PATTERN_BITS per group, and
    in the bits of group g (``groups[g]``: indices of ``tables`` read by one product, such as K
    and C together) 1 + the index of the narrowest of its half-bandwidth's ``patterns`` that
    holds every non-zero entry of the group's rows, or 0 (the row in full). A row with a
    coupling of its own in one matrix (a dropper's in K) so keeps the pattern of the others.
    The patterns may come from another catenary: a row they do not fit is read in full."""
    if len(groups) > PATTERN_GROUPS:
        raise ValueError(f"{len(groups)} groups of tables; expected at most {PATTERN_GROUPS}")
    if offsets.max(initial=0) >= 1 << (31 - PATTERN_BITS * PATTERN_GROUPS):
        raise ValueError("row tables too large for their codes")
    out = np.asarray(offsets, dtype=np.int64) << (PATTERN_BITS * PATTERN_GROUPS)
    idx = np.flatnonzero(row_hb > 0)
    packed, which = np.unique((row_hb[idx].astype(np.int64) << 40) | offsets[idx],
                              return_inverse=True)  # (h, offset) pairs, in their order
    keys = np.stack([packed >> 40, packed & ((1 << 40) - 1)])
    for g, members in enumerate(groups):
        kinds = np.zeros(keys.shape[1], dtype=np.int64)
        for u, (h, o) in enumerate(keys.T):  # each distinct row once
            nz = _row_offsets([tables[t] for t in members], int(o), int(h))
            fits = [(len(p), j + 1) for j, p in enumerate(patterns.get(int(h), ()))
                    if nz <= set(p)]
            kinds[u] = min(fits)[1] if fits else 0
        out[idx] |= kinds[np.ravel(which)] << (PATTERN_BITS * g)
    return out


@ti.func
def shift_in(w: ti.template(), value: ti.f64):
    """Slide the register window one row on: drop w[0], append value."""
    for k in ti.static(range(w.n - 1)):
        w[k] = w[k + 1]
    w[w.n - 1] = value


@ti.func
def band_row(u: ti.template(), x: ti.template(), i: ti.i32, hb: ti.template()) -> ti.f64:
    """Row i (padded) of the symmetric-band product ``A x``."""
    w = ti.Vector([x[i - hb + k] for k in ti.static(range(2 * hb + 1))], dt=ti.f64)
    return window_row(u, i, w, hb + 1)


@ti.kernel
def solve_kernel(g: ti.template(), h: ti.template(), y: ti.template(), n: ti.i32,
                 hb: ti.template()):
    """Solve ``A y = y`` in place for every lane of a (lanes, padded rows) field."""
    for lane in range(y.shape[0]):
        forward(g, y, lane, hb + 1, hb + 1 + n, 0, hb, False)
        backward(h, y, lane, hb + 1, hb + 1 + n, 0, hb, False)


@ti.kernel
def solve_unit_kernel(u: ti.template(), y: ti.template(), n: ti.i32, hb: ti.template()):
    """``solve_kernel`` with a unit factor (``unit_band``): rows down, columns up."""
    for lane in range(y.shape[0]):
        sweep(u, u, y, lane, hb + 1, n, 1, 0, hb, hb + 1, False, UNIT)
        sweep(u, u, y, lane, hb + n, n, -1, 0, hb, hb + 1, False, AFTER)


@ti.kernel
def matvec_kernel(a: ti.template(), x: ti.template(), y: ti.template(), n: ti.i32,
                  hb: ti.template()):
    """``y = A x`` on padded fields (test and benchmark entry point)."""
    for i in range(hb + 1, hb + 1 + n):
        y[i] = band_row(a, x, i, hb)


@ti.kernel
def solve_repeat_kernel(g: ti.template(), h: ti.template(), y: ti.template(), n: ti.i32,
                        repeats: ti.i32, hb: ti.template()):
    """``repeats`` solves of every lane in one launch (benchmark: a solve without launch cost)."""
    for lane in range(y.shape[0]):
        for _ in range(repeats):
            forward(g, y, lane, hb + 1, hb + 1 + n, 0, hb, False)
            backward(h, y, lane, hb + 1, hb + 1 + n, 0, hb, False)


@ti.func
def shift_in_front(w: ti.template(), value: ti.f64):
    """Slide the register window one row back: drop w[-1], put value in front."""
    for k in ti.static(range(w.n - 1)):
        w[w.n - 1 - k] = w[w.n - 2 - k]
    w[0] = value
