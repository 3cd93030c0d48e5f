"""The immutable model of a case: everything that does not change during a run.

The unknowns of the dynamic problem are deviations from the static equilibrium
(seed Sec. 2.3). The full state vector is ``[catenary DOFs | 3 per pantograph]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .config import Case, ConfigError
from .contact import wire_height_at
from .mesh import CONTACT, DOFS_PER_STATION, MESSENGER, Stations, assemble_wire, build_stations, dof, locate
from .pantograph import MAX_LEVELS, PantographModel, build_pantograph, static_displacements
from .statics import StaticState, solve_statics
from .supports import anchor_dofs, support_masses, support_springs

LOAD_KINDS = ("step", "sine", "gaussian", "half_sine", "ramped_sine")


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
class Model:
    """What does not change during a run."""

    case: Case
    stations: Stations
    static: StaticState
    n_catenary: int  #: catenary DOFs
    mass: sp.csr_matrix  #: catenary mass (droppers, arms, clamps lumped; fixed DOFs unit)
    stiffness: sp.csr_matrix  #: catenary stiffness, every dropper taut
    damping: sp.csr_matrix  #: catenary damping, every dropper taut
    fixed: np.ndarray  #: fixed catenary DOFs
    dropper_cw: np.ndarray  #: CW DOF of each dropper
    dropper_mw: np.ndarray  #: MW DOF of each dropper
    dropper_kd: np.ndarray
    dropper_cd: np.ndarray
    dropper_f0: np.ndarray  #: static tension (N)
    support_cw: np.ndarray  #: CW DOF of each intermediate support (uplift)
    pantographs: tuple[PantographModel, ...]
    pantograph_q0: np.ndarray  #: (P, 3) initial level displacements
    head_base: np.ndarray  #: (P,) absolute head height minus head displacement (m)
    speed: float  #: m/s
    start_position: float  #: leading pantograph at t = 0 (m)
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
    section: tuple[float, float]
    extras: dict = field(default_factory=dict)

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
        return float(self.stations.x[-1])

    def pantograph_positions(self, t: float) -> np.ndarray:
        return np.array([self.start_position + self.speed * t - p.offset_m
                         for p in self.pantographs])

    def static_height(self, x: float) -> float:
        """Static CW height v0 at x (seed Eq. 6)."""
        e, xi = locate(self.stations.x, x)
        return wire_height_at(self.static.contact_v, self.static.contact_theta, self.stations.x,
                              e, xi)

    def full_mass(self) -> sp.csr_matrix:
        blocks = [self.mass] + [sp.csr_matrix(p.mass) for p in self.pantographs]
        return sp.block_diag(blocks, format="csr")


def _rayleigh(wire_cfg, m: sp.csr_matrix, k: sp.csr_matrix) -> sp.csr_matrix:
    a, b = wire_cfg.damping.rayleigh()
    return a * m + b * k


def _probe(x_stations: np.ndarray, wire: int, x: float) -> Probe:
    e, xi = locate(x_stations, x)
    return Probe(wire, e, xi, float(x_stations[e + 1] - x_stations[e]), float(x))


def default_section(n_spans: int, span: float) -> tuple[float, float]:
    """The two central spans (EN 50318 practice for the 10-span model), or the whole line."""
    if n_spans < 4:
        return 0.0, n_spans * span
    s = (n_spans - 1) // 2
    return s * span, (s + 2) * span


def build_model(case: Case) -> Model:
    """Mesh, statics and matrices of a case."""
    run, line = case.run, case.line
    st = build_stations(line.n_spans, line.span_length_m, line.layouts(),
                        run.solver.element_length_m)
    static = solve_statics(line, st)
    n = DOFS_PER_STATION * st.n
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
    lumped = np.zeros(n)
    spring = np.zeros(n)
    d_cw = dof(st.dropper, CONTACT)
    d_mw = dof(st.dropper, MESSENGER)
    nd = len(st.dropper)
    if nd:
        drp = line.droppers
        np.add.at(lumped, d_cw, drp.mass_kg / 2.0 + drp.contact_wire_clamp_mass_kg)
        np.add.at(lumped, d_mw, drp.mass_kg / 2.0)
        kd = np.full(nd, drp.stiffness_N_m)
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

    speed = run.train.speed_km_h / 3.6
    pantos = tuple(build_pantograph(cfg, run.train.speed_km_h, pl.offset_m)
                   for cfg, pl in zip(case.pantographs, run.train.pantographs, strict=True))
    kc = run.contact.stiffness_N_m
    q0 = np.zeros((len(pantos), MAX_LEVELS))
    head_base = np.zeros(len(pantos))
    for i, p in enumerate(pantos):
        q0[i] = static_displacements(p)
        x = run.train.start_position_m - p.offset_m
        e, xi = locate(st.x, x)
        v0 = wire_height_at(static.contact_v, static.contact_theta, st.x, e, xi)
        pen = p.static_contact_force / kc if kc > 0 else 0.0
        head_base[i] = v0 + pen - q0[i, 0]

    hht = HHT(run.solver.hht_alpha, run.solver.time_step_s)
    length = line.length_m
    if run.duration_s is not None:
        duration = run.duration_s
    else:
        end = run.end_position_m
        if end is None:
            end = length - line.span_length_m if line.n_spans > 1 else length
        duration = (end - run.train.start_position_m) / speed
        if duration <= 0:
            raise ConfigError(f"{case.source}: the leading pantograph starts at or beyond the end "
                              f"position {end} m; set 'end_position_m' or 'duration_s'")
    steps = duration / hht.dt
    # a duration is rounded; a run to an end position never passes it
    n_steps = int(round(steps)) if run.duration_s is not None else int(math.floor(steps + 1e-9))
    for i, p in enumerate(pantos):
        x_end = run.train.start_position_m + speed * n_steps * hht.dt - p.offset_m
        if x_end > length + 1e-9:
            raise ConfigError(f"{case.source}: pantograph {i} would leave the line (x = "
                              f"{x_end:.1f} m > {length} m) before the run ends; shorten "
                              "'duration_s' or 'end_position_m'")
    out = run.output
    if out.every_step or speed == 0:
        sample_every = 1
    else:
        sample_every = max(1, int(round(out.sample_spacing_m / (speed * hht.dt))))

    load_dof, load_kind, load_params = [], [], []
    for ld in run.loads:
        if ld.target == "pantograph":
            load_dof.append(n + MAX_LEVELS * ld.pantograph + ld.level)
        else:
            s = int(np.argmin(np.abs(st.x - ld.x_m)))
            d = int(dof(s, CONTACT if ld.target == "contact" else MESSENGER))
            if d in set(fixed.tolist()):
                raise ConfigError(f"{case.source}: load at x = {ld.x_m} m falls on an anchored "
                                  "node, where it would do nothing; move it inside the line")
            load_dof.append(d)
        load_kind.append(LOAD_KINDS.index(ld.kind))
        load_params.append([ld.amplitude_N, ld.frequency_Hz, ld.start_s, ld.duration_s])

    probes = tuple(_probe(st.x, CONTACT if p.wire == "contact" else MESSENGER, p.x_m)
                   for p in out.points)
    strain_probes = tuple(_probe(st.x, CONTACT, x) for x in out.strain_points_m)
    recorded = np.arange(nd) if out.all_droppers else np.array(out.droppers, dtype=np.int64)
    an = run.analysis
    s0, s1 = default_section(line.n_spans, line.span_length_m)
    section = (s0 if an.section_start_m is None else an.section_start_m,
               s1 if an.section_end_m is None else an.section_end_m)
    return Model(
        case=case, stations=st, static=static, n_catenary=n, mass=mass, stiffness=stiffness,
        damping=damping, fixed=fixed, dropper_cw=np.asarray(d_cw, dtype=np.int64),
        dropper_mw=np.asarray(d_mw, dtype=np.int64), dropper_kd=kd, dropper_cd=cd,
        dropper_f0=static.dropper_force, support_cw=np.asarray(dof(st.support[1:-1], CONTACT),
                                                               dtype=np.int64),
        pantographs=pantos, pantograph_q0=q0, head_base=head_base, speed=speed,
        start_position=run.train.start_position_m, contact_stiffness=kc,
        bilateral=run.contact.bilateral, load_dof=np.array(load_dof, dtype=np.int64),
        load_kind=np.array(load_kind, dtype=np.int64),
        load_params=np.array(load_params, dtype=float).reshape(-1, 4), hht=hht, n_steps=n_steps,
        sample_every=sample_every, max_iterations=run.solver.max_iterations, probes=probes,
        strain_probes=strain_probes, strain_distance=cw.distance_to_top_m,
        recorded_droppers=recorded, section=section,
    )


def range_warnings(model: Model) -> list[str]:
    """Where the case leaves the range in which the seed's model was shown to converge."""
    out = []
    run, line = model.case.run, model.case.line
    c_wave = line.contact_wire.wave_speed()
    if model.speed > 0.7 * c_wave:
        out.append(f"speed {run.train.speed_km_h:g} km/h is {model.speed / c_wave:.0%} of the "
                   f"contact-wire wave speed {c_wave * 3.6:.0f} km/h; EN 50119 asks for at most "
                   "70 %, and the contact force grows without bound at 100 %")
    if model.hht.dt > 0.001 + 1e-12:
        out.append(f"time step {model.hht.dt * 1e3:g} ms is above 1 ms: the seed (Sec. 2.5) shows "
                   "wrong-way dispersion with 3 ms")
    h_max = float(np.diff(model.stations.x).max())
    if h_max > 0.5 + 1e-9:
        out.append(f"elements up to {h_max:g} m are longer than 0.5 m, the seed's converged size")
    if model.speed > 0 and model.speed * model.hht.dt > 0.2 + 1e-12:
        out.append(f"the pantograph moves {model.speed * model.hht.dt:.2f} m per step; EN 50119 "
                   "asks for the contact force at least every 0.2 m")
    return out


def load_time_function(kind: int, params: np.ndarray, t: float) -> float:
    """Value of a point load at time t (N)."""
    amp, freq, start, dur = params
    name = LOAD_KINDS[kind]
    if name == "gaussian":
        return amp * math.exp(-0.5 * ((t - start) / dur) ** 2)
    if t < start:
        return 0.0
    tau = t - start
    if name == "step":
        return amp
    if name == "sine":
        return amp * math.sin(2.0 * math.pi * freq * tau)
    if name == "half_sine":
        return amp * math.sin(math.pi * tau / dur) if tau <= dur else 0.0
    ramp = math.sin(0.5 * math.pi * tau / dur) ** 2 if tau < dur else 1.0
    return amp * ramp * math.sin(2.0 * math.pi * freq * tau)
