"""What the kernel records: the sample rows of the output buffer and the contact force of every
step."""


import numpy as np

from ..._taichi import ti
from ...contact import contact_force_ti
from ...droppers import dropper_linear_force_ti
from ...kinds import LaneSetting, Setting, Status
from ...strain import surface_strain_ti
from .layout import CONTACT_STIFFNESS, NCH
from .step import RECORD


class Recording:
    """Part of ``TaichiSolver`` (``solver``): what the kernel records: the sample rows of the
    output buffer and the contact force of every step."""

    @ti.func
    def _record(self, lane: ti.i32, row: ti.i32, iterations: ti.i32):
        t = self.status[lane, Status.STEP] * self.prm[Setting.DT]
        self.samples[lane, row, ti.static(self.col["time"])] = t
        for p in range(self.np_):
            self.samples[lane, row, ti.static(self.col["position"]) + p] = self._x_of(lane, p, t)
            total = 0.0
            for c in ti.static(range(NCH)):
                ch = p * NCH + c
                total += self.fc_ch[lane, ch]
                self.samples[lane, row, ti.static(self.col["channel_force"]) + ch] = \
                    self.fc_ch[lane, ch]
                self.samples[lane, row, ti.static(self.col["channel_section"]) + ch] = \
                    self.csec[lane, ch]
            self.samples[lane, row, ti.static(self.col["contact_force"]) + p] = total
            self.samples[lane, row, ti.static(self.col["head_height"]) + p] = \
                self.head_base[lane, p] + self.q[lane, p][0]
            for lv in ti.static(range(3)):
                self.samples[lane, row, ti.static(self.col["levels"]) + 3 * p + lv] = \
                    self.q[lane, p][lv]
        for i in range(self.n_sup):
            uplift = self.v[lane, self.sup[i] + self.pad]
            self.samples[lane, row, ti.static(self.col["support_uplift"]) + i] = uplift
        for i in range(self.n_points):
            dofs = self.pr_dof[i]
            nv = self.pr_n[i]
            dsp, vel, acc = 0.0, 0.0, 0.0
            for k in ti.static(range(4)):
                dsp += nv[k] * self.v[lane, dofs[k] + self.pad]
                vel += nv[k] * self.vd[lane, dofs[k] + self.pad]
                acc += nv[k] * self.a[lane, dofs[k] + self.pad]
            self.samples[lane, row, ti.static(self.col["point_displacement"]) + i] = dsp
            self.samples[lane, row, ti.static(self.col["point_velocity"]) + i] = vel
            self.samples[lane, row, ti.static(self.col["point_acceleration"]) + i] = acc
        for i in range(self.n_rec_drop):
            d = self.rec_drop[i]
            cw, mw = self.d_cw[d] + self.pad, self.d_mw[d] + self.pad
            fl = dropper_linear_force_ti(self.d_f0[d], self.d_kd[d], self.d_cd[d],
                                         self.v[lane, mw] - self.v[lane, cw],
                                         self.vd[lane, mw] - self.vd[lane, cw])
            taut = 1 - self.slack[lane, d]
            self.samples[lane, row, ti.static(self.col["dropper_force"]) + i] = ti.max(fl, 0.0) * taut
            self.samples[lane, row, ti.static(self.col["dropper_slack"]) + i] = self.slack[lane, d]
        for i in range(self.n_strain):
            j = self.n_points + i
            dofs = self.pr_dof[j]
            curv, slope = 0.0, 0.0
            for k in ti.static(range(4)):
                curv += self.pr_nxx[j][k] * self.v[lane, dofs[k] + self.pad]
                slope += self.pr_nx[j][k] * self.v[lane, dofs[k] + self.pad]
            self.samples[lane, row, ti.static(self.col["strain"]) + i] = surface_strain_ti(
                curv, slope, self.prm[Setting.STRAIN_DISTANCE])
        count = 0
        for d in range(self.nd):
            count += self.slack[lane, d]
        self.samples[lane, row, ti.static(self.col["slack_count"])] = count
        self.samples[lane, row, ti.static(self.col["iterations"])] = iterations

    @ti.func
    def _contact_now(self, lane: ti.i32):
        """The contact force the state's contact flags give at its current step (the first
        sample of a run, and of a resumed one: ``initial_samples``), into the first row."""
        t = self.status[lane, Status.STEP] * self.prm[Setting.DT]
        for p in range(self.np_):
            for c in ti.static(range(NCH)):
                ch = p * NCH + c
                self.fc_ch[lane, ch] = 0.0
                if self.contact[lane, ch] == 1 and self.csec[lane, ch] >= 0:
                    pen = self.head_base[lane, p] + self.q[lane, p][0] \
                        - self._wire_height(lane, ch, t, self.v)
                    self.fc_ch[lane, ch] = contact_force_ti(
                        pen, self.lprm[lane, CONTACT_STIFFNESS],
                        self.liprm[lane, LaneSetting.BILATERAL])
            self.fc_steps[lane, 0, p] = self._step_force(lane, p)

    def initial_sample(self, lane: int = 0) -> tuple[np.ndarray, np.ndarray]:
        return self.initial_samples()[lane]

    def initial_samples(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(first sample row, contact forces) of every lane at its current step (a job of the
        step kernel: ``Stepping._run``)."""
        self._job(RECORD)
        samples, fc = self._output_io.download()
        return [(samples[lane, :1].copy(), fc[lane, :1, : self.np_].copy())
                for lane in range(self.lanes)]
