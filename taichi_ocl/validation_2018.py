"""EN 50318:2018 reference cases: the AC reference catenaries without and with stitch wire
at 275 and 320 km/h, with one and with two pantographs.

``taichi-ocl validate en50318-2018`` runs the eight cases and writes ``report_2018.md`` with PNG
plots. The acceptance ranges of the 2018 edition are not known to us, so this is not a
validation and nothing passes or fails: the report gives every EN 50318 quantity per
pantograph beside the EN 50367 target mean, and how the assumptions the sources leave open
move them. The stitched catenary's stitch wire is assumed from practice (its data are not
known to us). Our copy of the reference model is reconstructed and
partly assumed (docs/provenance.md).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import code_version
from .config import BUNDLED, load_case
from .validation import LABELS
from .variants import with_values

log = logging.getLogger(__name__)

NO_STITCH, STITCH = "without stitch wire", "with stitch wire"
SKIPPED_STITCHED = "not run: --no-stitched"
REPORT = "report_2018.md"


@dataclass(frozen=True)
class ReferenceCase:
    """One reference case of the 2018 edition: a catenary, a speed, one or two pantographs."""

    catenary: str  #: NO_STITCH or STITCH
    speed: float  #: km/h
    n_pantographs: int
    run_file: str | None  #: bundled run file; None while the model cannot build the case
    missing: str = ""  #: why there is no run file yet

    @property
    def title(self) -> str:
        who = "one pantograph" if self.n_pantographs == 1 else f"{self.n_pantographs} pantographs"
        return f"{self.catenary}, {self.speed:g} km/h, {who}"


#: the edition's reference cases (two catenaries at 275 and 320 km/h, one and two pantographs)
CASES = tuple(
    [ReferenceCase(NO_STITCH, v, n, f"en50318_2018_{v:g}{'_2panto' if n == 2 else ''}.toml")
     for n in (1, 2) for v in (275.0, 320.0)]
    + [ReferenceCase(STITCH, v, n, f"en50318_2018_stitched_{v:g}{'_2panto' if n == 2 else ''}"
                     ".toml") for n in (1, 2) for v in (275.0, 320.0)])

QUANTITIES = ("mean_N", "std_N", "mean_plus_3std_N", "mean_minus_3std_N", "max_N", "min_N",
              "max_uplift_at_supports_mm", "contact_loss_percent")
SHORT = {"mean_N": "Fm (N)", "std_N": "σ (N)", "mean_plus_3std_N": "Fm+3σ (N)",
         "mean_minus_3std_N": "Fm−3σ (N)", "max_N": "max (N)", "min_N": "min (N)",
         "max_uplift_at_supports_mm": "uplift (mm)", "contact_loss_percent": "loss (%)"}

NOT_A_VALIDATION = (
    "**This is not a validation.** The acceptance ranges of EN 50318:2018 are not known to us "
    "(we have not found them), so nothing in this report passes or fails. It gives the "
    "quantities the standard asks for (the same as the 2002 edition's), per pantograph, beside "
    "the EN 50367 target mean force for AC lines, 0.00097 v² + 70 N; whether the reference "
    "prescribes that mean is unknown to us. The stitch wire of the stitched catenary is assumed "
    "from practice (18 m, 2.8 kN, 0.316 kg/m, damped as the other wires, the droppers 4.5 m "
    "from the support on it): its data are not known to us.")

PROVENANCE = (
    "**Data provenance** (docs/provenance.md). We do not hold the standard. Confirmed by a "
    "citable text close to it: the edition has two AC reference catenaries, without and with a "
    "stitch wire, each at 275 and 320 km/h, and the output quantities. The catenary without "
    "stitch wire is reconstructed from the default inputs of two public simulation tools that "
    "agree and cite no source: 55 m spans, 9 droppers per span, system height 1.2 m, pre-sag "
    "55 mm between the end droppers, contact wire 22 kN and 1.35 kg/m, messenger wire 16 kN "
    "and 1.08 kg/m, droppers EA = 200 kN and 0.117 kg/m (k = EA / L, m = ρL from each "
    "dropper's static length), clamps 0.165 kg (contact wire) and 0.195 kg (messenger wire), "
    "messenger-wire supports 500 kN/m. Unknown to us and assumed: the wires' EI (the tools give "
    "195 or 179 N m² for the contact wire, 131.7 or 111 N m² for the messenger wire; we take "
    "the first), the steady arm (the tools conflict; we keep the 2002 reconstruction's "
    "massless 300 N/m), the damping (the 2002 reconstruction's Rayleigh damping), 20 spans "
    "pinned at the ends, the two central spans analysed, the contact stiffness (50 kN/m), the "
    "pantograph (3 masses 6.0 / 9.0 / 7.5 kg from one tool, its springs read from the roof up, "
    "7 000 / 15 500 / 160 N/m, no damper as that tool gives), a static force equal to the "
    "EN 50367 target at each speed, no aerodynamic force, and 200 m between two pantographs. "
    "No value was tuned.")

#: said above the summary table, which the terminal shows without the report's prose
SUMMARY_CAVEAT = (
    "**Not comparable with published benchmark values as they stand.** The pantograph has no "
    "damper at all (as the one tool that gives it has it: probably placeholders) and the "
    "stitch wire is assumed: a large standard deviation, a trailing pantograph steadier than "
    "the leading one, or the stitched catenary's higher contact loss may be those assumptions' "
    "effect, not the reference's (what each assumption changes: the sensitivity rows below, "
    "in the report's file).")

UPLIFT_NOTE = (
    "Uplift: the largest uplift of the contact wire at the supports of the analysed stretch; "
    "with two pantographs, each pantograph's is the largest while it is the nearer of the two "
    "to the support. Contact loss: the share of the time in the stretch with zero (unfiltered) "
    "contact force. All other quantities: the contact force filtered 0–20 Hz (zero phase) over "
    "the analysed stretch.")

#: the assumptions the sources leave open, one alternative each, run one at a time on the
#: one-pantograph cases: the two readings of the pantograph tool's lists we did not take, a
#: damper where that tool gives none (the DSA380's roof damper), the other tool's wire EI
SENSITIVITY = [
    ("pantograph springs in the tool's order: head 160, roof 7 000 N/m",
     {"pantographs[0].stiffnesses_N_m": [160.0, 15500.0, 7000.0]}),
    ("pantograph masses and springs both from the roof up: head 7.5 kg",
     {"pantographs[0].masses_kg": [7.5, 9.0, 6.0]}),
    ("pantograph roof damper 0 → 70 N s/m", {"pantographs[0].dampings_N_s_m": [0.0, 0.0, 70.0]}),
    ("wire EI of the other tool: CW 179, MW 111 N m²",
     {"line.contact_wire.bending_stiffness_N_m2": 179.0,
      "line.messenger_wire.bending_stiffness_N_m2": 111.0}),
]

#: the stitch wire's assumed data, on the one-pantograph cases with stitch wire: the ends of
#: practice's tension (10-20 % of the messenger's 16 kN) and a shorter wire (practice 12-25 m;
#: 20.5 m is the longest the next droppers allow here)
STITCH_SENSITIVITY = [
    ("stitch wire tension 2.8 → 1.6 kN (10 % of the messenger's)",
     {"line.stitch_wire.tension_N": 1600.0}),
    ("stitch wire tension 2.8 → 3.2 kN (20 % of the messenger's)",
     {"line.stitch_wire.tension_N": 3200.0}),
    ("stitch wire 18 → 12 m long (clamps 6 m from the support)", {"line.stitch_wire.length_m": 12.0}),
]


def sensitivity_inputs(ref) -> list[tuple[str, dict]]:
    """The open assumptions run on a one-pantograph case: SENSITIVITY, and with a stitch wire
    STITCH_SENSITIVITY too."""
    return SENSITIVITY + (STITCH_SENSITIVITY if ref.catenary == STITCH else [])


@dataclass
class CaseResult:
    """A reference case run (or why it was not)."""

    case: ReferenceCase
    stats: list = field(default_factory=list)  #: ContactStatistics per pantograph
    uplift_mm: list = field(default_factory=list)  #: largest support uplift per pantograph
    results: object = None  #: driver.Results
    error: str = ""  #: why the run did not complete

    @property
    def ran(self) -> bool:
        return self.results is not None and not self.error

    def values(self, p: int) -> dict[str, float]:
        """The report's quantities of pantograph p (uplift as attributed to it)."""
        s = self.stats[p].as_dict()
        s["max_uplift_at_supports_mm"] = self.uplift_mm[p]
        return {k: s[k] for k in QUANTITIES}


def uplift_by_pantograph(results) -> list[float]:
    """``Results.uplift_by_pantograph``: each support's uplift counted for the nearest
    pantograph (mm)."""
    return results.uplift_by_pantograph()


def _simulate(case, output: Path | None = None):
    from .driver import simulate_noted, tabulated_runs

    with tabulated_runs():  # (a variant runs without a file, its figures in the report's table;
        return simulate_noted(case, output)  # a case's own run has one: its warnings said)


def run_case(ref: ReferenceCase, out_dir: Path | None = None, case=None) -> CaseResult:
    """Run one reference case (its bundled run file, or ``case``); a run that stops is kept with
    its reason."""
    from .driver import SimulationError

    if ref.run_file is None:
        return CaseResult(ref, error=ref.missing)
    case = case or load_case(BUNDLED / ref.run_file)
    out = out_dir / f"{Path(ref.run_file).stem}.h5" if out_dir is not None else None
    try:
        r = _simulate(case, out)
    except SimulationError as exc:
        log.warning("%s: the run stopped: %s", ref.title, exc)
        return CaseResult(ref, error=f"the run stopped: {exc}")
    return CaseResult(ref, r.statistics(), uplift_by_pantograph(r), r)


def sensitivity(res: CaseResult) -> list[tuple[str, dict[str, float]]]:
    """(label, change of each quantity from the baseline) for every input of
    ``sensitivity_inputs``."""
    base = res.values(0)
    case = load_case(BUNDLED / res.case.run_file)
    rows = []
    for label, changes in sensitivity_inputs(res.case):
        alt = run_case(res.case, None, with_values(case, changes, label))
        if not alt.ran:
            rows.append((label, {}))
            continue
        rows.append((label, {k: v - base[k] for k, v in alt.values(0).items()}))
    return rows


def _role(res: CaseResult, p: int) -> str:
    if res.case.n_pantographs == 1:
        return "the pantograph"
    return f"pantograph {p} ({'leading' if p == 0 else 'trailing'})"


def _plots(res: CaseResult, out_dir: Path) -> list[str]:
    """Contact force of every pantograph (with its mean, ±3σ and the EN 50367 target) and the
    uplift at the supports."""
    from .plotting import contact_force_panel, pyplot, uplift_panel

    plt = pyplot()
    r, m = res.results, res.results.model
    stem = Path(res.case.run_file).stem
    names = []
    n = m.n_pantographs
    fig, axes = plt.subplots(n, 1, figsize=(11, 4.2 * n), squeeze=False)
    for p, ax in enumerate(axes[:, 0]):
        contact_force_panel(ax, r, p, res.stats[p])
        target = res.stats[p].target_mean_N
        ax.axhline(target, color="C2", ls="-.", lw=1.2, zorder=3,
                   label=f"EN 50367 target mean {target:.1f} N")
        ax.legend(fontsize=7, loc="upper right", ncol=2)
        ax.set_title(f"EN 50318:2018 reference {res.case.title}: {_role(res, p)} (no acceptance "
                     "ranges known)", fontsize=10)
    name = f"contact_force_{stem}.png"
    fig.tight_layout()
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    names.append(name)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8))
    uplift_panel(a1, r)
    sx = m.stations.x[m.support_cw // 4]
    up = r.samples["support_uplift"] * 1e3
    ts = r.samples["time"]
    for i, x in enumerate(sx):
        if m.stretch[0] <= x <= m.stretch[1]:
            a2.plot(ts, up[:, i], label=f"support at {x:g} m")
    a2.set(xlabel="time (s)", ylabel="uplift (mm)", title="supports in the analysed stretch")
    top = float(np.nanmax(res.uplift_mm)) if res.uplift_mm else 0.0
    if top > 0:
        a2.set_ylim(top=1.6 * top)  # room for the legend
    a2.legend(fontsize=7, loc="upper left", ncol=2)
    name = f"uplift_{stem}.png"
    fig.tight_layout()
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    names.append(name)
    return names


def _cells(values: dict[str, float]) -> str:
    return " | ".join(f"{values[k]:.2f}" if k == "contact_loss_percent" else f"{values[k]:.1f}"
                      for k in QUANTITIES)


def _stitch_effect(results: list[CaseResult], with_sensitivity: bool = True) -> list[str]:
    """The report's lines on the stitch wire's effect: each case with and without it side by
    side (sigma, contact loss, slack droppers), and what decides it."""
    pairs = []
    for res in results:
        other = next((o for o in results if o.case.catenary == NO_STITCH and o.ran
                      and o.case.speed == res.case.speed
                      and o.case.n_pantographs == res.case.n_pantographs), None)
        if res.case.catenary == STITCH and res.ran and other is not None:
            pairs.append((other, res))
    if not pairs:
        return []
    lines = ["## With and without the stitch wire", "",
             "| speed (km/h) | pantograph | σ (N), without → with | contact loss (%), without "
             "→ with | droppers slack at once on the whole line (mean over the run), without "
             "→ with |", "|---|---|---|---|---|"]

    def slack(r: CaseResult) -> str:
        counts = r.results.samples.get("slack_count", ())
        return f"{np.mean(counts):.2f}" if len(counts) else "—"

    for without, with_ in pairs:
        for p in range(with_.case.n_pantographs):
            a, b = without.stats[p], with_.stats[p]
            # (a line's count, not a pantograph's: given once, in the case's first row; it
            # read as the trailing pantograph's too, a verification engineer's trial)
            count = f"{slack(without)} → {slack(with_)}" if p == 0 else "(the line's: above)"
            lines.append(f"| {with_.case.speed:g} | {_role(with_, p)} | {a.std_N:.1f} → "
                         f"{b.std_N:.1f} | {a.contact_loss_percent:.2f} → "
                         f"{b.contact_loss_percent:.2f} | {count} |")
    pointer = SENSITIVITY_POINTER if with_sensitivity else NO_SENSITIVITY_POINTER
    lines += ["", STITCH_NOTE.format(sensitivity=pointer), ""]
    return lines


STITCH_NOTE = (
    "A stitch wire evens the static elasticity along the span (`taichi-ocl elasticity "
    "en50318_2018_catenary.toml` and `en50318_2018_stitched_catenary.toml` give the curves and "
    "their non-uniformity); what it does to the dynamics depends on its design. This one is "
    "assumed (no data of the reference's stitch wire are known to us), so where it makes the "
    "contact force vary more, read that as the assumed design's result, not the reference's: "
    "{sensitivity}the last column how often its droppers slacken.")
#: STITCH_NOTE's pointer to the sensitivity rows, or what stands in for it without them (the
#: report spoke of rows that --no-sensitivity had left out: a newcomer's trial)
SENSITIVITY_POINTER = ("the sensitivity rows of its one-pantograph cases show how much the "
                       "assumed tension and length decide, and ")
NO_SENSITIVITY_POINTER = ("how much the assumed tension and length decide is in the sensitivity "
                          "rows of a run without --no-sensitivity; ")


def write_report(results: list[CaseResult], sens: dict[str, list], out_dir: Path) -> Path:
    """Markdown report with plots; returns its path."""
    runs = [res.case.run_file for res in results if res.case.run_file]
    lines = ["# EN 50318:2018 reference cases in taichi-ocl: results, not a validation", "",
             NOT_A_VALIDATION, "",
             f"Code version `{code_version()}`. Reference catenary without stitch wire: "
             "`configs/en50318_2018_catenary.toml`; pantograph: "
             "`configs/en50318_2018_pantograph.toml`; runs " + ", ".join(f"`{n}`" for n in runs)
             + ".", "", PROVENANCE, "", "## Summary", "", SUMMARY_CAVEAT, "",
             "| catenary | speed (km/h) | pantograph | " + " | ".join(SHORT[k] for k in QUANTITIES)
             + " | EN 50367 target Fm (N) |", "|---" * (len(QUANTITIES) + 4) + "|"]
    blank = " | ".join("—" for _ in QUANTITIES)
    for res in results:
        c = res.case
        if not res.ran:
            lines.append(f"| {c.catenary} | {c.speed:g} | {c.n_pantographs} pantograph"
                         f"{'s' if c.n_pantographs > 1 else ''}: **{res.error}** | {blank} | — |")
            continue
        for p in range(c.n_pantographs):
            who = "single" if c.n_pantographs == 1 else ("1 of 2, leading" if p == 0
                                                         else "2 of 2, trailing")
            lines.append(f"| {c.catenary} | {c.speed:g} | {who} | {_cells(res.values(p))} | "
                         f"{res.stats[p].target_mean_N:.1f} |")
    lines += ["", UPLIFT_NOTE, ""]
    lines += _stitch_effect(results, with_sensitivity=bool(sens))
    for res in results:
        if not res.ran:
            continue
        c, r = res.case, res.results
        m = r.model
        forces = ", ".join(f"{pan.static_force_N:.1f} N" for pan in m.case.pantographs)
        lines += [f"## {c.title[0].upper()}{c.title[1:]}", "",
                  f"Run `{c.run_file}`: analysed stretch {m.stretch[0]:g}–{m.stretch[1]:g} m, "
                  f"contact force filtered 0–{m.case.run.analysis.filter_cutoff_Hz:g} Hz (zero "
                  f"phase), Δt = {m.hht.dt * 1e3:g} ms, α = {m.hht.alpha:g}, {m.n_total} DOFs, "
                  f"{m.n_steps} steps; static force {forces} (assumed: the EN 50367 target).", "",
                  "| quantity | " + " | ".join(_role(res, p) for p in range(m.n_pantographs))
                  + " |", "|---" * (m.n_pantographs + 1) + "|"]
        values = [res.values(p) for p in range(m.n_pantographs)]
        for k in QUANTITIES:
            fmt = "{:.2f}" if k == "contact_loss_percent" else "{:.1f}"
            lines.append(f"| {LABELS[k]} | " + " | ".join(fmt.format(v[k]) for v in values) + " |")
        lines.append("| EN 50367 target mean (N) | "
                     + " | ".join(f"{s.target_mean_N:.1f}" for s in res.stats) + " |")
        lines.append("| simulated mean − target (N) | "
                     + " | ".join(f"{s.mean_N - s.target_mean_N:+.1f}" for s in res.stats) + " |")
        lines.append("")
        for name in _plots(res, out_dir):
            lines.append(f"![{name}]({name})")
        lines.append("")
        if c.run_file in sens:
            lines += [f"### What the open assumptions change ({c.speed:g} km/h, one pantograph;"
                      " change from the case above)", "",
                      "| input changed | " + " | ".join(SHORT[k] for k in QUANTITIES) + " |",
                      "|---" * (len(QUANTITIES) + 1) + "|"]
            for label, delta in sens[c.run_file]:
                cells = (" | ".join(f"{delta[k]:+.1f}" for k in QUANTITIES) if delta
                         else " | ".join("the run stopped" for _ in QUANTITIES))
                lines.append(f"| {label} | {cells} |")
            lines.append("")
    asked = [res for res in results if res.error != SKIPPED_STITCHED]
    done = sum(res.ran for res in asked)
    skipped = len(results) - len(asked)
    runs = [delta for rows in sens.values() for _, delta in rows]
    stopped = sum(delta is None for delta in runs)  # (the line said only '8 of 8 cases ran',
    # of a report that also ran 22 variants: a trial)
    varied = (f", and {len(runs) - stopped} of {len(runs)} runs with an input varied (each "
              "case's table of what the open assumptions change)") if runs else ""
    lines.append(f"**{done} of {len(asked)} cases ran"
                 f"{'' if done == len(asked) else ' (see above for why the others stopped)'}"
                 f"{varied}"
                 f"{f'; {skipped} cases with stitch wire not run (--no-stitched)' if skipped else ''}"
                 ". No acceptance ranges are known to us: nothing passed or failed.**")
    path = out_dir / REPORT
    path.write_text("\n".join(lines) + "\n")
    return path


def validate_en50318_2018(out_dir: str | Path = "reports/en50318_2018",
                          with_sensitivity: bool = True, stitched: bool = True
                          ) -> tuple[bool, Path]:
    """Run the reference cases (``stitched=False``: those without stitch wire only) and write
    the report; returns (all that were asked for ran to the end, report path)."""
    from .driver import progress_log

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    asked = [ref for ref in CASES if ref.run_file and (stitched or ref.catenary == NO_STITCH)]
    n_sens = sum(len(sensitivity_inputs(ref)) for ref in asked if ref.n_pantographs == 1)
    progress_log.info("EN 50318:2018 report: %d cases%s", len(asked),
                      f" and {n_sens} sensitivity runs" if with_sensitivity else "")
    results = [run_case(ref, out) if stitched or ref.catenary == NO_STITCH
               else CaseResult(ref, error=SKIPPED_STITCHED) for ref in CASES]
    sens = {}
    if with_sensitivity:
        # the open assumptions' effect, on every single-pantograph case
        sens = {res.case.run_file: sensitivity(res) for res in results
                if res.ran and res.case.n_pantographs == 1}
    report = write_report(results, sens, out)
    return all(res.ran for res in results if res.error != SKIPPED_STITCHED), report
