"""Which tension sections are stepped: reach, service, freezes, the rows of an entering section
(its front) and the cut of each twisted factor."""


from ..._taichi import ti
from ...kinds import LaneSetting, Setting
from .layout import ACTIVATION_MARGIN, CONTACT_STIFFNESS, CUT_STEP, NCH, REACH_MARGIN


class Scheduling:
    """Part of ``TaichiSolver`` (``solver``): which tension sections are stepped: reach, service,
    freezes, the rows of an entering section (its front) and the cut of each twisted factor."""

    @ti.func
    def _near(self, lane: ti.i32, s: ti.i32, t: ti.f64) -> ti.i32:
        """1 if a pantograph is on section s or within ACTIVATION_MARGIN of it at time t."""
        near = 0
        for p in range(self.np_):
            x = self._x_of(lane, p, t)
            if x >= self.sec_x[s][0] - ACTIVATION_MARGIN and x <= self.sec_x[s][1] + ACTIVATION_MARGIN:
                near = 1
        return near

    @ti.func
    def _reachable(self, lane: ti.i32, s: ti.i32, t: ti.f64) -> ti.i32:
        """1 if a pantograph head on section s is within REACH_MARGIN of (or above) its contact
        wire's static height at time t (or the contact is bilateral): it may touch the wire."""
        out = 0
        for p in range(self.np_):
            head = self.head_base[lane, p] + self.q[lane, p][0]
            for c in ti.static(range(NCH)):
                ch = p * NCH + c
                if self.csec[lane, ch] == s and self.lprm[lane, CONTACT_STIFFNESS] > 0.0:
                    if self.liprm[lane, LaneSetting.BILATERAL] == 1 \
                            or head + REACH_MARGIN >= self._static_height(lane, ch, t):
                        out = 1
        return out

    @ti.func
    def _row0(self, s: ti.i32) -> ti.i32:
        """First padded row of section s (a compile-time constant for a one-section line, which
        lets LLVM optimise the passes as it did before sections existed: measured 1.5x)."""
        r = self.pad
        if ti.static(self.nsec > 1):
            r = self.sec_r[s][0] + self.pad
        return r

    @ti.func
    def _shift(self, s: ti.i32) -> ti.i32:
        """Matrix row of state row i of section s is i + shift (``banded.pack_sections``)."""
        sh = 0
        if ti.static(self.nsec > 1):
            sh = self.mshift[s]
        return sh

    @ti.func
    def _row1(self, s: ti.i32) -> ti.i32:
        r = self.pad + self.n
        if ti.static(self.nsec > 1):
            r = self.sec_r[s][1] + self.pad
        return r

    @ti.func
    def _behind(self, lane: ti.i32, s: ti.i32, t: ti.f64) -> ti.i32:
        """1 if every pantograph is more than freeze_behind_m past the end of section s."""
        behind = 1
        for p in range(self.np_):
            if self._x_of(lane, p, t) <= self.sec_x[s][1] + self.prm[Setting.FREEZE_BEHIND]:
                behind = 0
        return behind

    @ti.func
    def _out_of_service(self, lane: ti.i32, s: ti.i32, t: ti.f64) -> ti.i32:
        """1 if every pantograph is past the end of section s's service and none can reach its
        wire (it rises to its anchor from there: the leaving wire of an overlap)."""
        out = 1
        for p in range(self.np_):
            if self._x_of(lane, p, t) <= self.sec_service_end[s]:
                out = 0
        if out == 1 and self._reachable(lane, s, t) == 1:
            out = 0
        return out

    @ti.func
    def _mid(self, lane: ti.i32, s: ti.i32) -> ti.i32:
        """First padded interface row of section s at the cut in use (where its halves meet)."""
        m = self.mid0 + self.pad
        if ti.static(self.nsec > 1):
            m = self.sec_m[s, self.cut[lane, s]] + self.pad
        return m

    @ti.func
    def _middle_row(self, s: ti.i32) -> ti.i32:
        """First padded interface row of section s's middle cut."""
        m = self.mid0 + self.pad
        if ti.static(self.nsec > 1):
            m = self.sec_m[s, 0] + self.pad
        return m

    @ti.func
    def _choose_cuts(self, lane: ti.i32):
        """Balance the two threads: the second sweeps the entering sections' rows besides the
        bottom parts of the others, so those are cut lower (the nearest of banded.CUTS)."""
        full, part = 0, 0
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                f = self.front[lane, s]
                if f > 0:
                    part += f - self._row0(s)
                else:
                    full += self._row1(s) - self._row0(s)
        k = 0
        if full > 0 and part > 0:  # the share above the cut: 1/2 + part / (2 full)
            share = 0.5 + 0.5 * ti.cast(part, ti.f64) / ti.cast(full, ti.f64)
            k = ti.min(ti.cast((share - 0.5) / CUT_STEP + 0.5, ti.i32), ti.static(len(self.cuts) - 1))
        for s in range(self.nsec):
            self.cut[lane, s] = k

    @ti.func
    def _front_rows(self, s: ti.i32, f: ti.i32) -> ti.i32:
        """The front to step an entering section s up to: f, or 0 (every row, the twisted step)
        once f reaches its interface."""
        out = f
        if f + self.hb > self._middle_row(s):
            out = 0
        return out
