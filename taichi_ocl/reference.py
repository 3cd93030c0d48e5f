"""Plain reference implementation: full sparse system, active-set iteration, sparse LU.

Written for clarity, not speed: every step assembles the tangent of the whole
system (catenary and pantographs) for the current dropper / contact / damper
states, solves the HHT-alpha equation (seed Eq. 15a) for the new accelerations,
re-evaluates the states at the solution and repeats until they stop changing.
The fast Taichi path must reproduce it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .droppers import dropper_linear_force
from .elements import hermite_shape
from .model import Model, load_time_function
from .pantograph import MAX_LEVELS
from .state import Flags, State

MAX_CHANNELS = 2  #: contact wires one pantograph can touch at once (two in an overlap)


@dataclass(frozen=True)
class ContactPoint:
    on_line: bool
    dofs: np.ndarray  #: 4 CW DOFs of the element in contact
    shape: np.ndarray  #: Hermite N(xi), zero on fixed DOFs
    static_height: float
    section: int = -1  #: tension section of the wire


_OFF = ContactPoint(False, np.zeros(4, dtype=np.int64), np.zeros(4), 0.0)


def contact_point(model: Model, x: float, section) -> ContactPoint:
    st = model.stations
    e, xi = model.locate(x, section)
    h = st.x[e + 1] - st.x[e]
    dofs = np.array([4 * e, 4 * e + 1, 4 * e + 4, 4 * e + 5])
    n = hermite_shape(xi, h)
    n[np.isin(dofs, model.fixed)] = 0.0
    v0 = float(hermite_shape(xi, h) @ np.array([
        model.static.contact_v[e], model.static.contact_theta[e],
        model.static.contact_v[e + 1], model.static.contact_theta[e + 1]]))
    return ContactPoint(True, dofs, n, v0, section.index)


def contact_points(model: Model, x: float) -> list[ContactPoint]:
    """The contact channels of a pantograph at x: the wire of section k is channel k % 2 (an
    overlap joins consecutive sections, so its two wires never share a channel)."""
    pts = [_OFF] * MAX_CHANNELS
    for sec in model.contact_sections(x):
        pts[sec.index % MAX_CHANNELS] = contact_point(model, x, sec)
    return pts


def penetrations(model: Model, v: np.ndarray, t: float
                 ) -> tuple[np.ndarray, list[list[ContactPoint]]]:
    """Penetration (P, channels) of every pantograph into each wire it may touch."""
    pts = [contact_points(model, x) for x in model.pantograph_positions(t)]
    pen = np.full((model.n_pantographs, MAX_CHANNELS), -np.inf)
    for p, chans in enumerate(pts):
        head = model.head_base[p] + v[model.n_catenary + MAX_LEVELS * p]
        for c, cp in enumerate(chans):
            if cp.on_line:
                pen[p, c] = head - (cp.static_height + cp.shape @ v[cp.dofs])
    return pen, pts


def dropper_stretch(model: Model, v: np.ndarray) -> np.ndarray:
    return v[model.dropper_mw] - v[model.dropper_cw]


def dropper_linear_force_at(model: Model, v: np.ndarray, vd: np.ndarray) -> np.ndarray:
    """Eq. 11 force of every dropper for the state (v, vd), as if all were taut."""
    return dropper_linear_force(model.dropper_f0, model.dropper_kd, model.dropper_cd,
                                dropper_stretch(model, v), dropper_stretch(model, vd))


def evaluate_flags(model: Model, v: np.ndarray, vd: np.ndarray, t: float) -> Flags:
    f = dropper_linear_force_at(model, v, vd)
    pen, pts = penetrations(model, v, t)
    on = np.array([[cp.on_line for cp in chans] for chans in pts], dtype=bool
                  ).reshape(model.n_pantographs, MAX_CHANNELS)
    contact = on & (pen > 0.0) if not model.bilateral else on
    if model.contact_stiffness == 0.0:
        contact = np.zeros_like(contact)
    low = np.array([model.n_catenary + MAX_LEVELS * p + pm.lowest
                    for p, pm in enumerate(model.pantographs)], dtype=np.int64)
    return Flags(f < 0.0, contact, vd[low] < 0.0 if len(low) else np.zeros(0, dtype=bool))


def external_force(model: Model, t: float) -> np.ndarray:
    f = np.zeros(model.n_total)
    for d, k, prm in zip(model.load_dof, model.load_kind, model.load_params, strict=True):
        f[d] += load_time_function(int(k), prm, t)
    for p, pm in enumerate(model.pantographs):
        f[model.n_catenary + MAX_LEVELS * p: model.n_catenary + MAX_LEVELS * (p + 1)] += pm.load
    return f


def _roof_damping(pm, down: bool) -> float:
    return pm.roof_damping_down if down else pm.roof_damping_up


def internal_force(model: Model, v: np.ndarray, vd: np.ndarray, flags: Flags,
                   t: float) -> np.ndarray:
    """Restoring forces for the given states (linear in v, vd once the states are fixed)."""
    nc = model.n_catenary
    f = np.zeros(model.n_total)
    f[:nc] = model.stiffness @ v[:nc] + model.damping @ vd[:nc]
    s = flags.slack
    if np.any(s):
        flin = dropper_linear_force(model.dropper_f0[s], model.dropper_kd[s], model.dropper_cd[s],
                                    dropper_stretch(model, v)[s], dropper_stretch(model, vd)[s])
        np.add.at(f, model.dropper_cw[s], flin)
        np.add.at(f, model.dropper_mw[s], -flin)
    pen, pts = penetrations(model, v, t)
    for p, pm in enumerate(model.pantographs):
        sl = slice(nc + MAX_LEVELS * p, nc + MAX_LEVELS * (p + 1))
        f[sl] += pm.stiffness @ v[sl] + pm.damping @ vd[sl]
        low = sl.start + pm.lowest
        f[low] += _roof_damping(pm, flags.damper_down[p]) * vd[low]
        for c in range(MAX_CHANNELS):
            if flags.contact[p, c]:
                fc = model.contact_stiffness * pen[p, c]
                f[pts[p][c].dofs] -= fc * pts[p][c].shape
                f[sl.start] += fc
    return f


def channel_forces(model: Model, v: np.ndarray, flags: Flags, t: float) -> np.ndarray:
    """Contact force (P, channels) on each wire a pantograph touches (N)."""
    pen, _ = penetrations(model, v, t)
    return np.where(flags.contact, model.contact_stiffness * pen, 0.0)


def contact_forces(model: Model, v: np.ndarray, flags: Flags, t: float) -> np.ndarray:
    """Total contact force of every pantograph (N)."""
    return channel_forces(model, v, flags, t).sum(axis=1)


def _base_blocks(model: Model) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """Mass, stiffness and damping of the whole system, droppers taut, no contact (cached)."""
    if "reference_blocks" not in model.extras:
        k = sp.block_diag([model.stiffness] + [sp.csr_matrix(p.stiffness)
                                               for p in model.pantographs], format="csr")
        c = sp.block_diag([model.damping] + [sp.csr_matrix(p.damping)
                                             for p in model.pantographs], format="csr")
        model.extras["reference_blocks"] = (model.full_mass(), k, c)
    return model.extras["reference_blocks"]


def tangent(model: Model, flags: Flags, t: float) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Stiffness and damping of the whole system for the given states."""
    nc, n = model.n_catenary, model.n_total
    _, k0, c0 = _base_blocks(model)
    kr, kc_, kv, cr, cc, cv = [], [], [], [], [], []
    for d in np.flatnonzero(flags.slack):
        i, j = model.dropper_cw[d], model.dropper_mw[d]
        for rows, cols, vals, val in ((kr, kc_, kv, model.dropper_kd[d]),
                                      (cr, cc, cv, model.dropper_cd[d])):
            rows += [i, j, i, j]
            cols += [i, j, j, i]
            vals += [-val, -val, val, val]
    for p, pm in enumerate(model.pantographs):
        low = nc + MAX_LEVELS * p + pm.lowest
        cr.append(low)
        cc.append(low)
        cv.append(_roof_damping(pm, flags.damper_down[p]))
    _, pts = penetrations(model, np.zeros(n), t)
    for p, c in zip(*np.nonzero(flags.contact), strict=True):
        u = np.zeros(n)
        u[pts[p][c].dofs] = -pts[p][c].shape
        u[nc + MAX_LEVELS * p] = 1.0
        nz = np.flatnonzero(u)
        rr, cc2 = np.meshgrid(nz, nz, indexing="ij")
        kr += rr.ravel().tolist()
        kc_ += cc2.ravel().tolist()
        kv += (model.contact_stiffness * np.outer(u[nz], u[nz])).ravel().tolist()
    k = k0 + sp.coo_matrix((kv, (kr, kc_)), shape=(n, n))
    c = c0 + sp.coo_matrix((cv, (cr, cc)), shape=(n, n))
    return k.tocsr(), c.tocsr()


def initial_state(model: Model) -> State:
    """Static catenary, pantographs in static equilibrium pressing the wire, at rest."""
    n = model.n_total
    v = np.zeros(n)
    for p in range(model.n_pantographs):
        v[model.n_catenary + MAX_LEVELS * p: model.n_catenary + MAX_LEVELS * (p + 1)] = \
            model.pantograph_q0[p]
    return state_from(model, v, np.zeros(n))


def state_from(model: Model, v: np.ndarray, vd: np.ndarray, step: int = 0) -> State:
    """A consistent state (accelerations from the equation of motion) for given v, vd."""
    t = step * model.hht.dt
    flags = evaluate_flags(model, v, vd, t)
    g = internal_force(model, v, vd, flags, t) - external_force(model, t)
    a = spla.spsolve(model.full_mass().tocsc(), -g)
    return State(step, v.copy(), vd.copy(), a, g, flags)


def step(model: Model, state: State) -> State:
    """One HHT-alpha step with the active-set iteration."""
    hht = model.hht
    alpha, dt = hht.alpha, hht.dt
    b, gm = hht.beta * dt**2, hht.gamma * dt
    t1 = (state.step + 1) * dt
    v_pred = state.v + dt * state.vd + dt**2 * (0.5 - hht.beta) * state.a
    vd_pred = state.vd + dt * (1.0 - hht.gamma) * state.a
    mass = _base_blocks(model)[0]
    f_ext = external_force(model, t1)
    flags = state.flags
    for it in range(1, model.max_iterations + 1):  # noqa: B007 (it is reported after the loop)
        g_pred = internal_force(model, v_pred, vd_pred, flags, t1) - f_ext
        k, c = tangent(model, flags, t1)
        lhs = (mass + (1.0 + alpha) * (b * k + gm * c)).tocsc()
        a1 = spla.spsolve(lhs, alpha * state.g - (1.0 + alpha) * g_pred)
        v1, vd1 = v_pred + b * a1, vd_pred + gm * a1
        new = evaluate_flags(model, v1, vd1, t1)
        if new.same(flags):
            break
        flags = new
    g1 = internal_force(model, v1, vd1, flags, t1) - f_ext
    return State(state.step + 1, v1, vd1, a1, g1, flags, it)


def run(model: Model, n_steps: int | None = None, state: State | None = None,
        callback=None) -> State:
    """Advance ``n_steps`` (default: the whole run), calling ``callback(state)`` after each."""
    state = initial_state(model) if state is None else state
    n = model.n_steps - state.step if n_steps is None else n_steps
    if callback is not None and state.step == 0:
        callback(state)
    for _ in range(n):
        state = step(model, state)
        if callback is not None:
            callback(state)
    return state


def energy(model: Model, state: State) -> float:
    """Kinetic plus elastic energy of the linear (taut) catenary part (J)."""
    nc = model.n_catenary
    v, vd = state.v[:nc], state.vd[:nc]
    return 0.5 * float(vd @ (model.mass @ vd)) + 0.5 * float(v @ (model.stiffness @ v))


__all__ = ["Flags", "State", "initial_state", "state_from", "step", "run", "energy",
           "internal_force", "external_force", "evaluate_flags", "contact_forces", "replace"]
