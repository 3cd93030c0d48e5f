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

A line of several tension sections is one block-diagonal D0 (the sections are mechanically
separate); every pass runs section by section over the *active* sections only. A section
becomes active in the step in which a pantograph on it could touch its contact wire (head
within REACH_MARGIN of the wire's static height; before that the section is exactly at rest:
zero state, zero load, and a contact with it stops the run as an error) and, with scheduling
on, is frozen again once no pantograph is on it and its motion is below the freeze tolerances.
A section entered from rest is stepped only on its rows up to a front: ``front_margin`` rows
(256, 32 m of line) ahead of its last row moving more than FRONT_TOL, of every head on it and of
every column window in use. The rows ahead stay exactly at rest, as the truncated system (the
leading rows of the ordinary factor) assumes; D0's inverse falls by 1e-18 over
``window_half_width`` rows (96 on the bundled lines), so by about 1e-48 over the margin, and
the neglected coupling is far below rounding. The front only advances; once it reaches the
section's interface every row is stepped again (the twisted step). An entering section's rows
are swept by the second thread, beside the other sections' bottom halves.
A pantograph touches up to two contact wires (an overlap): the wire of section k is its
channel k % 2; with both in contact the condensed pantograph couples the two corrections
through a 2 x 2 block.
"""


import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import taichi as ti

from . import banded
from .banded import BW, HB, PAD, W
from .elements import hermite_shape, hermite_shape_dx, hermite_shape_dxx
from .kinds import MAX_ACTIVE, STATUS_COLUMNS, LaneSetting, LoadKind, Setting, Status, StepError, Switch
from .model import Model
from .pantograph import MAX_LEVELS
from .recording import sample_columns
from .reference import initial_state
from .state import Flags, Schedule, State
from .threads import SPIN_YIELD, ThreadChoice
from .transfer import FieldTransfer

NCH = 2  #: contact channels per pantograph (two wires in an overlap)
ACTIVATION_MARGIN = 1.0  #: m; a pantograph this close to a section counts as on it
REACH_MARGIN = 0.1  #: m; a section is stepped from when a head on it is this close to its wire
WINDOW_TOL = 1e-18  #: relative size below which a column entry is dropped
CPU_BLOCK = 512  #: iterations per task of a parallel loop on Taichi 1.7's CPU backend (measured)
CUT_STEP = banded.CUTS[1] - banded.CUTS[0]  #: the cuts are evenly spaced from the middle
CONTACT_STIFFNESS = 0  #: the per-lane float setting (``lprm[lane, 0]``)
FRONT_TOL = 1e-15  #: m, m/s, m/s^2; motion below this counts as rest when an entering section's
#: wave front is tracked (see ``_update_rows``)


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
    """Owns the Taichi fields of one model, or of a batch of models in lanes, and advances them.

    Lanes are models that share the catenary and the time step (``shared_signature``): the
    catenary matrices, D0's factor and the dropper columns are stored once; every lane has its
    own state, pantographs, speeds, loads, active set and active sections. The outermost loop
    of the step kernel runs over the lanes, so Taichi spreads them over the CPU's threads.
    """

    def __init__(self, models: Model | list[Model], chunk_steps: int):
        models = [models] if isinstance(models, Model) else list(models)
        self.key = structure_key(models[0], chunk_steps) + (len(models),)
        self._allocate(models[0], chunk_steps, len(models))
        self.bind(models)

    def _allocate(self, model: Model, chunk_steps: int, lanes: int) -> None:
        """Fields sized for every batch of models with the same structure key."""
        n, nd, npn = model.n_catenary, model.n_droppers, model.n_pantographs
        self.n, self.nd, self.np_, self.lanes = n, nd, npn, lanes
        self.nsec = len(model.sections)
        self.chunk_steps = chunk_steps
        self.layout = SampleLayout(model)
        self.col = {name: sl.start for name, sl in self.layout.columns.items()}
        self.half_width = self.key[-3]
        self.wlen = min(2 * self.half_width + 8, n)
        npad = n + 2 * PAD
        f64, i32 = ti.f64, ti.i32
        nl_ = lanes

        def vec(size):
            return ti.field(f64, shape=max(size, 1))

        def ivec(size):
            return ti.field(i32, shape=max(size, 1))

        def lvec(size):
            return ti.field(f64, shape=(nl_, max(size, 1)))

        def livec(size):
            return ti.field(i32, shape=(nl_, max(size, 1)))

        # shared: catenary matrices and factor
        self.mband, self.kband, self.cband = vec(npad * W), vec(npad * W), vec(npad * W)
        self.fwd, self.bwd = vec(npad * W), vec(npad * W)
        self.rf, self.rb = vec(npad * W), vec(npad * W)  # bottom-up factors of the lower halves
        self.fixed = ivec(npad)
        ns = model.stations.n
        self.xs, self.v0, self.th0 = vec(ns), vec(ns), vec(ns)
        # shared: tension sections (rows, stations, droppers: [start, end); x extent)
        self.sec_r = ti.Vector.field(2, i32, shape=self.nsec)
        self.sec_st = ti.Vector.field(2, i32, shape=self.nsec)
        self.sec_d = ti.Vector.field(2, i32, shape=self.nsec)
        self.sec_x = ti.Vector.field(2, f64, shape=self.nsec)
        self.sec_service_end = vec(self.nsec)  # where its wire stops being the running wire
        self.sec_always = ivec(self.nsec)  # carries a point load: always stepped
        # the twisted factor's interfaces: one per cut (banded.CUTS) of every section, the cut in
        # use chosen each step per lane (the middle, or lower while an entering section's rows
        # load the second thread); a one-section line has its middle only
        self.cuts = banded.CUTS if self.nsec > 1 else (0.5,)
        self.sec_m = ti.field(i32, shape=(self.nsec, len(self.cuts)))  # first interface rows
        self.mshift = ivec(self.nsec)  # matrix row of state row i: i + shift (identical sections)
        self.tw = ti.field(f64, shape=(self.nsec, len(self.cuts), 3, HB, HB))  # P, Q, S~^-1
        self.cut = livec(self.nsec)
        self.mid0 = banded.twisted_split(0, n)  # the interface of a one-section line
        # per lane: active sections and their largest motion in the last step
        self.active = livec(self.nsec)
        self.sec_vmax, self.sec_vdmax = lvec(2 * self.nsec), lvec(2 * self.nsec)  # per half
        self.frozen_at = livec(self.nsec)  # step of the last freeze, -1: never frozen
        # an entering section is stepped on its rows [start, front) only, ahead of which it is
        # at rest (0: every row); fresh = at rest since the state was loaded
        self.front, self.front_next, self.fresh = livec(self.nsec), livec(self.nsec), livec(self.nsec)
        self.front_margin = max(256, 2 * self.half_width + 64)  # rows stepped ahead of the motion
        self.restored = ivec(lanes)  # 1: the lane's scheduling was loaded with its state
        self.srows = lvec(1)  # row-steps done (the measure of the scheduling)
        # per lane: state and work vectors (padded)
        self.v, self.vd, self.a, self.g = lvec(npad), lvec(npad), lvec(npad), lvec(npad)
        self.vt, self.vdt, self.x, self.wy = lvec(npad), lvec(npad), lvec(npad), lvec(npad)
        self.fx = lvec(npad)  # external catenary loads of the step (only load DOFs nonzero)
        # droppers (shared) and their stored columns; slack states per lane
        self.d_cw, self.d_mw = ivec(nd), ivec(nd)
        self.d_kd, self.d_cd, self.d_f0 = vec(nd), vec(nd), vec(nd)
        self.d_sec = ivec(nd)  # section of each dropper
        self.slack = livec(nd)
        self.dwin = ti.field(f64, shape=(max(nd, 1), self.wlen))
        self.dlo, self.dhi = ivec(nd), ivec(nd)
        # per lane: pantographs; per pantograph channel: section, element, contact, column
        p1 = max(npn, 1)
        self.cwin = ti.field(f64, shape=(nl_, p1 * NCH, self.wlen))
        self.clo, self.chi = livec(p1 * NCH), livec(p1 * NCH)
        self.pm, self.pk, self.pc = (ti.Matrix.field(3, 3, f64, shape=(nl_, p1)) for _ in range(3))
        self.pload = ti.Vector.field(3, f64, shape=(nl_, p1))
        self.q, self.qd, self.qa, self.qg, self.qt, self.qdt, self.ap = (
            ti.Vector.field(3, f64, shape=(nl_, p1)) for _ in range(7))
        self.c_up, self.c_down, self.head_base = lvec(npn), lvec(npn), lvec(npn)
        self.px0, self.pvel = lvec(npn), lvec(npn)
        self.low, self.down, self.first = livec(npn), livec(npn), livec(npn)
        self.csec, self.elem, self.contact = livec(p1 * NCH), livec(p1 * NCH), livec(p1 * NCH)
        self.fc_ch = lvec(p1 * NCH)
        # point loads: DOFs and kinds shared, parameters per lane
        self.nl = len(model.load_dof)
        self.l_dof, self.l_kind = ivec(self.nl), ivec(self.nl)
        self.l_par = ti.Vector.field(4, f64, shape=(nl_, max(self.nl, 1)))
        # active set scratch, per lane (spair: the other channel of the same pantograph)
        self.act, self.spair = livec(MAX_ACTIVE), livec(MAX_ACTIVE)
        self.cap = ti.field(f64, shape=(nl_, MAX_ACTIVE, MAX_ACTIVE + 1))
        self.rho, self.mu, self.sinv = lvec(MAX_ACTIVE), lvec(MAX_ACTIVE), lvec(MAX_ACTIVE)
        self.soff = lvec(MAX_ACTIVE)
        # per lane: [step, error code, error step, max iterations, samples in buffer,
        #            section-steps done, the launch ended early: two threads gave up]
        self.status = livec(STATUS_COLUMNS)
        self.go = ivec(lanes)  # thread 0's word to thread 1: step (1), not (0), give up (2)
        self.bar = ivec(2)  # a split step's barrier counter; 1 once a barrier spun too long
        # shared settings (indexed by kinds.Setting and kinds.Switch), per lane ones (the
        # contact stiffness; kinds.LaneSetting)
        self.prm = vec(len(Setting))
        self.iprm = ivec(len(Switch))
        self.lprm = lvec(1)
        self.liprm = livec(len(LaneSetting))
        # output probes, recorded droppers, supports (shared)
        self.n_points, self.n_strain = len(model.probes), len(model.strain_probes)
        k = max(self.n_points + self.n_strain, 1)
        self.pr_dof = ti.Vector.field(4, i32, shape=k)
        self.pr_n, self.pr_nx, self.pr_nxx = (ti.Vector.field(4, f64, shape=k) for _ in range(3))
        self.n_rec_drop = len(model.recorded_droppers)
        self.rec_drop = ivec(self.n_rec_drop)
        self.n_sup = len(model.support_cw)
        self.sup = ivec(self.n_sup)
        self.samples = ti.field(f64, shape=(nl_, chunk_steps + 1, self.layout.width))
        self.fc_steps = ti.field(f64, shape=(nl_, chunk_steps + 1, p1))
        # one launch for all set-up data, one each way for the states, one for a chunk's output
        self._catenary_io = self._lanes_io = None  # made on the first bind, from what it sets
        self._catenary = None  # the shared_signature of the catenary data in the fields
        states = self._state_fields()
        self._state_io = FieldTransfer(list(states.values()))
        self._state_shapes = {name: (s.shape, np.float64 if s.is_float else np.int32)
                              for name, s in zip(states, self._state_io.slots, strict=True)}
        self._output_io = FieldTransfer([self.samples, self.fc_steps])
        self._status_io = FieldTransfer([self.status])
        self._status = np.zeros((nl_, STATUS_COLUMNS), dtype=np.int32)  # as of the last launch

    def bind(self, models: Model | list[Model]) -> None:
        """Load the models' data into the fields (the compiled kernels are reused)."""
        models = [models] if isinstance(models, Model) else list(models)
        if (structure_key(models[0], self.chunk_steps) + (len(models),)) != self.key:
            raise ValueError("models do not fit this solver's fields")
        sig = shared_signature(models[0])
        for i, m in enumerate(models[1:], 1):
            if shared_signature(m) != sig:
                raise ValueError(f"lane {i} ({m.case.source}) does not share the catenary, time "
                                 "step and outputs of lane 0, so it cannot join the batch")
        self.models = models
        self.model = model = models[0]
        sol = model.case.run.solver
        self.split = split_step(self.lanes, sol.threads)
        self.thread_choice = ThreadChoice(self.split, sol.adaptive_threads)
        self.spin_yield = SPIN_YIELD
        if sig != self._catenary:  # a speed sweep, say, keeps the catenary's factor and columns
            self._bind_catenary(model)
            self._catenary = sig
        up = self._lane_parameters(models)
        if self._lanes_io is None:
            self._lanes_io = FieldTransfer(list(up))
        self._lanes_io.upload([up[f] for f in self._lanes_io.fields])

    def _bind_catenary(self, model: Model) -> None:
        """What the lanes share: the operators' bands and factors, the sections, the droppers
        and their columns, the output probes and the solver settings (one launch)."""
        h = model.hht
        d0 = effective_matrix(model)
        blocks = [sec.rows for sec in model.sections]
        fwd, bwd = banded.cholesky_band(d0)
        rf, rb, iface, mids = banded.twisted_factor(d0, blocks, self.cuts)
        bands = [banded.sym_band(model.mass), banded.sym_band(model.stiffness),
                 banded.sym_band(model.damping), fwd, bwd, rf, rb]
        packed, shifts = banded.pack_sections(bands, blocks)
        up = {}  # field -> its array, all uploaded in one launch (``transfer``)
        for field, arr in zip((self.mband, self.kband, self.cband, self.fwd, self.bwd, self.rf,
                               self.rb), packed, strict=True):
            up[field] = arr
        up[self.mshift] = shifts
        first = shifts + np.array([r0 for r0, _ in blocks])  # packed first row of each section
        self.shared_sections = len(blocks) - len(np.unique(first))  # read another's rows
        up[self.tw], up[self.sec_m] = iface, mids
        fixed = np.zeros(self.n + 2 * PAD, dtype=np.int32)
        fixed[model.fixed + PAD] = 1
        up[self.fixed] = fixed
        up[self.xs], up[self.v0] = model.stations.x, model.static.contact_v
        up[self.th0] = model.static.contact_theta
        secs = model.sections
        up[self.sec_r] = np.array([sec.rows for sec in secs])
        up[self.sec_st] = np.array([sec.stations for sec in secs])
        up[self.sec_d] = np.array([sec.droppers for sec in secs])
        up[self.sec_x] = np.array([(sec.x0, sec.x1) for sec in secs], dtype=float)
        up[self.sec_service_end] = np.array([sec.service[1] for sec in secs], dtype=float)
        self.sec_first = np.array([sec.rows[0] for sec in secs]) + PAD  # first padded rows
        always = np.zeros(self.nsec, dtype=np.int32)
        for d in model.load_dof:
            for sec in secs:
                if sec.rows[0] <= d < sec.rows[1]:
                    always[sec.index] = 1
        up[self.sec_always] = always
        nd1 = max(self.nd, 1)
        d_sec = np.zeros(nd1, dtype=np.int32)
        for sec in secs:
            d_sec[sec.droppers[0]:sec.droppers[1]] = sec.index
        up[self.d_sec] = d_sec
        for field, arr in ((self.d_cw, model.dropper_cw), (self.d_mw, model.dropper_mw),
                           (self.d_kd, model.dropper_kd), (self.d_cd, model.dropper_cd),
                           (self.d_f0, model.dropper_f0)):
            up[field] = _padded(arr, (nd1,))
        up[self.dwin], up[self.dlo], up[self.dhi] = self._dropper_columns(d0)
        nl1 = max(self.nl, 1)
        up[self.l_dof] = _padded(model.load_dof, (nl1,))
        up[self.l_kind] = _padded(model.load_kind, (nl1,))
        sol = model.case.run.solver
        settings = {Setting.ALPHA: h.alpha, Setting.DT: h.dt, Setting.BETA_DT2: h.beta * h.dt**2,
                    Setting.GAMMA_DT: h.gamma * h.dt, Setting.BETA: h.beta, Setting.GAMMA: h.gamma,
                    Setting.STRAIN_DISTANCE: model.strain_distance,
                    Setting.FREEZE_DISPLACEMENT: sol.freeze_displacement_m,
                    Setting.FREEZE_VELOCITY: sol.freeze_velocity_m_s,
                    Setting.FREEZE_BEHIND: -1.0 if sol.freeze_behind_m is None
                    else sol.freeze_behind_m}
        up[self.prm] = np.array([settings[k] for k in Setting])
        switches = {Switch.MAX_ITERATIONS: model.max_iterations,
                    Switch.SCHEDULE: sol.schedule_sections,
                    Switch.FREEZE_OUT_OF_SERVICE: sol.freeze_out_of_service}
        up[self.iprm] = np.array([int(switches[k]) for k in Switch])
        up.update(self._probes())
        if self._catenary_io is None:
            self._catenary_io = FieldTransfer(list(up))
        self._catenary_io.upload([up[f] for f in self._catenary_io.fields])

    def _lane_parameters(self, models: list[Model]) -> dict:
        """Per lane: pantographs, speeds, load parameters, contact stiffness, counters."""
        L, p1, nl1 = self.lanes, max(self.np_, 1), max(self.nl, 1)
        mats = {f: np.zeros((L, p1, 3, 3)) for f in (self.pm, self.pk, self.pc)}
        up = {**mats, self.pload: np.zeros((L, p1, 3)), self.l_par: np.zeros((L, nl1, 4)),
              self.low: np.zeros((L, p1), dtype=np.int32), self.lprm: np.zeros((L, 1)),
              self.liprm: np.zeros((L, 3), dtype=np.int32)}
        for f in (self.c_up, self.c_down, self.head_base, self.px0, self.pvel):
            up[f] = np.zeros((L, p1))
        for lane, m in enumerate(models):
            for i, p in enumerate(m.pantographs):
                up[self.pm][lane, i], up[self.pk][lane, i] = p.mass, p.stiffness
                up[self.pc][lane, i], up[self.pload][lane, i] = p.damping, p.load
                up[self.c_up][lane, i] = p.roof_damping_up
                up[self.c_down][lane, i] = p.roof_damping_down
                up[self.head_base][lane, i] = m.head_base[i]
                up[self.low][lane, i] = p.lowest
            up[self.px0][lane, : self.np_] = m.panto_x0
            up[self.pvel][lane, : self.np_] = m.panto_speed
            for i in range(self.nl):
                up[self.l_par][lane, i] = m.load_params[i]
            up[self.lprm][lane, CONTACT_STIFFNESS] = m.contact_stiffness
            lane_settings = {LaneSetting.BILATERAL: int(m.bilateral),
                             LaneSetting.SAMPLE_EVERY: m.sample_every,
                             LaneSetting.N_STEPS: m.n_steps}
            up[self.liprm][lane] = [lane_settings[k] for k in LaneSetting]
        return up

    # ------------------------------------------------------------------ setup helpers

    def _dropper_columns(self, d0: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """D0^-1 w_d on a window around every dropper, section by section (D0 is block
        diagonal, so each section's droppers are solved with its own block): the windows and
        their first and last rows."""
        m = self.model
        nd, n, hw, wl = m.n_droppers, self.n, self.half_width, self.wlen
        win = np.zeros((max(nd, 1), wl))
        lo = np.zeros(max(nd, 1), dtype=np.int32)
        d0 = d0.tocsr()
        for sec in m.sections:
            (r0, r1), (a, b) = sec.rows, sec.droppers
            if a == b:
                continue
            lu = spla.splu(d0[r0:r1, r0:r1].tocsc())
            for c0 in range(a, b, 256):  # blocks of columns bound the memory
                idx = np.arange(c0, min(b, c0 + 256))
                rhs = np.zeros((r1 - r0, len(idx)))
                rhs[m.dropper_mw[idx] - r0, np.arange(len(idx))] = 1.0
                rhs[m.dropper_cw[idx] - r0, np.arange(len(idx))] = -1.0
                z = lu.solve(rhs)
                for j, d in enumerate(idx):
                    row = int(min(m.dropper_cw[d], m.dropper_mw[d]))
                    lo[d] = max(0, min(row - hw, n - wl))
                    g0, g1 = max(lo[d], r0), min(lo[d] + wl, r1)  # the rest is exactly zero
                    win[d, g0 - lo[d]:g1 - lo[d]] = z[g0 - r0:g1 - r0, j]
        return win, lo, lo + wl

    def _probes(self) -> dict:
        """Output points and strain points (DOFs and Hermite shape values), recorded droppers
        and supports."""
        m = self.model
        probes = list(m.probes) + list(m.strain_probes)
        k = max(len(probes), 1)
        up = {self.pr_dof: np.zeros((k, 4), dtype=np.int32)}
        for f in (self.pr_n, self.pr_nx, self.pr_nxx):
            up[f] = np.zeros((k, 4))
        for i, p in enumerate(probes):
            up[self.pr_dof][i] = p.dofs()
            up[self.pr_n][i] = hermite_shape(p.xi, p.h)
            up[self.pr_nx][i] = hermite_shape_dx(p.xi, p.h)
            up[self.pr_nxx][i] = hermite_shape_dxx(p.xi, p.h)
        up[self.rec_drop] = _padded(m.recorded_droppers, (max(self.n_rec_drop, 1),))
        up[self.sup] = _padded(m.support_cw, (max(self.n_sup, 1),))
        return up

    # ------------------------------------------------------------------ state transfer

    def _state_fields(self) -> dict:
        """The fields that hold the lanes' states and scheduling, by name (one transfer)."""
        return {"v": self.v, "vd": self.vd, "a": self.a, "g": self.g, "q": self.q,
                "qd": self.qd, "qa": self.qa, "qg": self.qg, "down": self.down,
                "slack": self.slack, "contact": self.contact, "status": self.status,
                "active": self.active, "fresh": self.fresh, "front": self.front,
                "front_next": self.front_next, "cut": self.cut, "srows": self.srows,
                "frozen_at": self.frozen_at, "fx": self.fx, "x": self.x, "vt": self.vt,
                "vdt": self.vdt, "restored": self.restored}

    def load_state(self, state: State | list[State]) -> None:
        """Set the state of every lane (one State per lane, or one for a single lane)."""
        states = [state] if isinstance(state, State) else list(state)
        if len(states) != self.lanes:
            raise ValueError(f"{len(states)} states for {self.lanes} lanes")
        n, pad = self.n, PAD
        names = self._state_fields()
        # zeros where nothing is set: a fresh section's rows read zeros
        up = {name: np.zeros(shape) if np.issubdtype(dtype, np.floating)
              else np.zeros(shape, dtype=np.int32)
              for name, (shape, dtype) in self._state_shapes.items()}
        up["frozen_at"][:] = -1
        for lane, s in enumerate(states):
            for name, q in (("v", "q"), ("vd", "qd"), ("a", "qa"), ("g", "qg")):
                up[name][lane, pad:pad + n] = getattr(s, name)[:n]  # catenary, then pantographs
                up[q][lane, : self.np_] = getattr(s, name)[n:n + MAX_LEVELS * self.np_].reshape(
                    self.np_, MAX_LEVELS)
            up["down"][lane, : self.np_] = s.flags.damper_down
            up["contact"][lane, : self.np_ * NCH] = s.flags.contact.reshape(-1)
            up["slack"][lane, : self.nd] = s.flags.slack
            up["status"][lane] = 0
            up["status"][lane, Status.STEP], up["status"][lane, Status.ERROR_STEP] = s.step, -1
            # a section in motion is active; the kernel activates the others when a
            # pantograph comes near, and freezes them when they come to rest
            for sec in self.model.sections:
                r0, r1 = sec.rows
                if np.any(s.v[r0:r1]) or np.any(s.vd[r0:r1]) or np.any(s.a[r0:r1]):
                    up["active"][lane, sec.index] = 1
            up["fresh"][lane] = 1 - up["active"][lane]
            if s.schedule is not None and len(s.schedule.active) == self.nsec:
                sch = s.schedule  # the scheduling comes with the state
                up["active"][lane], up["fresh"][lane] = sch.active, sch.fresh
                up["front"][lane] = np.where(sch.front > 0, sch.front + self.sec_first, 0)
                up["frozen_at"][lane] = sch.frozen_at
                up["status"][lane, Status.SECTION_STEPS] = int(sch.section_steps)
                up["srows"][lane] = float(sch.row_steps)
                up["restored"][lane] = 1
        up["front_next"] = up["front"].copy()
        self._state_io.upload([up[name] for name in names])
        self._status = up["status"].copy()
        self._locate_all()

    def _lane_state(self) -> dict:
        """Every lane's state and scheduling arrays, by name (one launch)."""
        return dict(zip(self._state_fields(), self._state_io.download(), strict=True))

    def state(self, lane: int = 0) -> State:
        """Copy one lane's current state back to numpy (for checks and checkpoints)."""
        n, npn, ns = self.n, self.np_, self.nsec
        sl = slice(PAD, PAD + n)
        arr = self._lane_state()
        flags = Flags(arr["slack"][lane, : self.nd].astype(bool),
                      arr["contact"][lane, : npn * NCH].reshape(npn, NCH).astype(bool),
                      arr["down"][lane, :npn].astype(bool))
        front = arr["front"][lane, :ns]
        schedule = Schedule(arr["active"][lane, :ns].copy(), arr["fresh"][lane, :ns].copy(),
                            np.where(front > 0, front - self.sec_first, 0),
                            arr["frozen_at"][lane, :ns].copy(),
                            np.int64(arr["status"][lane, Status.SECTION_STEPS]),
                            np.float64(arr["srows"][lane, 0]))
        return State(int(arr["status"][lane, Status.STEP]),
                     *(np.concatenate([arr[name][lane, sl], arr[q][lane, :npn].ravel()])
                       for name, q in (("v", "q"), ("vd", "qd"), ("a", "qa"), ("g", "qg"))),
                     flags, schedule=schedule)

    def active_sections(self, lane: int = 0) -> np.ndarray:
        """Which sections are being stepped (0/1 per section)."""
        return self._lane_state()["active"][lane, : self.nsec].copy()

    def frozen_sections(self, lane: int = 0) -> dict[int, int]:
        """{section: step of its last freeze} for the sections frozen since the state was loaded
        (a frozen section a later train reaches is stepped again)."""
        at = self._lane_state()["frozen_at"][lane, : self.nsec]
        return {int(k): int(v) for k, v in enumerate(at) if v >= 0}

    def fronts(self, lane: int = 0) -> np.ndarray:
        """Per section: how many of its rows an entering section is stepped on (0: all rows)."""
        front = self._lane_state()["front"][lane, : self.nsec]
        return np.where(front > 0, front - self.sec_first, 0)

    def cut_shares(self, lane: int = 0) -> np.ndarray:
        """Per section: the share of its rows above the interface of the cut in use."""
        return np.asarray(self.cuts)[self._lane_state()["cut"][lane, : self.nsec]]

    def section_steps(self, lane: int = 0) -> int:
        """Section-steps done since the state was loaded (an entering section stepped on part
        of its rows counts as one)."""
        return int(self._status[lane, Status.SECTION_STEPS])

    def row_steps(self, lane: int = 0) -> float:
        """Row-steps done since the state was loaded (the measure of the scheduling: an entering
        section counts only the rows it was stepped on)."""
        return float(self._lane_state()["srows"][lane, 0])

    # ------------------------------------------------------------------ kernel helpers

    @ti.func
    def _zget(self, lane: ti.i32, slot: ti.i32, row: ti.i32) -> ti.f64:
        """Entry ``row`` of stored column ``slot``: droppers (shared) first, then channels."""
        val = 0.0
        if slot < self.nd:
            if row >= self.dlo[slot] and row < self.dhi[slot]:
                val = self.dwin[slot, row - self.dlo[slot]]
        else:
            ch = slot - self.nd
            if row >= self.clo[lane, ch] and row < self.chi[lane, ch]:
                val = self.cwin[lane, ch, row - self.clo[lane, ch]]
        return val

    @ti.func
    def _elem_dofs(self, e: ti.i32) -> ti.math.ivec4:
        return ti.math.ivec4(4 * e, 4 * e + 1, 4 * e + 4, 4 * e + 5)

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
            if self.fixed[dofs[k] + PAD] == 1:
                nvec[k] = 0.0
        return nvec

    @ti.func
    def _static_height(self, lane: ti.i32, ch: ti.i32, t: ti.f64) -> ti.f64:
        hx = self._xi(lane, ch, t)
        h, xi = hx[0], hx[1]
        e = self.elem[lane, ch]
        return ((1.0 - 3.0 * xi**2 + 2.0 * xi**3) * self.v0[e]
                + h * (xi - 2.0 * xi**2 + xi**3) * self.th0[e]
                + (3.0 * xi**2 - 2.0 * xi**3) * self.v0[e + 1]
                + h * (-(xi**2) + xi**3) * self.th0[e + 1])

    @ti.func
    def _wire_height(self, lane: ti.i32, ch: ti.i32, t: ti.f64, vec: ti.template()) -> ti.f64:
        """Absolute CW height under channel ch: static shape plus the displacement ``vec``."""
        nv = self._shape(lane, ch, t)
        dofs = self._elem_dofs(self.elem[lane, ch])
        wire = self._static_height(lane, ch, t)
        for kk in ti.static(range(4)):
            wire += nv[kk] * vec[lane, dofs[kk] + PAD]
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
    def _u_dot_x(self, lane: ti.i32, slot: ti.i32, t1: ti.f64) -> ti.f64:
        """u_slot^T x for the solution vector x."""
        s = 0.0
        if slot < self.nd:
            s = self.x[lane, self.d_mw[slot] + PAD] - self.x[lane, self.d_cw[slot] + PAD]
        else:
            ch = slot - self.nd
            nv = self._shape(lane, ch, t1)
            dofs = self._elem_dofs(self.elem[lane, ch])
            for k in ti.static(range(4)):
                s += nv[k] * self.x[lane, dofs[k] + PAD]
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
            for k in ti.static(range(4)):
                s += nv[k] * self._zget(lane, slot_j, dofs[k])
        return s

    @ti.func
    def _a_at(self, lane: ti.i32, row: ti.i32, k: ti.i32) -> ti.f64:
        """Catenary acceleration at a row for the current active set of size k."""
        s = self.x[lane, row + PAD]
        for j in range(k):
            s += self.mu[lane, j] * self._zget(lane, self.act[lane, j], row)
        return s

    @ti.func
    def _contact_column(self, lane: ti.i32, ch: ti.i32, t1: ti.f64):
        """z = D0^-1 N for channel ch on a window around the contact element."""
        nv = self._shape(lane, ch, t1)
        dofs = self._elem_dofs(self.elem[lane, ch])
        r0 = dofs[0]
        lo = ti.max(0, ti.min(r0 - self.half_width, self.n - self.wlen))
        hi = lo + self.wlen
        for i in range(lo - PAD, hi + PAD):
            if i + PAD >= 0 and i + PAD < self.n + 2 * PAD:
                self.wy[lane, i + PAD] = 0.0
        for k in ti.static(range(4)):
            self.wy[lane, dofs[k] + PAD] = nv[k]
        # D0 is block diagonal: outside the section the column is exactly zero
        s = self.csec[lane, ch]
        g0, g1 = ti.max(lo + PAD, self._row0(s)), ti.min(hi + PAD, self._row1(s))
        sh = self._shift(s)
        banded.forward(self.fwd, self.wy, lane, r0 + PAD, g1, sh)
        banded.backward(self.fwd, self.bwd, self.wy, lane, g0, g1, sh)
        for i in range(lo, hi):
            self.cwin[lane, ch, i - lo] = self.wy[lane, i + PAD]
        self.clo[lane, ch] = lo
        self.chi[lane, ch] = hi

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
        r = PAD
        if ti.static(self.nsec > 1):
            r = self.sec_r[s][0] + PAD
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
        r = PAD + self.n
        if ti.static(self.nsec > 1):
            r = self.sec_r[s][1] + PAD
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

    # ------------------------------------------------------------------ the step

    @ti.func
    def _mid(self, lane: ti.i32, s: ti.i32) -> ti.i32:
        """First padded interface row of section s at the cut in use (where its halves meet)."""
        m = self.mid0 + PAD
        if ti.static(self.nsec > 1):
            m = self.sec_m[s, self.cut[lane, s]] + PAD
        return m

    @ti.func
    def _middle_row(self, s: ti.i32) -> ti.i32:
        """First padded interface row of section s's middle cut."""
        m = self.mid0 + PAD
        if ti.static(self.nsec > 1):
            m = self.sec_m[s, 0] + PAD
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
        """Top half of a section, padded rows [a, m), in one pass: predictors (HB rows ahead,
        stored for rows [a, m + HB)), right-hand side, forward sweep; then the raw right-hand
        side of the interface rows [m, m + HB) (their predictors ahead are the bottom half's,
        recomputed here in registers, not stored), if ``tail``. Without the tail it is the
        forward pass of an entering section's rows [a, m) (x is left zero from m on).

        Branch-free: rows before the section enter the window as zeros, where K and C are
        exactly zero (D0 is block diagonal)."""
        wv = ti.Vector.zero(ti.f64, BW)
        wd = ti.Vector.zero(ti.f64, BW)
        for k in ti.static(range(HB)):
            pr = self._predict(lane, a + k, c_v, c_a)
            self.vt[lane, a + k] = pr[0]
            self.vdt[lane, a + k] = pr[1]
            wv[HB + 1 + k] = pr[0]
            wd[HB + 1 + k] = pr[1]
        regs = ti.Vector.zero(ti.f64, HB)
        for i in range(a, m):
            pr = self._predict(lane, i + HB, c_v, c_a)
            self.vt[lane, i + HB] = pr[0]
            self.vdt[lane, i + HB] = pr[1]
            banded.shift_in(wv, pr[0])
            banded.shift_in(wd, pr[1])
            self.x[lane, i] = banded.sweep_row(self.fwd, self.fwd, i + sh,
                                               self._rhs(lane, i, i + sh, wv, wd), regs)
        if ti.static(tail):
            for k in ti.static(range(HB)):
                pr = self._predict(lane, m + k + HB, c_v, c_a)
                banded.shift_in(wv, pr[0])
                banded.shift_in(wd, pr[1])
                self.x[lane, m + k] = self._rhs(lane, m + k, m + k + sh, wv, wd)

    @ti.func
    def _forward_bottom(self, lane: ti.i32, c0: ti.i32, b: ti.i32, sh: ti.i32, c_v: ti.f64,
                        c_a: ti.f64):
        """Bottom half, padded rows [c0, b), last row first, with the bottom-up factor:
        predictors HB rows behind (stored for rows [c0, b)), right-hand side, sweep. Rows after
        the section enter the window as zeros."""
        wv = ti.Vector.zero(ti.f64, BW)
        wd = ti.Vector.zero(ti.f64, BW)
        for k in ti.static(range(HB)):
            pr = self._predict(lane, b - HB + k, c_v, c_a)
            self.vt[lane, b - HB + k] = pr[0]
            self.vdt[lane, b - HB + k] = pr[1]
            wv[k] = pr[0]
            wd[k] = pr[1]
        regs = ti.Vector.zero(ti.f64, HB)
        for rr in range(b - c0 - HB):
            self._bottom_row(lane, b - 1 - rr, 1, sh, c_v, c_a, wv, wd, regs)
        for k in ti.static(range(HB)):  # the last HB rows: predictors behind are the interface's
            self._bottom_row(lane, c0 + HB - 1 - k, 0, sh, c_v, c_a, wv, wd, regs)

    @ti.func
    def _bottom_row(self, lane: ti.i32, i: ti.i32, store: ti.template(), sh: ti.i32, c_v: ti.f64,
                    c_a: ti.f64, wv: ti.template(), wd: ti.template(), regs: ti.template()):
        """Row i of the bottom pass; the predictors of row i - HB are stored if ``store``."""
        pr = self._predict(lane, i - HB, c_v, c_a)
        if ti.static(store):
            self.vt[lane, i - HB] = pr[0]
            self.vdt[lane, i - HB] = pr[1]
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
        t = ti.Vector.zero(ti.f64, HB)
        for j in ti.static(range(HB)):
            acc = self.x[lane, m + j]
            for i in ti.static(range(HB)):
                acc -= self.tw[s, c, 0, j, i] * self.x[lane, m - HB + i] \
                    + self.tw[s, c, 1, j, i] * self.x[lane, m + HB + i]
            t[j] = acc
        for j in ti.static(range(HB)):
            acc = 0.0
            for i in ti.static(range(HB)):
                acc += self.tw[s, c, 2, j, i] * t[i]
            self.x[lane, m + j] = acc

    @ti.func
    def _update_rows(self, lane: ti.i32, slot: ti.i32, a: ti.i32, b: ti.i32, sh: ti.i32,
                     track: ti.template()) -> ti.i32:
        """Padded rows [a, b): a, v, vd and the history term g = (alpha g - M a) / (1 + alpha),
        with the accelerations of rows i-HB..i+HB in a register window (the solution x is final
        everywhere, so the window may reach into the other half; M is zero across sections).
        The largest displacement and velocity go to ``sec_vmax[slot]`` for the freeze test.
        Returns the last row whose a, v or vd exceeds FRONT_TOL if ``track`` (else a - 1)."""
        alpha, bb, gg = self.prm[Setting.ALPHA], self.prm[Setting.BETA_DT2], self.prm[Setting.GAMMA_DT]
        wa = ti.Vector.zero(ti.f64, BW)
        for k in ti.static(range(BW)):
            wa[k] = self.x[lane, a - 1 - HB + k]
        vmax, vdmax = 0.0, 0.0
        last = a - 1
        for i in range(a, b):
            banded.shift_in(wa, self.x[lane, i + HB])
            ai = wa[HB]
            self.a[lane, i] = ai
            vi = self.vt[lane, i] + bb * ai
            vdi = self.vdt[lane, i] + gg * ai
            self.v[lane, i] = vi
            self.vd[lane, i] = vdi
            if ti.static(track):
                if ti.max(ti.abs(ai), ti.abs(vi), ti.abs(vdi)) > FRONT_TOL:
                    last = i
            even = 1.0 - ((i - PAD) & 1)  # displacement DOFs (the others are rotations)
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
                    self._forward_bottom(lane, m + HB, self._row1(s), self._shift(s), cf[0], cf[1])

    @ti.func
    def _backward_half(self, lane: ti.i32, half: ti.i32):
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                m = self._mid(lane, s)
                f = self.front[lane, s]
                if f > 0:
                    if half == 1:  # x is zero from the front on: the truncated system's solution
                        banded.backward(self.fwd, self.bwd, self.x, lane, self._row0(s), f,
                                        self._shift(s))
                elif half == 0:
                    banded.backward(self.fwd, self.bwd, self.x, lane, self._row0(s), m,
                                    self._shift(s))
                else:
                    banded.backward_up(self.rf, self.rb, self.x, lane, m + HB, self._row1(s),
                                       self._shift(s))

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
                    self._update_rows(lane, 2 * s, self._row0(s), m + HB, self._shift(s), False)
                else:
                    self._update_rows(lane, 2 * s + 1, m + HB, self._row1(s), self._shift(s),
                                      False)

    @ti.func
    def _front_rows(self, s: ti.i32, f: ti.i32) -> ti.i32:
        """The front to step an entering section s up to: f, or 0 (every row, the twisted step)
        once f reaches its interface."""
        out = f
        if f + HB > self._middle_row(s):
            out = 0
        return out

    @ti.func
    def _prologue(self, lane: ti.i32):
        """Sections a pantograph reaches in this step start moving now (they were at rest);
        the step's point loads."""
        n = self.n
        alpha, dt = self.prm[Setting.ALPHA], self.prm[Setting.DT]
        t1 = (self.status[lane, Status.STEP] + 1) * dt
        for p in range(self.np_):
            self._update_channels(lane, p, t1)
        for s in range(self.nsec):
            if self.active[lane, s] == 0 and self._reachable(lane, s, t1) == 1:
                self.active[lane, s] = 1
                if self.fresh[lane, s] == 1:  # at rest: stepped up to a front ahead of the heads
                    self.fresh[lane, s] = 0
                    self.front[lane, s] = self._row0(s) + 1
        # an entering section's front stays a margin ahead of every head on it
        for ch in range(self.np_ * NCH):
            s = self.csec[lane, ch]
            if s >= 0:
                if self.front[lane, s] > 0:
                    dofs = self._elem_dofs(self.elem[lane, ch])
                    self.front[lane, s] = self._front_rows(
                        s, ti.max(self.front[lane, s], dofs.max() + 1 + PAD + self.front_margin))
        if ti.static(self.nsec > 1):
            self._choose_cuts(lane)
        for i in range(self.nl):
            d = self.l_dof[i]
            if d < n:
                self.fx[lane, d + PAD] += (1.0 + alpha) * self._load_value(lane, i, t1)

    @ti.func
    def _middle(self, lane: ti.i32):
        """Between the forward sweeps: loads cleared, the interfaces solved."""
        for i in range(self.nl):
            d = self.l_dof[i]
            if d < self.n:
                self.fx[lane, d + PAD] = 0.0
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                f = self.front[lane, s]
                if f > 0:
                    self.srows[lane, 0] += ti.cast(f - self._row0(s), ti.f64)
                else:
                    self._interface(lane, s)
                    self.srows[lane, 0] += ti.cast(self._row1(s) - self._row0(s), ti.f64)
                self.status[lane, Status.SECTION_STEPS] += 1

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

    @ti.func
    def _constraints(self, lane: ti.i32) -> ti.i32:
        """Pantographs, contact and slack droppers: the active-set iteration on the base solution
        x, then x += Z mu. Returns the iterations taken."""
        alpha, dt = self.prm[Setting.ALPHA], self.prm[Setting.DT]
        bb, gg = self.prm[Setting.BETA_DT2], self.prm[Setting.GAMMA_DT]
        kc = self.lprm[lane, CONTACT_STIFFNESS]
        step = self.status[lane, Status.STEP]
        t1 = (step + 1) * dt
        # pantograph predictors (their contact columns are ready: ``_contact_columns``)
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
                            mw, cw = self.d_mw[d] + PAD, self.d_cw[d] + PAD
                            fl = self.d_f0[d] + self.d_kd[d] * (self.vt[lane, mw] - self.vt[lane, cw]) \
                                + self.d_cd[d] * (self.vdt[lane, mw] - self.vdt[lane, cw])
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
                for c in ti.static(range(NCH)):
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
                    for c in ti.static(range(NCH)):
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
                        stretch = (self.vt[lane, mw + PAD] + bb * amw) \
                            - (self.vt[lane, cw + PAD] + bb * acw)
                        rate = (self.vdt[lane, mw + PAD] + gg * amw) \
                            - (self.vdt[lane, cw + PAD] + gg * acw)
                        fl = self.d_f0[d] + self.d_kd[d] * stretch + self.d_cd[d] * rate
                        new = 1 if fl < 0.0 else 0
                        if new != self.slack[lane, d]:
                            changed = 1
                            self.slack[lane, d] = new
            for p in range(self.np_):
                na = 0.0
                m = 0
                wires = ti.math.vec2(0.0, 0.0)
                for c in ti.static(range(NCH)):
                    ch = p * NCH + c
                    if self.csec[lane, ch] >= 0:
                        nv = self._shape(lane, ch, t1)
                        dofs = self._elem_dofs(self.elem[lane, ch])
                        wire = self._static_height(lane, ch, t1)
                        nac = 0.0
                        for kk in ti.static(range(4)):
                            ar = self._a_at(lane, dofs[kk], k)
                            nac += nv[kk] * ar
                            wire += nv[kk] * (self.vt[lane, dofs[kk] + PAD] + bb * ar)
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
                for c in ti.static(range(NCH)):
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
                        self.fc_ch[lane, ch] = kc * pen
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
                s, hi = self.csec[lane, slot - self.nd], self.chi[lane, slot - self.nd]
            if self.front[lane, s] > 0:
                self.front[lane, s] = ti.max(self.front[lane, s], hi + PAD + HB)
            if slot < self.nd:
                for r in range(self.dlo[slot], self.dhi[slot]):
                    self.x[lane, r + PAD] += self.mu[lane, j] * self.dwin[slot, r - self.dlo[slot]]
            else:
                ch = slot - self.nd
                for r in range(self.clo[lane, ch], self.chi[lane, ch]):
                    self.x[lane, r + PAD] += self.mu[lane, j] * self.cwin[lane, ch,
                                                                          r - self.clo[lane, ch]]
        return it

    @ti.func
    def _epilogue(self, lane: ti.i32):
        """After the update passes: the pantographs' update, freezes, the step count."""
        alpha, dt = self.prm[Setting.ALPHA], self.prm[Setting.DT]
        bb, gg = self.prm[Setting.BETA_DT2], self.prm[Setting.GAMMA_DT]
        step = self.status[lane, Status.STEP]
        t1 = (step + 1) * dt
        for p in range(self.np_):
            self.q[lane, p] = self.qt[lane, p] + bb * self.ap[lane, p]
            self.qd[lane, p] = self.qdt[lane, p] + gg * self.ap[lane, p]
            self.qa[lane, p] = self.ap[lane, p]
            self.qg[lane, p] = (alpha * self.qg[lane, p] - self.pm[lane, p] @ self.ap[lane, p]) \
                / (1.0 + alpha)
        for s in range(self.nsec):
            # a section no pantograph is on is frozen once its motion has decayed (or, if
            # asked, once every pantograph is freeze_behind_m past its end, or has left its
            # service and cannot reach its wire)
            if self.active[lane, s] == 1 and self.iprm[Switch.SCHEDULE] == 1 and self.sec_always[s] == 0:
                gone = 0
                if self.iprm[Switch.FREEZE_OUT_OF_SERVICE] == 1:
                    gone = self._out_of_service(lane, s, t1)
                if gone == 1 or self._near(lane, s, t1) == 0:
                    vmax = ti.max(self.sec_vmax[lane, 2 * s], self.sec_vmax[lane, 2 * s + 1])
                    vdmax = ti.max(self.sec_vdmax[lane, 2 * s], self.sec_vdmax[lane, 2 * s + 1])
                    at_rest = vmax < self.prm[Setting.FREEZE_DISPLACEMENT] \
                        and vdmax < self.prm[Setting.FREEZE_VELOCITY]
                    if gone == 1 or at_rest \
                            or (self.prm[Setting.FREEZE_BEHIND] >= 0.0 and self._behind(lane, s, t1) == 1):
                        self.active[lane, s] = 0
                        self.frozen_at[lane, s] = step + 1
                        self.front_next[lane, s] = 0
            if self.front[lane, s] > 0:
                self.front[lane, s] = self.front_next[lane, s]
        self.status[lane, Status.STEP] = step + 1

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
            uplift = self.v[lane, self.sup[i] + PAD]
            self.samples[lane, row, ti.static(self.col["support_uplift"]) + i] = uplift
        for i in range(self.n_points):
            dofs = self.pr_dof[i]
            nv = self.pr_n[i]
            dsp, vel, acc = 0.0, 0.0, 0.0
            for k in ti.static(range(4)):
                dsp += nv[k] * self.v[lane, dofs[k] + PAD]
                vel += nv[k] * self.vd[lane, dofs[k] + PAD]
                acc += nv[k] * self.a[lane, dofs[k] + PAD]
            self.samples[lane, row, ti.static(self.col["point_displacement"]) + i] = dsp
            self.samples[lane, row, ti.static(self.col["point_velocity"]) + i] = vel
            self.samples[lane, row, ti.static(self.col["point_acceleration"]) + i] = acc
        for i in range(self.n_rec_drop):
            d = self.rec_drop[i]
            cw, mw = self.d_cw[d] + PAD, self.d_mw[d] + PAD
            fl = self.d_f0[d] + self.d_kd[d] * (self.v[lane, mw] - self.v[lane, cw]) \
                + self.d_cd[d] * (self.vd[lane, mw] - self.vd[lane, cw])
            taut = 1 - self.slack[lane, d]
            self.samples[lane, row, ti.static(self.col["dropper_force"]) + i] = ti.max(fl, 0.0) * taut
            self.samples[lane, row, ti.static(self.col["dropper_slack"]) + i] = self.slack[lane, d]
        for i in range(self.n_strain):
            j = self.n_points + i
            dofs = self.pr_dof[j]
            curv, slope = 0.0, 0.0
            for k in ti.static(range(4)):
                curv += self.pr_nxx[j][k] * self.v[lane, dofs[k] + PAD]
                slope += self.pr_nx[j][k] * self.v[lane, dofs[k] + PAD]
            strain = -curv * self.prm[Setting.STRAIN_DISTANCE] + 0.5 * slope * slope
            self.samples[lane, row, ti.static(self.col["strain"]) + i] = strain
        count = 0
        for d in range(self.nd):
            count += self.slack[lane, d]
        self.samples[lane, row, ti.static(self.col["slack_count"])] = count
        self.samples[lane, row, ti.static(self.col["iterations"])] = iterations

    @ti.func
    def _step_force(self, lane: ti.i32, p: ti.i32) -> ti.f64:
        total = 0.0
        for c in ti.static(range(NCH)):
            total += self.fc_ch[lane, p * NCH + c]
        return total

    @ti.func
    def _sync(self, split: ti.i32, count: ti.i32, spin_yield: ti.i32) -> ti.i32:
        """Barrier of the two threads of a split step (a spin on an atomic counter; Taichi has no
        barrier in CPU kernels). Returns the barriers passed. No-op when not split. A wait of
        more than ``spin_yield`` polls (SPIN_YIELD) means the partner thread lost its core to
        another process: the flag makes thread 0 end the launch at the next step (``threads``)."""
        out = count
        if split == 1:
            ti.atomic_add(self.bar[0], 1)
            target = 2 * (count + 1)
            polls = 0
            while ti.atomic_add(self.bar[0], 0) < target:
                polls += 1
                if polls == spin_yield:
                    self.bar[1] = 1
            out = count + 1
        return out

    @ti.func
    def _halves(self, lane: ti.i32, me: ti.i32, split: ti.i32, phase: ti.template()):
        """Phase 0 (forward), 1 (backward) or 2 (update) of this thread's half, or of both halves
        in turn when the step is not split."""
        for half in range(2):
            if split == 0 or half == me:
                if ti.static(phase == 0):
                    self._forward_half(lane, half)
                if ti.static(phase == 1):
                    self._backward_half(lane, half)
                if ti.static(phase == 2):
                    self._update_half(lane, half)

    @ti.func
    def _run(self, lane: ti.i32, me: ti.i32, split: ti.i32, k0: ti.i32, n_steps: ti.i32,
             spin_yield: ti.i32):
        """Steps k0 .. n_steps - 1 of the launch's buffer, of one lane, by thread ``me`` of 1
        (split = 0) or 2 (split = 1); two threads stop early, at a step boundary, once a barrier
        spun too long (status column 6 says so).

        Split: each thread sweeps its half of every stepped section (the twisted factor); thread
        0 alone does the serial parts (loads, interfaces, the constraints, freezes, output)
        between barriers. Unsplit, thread 0 does both halves in turn: same arithmetic, so the
        results do not depend on the number of threads."""
        nb = 0
        it = 0
        if me == 0:
            self.status[lane, Status.GAVE_UP] = 0
            if k0 == 0:
                self.status[lane, Status.SAMPLES] = 0
        for k in range(k0, n_steps):
            if me == 0:
                go = 0
                if self.status[lane, Status.ERROR] == StepError.NONE \
                        and self.status[lane, Status.STEP] < self.liprm[lane, LaneSetting.N_STEPS]:
                    go = 1
                    if split == 1 and self.bar[1] == 1:
                        go = 2
                        self.status[lane, Status.GAVE_UP] = 1
                    else:
                        self._prologue(lane)
                self.go[lane] = go
            nb = self._sync(split, nb, spin_yield)
            if self.go[lane] == 2:
                break
            if self.go[lane] == 1:
                self._halves(lane, me, split, 0)
                nb = self._sync(split, nb, spin_yield)
                if me == 0:
                    self._middle(lane)
                if me == split:  # the second thread, or the only one
                    self._contact_columns(lane)
                nb = self._sync(split, nb, spin_yield)
                self._halves(lane, me, split, 1)
                nb = self._sync(split, nb, spin_yield)
                if me == 0:
                    it = self._constraints(lane)
                nb = self._sync(split, nb, spin_yield)
                self._halves(lane, me, split, 2)
                nb = self._sync(split, nb, spin_yield)
                if me == 0:
                    self._epilogue(lane)
                    for p in range(self.np_):
                        self.fc_steps[lane, k, p] = self._step_force(lane, p)
                    if self.status[lane, Status.STEP] % self.liprm[lane, LaneSetting.SAMPLE_EVERY] == 0:
                        self._record(lane, self.status[lane, Status.SAMPLES], it)
                        self.status[lane, Status.SAMPLES] += 1

    @ti.kernel
    def _advance(self, k0: ti.i32, n_steps: ti.i32, split: ti.i32, spin_yield: ti.i32):
        """Advance every lane by the launch buffer's steps k0 .. n_steps - 1 (a lane stops at its
        own end or on an error); ``split``: one lane's step on two threads."""
        # Taichi's CPU backend hands a parallel loop out in blocks of CPU_BLOCK iterations
        # (loop_config(block_dim) is not honoured there), so worker w is iteration w * CPU_BLOCK:
        # one per block, the blocks spread over the threads. Several lanes: a worker per lane.
        # One lane: two workers, the halves of a split step (the second idles unless split).
        for task in range(ti.static(max(self.lanes, 2)) * CPU_BLOCK):
            if task % CPU_BLOCK == 0:
                w = task // CPU_BLOCK
                lane, me = w, 0
                if ti.static(self.lanes == 1):
                    lane, me = 0, w
                if me == 0 or split == 1:
                    self._run(lane, me, split, k0, n_steps, spin_yield)

    @ti.kernel
    def _record_now(self):
        for lane in range(self.lanes):
            self._record(lane, 0, 0)

    @ti.kernel
    def _contact_force_now(self):
        for lane in range(self.lanes):
            t = self.status[lane, Status.STEP] * self.prm[Setting.DT]
            for p in range(self.np_):
                for c in ti.static(range(NCH)):
                    ch = p * NCH + c
                    self.fc_ch[lane, ch] = 0.0
                    if self.contact[lane, ch] == 1 and self.csec[lane, ch] >= 0:
                        wire = self._wire_height(lane, ch, t, self.v)
                        self.fc_ch[lane, ch] = self.lprm[lane, CONTACT_STIFFNESS] * (
                            self.head_base[lane, p] + self.q[lane, p][0] - wire)
                self.fc_steps[lane, 0, p] = self._step_force(lane, p)

    # ------------------------------------------------------------------ public

    def initial_sample(self, lane: int = 0) -> tuple[np.ndarray, np.ndarray]:
        return self.initial_samples()[lane]

    def initial_samples(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(first sample row, contact forces) of every lane at its current step."""
        self._contact_force_now()
        self._record_now()
        samples, fc = self._output_io.download()
        return [(samples[lane, :1].copy(), fc[lane, :1, : self.np_].copy())
                for lane in range(self.lanes)]

    def advance(self, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Advance up to chunk_steps steps; returns lane 0's (samples, per-step contact forces)."""
        return self.advance_lanes(n_steps)[0]

    def advance_lanes(self, n_steps: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Advance every lane up to n_steps; (samples, per-step contact forces) of each lane."""
        if n_steps > self.chunk_steps:
            raise ValueError("n_steps exceeds the buffer")
        status = self._status
        start = status[:, Status.STEP].copy()
        choice, k = self.thread_choice, 0
        while True:  # launches on one thread or two, chosen by measured times (bit for bit alike)
            threads, m = choice.launch(n_steps - k)
            if threads == 2:
                self.bar.fill(0)
            t0 = time.perf_counter()
            self._advance(k, k + m, 1 if threads == 2 else 0, self.spin_yield)
            seconds = time.perf_counter() - t0
            before, status = status, self._status_io.download()[0]
            self._status = status
            gave_up = bool(status[0, Status.GAVE_UP])
            done = int(status[0, Status.STEP] - before[0, Status.STEP])
            choice.record(threads, done, seconds, gave_up)
            k = k + done if gave_up else k + m
            stopped = (status[0, Status.ERROR] != StepError.NONE
                       or status[0, Status.STEP] >= self.models[0].n_steps)
            if k >= n_steps or (self.lanes == 1 and stopped):
                break
        samples, fc = self._output_io.download()
        out = []
        for lane in range(self.lanes):
            done = int(status[lane, Status.STEP] - start[lane])
            out.append((samples[lane, : status[lane, Status.SAMPLES]].copy(),
                        fc[lane, :done, : self.np_].copy()))
        return out

    def lane_error(self, lane: int) -> tuple[StepError, int]:
        """(why the lane stopped stepping, the step it happened in; -1: none)."""
        return (StepError(int(self._status[lane, Status.ERROR])),
                int(self._status[lane, Status.ERROR_STEP]))

    @property
    def error(self) -> tuple[int, int]:
        return self.lane_error(0)

    def stop_lane(self, lane: int) -> None:
        """Stop stepping a lane (code 3): its trouble was found outside the kernel."""
        if int(self._status[lane, Status.ERROR]) == StepError.NONE:
            self._status[lane, Status.ERROR] = StepError.STOPPED
            self._status[lane, Status.ERROR_STEP] = self._status[lane, Status.STEP]
            self._status_io.upload([self._status])

    def lane_step(self, lane: int) -> int:
        return int(self._status[lane, Status.STEP])

    @property
    def step_index(self) -> int:
        return self.lane_step(0)

    @property
    def max_iterations_seen(self) -> int:
        return int(self._status[:, Status.MAX_ITERATIONS].max())


def _padded(values, shape: tuple) -> np.ndarray:
    """``values`` in the leading entries of an array of ``shape`` (fields are never empty)."""
    out = np.zeros(shape, dtype=np.asarray(values).dtype if len(values) else float)
    out[: len(values)] = values
    return out


def split_step(lanes: int, threads: int | None) -> bool:
    """Whether one lane's step runs on two threads (the halves of every section).

    Only for a single lane (lanes already spread over the threads) and when the Taichi runtime
    has at least two threads; ``threads`` (``run.solver.threads``) may ask for one."""
    from . import runtime

    wanted = runtime.threads() if threads is None else threads
    return lanes == 1 and wanted >= 2 and runtime.threads() >= 2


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
            model.stations.n, len(model.sections), half_width, chunk_steps)


def shared_signature(model: Model) -> str:
    """A digest of what lanes of one batch share: catenary, statics, time step, outputs.

    Models with equal signatures may differ in speed, start, pantographs, contact stiffness,
    load amplitudes and duration.
    """
    import hashlib

    h = hashlib.sha1()
    for a in (model.mass, model.stiffness, model.damping):
        csr = sp.csr_matrix(a)
        for part in (csr.indptr, csr.indices, csr.data):
            h.update(np.ascontiguousarray(part).tobytes())
    arrays = [model.fixed, model.stations.x, model.static.contact_v, model.static.contact_theta,
              model.dropper_cw, model.dropper_mw, model.dropper_kd, model.dropper_cd,
              model.dropper_f0, model.support_cw, model.load_dof, model.load_kind,
              model.recorded_droppers]
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr((model.hht, model.probes, model.strain_probes, model.strain_distance,
                   model.max_iterations, model.n_pantographs, model.sections,
                   model.case.run.solver)).encode())
    return h.hexdigest()


_SOLVERS: dict[tuple, TaichiSolver] = {}
_MAX_CACHED = 4


def make_solver(model: Model | list[Model], chunk_steps: int,
                state: State | list[State] | None = None) -> TaichiSolver:
    """A solver for a model (or a batch of lanes), reusing compiled kernels of equal structure.

    A reused solver is re-bound, so at most one model (batch) per structure is live at a time.
    """
    models = [model] if isinstance(model, Model) else list(model)
    key = structure_key(models[0], chunk_steps) + (len(models),)
    solver = _SOLVERS.get(key)
    if solver is None:
        solver = TaichiSolver(models, chunk_steps)
        if len(_SOLVERS) >= _MAX_CACHED:
            _SOLVERS.pop(next(iter(_SOLVERS)))
        _SOLVERS[key] = solver
    else:
        solver.bind(models)
    if state is None:
        state = [initial_state(m) for m in models]
    solver.load_state(state)
    return solver
