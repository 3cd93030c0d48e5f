"""The fast path: the whole HHT-alpha time loop inside one Taichi kernel launch.

Per step (seed Eq. 15a), for the catenary unknowns ``a`` (accelerations at n+1):

``(D0 - sum_slack s_d w_d w_d^T + sum_contact sigma_p N_p N_p^T) a = r + sum rho_j u_j``

``D0 = M + (1 + alpha)(beta dt^2 K + gamma dt C)`` with every dropper taut and no
contact is factorised once (banded Cholesky). Slack droppers (vectors ``w_d``)
and contacting pantographs (Hermite vectors ``N_p``, pantograph DOFs condensed)
are low-rank corrections solved in capacitance (Woodbury) form. The columns
``D0^-1 u`` are local because D0's inverse decays fast: they are stored on a
window whose width is measured on D0 itself (``window_half_width``). Dropper
columns are computed once; a pantograph's column is recomputed each step.
The dropper / contact / one-way-damper states are iterated to consistency with
the step's solution. The history term uses ``g_{n+1} = (alpha g_n - M a) / (1 + alpha)``,
which is Eq. 15a itself.
"""


import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import taichi as ti

from . import banded
from .banded import BW, HB, PAD, W
from .elements import hermite_shape, hermite_shape_dx, hermite_shape_dxx
from .model import Model
from .pantograph import MAX_LEVELS
from .recording import sample_columns
from .reference import State, initial_state

MAX_ACTIVE = 96  #: slack droppers plus contacting pantographs handled in one step
WINDOW_TOL = 1e-18  #: relative size below which a column entry is dropped


def effective_matrix(model: Model) -> sp.csr_matrix:
    """D0: the catenary's HHT effective matrix, droppers taut, no contact."""
    h = model.hht
    return (model.mass + (1.0 + h.alpha) * (h.beta * h.dt**2 * model.stiffness
                                            + h.gamma * h.dt * model.damping)).tocsr()


def window_half_width(d0: sp.csr_matrix, probe_rows: list[int]) -> int:
    """Rows either side of a unit load beyond which ``D0^-1 e`` is below WINDOW_TOL."""
    lu = spla.splu(d0.tocsc())
    reach = 0
    for r in probe_rows:
        e = np.zeros(d0.shape[0])
        e[r] = 1.0
        z = np.abs(lu.solve(e))
        big = np.flatnonzero(z > WINDOW_TOL * z.max())
        reach = max(reach, r - big.min(), big.max() - r)
    return int(reach) + 8


class SampleLayout:
    """Column layout of the per-sample output buffer (see ``recording.sample_columns``)."""

    def __init__(self, model: Model):
        self.columns: dict[str, slice] = {}
        col = 0
        for name, width in sample_columns(model).items():
            self.columns[name] = slice(col, col + width)
            col += width
        self.width = max(col, 1)


@ti.data_oriented
class TaichiSolver:
    """Owns the Taichi fields of one model and advances it."""

    def __init__(self, model: Model, chunk_steps: int):
        self.key = structure_key(model, chunk_steps)
        self._allocate(model, chunk_steps)
        self.bind(model)

    def _allocate(self, model: Model, chunk_steps: int) -> None:
        """Fields sized for every model with the same structure key."""
        n, nd, npn = model.n_catenary, model.n_droppers, model.n_pantographs
        self.n, self.nd, self.np_ = n, nd, npn
        self.chunk_steps = chunk_steps
        self.layout = SampleLayout(model)
        self.col = {name: sl.start for name, sl in self.layout.columns.items()}
        self.half_width = self.key[-2]
        self.wlen = min(2 * self.half_width + 8, n)
        npad = n + 2 * PAD
        f64, i32 = ti.f64, ti.i32

        def vec(size):
            return ti.field(f64, shape=max(size, 1))

        def ivec(size):
            return ti.field(i32, shape=max(size, 1))

        # catenary matrices and factor, state and work vectors (padded)
        self.mband, self.kband, self.cband = vec(npad * BW), vec(npad * BW), vec(npad * BW)
        self.fwd, self.bwd = vec(npad * W), vec(npad * W)
        self.v, self.vd, self.a, self.g = vec(npad), vec(npad), vec(npad), vec(npad)
        self.vt, self.vdt, self.x, self.wy = vec(npad), vec(npad), vec(npad), vec(npad)
        self.fx = vec(npad)  # external catenary loads of the step (only load DOFs nonzero)
        self.fixed = ivec(npad)
        ns = model.stations.n
        self.xs, self.v0, self.th0 = vec(ns), vec(ns), vec(ns)
        # droppers and their stored columns (slots nd.. are the pantographs' contact columns)
        self.d_cw, self.d_mw, self.slack = ivec(nd), ivec(nd), ivec(nd)
        self.d_kd, self.d_cd, self.d_f0 = vec(nd), vec(nd), vec(nd)
        n_slots = max(nd + npn, 1)
        self.zwin = ti.field(f64, shape=(n_slots, self.wlen))
        self.zlo, self.zhi = ivec(n_slots), ivec(n_slots)
        # pantographs
        p1 = max(npn, 1)
        self.pm, self.pk, self.pc = (ti.Matrix.field(3, 3, f64, shape=p1) for _ in range(3))
        self.pload = ti.Vector.field(3, f64, shape=p1)
        self.q, self.qd, self.qa, self.qg, self.qt, self.qdt, self.ap = (
            ti.Vector.field(3, f64, shape=p1) for _ in range(7))
        self.c_up, self.c_down, self.head_base, self.offset = vec(npn), vec(npn), vec(npn), vec(npn)
        self.low, self.contact, self.down, self.elem = ivec(npn), ivec(npn), ivec(npn), ivec(npn)
        self.fc_now = vec(npn)
        # point loads
        self.nl = len(model.load_dof)
        self.l_dof, self.l_kind = ivec(self.nl), ivec(self.nl)
        self.l_par = ti.Vector.field(4, f64, shape=max(self.nl, 1))
        # active set scratch
        self.act = ivec(MAX_ACTIVE)
        self.cap = ti.field(f64, shape=(MAX_ACTIVE, MAX_ACTIVE + 1))
        self.rho, self.mu, self.sinv = vec(MAX_ACTIVE), vec(MAX_ACTIVE), vec(MAX_ACTIVE)
        # [step, error code, error step, max iterations, samples in buffer]
        self.status = ivec(5)
        # scalar parameters: alpha, dt, beta dt^2, gamma dt, beta, gamma, kc, speed, x_start,
        # strain distance; and bilateral, sample_every, max_iterations
        self.prm = vec(10)
        self.iprm = ivec(3)
        # output probes, recorded droppers, supports
        self.n_points, self.n_strain = len(model.probes), len(model.strain_probes)
        k = max(self.n_points + self.n_strain, 1)
        self.pr_dof = ti.Vector.field(4, i32, shape=k)
        self.pr_n, self.pr_nx, self.pr_nxx = (ti.Vector.field(4, f64, shape=k) for _ in range(3))
        self.n_rec_drop = len(model.recorded_droppers)
        self.rec_drop = ivec(self.n_rec_drop)
        self.n_sup = len(model.support_cw)
        self.sup = ivec(self.n_sup)
        self.samples = ti.field(f64, shape=(chunk_steps + 1, self.layout.width))
        self.fc_steps = ti.field(f64, shape=(chunk_steps + 1, p1))

    def bind(self, model: Model) -> None:
        """Load a model's data into the fields (the compiled kernels are reused)."""
        if structure_key(model, self.chunk_steps) != self.key:
            raise ValueError("model does not fit this solver's fields")
        self.model = model
        h = model.hht
        d0 = effective_matrix(model)
        self.mband.from_numpy(banded.full_band(model.mass))
        self.kband.from_numpy(banded.full_band(model.stiffness))
        self.cband.from_numpy(banded.full_band(model.damping))
        fwd, bwd = banded.cholesky_band(d0)
        self.fwd.from_numpy(fwd)
        self.bwd.from_numpy(bwd)
        fixed = np.zeros(self.n + 2 * PAD, dtype=np.int32)
        fixed[model.fixed + PAD] = 1
        self.fixed.from_numpy(fixed)
        self.xs.from_numpy(model.stations.x)
        self.v0.from_numpy(model.static.contact_v)
        self.th0.from_numpy(model.static.contact_theta)
        if self.nd:
            self.d_cw.from_numpy(model.dropper_cw.astype(np.int32))
            self.d_mw.from_numpy(model.dropper_mw.astype(np.int32))
            self.d_kd.from_numpy(model.dropper_kd)
            self.d_cd.from_numpy(model.dropper_cd)
            self.d_f0.from_numpy(model.dropper_f0)
            self._dropper_columns(d0)
        for i, p in enumerate(model.pantographs):
            self.pm[i] = p.mass.tolist()
            self.pk[i] = p.stiffness.tolist()
            self.pc[i] = p.damping.tolist()
            self.pload[i] = p.load.tolist()
            self.c_up[i], self.c_down[i] = p.roof_damping_up, p.roof_damping_down
            self.head_base[i], self.offset[i] = model.head_base[i], p.offset_m
            self.low[i] = p.lowest
        for i in range(self.nl):
            self.l_dof[i] = int(model.load_dof[i])
            self.l_kind[i] = int(model.load_kind[i])
            self.l_par[i] = model.load_params[i].tolist()
        self.prm.from_numpy(np.array([
            h.alpha, h.dt, h.beta * h.dt**2, h.gamma * h.dt, h.beta, h.gamma,
            model.contact_stiffness, model.speed, model.start_position, model.strain_distance]))
        self.iprm.from_numpy(np.array([1 if model.bilateral else 0, model.sample_every,
                                       model.max_iterations], dtype=np.int32))
        self._setup_probes()

    # ------------------------------------------------------------------ setup helpers

    def _dropper_columns(self, d0: sp.csr_matrix) -> None:
        m = self.model
        lu = spla.splu(d0.tocsc())
        nd, n, hw, wl = m.n_droppers, self.n, self.half_width, self.wlen
        rhs = np.zeros((n, nd))
        rhs[m.dropper_mw, np.arange(nd)] = 1.0
        rhs[m.dropper_cw, np.arange(nd)] = -1.0
        z = lu.solve(rhs)
        win = np.zeros((nd + self.model.n_pantographs, wl))
        lo = np.zeros(nd + self.model.n_pantographs, dtype=np.int32)
        hi = np.zeros_like(lo)
        for d in range(nd):
            r0 = int(min(m.dropper_cw[d], m.dropper_mw[d]))
            lo[d] = max(0, min(r0 - hw, n - wl))
            hi[d] = lo[d] + wl
            win[d] = z[lo[d]:hi[d], d]
        self.zwin.from_numpy(win)
        self.zlo.from_numpy(lo)
        self.zhi.from_numpy(hi)

    def _setup_probes(self) -> None:
        m = self.model
        for i, p in enumerate(list(m.probes) + list(m.strain_probes)):
            self.pr_dof[i] = [int(d) for d in p.dofs()]
            self.pr_n[i] = hermite_shape(p.xi, p.h).tolist()
            self.pr_nx[i] = hermite_shape_dx(p.xi, p.h).tolist()
            self.pr_nxx[i] = hermite_shape_dxx(p.xi, p.h).tolist()
        for i, d in enumerate(m.recorded_droppers):
            self.rec_drop[i] = int(d)
        for i, d in enumerate(m.support_cw):
            self.sup[i] = int(d)

    # ------------------------------------------------------------------ state transfer

    def load_state(self, state: State) -> None:
        n, pad = self.n, PAD
        for field, vec in ((self.v, state.v), (self.vd, state.vd), (self.a, state.a),
                           (self.g, state.g)):
            buf = np.zeros(n + 2 * pad)
            buf[pad:pad + n] = vec[:n]
            field.from_numpy(buf)
        for p in range(self.np_):
            sl = slice(n + MAX_LEVELS * p, n + MAX_LEVELS * (p + 1))
            self.q[p] = state.v[sl].tolist()
            self.qd[p] = state.vd[sl].tolist()
            self.qa[p] = state.a[sl].tolist()
            self.qg[p] = state.g[sl].tolist()
            self.contact[p] = int(state.flags.contact[p])
            self.down[p] = int(state.flags.damper_down[p])
        if self.nd:
            self.slack.from_numpy(state.flags.slack.astype(np.int32))
        self.status.from_numpy(np.array([state.step, 0, -1, 0, 0], dtype=np.int32))
        self._locate_all()

    def state(self) -> State:
        """Copy the current state back to numpy (for checks and checkpoints)."""
        from .reference import Flags
        n = self.n
        sl = slice(PAD, PAD + n)
        q = self.q.to_numpy()[: self.np_].ravel()
        qd = self.qd.to_numpy()[: self.np_].ravel()
        qa = self.qa.to_numpy()[: self.np_].ravel()
        qg = self.qg.to_numpy()[: self.np_].ravel()
        flags = Flags(self.slack.to_numpy()[: self.nd].astype(bool),
                      self.contact.to_numpy()[: self.np_].astype(bool),
                      self.down.to_numpy()[: self.np_].astype(bool))
        return State(int(self.status[0]), np.concatenate([self.v.to_numpy()[sl], q]),
                     np.concatenate([self.vd.to_numpy()[sl], qd]),
                     np.concatenate([self.a.to_numpy()[sl], qa]),
                     np.concatenate([self.g.to_numpy()[sl], qg]), flags)

    # ------------------------------------------------------------------ kernel helpers

    @ti.func
    def _zget(self, slot: ti.i32, row: ti.i32) -> ti.f64:
        val = 0.0
        if row >= self.zlo[slot] and row < self.zhi[slot]:
            val = self.zwin[slot, row - self.zlo[slot]]
        return val

    @ti.func
    def _elem_dofs(self, e: ti.i32) -> ti.math.ivec4:
        return ti.math.ivec4(4 * e, 4 * e + 1, 4 * e + 4, 4 * e + 5)

    @ti.func
    def _shape(self, p: ti.i32, t: ti.f64) -> ti.math.vec4:
        """Hermite N at the contact point of pantograph p, zero on fixed DOFs."""
        x = self.prm[8] + self.prm[7] * t - self.offset[p]
        e = self.elem[p]
        h = self.xs[e + 1] - self.xs[e]
        xi = (x - self.xs[e]) / h
        nvec = ti.math.vec4(1.0 - 3.0 * xi**2 + 2.0 * xi**3, h * (xi - 2.0 * xi**2 + xi**3),
                            3.0 * xi**2 - 2.0 * xi**3, h * (-(xi**2) + xi**3))
        dofs = self._elem_dofs(e)
        for k in ti.static(range(4)):
            if self.fixed[dofs[k] + PAD] == 1:
                nvec[k] = 0.0
        return nvec

    @ti.func
    def _static_height(self, p: ti.i32, t: ti.f64) -> ti.f64:
        x = self.prm[8] + self.prm[7] * t - self.offset[p]
        e = self.elem[p]
        h = self.xs[e + 1] - self.xs[e]
        xi = (x - self.xs[e]) / h
        return ((1.0 - 3.0 * xi**2 + 2.0 * xi**3) * self.v0[e]
                + h * (xi - 2.0 * xi**2 + xi**3) * self.th0[e]
                + (3.0 * xi**2 - 2.0 * xi**3) * self.v0[e + 1]
                + h * (-(xi**2) + xi**3) * self.th0[e + 1])

    @ti.func
    def _on_line(self, p: ti.i32, t: ti.f64) -> ti.i32:
        x = self.prm[8] + self.prm[7] * t - self.offset[p]
        return 1 if (x >= self.xs[0] and x <= self.xs[self.xs.shape[0] - 1]) else 0

    @ti.func
    def _advance_element(self, p: ti.i32, t: ti.f64):
        x = self.prm[8] + self.prm[7] * t - self.offset[p]
        last = self.xs.shape[0] - 2
        while self.elem[p] < last and self.xs[self.elem[p] + 1] <= x:
            self.elem[p] += 1

    @ti.func
    def _load_value(self, i: ti.i32, t: ti.f64) -> ti.f64:
        par = self.l_par[i]
        amp, freq, start, dur = par[0], par[1], par[2], par[3]
        kind = self.l_kind[i]
        val = 0.0
        tau = t - start
        if kind == 2:
            val = amp * ti.exp(-0.5 * (tau / dur) ** 2)
        elif tau >= 0.0:
            if kind == 0:
                val = amp
            elif kind == 1:
                val = amp * ti.sin(2.0 * ti.math.pi * freq * tau)
            elif kind == 3:
                if tau <= dur:
                    val = amp * ti.sin(ti.math.pi * tau / dur)
            else:
                ramp = 1.0
                if tau < dur:
                    ramp = ti.sin(0.5 * ti.math.pi * tau / dur) ** 2
                val = amp * ramp * ti.sin(2.0 * ti.math.pi * freq * tau)
        return val

    @ti.func
    def _panto_load(self, p: ti.i32, t: ti.f64) -> ti.math.vec3:
        f = self.pload[p]
        nc = self.n
        for i in range(self.nl):
            d = self.l_dof[i]
            if nc + 3 * p <= d < nc + 3 * p + 3:
                f[d - nc - 3 * p] += self._load_value(i, t)
        return f

    @ti.func
    def _roof(self, p: ti.i32, down: ti.i32) -> ti.math.mat3:
        c = self.pc[p]
        cl = self.c_up[p]
        if down == 1:
            cl = self.c_down[p]
        lo = self.low[p]
        c[lo, lo] += cl
        return c

    @ti.func
    def _u_dot_x(self, slot: ti.i32, t1: ti.f64) -> ti.f64:
        """u_slot^T x for the solution vector x."""
        s = 0.0
        if slot < self.nd:
            s = self.x[self.d_mw[slot] + PAD] - self.x[self.d_cw[slot] + PAD]
        else:
            p = slot - self.nd
            nv = self._shape(p, t1)
            dofs = self._elem_dofs(self.elem[p])
            for k in ti.static(range(4)):
                s += nv[k] * self.x[dofs[k] + PAD]
        return s

    @ti.func
    def _u_dot_z(self, slot_i: ti.i32, slot_j: ti.i32, t1: ti.f64) -> ti.f64:
        """u_i^T z_j for the stored column j."""
        s = 0.0
        if slot_i < self.nd:
            s = self._zget(slot_j, self.d_mw[slot_i]) - self._zget(slot_j, self.d_cw[slot_i])
        else:
            p = slot_i - self.nd
            nv = self._shape(p, t1)
            dofs = self._elem_dofs(self.elem[p])
            for k in ti.static(range(4)):
                s += nv[k] * self._zget(slot_j, dofs[k])
        return s

    @ti.func
    def _a_at(self, row: ti.i32, k: ti.i32) -> ti.f64:
        """Catenary acceleration at a row for the current active set of size k."""
        s = self.x[row + PAD]
        for j in range(k):
            s += self.mu[j] * self._zget(self.act[j], row)
        return s

    @ti.func
    def _contact_column(self, p: ti.i32, t1: ti.f64):
        """z_p = D0^-1 N_p on a window around the contact element."""
        slot = self.nd + p
        nv = self._shape(p, t1)
        dofs = self._elem_dofs(self.elem[p])
        r0 = dofs[0]
        lo = ti.max(0, ti.min(r0 - self.half_width, self.n - self.wlen))
        hi = lo + self.wlen
        for i in range(lo - PAD, hi + PAD):
            if i + PAD >= 0 and i + PAD < self.n + 2 * PAD:
                self.wy[i + PAD] = 0.0
        for k in ti.static(range(4)):
            self.wy[dofs[k] + PAD] = nv[k]
        banded.forward(self.fwd, self.wy, r0 + PAD, hi + PAD)
        banded.backward(self.fwd, self.bwd, self.wy, lo + PAD, hi + PAD)
        for i in range(lo, hi):
            self.zwin[slot, i - lo] = self.wy[i + PAD]
        self.zlo[slot] = lo
        self.zhi[slot] = hi

    @ti.func
    def _solve_capacitance(self, k: ti.i32):
        """Gaussian elimination with partial pivoting on cap[:k, :k+1]; solution in mu."""
        for c in range(k):
            piv = c
            for r in range(c + 1, k):
                if ti.abs(self.cap[r, c]) > ti.abs(self.cap[piv, c]):
                    piv = r
            if piv != c:
                for j in range(c, k + 1):
                    tmp = self.cap[c, j]
                    self.cap[c, j] = self.cap[piv, j]
                    self.cap[piv, j] = tmp
            for r in range(c + 1, k):
                fct = self.cap[r, c] / self.cap[c, c]
                for j in range(c, k + 1):
                    self.cap[r, j] -= fct * self.cap[c, j]
        for rr in range(k):
            r = k - 1 - rr
            s = self.cap[r, k]
            for j in range(r + 1, k):
                s -= self.cap[r, j] * self.mu[j]
            self.mu[r] = s / self.cap[r, r]

    @ti.func
    def _locate(self, t: ti.f64):
        for p in range(self.np_):
            self._advance_element(p, t)

    @ti.kernel
    def _locate_kernel(self, t: ti.f64):
        ti.loop_config(serialize=True)
        for _ in range(1):
            self._locate(t)

    def _locate_all(self) -> None:
        for p in range(self.np_):
            self.elem[p] = 0
        self._locate_kernel(float(self.status[0]) * self.prm[1])

    # ------------------------------------------------------------------ the step

    @ti.func
    def _step(self):
        n = self.n
        alpha, dt, bb, gg = self.prm[0], self.prm[1], self.prm[2], self.prm[3]
        step = self.status[0]
        t1 = (step + 1) * dt
        # one pass: predictors (HB rows ahead), base right-hand side
        # r = alpha g - (1 + alpha)(K vt + C vdt - f_ext), and the forward sweep
        for i in range(self.nl):
            d = self.l_dof[i]
            if d < n:
                self.fx[d + PAD] += (1.0 + alpha) * self._load_value(i, t1)
        c_v = dt * dt * (0.5 - self.prm[4])
        c_a = dt * (1.0 - self.prm[5])
        # register windows over rows i-HB..i+HB of the predictors, and the last forward results
        wv = ti.Vector.zero(ti.f64, BW)
        wd = ti.Vector.zero(ti.f64, BW)
        for k in ti.static(range(HB)):
            i = PAD + k
            self.vt[i] = self.v[i] + dt * self.vd[i] + c_v * self.a[i]
            self.vdt[i] = self.vd[i] + c_a * self.a[i]
            wv[HB + 1 + k] = self.vt[i]
            wd[HB + 1 + k] = self.vdt[i]
        y1, y2, y3, y4, y5 = 0.0, 0.0, 0.0, 0.0, 0.0
        for i in range(PAD, PAD + n):
            j = i + HB
            pv, pd = 0.0, 0.0
            if j < PAD + n:
                pv = self.v[j] + dt * self.vd[j] + c_v * self.a[j]
                pd = self.vd[j] + c_a * self.a[j]
                self.vt[j] = pv
                self.vdt[j] = pd
            banded.shift_in(wv, pv)
            banded.shift_in(wd, pd)
            r = alpha * self.g[i] + self.fx[i] - (1.0 + alpha) * (
                banded.window_row(self.kband, i, wv) + banded.window_row(self.cband, i, wd))
            o = i * W
            p = (self.fwd[o + 2] * y2 + self.fwd[o + 3] * y3) \
                + (self.fwd[o + 4] * y4 + self.fwd[o + 5] * y5)
            yi = (r * self.fwd[o] - p) - self.fwd[o + 1] * y1
            self.x[i] = yi
            y5, y4, y3, y2, y1 = y4, y3, y2, y1, yi
        for i in range(self.nl):
            d = self.l_dof[i]
            if d < n:
                self.fx[d + PAD] = 0.0
        banded.backward(self.fwd, self.bwd, self.x, PAD, PAD + n)
        # pantograph predictors and contact columns
        for p in range(self.np_):
            self.qt[p] = self.q[p] + dt * self.qd[p] + dt * dt * (0.5 - self.prm[4]) * self.qa[p]
            self.qdt[p] = self.qd[p] + dt * (1.0 - self.prm[5]) * self.qa[p]
            self._advance_element(p, t1)
            if self._on_line(p, t1) == 1 and self.prm[6] > 0.0:
                self._contact_column(p, t1)
        kappa = (1.0 + alpha) * self.prm[6] * bb
        # active-set iteration
        it = 0
        k = 0
        converged = 0
        while converged == 0 and it < self.iprm[2]:
            it += 1
            # pantograph condensation for the current contact / damper states
            k = 0
            for d in range(self.nd):
                if self.slack[d] == 1 and k < MAX_ACTIVE:
                    self.act[k] = d
                    sd = (1.0 + alpha) * (self.d_kd[d] * bb + self.d_cd[d] * gg)
                    self.sinv[k] = -1.0 / sd
                    fl = self.d_f0[d] + self.d_kd[d] * (
                        self.vt[self.d_mw[d] + PAD] - self.vt[self.d_cw[d] + PAD]) \
                        + self.d_cd[d] * (self.vdt[self.d_mw[d] + PAD] - self.vdt[self.d_cw[d] + PAD])
                    self.rho[k] = (1.0 + alpha) * fl
                    k += 1
                elif self.slack[d] == 1:
                    self.status[1] = 1
            for p in range(self.np_):
                cmat = self._roof(p, self.down[p])
                dp = self.pm[p] + (1.0 + alpha) * (bb * self.pk[p] + gg * cmat)
                rp = alpha * self.qg[p] - (1.0 + alpha) * (self.pk[p] @ self.qt[p] + cmat @ self.qdt[p]
                                                           - self._panto_load(p, t1))
                delta_t = 0.0
                if self.contact[p] == 1:
                    nv = self._shape(p, t1)
                    dofs = self._elem_dofs(self.elem[p])
                    wire = self._static_height(p, t1)
                    for kk in ti.static(range(4)):
                        wire += nv[kk] * self.vt[dofs[kk] + PAD]
                    delta_t = self.head_base[p] + self.qt[p][0] - wire
                    dp[0, 0] += kappa
                    rp[0] -= (1.0 + alpha) * self.prm[6] * delta_t
                dinv = dp.inverse()
                up = dinv @ rp
                self.ap[p] = up
                if self.contact[p] == 1 and k < MAX_ACTIVE:
                    h0 = dinv[0, 0]
                    self.act[k] = self.nd + p
                    self.sinv[k] = 1.0 / (kappa * (1.0 - kappa * h0))
                    self.rho[k] = (1.0 + alpha) * self.prm[6] * delta_t + kappa * up[0]
                    # the coupling term kappa (N^T a) dinv[:, 0] is added after the solve
                    k += 1
            # capacitance system: (S^-1 + U^T Z) c = U^T x + U^T Z rho ; mu = rho - c
            for i in range(k):
                si = self.act[i]
                y = self._u_dot_x(si, t1)
                for j in range(k):
                    uz = self._u_dot_z(si, self.act[j], t1)
                    self.cap[i, j] = uz
                    y += uz * self.rho[j]
                self.cap[i, i] += self.sinv[i]
                self.cap[i, k] = y
            self._solve_capacitance(k)
            for j in range(k):
                self.mu[j] = self.rho[j] - self.mu[j]
            # new states at the candidate solution
            changed = 0
            for d in range(self.nd):
                cw, mw = self.d_cw[d], self.d_mw[d]
                acw, amw = self._a_at(cw, k), self._a_at(mw, k)
                stretch = (self.vt[mw + PAD] + bb * amw) - (self.vt[cw + PAD] + bb * acw)
                rate = (self.vdt[mw + PAD] + gg * amw) - (self.vdt[cw + PAD] + gg * acw)
                fl = self.d_f0[d] + self.d_kd[d] * stretch + self.d_cd[d] * rate
                new = 1 if fl < 0.0 else 0
                if new != self.slack[d]:
                    changed = 1
                    self.slack[d] = new
            for p in range(self.np_):
                nv = self._shape(p, t1)
                dofs = self._elem_dofs(self.elem[p])
                na = 0.0
                wire = self._static_height(p, t1)
                for kk in ti.static(range(4)):
                    ar = self._a_at(dofs[kk], k)
                    na += nv[kk] * ar
                    wire += nv[kk] * (self.vt[dofs[kk] + PAD] + bb * ar)
                if self.contact[p] == 1:
                    cmat = self._roof(p, self.down[p])
                    dp = self.pm[p] + (1.0 + alpha) * (bb * self.pk[p] + gg * cmat)
                    dp[0, 0] += kappa
                    col = dp.inverse()
                    for lv in ti.static(range(3)):
                        self.ap[p][lv] += kappa * na * col[lv, 0]
                head = self.head_base[p] + self.qt[p][0] + bb * self.ap[p][0]
                pen = head - wire
                new_c = 0
                if self._on_line(p, t1) == 1 and self.prm[6] > 0.0 and (self.iprm[0] == 1
                                                                   or pen > 0.0):
                    new_c = 1
                lo = self.low[p]
                new_d = 1 if (self.qdt[p][lo] + gg * self.ap[p][lo]) < 0.0 else 0
                if new_c != self.contact[p] or new_d != self.down[p]:
                    changed = 1
                    self.contact[p] = new_c
                    self.down[p] = new_d
                self.fc_now[p] = 0.0
                if new_c == 1:
                    self.fc_now[p] = self.prm[6] * pen
            if changed == 0:
                converged = 1
        if converged == 0 and self.status[1] == 0:
            self.status[1] = 2
            self.status[2] = step + 1
        if it > self.status[3]:
            self.status[3] = it
        # final update: a = x + Z mu, then v, vd, g
        for j in range(k):
            slot = self.act[j]
            for r in range(self.zlo[slot], self.zhi[slot]):
                self.x[r + PAD] += self.mu[j] * self.zwin[slot, r - self.zlo[slot]]
        # one pass: a, v, vd, and the history term g = (alpha g - M a) / (1 + alpha) HB rows
        # behind, with the accelerations of rows j-HB..j+HB in a register window
        wa = ti.Vector.zero(ti.f64, BW)
        for i in range(PAD, PAD + n + HB):
            ai = 0.0
            if i < PAD + n:
                ai = self.x[i]
                self.a[i] = ai
                self.v[i] = self.vt[i] + bb * ai
                self.vd[i] = self.vdt[i] + gg * ai
            banded.shift_in(wa, ai)
            j = i - HB
            if j >= PAD:
                self.g[j] = (alpha * self.g[j] - banded.window_row(self.mband, j, wa)) \
                    / (1.0 + alpha)
        for p in range(self.np_):
            self.q[p] = self.qt[p] + bb * self.ap[p]
            self.qd[p] = self.qdt[p] + gg * self.ap[p]
            self.qa[p] = self.ap[p]
            self.qg[p] = (alpha * self.qg[p] - self.pm[p] @ self.ap[p]) / (1.0 + alpha)
        self.status[0] = step + 1
        return it

    @ti.func
    def _record(self, row: ti.i32, iterations: ti.i32):
        t = self.status[0] * self.prm[1]
        self.samples[row, ti.static(self.col["time"])] = t
        for p in range(self.np_):
            x = self.prm[8] + self.prm[7] * t - self.offset[p]
            self.samples[row, ti.static(self.col["position"]) + p] = x
            self.samples[row, ti.static(self.col["contact_force"]) + p] = self.fc_now[p]
            self.samples[row, ti.static(self.col["head_height"]) + p] = self.head_base[p] + self.q[p][0]
            for lv in ti.static(range(3)):
                self.samples[row, ti.static(self.col["levels"]) + 3 * p + lv] = self.q[p][lv]
        for i in range(self.n_sup):
            self.samples[row, ti.static(self.col["support_uplift"]) + i] = self.v[self.sup[i] + PAD]
        for i in range(self.n_points):
            dofs = self.pr_dof[i]
            nv = self.pr_n[i]
            dsp, vel, acc = 0.0, 0.0, 0.0
            for k in ti.static(range(4)):
                dsp += nv[k] * self.v[dofs[k] + PAD]
                vel += nv[k] * self.vd[dofs[k] + PAD]
                acc += nv[k] * self.a[dofs[k] + PAD]
            self.samples[row, ti.static(self.col["point_displacement"]) + i] = dsp
            self.samples[row, ti.static(self.col["point_velocity"]) + i] = vel
            self.samples[row, ti.static(self.col["point_acceleration"]) + i] = acc
        for i in range(self.n_rec_drop):
            d = self.rec_drop[i]
            cw, mw = self.d_cw[d] + PAD, self.d_mw[d] + PAD
            fl = self.d_f0[d] + self.d_kd[d] * (self.v[mw] - self.v[cw]) \
                + self.d_cd[d] * (self.vd[mw] - self.vd[cw])
            taut = 1 - self.slack[d]
            self.samples[row, ti.static(self.col["dropper_force"]) + i] = ti.max(fl, 0.0) * taut
            self.samples[row, ti.static(self.col["dropper_slack"]) + i] = self.slack[d]
        for i in range(self.n_strain):
            j = self.n_points + i
            dofs = self.pr_dof[j]
            curv, slope = 0.0, 0.0
            for k in ti.static(range(4)):
                curv += self.pr_nxx[j][k] * self.v[dofs[k] + PAD]
                slope += self.pr_nx[j][k] * self.v[dofs[k] + PAD]
            self.samples[row, ti.static(self.col["strain"]) + i] = -curv * self.prm[9] + 0.5 * slope * slope
        count = 0
        for d in range(self.nd):
            count += self.slack[d]
        self.samples[row, ti.static(self.col["slack_count"])] = count
        self.samples[row, ti.static(self.col["iterations"])] = iterations

    @ti.kernel
    def _advance(self, n_steps: ti.i32) -> ti.i32:
        """Advance n_steps; returns the number of samples written to the buffer."""
        self.status[4] = 0
        ti.loop_config(serialize=True)
        for k in range(n_steps):
            if self.status[1] == 0:
                it = self._step()
                for p in range(self.np_):
                    self.fc_steps[k, p] = self.fc_now[p]
                if self.status[0] % self.iprm[1] == 0:
                    self._record(self.status[4], it)
                    self.status[4] += 1
        return self.status[4]

    @ti.kernel
    def _record_now(self):
        ti.loop_config(serialize=True)
        for _ in range(1):
            self._record(0, 0)

    @ti.kernel
    def _contact_force_now(self):
        ti.loop_config(serialize=True)
        for p in range(self.np_):
            self.fc_now[p] = 0.0
            if self.contact[p] == 1:
                t = self.status[0] * self.prm[1]
                nv = self._shape(p, t)
                dofs = self._elem_dofs(self.elem[p])
                wire = self._static_height(p, t)
                for kk in ti.static(range(4)):
                    wire += nv[kk] * self.v[dofs[kk] + PAD]
                self.fc_now[p] = self.prm[6] * (self.head_base[p] + self.q[p][0] - wire)

    # ------------------------------------------------------------------ public

    def initial_sample(self) -> tuple[np.ndarray, np.ndarray]:
        self._contact_force_now()
        self._record_now()
        return self.samples.to_numpy()[:1].copy(), self.fc_now.to_numpy()[None, : self.np_]

    def advance(self, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Advance up to chunk_steps steps; returns (samples, per-step contact forces)."""
        if n_steps > self.chunk_steps:
            raise ValueError("n_steps exceeds the buffer")
        start = int(self.status[0])
        n_samples = self._advance(n_steps)
        done = int(self.status[0]) - start
        return (self.samples.to_numpy()[:n_samples].copy(),
                self.fc_steps.to_numpy()[:done, : self.np_].copy())

    @property
    def error(self) -> tuple[int, int]:
        """(code, step): 1 = too many active constraints, 2 = states did not settle."""
        return int(self.status[1]), int(self.status[2])

    @property
    def step_index(self) -> int:
        return int(self.status[0])


def structure_key(model: Model, chunk_steps: int) -> tuple:
    """Everything the compiled kernels depend on; models with equal keys share kernels."""
    n, nd = model.n_catenary, model.n_droppers
    if "window_half_width" not in model.extras:
        probe = [n // 2, n // 2 + 1, 4, 5]
        if nd:
            probe += [int(model.dropper_cw[nd // 2]), int(model.dropper_cw[0])]
        reach = window_half_width(effective_matrix(model), probe)
        model.extras["window_half_width"] = min(-(-reach // 32) * 32, n)  # rounded: more reuse
    half_width = model.extras["window_half_width"]
    return (n, nd, model.n_pantographs, len(model.load_dof), len(model.probes),
            len(model.strain_probes), len(model.recorded_droppers), len(model.support_cw),
            model.stations.n, half_width, chunk_steps)


_SOLVERS: dict[tuple, TaichiSolver] = {}
_MAX_CACHED = 4


def make_solver(model: Model, chunk_steps: int, state: State | None = None) -> TaichiSolver:
    """A solver for the model, reusing compiled kernels of an earlier model of equal structure.

    A reused solver is re-bound, so at most one model per structure is live at a time.
    """
    key = structure_key(model, chunk_steps)
    solver = _SOLVERS.get(key)
    if solver is None:
        solver = TaichiSolver(model, chunk_steps)
        if len(_SOLVERS) >= _MAX_CACHED:
            _SOLVERS.pop(next(iter(_SOLVERS)))
        _SOLVERS[key] = solver
    else:
        solver.bind(model)
    solver.load_state(initial_state(model) if state is None else state)
    return solver
