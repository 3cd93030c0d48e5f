"""The equations of motion of the whole system in plain numpy: where each pantograph touches
which wire, the dropper, contact and damper states, the internal and external forces, and the
consistent initial state. Both steppers start from :func:`initial_state`; the reference stepper
(``reference``) iterates these forces, the fast one has their kernel twins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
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
    shape = hermite_shape(xi, h)
    v0 = float(shape @ np.array([
        model.static.contact_v[e], model.static.contact_theta[e],
        model.static.contact_v[e + 1], model.static.contact_theta[e + 1]]))
    v0 += float(shape @ np.array([model.deviation[e], model.deviation_slope[e],
                                  model.deviation[e + 1], model.deviation_slope[e + 1]]))
    return ContactPoint(True, dofs, n, v0, section.index)


def contact_points(model: Model, x: float) -> list[ContactPoint]:
    """The contact channels of a pantograph at x: the wire of section k is channel k % 2 (an
    overlap joins consecutive sections, so its two wires never share a channel). Where the
    sections k and k + 2 meet (section k + 1 just twice the overlap long: its two overlaps
    touch), x is on both their anchors: the channel is section k's, as the fast path has it."""
    pts = [_OFF] * MAX_CHANNELS
    for sec in model.contact_sections(x):  # (in line order)
        if not pts[sec.index % MAX_CHANNELS].on_line:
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
    # (a channel off every wire has an infinite penetration: 0 N/m times it warned)
    return model.contact_stiffness * np.where(flags.contact, pen, 0.0)


def contact_forces(model: Model, v: np.ndarray, flags: Flags, t: float) -> np.ndarray:
    """Total contact force of every pantograph (N)."""
    return channel_forces(model, v, flags, t).sum(axis=1)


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
