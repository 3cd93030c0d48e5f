"""Loading a model (or a batch of lanes) into the fields: the shared catenary data once per
catenary, the lanes' parameters every time."""


import hashlib

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ... import banded
from ...elements import hermite_shape, hermite_shape_dx, hermite_shape_dxx
from ...kinds import LaneSetting, Setting, Switch
from ...mesh import CONTACT, dof
from ...model import Model
from ...threads import SPIN_YIELD, ThreadChoice
from ...transfer import FieldTransfer
from .layout import CONTACT_STIFFNESS, MIN_NARROW_RUN, PRODUCT_GROUPS, WINDOW_TOL, padded, run_capacity


class Binding:
    """Part of ``TaichiSolver`` (``solver``): loading a model (or a batch of lanes) into the
    fields: the shared catenary data once per catenary, the lanes' parameters every time."""

    def bind(self, models: Model | list[Model], states: list | None = None) -> None:
        """Load the models' data into the fields (the compiled kernels are reused), and the
        lanes' states if given (``load_state``) in the same launch."""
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
        # adaptive_threads = false: two threads whatever the waits (they never give up)
        self.spin_yield = SPIN_YIELD if sol.adaptive_threads else 2**31 - 1
        up = self._lane_parameters(models)
        if sig != self._catenary:  # a speed sweep, say, keeps the catenary's factor and columns
            up = {**self._catenary_arrays(model), **up}
            self._catenary = sig
        if states is None:
            self._upload(up)
        else:
            self.load_state(states, up)

    def _upload(self, arrays: dict) -> None:
        """Set the fields from their arrays in one launch: the catenary's data, the lanes' and
        their states together where a binding sets them all (each copy kernel costs a
        process 0.01-0.03 s to load, so a run loads one), a transfer for each set of fields."""
        io = self._uploads.get(tuple(arrays))
        if io is None:
            io = self._uploads[tuple(arrays)] = FieldTransfer(list(arrays))
        io.upload([arrays[f] for f in io.fields])

    def _catenary_arrays(self, model: Model) -> dict:
        """What the lanes share, field by field: the operators' bands and factors, the
        sections, the droppers and their columns, the output probes and the solver settings."""
        h, hb = model.hht, self.hb
        up = {}  # field -> its array, all uploaded in one launch (``transfer``)
        d0 = in_band_order(model, effective_matrix(model))
        rows = band_rows(model)  # the row of every catenary DOF
        blocks = [sec.rows for sec in model.sections]
        bands = [banded.sym_band(in_band_order(model, a), hb)
                 for a in (model.mass, model.stiffness, model.damping)]
        if self.stitched:  # the unit factors, one array for both sweeps of each half
            rf, _, iface, mids = banded.twisted_factor(d0, blocks, self.cuts, hb, unit=True)
            factors, fields = [banded.unit_band(d0, hb), rf], (self.fwd, self.rf)
        else:
            rf, rb, iface, mids = banded.twisted_factor(d0, blocks, self.cuts, hb)
            factors = [*banded.cholesky_band(d0, hb), rf, rb]
            fields = (self.fwd, self.bwd, self.rf, self.rb)
        bands += factors
        packed, shifts = banded.pack_sections(bands, blocks, hb)
        if self.stitched:  # stored run by run, narrow rows narrower
            packed, up[self.runs], up[self.sec_runs] = band_runs(
                bands, blocks, hb, mids, run_capacity(self.n, self.nsec), (1, 1, 1, -1, 1))
        for field, arr in zip(fields, packed[3:], strict=True):
            up[field] = arr
        row_hb = np.zeros(self.n + 2 * self.pad, dtype=np.int64)  # each row's half-bandwidth
        if self.stitched:
            for lo, hi, wide, _ in up[self.runs]:
                row_hb[lo:hi] = hb if wide else banded.HB
        else:
            row_hb[self.pad:self.pad + self.n] = hb
        tables, offsets = banded.full_rows(bands[:3], row_hb, hb)
        up[self.mrow] = banded.pattern_codes(tables, offsets, row_hb, self.patterns,
                                             PRODUCT_GROUPS)
        up[self.mfull] = padded(tables[0], self.mfull.shape)
        up[self.kcfull] = padded(banded.paired(tables[1], tables[2]), self.kcfull.shape)
        up[self.mshift] = shifts
        first = shifts + np.array([r0 for r0, _ in blocks])  # packed first row of each section
        self.shared_sections = len(blocks) - len(np.unique(first))  # read another's rows
        up[self.tw], up[self.sec_m] = iface, mids
        fixed = np.zeros(self.n + 2 * self.pad, dtype=np.int32)
        fixed[rows[model.fixed] + self.pad] = 1
        up[self.fixed] = fixed
        if self.stitched:  # where each station's rows start; which rows are displacements
            up[self.srow] = rows[dof(np.arange(model.stations.n), CONTACT)]
            disp = np.zeros(self.n + 2 * self.pad)
            disp[rows + self.pad] = ~model.dof_rotation
            up[self.dispw] = disp
        up[self.xs], up[self.v0] = model.stations.x, model.static.contact_v
        up[self.th0] = model.static.contact_theta
        secs = model.sections
        up[self.sec_r] = np.array([sec.rows for sec in secs])
        up[self.sec_st] = np.array([sec.stations for sec in secs])
        up[self.sec_d] = np.array([sec.droppers for sec in secs])
        up[self.sec_x] = np.array([(sec.x0, sec.x1) for sec in secs], dtype=float)
        up[self.sec_service_end] = np.array([sec.service[1] for sec in secs], dtype=float)
        self.sec_first = np.array([sec.rows[0] for sec in secs]) + self.pad  # first padded rows
        always = np.zeros(self.nsec, dtype=np.int32)
        moving = len(model.load_dof) - model.balanced_loads  # (the rest hold the statics)
        load_rows = catenary_rows(model, model.load_dof)
        #: sections whose droppers a sample's lengths leave slack in the static state: stepped
        #: on every row once reached (the loads that hold those droppers slack at rest balance
        #: their corrections only where both are swept: a front ahead of the heads set them
        #: moving, 70 mm of uplift in a run whose pantograph touched nothing)
        self.sec_no_front = np.zeros(self.nsec, dtype=np.int32)
        for i, d in enumerate(load_rows):
            held = i >= moving and model.load_params[i, 0] != 0.0  # (0 N: a taut dropper's)
            for sec in secs:
                if sec.rows[0] <= d < sec.rows[1] and (i < moving or held):
                    (always if i < moving else self.sec_no_front)[sec.index] = 1
        up[self.sec_always] = always
        nd1 = max(self.nd, 1)
        d_sec = np.zeros(nd1, dtype=np.int32)
        for sec in secs:
            d_sec[sec.droppers[0]:sec.droppers[1]] = sec.index
        up[self.d_sec] = d_sec
        for field, arr in ((self.d_cw, rows[model.dropper_cw]), (self.d_mw, rows[model.dropper_mw]),
                           (self.d_kd, model.dropper_kd), (self.d_cd, model.dropper_cd),
                           (self.d_f0, model.dropper_f0)):
            up[field] = padded(arr, (nd1,))
        up[self.dwin], up[self.dlo], up[self.dhi] = self._dropper_columns(d0)
        nl1 = max(self.nl, 1)
        up[self.l_dof] = padded(load_rows, (nl1,))
        up[self.l_kind] = padded(model.load_kind, (nl1,))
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
        return up

    def _lane_parameters(self, models: list[Model]) -> dict:
        """Per lane: pantographs, speeds, load parameters, contact stiffness, counters."""
        L, p1, nl1 = self.lanes, max(self.np_, 1), max(self.nl, 1)
        mats = {f: np.zeros((L, p1, 3, 3)) for f in (self.pm, self.pk, self.pc)}
        up = {**mats, self.pload: np.zeros((L, p1, 3)), self.l_par: np.zeros((L, nl1, 4)),
              self.low: np.zeros((L, p1), dtype=np.int32), self.lprm: np.zeros((L, 1)),
              self.liprm: np.zeros((L, 3), dtype=np.int32)}
        for f in (self.c_up, self.c_down, self.head_base, self.px0, self.pvel):
            up[f] = np.zeros((L, p1))
        if self.deviated:  # each lane's own contact-wire height deviation
            up[self.dv] = np.array([m.deviation for m in models])
            up[self.dth] = np.array([m.deviation_slope for m in models])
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

    def _dropper_columns(self, d0: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """D0^-1 w_d on a window around every dropper, section by section (D0 is block
        diagonal, so each section's droppers are solved with its own block): the windows and
        their first and last rows."""
        m = self.model
        nd, n, hw, wl = m.n_droppers, self.n, self.half_width, self.wlen
        rows = band_rows(m)
        cw, mw = rows[m.dropper_cw], rows[m.dropper_mw]
        win = np.zeros((max(nd, 1), wl))
        lo = np.zeros(max(nd, 1), dtype=np.int32)
        d0 = d0.tocsr()
        last, parts = b"", []  # the solution of the section before, for one just like it
        for sec in m.sections:
            (r0, r1), (a, b) = sec.rows, sec.droppers
            if a == b:
                continue
            block = d0[r0:r1, r0:r1]
            key = hashlib.sha256(b"".join(np.ascontiguousarray(x).tobytes() for x in (
                block.indptr, block.indices, block.data, cw[a:b] - r0, mw[a:b] - r0))).digest()
            # a line's inner sections are alike: the same matrix and right-hand sides give the
            # same solution, bit for bit (1.3 of 2.9 s of the 10 km line's set-up, measured)
            lu = None if key == last else spla.splu(block.tocsc())
            if lu is not None:
                last, parts = key, []
            for k, c0 in enumerate(range(a, b, 256)):  # blocks of columns bound the memory
                idx = np.arange(c0, min(b, c0 + 256))
                if lu is not None:
                    rhs = np.zeros((r1 - r0, len(idx)))
                    rhs[mw[idx] - r0, np.arange(len(idx))] = 1.0
                    rhs[cw[idx] - r0, np.arange(len(idx))] = -1.0
                    parts.append(lu.solve(rhs))
                z = parts[k]
                for j, d in enumerate(idx):
                    row = int(min(cw[d], mw[d]))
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
        rows = band_rows(m)
        for i, p in enumerate(probes):
            up[self.pr_dof][i] = rows[p.dofs()]
            up[self.pr_n][i] = hermite_shape(p.xi, p.h)
            up[self.pr_nx][i] = hermite_shape_dx(p.xi, p.h)
            up[self.pr_nxx][i] = hermite_shape_dxx(p.xi, p.h)
        up[self.rec_drop] = padded(m.recorded_droppers, (max(self.n_rec_drop, 1),))
        up[self.sup] = padded(rows[m.support_cw], (max(self.n_sup, 1),))
        return up


def effective_matrix(model: Model) -> sp.csr_matrix:
    """D0: the catenary's HHT effective matrix, droppers taut, no contact."""
    h = model.hht
    return (model.mass + (1.0 + h.alpha) * (h.beta * h.dt**2 * model.stiffness
                                            + h.gamma * h.dt * model.damping)).tocsr()


def band_rows(model: Model) -> np.ndarray:
    """The row of every catenary DOF in the fields (``Model.band_order``; a stitch wire's DOFs
    come between the stations', otherwise the rows are the DOFs)."""
    n = model.n_catenary
    if model.band_order is None:
        return np.arange(n)
    rows = np.empty(n, dtype=np.int64)
    rows[model.band_order] = np.arange(n)
    return rows


def catenary_rows(model: Model, dofs: np.ndarray) -> np.ndarray:
    """Rows of full-vector DOFs: catenary DOFs mapped (``band_rows``), pantograph ones kept."""
    dofs = np.asarray(dofs, dtype=np.int64)
    n = model.n_catenary
    return np.where(dofs < n, band_rows(model)[np.minimum(dofs, n - 1)], dofs)


def in_band_order(model: Model, a: sp.spmatrix) -> sp.csr_matrix:
    """A catenary matrix with its rows and columns in the fields' order (``band_rows``)."""
    if model.band_order is None:
        return sp.csr_matrix(a)
    o = model.band_order
    return sp.csr_matrix(a)[o][:, o]


def band_runs(bands: list[np.ndarray], blocks: list[tuple[int, int]], hb: int,
              interfaces: np.ndarray, capacity: tuple[int, int], couples: tuple[int, ...]
              ) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """A stitched band stored run by run: rows where every array reaches at most
    ``banded.HB`` rows either way (narrow) in rows ``HB + 1`` wide, the others (wide: where a
    stitch wire's DOFs come between the stations') ``hb + 1`` wide.

    ``bands`` are flat padded arrays of rows ``hb + 1`` wide whose entry k of row i couples
    it to row ``i + couples[j] * k`` (array j): the symmetric bands (``sym_band``: row i holds
    A[i, i + k]) and the factors (``_unit``: row i holds L[i, i - k]; the bottom-up one couples
    to the rows after). A row is wide if an entry beyond ``banded.HB`` couples it to another
    row, either end. The rows around every interface (``interfaces``: first rows, per block and
    cut) are wide, so that one run holds an interface, and a narrow run shorter than
    MIN_NARROW_RUN is wide (its storage would cost more than it saves). A run's storage holds
    copies of the hb rows before it and after it (zeros outside its block), cut to its width,
    where a backward sweep reads a column of a unit factor (``banded.sweep_row``, AFTER and
    BEFORE); it starts at a multiple of both widths, so row i of a run is stored at row
    ``i + shift`` of a storage as wide as the run. A block equal to an earlier one reads that
    one's runs (``pack_sections``).

    Returns the stored arrays (``capacity[1]`` entries each), the runs (first, end, wide, shift;
    padded rows; ``capacity[0]`` of them) and each block's runs [first, end).
    """
    pad, narrow = hb + 1, banded.HB
    n = blocks[-1][1]
    rows = [a.reshape(-1, hb + 1) for a in bands]
    wide = np.zeros(n, dtype=bool)
    for r, d in zip(rows, couples, strict=True):
        for k in range(narrow + 1, hb + 1):
            nz = r[pad:pad + n, k] != 0.0
            wide |= nz
            if d > 0:  # row i + k, coupled to row i
                wide[k:] |= nz[:n - k]
            else:  # row i - k
                wide[:n - k] |= nz[k:]
    for m in np.asarray(interfaces).ravel():
        wide[max(m - hb, 0):m + 2 * hb] = True
    spans = []  # per block: its runs (first, end, wide), state rows
    for r0, r1 in blocks:
        cuts = r0 + 1 + np.flatnonzero(wide[r0 + 1:r1] != wide[r0:r1 - 1])
        runs = [[lo, hi, bool(wide[lo])] for lo, hi in zip([r0, *cuts], [*cuts, r1], strict=True)]
        for run in runs:
            if not run[2] and run[1] - run[0] < MIN_NARROW_RUN:
                run[2] = True
        merged = [runs[0]]
        for run in runs[1:]:
            if run[2] == merged[-1][2]:
                merged[-1][1] = run[1]
            else:
                merged.append(run)
        spans.append(merged)
    out = [np.zeros(capacity[1]) for _ in bands]
    table, sec_runs, placed = [], [], []  # placed: (block, its first run in the table)
    fill = 0
    for b, (r0, r1) in enumerate(blocks):
        same = next((q for c, q in placed if blocks[c][1] - blocks[c][0] == r1 - r0
                     and all(np.array_equal(r[blocks[c][0] + pad:blocks[c][1] + pad],
                                            r[r0 + pad:r1 + pad]) for r in rows)), None)
        first = len(table)
        if same is not None:  # an equal block: its runs, shifted to this block's rows
            delta = blocks[b][0] - table[same][0] + pad
            for lo, hi, w, sh in table[same:same + len(spans[b])]:
                table.append((lo + delta, hi + delta, w, sh - delta))
        else:
            placed.append((b, first))
            for lo, hi, w in spans[b]:
                width = hb + 1 if w else narrow + 1
                ghost = width - 1
                start = -(-fill // 24) * 24  # a multiple of both widths
                stored = np.arange(lo - ghost, hi + ghost)
                keep = (stored >= r0) & (stored < r1)  # rows outside the block read zeros
                for r, o in zip(rows, out, strict=True):
                    block = np.zeros((len(stored), width))
                    block[keep] = r[stored[keep] + pad, :width]
                    o[start:start + block.size] = block.ravel()
                fill = start + len(stored) * width
                table.append((lo + pad, hi + pad, int(w), start // width + ghost - (lo + pad)))
        sec_runs.append((first, len(table)))
    if len(table) > capacity[0] or fill > capacity[1]:
        raise RuntimeError(f"stitched band of {len(table)} runs and {fill} entries does not fit "
                           f"the fields ({capacity}); run_capacity is wrong")
    runs = np.zeros((capacity[0], 4), dtype=np.int32)
    runs[: len(table)] = table
    return out, runs, np.array(sec_runs, dtype=np.int32)


def half_bandwidth(model: Model) -> int:
    """The half-bandwidth the fields store (``banded.STITCHED_HB`` with a stitch wire)."""
    return banded.HB if model.band_order is None else banded.STITCHED_HB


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


def split_step(lanes: int, threads: int | None) -> bool:
    """Whether one lane's step runs on two threads (the halves of every section).

    Only for a single lane (lanes already spread over the threads) and when the Taichi runtime
    has at least two threads; ``threads`` (``run.solver.threads``) may ask for one."""
    from ... import runtime

    wanted = runtime.threads() if threads is None else threads
    return lanes == 1 and wanted >= 2 and runtime.threads() >= 2


def structure_key(model: Model, chunk_steps: int) -> tuple:
    """Everything the compiled kernels depend on; models with equal keys share kernels."""
    n, nd = model.n_catenary, model.n_droppers
    if "window_half_width" not in model.extras:
        probe = [n // 2, n // 2 + 1, 4, 5]
        if nd:
            probe += [int(model.dropper_cw[nd // 2]), int(model.dropper_cw[0])]
        probe = [int(r) for r in band_rows(model)[probe]]
        reach = window_half_width(in_band_order(model, effective_matrix(model)), probe)
        model.extras["window_half_width"] = min(-(-reach // 32) * 32, n)  # rounded: more reuse
    half_width = model.extras["window_half_width"]
    return (row_patterns(model), n, nd, model.n_pantographs, len(model.load_dof), len(model.probes),
            len(model.strain_probes), len(model.recorded_droppers), len(model.support_cw),
            model.stations.n, len(model.sections), model.case.run.irregularity.any,
            half_bandwidth(model), half_width, chunk_steps)


def row_patterns(model: Model) -> tuple:
    """The row patterns the step's products read (``banded.row_patterns``), as a key:
    ((half-bandwidth, patterns), ...). They are compiled into the step, so they are part of
    its structure: the results' last bits depend on which entries a product reads."""
    if "row_patterns" not in model.extras:
        m, k, c = (abs(in_band_order(model, a)) for a in (model.mass, model.stiffness,
                                                            model.damping))
        union = (m + k + c).tocsr()
        union.eliminate_zeros()
        pats = banded.row_patterns(union, half_bandwidth(model))
        model.extras["row_patterns"] = tuple(sorted(pats.items()))
    return model.extras["row_patterns"]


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
              model.recorded_droppers, band_rows(model)]
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr((model.hht, model.probes, model.strain_probes, model.strain_distance,
                   model.max_iterations, model.n_pantographs, model.sections,
                   model.case.run.solver, model.case.run.irregularity.any)).encode())
    return h.hexdigest()
