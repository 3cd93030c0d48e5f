"""Where every pantograph touches which contact wire (its channels), the Hermite shape there, the
wire height, and the contact columns."""


import taichi as ti

from ... import banded
from ...kinds import Setting, Status, Switch
from .layout import CONTACT_STIFFNESS, NCH


class Channels:
    """Part of ``TaichiSolver`` (``solver``): where every pantograph touches which contact wire
    (its channels), the Hermite shape there, the wire height, and the contact columns."""

    @ti.func
    def _elem_dofs(self, e: ti.i32) -> ti.math.ivec4:
        """Rows of contact-wire element e's (v, th, v, th)."""
        out = ti.math.ivec4(4 * e, 4 * e + 1, 4 * e + 4, 4 * e + 5)
        if ti.static(self.stitched):  # a stitch wire's rows come between some stations'
            r0, r1 = self.srow[e], self.srow[e + 1]
            out = ti.math.ivec4(r0, r0 + 1, r1, r1 + 1)
        return out

    @ti.func
    def _x_of(self, lane: ti.i32, p: ti.i32, t: ti.f64) -> ti.f64:
        return self.px0[lane, p] + self.pvel[lane, p] * t

    @ti.func
    def _xi(self, lane: ti.i32, ch: ti.i32, t: ti.f64) -> ti.math.vec2:
        """(element length, xi) of channel ch's contact point."""
        x = self._x_of(lane, ch // NCH, t)
        e = self.elem[lane, ch]
        h = self.xs[e + 1] - self.xs[e]
        return ti.math.vec2(h, (x - self.xs[e]) / h)

    @ti.func
    def _shape(self, lane: ti.i32, ch: ti.i32, t: ti.f64) -> ti.math.vec4:
        """Hermite N at channel ch's contact point, zero on fixed DOFs."""
        hx = self._xi(lane, ch, t)
        h, xi = hx[0], hx[1]
        nvec = ti.math.vec4(1.0 - 3.0 * xi**2 + 2.0 * xi**3, h * (xi - 2.0 * xi**2 + xi**3),
                            3.0 * xi**2 - 2.0 * xi**3, h * (-(xi**2) + xi**3))
        dofs = self._elem_dofs(self.elem[lane, ch])
        for k in ti.static(range(4)):
            if self.fixed[dofs[k] + self.pad] == 1:
                nvec[k] = 0.0
        return nvec

    @ti.func
    def _static_height(self, lane: ti.i32, ch: ti.i32, t: ti.f64) -> ti.f64:
        hx = self._xi(lane, ch, t)
        h, xi = hx[0], hx[1]
        e = self.elem[lane, ch]
        height = ((1.0 - 3.0 * xi**2 + 2.0 * xi**3) * self.v0[e]
                  + h * (xi - 2.0 * xi**2 + xi**3) * self.th0[e]
                  + (3.0 * xi**2 - 2.0 * xi**3) * self.v0[e + 1]
                  + h * (-(xi**2) + xi**3) * self.th0[e + 1])
        if ti.static(self.deviated):  # the lane's height deviation (irregularity)
            height += ((1.0 - 3.0 * xi**2 + 2.0 * xi**3) * self.dv[lane, e]
                       + h * (xi - 2.0 * xi**2 + xi**3) * self.dth[lane, e]
                       + (3.0 * xi**2 - 2.0 * xi**3) * self.dv[lane, e + 1]
                       + h * (-(xi**2) + xi**3) * self.dth[lane, e + 1])
        return height

    @ti.func
    def _wire_height(self, lane: ti.i32, ch: ti.i32, t: ti.f64, vec: ti.template()) -> ti.f64:
        """Absolute CW height under channel ch: static shape plus the displacement ``vec``."""
        nv = self._shape(lane, ch, t)
        dofs = self._elem_dofs(self.elem[lane, ch])
        wire = self._static_height(lane, ch, t)
        for kk in ti.static(range(4)):
            wire += nv[kk] * vec[lane, dofs[kk] + self.pad]
        return wire

    @ti.func
    def _update_channels(self, lane: ti.i32, p: ti.i32, t: ti.f64):
        """Sections under pantograph p at time t (channel c: the one with index % 2 == c)."""
        x = self._x_of(lane, p, t)
        while self.first[lane, p] < self.nsec - 1 and x > self.sec_x[self.first[lane, p]][1]:
            self.first[lane, p] += 1
        f = self.first[lane, p]
        for c in ti.static(range(NCH)):
            ch = p * NCH + c
            s = f
            if f % NCH != c:
                s = f + 1
            on = 0
            if s < self.nsec:
                if x >= self.sec_x[s][0] and x <= self.sec_x[s][1]:
                    on = 1
            if on == 1:
                if self.csec[lane, ch] != s:
                    self.csec[lane, ch] = s
                    self.elem[lane, ch] = self.sec_st[s][0]
                last = self.sec_st[s][1] - 2
                while self.elem[lane, ch] < last and self.xs[self.elem[lane, ch] + 1] <= x:
                    self.elem[lane, ch] += 1
            else:
                self.csec[lane, ch] = -1
                self.contact[lane, ch] = 0

    @ti.func
    def _contact_column(self, lane: ti.i32, ch: ti.i32, t1: ti.f64):
        """z = D0^-1 N for channel ch on a window around the contact element."""
        nv = self._shape(lane, ch, t1)
        dofs = self._elem_dofs(self.elem[lane, ch])
        r0 = dofs[0]
        lo = ti.max(0, ti.min(r0 - self.half_width, self.n - self.wlen))
        hi = lo + self.wlen
        for i in range(lo - self.pad, hi + self.pad):
            if i + self.pad >= 0 and i + self.pad < self.n + 2 * self.pad:
                self.wy[lane, i + self.pad] = 0.0
        for k in ti.static(range(4)):
            self.wy[lane, dofs[k] + self.pad] = nv[k]
        # D0 is block diagonal: outside the section the column is exactly zero
        s = self.csec[lane, ch]
        g0, g1 = ti.max(lo + self.pad, self._row0(s)), ti.min(hi + self.pad, self._row1(s))
        sh = self._shift(s)
        if ti.static(self.stitched):
            self._sweep_runs(self.fwd, self.fwd, self.wy, lane, s, r0 + self.pad, g1, 1)
            self._sweep_runs(self.fwd, self.bwd, self.wy, lane, s, g0, g1, -1)
        else:
            banded.forward(self.fwd, self.wy, lane, r0 + self.pad, g1, sh, self.hb, self.bounded)
            banded.backward(self.fwd, self.bwd, self.wy, lane, g0, g1, sh, self.hb, self.bounded)
        for i in range(lo, hi):
            self.cwin[lane, ch, i - lo] = self.wy[lane, i + self.pad]
        self.clo[lane, ch] = lo
        self.chi[lane, ch] = hi

    @ti.func
    def _contact_columns(self, lane: ti.i32):
        """The contact column of every pantograph channel on a wire this step (they depend on
        the positions only, so the second thread computes them while the first solves the
        interfaces)."""
        t1 = (self.status[lane, Status.STEP] + 1) * self.prm[Setting.DT]
        for p in range(self.np_):
            for c in ti.static(range(NCH)):
                if self.csec[lane, p * NCH + c] >= 0 and self.lprm[lane, CONTACT_STIFFNESS] > 0.0:
                    self._contact_column(lane, p * NCH + c, t1)

    @ti.kernel
    def _locate_kernel(self):
        for lane in range(self.lanes):
            t = self.status[lane, Status.STEP] * self.prm[Setting.DT]
            for p in range(self.np_):
                self.first[lane, p] = 0
                for c in ti.static(range(NCH)):
                    self.csec[lane, p * NCH + c] = -1
                    self.elem[lane, p * NCH + c] = 0
                contact0 = self.contact[lane, p * NCH]
                contact1 = self.contact[lane, p * NCH + 1]
                self._update_channels(lane, p, t)
                # the stored contact flags stand where the channel is on a wire
                if self.csec[lane, p * NCH] >= 0:
                    self.contact[lane, p * NCH] = contact0
                if self.csec[lane, p * NCH + 1] >= 0:
                    self.contact[lane, p * NCH + 1] = contact1
            for s in range(self.nsec):
                if self.restored[lane] == 0 and (self.iprm[Switch.SCHEDULE] == 0 or self.sec_always[s] == 1
                                                 or self._near(lane, s, t) == 1):
                    self.active[lane, s] = 1
                    self.fresh[lane, s] = 0

    def _locate_all(self) -> None:
        self._locate_kernel()
