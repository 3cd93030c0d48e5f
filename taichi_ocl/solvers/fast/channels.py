"""Where every pantograph touches which contact wire (its channels), the Hermite shape there, the
wire height, and the contact columns."""


from ... import banded
from ..._taichi import ti
from ...kinds import Setting, Status
from .layout import CONTACT_STIFFNESS, NCH
from .step import LOCATE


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
        return self._xi_in(lane, ch // NCH, self.elem[lane, ch], t)

    @ti.func
    def _xi_in(self, lane: ti.i32, p: ti.i32, e: ti.i32, t: ti.f64) -> ti.math.vec2:
        """(element length, xi) of pantograph p's contact point in element e."""
        x = self._x_of(lane, p, t)
        h = self.xs[e + 1] - self.xs[e]
        return ti.math.vec2(h, (x - self.xs[e]) / h)

    @ti.func
    def _shape(self, lane: ti.i32, ch: ti.i32, t: ti.f64) -> ti.math.vec4:
        """Hermite N at channel ch's contact point, zero on fixed DOFs."""
        return self._shape_in(lane, ch // NCH, self.elem[lane, ch], t)

    @ti.func
    def _shape_in(self, lane: ti.i32, p: ti.i32, e: ti.i32, t: ti.f64) -> ti.math.vec4:
        """Hermite N at pantograph p's contact point in element e, zero on fixed DOFs."""
        hx = self._xi_in(lane, p, e, t)
        h, xi = hx[0], hx[1]
        nvec = ti.math.vec4(1.0 - 3.0 * xi**2 + 2.0 * xi**3, h * (xi - 2.0 * xi**2 + xi**3),
                            3.0 * xi**2 - 2.0 * xi**3, h * (-(xi**2) + xi**3))
        dofs = self._elem_dofs(e)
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
    def _channels_at(self, lane: ti.i32, p: ti.i32, t: ti.f64) -> ti.types.vector(1 + 2 * NCH, ti.i32):
        """Where pantograph p is at time t, from its channels' state now (a pure function:
        ``_update_channels`` stores it, ``_columns`` looks a step ahead with it): its first
        section, then per channel c (the one with index % 2 == c) the section (-1: not on a
        wire) and the element."""
        x = self._x_of(lane, p, t)
        f = self.first[lane, p]
        while f < self.nsec - 1 and x > self.sec_x[f][1]:
            f += 1
        out = ti.Vector([f] + [-1, 0] * NCH, dt=ti.i32)
        for c in ti.static(range(NCH)):
            ch = p * NCH + c
            s = f
            if f % NCH != c:
                s = f + 1
            on = 0
            if s < self.nsec:
                if x >= self.sec_x[s][0] and x <= self.sec_x[s][1]:
                    on = 1
            e = self.elem[lane, ch]
            if on == 1:
                if self.csec[lane, ch] != s:
                    e = self.sec_st[s][0]
                last = self.sec_st[s][1] - 2
                while e < last and self.xs[e + 1] <= x:
                    e += 1
                out[1 + 2 * c] = s
            out[2 + 2 * c] = e
        return out

    @ti.func
    def _update_channels(self, lane: ti.i32, p: ti.i32, t: ti.f64):
        """Sections under pantograph p at time t (channel c: the one with index % 2 == c)."""
        at = self._channels_at(lane, p, t)
        self.first[lane, p] = at[0]
        for c in ti.static(range(NCH)):
            ch = p * NCH + c
            self.csec[lane, ch] = at[1 + 2 * c]
            self.elem[lane, ch] = at[2 + 2 * c]
            if at[1 + 2 * c] < 0:
                self.contact[lane, ch] = 0

    @ti.func
    def _column_slot(self, lane: ti.i32, ch: ti.i32) -> ti.i32:
        """Where channel ch's contact column of this step is stored (``cwin``, ``clo``,
        ``chi``): the columns of even and odd steps alternate, so that the next step's are
        computed while this step's are in use (``_columns``)."""
        return ch + ti.static(self.np_ * NCH) * (self.status[lane, Status.STEP] & 1)

    @ti.func
    def _contact_column(self, lane: ti.i32, p: ti.i32, s: ti.i32, e: ti.i32, t1: ti.f64,
                        slot: ti.i32):
        """z = D0^-1 N for pantograph p's contact point at t1 in element e of section s, on a
        window around the element, stored in column ``slot``."""
        nv = self._shape_in(lane, p, e, t1)
        dofs = self._elem_dofs(e)
        r0 = dofs[0]
        lo = ti.max(0, ti.min(r0 - self.half_width, self.n - self.wlen))
        hi = lo + self.wlen
        for i in range(lo - self.pad, hi + self.pad):
            if i + self.pad >= 0 and i + self.pad < self.n + 2 * self.pad:
                self.wy[lane, i + self.pad] = 0.0
        for k in ti.static(range(4)):
            self.wy[lane, dofs[k] + self.pad] = nv[k]
        # D0 is block diagonal: outside the section the column is exactly zero
        g0, g1 = ti.max(lo + self.pad, self._row0(s)), ti.min(hi + self.pad, self._row1(s))
        sh = self._shift(s)
        if ti.static(self.stitched):
            self._sweep_runs(self.fwd, self.fwd, self.wy, lane, s, r0 + self.pad, g1, 1,
                             banded.UNIT)
            self._sweep_runs(self.fwd, self.fwd, self.wy, lane, s, g0, g1, -1, banded.AFTER)
        else:
            banded.forward(self.fwd, self.wy, lane, r0 + self.pad, g1, sh, self.hb, self.bounded)
            banded.backward(self.bwd, self.wy, lane, g0, g1, sh, self.hb, self.bounded)
        for i in range(lo, hi):
            self.cwin[lane, slot, i - lo] = self.wy[lane, i + self.pad]
        self.clo[lane, slot] = lo
        self.chi[lane, slot] = hi

    @ti.func
    def _columns(self, lane: ti.i32, ahead: ti.i32):
        """The contact columns of every pantograph channel on a wire in this step (``ahead`` 0;
        only if they were not computed a step ahead: the first step after a state is loaded)
        or in the next one (1), at the channels its prologue will find (``_channels_at``; at
        this step's, they are the channels' stored state), into the slots of the step's parity.
        They depend on the positions only: the second thread computes the next step's while
        the first solves this step's constraints, and the columns are the same bit for bit,
        whenever computed."""
        step = self.status[lane, Status.STEP] + ahead
        if ahead == 1 or self.cstep[lane, step & 1] != step:
            t1 = (step + 1) * self.prm[Setting.DT]
            for p in range(self.np_):
                at = self._channels_at(lane, p, t1)
                for c in range(NCH):  # (a loop: one copy of the column's sweeps)
                    if at[1 + 2 * c] >= 0 and self.lprm[lane, CONTACT_STIFFNESS] > 0.0:
                        slot = p * NCH + c + ti.static(self.np_ * NCH) * (step & 1)
                        self._contact_column(lane, p, at[1 + 2 * c], at[2 + 2 * c], t1, slot)
            self.cstep[lane, step & 1] = step

    def _locate_all(self) -> None:
        """Every lane's channels found afresh where its state is (after a state is loaded;
        a job of the step kernel: ``Stepping._prologue``)."""
        self._job(LOCATE)
