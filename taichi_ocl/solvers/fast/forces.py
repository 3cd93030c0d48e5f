"""Point loads, pantograph loads and the one-way roof damper, and a pantograph's contact force."""


from ..._taichi import ti
from ...kinds import LoadKind
from .layout import NCH


class Forces:
    """Part of ``TaichiSolver`` (``solver``): point loads, pantograph loads and the one-way roof
    damper, and a pantograph's contact force."""

    @ti.func
    def _load_value(self, lane: ti.i32, i: ti.i32, t: ti.f64) -> ti.f64:
        par = self.l_par[lane, i]
        amp, freq, start, dur = par[0], par[1], par[2], par[3]
        kind = self.l_kind[i]
        val = 0.0
        tau = t - start
        if kind == LoadKind.GAUSSIAN:
            val = amp * ti.exp(-0.5 * (tau / dur) ** 2)
        elif tau >= 0.0:
            if kind == LoadKind.STEP:
                val = amp
            elif kind == LoadKind.SINE:
                val = amp * ti.sin(2.0 * ti.math.pi * freq * tau)
            elif kind == LoadKind.HALF_SINE:
                if tau <= dur:
                    val = amp * ti.sin(ti.math.pi * tau / dur)
            else:
                ramp = 1.0
                if tau < dur:
                    ramp = ti.sin(0.5 * ti.math.pi * tau / dur) ** 2
                val = amp * ramp * ti.sin(2.0 * ti.math.pi * freq * tau)
        return val

    @ti.func
    def _panto_load(self, lane: ti.i32, p: ti.i32, t: ti.f64) -> ti.math.vec3:
        f = self.pload[lane, p]
        nc = self.n
        for i in range(self.nl):
            d = self.l_dof[i]
            if nc + 3 * p <= d < nc + 3 * p + 3:
                f[d - nc - 3 * p] += self._load_value(lane, i, t)
        return f

    @ti.func
    def _roof(self, lane: ti.i32, p: ti.i32, down: ti.i32) -> ti.math.mat3:
        c = self.pc[lane, p]
        cl = self.c_up[lane, p]
        if down == 1:
            cl = self.c_down[lane, p]
        lo = self.low[lane, p]
        c[lo, lo] += cl
        return c

    @ti.func
    def _step_force(self, lane: ti.i32, p: ti.i32) -> ti.f64:
        total = 0.0
        for c in ti.static(range(NCH)):
            total += self.fc_ch[lane, p * NCH + c]
        return total
