"""The banded passes of a step: predictor and right-hand side fused with the forward sweep, the
interfaces of the twisted factor, the backward sweep and the update."""


from ... import banded
from ..._taichi import ti
from ...kinds import Setting
from .layout import FRONT_TOL, PRODUCT_KC, PRODUCT_M

STORE_FROM = 2  #: ``_bottom_row`` stores the predictors behind it from a row on


class Sweeps:
    """Part of ``TaichiSolver`` (``solver``): the banded passes of a step: predictor and right-hand
    side fused with the forward sweep, the interfaces of the twisted factor, the backward sweep
    and the update."""

    @ti.func
    def _products(self, i: ti.i32, f: ti.template(), w: ti.template(), g: ti.template(),
                  x: ti.template(), two: ti.template(), group: ti.template()) -> ti.f64:
        """Padded row i of ``F w`` (plus ``G x`` if ``two``), F and G row tables of M, K or C
        (``banded.full_rows``; K and C interleaved in one, ``two`` PAIRED) and w, x register
        windows: the row's code (``mrow``, ``banded.pattern_codes``) gives its table offset and
        the pattern of its non-zero entries, so a product reads about half the entries of the
        row in full (the rows of each pattern alternate along the line: the branch is
        predicted)."""
        hb = ti.static((w.n - 1) // 2)
        return banded.coded_row(f, self.mrow[i], w, g, x, two,
                                ti.static(self.patterns.get(hb, ())), group)

    @ti.func
    def _predict(self, lane: ti.i32, j: ti.i32, c_v: ti.f64, c_a: ti.f64) -> ti.math.vec2:
        """Predictors (v~, vd~) of row j from the state of the last step."""
        dt = self.prm[Setting.DT]
        return ti.math.vec2(self.v[lane, j] + dt * self.vd[lane, j] + c_v * self.a[lane, j],
                            self.vd[lane, j] + c_a * self.a[lane, j])

    @ti.func
    def _rhs(self, lane: ti.i32, i: ti.i32, wv: ti.template(), wd: ti.template()) -> ti.f64:
        """Base right-hand side r = alpha g - (1 + alpha)(K v~ + C vd~ - f_ext) of row i."""
        alpha = self.prm[Setting.ALPHA]
        r = alpha * self.g[lane, i] - (1.0 + alpha) * self._products(
            i, self.kcfull, wv, self.kcfull, wd, banded.PAIRED, PRODUCT_KC)
        if ti.static(self.nl > 0):  # point loads (a line without them reads no load vector)
            r += self.fx[lane, i]
        return r

    @ti.func
    def _top_run(self, lane: ti.i32, a: ti.i32, lo: ti.i32, hi: ti.i32, sh: ti.i32, c_v: ti.f64,
                 c_a: ti.f64, hb: ti.template()):
        """Rows [lo, hi) of a top pass that starts at padded row a, in one pass with
        half-bandwidth hb (the whole band, or a narrow run of a stitched one: ``_runs``):
        predictors (hb rows ahead, stored), right-hand side, forward sweep. The rows before lo
        are done: their predictors and solutions enter the windows from the fields.

        Branch-free in the rows: rows before the section (a) enter the window as zeros, where K
        and C are exactly zero (D0 is block diagonal)."""
        wv = ti.Vector.zero(ti.f64, 2 * hb + 1)
        wd = ti.Vector.zero(ti.f64, 2 * hb + 1)
        regs = ti.Vector.zero(ti.f64, hb)
        for k in ti.static(range(2 * hb)):  # rows lo - 1 - hb .. lo - 2 + hb (the last one shifts in)
            r = lo - hb + k
            if r >= lo:
                pr = self._predict(lane, r, c_v, c_a)
                self.vt[lane, r] = pr[0]
                self.vdt[lane, r] = pr[1]
                wv[k + 1] = pr[0]
                wd[k + 1] = pr[1]
            elif r >= a:
                wv[k + 1] = self.vt[lane, r]
                wd[k + 1] = self.vdt[lane, r]
        for k in ti.static(range(hb)):
            if lo - 1 - k >= a:
                regs[k] = self.x[lane, lo - 1 - k]
        if ti.static(self.bounded):
            l0, ml0 = banded.row(lo), banded.row(lo + sh)
            for r in range(banded.row(hi - lo)):
                self._top_row(lane, l0 + r, ml0 + r, c_v, c_a, wv, wd, regs, hb)
        else:
            for i in range(lo, hi):
                self._top_row(lane, i, i + sh, c_v, c_a, wv, wd, regs, hb)

    @ti.func
    def _top_row(self, lane: ti.i32, i: ti.i32, mi: ti.i32, c_v: ti.f64, c_a: ti.f64,
                 wv: ti.template(), wd: ti.template(), regs: ti.template(), hb: ti.template()):
        """Row i (its factor's row mi) of the top pass: the predictors of row i + hb (stored),
        the right-hand side, the forward sweep."""
        pr = self._predict(lane, i + hb, c_v, c_a)
        self.vt[lane, i + hb] = pr[0]
        self.vdt[lane, i + hb] = pr[1]
        banded.shift_in(wv, pr[0])
        banded.shift_in(wd, pr[1])
        self.x[lane, i] = banded.sweep_row(self.fwd, self.fwd, mi,
                                           self._rhs(lane, i, wv, wd), regs, hb + 1,
                                           ti.static(self._forward_form()))

    @ti.func
    def _forward_top(self, lane: ti.i32, s: ti.i32, a: ti.i32, m: ti.i32, sh: ti.i32,
                     c_v: ti.f64, c_a: ti.f64, tail: ti.i32):
        """Top half of section s, padded rows [a, m) (``_top_run``, run by run in a stitched
        band); then the raw right-hand side of the interface rows [m, m + hb) (their
        predictors ahead are the bottom half's, recomputed here in registers, not stored), if
        ``tail``. Without the tail it is the forward pass of an entering section's rows [a, m)
        (x is left zero from m on)."""
        if ti.static(self.stitched):
            for q in range(self.sec_runs[s][0], self.sec_runs[s][1]):
                lo, hi = ti.max(self.runs[q][0], a), ti.min(self.runs[q][1], m)
                if lo < hi:
                    if self.runs[q][2] == 1:
                        self._top_run(lane, a, lo, hi, self.runs[q][3], c_v, c_a, self.hb)
                    else:
                        self._top_run(lane, a, lo, hi, self.runs[q][3], c_v, c_a, banded.HB)
        else:
            self._top_run(lane, a, a, m, sh, c_v, c_a, self.hb)
        if tail == 1:  # (a flag, not a template: one copy of the passes in the kernel)
            hb = ti.static(self.hb)
            wv = ti.Vector.zero(ti.f64, 2 * hb + 1)
            wd = ti.Vector.zero(ti.f64, 2 * hb + 1)
            for k in ti.static(range(2 * hb)):  # rows m - hb .. m + hb - 1
                if ti.static(k < hb):
                    wv[k + 1] = self.vt[lane, m - hb + k]
                    wd[k + 1] = self.vdt[lane, m - hb + k]
                else:  # the interface rows' predictors: the top half stores them
                    pr = self._predict(lane, m - hb + k, c_v, c_a)
                    self.vt[lane, m - hb + k] = pr[0]
                    self.vdt[lane, m - hb + k] = pr[1]
                    wv[k + 1] = pr[0]
                    wd[k + 1] = pr[1]
            for k in ti.static(range(hb)):
                pr = self._predict(lane, m + k + hb, c_v, c_a)
                banded.shift_in(wv, pr[0])
                banded.shift_in(wd, pr[1])
                self.x[lane, m + k] = self._rhs(lane, m + k, wv, wd)

    def _forward_form(self) -> int:
        """How the forward passes read their factor (``banded.sweep_row``): a stitched band's
        unit factors (one array for both sweeps of each half), the scaled ones otherwise."""
        return banded.UNIT if self.stitched else banded.ROWS

    @ti.func
    def _sweep_runs(self, diag: ti.template(), off: ti.template(), y: ti.template(), lane: ti.i32,
                    s: ti.i32, i0: ti.i32, i1: ti.i32, step: ti.template(), form: ti.template()):
        """A triangular sweep of padded rows [i0, i1) of section s in direction ``step``, run by
        run of a stitched band (each run's rows with its half-bandwidth and storage), the factor
        read as ``form`` says (``banded.sweep_row``)."""
        count = self.sec_runs[s][1] - self.sec_runs[s][0]
        for qq in range(count):
            q = self.sec_runs[s][0] + qq
            if ti.static(step < 0):
                q = self.sec_runs[s][1] - 1 - qq
            lo, hi = ti.max(self.runs[q][0], i0), ti.min(self.runs[q][1], i1)
            if lo < hi:
                start = lo
                if ti.static(step < 0):
                    start = hi - 1
                if self.runs[q][2] == 1:
                    banded.sweep(diag, off, y, lane, start, hi - lo, step, self.runs[q][3],
                                 self.hb, self.hb + 1, True, form)
                else:
                    banded.sweep(diag, off, y, lane, start, hi - lo, step, self.runs[q][3],
                                 banded.HB, banded.HB + 1, True, form)

    @ti.func
    def _bottom_run(self, lane: ti.i32, c0: ti.i32, b: ti.i32, lo: ti.i32, hi: ti.i32, sh: ti.i32,
                    c_v: ti.f64, c_a: ti.f64, hb: ti.template()):
        """Rows [lo, hi) of the bottom pass over padded rows [c0, b), last row first, with the
        bottom-up factor and half-bandwidth hb: predictors hb rows behind (stored for rows
        [c0, b); the interface's are the top half's), right-hand side, sweep. The rows from hi
        on are done; rows after the section (b) enter the window as zeros."""
        wv = ti.Vector.zero(ti.f64, 2 * hb + 1)
        wd = ti.Vector.zero(ti.f64, 2 * hb + 1)
        regs = ti.Vector.zero(ti.f64, hb)
        for k in ti.static(range(2 * hb)):  # rows hi - hb .. hi + hb - 1 (row hi - hb - 1 shifts in)
            r = hi - hb + k
            if r < hi:
                pr = self._predict(lane, r, c_v, c_a)
                if r >= c0:
                    self.vt[lane, r] = pr[0]
                    self.vdt[lane, r] = pr[1]
                wv[k] = pr[0]
                wd[k] = pr[1]
            elif r < b:
                wv[k] = self.vt[lane, r]
                wd[k] = self.vdt[lane, r]
        for k in ti.static(range(hb)):
            if hi + k < b:
                regs[k] = self.x[lane, hi + k]
        stored = ti.max(lo, c0 + hb)  # rows [stored, hi) store the predictors behind them
        if ti.static(self.bounded):  # one loop, which tests each row: with a second loop for
            # the last hb rows, the bottom pass of a stitched band took 1.4x as long (measured)
            h1, mh1 = banded.row(hi - 1), banded.row(hi - 1 + sh)
            for rr in range(banded.row(hi - lo)):
                self._bottom_row(lane, h1 - rr, mh1 - rr, STORE_FROM, c_v, c_a, wv, wd, regs, hb,
                                 stored)
        else:
            for rr in range(hi - stored):
                i = hi - 1 - rr
                self._bottom_row(lane, i, i + sh, 1, c_v, c_a, wv, wd, regs, hb, 0)
            for rr in range(stored - lo):
                i = stored - 1 - rr
                self._bottom_row(lane, i, i + sh, 0, c_v, c_a, wv, wd, regs, hb, 0)

    @ti.func
    def _forward_bottom(self, lane: ti.i32, s: ti.i32, c0: ti.i32, b: ti.i32, sh: ti.i32,
                        c_v: ti.f64, c_a: ti.f64):
        """Bottom half of section s, padded rows [c0, b), last row first (``_bottom_run``, run
        by run in a stitched band)."""
        if ti.static(self.stitched):
            for qq in range(self.sec_runs[s][1] - self.sec_runs[s][0]):
                q = self.sec_runs[s][1] - 1 - qq
                lo, hi = ti.max(self.runs[q][0], c0), ti.min(self.runs[q][1], b)
                if lo < hi:
                    if self.runs[q][2] == 1:
                        self._bottom_run(lane, c0, b, lo, hi, self.runs[q][3], c_v, c_a, self.hb)
                    else:
                        self._bottom_run(lane, c0, b, lo, hi, self.runs[q][3], c_v, c_a,
                                         banded.HB)
        else:
            self._bottom_run(lane, c0, b, c0, b, sh, c_v, c_a, self.hb)

    @ti.func
    def _bottom_row(self, lane: ti.i32, i: ti.i32, mi: ti.i32, store: ti.template(), c_v: ti.f64,
                    c_a: ti.f64, wv: ti.template(), wd: ti.template(), regs: ti.template(),
                    hb: ti.template(), first: ti.i32):
        """Row i (its factor's row mi) of the bottom pass; the predictors of row i - hb are
        stored if ``store`` (1), or if i >= first (STORE_FROM)."""
        pr = self._predict(lane, i - hb, c_v, c_a)
        if ti.static(store == STORE_FROM):
            if i >= first:
                self.vt[lane, i - hb] = pr[0]
                self.vdt[lane, i - hb] = pr[1]
        elif ti.static(store):
            self.vt[lane, i - hb] = pr[0]
            self.vdt[lane, i - hb] = pr[1]
        banded.shift_in_front(wv, pr[0])
        banded.shift_in_front(wd, pr[1])
        self.x[lane, i] = banded.sweep_row(self.rf, self.rf, mi,
                                           self._rhs(lane, i, wv, wd), regs, hb + 1,
                                           ti.static(self._forward_form()))

    @ti.func
    def _interface(self, lane: ti.i32, s: ti.i32):
        """x_S = S~^-1 (r_S - P y_A - Q y_C) on section s's interface rows."""
        m = self._mid(lane, s)
        c = 0
        if ti.static(self.nsec > 1):
            c = self.cut[lane, s]
        t = ti.Vector.zero(ti.f64, self.hb)
        for j in ti.static(range(self.hb)):
            acc = self.x[lane, m + j]
            for i in ti.static(range(self.hb)):
                acc -= self.tw[s, c, 0, j, i] * self.x[lane, m - self.hb + i] \
                    + self.tw[s, c, 1, j, i] * self.x[lane, m + self.hb + i]
            t[j] = acc
        for j in ti.static(range(self.hb)):
            acc = 0.0
            for i in ti.static(range(self.hb)):
                acc += self.tw[s, c, 2, j, i] * t[i]
            self.x[lane, m + j] = acc

    @ti.func
    def _update_rows(self, lane: ti.i32, s: ti.i32, slot: ti.i32, a: ti.i32, b: ti.i32,
                     track: ti.i32) -> ti.i32:
        """Padded rows [a, b) of section s: a, v, vd and the history term
        g = (alpha g - M a) / (1 + alpha) (``_update_run``, run by run in a stitched band).
        The largest displacement and velocity go to ``sec_vmax[slot]`` for the freeze test if
        the section is watched this step (``watch``, set by the prologue; infinite otherwise).
        Returns the last row whose a, v or vd exceeds FRONT_TOL if ``track`` (else a - 1)."""
        acc = ti.math.vec3(0.0, 0.0, ti.cast(a - 1, ti.f64))  # vmax, vdmax, last
        watch = self.watch[lane, s]
        if ti.static(self.stitched):
            for q in range(self.sec_runs[s][0], self.sec_runs[s][1]):
                lo, hi = ti.max(self.runs[q][0], a), ti.min(self.runs[q][1], b)
                if lo < hi:
                    if self.runs[q][2] == 1:
                        self._update_run(lane, lo, hi, track, watch, acc, self.hb)
                    else:
                        self._update_run(lane, lo, hi, track, watch, acc, banded.HB)
        else:
            self._update_run(lane, a, b, track, watch, acc, self.hb)
        if watch == 0:  # (the epilogue reads them only for watched sections)
            acc[0] = ti.math.inf
            acc[1] = ti.math.inf
        self.sec_vmax[lane, slot] = acc[0]
        self.sec_vdmax[lane, slot] = acc[1]
        return ti.cast(acc[2], ti.i32)

    @ti.func
    def _update_run(self, lane: ti.i32, lo: ti.i32, hi: ti.i32, track: ti.i32, watch: ti.i32,
                    acc: ti.template(), hb: ti.template()):
        """Padded rows [lo, hi) of the update, with the accelerations of rows i-hb..i+hb in a
        register window (the solution x is final everywhere, so the window may reach into the
        other half; M is zero across sections); ``acc`` gathers (vmax, vdmax, last)."""
        alpha, bb, gg = self.prm[Setting.ALPHA], self.prm[Setting.BETA_DT2], self.prm[Setting.GAMMA_DT]
        wa = ti.Vector.zero(ti.f64, 2 * hb + 1)
        for k in ti.static(range(2 * hb + 1)):
            wa[k] = self.x[lane, lo - 1 - hb + k]
        vmax, vdmax = acc[0], acc[1]
        last = ti.cast(acc[2], ti.i32)
        for i0 in range(lo, hi):
            i = i0
            if ti.static(self.bounded):  # each row (bounded once before the loop, the update
                # took 1.05x as long: measured)
                i = banded.row(i0)
            banded.shift_in(wa, self.x[lane, i + hb])
            ai = wa[hb]
            self.a[lane, i] = ai
            vi = self.vt[lane, i] + bb * ai
            vdi = self.vdt[lane, i] + gg * ai
            self.v[lane, i] = vi
            self.vd[lane, i] = vdi
            if track == 1 and ti.max(ti.abs(ai), ti.abs(vi), ti.abs(vdi)) > FRONT_TOL:
                last = i
            if watch == 1:  # a section that may freeze at the end of this step
                even = 1.0 - ((i - self.pad) & 1)  # displacement DOFs (the others: rotations)
                if ti.static(self.stitched):
                    even = self.dispw[i]
                vmax = ti.max(vmax, even * ti.abs(vi))
                vdmax = ti.max(vdmax, even * ti.abs(vdi))
            self.g[lane, i] = (alpha * self.g[lane, i]
                               - self._products(i, self.mfull, wa, self.mfull, wa, False, PRODUCT_M)
                               ) / (1.0 + alpha)
        acc[0] = vmax
        acc[1] = vdmax
        acc[2] = ti.cast(last, ti.f64)

    @ti.func
    def _sweep_coefficients(self) -> ti.math.vec2:
        dt = self.prm[Setting.DT]
        return ti.math.vec2(dt * dt * (0.5 - self.prm[Setting.BETA]), dt * (1.0 - self.prm[Setting.GAMMA]))

    @ti.func
    def _forward_half(self, lane: ti.i32, half: ti.i32):
        """Forward passes of one half (0: top, 1: bottom) of every stepped section. An entering
        section's rows up to its front are the second thread's (half 1), its top pass without
        the interface's tail. Each pass is called from one place (one copy in the kernel)."""
        cf = self._sweep_coefficients()
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                m = self._mid(lane, s)
                f = self.front[lane, s]
                entering = 1 if f > 0 else 0
                if half == entering:
                    self._forward_top(lane, s, self._row0(s), f if entering == 1 else m,
                                      self._shift(s), cf[0], cf[1], 1 - entering)
                elif entering == 0:
                    self._forward_bottom(lane, s, m + self.hb, self._row1(s), self._shift(s),
                                         cf[0], cf[1])

    @ti.func
    def _backward_half(self, lane: ti.i32, half: ti.i32):
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                m = self._mid(lane, s)
                f = self.front[lane, s]
                entering = 1 if f > 0 else 0
                if half == entering:  # entering: x is zero from the front on (the truncated
                    # system's solution)
                    self._backward_top(lane, s, self._row0(s), f if entering == 1 else m)
                elif entering == 0:
                    self._backward_bottom(lane, s, m + self.hb, self._row1(s))

    @ti.func
    def _backward_both(self, lane: ti.i32):
        """The backward passes of both halves of every stepped section on one thread, a
        section's two halves interleaved row by row (``banded.sweep_pair``; in a stitched band
        ``_backward_runs_both``): the same results as ``_backward_half`` of each half in turn."""
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                a, m, f = self._row0(s), self._mid(lane, s), self.front[lane, s]
                if f > 0:  # entering: its rows up to the front, from there (x is zero after it)
                    self._backward_top(lane, s, a, f)
                elif ti.static(self.stitched):
                    self._backward_runs_both(lane, s, a, m, m + self.hb, self._row1(s))
                else:
                    c0, b = m + self.hb, self._row1(s)
                    banded.sweep_pair(self.bwd, self.rb, self.x, lane, m - 1,
                                      m - a, c0, b - c0, self._shift(s), self.hb, self.hb + 1,
                                      self.bounded)

    @ti.func
    def _backward_runs_both(self, lane: ti.i32, s: ti.i32, a: ti.i32, m: ti.i32, c0: ti.i32,
                            b: ti.i32):
        """``_backward_both`` of a stitched band's section s: the top half's rows [a, m), last
        first, and the bottom half's [c0, b), first first, interleaved row by row in segments
        where each half stays in one run (``banded.sweep_pair_run``, a pair loop per kind of
        the two runs), then the rest of the longer half run by run (``_sweep_runs``). The rows
        and their arithmetic are those of ``_backward_top`` and ``_backward_bottom`` in turn."""
        qt, qb = self.sec_runs[s][1] - 1, self.sec_runs[s][0]
        it, ib = m - 1, c0  # the next row of each half
        while it >= a and ib < b:
            while self.runs[qt][0] > it:
                qt -= 1
            while self.runs[qb][1] <= ib:
                qb += 1
            count = ti.min(it - ti.max(self.runs[qt][0], a) + 1, ti.min(self.runs[qb][1], b) - ib)
            st, sb = self.runs[qt][3], self.runs[qb][3]
            if self.runs[qt][2] == 1:
                if self.runs[qb][2] == 1:
                    banded.sweep_pair_run(self.fwd, self.rf, self.x, lane, it,
                                          ib, count, st, sb, self.hb, self.hb)
                else:
                    banded.sweep_pair_run(self.fwd, self.rf, self.x, lane, it,
                                          ib, count, st, sb, self.hb, banded.HB)
            else:
                if self.runs[qb][2] == 1:
                    banded.sweep_pair_run(self.fwd, self.rf, self.x, lane, it,
                                          ib, count, st, sb, banded.HB, self.hb)
                else:
                    banded.sweep_pair_run(self.fwd, self.rf, self.x, lane, it,
                                          ib, count, st, sb, banded.HB, banded.HB)
            it -= count
            ib += count
        if it >= a:
            self._sweep_runs(self.fwd, self.fwd, self.x, lane, s, a, it + 1, -1, banded.AFTER)
        if ib < b:
            self._sweep_runs(self.rf, self.rf, self.x, lane, s, ib, b, 1, banded.BEFORE)

    @ti.func
    def _backward_top(self, lane: ti.i32, s: ti.i32, a: ti.i32, m: ti.i32):
        """``L^-T`` on padded rows [a, m) of section s, last first (run by run in a stitched
        band: each run's sweep starts from the rows after it, final already)."""
        if ti.static(self.stitched):
            self._sweep_runs(self.fwd, self.fwd, self.x, lane, s, a, m, -1, banded.AFTER)
        else:
            banded.backward(self.bwd, self.x, lane, a, m, self._shift(s), self.hb,
                            self.bounded)

    @ti.func
    def _backward_bottom(self, lane: ti.i32, s: ti.i32, c0: ti.i32, b: ti.i32):
        """The bottom-up factor's ``L_C^-T`` on padded rows [c0, b) of section s, first row
        first (run by run in a stitched band)."""
        if ti.static(self.stitched):
            self._sweep_runs(self.rf, self.rf, self.x, lane, s, c0, b, 1, banded.BEFORE)
        else:
            banded.backward_up(self.rb, self.x, lane, c0, b, self._shift(s), self.hb,
                               self.bounded)

    @ti.func
    def _update_half(self, lane: ti.i32, half: ti.i32):
        """The update of one half of every stepped section (an entering section's rows up to
        its front: the second thread's, tracking the front), from one call site."""
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                m = self._mid(lane, s)
                f = self.front[lane, s]
                entering = 1 if f > 0 else 0
                if entering == 0 or half == 1:
                    a, b = self._row0(s), m + self.hb
                    if entering == 1:
                        b = f
                    elif half == 1:
                        a, b = m + self.hb, self._row1(s)
                    slot = 2 * s + half * (1 - entering)
                    last = self._update_rows(lane, s, slot, a, b, entering)
                    if entering == 1:
                        self.sec_vmax[lane, 2 * s + 1] = 0.0
                        self.sec_vdmax[lane, 2 * s + 1] = 0.0
                        self.front_next[lane, s] = self._front_rows(
                            s, ti.max(f, last + 1 + self.front_margin))
