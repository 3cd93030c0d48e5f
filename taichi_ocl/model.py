"""The immutable model of a case: everything that does not change during a run.

The unknowns of the dynamic problem are deviations from the static equilibrium
(seed Sec. 2.3). The full state vector is ``[catenary DOFs | 3 per pantograph]``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from . import stitch
from .config import Case, ConfigError
from .contact import wire_height_at
from .irregularity import contact_wire_deviation, draw_profile, perturbed_layouts
from .kinds import LoadKind
from .mesh import CONTACT, DOFS_PER_STATION, MESSENGER, Stations, assemble_wire, build_stations, dof, locate
from .pantograph import MAX_LEVELS, PantographModel, build_pantograph, static_displacements
from .preflight import analysed_stretch, run_steps
from .statics import OverlapRise, StaticState, dropper_lengths, solve_statics
from .supports import anchor_dofs, support_masses, support_springs

LOAD_KINDS = tuple(kind.key for kind in LoadKind)  #: configuration names, by code


@dataclass(frozen=True)
class HHT:
    """HHT-alpha constants (seed Eq. 15): beta = (1 - alpha)^2 / 4, gamma = (1 - 2 alpha) / 2."""

    alpha: float
    dt: float

    @property
    def beta(self) -> float:
        return (1.0 - self.alpha) ** 2 / 4.0

    @property
    def gamma(self) -> float:
        return (1.0 - 2.0 * self.alpha) / 2.0


@dataclass(frozen=True)
class Probe:
    """A point inside an element where a field is interpolated."""

    wire: int
    element: int
    xi: float
    h: float
    x: float

    def dofs(self) -> np.ndarray:
        e = self.element
        return np.array([dof(e, self.wire), dof(e, self.wire, True), dof(e + 1, self.wire),
                         dof(e + 1, self.wire, True)])


@dataclass(frozen=True)
class _LineGeometry:
    """Stations, static shape and tension sections, with the lookups along the line."""

    stations: Stations
    static: StaticState
    sections: tuple  #: tuple[Section, ...], line order
    #: contact-wire height deviation from the drawing at each station, and its slope
    #: (``[irregularity]``: what the contact law adds to the static height; zero by default)
    deviation: np.ndarray
    deviation_slope: np.ndarray

    def service_section(self, x: float):
        """The section whose contact wire is the running wire at x."""
        for sec in self.sections:
            if x <= sec.service[1]:
                return sec
        return self.sections[-1]

    def contact_sections(self, x: float) -> list:
        """Sections whose contact wire spans x (two in an overlap)."""
        return [sec for sec in self.sections if sec.contains(x)]

    def locate(self, x: float, section=None) -> tuple[int, float]:
        """Global element index and xi of x on a section's wire (default: the running wire)."""
        sec = section if section is not None else self.service_section(x)
        s0, s1 = sec.stations
        e, xi = locate(self.stations.x[s0:s1], x)
        return e + s0, xi

    def static_height(self, x: float, section=None) -> float:
        """Static CW height v0 at x (seed Eq. 6) as the contact law sees it: the equilibrium
        (overlap rise included) plus the height deviation."""
        e, xi = self.locate(x, section)
        return wire_height_at(self.static.contact_v, self.static.contact_theta, self.stations.x,
                              e, xi) + wire_height_at(self.deviation, self.deviation_slope,
                                                      self.stations.x, e, xi)

    def probe(self, wire: int, x: float) -> Probe:
        e, xi = self.locate(x)
        return Probe(wire, e, xi, float(self.stations.x[e + 1] - self.stations.x[e]), float(x))


@dataclass(frozen=True)
class Model(_LineGeometry):
    """What does not change during a run."""

    case: Case
    n_catenary: int  #: catenary DOFs
    mass: sp.csr_matrix  #: catenary mass (droppers, arms, clamps lumped; fixed DOFs unit)
    stiffness: sp.csr_matrix  #: catenary stiffness, every dropper taut
    damping: sp.csr_matrix  #: catenary damping, every dropper taut
    fixed: np.ndarray  #: fixed catenary DOFs
    dropper_cw: np.ndarray  #: CW DOF of each dropper
    dropper_mw: np.ndarray  #: MW DOF of each dropper
    dropper_kd: np.ndarray
    dropper_cd: np.ndarray
    dropper_f0: np.ndarray  #: the Eq. 11 law's f0 (N): the static tension; of a dropper slack
    #: in the static state (``static.dropper_gap`` > 0), -kd gap (it pulls once stretched by gap)
    support_cw: np.ndarray  #: CW DOF of each intermediate support (uplift)
    pantographs: tuple[PantographModel, ...]
    pantograph_q0: np.ndarray  #: (P, 3) initial level displacements
    head_base: np.ndarray  #: (P,) absolute head height minus head displacement (m)
    speed: float  #: m/s, the first train
    start_position: float  #: the first train's leading pantograph at t = 0 (m)
    contact_stiffness: float
    bilateral: bool
    load_dof: np.ndarray  #: full-vector DOF of each point load
    load_kind: np.ndarray
    load_params: np.ndarray  #: (n_loads, 4): amplitude, frequency, start, duration
    hht: HHT
    n_steps: int
    sample_every: int
    max_iterations: int
    probes: tuple[Probe, ...]
    strain_probes: tuple[Probe, ...]
    strain_distance: float
    recorded_droppers: np.ndarray
    stretch: tuple[float, float]  #: analysed stretch (m), where the statistics are taken
    panto_x0: np.ndarray  #: (P,) position of each pantograph at t = 0 (m)
    panto_speed: np.ndarray  #: (P,) speed of each pantograph (m/s)
    panto_train: np.ndarray  #: (P,) train of each pantograph
    #: the catenary DOFs in an order along the line in which the matrices are banded (row r holds
    #: DOF band_order[r]; None: their own order is, with half-bandwidth 5): stitch wires
    band_order: np.ndarray | None = None
    dof_rotation: np.ndarray | None = None  #: which catenary DOFs are rotations
    #: the last ``balanced_loads`` point loads hold droppers slack in the static state at rest
    #: (``_slack_offsets``): constant, balanced by the static state, so they move no section
    balanced_loads: int = 0
    extras: dict = field(default_factory=dict)

    def __repr__(self) -> str:  # the matrices are not worth printing
        return (f"Model({self.case.run.name or self.case.source!r}: {self.n_total} DOFs, "
                f"{self.n_droppers} droppers, {self.n_pantographs} pantograph(s), "
                f"{self.n_steps} steps of {self.hht.dt * 1e3:g} ms)")

    @property
    def n_pantographs(self) -> int:
        return len(self.pantographs)

    @property
    def n_total(self) -> int:
        return self.n_catenary + MAX_LEVELS * self.n_pantographs

    @property
    def n_droppers(self) -> int:
        return len(self.dropper_cw)

    @property
    def length(self) -> float:
        return float(self.sections[-1].x1)

    def pantograph_positions(self, t) -> np.ndarray:
        """Where every pantograph is at time t (s): (P,) for a time, (n, P) for n times. The
        kernel's twin is ``Channels._x_of``."""
        return self.panto_x0 + self.panto_speed * np.asarray(t, dtype=float)[..., None]

    def full_mass(self) -> sp.csr_matrix:
        blocks = [self.mass] + [sp.csr_matrix(p.mass) for p in self.pantographs]
        return sp.block_diag(blocks, format="csr")


def _rayleigh(wire_cfg, m: sp.csr_matrix, k: sp.csr_matrix) -> sp.csr_matrix:
    a, b = wire_cfg.damping.rayleigh()
    return a * m + b * k


@dataclass(frozen=True)
class Section:
    """A tension section's place in the model (global numbering, absolute positions)."""

    index: int
    x0: float  #: first anchor support (m)
    x1: float  #: last anchor support (m)
    service: tuple[float, float]  #: where its contact wire is the running wire (m)
    stations: tuple[int, int]  #: global station range [s0, s1)
    #: its range of the catenary DOFs in the fast path's band (``Model.band_order``: the DOFs
    #: themselves on a line without stitch wires)
    rows: tuple[int, int]
    droppers: tuple[int, int]  #: dropper range
    supports: tuple[int, int]  #: range in Model.support_cw (intermediate supports)

    def contains(self, x: float) -> bool:
        return self.x0 <= x <= self.x1


@dataclass(frozen=True)
class _Parts:
    """One tension section assembled on its own (local numbering, x from its first support)."""

    stations: Stations
    static: StaticState
    mass: sp.csr_matrix
    stiffness: sp.csr_matrix
    damping: sp.csr_matrix
    fixed: np.ndarray
    dropper_cw: np.ndarray
    dropper_mw: np.ndarray
    dropper_kd: np.ndarray
    dropper_cd: np.ndarray
    support_cw: np.ndarray
    band_order: np.ndarray  #: the DOFs in an order along the line (``stitch.band_order``)
    rotation: np.ndarray  #: which DOFs are rotations


_PARTS_CACHE: dict[str, _Parts] = {}


def _section_parts(line, h: float, rise: OverlapRise | None = None,
                   dropper_lengthening: np.ndarray | None = None) -> _Parts:
    """Mesh, statics and matrices of one tension section, its contact wire raised out of
    running where ``rise`` says, its droppers longer than designed by ``dropper_lengthening``
    (m; cached: sweeps and repeated sections rebuild the same catenary many times)."""
    import json

    from .config import to_dict
    longer = None if dropper_lengthening is None else dropper_lengthening.tolist()
    key = json.dumps([to_dict(line), h, repr(rise), longer], sort_keys=True, default=str)
    if key in _PARTS_CACHE:
        return _PARTS_CACHE[key]
    st = build_stations(line.span_lengths(), line.layouts(), h, stitch.clamp_points(line))
    static = solve_statics(line, st, rise, dropper_lengthening)
    lay = stitch.layout(line, st)
    n = DOFS_PER_STATION * st.n + (lay.n_extra if lay is not None else 0)
    cw, mw = line.contact_wire, line.messenger_wire
    m_c, k_c = assemble_wire(st.x, CONTACT, cw.tension_N, cw.linear_density_kg_m,
                             cw.bending_stiffness_N_m2, n)
    mass, stiffness = m_c, k_c
    damping = _rayleigh(cw, m_c, k_c)
    if mw is not None:
        m_m, k_m = assemble_wire(st.x, MESSENGER, mw.tension_N, mw.linear_density_kg_m,
                                 mw.bending_stiffness_N_m2, n)
        mass, stiffness = mass + m_m, stiffness + k_m
        damping = damping + _rayleigh(mw, m_m, k_m)
    if lay is not None:  # the stitch wires, their droppers hanging from them
        m_s, k_s = stitch.assemble(lay, line.stitch_wire, n)
        mass, stiffness = mass + m_s, stiffness + k_s
        damping = damping + _rayleigh(line.stitch_wire, m_s, k_s)
    lumped = np.zeros(n)
    spring = np.zeros(n)
    d_cw = dof(st.dropper, CONTACT)
    d_mw = lay.upper if lay is not None else dof(st.dropper, MESSENGER)
    nd = len(st.dropper)
    if nd:
        drp = line.droppers
        # one stiffness and mass for all, or from each dropper's static length (EA / L, rho L)
        length = dropper_lengths(static, st) if drp.by_length else None
        half = drp.mass(length) / 2.0
        np.add.at(lumped, d_cw, half + drp.contact_wire_clamp_mass_kg)
        np.add.at(lumped, d_mw, half + drp.messenger_wire_clamp_mass_kg)
        kd = np.broadcast_to(np.asarray(drp.stiffness(length), dtype=float), (nd,)).copy()
        cd = np.full(nd, drp.damping_N_s_m)
        rows = np.concatenate([d_cw, d_mw, d_cw, d_mw])
        cols = np.concatenate([d_cw, d_mw, d_mw, d_cw])
        sign = np.concatenate([np.ones(2 * nd), -np.ones(2 * nd)])
        kdrop = sp.coo_matrix((sign * np.tile(kd, 4), (rows, cols)), shape=(n, n)).tocsr()
        cdrop = sp.coo_matrix((sign * np.tile(cd, 4), (rows, cols)), shape=(n, n)).tocsr()
        stiffness = stiffness + kdrop
        damping = damping + cdrop
    else:
        kd = cd = np.zeros(0)
    if line.supports is not None:
        sup = line.supports
        for d, k in support_springs(st.support, sup.registration_arm_stiffness_N_m,
                                    sup.bracket_stiffness_N_m, mw is not None):
            spring[d] += k
        for d, m in support_masses(st.support, sup.registration_arm_mass_kg):
            lumped[d] += m
    mass = (mass + sp.diags(lumped)).tocsr()
    stiffness = (stiffness + sp.diags(spring)).tocsr()
    damping = sp.csr_matrix(damping)
    fixed = np.array(anchor_dofs(st.support, st.n, mw is not None), dtype=np.int64)
    keep = np.ones(n)
    keep[fixed] = 0.0
    mask = sp.diags(keep)
    unit = sp.diags(1.0 - keep)
    mass = (mask @ mass @ mask + unit).tocsr()
    stiffness = (mask @ stiffness @ mask).tocsr()
    damping = (mask @ damping @ mask).tocsr()
    for a in (mass, stiffness, damping):
        a.eliminate_zeros()
    order = np.arange(n) if lay is None else stitch.band_order(lay, st.n)
    parts = _Parts(st, static, mass, stiffness, damping, fixed,
                   np.asarray(d_cw, dtype=np.int64), np.asarray(d_mw, dtype=np.int64), kd, cd,
                   np.asarray(dof(st.support[1:-1], CONTACT), dtype=np.int64), order,
                   stitch.rotations(lay, st.n))
    if len(_PARTS_CACHE) > 16:
        _PARTS_CACHE.pop(next(iter(_PARTS_CACHE)))
    _PARTS_CACHE[key] = parts
    return parts


def support_sections(model: Model) -> np.ndarray:
    """The tension section of every intermediate support (``Model.support_cw``)."""
    out = np.zeros(len(model.support_cw), dtype=np.int64)
    for sec in model.sections:
        out[slice(*sec.supports)] = sec.index
    return out


def pantograph_role(model: Model, p: int) -> str:
    """'leading' / 'trailing' within its train (EN 50367 multiple operation); '' for a train
    of one pantograph."""
    same = [q for q in range(model.n_pantographs) if model.panto_train[q] == model.panto_train[p]]
    if len(same) == 1:
        return ""
    return "leading" if p == same[0] else "trailing"


def pressing_height(heights: list[float], penetration: float) -> float:
    """The head height at which the penalty contacts with the wires at ``heights`` (m) press
    with the static force, ``penetration`` = force / contact stiffness (m) between them: the
    lowest wire alone, or every wire the head reaches, each pressed by its own penetration (a
    head starting where an overlap's two wires are level pressed each with the whole static
    force, 240 N for 120 N: a feature audit)."""
    h = sorted(heights)
    for k in range(1, len(h) + 1):
        top = (penetration + sum(h[:k])) / k
        if k == len(h) or top <= h[k]:
            return top
    return h[0] + penetration  # (not reached)


def overlap_rises(line, extents: list[tuple[float, float]]) -> list[OverlapRise | None]:
    """How each tension section's contact wire rises out of running at its overlaps (None for
    a section without overlaps, or with no rise)."""
    n = len(extents)
    if line.overlap_rise_m == 0.0 or n == 1:
        return [None] * n
    mids = [0.5 * (extents[k + 1][0] + extents[k][1]) for k in range(n - 1)]
    return [OverlapRise(line.overlap_rise_m, extents[k][1] - extents[k][0],
                        mids[k - 1] - extents[k][0] if k > 0 else None,
                        mids[k] - extents[k][0] if k + 1 < n else None, line.overlap_level_m)
            for k in range(n)]


def build_model(case: Case) -> Model:
    """Mesh, statics and matrices of a case: every tension section, the trains."""
    run, line = case.run, case.line
    h_el = run.solver.element_length_m
    cfgs = list(line.sections)
    starts = line.section_starts()
    extents = [(x0, x0 + sec.length_m) for x0, sec in zip(starts, cfgs, strict=True)]
    irr = run.irregularity
    rng = np.random.default_rng(irr.seed) if irr.stochastic else None
    profile = draw_profile(irr, rng) if irr.rms_m > 0.0 else None  # drawn first: see irregularity
    longer: list[np.ndarray | None] = [None] * len(cfgs)
    if irr.dropper_position_std_m > 0.0 or irr.dropper_length_std_m > 0.0:
        for k, sec in enumerate(cfgs):
            cfgs[k], longer[k] = perturbed_layouts(sec, irr, rng)
    parts = []
    for k, (sec, rise, dl) in enumerate(zip(cfgs, overlap_rises(line, extents), longer,
                                            strict=True)):
        try:
            parts.append(_section_parts(sec, h_el, rise, dl))
        except ConfigError as exc:  # the statics' message, with the files it came from
            # (a line given as tables, as `elasticity` builds its model, has no file to name)
            parts_of = ([f"line {case.run.line}"] if not case.run.line.startswith("<") else []) \
                + ([f"section {k}"] if len(cfgs) > 1 else [])
            where = f" ({', '.join(parts_of)})" if parts_of else ""
            # a value that looks like a slip of unit is the likelier cause than the statics' fix
            # (EI 195000 and a tension of 2.7e6 N were told to reduce 'presag_ratio': a trial)
            from .config.line import implausible_values

            mine = "key 'line." if len(cfgs) == 1 else f"key 'line.sections[{k}]."
            hints = [h for h in implausible_values(line) if h.startswith(mine)]
            for key, lo, hi, typical, slip in TYPICAL_RUN[1:]:  # (a dropper length std in mm
                value = getattr(irr, key.split(".")[1])  # was blamed on the messenger wire)
                if not lo <= value <= hi:
                    hints.append(f"key '{key}' = {value:g}: {typical} (is it in {slip}?)")
            named = re.findall(r"'([\w.\[\]]+)'", str(exc))  # (keys the statics name already)
            hints = [h for h in hints if not any(h.startswith("key '") and
                                                 h.split("'")[1].endswith(k) for k in named)]
            if hints:  # the likely slip first, then what it stopped (the statics' remedy
                # read first as the fault: a designer's trial), its own remedy last, as one
                # for a value that is meant (a messenger tension in kN was followed by
                # "expected a dropper weight far below the wires'": a designer's trial)
                failure, sep, remedy = str(exc).rpartition("; expected ")
                told = f"{failure} (if the value is meant: expected {remedy})" if sep else str(exc)
                raise ConfigError(f"{case.source}{where}: {'; '.join(hints)}; that is the "
                                  f"likely cause of this: {told}") from None
            raise ConfigError(f"{case.source}{where}: {exc}") from None
    mids = [0.5 * (extents[k + 1][0] + extents[k][1]) for k in range(len(cfgs) - 1)]
    service = [(mids[k - 1] if k > 0 else extents[0][0],
                mids[k] if k < len(mids) else extents[-1][1]) for k in range(len(cfgs))]
    xs, sup_st, drp_st, drp_span = [], [], [], []
    cv, ct, mv, mt, f0, rc, rm, gaps = [], [], [], [], [], [], [], []
    fixed, d_cw, d_mw, kd, cd, sup_cw, order = [], [], [], [], [], [], []
    sections = []
    n_st = n_dof = n_drop = n_sup = span0 = 0
    weight = 0.0
    numbering = _global_numbering(parts)
    for k, (p, x0, to_global) in enumerate(zip(parts, starts, numbering, strict=True)):
        st = p.stations
        x_abs = st.x + x0
        xs.append(x_abs)
        sup_st.append(st.support + n_st)
        drp_st.append(st.dropper + n_st)
        drp_span.append(st.dropper_span + span0)
        cv.append(p.static.contact_v)
        ct.append(p.static.contact_theta)
        mv.append(p.static.messenger_v)
        mt.append(p.static.messenger_theta)
        f0.append(p.static.dropper_force)
        gaps.append(np.zeros(len(st.dropper)) if p.static.dropper_gap is None
                    else p.static.dropper_gap)
        rc.append(p.static.contact_reaction)
        rm.append(p.static.messenger_reaction)
        weight += p.static.weight
        fixed.append(to_global[p.fixed])
        d_cw.append(to_global[p.dropper_cw])
        d_mw.append(to_global[p.dropper_mw])
        kd.append(p.dropper_kd)
        cd.append(p.dropper_cd)
        sup_cw.append(to_global[p.support_cw])
        order.append(to_global[p.band_order])
        n = p.mass.shape[0]  # 4 per station, and the stitch wires' DOFs
        sections.append(Section(k, float(extents[k][0]), float(extents[k][1]),
                                (float(service[k][0]), float(service[k][1])),
                                (n_st, n_st + st.n), (n_dof, n_dof + n),
                                (n_drop, n_drop + len(st.dropper)),
                                (n_sup, n_sup + len(p.support_cw))))
        n_st += st.n
        n_dof += n
        n_drop += len(st.dropper)
        n_sup += len(p.support_cw)
        span0 += cfgs[k].n_spans
    cat = np.concatenate
    stations = Stations(cat(xs), cat(sup_st), cat(drp_st), cat(drp_span))
    stitched = [p.static.stitch_v for p in parts if p.static.stitch_v is not None]
    stitch_x = [p.static.stitch_x + x0 for p, x0 in zip(parts, starts, strict=True)
                if p.static.stitch_x is not None]  # (on the line: each section's from its start)
    gap = cat(gaps) if gaps else np.zeros(0)
    static = StaticState(cat(cv), cat(ct), cat(mv), cat(mt), cat(f0), cat(rc), cat(rm), weight,
                         max(p.static.out_of_balance_N for p in parts),
                         cat([p.static.dropper_top for p in parts]),
                         cat(stitched) if stitched else None,
                         gap if np.any(gap > 0.0) else None,
                         cat(stitch_x) if stitch_x else None)
    glob = cat(numbering)  # the sections' DOFs, one after the other, in the global numbering
    mass, stiffness, damping = (_renumbered(sp.block_diag([getattr(p, a) for p in parts]), glob)
                                for a in ("mass", "stiffness", "damping"))
    rotation = np.empty(n_dof, dtype=bool)
    rotation[glob] = cat([p.rotation for p in parts])
    fixed = cat(fixed)
    n = n_dof
    sections = tuple(sections)

    trains = run.all_trains()
    kc = run.contact.stiffness_N_m
    pantos, x0s, speeds, train_of = [], [], [], []
    for (t, pl), cfg in zip(run.placements(), case.pantographs, strict=True):
        tr = trains[t]
        pantos.append(build_pantograph(cfg, tr.speed_km_h, pl.offset_m))
        x0s.append(tr.start_position_m - pl.offset_m)
        speeds.append(tr.speed_km_h / 3.6)
        train_of.append(t)
    pantos = tuple(pantos)
    x0s, speeds = np.array(x0s, dtype=float), np.array(speeds, dtype=float)
    q0 = np.zeros((len(pantos), MAX_LEVELS))
    head_base = np.zeros(len(pantos))
    deviation, deviation_slope = contact_wire_deviation(irr, stations.x, profile) if irr.any \
        else (np.zeros(stations.n), np.zeros(stations.n))
    if profile is not None:  # a drawn sample too, as a measured profile (an rms of 3 'mm' ran
        _below_system_height(case, stations.x, deviation)  # with 94 % loss: a trial)
    partial = _LineGeometry(stations, static, sections, deviation, deviation_slope)
    for i, p in enumerate(pantos):
        q0[i] = static_displacements(p)
        pen = p.static_contact_force / kc if kc > 0 else 0.0
        heights = [partial.static_height(x0s[i], sec) for sec in partial.contact_sections(x0s[i])]
        head_base[i] = pressing_height(heights or [partial.static_height(x0s[i])], pen) - q0[i, 0]

    hht = HHT(run.solver.hht_alpha, run.solver.time_step_s)
    speed = trains[0].speed_km_h / 3.6
    n_steps = run_steps(case)  # the pantographs stay on the line: checked on load
    out = run.output
    fastest = float(speeds.max()) if len(speeds) else speed
    if out.every_step or fastest == 0:
        sample_every = 1
    else:
        sample_every = max(1, int(round(out.sample_spacing_m / (fastest * hht.dt))))

    fixed_set = set(fixed.tolist())
    load_dof, load_kind, load_params = [], [], []
    for ld in run.loads:
        if ld.target == "pantograph":
            load_dof.append(n + MAX_LEVELS * ld.pantograph + ld.level)
        else:
            sec = partial.service_section(ld.x_m)
            s0, s1 = sec.stations
            s = s0 + int(np.argmin(np.abs(stations.x[s0:s1] - ld.x_m)))
            d = int(dof(s, CONTACT if ld.target == "contact" else MESSENGER))
            if d in fixed_set:
                raise ConfigError(f"{case.source}: load at x = {ld.x_m} m falls on an anchored "
                                  "node, where it would do nothing; move it inside the line")
            load_dof.append(d)
        load_kind.append(LOAD_KINDS.index(ld.kind))
        load_params.append([ld.amplitude_N, ld.frequency_Hz, ld.start_s, ld.duration_s])
    law_f0, slack_loads = _slack_offsets(static, cat(kd), cat(d_cw), cat(d_mw),
                                         every=irr.dropper_length_std_m > 0.0)
    for d, amplitude in slack_loads:
        load_dof.append(d)
        load_kind.append(int(LoadKind.STEP))
        load_params.append([amplitude, 0.0, 0.0, 0.0])

    probes = tuple(partial.probe(CONTACT if p.wire == "contact" else MESSENGER, p.x_m)
                   for p in out.points)
    strain_probes = tuple(partial.probe(CONTACT, x) for x in out.strain_points_m)
    recorded = np.arange(n_drop) if out.all_droppers else np.array(out.droppers, dtype=np.int64)
    stretch = analysed_stretch(case, n_steps)
    cw = cfgs[0].contact_wire
    return Model(
        case=case, stations=stations, static=static, deviation=deviation,
        deviation_slope=deviation_slope, n_catenary=n, mass=mass, stiffness=stiffness,
        damping=damping, fixed=fixed, dropper_cw=cat(d_cw), dropper_mw=cat(d_mw),
        dropper_kd=cat(kd), dropper_cd=cat(cd), dropper_f0=law_f0,
        support_cw=cat(sup_cw), pantographs=pantos, pantograph_q0=q0, head_base=head_base,
        speed=speed, start_position=trains[0].start_position_m, contact_stiffness=kc,
        bilateral=run.contact.bilateral, load_dof=np.array(load_dof, dtype=np.int64),
        load_kind=np.array(load_kind, dtype=np.int64),
        load_params=np.array(load_params, dtype=float).reshape(-1, 4), hht=hht, n_steps=n_steps,
        sample_every=sample_every, max_iterations=run.solver.max_iterations, probes=probes,
        strain_probes=strain_probes, strain_distance=cw.distance_to_top_m,
        recorded_droppers=recorded, stretch=stretch, sections=sections, panto_x0=x0s,
        panto_speed=speeds, panto_train=np.array(train_of, dtype=np.int64),
        band_order=cat(order) if any(p.static.stitch_v is not None for p in parts) else None,
        dof_rotation=rotation, balanced_loads=len(slack_loads),
    )


def _slack_offsets(static: StaticState, kd: np.ndarray, d_cw: np.ndarray, d_mw: np.ndarray,
                   every: bool = False):
    """The Eq. 11 law's f0 of every dropper, and the constant loads that keep a dropper slack
    in the static state slack at rest: (f0, [(DOF, N), ...]). ``every``: a pair for every
    dropper, 0 N for the taut ones, so that every sample of a Monte-Carlo of dropper lengths
    has the same loads, whatever droppers it leaves slack (the fast path compiles its kernels
    for a number of loads: each count of slack droppers compiled anew, 1-6 s and 25 MB each,
    a review).

    Such a dropper (``static.dropper_gap`` > 0, a sample's lengths) carries no tension at rest
    and pulls once stretched by its gap: f = kd (stretch - gap) + cd rate, so its f0 is
    -kd gap. The dynamics take every dropper's f0 as held by the static state (a slack one's
    removed: ``system.internal_force``); for this one the static state holds 0, so a constant
    load of f0 on its contact-wire DOF and -f0 on its upper DOF makes up the difference, taut
    or slack: the static state is then at rest, and a taut dropper pulls kd (stretch - gap)."""
    gap = np.zeros(len(kd)) if static.dropper_gap is None else static.dropper_gap
    f0 = static.dropper_force - kd * gap if static.dropper_gap is not None \
        else static.dropper_force
    loads = []
    for i in range(len(kd)) if every else np.flatnonzero(gap > 0.0):
        offset = float(f0[i]) if gap[i] > 0.0 else 0.0
        loads += [(int(d_cw[i]), offset), (int(d_mw[i]), -offset)]
    return f0, loads


def _global_numbering(parts: list[_Parts]) -> list[np.ndarray]:
    """The global DOF of every section's own DOFs: the four of a station are those of its
    global station (``mesh.dof``, as the contact and the probes find them), and the stitch wires'
    DOFs come after every station's, section by section (a stitch wire numbered within its
    section moved every later section's stations off ``dof``: a newcomer's trial). The rows of
    the fast path's band (``Model.band_order``) keep each section's DOFs together."""
    n_stations = sum(p.stations.n for p in parts)
    extra = DOFS_PER_STATION * n_stations
    out, n_st = [], 0
    for p in parts:
        own = DOFS_PER_STATION * p.stations.n
        k = p.mass.shape[0] - own
        out.append(np.concatenate([DOFS_PER_STATION * n_st + np.arange(own),
                                   extra + np.arange(k)]).astype(np.int64))
        n_st += p.stations.n
        extra += k
    return out


def _renumbered(a: sp.spmatrix, glob: np.ndarray) -> sp.csr_matrix:
    """``a`` (rows and columns in the sections' order) in the global numbering ``glob``."""
    if np.array_equal(glob, np.arange(len(glob))):  # no stitch wire, or in the last section
        return sp.csr_matrix(a)
    a = sp.coo_matrix(a)
    out = sp.coo_matrix((a.data, (glob[a.row], glob[a.col])), shape=a.shape).tocsr()
    out.sort_indices()
    return out


def range_warnings(model: Model) -> list[str]:
    """Where the case leaves the range in which the seed's model was shown to converge."""
    out = []
    run, line = model.case.run, model.case.line
    c_wave = line.slowest_contact_wire().wave_speed()
    for t, tr in enumerate(run.all_trains()):
        v = tr.speed_km_h / 3.6
        if v > 0.7 * c_wave:
            who = f"train {t} " if len(run.all_trains()) > 1 else ""
            share = 100.0 * v / c_wave  # (70.03 % read "70%" against "at most 70 %")
            shown = f"{share:.0f}" if share >= 70.5 else f"{share:.2f}"
            out.append(f"{who}speed {tr.speed_km_h:g} km/h is {shown} % of the "
                       f"contact-wire wave speed {c_wave * 3.6:.0f} km/h; EN 50119 asks for at "
                       "most 70 %, and the contact force grows without bound at 100 %")
    if model.hht.dt > 0.001 + 1e-12:
        out.append(f"time step {model.hht.dt * 1e3:g} ms is above 1 ms: the seed (Sec. 2.5) shows "
                   "wrong-way dispersion with 3 ms")
    h_max = float(np.diff(model.stations.x).max())
    if h_max > 0.5 + 1e-9:
        out.append(f"elements up to {h_max:g} m are longer than 0.5 m, the seed's converged size")
    fastest = float(model.panto_speed.max()) if model.n_pantographs else 0.0
    if fastest * model.hht.dt > 0.2 + 1e-12:
        out.append(f"the pantograph moves {fastest * model.hht.dt:.2f} m per step; EN 50119 "
                   "asks for the contact force at least every 0.2 m")
    t_end = model.n_steps * model.hht.dt
    s0, s1 = model.stretch
    an = model.case.run.analysis
    if not s0 < s1 and an.stretch_start_m is None and an.stretch_end_m is None:
        # a long line's default, from two spans after the start to where the run ends: it printed
        # 'analysed section 50-0.888889 m' (a newcomer's trial)
        return out + [f"the run ends (the leading pantograph at {s1:g} m) before the default "
                      "analysed stretch of a line of several sections begins (two spans after "
                      f"its start, {s0:g} m): no statistics will be computed (set a longer "
                      "'duration_s', or analysis.stretch_start_m / stretch_end_m)"] \
            + stiffness_warnings(model.case)
    partial = []  # (a trailing pantograph's statistics were of part of the stretch under the
    for p in range(model.n_pantographs):  # whole stretch's title, unsaid: a newcomer's trial)
        x0 = model.panto_x0[p]
        x1 = x0 + model.panto_speed[p] * t_end
        if x1 < model.stretch[0] or x0 > model.stretch[1]:
            out.append(f"pantograph {p} travels {x0:g}-{x1:g} m and never reaches the analysed "
                       f"section {model.stretch[0]:g}-{model.stretch[1]:g} m: its statistics "
                       "will not be computed (set analysis.stretch_start_m / stretch_end_m)")
        elif (lo_hi := covered_stretch(model, p)) != (s0, s1):
            partial.append(f"{p} ({lo_hi[0]:.0f}-{lo_hi[1]:.0f} m)")
    if an.stretch_start_m is not None and not an.start_transient_expected:
        out += _run_in_warnings(model, t_end)

    if partial and (an.stretch_start_m is not None or an.stretch_end_m is not None) \
            and not an.partial_coverage_expected:  # (a bundled train case warned on every run)
        one = len(partial) == 1  # (a stretch given; the default one is where the runs go)
        reach = _farthest_reach(model)
        short = [p for p in range(model.n_pantographs) if reach[p] < s1 - 1e-6]
        longer = "a longer 'duration_s', or " if not short else (
            # (a longer run, as advised, was refused: the trailing pantograph cannot get there
            # while the leading one stays on the line, a trial)
            "; ".join(f"pantograph {p} can reach {reach[p]:.0f} m at most, behind its train's "
                      "first on the line" for p in short) + ": ")
        out.append(f"the run takes pantograph{'' if one else 's'} {', '.join(partial)} over part "
                   f"of the analysed stretch {s0:g}-{s1:g} m only: {'its' if one else 'their'} "
                   f"statistics are of {'that part' if one else 'those parts'} ({longer}"
                   "analysis.stretch_start_m / stretch_end_m, for the whole; "
                   "analysis.partial_coverage_expected = true where it is meant)")
    return out + stiffness_warnings(model.case) + plausibility_warnings(model)


def _farthest_reach(model: Model) -> list[float]:
    """How far along the line each pantograph can get while its train's first stays on it (m)."""
    trains = np.asarray(model.panto_train)
    x0 = np.asarray(model.panto_x0, dtype=float)
    return [float(model.length - (x0[trains == trains[p]].max() - x0[p]))
            for p in range(model.n_pantographs)]


def _run_in_warnings(model: Model, t_end: float) -> list[str]:
    """A given analysed stretch that starts within a pantograph's first span of travel holds
    the start transient (a pantograph set moving at full speed under a wire at rest). Measured
    at 250 km/h on 60 m spans: the first span's largest force 228 N against 166-181 N further
    on, the uplift of the support one span on 64.4 mm against 49-55 mm; from two spans on as
    the rest (``preflight.RUN_IN_SPANS``, a long line's default). It was taken without a word (a
    trial)."""
    from .preflight import RUN_IN_SPANS, span_at

    s0 = model.stretch[0]
    hit = []  # (pantograph, its start, its first span) of each one the stretch catches
    for p in range(model.n_pantographs):
        x0 = float(model.panto_x0[p])
        x1 = x0 + float(model.panto_speed[p]) * t_end
        span = span_at(model.case.line, x0)  # (as the default stretch takes it)
        if x1 > s0 and s0 - x0 <= span * (1.0 + 1e-9):
            hit.append((p, x0, span))
    if not hit:
        return []
    p, x0, span = hit[0]
    where = f"{s0 - x0:g} m after pantograph {p}'s start ({x0:g} m), within its first span " \
        f"of travel ({span:g} m)" if s0 >= x0 else \
        f"before pantograph {p}'s start ({x0:g} m), which sets off inside it"
    others = [str(q) for q, _, _ in hit[1:]]
    also = f" (pantograph{'s' * (len(others) > 1)} {', '.join(others)} too)" if others else ""
    train = model.panto_train[p]
    start_key = f"trains[{train}].start_position_m" if model.case.run.trains \
        else "train.start_position_m"
    earlier = x0 - (s0 - span)  # (the first span ends at the stretch's start)
    below = model.case.run.all_trains()[train].start_position_m - earlier
    # past every caught pantograph's first span (the first one's alone was advised: with two
    # trains the other's start could lie further on)
    beyond = max(x + sp for _, x, sp in hit)
    default = max(x + RUN_IN_SPANS * sp for _, x, sp in hit)
    several_trains = len({model.panto_train[q] for q, _, _ in hit}) > 1
    return [f"the analysed stretch starts at {s0:g} m, {where}{also}: its statistics hold the "
            "start transient (a pantograph set moving at full speed under a wire at rest), the "
            "largest force and the uplift of the support a span on too high; expected "
            f"'analysis.stretch_start_m' beyond {beyond:g} m (past the first span and its "
            f"support{' of every pantograph caught' if len(hit) > 1 else ''}; a long line's "
            f"default is {RUN_IN_SPANS} spans on, {default:g} m)"
            + (f", or '{start_key}' below {below:g} m" if below > 0.0 and not several_trains
               else "")
            + " ('analysis.start_transient_expected' = true where it is meant)"]


#: a penalty contact stiffness below it is taken for a slip of unit (N/m)
CONTACT_STIFFNESS_LOWEST = 5000.0
#: (what, lowest, highest, what is typical, the likely slip) of a run's values
TYPICAL_RUN = (
    ("static force", 20.0, 400.0, "pantographs press with 40-250 N", ("kN", None)),
    ("irregularity.rms_m", 0.0, 0.05, "contact-wire height deviations are a few mm rms", "mm"),
    ("irregularity.dropper_position_std_m", 0.0, 1.0, "droppers stand within centimetres of "
     "where drawn", "mm"),
    ("irregularity.dropper_length_std_m", 0.0, 0.05, "dropper lengths are within millimetres",
     "mm"),
)


def plausibility_warnings(model: Model) -> list[str]:
    """What in the case as run looks like a slip of unit, wherever its value came from (a file,
    an override, a sweep's scenario: an override's slip went without a word, a newcomer's
    trial): the line's values (``implausible_values``), wires without damping, the pantographs'
    static force, the irregularity's sizes, an analysed stretch shorter than a span. What the
    line's file said as it loaded (``config.line.said``) is not said again."""
    from .config.line import implausible_values, said, undamped_wires

    case = model.case
    out = implausible_values(case.line) + undamped_wires(case.line)
    checks = [(f"pantographs[{i}].static_force_N", p.static_force_N, TYPICAL_RUN[0])
              for i, p in enumerate(case.pantographs)]
    irr = case.run.irregularity
    checks += [(row[0], getattr(irr, row[0].split(".")[1]), row) for row in TYPICAL_RUN[1:]]
    kc = case.run.contact.stiffness_N_m
    if case.pantographs and 0.0 < kc < CONTACT_STIFFNESS_LOWEST:  # (50 typed for 50 kN/m ran
        # with sigma 0.6 N and no word: a newcomer's trial)
        checks.append(("contact.stiffness_N_m", kc, (None, CONTACT_STIFFNESS_LOWEST, np.inf,
                       "penalty contact stiffnesses are 50 000-200 000 N/m (EN 50318: "
                       "50 000)", "kN/m")))
    placements = case.run.placements()
    for key, value, (_, lo, hi, typical, slip) in checks:
        if not lo <= value <= hi:
            unit = slip if isinstance(slip, str) else slip[value > hi]  # (2000 N: 'in kN?')
            ask = f"is it in {unit}?" if unit else "far out of range: is its unit the key's?"
            out.append(f"key '{key}' = {value:g}{_written_in(key, placements, case.source)}: "
                       f"{typical} ({ask})")
    out += _pantograph_warnings(case)
    out += _measured_profile_warnings(irr) + _profile_coverage_warnings(model) \
        + _band_warnings(model)
    out += _sampling_warnings(model)
    an = case.run.analysis
    s0, s1 = model.stretch
    shortest = min(min(sec.span_lengths()) for sec in case.line.sections)
    given = an.stretch_start_m is not None or an.stretch_end_m is not None
    if given and 0.0 < s1 - s0 < 0.1 * shortest:  # (a stretch about a support, shorter than a
        # span, is meant; one in km is a thousand times too short)
        out.append(f"the analysed stretch {s0:g}-{s1:g} m is shorter than a tenth of a span "
                   f"({shortest:g} m): its statistics are of a few samples (are its ends in km?)")
    return [t for t in out if t not in said(case.line)]


#: m travelled between samples above which the sampled histories miss their peaks
SAMPLE_SPACING_HIGHEST_M = 1.0


def _sampling_warnings(model: Model) -> list[str]:
    """A sample spacing far above EN 50318's 0.2 m: the contact-force statistics take every
    step, but the uplift at the supports, the dropper forces and the strains are those of the
    samples (200 typed for 0.2 m recorded two samples, and the uplift, dropper and strain lines
    read as trustworthy as ever: a newcomer's trial)."""
    out_cfg = model.case.run.output
    fastest = float(model.panto_speed.max()) if model.n_pantographs else 0.0
    spacing = fastest * model.hht.dt * model.sample_every
    if out_cfg.every_step or spacing <= SAMPLE_SPACING_HIGHEST_M:
        return []
    return [f"key 'output.sample_spacing_m' = {out_cfg.sample_spacing_m:g}: a sample every "
            f"{spacing:.3g} m of travel ({model.sample_every} steps); the contact-force "
            "statistics take every step, but the uplift at the supports, the dropper forces and "
            "the strains are read at the samples and miss their peaks (EN 50318 samples every "
            "0.2 m; is it in mm?)"]


#: a pantograph level's mass (kg) outside this range is taken for a slip of unit (g, or t)
PANTOGRAPH_MASS_RANGE = (1.0, 60.0)
#: a spring between two levels (N/m) below this is taken for one in kN/m or N/mm (the last,
#: the roof spring, is often a few N/m or none, and is not checked)
PANTOGRAPH_SPRING_LOWEST = 100.0
#: N s/m; a pantograph all of whose dampers are below it is taken for one in kN s/m or ratios
PANTOGRAPH_DAMPER_LOWEST = 1.0
#: N; an aerodynamic force above it at the run's speed is taken for a coefficient's slip
PANTOGRAPH_AERO_HIGHEST_N = 300.0


def _pantograph_warnings(case) -> list[str]:
    """Pantograph masses and springs far from any pantograph's, likely a slip of unit: masses
    in g (6000 for 6 kg ran, exit 0, with 2.6 % contact loss and no word of a unit), springs
    between levels in kN/m or N/mm (7 for 7 kN/m: a head mode near 0.2 Hz), as only the
    static force was checked (a pantograph maker's trial). Each pantograph file once; the
    warning names the file the run file takes it from."""
    out, seen = [], set()
    placements = case.run.placements()
    lo, hi = PANTOGRAPH_MASS_RANGE
    for i, panto in enumerate(case.pantographs):
        model = placements[i][1].model if i < len(placements) else ""
        key = (model, panto.masses_kg, panto.stiffnesses_N_m, panto.dampings_N_s_m,
               panto.aero_coefficients)
        if key in seen:
            continue
        seen.add(key)
        where = f" (pantograph {i}, pantograph file {model})" if model else f" (pantograph {i})"
        masses = list(panto.masses_kg)
        given = [name for name in ("masses_kg", "stiffnesses_N_m", "dampings_N_s_m",
                                   "aero_coefficients")
                 if _changed_here(case.source, f"pantographs[{i}].{name}")]
        if given:  # (an override's value was blamed on the file: a trial)
            where = f" (pantograph {i}, changed for this run)"
        if any(not lo <= m <= hi for m in masses):
            unit = "g" if max(masses) > hi else "t"
            out.append(f"key 'masses_kg' = {_numbers(masses)}{where}: the levels of pantographs "
                       f"weigh 3-20 kg each (is it in {unit}?)")
        springs = list(panto.stiffnesses_N_m)
        if any(k == 0.0 for k in springs[:-1]):  # (it ran with 100 % contact loss, a trial)
            out.append(f"key 'stiffnesses_N_m' = {_numbers(springs)}{where}: a spring of 0 "
                       "between two levels holds the levels above it by their dampers alone "
                       "(the last, to the roof, may be 0); expected a spring there")
        elif any(0.0 < k < PANTOGRAPH_SPRING_LOWEST for k in springs[:-1]):
            out.append(f"key 'stiffnesses_N_m' = {_numbers(springs)}{where}: the springs between "
                       "a pantograph's levels are 3-20 kN/m (the last, to the roof, may be "
                       "small), given in N/m (is it in kN/m or N/mm?)")
        dampers = list(panto.dampings_N_s_m)  # (in kN s/m, or as damping ratios, they ran as
        if dampers and 0.0 < max(dampers) < PANTOGRAPH_DAMPER_LOWEST:  # undamped: a maker's
            # trial; all 0 is a pantograph without dampers, as EN 50318:2018's reference)
            out.append(f"key 'dampings_N_s_m' = {_numbers(dampers)}{where}: a pantograph's "
                       "dampers are 5-100 N s/m, given in N s/m (is it in kN s/m, or a damping "
                       "ratio?)")
        speeds = [t.speed_km_h for t in case.run.all_trains()]
        aero = max(panto.aero_force(v) for v in speeds) if speeds else 0.0
        if abs(aero) > PANTOGRAPH_AERO_HIGHEST_N:  # (0.7 for 0.0007 ran at 37 kN: a trial)
            out.append(f"key 'aero_coefficients' = {_numbers(panto.aero_coefficients)}{where}: "
                       f"an aerodynamic force of {aero:.5g} N at {max(speeds):g} km/h; "
                       "pantographs' are 0-100 N at their speeds (c2 about 0.0005-0.001 N "
                       "h^2/km^2; is a coefficient in another unit?)")
    return out


def _changed_here(source: str, key: str) -> bool:
    """Whether a case's source names ``key`` among its changes (``RUN.toml [key=value, ...]``:
    an override, a sweep's scenario), with or without the 'run.' of a run file's key."""
    changes = source[source.find(" ["):] if " [" in source else ""
    return re.search(rf"(^|[\[ ,])(run\.)?{re.escape(key)}=", changes) is not None


def _written_in(key: str, placements, source: str = "") -> str:
    """The pantograph file of a pantograph's key (the warning named the run file alone, and
    the value was in the pantograph file: a pantograph maker's trial), or that the run changed
    it (an override's value was blamed on the file: a trial)."""
    found = re.fullmatch(r"pantographs\[(\d+)\]\.static_force_N", key)
    if found is None or int(found[1]) >= len(placements) or not placements[int(found[1])][1].model:
        return ""
    if _changed_here(source, key):
        return " (changed for this run)"
    return f" (pantograph file {placements[int(found[1])][1].model})"


def _numbers(values) -> str:
    return "[" + ", ".join(f"{v:g}" for v in values) + "]"


def _band_warnings(model: Model) -> list[str]:
    """A drawn deviation's band beyond what the mesh and the line hold: wavelengths shorter
    than two elements are not resolved by the stations (0.2 m on 0.5 m elements went unsaid),
    and ones longer than the line make the sample an offset and a tilt (5 000 m on a 600 m
    line: the force's spread as without any deviation) (a trial)."""
    irr = model.case.run.irregularity
    if irr.rms_m <= 0.0:
        return []
    h, length, out = model.case.run.solver.element_length_m, model.length, []
    if irr.wavelength_min_m < 2.0 * h:
        out.append(f"key 'irregularity.wavelength_min_m' = {irr.wavelength_min_m:g}: wavelengths "
                   f"below two elements ({2.0 * h:g} m, solver.element_length_m = {h:g}) are not "
                   "resolved by the stations; expected a band the mesh holds (or shorter "
                   "elements)")
    if irr.wavelength_max_m > length:
        out.append(f"key 'irregularity.wavelength_max_m' = {irr.wavelength_max_m:g}: longer than "
                   f"the line ({length:g} m); its long waves make the sample an offset and a tilt "
                   "of the wire, which the pantograph hardly feels; expected a band within the "
                   "line (a span or a few: 60 m is usual)")
    return out


#: a measured profile's end value above this (m) is a step in the wire's height where it ends
PROFILE_END_STEP_M = 1e-3


def _profile_coverage_warnings(model: Model) -> list[str]:
    """A measured profile that does not cover the analysed stretch, or ends on the line at a
    deviation of more than a millimetre: outside it the wire is where drawn, so the height
    steps there (a constant 10 mm over part of a stretch raised the largest force from 180 to
    236 N by its step alone, unsaid: a trial)."""
    irr = model.case.run.irregularity
    if irr.measured_csv is None:
        return []
    from .irregularity import measured_profile

    mx, my = measured_profile(irr)
    s0, s1 = model.stretch
    out = []
    if mx[0] > s0 or mx[-1] < s1:
        out.append(f"key 'irregularity.measured_csv' = '{irr.measured_csv}': the profile covers "
                   f"{mx[0]:g}-{mx[-1]:g} m, not the whole analysed stretch {s0:g}-{s1:g} m; "
                   "outside it the deviation is 0 (the wire as drawn)")
    ends = [(x, y) for x, y in ((mx[0], my[0]), (mx[-1], my[-1]))
            if 0.0 < x < model.length and abs(y) > PROFILE_END_STEP_M]
    if ends:
        where = ", ".join(f"{y * 1e3:+.3g} mm at {x:g} m" for x, y in ends)
        out.append(f"key 'irregularity.measured_csv' = '{irr.measured_csv}': the profile ends on "
                   f"the line away from 0 ({where}): the wire's height steps to the drawing's "
                   "there, a step the pantograph feels (expected a profile that starts and ends "
                   "at 0, or covers the line)")
    return out


def _below_system_height(case: Case, x: np.ndarray, deviation: np.ndarray) -> None:
    """A drawn height deviation that reaches the system height (where the contact wire would
    pass the messenger wire) is refused, as a measured profile's is on load."""
    height = min(sec.system_height_m for sec in case.line.sections)
    k = int(np.abs(deviation).argmax())
    if abs(deviation[k]) >= height:
        rms = case.run.irregularity.rms_m
        raise ConfigError(f"{case.source}: key 'irregularity.rms_m' = {rms:g}: the drawn height "
                          f"deviation reaches {deviation[k]:g} m (at {x[k]:g} m), the system "
                          f"height {height:g} m, where the contact wire would pass the messenger "
                          "wire; expected a few mm rms (is it in mm? rms_m is in m)")


def _measured_profile_warnings(irr) -> list[str]:
    """A measured height profile far larger than built lines deviate (``rms_m``'s range): a
    column of mm under a ``deviation_m`` header ran with a contact loss of 75 % and 6.9 m of
    uplift, without a word of its unit (a newcomer's trial)."""
    if irr.measured_csv is None:
        return []
    from .irregularity import read_measured

    _, y = read_measured(irr.measured_csv)
    rms, lo, hi = float(np.sqrt(np.mean(y ** 2))), float(y.min()), float(y.max())
    highest = TYPICAL_RUN[1][2]
    if rms <= highest:
        return []
    return [f"key 'irregularity.measured_csv' = '{irr.measured_csv}': its height deviations "
            f"have an rms of {rms:.3g} m ({lo:.3g} to {hi:.3g} m); contact-wire height "
            f"deviations are a few mm rms (are they in mm? name the column deviation_mm)"]


def covered_stretch(model: Model, p: int) -> tuple[float, float]:
    """The part of the analysed stretch pantograph p travels over in the run (m), to 1 mm or
    a step's travel (the whole stretch if it covers it; from > to if it never reaches it): a
    run to the stretch's end stops short of it by less than a step."""
    x0 = float(model.panto_x0[p])
    x1 = x0 + float(model.panto_speed[p]) * model.n_steps * model.hht.dt
    tol = max(1e-3, float(model.panto_speed[p]) * model.hht.dt * (1.0 + 1e-9))
    s0, s1 = model.stretch
    lo = s0 if x0 <= s0 + tol else x0
    hi = s1 if x1 >= s1 - tol else x1
    return lo, hi


def _two_masses(m1: float, m2: float) -> float:
    """Reduced mass of two masses joined by a spring (kg)."""
    return m1 * m2 / (m1 + m2)


def stiffness_warnings(case: Case) -> list[str]:
    """Springs whose frequency sqrt(k/m) the time step cannot follow (omega * dt > 1: fewer
    than 2 pi steps per period). The mass is the reduced mass of what the spring joins; a
    wire contributes its mass over one element of element_length_m, so the estimate is a
    lower bound of the frequency. HHT-alpha stays stable, but such a mode is not resolved:
    a penalty contact that stiff chatters (contact loss, force spikes)."""
    run, dt = case.run, case.run.solver.time_step_s
    h = run.solver.element_length_m
    springs = []  # (what, k, m)
    cw = case.line.slowest_contact_wire()
    heads = {(p.name, p.masses_kg[0]) for p in case.pantographs}
    for name, head in sorted(heads, key=lambda hm: hm[1]):
        springs.append((f"contact.stiffness_N_m (pantograph {name!r})", run.contact.stiffness_N_m,
                        _two_masses(head, cw.linear_density_kg_m * h)))
    for k, sec in enumerate(case.line.sections):
        drp, mw = sec.droppers, sec.messenger_wire
        if drp is None or mw is None or not sec.n_droppers:
            continue
        where = f"section {k} " if len(case.line.sections) > 1 else ""
        # by length: the lengths need the statics; the system height bounds them from above
        # (the messenger wire sags), so EA / height bounds the stiffness from below
        length = sec.system_height_m
        half = drp.mass(length) / 2
        m_cw = sec.contact_wire.linear_density_kg_m * h + half + drp.contact_wire_clamp_mass_kg
        what = f"{where}droppers.stiffness_N_m" if drp.axial_stiffness_N is None else \
            f"{where}droppers.axial_stiffness_N / system_height_m"
        springs.append((what, drp.stiffness(length),
                        _two_masses(m_cw, mw.linear_density_kg_m * h + half)))
    out = []
    for what, k, m in springs:
        omega = math.sqrt(k / m)
        if omega * dt > 1.0:
            out.append(f"{what} = {k:g} N/m on about {m:.3g} kg gives sqrt(k/m) = {omega:.3g} "
                       f"rad/s, above 1/dt = {1 / dt:.3g} 1/s: the time step cannot resolve it "
                       "(expect chatter and force spikes); " + (
                           f"reduce 'solver.time_step_s' (= {dt:g} s; 0.001 s is the usual "
                           f"step) below {1 / omega:.2g} s, or lower the stiffness below "
                           f"{m / dt**2:.3g} N/m" if dt > 0.001 + 1e-12 else
                           f"lower the stiffness below {m / dt**2:.3g} N/m or the time step "
                           f"below {1 / omega:.2g} s"))
    return out


def load_time_function(kind: int, params: np.ndarray, t: float) -> float:
    """Value of a point load at time t (N); ``kind`` a LoadKind (the kernel's twin is
    ``TaichiSolver._load_value``)."""
    amp, freq, start, dur = params
    if kind == LoadKind.GAUSSIAN:
        return amp * math.exp(-0.5 * ((t - start) / dur) ** 2)
    if t < start:
        return 0.0
    tau = t - start
    if kind == LoadKind.STEP:
        return amp
    if kind == LoadKind.SINE:
        return amp * math.sin(2.0 * math.pi * freq * tau)
    if kind == LoadKind.HALF_SINE:
        return amp * math.sin(math.pi * tau / dur) if tau <= dur else 0.0
    ramp = math.sin(0.5 * math.pi * tau / dur) ** 2 if tau < dur else 1.0
    return amp * ramp * math.sin(2.0 * math.pi * freq * tau)
