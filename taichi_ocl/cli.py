"""Command line: ``taichi-ocl run [CONFIG] [-o OUT.h5]`` and friends."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import difflib
import logging
import math
import os
import re
import signal
import sys
from pathlib import Path

from . import code_version
from .config import BUNDLED, ConfigError, InputError, _resolve, find_run_file, load_case
from .kinds import Supply
from .server import IDLE_MINUTES, SERVED

DEFAULT_CASE = BUNDLED / "en50318_250.toml"
#: the reports of ``validate`` and their default folders
VALIDATE_OUTPUT = {"en50318": "reports/en50318", "en50318-2018": "reports/en50318_2018"}


def _role(m, p: int) -> str:
    from .model import pantograph_role

    return pantograph_role(m, p)


_COLUMNS = (("mean", "mean_N", 8, 1), ("std", "std_N", 8, 1), ("m+3s", "mean_plus_3std_N", 8, 1),
            ("m-3s", "mean_minus_3std_N", 8, 1), ("max", "max_N", 8, 1), ("min", "min_N", 8, 1),
            ("loss%", "contact_loss_percent", 7, 2), ("target", "target_mean_N", 8, 1))
_UNITS = {"loss%": ""}


def _uplift_text(stats: list, each: bool = True, roles: list[str] | None = None,
                 peak: dict | None = None, peaks: list | None = None) -> str:
    """The largest uplift at the supports, and with several pantographs each one's (a support's
    uplift counted for the pantograph nearest to it: the leading pantograph's 51.8 mm read as
    63.1 mm, the trailing one's, when every pantograph was given the whole run's, a trial);
    with ``peak`` (``Results.uplift_peak``) the support where it was, with ``peaks`` (each
    pantograph's) where each one's was."""
    values = [s.max_uplift_at_supports_mm for s in stats]
    if not values:
        return "-"
    finite = [v for v in values if math.isfinite(v)]
    if not finite:  # (it printed "nan mm": a newcomer's trial)
        return "none (no support in the stretch)"

    def at(value: float, where: dict | None) -> str:
        same = where is not None and abs(where["uplift_mm"] - value) <= 1e-9 * max(1.0, value)
        return f" at {where['x_m']:.0f} m" if same else ""

    text = f"{max(finite):.1f} mm{at(max(finite), peak)}"
    if each and len(values) > 1:
        names = roles or [str(p) for p in range(len(values))]
        where = peaks or [None] * len(values)  # (the trailing one's place unsaid: a trial)
        parts = ", ".join(f"{n} {v:.1f} mm{at(v, w)}" if math.isfinite(v) else f"{n} none"
                          for n, v, w in zip(names, values, where, strict=True))
        text += f" ({parts}; a support's uplift counted for the pantograph nearest to it)"
    return text


def _names(m) -> list[str]:
    """Each pantograph as the lines under the table name it: 'leading', 'trailing' ('0 leading'
    with several trains; its index where its train has one): '0 -7.7 %' read as a minus (a
    trial)."""
    trains = len(set(int(t) for t in m.panto_train))
    out = []
    for p in range(m.n_pantographs):
        role = _role(m, p)
        out.append(f"{p} {role}" if role and trains > 1 else role or f"pantograph {p}")
    return out


def _table(rows: list[tuple[str, object]]) -> list[str]:
    """Statistics rows, the name column as wide as the longest name."""
    width = max([len("pantograph")] + [len(name) for name, _ in rows]) + 2
    head = f"{'pantograph':<{width}}" + "".join(f"{c:>{w}}" for c, _, w, _ in _COLUMNS)
    units = f"{'':<{width}}" + "".join(f"{_UNITS.get(c, 'N'):>{w}}" for c, _, w, _ in _COLUMNS)
    lines = [head, units]
    for name, s in rows:
        lines.append(f"{name:<{width}}" + "".join(f"{getattr(s, key):{w}.{d}f}"
                                                   for _, key, w, d in _COLUMNS))
    return lines


def _forces_text(m) -> str:
    """The static and aerodynamic forces each pantograph ran with (a placement's static force
    replaced a pantograph file's in silence, and the summary said neither: a pantograph
    maker's trial)."""
    placements = m.case.run.placements()
    speeds = m.panto_speed * 3.6
    parts = []
    for p, panto in enumerate(m.case.pantographs):
        given = p < len(placements) and placements[p][1].static_force_N is not None
        aero = panto.aero_force(float(speeds[p]))
        behind = ""  # where it runs in its train (a spacing changed with --set was told by
        # the run's name alone, still the file's "200 m apart": a verification engineer's trial)
        if p > 0 and p < len(placements) and placements[p][0] == placements[p - 1][0]:
            first = next(q for q in range(p + 1) if placements[q][0] == placements[p][0])
            gap = float(m.panto_x0[first] - m.panto_x0[p])
            behind = f" ({gap:g} m behind {first})"
        text = f"static {panto.static_force_N:.5g} N" + (
            " (the run file's placement sets it)" if given else "")
        if given:  # a run at another speed kept the file's force, 70 % above the speed's
            # target, unsaid (a trial)
            text += _target_hint(m, p, placements, float(speeds[p]), panto.static_force_N)
        if any(panto.aero_coefficients):
            text += f", aerodynamic {aero:.1f} N at {float(speeds[p]):g} km/h"
        else:  # (said of none, it read as left out of the summary: a designer's trial)
            text += ", no aerodynamic force"
        if not any(panto.dampings_N_s_m) and not panto.roof_damping_down_N_s_m:
            # (an undamped reference pantograph's wide spread read as the line's: a trial)
            text += "; no damper at all (every damping 0 N s/m: only the contact damps its head)"
        parts.append((f"{p}{behind}", text))
    if len(parts) > 1 and len({text for _, text in parts}) == 1:  # said once for all alike
        return f"forces: {', '.join(who for who, _ in parts)}: each {parts[0][1]}"
    return "forces: " + "; ".join(f"{who}: {text}" for who, text in parts)


def _element_note(model) -> str:
    """The elements' lengths where they are not the asked one: each span holds whole elements,
    so 0.45 m asked of 50 m spans ran with 0.417-0.433 m elements, unsaid (a trial)."""
    import numpy as np

    asked = model.case.run.solver.element_length_m
    h = np.diff(model.stations.x)
    h = h[h > 1e-9]
    if not len(h) or 0.97 * asked <= h.max() <= 1.01 * asked:  # (shorter ones at droppers:
        return ""  # the bundled lines' own)
    return (f"elements of {h.min():.3g}-{h.max():.3g} m (solver.element_length_m = {asked:g} m is "
            "the largest: each span holds whole elements, droppers and supports at their nodes)")


def _covered(s) -> str:
    """', over 780-940 m (44 %)' for statistics of part of their stretch only (a trailing
    pantograph's row gave its section's range, where it ran over less than half of it: a
    trial)."""
    if s.covered_percent >= 99.5:
        return ""
    return f", over {s.covered_from_m:.0f}-{s.covered_to_m:.0f} m ({s.covered_percent:.0f} %)"


def _overlap_samples(path: Path, m) -> dict | None:
    """The samples the overlap lines read, from a run's file (the command's run keeps none in
    memory: the lines were never printed, a trial); None on a line of one section."""
    if len(m.sections) < 2 or not path.exists():
        return None
    import h5py

    names = {"position": "pantographs/position", "channel_force": "pantographs/channel_force",
             "channel_section": "pantographs/channel_section"}
    try:
        with h5py.File(path, "r") as f:
            return {k: f[where][()] for k, where in names.items()}
    except (OSError, KeyError):  # (the summary goes on without them)
        return None


def _overlap_lines(results, samples=None) -> list[str]:
    """Each overlap in the analysed stretch: where each pantograph touched both wires, where the
    next section's wire took over, the total force's range and contact loss there."""
    lines = []
    names = _names(results.model)
    for ov in results.overlap_handovers(samples):
        a, b = ov["sections"]
        parts = []
        for row in ov["pantographs"]:
            who = f"{names[row['pantograph']]}: " if len(names) > 1 else ""
            both = (f"on both wires {row['both_from_m']:.0f}-{row['both_to_m']:.0f} m"
                    if row["both_from_m"] is not None else "never on both wires")
            took = (f", section {b}'s wire carrying more from {row['handover_m']:.0f} m on"
                    if row["handover_m"] is not None else f", section {a}'s wire carrying more "
                    "throughout")
            loss = (f", contact lost {row['loss_percent']:.1f} % of the samples"
                    if row["loss_percent"] > 0 else ", no contact loss")
            parts.append(f"{who}{both}{took}; total force {row['min_N']:.0f}-{row['max_N']:.0f} "
                         f"N{loss}")
        c0, c1 = ov["counted"]
        part = "" if (c0, c1) == (ov["from_m"], ov["to_m"]) else \
            f", {c0:.0f}-{c1:.0f} m of it in the analysed stretch"
        if parts:
            lines.append(f"Overlap of sections {a} and {b} ({ov['from_m']:.0f}-{ov['to_m']:.0f} "
                         f"m{part}; raw sampled force): " + "; ".join(parts))
    return lines


#: a placement's static force this far from EN 50367's target mean at the run's speed is said
TARGET_HINT_SHARE = 0.1


def _target_hint(m, p: int, placements, speed_km_h: float, force_N: float) -> str:
    """', not EN 50367's target at this speed (84.0 N): ...' for a placement's static force far
    from the target mean at the pantograph's speed (the bundled 2018 files set it to the target
    at their own speed, which a run at another speed kept)."""
    from .analysis import en50367_target_mean

    target = en50367_target_mean(speed_km_h, m.case.run.analysis.supply)
    if abs(force_N - target) <= TARGET_HINT_SHARE * target:
        return ""
    t = placements[p][0]
    j = sum(1 for q in range(p) if placements[q][0] == t)
    train = f"trains[{t}]" if m.case.run.trains else "train"
    return (f", not EN 50367's target mean at {speed_km_h:g} km/h ({target:.1f} N; "
            f"--set {train}.pantographs[{j}].static_force_N={target:.1f} to run at it)")


def format_statistics(results, samples=None) -> str:
    """The run's summary of its statistics; ``samples``: the overlap lines' samples where the
    run kept none (``Results.overlap_handovers``)."""
    m = results.model
    trains = m.case.run.all_trains()
    speeds = ", ".join(f"{t.speed_km_h:g}" for t in trains)
    lines = [f"Contact force over the analysed stretch {m.stretch[0]:g}-{m.stretch[1]:g} m "
             f"(0-{m.case.run.analysis.filter_cutoff_Hz:g} Hz, zero phase), {speeds} km/h:"]

    def label(p):
        role = _role(m, p)
        train = f"t{m.panto_train[p]} " if len(trains) > 1 else ""
        return f"{p}: {train}{role + ' ' if role else ''}{m.case.pantographs[p].name}"

    try:
        stats = results.statistics()
    except ValueError as exc:  # the default section lies beyond the run (warned on load)
        return f"No contact-force statistics: {exc}"
    lines += _table([(label(p), s) for p, s in enumerate(stats)])
    from .analysis import SUPPLY_OFFSET_N
    from .model import covered_stretch

    covered = [covered_stretch(m, p) for p in range(len(stats))]
    given = m.case.run.analysis.stretch_start_m is not None \
        or m.case.run.analysis.stretch_end_m is not None
    parts = [f"{p} over {lo:.0f}-{hi:.0f} m" for p, (lo, hi) in enumerate(covered)
             if (lo, hi) != m.stretch]
    if parts and (given or len(set(covered)) > 1):  # (the table's title says the whole stretch)
        lines.append(f"part of the stretch only, where the run takes the pantograph: pantograph "
                     f"{', '.join(parts)}")

    supply = m.case.run.analysis.supply
    lines.append(_forces_text(m))
    lines.append(f"target: EN 50367's target mean contact force at the speed, 0.00097 v² + "
                 f"{SUPPLY_OFFSET_N[supply]:g} N ({getattr(supply, 'value', supply)}, v in km/h)")
    # (how far the mean is from it: the column gave it without a word, above or below: a trial)
    off = [f"{100.0 * (s.mean_N - s.target_mean_N) / s.target_mean_N:+.1f} %" for s in stats]
    each = off[0] if len(off) == 1 else ", ".join(
        f"{n} {o}" for n, o in zip(_names(m), off, strict=True))
    lines.append(f"mean against the target: {each} (a reference, not a pass or fail: the range "
                 "the standard allows about it is not checked here)")
    spread = [f"{s.std_N / s.mean_N:.2f}" if s.mean_N > 0 else "-" for s in stats]
    each = spread[0] if len(spread) == 1 else ", ".join(
        f"{n} {r}" for n, r in zip(_names(m), spread, strict=True))
    lines.append(f"σ/Fm: {each} (EN 50367 and the TSI bound it at the line's top speed, "
                 "0.3 as commonly quoted; not checked here)")  # (a designer's trial)
    peaks = [results.uplift_peak(pantograph=p) for p in range(m.n_pantographs)]
    lines.append("Largest uplift of the contact wire at the supports of the analysed stretch: "
                 f"{_uplift_text(stats, roles=_names(m), peak=results.uplift_peak(), peaks=peaks)}")
    if len(m.sections) > 1:
        lines.append("Per tension section (where its contact wire is the running one, inside the "
                     "analysed stretch):")
        rows, uplifts = [], []
        for k, row in enumerate(results.section_statistics()):
            sec = m.sections[k]
            lo, hi = max(sec.service[0], m.stretch[0]), min(sec.service[1], m.stretch[1])
            where = f" ({lo:.0f}-{hi:.0f} m)" if hi > lo else ""
            span = min(m.case.line.sections[k].span_lengths())
            if 0 < hi - lo < 0.5 * span:  # (10 m of a section gave its statistics unremarked:
                where = f" ({lo:.0f}-{hi:.0f} m, short: few samples)"  # a trial)
            present = [(p, s) for p, s in enumerate(row) if s is not None]
            rows += [(f"  section {k}{where}, pantograph {p}{_covered(s)}", s) for p, s in present]
            if present:  # (with its support: which of a section's supports it was, unsaid: a
                # trial)
                peak = results.uplift_peak((lo, hi), slice(*sec.supports)) if hi > lo else None
                uplifts.append(f"section {k} "
                               f"{_uplift_text([s for _, s in present], each=False, peak=peak)}")
        lines += _table(rows)
        lines.append("Largest uplift at the supports per section: " + ", ".join(uplifts))
        lines += _overlap_lines(results, samples)
        frozen = results.extras.get("frozen_sections", {})
        steps = results.extras.get("section_steps")
        rows_stepped = results.extras.get("row_steps")
        if steps is not None and m.n_steps:
            line = f"Scheduling: {steps / m.n_steps:.2f} of {len(m.sections)} sections stepped on average"
            if rows_stepped is not None:
                line += (f" ({rows_stepped / m.n_steps / (m.n_catenary / len(m.sections)):.2f} "
                         "counting only the rows stepped of entering sections)")
            lines.append(f"{line}; {len(frozen)} frozen after the train left")
    return "\n".join(lines)


def _column_extremes(values, flags=None, rows: int = 8192):
    """Each column's least and largest value of an HDF5 dataset (samples, columns), and of
    ``flags`` whether any is set, read in blocks of ``rows`` (all 1 900 droppers of the 10 km
    line, 830 MB, took 1.4 GB read whole: a review)."""
    import numpy as np

    n, width = values.shape
    low, high = np.full(width, np.inf), np.full(width, -np.inf)
    ever = np.zeros(width, dtype=bool)
    for a in range(0, n, rows):
        block = values[a:a + rows]
        np.minimum(low, block.min(axis=0), out=low)
        np.maximum(high, block.max(axis=0), out=high)
        if flags is not None:
            ever |= flags[a:a + rows].any(axis=0)
    return low, high, ever


def format_droppers_and_strain(path: Path, stretch: tuple[float, float]) -> str:
    """The recorded droppers' forces and the strain points' strains of a result file, in lines
    under the statistics (only in the file before: a trial read them with h5py to find every
    dropper of the stretch slack); empty where the run records neither."""
    import h5py
    import numpy as np

    lines = []
    with h5py.File(path, "r") as f:
        if "droppers/force" in f and f["droppers/force"].shape[1:] != (0,) \
                and len(f["droppers/force"]):
            x = f["droppers/x"][()]
            inside = (x >= stretch[0]) & (x <= stretch[1])
            static, index = f["droppers/static_force"][()], f["droppers/index"][()]
            low, high, ever_slack = _column_extremes(f["droppers/force"], f["droppers/slack"])
            # (a recorded dropper outside the stretch was left out without a word: a trial)
            at_rest = (f["static/dropper_gap"][()][index] > 0.0) if "static/dropper_gap" in f \
                else np.zeros(len(index), dtype=bool)  # (slack before the train came)
            for where, on in (("in the analysed stretch", inside),
                              ("outside the analysed stretch", ~inside)):
                if not on.any():
                    continue
                ever = index[on][ever_slack[on]]
                resting = int((at_rest & on & ever_slack).sum())
                also = f", {resting} of them slack in the static state" if resting else ""
                named = ", ".join(map(str, ever[:8])) + (", ..." if len(ever) > 8 else "")
                lo, hi = static[on].min(), static[on].max()
                rest = f"{lo:.1f} N" if round(lo, 1) == round(hi, 1) else f"{lo:.1f}-{hi:.1f} N"
                lines.append(
                    f"Recorded droppers {where} ({int(on.sum())}), over the whole run: force "
                    f"{low[on].min():.1f} to {high[on].max():.1f} N (static {rest}); "
                    f"slack at some time: {len(ever)}"
                    + (f" (dropper{'s' * (len(ever) > 1)} {named}{also})" if len(ever) else ""))
        if "droppers/slack_count" in f and len(f["droppers/slack_count"]):
            most = int(f["droppers/slack_count"][()].max())
            lines.append(f"Droppers slack at once on the whole line: at most {most}")
        if "static/dropper_gap" in f:  # (a sample's lengths: slack before the train came)
            gap = f["static/dropper_gap"][()]
            slack = np.flatnonzero(gap > 0.0)
            named = ", ".join(map(str, slack[:8])) + (", ..." if len(slack) > 8 else "")
            lines.append(f"Droppers slack in the static state (the sample's dropper lengths): "
                         f"{len(slack)} (dropper{'s' * (len(slack) > 1)} {named}; the contact "
                         f"wire up to {gap.max() * 1e3:.1f} mm above their reach)")
        if "strain/upper_surface" in f and f["strain/upper_surface"].shape[1:] != (0,) \
                and len(f["strain/upper_surface"]):
            low, high, _ = _column_extremes(f["strain/upper_surface"])
            x = f["strain/x"][()]
            parts = [f"{low[k] * 1e6:.0f} to {high[k] * 1e6:.0f} at {x[k]:g} m"
                     for k in range(len(x))]
            lines.append("Strain of the contact wire's upper surface over the whole run (µm/m, "
                         "+ stretched, from the static state): " + ", ".join(parts))
    return "\n".join(lines)


def _inputs(config: Path, case) -> list[Path]:
    """The files a run reads: the run file, its line file and pantograph files."""
    names = [case.run.line] + [pl.model for _, pl in case.run.placements()]
    return [config] + [_resolve(name, config.parent) for name in names]


def _count(n: int, noun: str) -> str:
    """'1 change', '3 changes'."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


class _Recall(logging.Handler):
    """Keeps the warnings a run gives, to recall them under its results: a warning given as
    the case loads (a system height of 1400 m: 'is it in mm?') scrolled away above a full table
    of figures that were nonsense (a newcomer's trial)."""

    SHOWN = 3  #: warnings recalled one by one (the rest counted)
    WIDTH = 200  #: characters of each (a message with its numbers, the path named by its file)
    TAIL = 50  #: of them, the message's last (its hint: "(is it in kN/m?)" was cut off)

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        if record.name.startswith("taichi_ocl") and getattr(record, "recall", True):
            self.messages.append(record.getMessage())

    def shortened(self, message: str) -> str:
        """At most ``WIDTH`` characters of a message: cut in the middle (its end holds the
        hint), between words ('EN 50 ... and the contact force': a newcomer's trial), unless a
        word is longer than the part kept. A quoted path is named by its file alone (the
        message above gives it in full): the path had pushed out the middle of a message, the
        profile's range ('...heights_short.csv': the ... m; outside it', a trial)."""
        message = re.sub(r"'(?:[^'\s]*/)([^'/\s]+\.\w+)'", r"'\1'", message)
        if len(message) <= self.WIDTH:
            return message
        # the changes a case's name carries ('run.toml [a=1, b=2, c=3]') said by their count:
        # three --set options had pushed out the middle, which pantograph lost contact (a trial)
        message = re.sub(r"(\.toml) \[([^\[\]]{40,})\]",
                         lambda m: f"{m.group(1)} [{_count(m.group(2).count('='), 'change')}]",
                         message)
        if len(message) <= self.WIDTH:
            return message
        word = 40  # (longer, a path: cut within it)
        start = len(message) - self.TAIL
        space = message.rfind(" ", 0, start)
        if start - space <= word:  # the tail from its first word's start (a key was cut to
            start = space + 1  # 'artial_coverage_expected', a trial)
        tail = message[start:]
        head = message[: max(self.WIDTH - len(tail) - 5, 0)]
        if " " in head[-word:]:
            head = head[: head.rindex(" ")]
        return f"{head} ... {tail}"

    def text(self) -> str:
        if not self.messages:
            return ""
        n = len(self.messages)
        lines = [f"taichi-ocl: {n} warning{'s' * (n != 1)} above; read {'them' if n > 1 else 'it'} "
                 "before using these results:"]
        for message in self.messages[: self.SHOWN]:
            lines.append(f"  - {self.shortened(message)}")
        if n > self.SHOWN:
            lines.append(f"  and {n - self.SHOWN} more")
        return "\n".join(lines)


def _cmd_run(args) -> int:
    recall = _Recall()
    logging.getLogger().addHandler(recall)
    try:
        status = _run_command(args)
    finally:
        logging.getLogger().removeHandler(recall)
    if status == 0 and recall.text():
        print(recall.text(), file=sys.stderr)
    return status


def _changed_stem(stem: str, changes: dict) -> str:
    """The default output's stem: the run file's, and the keys changed by --set with their
    values as a sweep names its scenarios (``en50318_250_speed_km_h=270``): a run at 270 km/h
    was written to en50318_250.h5 (a user's trial)."""
    if not changes:
        return stem
    from .sweep import _short_keys, file_stem, value_text

    # as a sweep names its scenarios, but a pantograph's or a train's index kept
    # ('pantographs[1].static_force_N' and [0]'s made one name, the second refused as the
    # first's finished result: a trial) and a number to 12 digits (120.0001 and 120.0002)
    short = _short_keys(tuple(changes))
    parts = []
    for k, v in changes.items():
        indexed = re.search(r"\w+\[\d+\]\..*$", k)  # (from its first indexed table on)
        # a line's key with its table ('mass_kg=0.25' did not say whose: a researcher's trial)
        line_key = k.split(".", 1)[1] if k.startswith("line.") and k.count(".") > 1 else None
        name = indexed[0] if indexed else line_key or short[k]
        # the file rerun with another value of a key its name has: the old value goes
        # ('..._seed=11_seed=99': a trial)
        stem = re.sub(rf"_{re.escape(file_stem(name))}=[^_]*(?=_|$)", "", stem)
        if isinstance(v, str) and v.lower().endswith(".toml"):  # a file by its stem (its path
            v = Path(v).stem  # made the name: '...model=-tmp-work-mypanto.toml', a trial)
        parts.append(f"{name}={f'{v:.12g}' if isinstance(v, float) else value_text(v)}")
    return f"{stem}_{file_stem('_'.join(parts))}"


def _settings(given: list[str]) -> dict:
    """``--set KEY=VALUE`` options as overrides: each value read as a TOML value (270, 1.5e3,
    true, "DC", [1, 2]), else taken as text (DC)."""
    import tomllib

    out = {}
    for text in given:
        key, sep, value = text.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key or not value:
            raise InputError(f"--set {text!r}: expected KEY=VALUE, a key as in a sweep file "
                             "(e.g. --set train.speed_km_h=270)")
        try:
            parsed = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            parsed = value
        if isinstance(parsed, str) and (key.endswith((".model", "measured_csv"))
                                        or key in ("line", "run.line")) \
                and not Path(parsed).is_absolute() and Path(parsed).is_file():
            parsed = str(Path(parsed).resolve())  # a file typed here is the current folder's
            # (it was looked for beside the run file, a bundled one's folder: a maker's trial)
        if key in out and out[key] != parsed:  # (the first went without a word: a trial)
            logging.getLogger(__name__).warning("--set %s given twice (%r, then %r): the last is "
                                                "used", key, out[key], parsed)
        out[key] = parsed
    return out


def _run_command(args) -> int:
    from .driver import Interrupted, SimulationError, simulate, stop_on_signals
    from .output import check_output, inspect, is_finished, partial_path
    from .preflight import disk_warning

    if args.resume:
        if args.config or args.output or args.settings:
            given = args.config or args.output or f"--set {args.settings[0]}"
            raise InputError("--resume continues OUT.h5 with the configuration stored in it; "
                             f"expected no run file, no -o and no --set (got {given})")
        out = Path(args.resume)
        info = inspect(out)
        first_step = info.checkpoint_step or 0  # what this process steps starts there
        if info.complete:
            print(f"taichi-ocl: {out}: the run is already complete; nothing to resume (the file "
                  "is left as it is)")
            return 0
        of = f" of {info.n_steps}" if info.n_steps else ""
        at = f" (t = {first_step * info.time_step_s:.2f} s)" if info.time_step_s else ""
        print(f"resuming {out} " + (f"from its checkpoint at step {first_step}{of}{at}"  # (it
              if first_step else "from step 0 (no checkpoint yet)"))  # said nothing: a newcomer)
        config = out
        case = model = None
        rerun = False
    else:
        config = Path(args.config) if args.config else DEFAULT_CASE
        first_step = 0
        changes = _settings(args.settings)
        rerun = _is_result_file(config)  # a result file's configuration run again
        notes: list[str] = []  # what this run is, said once its output is accepted (a rerun
        # said "running again ..." and then was refused: a verification engineer's trial)
        if rerun:
            case, backend, notes = _rerun_case(config, changes)
            args.backend = args.backend or backend
        else:
            case = load_case(config, overrides=changes or None)
        # the model first: a fault of the values (the statics) is said before one of the
        # output (an existing file hid the statics' refusal until -o was changed: a trial)
        from .model import build_model

        model = build_model(case)
        if changes:  # (the case's name may not say it: a log of the run should)
            notes.append("changed for this run: "
                         + ", ".join(f"{k} = {v!r}" for k, v in changes.items()))
        elements = _element_note(model)
        if elements:
            notes.append(elements)
        irr = case.run.irregularity
        if irr.any:  # a run that is not the drawing says so at once
            parts = []
            if irr.measured_csv:
                from .irregularity import describe_measured

                parts.append(f"measured profile {irr.measured_csv}: {describe_measured(irr)}")
            if irr.rms_m > 0.0:
                parts.append(f"height rms {irr.rms_m * 1e3:g} mm over {irr.wavelength_min_m:g}-"
                             f"{irr.wavelength_max_m:g} m")
            if irr.dropper_position_std_m > 0.0 or irr.dropper_length_std_m > 0.0:
                parts.append(f"dropper positions/lengths std {irr.dropper_position_std_m * 1e3:g}/"
                             f"{irr.dropper_length_std_m * 1e3:g} mm")
            stochastic = f" (seed {irr.seed})" if irr.stochastic else ""
            notes.append(f"irregularity: {', '.join(parts)}{stochastic}")
        stem = _changed_stem(config.stem, changes) if changes or not rerun \
            else f"{config.stem}_rerun"  # (its own name would be the file it reruns)
        out = Path(args.output) if args.output else Path(f"{stem}.h5")
        inputs = [config] if rerun else _inputs(config, case)
        check_output(args.output or out, inputs, args.overwrite, stem=stem)
        for note in notes:
            print(note)
        _say_new_folder(out.parent)
        warning = disk_warning(case, out)
        if warning:
            logging.getLogger(__name__).warning("%s", warning)
    # replacing a finished result (--overwrite): the run goes beside it until it completes
    written = partial_path(out) if not args.resume and is_finished(out) else out
    try:
        with stop_on_signals() as stop, _without_restart_note(args.resume and not first_step):
            results = simulate(model, output=out, backend=args.backend, progress=not args.quiet,
                               resume=bool(args.resume), keep_samples=False, stop=stop,
                               overwrite=True)  # (check_output above, with --overwrite)
    except SimulationError as exc:
        print(f"taichi-ocl: run stopped: {exc}; what was computed is in {written}",
              file=sys.stderr)
        if rerun and not changes and written.exists():  # (reproducing a failure is a reason
            print(_rerun_verdict(config, written))  # to rerun: it was not compared, a review)
        return 3
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Interrupted) else int(signal.SIGINT)
        kept = (f"{written} holds the run {_kept_text(written)}; continue it with: taichi-ocl "
                f"run --resume {written}" if written.exists() else "nothing was written")
        print(f"taichi-ocl: interrupted by {signal.Signals(signum).name}; {kept}", file=sys.stderr)
        return 128 + signum
    m = results.model
    stepped = (m.n_steps - first_step) * m.hht.dt  # simulated by this process (a resume: the rest)
    resumed = f", {m.n_steps - first_step} of them in this resumed run" if first_step else ""
    print(f"{m.case.run.name or config.stem}: {m.n_total} DOFs, {m.n_steps} steps of "
          f"{m.hht.dt * 1e3:g} ms{resumed}; stepping {results.stepping_time_s:.1f} s "
          f"({_times(stepped / max(results.stepping_time_s, 1e-9))} real time), "
          f"{results.wall_time_s:.1f} s in all with setup and compilation")
    final = out.with_name(info.replaces) if args.resume and info.replaces else out
    print(format_statistics(results, _overlap_samples(final, m)))
    summary = format_droppers_and_strain(final, m.stretch) if final.exists() else ""
    if summary:
        print(summary)
    if args.resume and info.replaces:  # OUT.partial.h5 of an --overwrite: now in its place
        print(f"written: {out.with_name(info.replaces)} (the finished result it replaces; "
              f"{out.name} is gone)")
    else:
        print(f"written: {out}")
    if not args.resume and rerun and not changes:
        print(_rerun_verdict(config, out))
    elif not args.resume and rerun:  # (said of none, a reader looked for the verdict: a trial)
        from .config.files import changes_text

        print(f"not compared with {config}: the configuration was changed "
              f"({changes_text(changes)}); 'taichi-ocl compare {config} {out}' sets them side "
              "by side")
    return 0


@contextlib.contextmanager
def _without_restart_note(drop: bool):
    """The run's warning that a resume starts from step 0 left out where the command's own
    line said it (twice: a trial)."""
    def keep(record: logging.LogRecord) -> bool:
        return not getattr(record, "restart_note", False)

    driver = logging.getLogger("taichi_ocl.driver")
    if drop:
        driver.addFilter(keep)
    try:
        yield
    finally:
        driver.removeFilter(keep)


def _is_result_file(path: Path) -> bool:
    """A file that starts as HDF5 files do: a result whose configuration is to run again (one
    named .toml is a run file gone wrong: its reading says what it looks like)."""
    if path.suffix.lower() == ".toml":
        return False
    try:
        with open(path, "rb") as f:
            return f.read(8) == b"\x89HDF\r\n\x1a\n"
    except OSError:  # (not there: the run file's lookup says so, bundled names included)
        return False


def _rerun_case(path: Path, changes: dict):
    """The case a result file records, with ``--set`` changes: (case, backend, notes); the
    notes say which code wrote the file when it is not this one (its results may differ
    then), to be printed once the run's output is accepted."""
    from .config.files import changes_text
    from .output import Writer, inspect
    from .variants import with_values

    try:
        inspect(path)
    except InputError as exc:  # (a foreign or broken HDF5 file)
        raise InputError(f"{exc}; run takes a run file (TOML), or a result file whose "
                         "configuration it runs again") from None
    case, backend = Writer.stored_case(path)  # (its own faults: a measured profile gone...)
    import h5py

    with h5py.File(path, "r") as f:
        written_by = str(f.attrs.get("code_version", "?"))
        history = f.attrs.get("backend_history")
    notes = []
    if history:  # (a resumed run stepped by both: a rerun on the last differs, unsaid: a review)
        notes.append(f"{path} was stepped by two backends ({history}); this run steps it on "
                     f"{backend} alone, so its histories may differ from the file's")
    now = code_version()
    notes.append(f"running again the configuration recorded in {path} (written by taichi-ocl "
                 f"{written_by}" + ("" if written_by == now else f"; this is {now}: its results "
                                    "may differ from the file's") + ")")
    source = f"{path} (recorded)"
    if changes:
        return (with_values(case, changes, source=f"{source} [{changes_text(changes)}]"),
                backend, notes)
    return dataclasses.replace(case, source=source), backend, notes


def _rerun_verdict(original: Path, rerun: Path) -> str:
    """Whether a rerun gave the histories of the file it reran, bit for bit."""
    from .config.notes import quietly
    from .result_file import history_differences, read_results

    try:  # (their configurations' warnings said as the run loaded: not twice again, a trial)
        with quietly():
            before, after = read_results(original), read_results(rerun)
    except (InputError, OSError) as exc:  # (the original changed or went meanwhile)
        return f"not compared with {original}: {exc}"
    steps = len(before.step_contact_force) - 1  # (its first row is the state at t = 0)
    if steps < 1 and not before.complete:  # ("bit for bit over the -1 steps": a trial)
        return (f"not compared with {original}: it holds no time step ({before.message}); "
                f"this run's file is {rerun}")
    over = "" if before.complete else (f" (over the {steps} steps {original} holds: it is "
                                       "incomplete)")
    diffs = history_differences(before, after)
    if not diffs:
        return f"the same histories as {original}, bit for bit{over}"
    shown = "; ".join(diffs[:4]) + (f"; {len(diffs) - 4} more" if len(diffs) > 4 else "")
    return f"histories that differ from {original}{over}: {shown}"


def _times(ratio: float) -> str:
    """A speed against real time: 13.7x, and below 1 two digits (0.047x, where a one-decimal
    figure said 0.0x on the reference backend)."""
    return f"{ratio:.1f}x" if ratio >= 1.0 else f"{ratio:.2g}x"


def _kept_text(path: Path) -> str:
    """How far an interrupted result file got, and where a resume starts (best effort)."""
    import json

    import h5py

    try:
        with h5py.File(path, "r") as f:
            done = max(int(f["pantographs/step_contact_force"].shape[0]) - 1, 0)  # (+ step 0)
            total = json.loads(f.attrs["solver"])["n_steps"]
            dt = json.loads(f.attrs["solver"])["time_step_s"]
            ckpt = f["checkpoint"].attrs.get("step") if "checkpoint" in f else None
    except (OSError, KeyError, ValueError, TypeError):
        return "up to its last flush"
    start = (f"from its checkpoint at step {int(ckpt)} (t = {int(ckpt) * dt:.2f} s)"
             if ckpt else "from step 0 (no checkpoint yet)")
    return (f"up to step {done} of {total} (t = {done * dt:.2f} s); a resume goes on {start}")


def _cmd_validate(args) -> int:
    given = [args.standard, *args.files] if args.standard not in VALIDATE_OUTPUT else args.files
    near = difflib.get_close_matches(args.standard.lower().replace("_", "-").replace(" ", "-"),
                                     list(VALIDATE_OUTPUT), n=1, cutoff=0.8) \
        if args.standard not in VALIDATE_OUTPUT and not args.files else []
    if near:  # a misspelt name ('en50318_2018') was told that validate takes no file of yours
        raise InputError(f"validate {args.standard}: no such reference; did you mean "
                         f"'taichi-ocl validate {near[0]}'? (expected one of "
                         f"{', '.join(VALIDATE_OUTPUT)})")
    if args.standard not in VALIDATE_OUTPUT or args.files:
        raise InputError(
            (f"validate {' '.join(given)}: " if given else "")
            + f"expected one of {', '.join(VALIDATE_OUTPUT)} and no file: validate checks the "
            "simulation method with the standard's own reference pantograph and catenary; a "
            "pantograph or line of yours is run with 'taichi-ocl run' (e.g. --set "
            "train.pantographs[0].model=PANTOGRAPH.toml) and set beside the reference with "
            "'taichi-ocl compare'")
    out = args.output or VALIDATE_OUTPUT[args.standard]
    if _output_folder(out):
        _say_new_folder(out)
    before = {p: p.stat().st_mtime_ns for p in _files_in(out)}
    if args.standard == "en50318-2018":  # no acceptance ranges known: ok = every case ran
        from .validation_2018 import validate_en50318_2018

        ok, report = validate_en50318_2018(out, with_sensitivity=not args.no_sensitivity,
                                           stitched=not args.no_stitched)
    else:
        from .validation import validate_en50318

        ok, report = validate_en50318(out, with_sensitivity=not args.no_sensitivity)
    text = report.read_text()
    short = _report_summary(text)
    print(short)
    print(f"report: {report}" + (" (with every case's table and plots, the inputs varied and "
                                 "the data's provenance)" if short != text else ""))
    if args.output:  # (-o . in a working folder: a newcomer's own results)
        _say_replaced_in(out, before)
    return 0 if ok else 1


def _say_replaced_in(folder, before: dict) -> None:
    """``replaced in FOLDER: NAMES`` for the files of ``before`` (path: mtime before the
    command) that the command wrote again."""
    replaced = sorted(p.name for p, t in before.items() if p.exists() and p.stat().st_mtime_ns != t)
    if replaced:
        names = ", ".join(replaced[:6]) + (f" and {len(replaced) - 6} more" if len(replaced) > 6
                                           else "")
        print(f"replaced in {folder}: {names} (files of the same names were there)")


#: the sections of a long report that the terminal shows (the rest is in the file)
SUMMARY_SECTIONS = ("## Summary", "## With and without the stitch wire")


def _report_summary(text: str) -> str:
    """A report for the terminal: its title, summary sections and closing line if it has a
    summary (the 2018 report: some 220 lines, found too long by a newcomer's trial), else all
    of it."""
    lines = text.rstrip("\n").split("\n")
    if not any(ln in SUMMARY_SECTIONS for ln in lines):
        return text.rstrip("\n")
    out, keep = [lines[0], ""], False
    for ln in lines[1:-1]:
        if ln.startswith("## "):
            keep = ln in SUMMARY_SECTIONS
        if keep:
            out.append(ln)
    return "\n".join([*out, lines[-1]])


def _cmd_paper(args) -> int:
    if args.figure in (None, "list"):  # ('paper list' and 'paper' alone were argparse's
        # errors, the list in --help only: a researcher's trial)
        print(_study_list())
        if args.figure is None:
            print("taichi-ocl paper: give one of these (or all), e.g. taichi-ocl paper fig14",
                  file=sys.stderr)
            return 2
        return 0
    from .paper import reproduce, summary

    if _output_folder(args.output):
        _say_new_folder(args.output)
    before = {p: p.stat().st_mtime_ns for p in _files_in(args.output)}
    numbers = reproduce(args.figure, args.output)
    for name, nums in numbers.items():
        print(summary(name, nums))
    # the files themselves ('PNG and the numbers in JSON' was said of a study that writes
    # a JSON alone: a trial)
    for path in sorted(_files_in(args.output) - set(before)):
        print(f"written: {path}")
    _say_replaced_in(args.output, before)
    return 0


#: names that are files, not folders: an -o of a command that writes a folder of files
FILE_SUFFIXES = (".png", ".pdf", ".svg", ".csv", ".h5", ".hdf5", ".json", ".md", ".txt", ".toml")


def _output_folder(folder) -> bool:
    """Check the folder a command writes its files in (-o) before any work: an existing file,
    a name that is a file's (``force.png``: the command would make a folder of that name), a
    file on its way or a folder nothing can be written in are refused (``InputError``: a
    traceback, exit 1, before). True if the command will create it."""
    from .output import check_can_create

    path = Path(folder)
    if path.exists() and not path.is_dir():
        raise InputError(f"{path}: -o names the folder the files are written in, and this is a "
                         "file; expected a folder (an existing one or a new name)")
    if not path.exists() and path.suffix.lower() in FILE_SUFFIXES:
        raise InputError(f"{path}: -o names the folder the files are written in, not a file; "
                         f"expected a folder name (e.g. -o {path.with_suffix('')})")
    check_can_create(path, path)
    return not path.exists()


def _say_new_folder(folder) -> None:
    """A folder an output creates is said (a mistyped one would appear without a word)."""
    if folder is not None and not Path(folder).exists():
        print(f"taichi-ocl: creating the folder {folder} for the output (it did not exist)",
              file=sys.stderr)


def _print_written_in(folder, paths, before: set[Path], new_folder: bool) -> None:
    """``_print_written``, and first, if the command made ``folder``, that it did."""
    if new_folder:
        print(f"created the folder {folder} (it did not exist)")
    _print_written(paths, before)


def _flush_open_hdf5() -> None:
    """Flush every HDF5 file still open (the HDF5 library's own clean-up at exit, which
    ``os._exit`` skips: a file written and left open was unreadable so, tested). Our commands
    close theirs; this is for any left open."""
    h5py = sys.modules.get("h5py")
    if h5py is None:
        return
    for fid in h5py.h5f.get_obj_ids(types=h5py.h5f.OBJ_FILE):
        with contextlib.suppress(Exception):
            h5py.h5f.flush(fid)


def _files_in(folder) -> set[Path]:
    """The files in ``folder`` now (none if it does not exist yet): ``_print_written`` tells a
    replaced file from a new one."""
    folder = Path(folder)
    return {p.resolve() for p in folder.iterdir()} if folder.is_dir() else set()


def _print_written(paths, before: set[Path]) -> None:
    """``written: PATH`` for each file a command wrote; ``replaced: PATH`` where it was there
    before (plots, tables and exports are remade from the result file, so they are replaced
    without asking; a run's result never is)."""
    for path in paths:
        print(f"{'replaced' if Path(path).resolve() in before else 'written'}: {path}")


def _cmd_plot(args) -> int:
    from .plotting import plot_file

    before = _files_in(args.output or Path(args.result).parent)
    new_folder = args.output is not None and _output_folder(args.output)
    _print_written_in(args.output, plot_file(args.result, args.output), before, new_folder)
    return 0


def _cmd_export(args) -> int:
    from .export import export_csv

    before = _files_in(args.output or Path(args.result).parent)
    new_folder = args.output is not None and _output_folder(args.output)
    _print_written_in(args.output, export_csv(args.result, args.output), before, new_folder)
    return 0


def _cmd_compare(args) -> int:
    from .compare import compare_runs

    before = _files_in(args.output)
    new_folder = _output_folder(args.output)
    table, paths = compare_runs(args.results, args.output, stretch=args.stretch)
    print(table)
    for line in _same_runs(args.results):
        print(line)
    _print_written_in(args.output, paths, before, new_folder)
    return 0


def _same_runs(results: list[str]) -> list[str]:
    """For each file that records the first one's configuration (a resumed run beside an
    uninterrupted one, a rerun): whether its histories are the first's, bit for bit (the
    statistics alone, to 0.1 N, could not tell: a verification engineer's trial)."""
    import json

    import h5py

    from .result_file import history_differences, read_results
    from .sweep import _unlabelled

    def configuration(path):
        try:
            with h5py.File(path, "r") as f:
                return _unlabelled(json.loads(f.attrs["configuration"]))
        except (OSError, KeyError, TypeError, ValueError):
            return None

    first = configuration(results[0])
    out = []
    for other in results[1:]:
        if first is None or configuration(other) != first:
            continue
        a, b = read_results(results[0]), read_results(other)
        if min(len(a.step_contact_force), len(b.step_contact_force)) < 2:
            continue  # (no time step in one: compare left it out, said so)
        diffs = history_differences(a, b)
        part = [str(p) for p, r in ((results[0], a), (other, b)) if not r.complete]
        over = f" over the steps both hold ({' and '.join(part)} incomplete)" if part else ""
        out.append(f"{other}: the same configuration as {results[0]}{over}; " + (
            "the same histories, bit for bit" if not diffs else
            "histories that differ: " + "; ".join(diffs[:4])
            + (f"; {len(diffs) - 4} more" if len(diffs) > 4 else "")))
    return out


def _cmd_measured(args) -> int:
    from .measured import compare_measured

    before = _files_in(args.output)
    new_folder = _output_folder(args.output)
    result = compare_measured(args.csv, args.against, args.output, cutoff=args.cutoff,
                              speed=args.speed, stretch=args.stretch, pantograph=args.pantograph,
                              supply=args.supply, shift=args.shift)
    print(result.report())
    _print_written_in(args.output, result.paths, before, new_folder)
    return 0


def _cmd_sweep(args) -> int:
    from .sweep import ClusterLost, load_sweep, run_sweep

    sweep = load_sweep(find_run_file(args.sweep, "sweep"))
    if args.output:
        sweep = dataclasses.replace(sweep, output_dir=Path(args.output))
    if _output_folder(sweep.output_dir):
        _say_new_folder(sweep.output_dir)
    try:
        rows = run_sweep(sweep, scheduler=args.scheduler, n_workers=args.workers,
                         lanes=args.lanes, use_server=True, overwrite=args.overwrite)
    except ClusterLost as exc:
        print(f"taichi-ocl: {exc}; what its scenarios computed is kept in {sweep.output_dir} "
              f"({_sweep_progress(sweep)}), and the same command continues it", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"taichi-ocl: sweep interrupted by SIGINT; what its scenarios computed is kept in "
              f"{sweep.output_dir} ({_sweep_progress(sweep)}), and the same command continues it "
              "(each unfinished scenario from its checkpoint, or from the start if it had not "
              "stepped yet)", file=sys.stderr)
        return 128 + signal.SIGINT
    done = sum(1 for r in rows if r["skipped"])
    again = sum(1 for r in rows if r.get("resumed"))
    kept = f"{done} already finished, not rerun" + (
        f"; {again} continued from {'its' if again == 1 else 'their'} checkpoint"
        f"{'' if again == 1 else 's'}" if again else "")
    out = sweep.output_dir
    from .sweep import contact_loss_line

    mine = {r.get("file") for r in rows} | {"summary.h5"}
    strays = sorted(p.name for p in out.glob("*.h5") if p.name not in mine)
    if strays:  # an earlier sweep's (a swept value changed): left, but said (a newcomer's trial)
        names = ", ".join(strays[:3]) + (f" and {len(strays) - 3} more" if len(strays) > 3 else "")
        print(f"taichi-ocl: {out} also holds {len(strays)} result file"
              f"{'' if len(strays) == 1 else 's'} of no scenario of this sweep ({names}): left as "
              "they are, outside its summary", file=sys.stderr)

    if sweep.samples > 1:
        from .sweep import _baseline_row, format_montecarlo

        # the baseline runs are no samples (counted as ones: a pantograph maker's trial)
        samples = [r for r in rows if not _baseline_row(r)]
        plain = len(rows) - len(samples)
        losses = contact_loss_line(samples, "samples")
        print(format_montecarlo(sweep, rows))
        if losses:
            print(losses)
        also = f" and {plain} baseline run{'' if plain == 1 else 's'}" if plain else ""
        print(f"{len(samples)} sample{'' if len(samples) == 1 else 's'}{also} ({kept}); summary: "
              f"{out / 'summary.csv'}, {out / 'summary.h5'}; distributions: "
              f"{out / 'montecarlo.csv'}, {out / 'montecarlo.png'}")
        return 0
    losses = contact_loss_line(rows, "scenarios")
    from .sweep import format_grid

    print(format_grid(rows))
    if losses:
        print(losses)
    print(f"{len(rows)} scenario{'' if len(rows) == 1 else 's'} ({kept}); summary: "
          f"{out / 'summary.csv'}, {out / 'summary.h5'}, {out / 'summary.png'}")
    return 0


def _sweep_progress(sweep) -> str:
    """How far an interrupted sweep's scenarios got, from their files: 'of its 12 scenarios, 3
    finished, 8 checkpointed at 52-77 % of their steps, 1 not started' (it said only that
    they were kept: a newcomer's trial)."""
    from .output import inspect
    from .sweep import scenario_names

    finished, parts, fresh, empty = 0, [], 0, 0
    names = scenario_names(sweep.keys, sweep.scenarios)
    for name in names:
        try:
            info = inspect(sweep.output_dir / f"{name}.h5")
        except (InputError, OSError):
            fresh += 1
            continue
        if info.complete:
            finished += 1
        elif info.checkpoint_step:
            parts.append(info.checkpoint_step / max(info.n_steps, 1))
        else:  # (a file: "not started" was said of 24 files a newcomer found there)
            empty += 1
    text = [f"{finished} finished"] if finished else []
    if parts:
        lo, hi = f"{100 * min(parts):.0f}", f"{100 * max(parts):.0f}"
        span = lo if lo == hi else f"{lo}-{hi}"  # ('26-26 %': a trial)
        text.append(f"{len(parts)} checkpointed at {span} % of "
                    f"{'its' if len(parts) == 1 else 'their'} steps")  # ('1 ... of their': a trial)
    if empty:
        text.append(f"{empty} stopped before {'its' if empty == 1 else 'their'} first "
                    f"checkpoint ({'it starts' if empty == 1 else 'they start'} again)")
    if fresh:
        text.append(f"{fresh} not started")
    return f"of its {len(names)} scenario{'' if len(names) == 1 else 's'}, " + ", ".join(text)


def _cmd_elasticity(args) -> int:
    from .elasticity import describe_line, elasticity, format_summary, model_of_line, write, write_overlay

    changes = _settings(args.settings)
    stretch = (args.from_m, args.to_m) if args.from_m is not None or args.to_m is not None \
        else None
    if stretch is not None and None in stretch:
        raise InputError("elasticity: give both --from and --to (m), or neither (the central "
                         "span of the first tension section)")
    models = [model_of_line(line, args.element_length, changes) for line in args.line]  # (all
    # loaded first: a slip in the second said before the first is computed)
    stems = _stems(args.line, changes)
    new_folder = _output_folder(args.output)
    before = _files_in(args.output)
    results, written = [], []
    for k, (model, stem) in enumerate(zip(models, stems, strict=True)):
        try:
            result = elasticity(model, args.force, stretch, args.step)
        except ValueError as exc:
            raise InputError(f"elasticity: {exc}") from None
        if k:
            print()
        print(describe_line(model))
        print(format_summary(result))
        results.append(result)
        written += write(result, args.output, stem)
    if len(results) > 1:  # (two lines' curves could not be seen together: a designer's trial)
        print()
        print("Non-uniformity: " + ", ".join(
            f"{stem} {100 * r.nonuniformity:.1f} %" for stem, r in zip(stems, results,
                                                                       strict=True)))
        written.append(write_overlay(results, stems, args.output))
    _print_written_in(args.output, written, before, new_folder)
    return 0


def _stems(lines: list[str], changes: dict) -> list[str]:
    """Each line's file stem (and the changes, as a run's default output names them), made
    distinct where two lines share one."""
    base = [_changed_stem(Path(line).stem, changes) for line in lines]
    return [s if base.count(s) == 1 else f"{s}_{k}" for k, s in enumerate(base)]


def _cmd_server(args) -> int:
    from . import server

    if args.action == "start":
        warm = ["en50318_250.toml"] if args.warm is None else args.warm
        for name in warm:  # a slip said here, not in the server's log
            load_case(find_run_file(name))
        return server.start(args.idle_minutes, [str(find_run_file(w).resolve()) for w in warm])
    return server.stop() if args.action == "stop" else server.status()


def _cmd_config_doc(args) -> int:
    from .config_doc import markdown, text

    print(markdown() if args.markdown else text())
    return 0


#: the seed paper's studies, as ``paper.STUDIES`` names them (a test keeps the two equal; the
#: parser does not import the studies, which import scipy and Taichi)
STUDY_NAMES = ("fig4", "table3", "fig6", "fig7", "fig8", "fig10", "fig11", "fig12", "fig13",
               "fig14", "table4", "fig15", "fig16")


def _taichi_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("taichi")
    except PackageNotFoundError:  # pragma: no cover
        return "not installed"


class _Version(argparse.Action):
    """--version, its text made when asked for (git and the installed packages' metadata are
    read then, not in every command's start: 0.01-0.04 s)."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"taichi-ocl {code_version()} (Taichi {_taichi_version()})")
        parser.exit()


class _Once(argparse.Action):
    """An option that may be given once (a second --resume would silently win)."""

    def __call__(self, parser, namespace, values, option_string=None):
        if getattr(namespace, self.dest, None) is not None:
            parser.error(f"{option_string} given twice ({getattr(namespace, self.dest)} and "
                         f"{values}): expected one file to continue")
        setattr(namespace, self.dest, values)


def _positive_float(text: str) -> float:
    """A number > 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number > 0") from None
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number > 0")
    return value


def _not_negative(text: str) -> float:
    """A number of minutes >= 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected minutes >= 0 (0: never)")
    return value


def _positive(text: str) -> int:
    """A whole number >= 1 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number >= 1")
    return value


class _Parser(argparse.ArgumentParser):
    """A parser whose closing text (``epilog_text``, a function) is made when its help is shown."""

    epilog_text = None

    def format_help(self) -> str:
        if self.epilog_text is not None:
            self.epilog = self.epilog_text()
        return super().format_help()


def _study_list() -> str:
    from .paper import STUDIES

    lines = ["studies:"]
    for name, study in STUDIES.items():
        doc = " ".join((study.__doc__ or "").strip().split("\n\n")[0].split()).replace("``", "")
        title = re.split(r"[.]\s+(?=[A-Z])", doc)[0].rstrip(".")  # its first sentence
        lines.append(f"  {name:7s} {title}")
    return "\n".join(lines)


def _stdout_reader_gone() -> bool:
    """Whether nobody reads standard output any more (a pipe whose reader closed it: poll says
    POLLERR); True where that cannot be asked."""
    try:
        import select

        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        events = poller.poll(0)
    except (AttributeError, ImportError, OSError, ValueError):
        return True
    return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in events)


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is when a line comes (not the one of its creation)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def _progress_lines(shown: bool) -> None:
    """The lines of ``taichi_ocl.progress`` (a line per run of validate, per task of a sweep)
    on stderr, plain, unless -q."""
    progress = logging.getLogger("taichi_ocl.progress")
    for h in [h for h in progress.handlers if isinstance(h, _StderrHandler)]:
        progress.removeHandler(h)  # (main called again in one process)
    progress.propagate = False
    progress.setLevel(logging.INFO if shown else logging.WARNING)
    note = _StderrHandler()
    note.setFormatter(logging.Formatter("%(message)s"))
    progress.addHandler(note)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="taichi-ocl", description="Pantograph-catenary dynamics: contact force, contact "
        "loss, uplift, dropper forces and strains (EN 50317 / EN 50367 quantities; EN 50318 "
        "validation). 'taichi-ocl COMMAND --help' tells more of each command.")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("--version", action=_Version, nargs=0,
                        help="show the program's version number and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p_run = sub.add_parser("run", help="run a case (default: EN 50318 reference at 250 km/h)")
    p_run.add_argument("config", nargs="?", help="run file (TOML), or the name of a bundled one "
                       "(default: en50318_250.toml); or a result file (.h5): its recorded "
                       "configuration run again and, without --set, its histories compared "
                       "with the file's")
    p_run.add_argument("-o", "--output", help="HDF5 output file (default: CONFIG-stem.h5; with "
                       "--set, CONFIG-stem_KEY=VALUE.h5, each key shortened as a sweep names "
                       "its files; a result file's rerun: RESULT-stem_rerun.h5)")
    p_run.add_argument("--backend", choices=("taichi", "reference"), help="override the solver")
    p_run.add_argument("-q", "--quiet", action="store_true",
                       help="no progress bar")
    p_run.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                       dest="settings", help="change a key for this run, in a sweep file's "
                       "syntax: train.speed_km_h=270, pantographs[0].static_force_N=120, "
                       "line.droppers.mass_kg=0.2 (repeatable; the result file records the "
                       "configuration as run)")
    p_run.add_argument("--resume", metavar="OUT.h5", action=_Once,
                       help="continue an interrupted run from the last checkpoint in its file")
    p_run.add_argument("--overwrite", action="store_true",
                       help="replace an existing output file (a finished one only once the new "
                       "run is complete)")
    p_run.set_defaults(func=_cmd_run)
    p_val = sub.add_parser("validate", help="validation against a standard (EN 50318:2002; "
                           "en50318-2018: the 2018 reference cases without and with stitch wire, whose "
                           "acceptance ranges are not known to us: a report, not a validation)",
                           description="EN 50318 validates the simulation method, with the "
                           "standard's own reference pantograph and catenary; it takes no "
                           "pantograph or run file. Once the method is validated, a pantograph "
                           "of your own is simply run: taichi-ocl run RUN.toml, its train naming "
                           "your pantograph file (compare it with the reference pantograph by "
                           "taichi-ocl compare).")
    p_val.add_argument("standard", help="en50318: the EN 50318:2002 reference case at 250 and "
                       "300 km/h against its acceptance ranges (exit status 0: all pass); "
                       "en50318-2018: the 2018 cases, a report (exit status 0: all ran)")
    p_val.add_argument("files", nargs="*", help=argparse.SUPPRESS)  # (a pantograph given to
    # it: a bare argparse error, the why in --help alone: a pantograph maker's trial)
    p_val.add_argument("-o", "--output", help="report folder (default: reports/en50318, "
                       "reports/en50318_2018)")
    p_val.add_argument("--no-sensitivity", action="store_true",
                       help="skip the sensitivity runs of the uncertain inputs")
    p_val.add_argument("--no-stitched", action="store_true",
                       help="en50318-2018: skip the cases with stitch wire")
    p_val.set_defaults(func=_cmd_validate)
    p_pap = sub.add_parser("paper", help="reproduce a study of the seed paper (PNG + JSON)",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p_pap.epilog_text = _study_list  # (imports the studies only when the help is shown)
    p_pap.add_argument("figure", nargs="?", choices=[*STUDY_NAMES, "all", "list"],
                       help="a figure or table of the seed paper (listed below), all, or list "
                       "(the list alone)")
    p_pap.add_argument("-o", "--output", default="reports/paper",
                       help="output folder (default: reports/paper)")
    p_pap.set_defaults(func=_cmd_paper)
    p_sw = sub.add_parser("sweep", help="parameter study on Dask (local cluster by default)")
    p_sw.add_argument("sweep", help="sweep file (TOML), or the name of a bundled one")
    p_sw.add_argument("-o", "--output", help="output folder (default: the file's output_dir)")
    p_sw.add_argument("-q", "--quiet", action="store_true",
                      help="no progress lines (the cluster's size, each task's end); the table "
                      "and warnings still print")
    p_sw.add_argument("--scheduler", help="address of an existing Dask scheduler")
    p_sw.add_argument("--workers", type=_positive, help="local cluster size (default: all cores)")
    p_sw.add_argument("--overwrite", action="store_true",
                      help="replace scenario files that hold runs of another configuration (an "
                      "earlier sweep's into the same folder; refused without it)")
    p_sw.add_argument("--lanes", type=_positive, help="scenarios per kernel (default: the scenarios "
                      "sharing a catenary split evenly over the workers; 1 = one at a time)")
    p_sw.set_defaults(func=_cmd_sweep)
    p_el = sub.add_parser("elasticity", help="static elasticity along a span: uplift per force, "
                          "non-uniformity (CSV + PNG)")
    p_el.add_argument("line", nargs="+", help="line file (or a run file: its line and mesh), "
                      "or a bundled name; several: each computed, and their curves overlaid")
    p_el.add_argument("--force", type=_positive_float, default=100.0,
                      help="steady upward force on the contact wire (N, default 100)")
    p_el.add_argument("--step", type=_positive_float, default=0.5,
                      help="spacing of the positions from the stretch's start (m, default 0.5); "
                      "every dropper and support is computed as well")
    p_el.add_argument("--from", dest="from_m", type=float, help="stretch start (m; default: the "
                      "central span of the first tension section)")
    p_el.add_argument("--to", dest="to_m", type=float, help="stretch end (m)")
    p_el.add_argument("--element-length", type=_positive_float,
                      help="element length (m; default: the run file's, else 0.5)")
    p_el.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                      dest="settings", help="change a line key for this computation (repeatable; "
                      "e.g. --set line.contact_wire.tension_N=25000), of every line given")
    p_el.add_argument("-o", "--output", default=".", help="folder for the CSV and PNG (default: "
                      "the current folder)")
    p_el.set_defaults(func=_cmd_elasticity)
    p_srv = sub.add_parser("server", help="a warm process that runs the commands of this "
                           "installation without their start-up (about 3 s each)",
                           description="taichi-ocl server start keeps one process with Taichi "
                           "started and the kernels it compiled: the commands "
                           f"{', '.join(SERVED)} then run in it (the same arguments, folder, "
                           "environment, terminal, exit status and files; Ctrl-C stops its run "
                           "as usual). A command runs in a process of its own when no server "
                           "serves this installation (its code, Python and environment), when "
                           "the server is busy with another, or with TAICHI_OCL_SERVER=off. A "
                           "command at a terminal that finds no server starts one once it has "
                           "ended (TAICHI_OCL_SERVER=auto: every command; manual: only server "
                           "start does); so the second command of a session is quick.")
    p_srv.add_argument("action", choices=("start", "stop", "status"),
                       help="start: a server for this installation, ready when the command "
                       "ends; stop: end every server of yours; status: what runs (exit "
                       "status 0: one serves this installation)")
    p_srv.add_argument("--idle-minutes", type=_not_negative, default=IDLE_MINUTES, metavar="MIN",
                       help=f"start: end after so long without a command (default {IDLE_MINUTES:g}; "
                       "0: never)")
    p_srv.add_argument("--warm", nargs="*", metavar="RUN.toml", help="start: run files whose "
                       "kernels to compile first (default: en50318_250.toml; none: --warm "
                       "alone)")
    p_srv.set_defaults(func=_cmd_server)
    p_doc = sub.add_parser("config-doc", help="print every configuration key with unit and meaning")
    p_doc.add_argument("--markdown", action="store_true", help="as Markdown (docs/configuration.md)")
    p_doc.set_defaults(func=_cmd_config_doc)
    p_plot = sub.add_parser("plot", help="plot a result file: contact force, uplift, spectrum (PNG)")
    p_plot.add_argument("result", help="result file (HDF5)")
    p_plot.add_argument("-o", "--output", help="folder for the PNGs (default: the file's)")
    p_plot.set_defaults(func=_cmd_plot)
    p_exp = sub.add_parser("export", help="export a result file: time series and statistics")
    p_exp.add_argument("result", help="result file (HDF5)")
    p_exp.add_argument("--csv", action="store_true", help="as CSV files (the only format; "
                       "the default)")
    p_exp.add_argument("-o", "--output", help="folder for the CSV files (default: the file's)")
    p_exp.set_defaults(func=_cmd_export)
    p_cmp = sub.add_parser("compare", help="overlay runs and tabulate their statistics")
    p_cmp.add_argument("results", nargs="+", help="result files (HDF5)")
    p_cmp.add_argument("-o", "--output", default=".", help="folder for compare.png and "
                       "compare.csv (default: the current folder)")
    p_cmp.add_argument("--stretch", type=float, nargs=2, metavar=("A", "B"),
                       help="analyse every run over this stretch, m, instead of its own (one "
                       "run may be given: its statistics over another stretch, without running "
                       "it again)")
    p_cmp.set_defaults(func=_cmd_compare)
    p_mea = sub.add_parser("measured", help="a measured contact force (CSV) filtered, its "
                           "statistics, beside a run's (EN 50317)")
    p_mea.add_argument("csv", help="measured series: position_m, contact_force_N, ... "
                       "(docs/output.md)")
    p_mea.add_argument("--against", metavar="OUT.h5", help="a result file of taichi-ocl run: "
                       "its cut-off, supply and analysed stretch apply")
    p_mea.add_argument("-o", "--output", default=".", help="folder for STEM_measured.png and "
                       ".csv (default: the current folder)")
    p_mea.add_argument("--cutoff", type=float, metavar="HZ",
                       help="low-pass cut-off (default 20 Hz; with --against the run's)")
    p_mea.add_argument("--speed", type=float, metavar="KM_H", help="speed of the measurement "
                       "(default: the file's speed_km_h column or comment, its time_s column, "
                       "the run's)")
    p_mea.add_argument("--stretch", type=float, nargs=2, metavar=("A", "B"),
                       help="stretch of the statistics, m (default: the run's analysed "
                       "stretch, else the whole series)")
    p_mea.add_argument("--pantograph", type=int, help="the run's pantograph (default 0)")
    p_mea.add_argument("--shift", type=float, default=0.0, metavar="M",
                       help="metres added to the file's positions first: a record in the line's "
                            "chainage onto the run's positions (default 0)")
    p_mea.add_argument("--supply", choices=[s.value for s in Supply],
                       help="supply system for the EN 50367 target (default AC; with "
                       "--against the run's)")
    p_mea.set_defaults(func=_cmd_measured)
    for p in (p_val, p_pap):
        p.add_argument("-q", "--quiet", action="store_true",
                       help="no progress lines (a line as each run or study starts and ends)")
    for p in sub.choices.values():  # -v after the command too (taichi-ocl run -v)
        p.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                       help="debug logging")
    if not (sys.argv[1:] if argv is None else argv):  # a bare `taichi-ocl`: what it can do
        parser.print_help()
        return 2
    args, extra = parser.parse_known_args(argv)
    if extra:  # the command's own usage, not the top level's (a newcomer's trial: export --json)
        sub.choices[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    # Taichi's banner (read when taichi is imported, so set first; hidden by the package unless
    # the user set the variable): its version is in --version, and -v shows the banner
    from . import BANNER_DEFAULTED, DEBUG_LOG_FORMAT, LOG_FORMAT

    if args.verbose and BANNER_DEFAULTED:
        os.environ["ENABLE_TAICHI_HEADER_PRINT"] = "1"
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format=DEBUG_LOG_FORMAT if args.verbose else LOG_FORMAT)
    for name in ("h5py", "matplotlib", "PIL", "fsspec", "asyncio"):  # their own debug chatter
        logging.getLogger(name).setLevel(logging.INFO)
    _progress_lines(not getattr(args, "quiet", False))
    with contextlib.suppress(AttributeError, ValueError, OSError):  # (a replaced stream)
        # a log of stdout and stderr together (`> run.log 2>&1`) in the order of its lines: a
        # file's stdout was written at the end, under the warnings recalled after it
        sys.stdout.reconfigure(line_buffering=True)
    try:
        status = args.func(args)
        sys.stdout.flush()  # a reader that went away shows here, where it is handled
        return status
    except BrokenPipeError:  # `taichi-ocl run | head`: the results are written already
        if not _stdout_reader_gone():
            raise  # another pipe's
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())  # no error at exit
        os.close(null)
        return 128 + signal.SIGPIPE
    except ConfigError as exc:
        print(f"taichi-ocl: configuration error: {exc}", file=sys.stderr)
        return 2
    except InputError as exc:
        print(f"taichi-ocl: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C outside a run (a run reports its own)
        signum = getattr(exc, "signum", signal.SIGINT)  # (a SIGTERM, in a warm server)
        print(f"taichi-ocl: interrupted by {signal.Signals(signum).name}", file=sys.stderr)
        return 128 + signum


def console() -> None:
    """The ``taichi-ocl`` command: ``main``, and once a command has done its work, a Ctrl-C
    no longer ends the process (what is left is Taichi writing its compiled kernels to the
    offline cache at exit, a fraction of a second): a finished run exits 0, not 130, and the
    cache is not cut off mid-write."""
    status = main()
    if status == 0:
        with contextlib.suppress(ValueError, OSError):  # (not the main thread)
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    _leave(status)


def _leave(status: int) -> None:
    """End the process with ``status`` once the command is done: the exit handlers (Taichi
    writing its offline cache, logging's flush, multiprocessing's clean-up) and the standard
    streams' flush, then ``os._exit``, without the interpreter's teardown of every module and
    the C++ static destructors of Taichi and LLVM behind it: 0.1-0.2 s of every command
    (measured on a whole run: 0.14-0.25 s from the last handler to the end, 0.04-0.06 s so).
    While a thread of ours still runs, or without CPython's handler list, the usual exit."""
    import atexit
    import threading

    run_handlers = getattr(atexit, "_run_exitfuncs", None)
    others = [t for t in threading.enumerate()
              if t is not threading.main_thread() and not t.daemon and t.is_alive()]
    if run_handlers is None or others:
        sys.exit(status)
    try:
        run_handlers()
        _flush_open_hdf5()
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(status)


if __name__ == "__main__":
    console()
