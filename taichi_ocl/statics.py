"""Static equilibrium of the catenary before the dynamic run (seed Sec. 2.3-2.4).

The contact wire, pinned at the supports, carries its weight, the clamp masses
and the dropper forces; the dropper forces are chosen so that the contact wire
passes through its pre-sag target at every dropper (a parabola of the given
sag-to-span ratio). The messenger wire, pinned at the brackets at system
height, carries its weight and the dropper forces. A dropper that would have
to push, or a messenger wire that would sag below the contact wire, is an error.

In an overlap the contact wire out of running is raised (:class:`OverlapRise`): its steady
arms hold it, and its droppers pull it, to the raised heights, so the dropper forces are those
that hold the raised wire in equilibrium at its tension; the messenger wire stays at system
height at the brackets, so the droppers there are shorter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import stitch
from .config import ConfigError, TensionSection
from .mesh import CONTACT, MESSENGER, Stations, assemble_wire, dof, wire_weight_load


@dataclass(frozen=True)
class StaticState:
    """Equilibrium of the catenary under gravity."""

    contact_v: np.ndarray  #: CW height at each station, relative to the CW support level (m)
    contact_theta: np.ndarray  #: CW slope at each station
    messenger_v: np.ndarray  #: MW height at each station, same reference (m)
    messenger_theta: np.ndarray  #: MW slope at each station
    dropper_force: np.ndarray  #: static dropper tensions f0 (N)
    contact_reaction: np.ndarray  #: vertical force of each support on the CW (N)
    messenger_reaction: np.ndarray  #: vertical force of each support on the MW (N)
    weight: float  #: total weight carried by the supports (N)
    out_of_balance_N: float = 0.0  #: largest force left unbalanced at a free DOF of a wire (N)
    dropper_top: np.ndarray | None = None  #: height of each dropper's upper end (MW or stitch)
    stitch_v: np.ndarray | None = None  #: height of every stitch-wire node (``stitch.layout``)
    #: (m, one per dropper) how far the contact wire hangs above the lowest point each dropper
    #: reaches: > 0 for a dropper a sample's lengths leave slack in the static state (its
    #: tension 0), 0 for the taut ones; None: every dropper taut
    dropper_gap: np.ndarray | None = None
    stitch_x: np.ndarray | None = None  #: position of every stitch-wire node (m), as stitch_v


@dataclass(frozen=True)
class OverlapRise:
    """How a tension section's contact wire rises out of running at its overlaps (x from the
    section's first support, m). From an overlap's middle, where both wires are at running
    height (or over ``level_m`` about it), the wire rises as ``rise (2 s^2 - s^3)`` (s = 0 at the
    middle, or the level stretch's end, 1 at the anchor):
    level at the middle, so the handover is smooth, and still climbing into the anchor (at the
    mean slope ``rise / distance``), as built lines do, rather than arriving level."""

    rise_m: float  #: height above running height at the anchor support (m)
    length_m: float  #: the section's length (its last anchor support)
    taking_over_m: float | None = None  #: middle of the overlap at the start (None: no overlap)
    leaving_m: float | None = None  #: middle of the overlap at the end (None: no overlap)
    level_m: float = 0.0  #: length about the middle at running height (the rise starts after)

    def height(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        out = np.zeros_like(x)
        half = 0.5 * self.level_m
        if self.leaving_m is not None:
            start = self.leaving_m + half
            s = np.clip((x - start) / (self.length_m - start), 0.0, 1.0)
            out += self.rise_m * s**2 * (2.0 - s)
        if self.taking_over_m is not None:
            end = self.taking_over_m - half
            s = np.clip((end - x) / end, 0.0, 1.0)
            out += self.rise_m * s**2 * (2.0 - s)
        return out


def largest_presag(forces: np.ndarray, level_forces: np.ndarray, ratio: float
                   ) -> tuple[float, int]:
    """The largest pre-sag ratio whose static dropper forces all stay in tension, and the
    dropper that sets it, from the forces at ``ratio`` and with a level wire (ratio 0): they
    are affine in the ratio (dropper masses fixed). (0, a dropper that pushes) if even the level
    wire needs one to push."""
    if (level_forces <= 0.0).any():
        return 0.0, int(np.argmin(level_forces))
    slope = (forces - level_forces) / ratio
    reach = np.full(len(forces), np.inf)
    falling = slope < 0.0
    reach[falling] = -level_forces[falling] / slope[falling]
    k = int(np.argmin(reach))
    return float(reach[k]), k


def _down(x: float, digits: int = 3) -> float:
    """``x`` rounded down to ``digits`` significant digits (0.0021375 -> 0.00213)."""
    if not 0.0 < x < np.inf:
        return x
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return float(math.floor(x / scale) * scale)


def _ordinal(n: int) -> str:
    """1st, 2nd, 3rd, 4th, ..., 11th, 12th, 13th, 21st."""
    tail = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{tail}"

def presag_target(x_in_span: np.ndarray, span: float, ratio: float,
                  ends: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Parabolic pre-sag of the contact wire: ``-4 s xi (1 - xi)``, s = ratio * span, zero at
    the supports (xi = x / span), or, given ``ends`` (the first and last dropper of the span,
    from its first support), zero at those two droppers (xi = (x - first) / (last - first)):
    the sag s is then reached half way between them."""
    if ends is None:
        xi = x_in_span / span
    else:
        first, last = (np.asarray(e, dtype=float) for e in ends)
        width = last - first
        xi = np.divide(x_in_span - first, width, out=np.zeros(np.broadcast(x_in_span, width).shape),
                       where=width > 0.0)  # a single dropper is its own first and last: 0
    return -4.0 * ratio * span * xi * (1.0 - xi)


def presag_ends(line: TensionSection, dropper_span: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """First and last dropper (from the span's first support) of each dropper's span, when the
    pre-sag runs between the end droppers (``presag_between = "end_droppers"``); else None."""
    if line.presag_between != "end_droppers":
        return None
    layouts = line.layouts()
    first = np.array([layouts[s][0] for s in dropper_span], dtype=float)
    last = np.array([layouts[s][-1] for s in dropper_span], dtype=float)
    return first, last


def dropper_lengths(static: StaticState, st: Stations) -> np.ndarray:
    """Static length of every dropper (m): the height of its upper end (messenger or stitch
    wire) minus the contact wire's at it."""
    top = static.messenger_v[st.dropper] if static.dropper_top is None else static.dropper_top
    length = top - static.contact_v[st.dropper]
    return length if static.dropper_gap is None else length + static.dropper_gap


def _slack_presag_solve(k: sp.csr_matrix, f: np.ndarray, supports: list[int],
                        heights: np.ndarray, rows: np.ndarray, target: np.ndarray):
    """``_presag_solve`` for tension-only droppers: (forces, gaps). A dropper holds the wire
    at its target and pulls (force > 0), or is slack (force 0) with the wire at or above its
    target (gap >= 0): a linear complementarity problem whose matrix, the compliance of the
    wire at the droppers, is symmetric positive definite, solved as the non-negative least
    squares problem it is (``scipy.optimize.nnls``); the taut droppers' forces are then solved
    exactly for their targets."""
    from scipy.optimize import nnls

    free = np.setdiff1d(np.arange(k.shape[0]), supports)
    at = np.searchsorted(free, rows)
    lu = spla.splu(k[free][:, free].tocsc())
    unloaded = lu.solve(f[free] - k[free][:, supports] @ heights)[at]
    unit = np.zeros((len(free), len(rows)))
    unit[at, np.arange(len(rows))] = 1.0
    compliance = lu.solve(unit)[at]
    compliance = 0.5 * (compliance + compliance.T)
    lower = np.linalg.cholesky(compliance)  # C = L L^T: min |L^T f - b|, L b = target - u0
    b = np.linalg.solve(lower, target - unloaded)
    guess, _ = nnls(lower.T, b, maxiter=50 * len(rows))
    taut = guess > 0.0
    forces = np.zeros(len(rows))
    if taut.any():
        forces[taut] = _presag_solve(k, f, supports, heights, rows[taut], target[taut])
    wire = unloaded + compliance @ forces
    gaps = np.where(taut, 0.0, wire - target)
    return forces, np.maximum(gaps, 0.0), taut, float(np.min(gaps, initial=0.0))


def _dropper_weight(mass, g: float, nd: int) -> float:
    """Weight (N) of ``nd`` droppers' lumped masses: one mass for all, or one per dropper."""
    if np.ndim(mass) == 0:
        return mass * g * nd
    return float(np.sum(mass)) * g


def _pinned_solve(k: sp.csr_matrix, f: np.ndarray, fixed: list[int], values: np.ndarray):
    """Solve K u = f with u[fixed] = values; return u and the reactions."""
    n = k.shape[0]
    free = np.setdiff1d(np.arange(n), fixed)
    u = np.zeros(n)
    u[fixed] = values
    kff = k[free][:, free].tocsc()
    u[free] = spla.spsolve(kff, f[free] - k[free][:, fixed] @ values)
    return u, k @ u - f


def _wire_system(st: Stations, wire: int, cfg, weight_per_length: float,
                 n_dof: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """Stiffness and weight load of one wire on its own (v, theta) DOFs, station order."""
    _, k = assemble_wire(st.x, wire, cfg.tension_N, cfg.linear_density_kg_m,
                         cfg.bending_stiffness_N_m2, n_dof)
    own = np.sort(np.concatenate([dof(np.arange(st.n), wire), dof(np.arange(st.n), wire, True)]))
    return k[own][:, own].tocsr(), wire_weight_load(st.x, wire, weight_per_length, n_dof)[own]


def _presag_solve(k: sp.csr_matrix, f: np.ndarray, supports: list[int], heights: np.ndarray,
                  rows: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Dropper forces that put u[rows] on target, the supports held at ``heights``: the
    saddle-point system ``[K -E; E^T 0] [u; f0] = [f - K_s h; target]`` on the free DOFs
    (E: unit loads at the droppers)."""
    free = np.setdiff1d(np.arange(k.shape[0]), supports)
    nf, nd = len(free), len(rows)
    e = sp.csr_matrix((np.ones(nd), (np.searchsorted(free, rows), np.arange(nd))), shape=(nf, nd))
    kkt = sp.bmat([[k[free][:, free], -e], [e.T, None]], format="csc")
    rhs = f[free] - k[free][:, supports] @ heights
    sol = spla.spsolve(kkt, np.concatenate([rhs, target]))
    return sol[nf:]


#: a dropper mass that follows its length (rho L): the statics are solved again with the
#: lengths found until no length changes by more than this (m); the dropper weight moves the
#: messenger wire by well under 1 % of the change of length, so a few solves do
LENGTH_TOLERANCE_M = 1e-12
#: m; a slack dropper's wire this far below its reach is still taken as at it (the round-off of
#: the complementarity solve), beyond it the state is refused
SLACK_TOLERANCE_M = 1e-9
#: m; the lengths' tolerance where droppers hang slack (``LENGTH_TOLERANCE_M`` otherwise)
SLACK_LENGTH_TOLERANCE_M = 1e-10
MAX_LENGTH_SOLVES = 50


def solve_statics(line: TensionSection, st: Stations, rise: OverlapRise | None = None,
                  dropper_lengthening: np.ndarray | None = None) -> StaticState:
    """The equilibrium of one tension section (x from its first support), its contact wire
    raised out of running where ``rise`` says and held lower by droppers longer than drawn by
    ``dropper_lengthening`` (m, one per dropper).

    With ``droppers.mass_per_length_kg_m`` each dropper weighs rho L g, L its static length,
    which the equilibrium sets: the solve is repeated from massless droppers with the lengths
    found until they settle (``LENGTH_TOLERANCE_M``). The dropper stiffness does not enter."""
    drp = line.droppers
    if drp is None or drp.mass_per_length_kg_m is None:
        return _solve(line, st, rise, dropper_lengthening, drp.mass() / 2.0 if drp else 0.0)
    if not len(st.dropper):
        return _solve(line, st, rise, dropper_lengthening, 0.0)
    lengths = np.zeros(len(st.dropper))
    for _ in range(MAX_LENGTH_SOLVES):
        # (checked once settled: the first solve's massless droppers pushed where the real,
        # heavier ones do not, and a line was refused for a state it never has: found by review)
        static = _solve(line, st, rise, dropper_lengthening, drp.mass(lengths) / 2.0, check=False)
        new = dropper_lengths(static, st)
        change = float(np.abs(new - lengths).max())
        # (droppers hanging slack leave the taut ones' forces some 3e-9 N of round-off, a
        # soft stitch wire 2e-12 m of length: the lengths cycled there, and the sample was
        # refused after 50 solves: a review)
        tolerance = LENGTH_TOLERANCE_M if static.dropper_gap is None else SLACK_LENGTH_TOLERANCE_M
        if change <= tolerance:
            # the state solved with these lengths' masses (they moved by at most the tolerance)
            return _solve(line, st, rise, dropper_lengthening, drp.mass(lengths) / 2.0)
        lengths = new
    raise ConfigError(f"statics: the dropper lengths did not settle in {MAX_LENGTH_SOLVES} "
                      f"solves (last change {change:.3g} m) with 'droppers.mass_per_length_kg_m' "
                      f"= {drp.mass_per_length_kg_m}; expected a dropper weight far below the "
                      "wires' (kg/m)")


def _solve(line: TensionSection, st: Stations, rise: OverlapRise | None,
           dropper_lengthening: np.ndarray | None, half, check: bool = True) -> StaticState:
    """The equilibrium with ``half`` of every dropper's mass (kg; one for all, or one per
    dropper) lumped on each wire; ``check``: refuse a state no line can have (a dropper that
    pushes, a wire below another)."""
    g = line.gravity_m_s2
    n_dof = 4 * st.n
    cw = line.contact_wire
    k_c, f_c = _wire_system(st, CONTACT, cw, cw.linear_density_kg_m * g, n_dof)
    clamp = line.droppers.contact_wire_clamp_mass_kg if line.droppers else 0.0
    mw_clamp = line.droppers.messenger_wire_clamp_mass_kg if line.droppers else 0.0
    f_c[2 * st.dropper] -= (half + clamp) * g
    arm_mass = line.supports.registration_arm_mass_kg if line.supports else 0.0
    f_c[2 * st.support[1:-1]] -= arm_mass * g
    sup = list(2 * st.support)
    raised = rise.height if rise is not None else np.zeros_like
    cw_support = raised(st.x[st.support])  # the steady arms hold the raised wire
    nd = len(st.dropper)
    gap = None  # (set where a sample's dropper lengths leave droppers slack)
    if nd:
        span_m = np.array(line.span_lengths())[st.dropper_span]
        x_in = st.x[st.dropper] - np.array(line.span_starts())[st.dropper_span]
        target = presag_target(x_in, span_m, line.presag_ratio,
                               presag_ends(line, st.dropper_span)) + raised(st.x[st.dropper])
        if dropper_lengthening is not None:
            target = target - dropper_lengthening
        f0 = _presag_solve(k_c, f_c, sup, cw_support, 2 * st.dropper, target)
        lengthened = dropper_lengthening is not None and np.any(dropper_lengthening != 0.0)
        # a sample's lengths a tension-only dropper cannot follow: it hangs slack (a
        # Monte-Carlo sample was refused, and its statistics left out: the worst cases); but
        # a line whose droppers cannot hold it as drawn is the design's fault, and keeps its
        # message (a position deviation of 0.1 mm let an impossible pre-sag run: a review)
        if lengthened and np.any(f0 <= 0.0) and np.all(_presag_solve(
                k_c, f_c, sup, cw_support, 2 * st.dropper, target + dropper_lengthening) > 0.0):
            f0, gap, taut, worst = _slack_presag_solve(k_c, f_c, sup, cw_support, 2 * st.dropper,
                                                       target)
            if check and (not taut.any() or np.any(f0[taut] <= 0.0)
                          or worst < -SLACK_TOLERANCE_M):
                raise ConfigError(
                    "statics: no state of tension-only droppers holds the contact wire with this "
                    "sample's dropper lengths ("
                    + ("every dropper would hang slack" if not taut.any() else
                       f"a dropper {max(-worst, 0.0):.3g} m below its reach")
                    + "); lower 'irregularity.dropper_length_std_m' (or change its seed)")
    else:
        f0 = np.zeros(0)
    f_c_total = f_c.copy()
    f_c_total[2 * st.dropper] += f0
    u_c, r_c = _pinned_solve(k_c, f_c_total, sup, cw_support)
    weight = cw.linear_density_kg_m * g * line.length_m + _dropper_weight(half + clamp, g, nd) \
        + arm_mass * g * (len(st.support) - 2)
    contact_reaction = r_c[sup]
    free_c = np.setdiff1d(np.arange(len(r_c)), sup)
    unbalanced = float(np.abs(r_c[free_c]).max(initial=0.0))

    mw = line.messenger_wire
    stitch_v = stitch_x = None
    if mw is not None:
        # the messenger wire and its stitch wires on their own DOFs: 2 per station, then the
        # stitch wires' (stitch.layout numbers them after the section's 4 per station)
        lay = stitch.layout(line, st)
        extra = lay.n_extra if lay is not None else 0
        n_full = n_dof + extra
        _, k_full = assemble_wire(st.x, MESSENGER, mw.tension_N, mw.linear_density_kg_m,
                                  mw.bending_stiffness_N_m2, n_full)
        f_full = wire_weight_load(st.x, MESSENGER, mw.linear_density_kg_m * g, n_full)
        upper = np.asarray(dof(st.dropper, MESSENGER), dtype=np.int64)
        if lay is not None:
            sw = line.stitch_wire
            _, k_s = stitch.assemble(lay, sw, n_full)
            k_full = k_full + k_s
            f_full += stitch.weight_load(lay, sw.linear_density_kg_m * g, n_full)
            upper = lay.upper
            weight += sw.linear_density_kg_m * g * float(lay.lengths.sum())
        np.add.at(f_full, upper, -((half + mw_clamp) * g + f0))
        own = np.concatenate([np.sort(np.concatenate([dof(np.arange(st.n), MESSENGER),
                                                      dof(np.arange(st.n), MESSENGER, True)])),
                              np.arange(n_dof, n_full)])
        local = np.full(n_full, -1)
        local[own] = np.arange(len(own))
        k_m, f_m = k_full.tocsr()[own][:, own].tocsr(), f_full[own]
        u_m, r_m = _pinned_solve(k_m, f_m, sup, np.full(len(sup), line.system_height_m))
        weight += mw.linear_density_kg_m * g * line.length_m \
            + _dropper_weight(half + mw_clamp, g, nd)
        messenger_reaction = r_m[sup]
        free_m = np.setdiff1d(np.arange(len(r_m)), sup)
        unbalanced = max(unbalanced, float(np.abs(r_m[free_m]).max(initial=0.0)))
        m_v, m_t = u_m[0:2 * st.n:2], u_m[1:2 * st.n:2]
        top = u_m[local[upper]]
        on_stitch = upper != dof(st.dropper, MESSENGER)
        if lay is not None:
            stitch_v = u_m[local[lay.node_v]]
            stitch_x = st.x[lay.node_station]
    else:
        messenger_reaction = np.zeros(len(st.support))
        m_v = m_t = np.zeros(st.n)
        top = m_v[st.dropper]
        on_stitch = np.zeros(nd, dtype=bool)

    c_v, c_t = u_c[0::2], u_c[1::2]
    def named(i: int) -> str:  # (counted from 0 within the tension section: said so)
        span = int(st.dropper_span[i])
        nth = i - int(np.searchsorted(st.dropper_span, span)) + 1
        return f"dropper {i} (the {_ordinal(nth)} of span {span}) at x = {st.x[st.dropper[i]]:.3f} m"

    for i, (s, f) in enumerate(zip(st.dropper, f0, strict=True) if check else ()):
        where = named(i)
        if gap is not None and f == 0.0:
            pass  # slack in the static state (a sample's dropper lengths): its tension is 0
        elif f <= 0.0:
            lifted = rise is not None and raised(st.x[s]) > 0.0
            what = "the raised wire of the overlap" if lifted else "the pre-sag target"
            steeper = f", shorten 'overlap_level_m' (= {rise.level_m:g} m)" \
                if rise is not None and rise.level_m > 0.0 else ""
            fix = f"lower 'overlap_rise_m'{steeper} or lengthen the overlap ('overlap_spans')" \
                if lifted else "reduce 'presag_ratio' or move the droppers"
            drawn_holds = lengthened and np.all(_presag_solve(
                k_c, f_c, sup, cw_support, 2 * st.dropper, target + dropper_lengthening) > 0.0)
            if drawn_holds:  # (the sample's fault; else the design's, said as such)
                what += " with this sample's dropper lengths"
                fix = "lower 'irregularity.dropper_length_std_m' (or change its seed)"
            elif not lifted and line.presag_ratio > 0.0:  # how far it may go: a designer's
                # next question (the forces are affine in the ratio: two solves tell)
                flat = target - presag_target(x_in, span_m, line.presag_ratio,
                                              presag_ends(line, st.dropper_span))
                level = _presag_solve(k_c, f_c, sup, cw_support, 2 * st.dropper, flat)
                best, limit = largest_presag(f0, level, line.presag_ratio)
                best = _down(best)  # (shown so that the figure itself still holds)
                follow = line.droppers is not None and \
                    line.droppers.mass_per_length_kg_m is not None
                about = " about" if follow else ""  # (then not affine: the masses move too)
                on_rise = " on the overlap's raised wire" if rise is not None and \
                    raised(st.x[st.dropper[limit]]) > 0.0 else ""
                by = f"; {'it' if limit == i else named(limit)}{on_rise} sets it"
                fix = (f"reduce 'presag_ratio' (= {line.presag_ratio:g}; these droppers hold at "
                       f"most{about} {best:g}, a sag of {best * span_m[limit] * 1e3:.0f} mm in a "
                       f"{span_m[limit]:g} m span{by}) or move the droppers" if best > 0.0 else
                       f"move the droppers: even a level wire (no pre-sag) would need "
                       f"{'it' if limit == i else named(limit)}{on_rise} to push" if rise is None
                       else f"even without pre-sag the overlap's rise would need "
                       f"{'it' if limit == i else named(limit)}{on_rise} to push: lower "
                       f"'overlap_rise_m' (= {rise.rise_m:g} m){steeper} or lengthen the overlap "
                       "('overlap_spans')")
            raise ConfigError(f"statics: {where} would need to push (static force {f:.2f} N): "
                              f"{what} cannot be held by tension-only droppers; {fix}")
        if on_stitch[i] and top[i] - c_v[s] <= 0.0:
            raise ConfigError(f"statics: {where}: the stitch wire sags "
                              f"{c_v[s] - top[i]:.3f} m below the contact wire; increase "
                              "'stitch_wire.tension_N' (= "
                              f"{line.stitch_wire.tension_N:g} N) or shorten the stitch wire")
        if m_v[s] - c_v[s] <= 0.0:
            if rise is not None and raised(st.x[s]) > 0.0:
                raise ConfigError(f"statics: {where}: the contact wire raised for the overlap "
                                  f"reaches {c_v[s] - m_v[s]:.3f} m above the messenger wire; "
                                  "lower 'overlap_rise_m' (well below 'system_height_m')")
            raise ConfigError(f"statics: {where}: the messenger wire sags "
                              f"{c_v[s] - m_v[s]:.3f} m below the contact wire; increase "
                              "the messenger tension ('messenger_wire.tension_N' = "
                              f"{line.messenger_wire.tension_N:g} N; messenger wires run at "
                              "7-25 kN) or 'system_height_m' (= "
                              f"{line.system_height_m:g} m)")
    return StaticState(c_v, c_t, m_v, m_t, f0, contact_reaction, messenger_reaction, weight,
                       unbalanced, top, stitch_v, gap, stitch_x)
