"""Slack droppers and contacting pantographs as low-rank corrections of the base solution: the
capacitance (Woodbury) system and the active-set iteration."""


from ..._taichi import ti
from ...contact import contact_force_ti
from ...droppers import dropper_linear_force_ti
from ...kinds import MAX_ACTIVE, LaneSetting, Setting, Status, StepError, Switch
from .layout import CONTACT_STIFFNESS, NCH


class ActiveSet:
    """Part of ``TaichiSolver`` (``solver``): slack droppers and contacting pantographs as low-rank
    corrections of the base solution: the capacitance (Woodbury) system and the active-set
    iteration."""

    @ti.func
    def _zget(self, lane: ti.i32, slot: ti.i32, row: ti.i32) -> ti.f64:
        """Entry ``row`` of stored column ``slot``: droppers (shared) first, then channels."""
        val = 0.0
        if slot < self.nd:
            if row >= self.dlo[slot] and row < self.dhi[slot]:
                val = self.dwin[slot, row - self.dlo[slot]]
        else:
            cs = self._column_slot(lane, slot - self.nd)
            if row >= self.clo[lane, cs] and row < self.chi[lane, cs]:
                val = self.cwin[lane, cs, row - self.clo[lane, cs]]
        return val

    @ti.func
    def _u_dot_x(self, lane: ti.i32, slot: ti.i32, t1: ti.f64) -> ti.f64:
        """u_slot^T x for the solution vector x."""
        s = 0.0
        if slot < self.nd:
            s = self.x[lane, self.d_mw[slot] + self.pad] - self.x[lane, self.d_cw[slot] + self.pad]
        else:
            ch = slot - self.nd
            nv = self._shape(lane, ch, t1)
            dofs = self._elem_dofs(self.elem[lane, ch])
            for k in range(4):  # (loops, not unrolled, here and below: the constraints' code
                # is called a few times a step, and a kernel's every copy costs start-up)
                s += nv[k] * self.x[lane, dofs[k] + self.pad]
        return s

    @ti.func
    def _u_dot_z(self, lane: ti.i32, slot_i: ti.i32, slot_j: ti.i32, t1: ti.f64) -> ti.f64:
        """u_i^T z_j for the stored column j."""
        s = 0.0
        if slot_i < self.nd:
            s = self._zget(lane, slot_j, self.d_mw[slot_i]) - self._zget(lane, slot_j,
                                                                         self.d_cw[slot_i])
        else:
            ch = slot_i - self.nd
            nv = self._shape(lane, ch, t1)
            dofs = self._elem_dofs(self.elem[lane, ch])
            for k in range(4):
                s += nv[k] * self._zget(lane, slot_j, dofs[k])
        return s

    @ti.func
    def _a_at(self, lane: ti.i32, row: ti.i32, k: ti.i32) -> ti.f64:
        """Catenary acceleration at a row for the current active set of size k."""
        s = self.x[lane, row + self.pad]
        for j in range(k):
            s += self.mu[lane, j] * self._zget(lane, self.act[lane, j], row)
        return s

    @ti.func
    def _solve_capacitance(self, lane: ti.i32, k: ti.i32):
        """Gaussian elimination with partial pivoting on cap[:k, :k+1]; solution in mu."""
        for c in range(k):
            piv = c
            for r in range(c + 1, k):
                if ti.abs(self.cap[lane, r, c]) > ti.abs(self.cap[lane, piv, c]):
                    piv = r
            if piv != c:
                for j in range(c, k + 1):
                    tmp = self.cap[lane, c, j]
                    self.cap[lane, c, j] = self.cap[lane, piv, j]
                    self.cap[lane, piv, j] = tmp
            for r in range(c + 1, k):
                fct = self.cap[lane, r, c] / self.cap[lane, c, c]
                for j in range(c, k + 1):
                    self.cap[lane, r, j] -= fct * self.cap[lane, c, j]
        for rr in range(k):
            r = k - 1 - rr
            s = self.cap[lane, r, k]
            for j in range(r + 1, k):
                s -= self.cap[lane, r, j] * self.mu[lane, j]
            self.mu[lane, r] = s / self.cap[lane, r, r]

    @ti.func
    def _constraints(self, lane: ti.i32) -> ti.i32:
        """Pantographs, contact and slack droppers: the active-set iteration on the base solution
        x, then x += Z mu. Returns the iterations taken."""
        alpha, dt = self.prm[Setting.ALPHA], self.prm[Setting.DT]
        bb, gg = self.prm[Setting.BETA_DT2], self.prm[Setting.GAMMA_DT]
        kc = self.lprm[lane, CONTACT_STIFFNESS]
        step = self.status[lane, Status.STEP]
        t1 = (step + 1) * dt
        # pantograph predictors (their contact columns are ready: ``_columns``)
        for p in range(self.np_):
            self.qt[lane, p] = self.q[lane, p] + dt * self.qd[lane, p] \
                + dt * dt * (0.5 - self.prm[Setting.BETA]) * self.qa[lane, p]
            self.qdt[lane, p] = self.qd[lane, p] + dt * (1.0 - self.prm[Setting.GAMMA]) * self.qa[lane, p]
        kappa = (1.0 + alpha) * kc * bb
        # active-set iteration
        it = 0
        k = 0
        converged = 0
        while converged == 0 and it < self.iprm[Switch.MAX_ITERATIONS]:
            it += 1
            # slack droppers of the stepped sections
            k = 0
            for s in range(self.nsec):
                if self.active[lane, s] == 1:
                    for d in range(self.sec_d[s][0], self.sec_d[s][1]):
                        if self.slack[lane, d] == 1 and k < MAX_ACTIVE:
                            self.act[lane, k] = d
                            self.spair[lane, k] = -1
                            sd = (1.0 + alpha) * (self.d_kd[d] * bb + self.d_cd[d] * gg)
                            self.sinv[lane, k] = -1.0 / sd
                            mw, cw = self.d_mw[d] + self.pad, self.d_cw[d] + self.pad
                            fl = dropper_linear_force_ti(
                                self.d_f0[d], self.d_kd[d], self.d_cd[d],
                                self.vt[lane, mw] - self.vt[lane, cw],
                                self.vdt[lane, mw] - self.vdt[lane, cw])
                            self.rho[lane, k] = (1.0 + alpha) * fl
                            k += 1
                        elif self.slack[lane, d] == 1:
                            self.status[lane, Status.ERROR] = StepError.TOO_MANY_SLACK
            # pantograph condensation for the current contact / damper states
            for p in range(self.np_):
                cmat = self._roof(lane, p, self.down[lane, p])
                dp = self.pm[lane, p] + (1.0 + alpha) * (bb * self.pk[lane, p] + gg * cmat)
                rp = alpha * self.qg[lane, p] - (1.0 + alpha) * (
                    self.pk[lane, p] @ self.qt[lane, p] + cmat @ self.qdt[lane, p]
                    - self._panto_load(lane, p, t1))
                delta = ti.math.vec2(0.0, 0.0)
                m = 0
                for c in range(NCH):
                    if self.contact[lane, p * NCH + c] == 1:
                        wire = self._wire_height(lane, p * NCH + c, t1, self.vt)
                        delta[c] = self.head_base[lane, p] + self.qt[lane, p][0] - wire
                        dp[0, 0] += kappa
                        rp[0] -= (1.0 + alpha) * kc * delta[c]
                        m += 1
                dinv = dp.inverse()
                up = dinv @ rp
                self.ap[lane, p] = up
                if m > 0 and k + m <= MAX_ACTIVE:
                    # S = kappa I - kappa^2 h0 1 1^T over the m channels (Sherman-Morrison):
                    # S^-1 = (I + gam 1 1^T) / kappa, gam = kappa h0 / (1 - m kappa h0)
                    h0 = dinv[0, 0]
                    gam = kappa * h0 / (1.0 - m * kappa * h0)
                    k0 = k
                    for c in range(NCH):
                        if self.contact[lane, p * NCH + c] == 1:
                            self.act[lane, k] = self.nd + p * NCH + c
                            self.sinv[lane, k] = (1.0 + gam) / kappa
                            self.spair[lane, k] = -1
                            self.soff[lane, k] = gam / kappa
                            self.rho[lane, k] = (1.0 + alpha) * kc * delta[c] + kappa * up[0]
                            # the coupling term kappa (N^T a) dinv[:, 0] is added after the solve
                            k += 1
                    if m == 2:
                        self.spair[lane, k0] = k0 + 1
                        self.spair[lane, k0 + 1] = k0
                elif m > 0:
                    self.status[lane, Status.ERROR] = StepError.TOO_MANY_CONTACTS
            # capacitance system: (S^-1 + U^T Z) c = U^T x + U^T Z rho ; mu = rho - c
            for i in range(k):
                si = self.act[lane, i]
                y = self._u_dot_x(lane, si, t1)
                for j in range(k):
                    uz = self._u_dot_z(lane, si, self.act[lane, j], t1)
                    self.cap[lane, i, j] = uz
                    y += uz * self.rho[lane, j]
                self.cap[lane, i, i] += self.sinv[lane, i]
                if self.spair[lane, i] >= 0:
                    self.cap[lane, i, self.spair[lane, i]] += self.soff[lane, i]
                self.cap[lane, i, k] = y
            self._solve_capacitance(lane, k)
            for j in range(k):
                self.mu[lane, j] = self.rho[lane, j] - self.mu[lane, j]
            # new states at the candidate solution
            changed = 0
            for s in range(self.nsec):
                if self.active[lane, s] == 1:
                    for d in range(self.sec_d[s][0], self.sec_d[s][1]):
                        cw, mw = self.d_cw[d], self.d_mw[d]
                        acw, amw = self._a_at(lane, cw, k), self._a_at(lane, mw, k)
                        stretch = (self.vt[lane, mw + self.pad] + bb * amw) \
                            - (self.vt[lane, cw + self.pad] + bb * acw)
                        rate = (self.vdt[lane, mw + self.pad] + gg * amw) \
                            - (self.vdt[lane, cw + self.pad] + gg * acw)
                        fl = dropper_linear_force_ti(self.d_f0[d], self.d_kd[d], self.d_cd[d],
                                                     stretch, rate)
                        new = 1 if fl < 0.0 else 0
                        if new != self.slack[lane, d]:
                            changed = 1
                            self.slack[lane, d] = new
            for p in range(self.np_):
                na = 0.0
                m = 0
                wires = ti.math.vec2(0.0, 0.0)
                for c in range(NCH):
                    ch = p * NCH + c
                    if self.csec[lane, ch] >= 0:
                        nv = self._shape(lane, ch, t1)
                        dofs = self._elem_dofs(self.elem[lane, ch])
                        wire = self._static_height(lane, ch, t1)
                        nac = 0.0
                        for kk in range(4):
                            ar = self._a_at(lane, dofs[kk], k)
                            nac += nv[kk] * ar
                            wire += nv[kk] * (self.vt[lane, dofs[kk] + self.pad] + bb * ar)
                        wires[c] = wire
                        if self.contact[lane, ch] == 1:
                            na += nac
                            m += 1
                if m > 0:
                    cmat = self._roof(lane, p, self.down[lane, p])
                    dp = self.pm[lane, p] + (1.0 + alpha) * (bb * self.pk[lane, p] + gg * cmat)
                    dp[0, 0] += m * kappa
                    col = dp.inverse()
                    for lv in ti.static(range(3)):
                        self.ap[lane, p][lv] += kappa * na * col[lv, 0]
                head = self.head_base[lane, p] + self.qt[lane, p][0] + bb * self.ap[lane, p][0]
                for c in range(NCH):
                    ch = p * NCH + c
                    new_c = 0
                    pen = head - wires[c]
                    if self.csec[lane, ch] >= 0 and kc > 0.0 and (self.liprm[lane, LaneSetting.BILATERAL] == 1
                                                                  or pen > 0.0):
                        new_c = 1
                    if new_c != self.contact[lane, ch]:
                        changed = 1
                        self.contact[lane, ch] = new_c
                    self.fc_ch[lane, ch] = 0.0
                    if new_c == 1:
                        self.fc_ch[lane, ch] = contact_force_ti(
                            pen, kc, self.liprm[lane, LaneSetting.BILATERAL])
                lo = self.low[lane, p]
                new_d = 1 if (self.qdt[lane, p][lo] + gg * self.ap[lane, p][lo]) < 0.0 else 0
                if new_d != self.down[lane, p]:
                    changed = 1
                    self.down[lane, p] = new_d
            if changed == 0:
                converged = 1
        if converged == 0 and self.status[lane, Status.ERROR] == StepError.NONE:
            self.status[lane, Status.ERROR] = StepError.NOT_SETTLED
            self.status[lane, Status.ERROR_STEP] = step + 1
        for ch in range(self.np_ * NCH):  # the sections not stepped were out of reach
            if self.contact[lane, ch] == 1 and self.csec[lane, ch] >= 0 \
                    and self.status[lane, Status.ERROR] == StepError.NONE:
                if self.active[lane, self.csec[lane, ch]] == 0:
                    self.status[lane, Status.ERROR] = StepError.UNSTEPPED_CONTACT
                    self.status[lane, Status.ERROR_STEP] = step + 1
        if it > self.status[lane, Status.MAX_ITERATIONS]:
            self.status[lane, Status.MAX_ITERATIONS] = it
        # final update: a = x + Z mu, then v, vd, g section by section
        for j in range(k):
            slot = self.act[lane, j]
            # an entering section is stepped up to at least the end of its columns' windows
            s, hi = 0, 0
            if slot < self.nd:
                s, hi = self.d_sec[slot], self.dhi[slot]
            else:
                ch = slot - self.nd
                s, hi = self.csec[lane, ch], self.chi[lane, self._column_slot(lane, ch)]
            if self.front[lane, s] > 0:
                self.front[lane, s] = ti.max(self.front[lane, s], hi + self.pad + self.hb)
            if slot < self.nd:
                for r in range(self.dlo[slot], self.dhi[slot]):
                    self.x[lane, r + self.pad] += self.mu[lane, j] * self.dwin[slot, r - self.dlo[slot]]
            else:
                cs = self._column_slot(lane, slot - self.nd)
                for r in range(self.clo[lane, cs], self.chi[lane, cs]):
                    self.x[lane, r + self.pad] += self.mu[lane, j] * self.cwin[lane, cs,
                                                                          r - self.clo[lane, cs]]
        return it
