"""The fields of the fast solver: their sizes, shapes and what each holds."""


import numpy as np

from ... import banded
from ..._taichi import ti
from ...kinds import MAX_ACTIVE, STATUS_COLUMNS, LaneSetting, Setting, Switch
from ...model import Model
from ...recording import sample_columns
from ...transfer import FieldTransfer

NCH = 2  #: contact channels per pantograph (two wires in an overlap)
ACTIVATION_MARGIN = 1.0  #: m; a pantograph this close to a section counts as on it
REACH_MARGIN = 0.1  #: m; a section is stepped from when a head on it is this close to its wire
WINDOW_TOL = 1e-18  #: relative size below which a column entry is dropped
CPU_BLOCK = 512  #: iterations per task of a parallel loop on Taichi 1.7's CPU backend (measured)
SIGNAL_STRIDE = 32  #: entries of ``bar`` between the two threads' words (cache lines of their own)
CUT_STEP = banded.CUTS[1] - banded.CUTS[0]  #: the cuts are evenly spaced from the middle
CONTACT_STIFFNESS = 0  #: the per-lane float setting (``lprm[lane, 0]``)
FRONT_TOL = 1e-15  #: m, m/s, m/s^2; motion below this counts as rest when an entering section's
#: wave front is tracked (see ``_update_rows``)


#: the products with row patterns of their own (``banded.pattern_codes``), and their tables
#: (M, K, C in the order of ``banded.full_rows``): K and C (the right-hand side), M (the update)
PRODUCT_KC, PRODUCT_M = 0, 1
PRODUCT_GROUPS = ((1, 2), (0,))

MIN_NARROW_RUN = 48  #: rows; a shorter narrow run is stored and swept as wide


def run_capacity(n: int, n_sections: int) -> tuple[int, int]:
    """(runs, band entries) the fields hold for a stitched band of n rows: at most one narrow
    run per MIN_NARROW_RUN rows, each between two wide ones, and each run's ghost rows (before
    and after it) and alignment besides the rows (``binding.band_runs``)."""
    runs = 2 * (n // MIN_NARROW_RUN + n_sections) + 8
    w = banded.STITCHED_HB + 1
    return runs, (n + 2 * w) * w + (2 * (w - 1) * w + 24) * runs


def row_table_capacity(n: int, hb: int) -> int:
    """Entries of the row tables of M, K and C for n rows (``banded.full_rows``): every row
    distinct, 2 hb + 1 entries each, and the zero row."""
    return (n + 1) * (2 * hb + 1)


class SampleLayout:
    """Column layout of the per-sample output buffer (see ``recording.sample_columns``)."""

    def __init__(self, model: Model):
        self.columns: dict[str, slice] = {}
        col = 0
        for name, width in sample_columns(model).items():
            self.columns[name] = slice(col, col + width)
            col += width
        self.width = max(col, 1)


def padded(values, shape: tuple) -> np.ndarray:
    """``values`` in the leading entries of an array of ``shape`` (fields are never empty)."""
    out = np.zeros(shape, dtype=np.asarray(values).dtype if len(values) else float)
    out[: len(values)] = values
    return out


class Fields:
    """Part of ``TaichiSolver`` (``solver``): the fields, sized for every batch of models with the
    same structure key."""

    def _allocate(self, model: Model, chunk_steps: int, lanes: int) -> None:
        """Fields sized for every batch of models with the same structure key."""
        n, nd, npn = model.n_catenary, model.n_droppers, model.n_pantographs
        self.n, self.nd, self.np_, self.lanes = n, nd, npn, lanes
        self.nsec = len(model.sections)
        self.chunk_steps = chunk_steps
        self.layout = SampleLayout(model)
        self.col = {name: sl.start for name, sl in self.layout.columns.items()}
        self.half_width = self.key[-3]
        # the band: a stitch wire's DOFs come between the stations' (``binding.band_rows``)
        self.stitched = model.band_order is not None
        # rows and shifts known only at run time (a stitched band's runs, several sections):
        # the passes bound their row indices (``banded.row``)
        self.bounded = self.stitched or self.nsec > 1
        self.hb = self.key[-4]  #: half-bandwidth (``banded``)
        self.w = self.pad = self.hb + 1  #: a band row's width; zero rows before and after
        self.bw = 2 * self.hb + 1
        self.wlen = min(2 * self.half_width + 8, n)
        npad = n + 2 * self.pad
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
        n_runs, band = run_capacity(n, self.nsec) if self.stitched else (1, npad * self.w)
        stored = max(band, row_table_capacity(n, self.hb))
        if stored >= (1 << banded.ROW_BITS):  # every row index and offset must pass banded.row
            raise ValueError(f"a band of {n} rows ({stored} stored entries) exceeds the fast path's "
                             f"{1 << banded.ROW_BITS} entries; expected a shorter line, or run "
                             "it on the reference backend (solver.backend = 'reference')")
        # M, K and C: their distinct rows in full and where each row's starts (``full_rows``)
        table = row_table_capacity(n, self.hb)  # (every row distinct)
        self.mfull, self.kcfull = vec(table), vec(2 * table)  # K and C: ``banded.paired``
        self.mrow = ivec(npad)  # each row's table code (``banded.pattern_codes``)
        self.patterns = dict(self.key[0])  # the products' row patterns (``_products``)
        # the factors: scaled (forward, backward; ``banded._scaled``) or, in a stitched band,
        # unit ones (``banded._unit``: fwd and rf alone), and the bottom-up ones of the lower
        # halves (``banded.twisted_factor``)
        scaled_only = 1 if self.stitched else band
        self.fwd, self.bwd = vec(band), vec(scaled_only)
        self.rf, self.rb = vec(band), vec(scaled_only)
        self.fixed = ivec(npad)
        ns = model.stations.n
        self.xs, self.v0, self.th0 = vec(ns), vec(ns), vec(ns)
        # stitched: the row of each station's contact-wire v; 1.0 on displacement rows
        self.srow = ivec(ns if self.stitched else 1)
        self.dispw = vec(npad if self.stitched else 1)
        # stitched: the band in runs of rows, narrow (half-bandwidth 5) or wide: (first, end,
        # wide, storage shift) in padded rows, and each section's runs [first, end)
        # (``binding.band_runs``)
        self.runs = ti.Vector.field(4, i32, shape=n_runs)
        self.sec_runs = ti.Vector.field(2, i32, shape=self.nsec)
        # per lane: the contact-wire height deviation and its slope at the stations (compiled
        # in only for cases with an [irregularity])
        self.deviated = bool(model.case.run.irregularity.any)
        self.dv, self.dth = lvec(ns if self.deviated else 1), lvec(ns if self.deviated else 1)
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
        self.tw = ti.field(f64, shape=(self.nsec, len(self.cuts), 3, self.hb, self.hb))  # P, Q, S~^-1
        self.cut = livec(self.nsec)
        self.mid0 = banded.twisted_split(0, n, hb=self.hb)  # the interface of a one-section line
        # per lane: active sections and their largest motion in the last step
        self.active = livec(self.nsec)
        self.sec_vmax, self.sec_vdmax = lvec(2 * self.nsec), lvec(2 * self.nsec)  # per half
        self.watch = livec(self.nsec)  # 1: the step's update measures it (``_prologue``)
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
        # contact columns of even steps, then of odd ones (``channels._column_slot``), and the
        # step whose columns each set holds (-1: none)
        self.cwin = ti.field(f64, shape=(nl_, 2 * p1 * NCH, self.wlen))
        self.clo, self.chi = livec(2 * p1 * NCH), livec(2 * p1 * NCH)
        self.cstep = livec(2)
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
        # polls each thread of a split step spun at each of its waits, summed (``count_waits``)
        # (no field unless counted: the step's fields keep their places)
        self.polls = ti.field(f64, shape=(2, SIGNAL_STRIDE)) if self.count_waits else None
        self.bar = ivec(3 * SIGNAL_STRIDE)  # the give-up flag (1: a wait spun too long) and the
        # words of the two threads of a split step, on cache lines of their own (``step``)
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
        self._uploads: dict = {}  # field tuple -> its FieldTransfer (``Binding._upload``)
        self._catenary = None  # the shared_signature of the catenary data in the fields
        states = self._state_fields()
        self._state_io = FieldTransfer(list(states.values()))
        self._state_shapes = {name: (s.shape, np.float64 if s.is_float else np.int32)
                              for name, s in zip(states, self._state_io.slots, strict=True)}
        self._output_io = FieldTransfer([self.samples, self.fc_steps])
        self._status_io = FieldTransfer([self.status])
        self._status = np.zeros((nl_, STATUS_COLUMNS), dtype=np.int32)  # as of the last launch
