"""Static elasticity of a catenary: the contact wire's uplift under a steady upward force.

What a designer computes first (EN 50119 practice): the uplift per force at every position
along a span, from the support to the next, and its non-uniformity ratio
``u = (e_max - e_min) / (e_max + e_min)``. The force pushes the contact wire up at one point;
droppers that the uplift would compress go slack (carry nothing), so the answer is found by
the same active-set idea as a time step: solve with a set of slack droppers, re-evaluate, repeat
until the set stops changing. The matrices are the model's own (``Model.stiffness``), so the
support, dropper and tension data are exactly those a run uses.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .model import Model
from .system import contact_point

log = logging.getLogger(__name__)

MAX_SLACK_ROUNDS = 50  #: active-set rounds before giving up on a position


@dataclass
class StaticUplift:
    """The static uplift solver of one model: factors kept per set of slack droppers."""

    model: Model
    _factors: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        m = self.model
        keep = np.ones(m.n_catenary)
        keep[m.fixed] = 0.0
        #: the catenary's stiffness with every dropper taut, unit rows on the fixed DOFs
        self._k = (m.stiffness + sp.diags(1.0 - keep)).tocsc()
        #: dropper stretch (MW minus CW displacement) as a matrix on the catenary DOFs
        nd = m.n_droppers
        self._w = sp.csr_matrix((np.r_[np.ones(nd), -np.ones(nd)],
                                 (np.r_[np.arange(nd), np.arange(nd)],
                                  np.r_[m.dropper_mw, m.dropper_cw])), shape=(nd, m.n_catenary))
        #: the constant loads that hold droppers slack in the static state (``balanced_loads``)
        self._held = np.zeros(m.n_catenary)
        first = len(m.load_dof) - m.balanced_loads
        np.add.at(self._held, m.load_dof[first:], m.load_params[first:, 0])

    def stiffness(self, slack: np.ndarray) -> sp.csc_matrix:
        """Catenary stiffness with the given droppers slack (their spring taken out)."""
        d = np.flatnonzero(slack)
        if not len(d):
            return self._k
        w = self._w[d]
        return (self._k - w.T @ sp.diags(self.model.dropper_kd[d]) @ w).tocsc()

    def _solve(self, slack: np.ndarray, f: np.ndarray) -> np.ndarray:
        key = slack.tobytes()
        if key not in self._factors:
            if len(self._factors) > 64:
                self._factors.pop(next(iter(self._factors)))
            self._factors[key] = spla.splu(self.stiffness(slack))
        return self._factors[key].solve(f)

    def solve(self, x: float, force: float) -> tuple[float, np.ndarray, np.ndarray]:
        """Uplift (m) of the running contact wire at x under ``force`` (N, upward), the
        catenary displacements and the slack droppers."""
        m = self.model
        cp = contact_point(m, x, m.service_section(x))
        f = self._held.copy()
        f[cp.dofs] += force * cp.shape
        slack = m.dropper_f0 < 0.0  # (at rest: those a sample's lengths leave slack)
        for _ in range(MAX_SLACK_ROUNDS):
            # a slack dropper no longer carries its static tension: it is released
            u = self._solve(slack, f + self._w[slack].T @ m.dropper_f0[slack])
            new = m.dropper_f0 + m.dropper_kd * (self._w @ u) < 0.0
            if np.array_equal(new, slack):
                return float(cp.shape @ u[cp.dofs]), u, slack
            slack = new
        raise RuntimeError(f"the slack droppers did not settle at x = {x} m under {force} N")

    def residual(self, u: np.ndarray, slack: np.ndarray, x: float, force: float) -> float:
        """Largest out-of-balance force (N) of a solution (a check of statics)."""
        m = self.model
        cp = contact_point(m, x, m.service_section(x))
        f = self._held.copy()
        f[cp.dofs] += force * cp.shape
        r = self.stiffness(slack) @ u - f - self._w[slack].T @ m.dropper_f0[slack]
        r[m.fixed] = 0.0
        return float(np.abs(r).max())


@dataclass(frozen=True)
class Elasticity:
    """The static elasticity along a stretch of the line."""

    x_m: np.ndarray  #: positions along the line
    uplift_m: np.ndarray  #: static uplift of the contact wire at each position
    force_N: float  #: the steady upward force
    slack_droppers: np.ndarray  #: how many droppers are slack at each position
    supports_m: np.ndarray  #: the supports within the stretch
    #: positions the summary counts: not those of the line's end spans, where the contact wire
    #: runs down to its anchor and its elasticity falls to 0 (all, if no more than a point
    #: is left)
    counted: np.ndarray | None = None

    @property
    def elasticity_mm_N(self) -> np.ndarray:
        return self.uplift_m * 1e3 / self.force_N

    def _mask(self) -> np.ndarray:
        c = self.counted
        return np.ones(len(self.x_m), dtype=bool) if c is None or c.sum() < 2 else c

    @property
    def nonuniformity(self) -> float:
        """``(e_max - e_min) / (e_max + e_min)`` over the counted positions."""
        e = self.elasticity_mm_N[self._mask()]
        return float((e.max() - e.min()) / (e.max() + e.min()))

    def summary(self) -> dict:
        keep = self._mask()
        e, x = self.elasticity_mm_N[keep], self.x_m[keep]
        # along the line (the positions are not evenly spaced: droppers and supports besides
        # the grid); trapezoids, a plain mean of the values on an even grid's inside
        mean = float(np.sum(np.diff(x) * (e[1:] + e[:-1])) / (2.0 * (x[-1] - x[0]))) \
            if len(x) > 1 else float(e[0])
        return {"from_m": float(self.x_m[0]), "to_m": float(self.x_m[-1]),
                "force_N": self.force_N, "min_mm_N": float(e.min()),
                "max_mm_N": float(e.max()), "mean_mm_N": mean,
                "x_min_m": float(x[np.argmin(e)]), "x_max_m": float(x[np.argmax(e)]),
                # every position of an extreme (a span's two ends alike: the one at 499.5 m
                # was unsaid beside 545.5 m's, a designer's trial)
                "x_mins_m": [float(v) for v in x[e <= e.min() + 1e-9 * abs(e.min())]],
                "x_maxs_m": [float(v) for v in x[e >= e.max() - 1e-9 * abs(e.max())]],
                "nonuniformity": self.nonuniformity,
                "max_slack_droppers": int(self.slack_droppers.max()),
                "counted_from_m": float(x[0]), "counted_to_m": float(x[-1])}


def central_span(model: Model) -> tuple[float, float]:
    """The span in the middle of the first tension section (away from the anchors)."""
    sec = model.sections[0]
    st = model.stations
    sx = st.x[st.support[(st.support >= sec.stations[0]) & (st.support < sec.stations[1])]]
    if len(sx) < 2:
        return float(sec.x0), float(sec.x1)
    s = (len(sx) - 2) // 2
    return float(sx[s]), float(sx[s + 1])


def positions(model: Model, lo: float, hi: float, step_m: float) -> np.ndarray:
    """Where the elasticity is computed: every ``step_m`` from ``lo``, ``hi``, and every dropper
    and support between them. The curve has its cusps at the droppers (the stiffest points of a
    span) and its supports there: a grid alone misses them, and its minimum then moved with the
    step (0.182 mm/N at a dropper, 0.190 on a 1 m grid, 0.224 on a 7 m one: a newcomer's
    trial)."""
    grid = lo + step_m * np.arange(int(np.floor((hi - lo) / step_m + 1e-9)) + 1)
    st = model.stations
    marks = st.x[np.r_[st.dropper, st.support]]
    inside = (marks > lo + 1e-9) & (marks < hi - 1e-9)  # (the stretch's ends are lo and hi
    xs = np.unique(np.r_[lo, grid[grid < hi - 1e-9], hi, marks[inside]])  # themselves)
    return xs[np.r_[True, np.diff(xs) > 1e-9]]  # a mark on the grid counts once


def elasticity(model: Model, force_N: float = 100.0, stretch: tuple[float, float] | None = None,
               step_m: float = 0.5) -> Elasticity:
    """Static uplift under ``force_N`` along ``stretch`` (default: the central span of the first
    tension section, support to support): every ``step_m`` and at every dropper and support
    (``positions``)."""
    if not force_N > 0.0:
        raise ValueError(f"force_N = {force_N!r}: expected an upward force > 0 [N]")
    if not step_m > 0.0:
        raise ValueError(f"step_m = {step_m!r}: expected a spacing > 0 [m]")
    lo, hi = stretch if stretch is not None else central_span(model)
    if not 0.0 <= lo < hi <= model.length:
        raise ValueError(f"stretch = ({lo}, {hi}): expected 0 <= from < to <= {model.length} [m]")
    xs = positions(model, lo, hi, step_m)
    n = len(xs)
    solver = StaticUplift(model)
    up, slack = np.zeros(n), np.zeros(n, dtype=np.int64)
    for i, x in enumerate(xs):
        up[i], _, s = solver.solve(float(x), force_N)
        slack[i] = int(s.sum())
    sx = model.stations.x[model.stations.support]
    counted = np.ones(n, dtype=bool)
    inner = sx[(sx > 1e-9) & (sx < model.length - 1e-9)]  # the supports but the line's anchors
    if len(inner):  # the end spans: from each end of the line to its nearest support
        counted = (xs >= inner.min() - 1e-9) & (xs <= inner.max() + 1e-9)
    for text in _input_warnings(model, force_N, lo, hi, counted):
        log.warning("elasticity: %s", text)
    return Elasticity(xs, up, force_N, slack, sx[(sx >= lo - 1e-9) & (sx <= hi + 1e-9)],
                      counted)


#: a steady force above it is taken for a slip of unit (N); elasticity is quoted per 100 N
FORCE_HIGHEST_N = 2000.0
FORCE_LOWEST_N = 1.0  #: N; below it a force is likely in kN


def _input_warnings(model: Model, force_N: float, lo: float, hi: float,
                    counted: np.ndarray) -> list[str]:
    """What in an elasticity's input looks like a slip (100000 N for 100 ran to 118 m of
    uplift, a stretch in km to a few samples near the anchor, in silence: a newcomer's trial)."""
    out = []
    if force_N < FORCE_LOWEST_N:  # (0.1 for 100 N, a force in kN, went unsaid: a trial)
        out.append(f"force = {force_N:g} N: elasticity is quoted under a steady force of "
                   "about 100 N, a pantograph's (is it in kN?); the figures are per newton, but "
                   "so small a force leaves every dropper as it hangs")
    if force_N > FORCE_HIGHEST_N:
        out.append(f"force = {force_N:g} N: elasticity is quoted under a steady force of "
                   "about 100 N, a pantograph's (is it in another unit?); the uplift grows with "
                   "the force, and droppers go slack")
    shortest = min(min(sec.span_lengths()) for sec in model.case.line.sections)
    if hi - lo < 0.1 * shortest:
        out.append(f"the stretch {lo:g}-{hi:g} m is shorter than a tenth of a span ({shortest:g} "
                   "m; are its ends in km?)")
    if counted.sum() < 2:
        out.append(f"the stretch {lo:g}-{hi:g} m lies in an end span of the line, where the "
                   "contact wire runs down to its anchor (its elasticity falls to 0 there): its "
                   "figures are not those of the line's spans (the default is the central span)")
    return out


def model_of_line(path: str | Path, element_length_m: float | None = None,
                  changes: dict | None = None) -> Model:
    """The catenary model of a line file, or of the line a run file names (at the run's element
    length unless one is given), with the line keys ``changes`` changed (``line.…``, as
    ``with_values`` takes them). No pantograph: the catenary alone."""
    from .config import build_case, load_case, load_line
    from .config.files import _read_toml, find_run_file
    from .model import build_model

    file = find_run_file(path, "line or run")
    data = _read_toml(file)
    solver, run = {}, {"duration_s": 0.01}
    if "line" in data and isinstance(data["line"], str):  # a run file: its line and mesh
        case = load_case(file)
        line = case.line
        solver["element_length_m"] = case.run.solver.element_length_m
        run["line"] = case.run.line  # (named in the statics' faults, beside the run file)
    else:
        line = load_line(file)
    if element_length_m is not None:
        solver["element_length_m"] = element_length_m
    run["solver"] = solver
    case = build_case(run, _line_table(line), source=str(file))
    if changes:
        from .config import InputError
        from .variants import with_values

        other = [k for k in changes if not k.startswith("line.")]
        if other:  # (no run: its keys change nothing here)
            raise InputError(f"--set {other[0]}: the elasticity is the line's; expected a line "
                             "key ('line.contact_wire.tension_N=25000')")
        case = with_values(case, changes)
    return build_model(case)


def _line_table(line) -> dict:
    from .variants import _strip_none

    return _strip_none(line.to_table())


def write(result: Elasticity, out_dir: str | Path, stem: str) -> list[Path]:
    """``<stem>_elasticity.csv`` (position, uplift, elasticity, slack droppers, force) and
    ``.png``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"{stem}_elasticity.csv"
    data = np.column_stack([result.x_m, result.uplift_m * 1e3, result.elasticity_mm_N,
                            result.slack_droppers, np.full(len(result.x_m), result.force_N)])
    # a plain header line, as spreadsheets and pandas read it (it began with '# ': a newcomer's
    # trial); the static upward force in a column of its own
    np.savetxt(csv, data, delimiter=",", fmt=["%.4f", "%.6f", "%.6f", "%d", "%g"],
               header="position_m,uplift_mm,elasticity_mm_per_N,slack_droppers,force_N",
               comments="")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(result.x_m, result.elasticity_mm_N, "k", lw=1.0)
    for x in result.supports_m:
        ax.axvline(x, color="0.7", lw=0.8, ls="--")
    lo, hi = float(result.x_m[0]), float(result.x_m[-1])  # (the figure named neither the
    ax.set(xlabel="position (m)", ylabel="elasticity (mm/N)",  # line nor the stretch: a trial)
           title=f"{stem}\nstatic elasticity under {result.force_N:g} N, {lo:g}-{hi:g} m, "
                 f"non-uniformity {100 * result.nonuniformity:.1f} %")  # (two lines: the
    # stitched line's name pushed the figure out of the title, '15.': a trial)
    fig.tight_layout()
    png = out / f"{stem}_elasticity.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return [csv, png]


def write_overlay(results: list[Elasticity], stems: list[str], out_dir: str | Path) -> Path:
    """``elasticity_compare.png``: the lines' elasticity curves over their stretches, each
    against its position from its stretch's start (lines of other spans side by side)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.8))
    for k, (r, stem) in enumerate(zip(results, stems, strict=True)):
        x0 = float(r.x_m[0])
        ax.plot(r.x_m - x0, r.elasticity_mm_N, color=f"C{k}", lw=1.1,
                label=f"{stem}: non-uniformity {100 * r.nonuniformity:.1f} %, mean "
                      f"{r.summary()['mean_mm_N']:.3f} mm/N")
    ax.set(xlabel="position from the stretch's start (m)", ylabel="elasticity (mm/N)",
           title=f"static elasticity under {results[0].force_N:g} N")
    ax.legend(fontsize=7, loc="lower center")
    fig.tight_layout()
    png = Path(out_dir) / "elasticity_compare.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def format_summary(result: Elasticity) -> str:
    s = result.summary()
    per100 = 100.0 / result.force_N
    left_out = []
    if (s["counted_from_m"], s["counted_to_m"]) != (s["from_m"], s["to_m"]):
        left_out = [f"  counted {s['counted_from_m']:g}-{s['counted_to_m']:g} m: the line's end "
                    "spans, where the contact wire runs down to its anchor (elasticity 0 there), "
                    "are left out of the figures below (they are in the CSV and the plot)"]
    return "\n".join([
        f"Static elasticity {s['from_m']:g}-{s['to_m']:g} m under {s['force_N']:g} N upward:",
        *left_out,
        f"  min {s['min_mm_N']:.4f} mm/N at {_places(s['x_mins_m'])} m "
        f"({s['min_mm_N'] * 100:.1f} mm per 100 N)",
        f"  max {s['max_mm_N']:.4f} mm/N at {_places(s['x_maxs_m'])} m "
        f"({s['max_mm_N'] * 100:.1f} mm per 100 N)",
        f"  mean {s['mean_mm_N']:.4f} mm/N; non-uniformity (max - min)/(max + min) = "
        f"{100 * s['nonuniformity']:.1f} %",
        f"  droppers slack at most: {s['max_slack_droppers']}{_slack_where(result)}" + (
            "" if per100 == 1.0 else f" (the force is {s['force_N']:g} N, not 100 N)"),
    ])


def _places(xs: list[float]) -> str:
    """'520', '499.5 and 545.5', or the first three of more ('...')."""
    shown = [f"{x:g}" for x in xs[:3]]
    if len(xs) > 3:
        return ", ".join(shown) + f" and {len(xs) - 3} more"
    return shown[0] if len(shown) == 1 else ", ".join(shown[:-1]) + " and " + shown[-1]


def _slack_where(result: Elasticity) -> str:
    """Where the force leaves the most droppers slack ('droppers slack at most: 1' said
    neither which nor where: a trial), as stretches of the positions it was applied at."""
    most = int(result.slack_droppers.max())
    if most == 0:
        return ""
    at = result.slack_droppers == most
    edges = np.flatnonzero(np.diff(np.concatenate([[0], at.astype(np.int8), [0]])))
    x = result.x_m
    parts = [f"{x[a]:g} m" if b - a == 1 else f"{x[a]:g}-{x[b - 1]:g} m"
             for a, b in zip(edges[::2], edges[1::2], strict=True)]
    shown = ", ".join(parts[:4]) + (f" and {len(parts) - 4} more" if len(parts) > 4 else "")
    return f", with the force at {shown} (the CSV's column slack_droppers)"


def describe_line(model: Model) -> str:
    """The line as the elasticity says it: its name, its spans, its stitch wire if any (the
    output said nothing of a stitch wire: a trial)."""
    sections = model.case.line.sections
    sw = [sec.stitch_wire for sec in sections if sec.stitch_wire is not None]
    spans = sum(len(sec.span_lengths()) for sec in sections)
    name = model.case.line.name or Path(model.case.source).stem
    stitch = (f"; a stitch wire at every intermediate support ({sw[0].length_m:g} m, "
              f"{sw[0].tension_N / 1e3:g} kN)" if sw else "; no stitch wire")
    tension = f"{len(sections)} tension sections, " if len(sections) > 1 else ""
    return f"Line: {name}: {tension}{spans} spans{stitch}"
