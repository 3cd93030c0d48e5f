"""The banded passes of a step: predictor and right-hand side fused with the forward sweep, the
interfaces of the twisted factor, the backward sweep and the update."""


import taichi as ti

from ... import banded
from ...kinds import Setting
from .layout import FRONT_TOL


class Sweeps:
    """Part of ``TaichiSolver`` (``solver``): the banded passes of a step: predictor and right-hand
    side fused with the forward sweep, the interfaces of the twisted factor, the backward sweep
    and the update."""

    @ti.func
    def _predict(self, lane: ti.i32, j: ti.i32, c_v: ti.f64, c_a: ti.f64) -> ti.math.vec2:
        """Predictors (v~, vd~) of row j from the state of the last step."""
        dt = self.prm[Setting.DT]
        return ti.math.vec2(self.v[lane, j] + dt * self.vd[lane, j] + c_v * self.a[lane, j],
                            self.vd[lane, j] + c_a * self.a[lane, j])

    @ti.func
    def _rhs(self, lane: ti.i32, i: ti.i32, mi: ti.i32, wv: ti.template(), wd: ti.template()
             ) -> ti.f64:
        """Base right-hand side r = alpha g - (1 + alpha)(K v~ + C vd~ - f_ext) of row i (matrix
        row mi)."""
        alpha = self.prm[Setting.ALPHA]
        r = alpha * self.g[lane, i] - (1.0 + alpha) * (
            banded.window_row(self.kband, mi, wv) + banded.window_row(self.cband, mi, wd))
        if ti.static(self.nl > 0):  # point loads (a line without them reads no load vector)
            r += self.fx[lane, i]
        return r

    @ti.func
    def _forward_top(self, lane: ti.i32, a: ti.i32, m: ti.i32, sh: ti.i32, c_v: ti.f64,
                     c_a: ti.f64, tail: ti.template()):
        """Top half of a section, padded rows [a, m), in one pass: predictors (hb rows ahead,
        stored for rows [a, m + hb)), right-hand side, forward sweep; then the raw right-hand
        side of the interface rows [m, m + hb) (their predictors ahead are the bottom half's,
        recomputed here in registers, not stored), if ``tail``. Without the tail it is the
        forward pass of an entering section's rows [a, m) (x is left zero from m on).

        Branch-free: rows before the section enter the window as zeros, where K and C are
        exactly zero (D0 is block diagonal)."""
        wv = ti.Vector.zero(ti.f64, self.bw)
        wd = ti.Vector.zero(ti.f64, self.bw)
        for k in ti.static(range(self.hb)):
            pr = self._predict(lane, a + k, c_v, c_a)
            self.vt[lane, a + k] = pr[0]
            self.vdt[lane, a + k] = pr[1]
            wv[self.hb + 1 + k] = pr[0]
            wd[self.hb + 1 + k] = pr[1]
        regs = ti.Vector.zero(ti.f64, self.hb)
        for i in range(a, m):
            pr = self._predict(lane, i + self.hb, c_v, c_a)
            self.vt[lane, i + self.hb] = pr[0]
            self.vdt[lane, i + self.hb] = pr[1]
            banded.shift_in(wv, pr[0])
            banded.shift_in(wd, pr[1])
            self.x[lane, i] = banded.sweep_row(self.fwd, self.fwd, i + sh,
                                               self._rhs(lane, i, i + sh, wv, wd), regs)
        if ti.static(tail):
            for k in ti.static(range(self.hb)):
                pr = self._predict(lane, m + k + self.hb, c_v, c_a)
                banded.shift_in(wv, pr[0])
                banded.shift_in(wd, pr[1])
                self.x[lane, m + k] = self._rhs(lane, m + k, m + k + sh, wv, wd)

    @ti.func
    def _forward_bottom(self, lane: ti.i32, c0: ti.i32, b: ti.i32, sh: ti.i32, c_v: ti.f64,
                        c_a: ti.f64):
        """Bottom half, padded rows [c0, b), last row first, with the bottom-up factor:
        predictors hb rows behind (stored for rows [c0, b)), right-hand side, sweep. Rows after
        the section enter the window as zeros."""
        wv = ti.Vector.zero(ti.f64, self.bw)
        wd = ti.Vector.zero(ti.f64, self.bw)
        for k in ti.static(range(self.hb)):
            pr = self._predict(lane, b - self.hb + k, c_v, c_a)
            self.vt[lane, b - self.hb + k] = pr[0]
            self.vdt[lane, b - self.hb + k] = pr[1]
            wv[k] = pr[0]
            wd[k] = pr[1]
        regs = ti.Vector.zero(ti.f64, self.hb)
        for rr in range(b - c0 - self.hb):
            self._bottom_row(lane, b - 1 - rr, 1, sh, c_v, c_a, wv, wd, regs)
        for k in ti.static(range(self.hb)):  # the last hb rows: predictors behind are the interface's
            self._bottom_row(lane, c0 + self.hb - 1 - k, 0, sh, c_v, c_a, wv, wd, regs)

    @ti.func
    def _bottom_row(self, lane: ti.i32, i: ti.i32, store: ti.template(), sh: ti.i32, c_v: ti.f64,
                    c_a: ti.f64, wv: ti.template(), wd: ti.template(), regs: ti.template()):
        """Row i of the bottom pass; the predictors of row i - hb are stored if ``store``."""
        pr = self._predict(lane, i - self.hb, c_v, c_a)
        if ti.static(store):
            self.vt[lane, i - self.hb] = pr[0]
            self.vdt[lane, i - self.hb] = pr[1]
        banded.shift_in_front(wv, pr[0])
        banded.shift_in_front(wd, pr[1])
        self.x[lane, i] = banded.sweep_row(self.rf, self.rf, i + sh,
                                           self._rhs(lane, i, i + sh, wv, wd), regs)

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
    def _update_rows(self, lane: ti.i32, slot: ti.i32, a: ti.i32, b: ti.i32, sh: ti.i32,
                     track: ti.template()) -> ti.i32:
        """Padded rows [a, b): a, v, vd and the history term g = (alpha g - M a) / (1 + alpha),
        with the accelerations of rows i-hb..i+hb in a register window (the solution x is final
        everywhere, so the window may reach into the other half; M is zero across sections).
        The largest displacement and velocity go to ``sec_vmax[slot]`` for the freeze test.
        Returns the last row whose a, v or vd exceeds FRONT_TOL if ``track`` (else a - 1)."""
        alpha, bb, gg = self.prm[Setting.ALPHA], self.prm[Setting.BETA_DT2], self.prm[Setting.GAMMA_DT]
        wa = ti.Vector.zero(ti.f64, self.bw)
        for k in ti.static(range(self.bw)):
            wa[k] = self.x[lane, a - 1 - self.hb + k]
        vmax, vdmax = 0.0, 0.0
        last = a - 1
        for i in range(a, b):
            banded.shift_in(wa, self.x[lane, i + self.hb])
            ai = wa[self.hb]
            self.a[lane, i] = ai
            vi = self.vt[lane, i] + bb * ai
            vdi = self.vdt[lane, i] + gg * ai
            self.v[lane, i] = vi
            self.vd[lane, i] = vdi
            if ti.static(track):
                if ti.max(ti.abs(ai), ti.abs(vi), ti.abs(vdi)) > FRONT_TOL:
                    last = i
            even = 1.0 - ((i - self.pad) & 1)  # displacement DOFs (the others are rotations)
            if ti.static(self.stitched):
                even = self.dispw[i]
            vmax = ti.max(vmax, even * ti.abs(vi))
            vdmax = ti.max(vdmax, even * ti.abs(vdi))
            self.g[lane, i] = (alpha * self.g[lane, i]
                               - banded.window_row(self.mband, i + sh, wa)) / (1.0 + alpha)
        self.sec_vmax[lane, slot] = vmax
        self.sec_vdmax[lane, slot] = vdmax
        return last

    @ti.func
    def _sweep_coefficients(self) -> ti.math.vec2:
        dt = self.prm[Setting.DT]
        return ti.math.vec2(dt * dt * (0.5 - self.prm[Setting.BETA]), dt * (1.0 - self.prm[Setting.GAMMA]))

    @ti.func
    def _forward_half(self, lane: ti.i32, half: ti.i32):
        """Forward passes of one half (0: top, 1: bottom) of every stepped section."""
        cf = self._sweep_coefficients()
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                m = self._mid(lane, s)
                f = self.front[lane, s]
                if f > 0:  # an entering section: its rows up to the front, on the second thread
                    if half == 1:
                        self._forward_top(lane, self._row0(s), f, self._shift(s), cf[0], cf[1],
                                          False)
                elif half == 0:
                    self._forward_top(lane, self._row0(s), m, self._shift(s), cf[0], cf[1], True)
                else:
                    self._forward_bottom(lane, m + self.hb, self._row1(s), self._shift(s), cf[0], cf[1])

    @ti.func
    def _backward_half(self, lane: ti.i32, half: ti.i32):
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                m = self._mid(lane, s)
                f = self.front[lane, s]
                if f > 0:
                    if half == 1:  # x is zero from the front on: the truncated system's solution
                        banded.backward(self.fwd, self.bwd, self.x, lane, self._row0(s), f,
                                        self._shift(s), self.hb)
                elif half == 0:
                    banded.backward(self.fwd, self.bwd, self.x, lane, self._row0(s), m,
                                    self._shift(s), self.hb)
                else:
                    banded.backward_up(self.rf, self.rb, self.x, lane, m + self.hb, self._row1(s),
                                       self._shift(s), self.hb)

    @ti.func
    def _update_half(self, lane: ti.i32, half: ti.i32):
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                m = self._mid(lane, s)
                f = self.front[lane, s]
                if f > 0:
                    if half == 1:
                        last = self._update_rows(lane, 2 * s, self._row0(s), f, self._shift(s),
                                                 True)
                        self.sec_vmax[lane, 2 * s + 1] = 0.0
                        self.sec_vdmax[lane, 2 * s + 1] = 0.0
                        self.front_next[lane, s] = self._front_rows(s, ti.max(f, last + 1
                                                                            + self.front_margin))
                elif half == 0:
                    self._update_rows(lane, 2 * s, self._row0(s), m + self.hb, self._shift(s), False)
                else:
                    self._update_rows(lane, 2 * s + 1, m + self.hb, self._row1(s), self._shift(s),
                                      False)
