"""EN 50318 validation: the reference case at 250 and 300 km/h against the acceptance ranges.

``taichi-ocl validate en50318`` writes ``report.md`` with PNG plots and returns whether every
quantity passed. Our copy of the reference model is reconstructed (docs/provenance.md), so the
report also shows how each uncertain parameter moves each quantity (one at a time); nothing
is tuned to pass.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from . import code_version
from .config import BUNDLED, Case, load_case
from .variants import with_values

log = logging.getLogger(__name__)

#: acceptance ranges of EN 50318:2002, as reproduced in a peer-reviewed paper's table
RANGES = {
    250.0: {"mean_N": (110, 120), "std_N": (26, 31), "mean_plus_3std_N": (190, 210),
            "mean_minus_3std_N": (20, 40), "max_N": (175, 210), "min_N": (50, 75),
            "max_uplift_at_supports_mm": (48, 55), "contact_loss_percent": (0, 0)},
    300.0: {"mean_N": (110, 120), "std_N": (32, 40), "mean_plus_3std_N": (210, 230),
            "mean_minus_3std_N": (-5, 20), "max_N": (190, 225), "min_N": (30, 55),
            "max_uplift_at_supports_mm": (55, 65), "contact_loss_percent": (0, 0)},
}
LABELS = {"mean_N": "mean Fm (N)", "std_N": "std σ (N)", "mean_plus_3std_N": "Fm + 3σ (N)",
          "mean_minus_3std_N": "Fm − 3σ (N)", "max_N": "actual max (N)",
          "min_N": "actual min (N)", "max_uplift_at_supports_mm": "max uplift at support (mm)",
          "contact_loss_percent": "contact loss (%)"}
CASES = {250.0: "en50318_250.toml", 300.0: "en50318_300.toml"}

PROVENANCE = (
    "**Data provenance** (docs/provenance.md). We do not hold the standard. The acceptance "
    "ranges and the two speeds are confirmed: a peer-reviewed paper reproduces the standard's "
    "table. The model values (catenary and pantograph) are reconstructed: the secondary sources "
    "we found agree on spans, dropper positions, wire masses, tensions and EI, dropper "
    "stiffness and the pantograph's masses, springs and dampers, but they trace only to public "
    "code that cites no primary source, so they are not traceable to the standard. Less "
    "certain: steady-arm stiffness, MW support stiffness, Rayleigh damping, static force. "
    "Unknown to us (assumed): steady-arm, clamp and dropper masses (0), pre-sag (none), end "
    "conditions (pinned), analysed stretch (spans 5–6). No value was tuned to pass; passing "
    "shows that this reconstruction behaves as the reference should, not a validation against "
    "the standard's own model.")

#: uncertain inputs ("less certain" / "unknown to us", docs/provenance.md), one alternative each
SENSITIVITY = [
    ("steady-arm mass 0 → 1 kg", {"line.supports.registration_arm_mass_kg": 1.0}),
    ("steady-arm stiffness 300 → 150 N/m", {"line.supports.registration_arm_stiffness_N_m": 150.0}),
    ("MW support stiffness 50 → 100 kN/m", {"line.supports.bracket_stiffness_N_m": 1.0e5}),
    ("dropper + clamp mass 0 → 0.4 kg", {"line.droppers.mass_kg": 0.4}),
    ("pre-sag 0 → 1:2000", {"line.presag_ratio": 0.0005}),
    ("damping Rayleigh → modal ζ = 0.01 (1, 20 Hz)",
     {"line.contact_wire.damping": {"model": "modal", "ratio": 0.01},
      "line.messenger_wire.damping": {"model": "modal", "ratio": 0.01}}),
    ("contact stiffness 50 → 100 kN/m", {"run.contact.stiffness_N_m": 1.0e5}),
    ("analysed stretch spans 5–6 → 4–7", {"run.analysis.stretch_start_m": 180.0,
                                          "run.analysis.stretch_end_m": 420.0}),
]


@dataclass
class SpeedResult:
    speed: float
    stats: list  #: ContactStatistics per pantograph
    results: object  #: simulate.Results

    def passed(self) -> dict[str, bool]:
        s = self.stats[0].as_dict()
        return {k: lo <= s[k] <= hi for k, (lo, hi) in RANGES[self.speed].items()}


def _simulate(case: Case, output: Path | None = None):
    from .driver import simulate_noted, tabulated_runs

    with tabulated_runs():  # (a variant runs without a file, its figures in the report's table;
        return simulate_noted(case, output)  # a case's own run has one: its warnings said)


def run_speed(speed: float, out_dir: Path | None = None, case: Case | None = None) -> SpeedResult:
    case = case or load_case(BUNDLED / CASES[speed])
    out = out_dir / f"en50318_{int(speed)}.h5" if out_dir is not None else None
    r = _simulate(case, out)
    return SpeedResult(speed, r.statistics(), r)


def sensitivity(speed: float, baseline: SpeedResult) -> list[tuple[str, dict, dict]]:
    """(label, change of each quantity, pass flags) for every uncertain input."""
    base = baseline.stats[0].as_dict()
    rows = []
    case = load_case(BUNDLED / CASES[speed])
    for label, changes in SENSITIVITY:
        res = run_speed(speed, None, with_values(case, changes, label))
        s = res.stats[0].as_dict()
        rows.append((label, {k: s[k] - base[k] for k in RANGES[speed]}, res.passed()))
    return rows


def _plots(res: SpeedResult, out_dir: Path) -> list[str]:
    """Contact force (mean, ±3σ, supports, acceptance ranges) and uplift at the supports."""
    from .plotting import contact_force_panel, pyplot, uplift_panel

    plt = pyplot()
    m = res.results.model
    band = RANGES[res.speed]
    names = []
    fig, ax = plt.subplots(figsize=(11, 4.2))
    for p in range(m.n_pantographs):
        contact_force_panel(ax, res.results, p, res.stats[p], band=band)
    ax.set_title(f"EN 50318 reference, {res.speed:g} km/h: contact force, the statistics over "
                 "the analysed stretch and the EN 50318 ranges of Fm and Fm ± 3σ", fontsize=10)
    name = f"contact_force_{int(res.speed)}.png"
    fig.tight_layout()
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    names.append(name)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8))
    uplift_panel(a1, res.results, band["max_uplift_at_supports_mm"])
    sx = m.stations.x[m.support_cw // 4]
    up = res.results.samples["support_uplift"] * 1e3
    ts = res.results.samples["time"]
    for i, x in enumerate(sx):
        if m.stretch[0] <= x <= m.stretch[1]:
            a2.plot(ts, up[:, i], label=f"support at {x:g} m")
    a2.axhspan(*band["max_uplift_at_supports_mm"], color="C2", alpha=0.2,
               label="EN 50318 range of the largest uplift")
    a2.set(xlabel="time (s)", ylabel="uplift (mm)", title="supports in the analysed stretch")
    a2.set_ylim(top=1.6 * band["max_uplift_at_supports_mm"][1])  # room for the legend
    a2.legend(fontsize=7, loc="upper left", ncol=2)
    name = f"uplift_{int(res.speed)}.png"
    fig.tight_layout()
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    names.append(name)
    return names


def write_report(results: list[SpeedResult], sens: dict[float, list], out_dir: Path) -> Path:
    """Markdown report with plots; returns its path."""
    lines = ["# EN 50318 validation of taichi-ocl", "",
             f"Code version `{code_version()}`. Reference case: `configs/en50318_catenary.toml`, "
             "`configs/en50318_pantograph.toml`, runs `en50318_250.toml` and `en50318_300.toml`.",
             "", PROVENANCE, ""]
    all_pass = True
    for res in results:
        m = res.results.model
        ok = res.passed()
        all_pass &= all(ok.values())
        lines += [f"## {res.speed:g} km/h", "",
                  f"Analysed stretch {m.stretch[0]:g}–{m.stretch[1]:g} m, contact force filtered "
                  f"0–{m.case.run.analysis.filter_cutoff_Hz:g} Hz (zero phase), Δt = "
                  f"{m.hht.dt * 1e3:g} ms, α = {m.hht.alpha:g}, {m.n_total} DOFs.", "",
                  "| quantity | simulated | EN 50318 range | |", "|---|---|---|---|"]
        s = res.stats[0].as_dict()
        for k, (lo, hi) in RANGES[res.speed].items():
            shown = f"{lo}" if lo == hi else f"{lo}–{hi}"  # (contact loss: "0", not "0–0")
            lines.append(f"| {LABELS[k]} | {s[k]:.1f} | {shown} | "
                         f"{'pass' if ok[k] else '**FAIL**'} |")
        for p, st in enumerate(res.stats):
            lines.append("")
            lines.append(f"Pantograph {p}: simulated mean {st.mean_N:.1f} N; EN 50367 target "
                         f"mean for {m.case.run.analysis.supply} at {res.speed:g} km/h: "
                         f"{st.target_mean_N:.1f} N (for information, not part of the verdict: "
                         "EN 50318's reference pantograph presses with a fixed static force and "
                         "no aerodynamic force, so its mean is not meant to reach a line's "
                         "target).")  # (read as a 40 N shortfall: a newcomer's trial)
        lines.append("")
        for name in _plots(res, out_dir):
            lines.append(f"![{name}]({name})")
        lines.append("")
        if res.speed in sens:
            keys = list(RANGES[res.speed])
            lines += [f"### Sensitivity at {res.speed:g} km/h (change from the baseline)", "",
                      "| input changed | " + " | ".join(LABELS[k] for k in keys) + " | all pass |",
                      "|---" * (len(keys) + 2) + "|"]
            base = res.stats[0].as_dict()
            for label, delta, flags in sens[res.speed]:
                cells = " | ".join(f"{delta[k]:+.1f}" for k in keys)
                # which quantity leaves its range, and where it goes ('no' alone left the reader
                # to add baseline and change: a newcomer's trial)
                off = "; ".join(f"{LABELS[k]} {base[k] + delta[k]:.1f}, range "
                                f"{RANGES[res.speed][k][0]:g}–{RANGES[res.speed][k][1]:g}"
                                for k in keys if not flags.get(k, True))
                lines.append(f"| {label} | {cells} | {'no: ' + off if off else 'yes'} |")
            lines.append("")
    verdict = "all quantities pass" if all_pass else "some quantities fail"
    lines.append(f"**Overall (the reference runs): {verdict}.**")
    outside = sum(not all(flags.values()) for rows in sens.values() for _, _, flags in rows)
    variants = sum(len(rows) for rows in sens.values())
    failing: dict[str, list[str]] = {}  # each variant that leaves a range, at which speeds
    for speed, rows in sens.items():
        for label, _, flags in rows:
            if not all(flags.values()):
                failing.setdefault(label, []).append(f"{speed:g}")
    named = "; ".join(f"{label} (at {' and '.join(speeds)} km/h)"
                      for label, speeds in failing.items())
    if variants:  # (the sensitivity runs are not part of the verdict: they show the margins;
        # which leave a range is said here, where a reader of the verdict alone looks: a
        # verification engineer's trial)
        lines.append(f"Of the {variants} sensitivity variants, {outside} leave a range"
                     + (f": {named}" if named else "") + ". The tables above show how far "
                     "each input may move before the results leave the ranges; they are not "
                     "part of the verdict, and the verdict holds for the inputs as assumed.")
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def validate_en50318(out_dir: str | Path = "reports/en50318", with_sensitivity: bool = True,
                     speeds: tuple[float, ...] = (250.0, 300.0)) -> tuple[bool, Path]:
    """Run the validation; returns (all passed, report path)."""
    from .driver import progress_log

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = len(speeds) * (1 + (len(SENSITIVITY) if with_sensitivity else 0))
    progress_log.info("EN 50318:2002 validation: %d runs (the reference case at %s km/h%s)", runs,
                      " and ".join(f"{v:g}" for v in speeds), f", each with {len(SENSITIVITY)} "
                      "uncertain inputs changed" if with_sensitivity else "")
    results = [run_speed(v, out) for v in speeds]
    sens = {res.speed: sensitivity(res.speed, res) for res in results} if with_sensitivity else {}
    report = write_report(results, sens, out)
    return all(all(r.passed().values()) for r in results), report
