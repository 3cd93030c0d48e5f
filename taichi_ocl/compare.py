"""Several runs side by side: their contact forces overlaid, their statistics tabulated.

``taichi-ocl compare A.h5 B.h5 ...`` prints the table and writes ``compare.png`` (and
``compare.csv``) into ``-o DIR`` (default: the working directory).
"""

from __future__ import annotations

import contextlib
import csv
import logging
import re
from pathlib import Path

from .output import is_sweep_summary
from .plotting import positions, pyplot, statistics_or_none, support_positions, title

#: (attribute of ContactStatistics, label, unit)
QUANTITIES = (("mean_N", "mean", "N"), ("std_N", "std", "N"), ("mean_plus_3std_N", "mean+3σ", "N"),
              ("mean_minus_3std_N", "mean-3σ", "N"), ("max_N", "max", "N"), ("min_N", "min", "N"),
              ("contact_loss_percent", "contact loss", "%"),
              ("max_uplift_at_supports_mm", "max uplift at supports", "mm"),
              ("target_mean_N", "EN 50367 target mean", "N"))
log = logging.getLogger(__name__)


def _label(path: Path, results) -> str:
    return f"{path.stem} ({title(results)})"


def _uplift_place(results, p: int, fmt: str) -> str:
    """Where pantograph p's largest uplift at a support of the stretch was (m), or '-'."""
    try:
        peak = results.uplift_peak(pantograph=p)
    except (AttributeError, KeyError, ValueError):  # (a run without sampled supports)
        peak = None
    if peak is None:
        return "-"
    return repr(peak["x_m"]) if fmt == "r" else f"{peak['x_m']:.0f}"


def statistics_table(paths: list[Path], runs: list, fmt: str = ".1f", stats: list | None = None
                     ) -> tuple[list[str], list[list[str]]]:
    """Header and rows: one row per quantity and pantograph, one column per run; the values
    as ``fmt`` says (the terminal's table to 0.1, the CSV file's in full: ``repr``).
    ``stats``: the runs' statistics if computed already (each run's warnings said once)."""
    if stats is None:
        stats = [statistics_or_none(r) or [] for r in runs]
    header = ["quantity", "unit"] + [p.stem + ("" if r.complete else " (incomplete)")
                                     for p, r in zip(paths, runs, strict=True)]
    rows = case_rows(runs, full=fmt == "r")  # what each run is (a table of figures alone mixed a 6-span line
    n_panto = max((len(s) for s in stats), default=0)  # with a 10 km one: a newcomer's trial)
    for p in range(n_panto):
        for key, label, unit in QUANTITIES:
            cells = [(repr(float(getattr(s[p], key))) if fmt == "r" else
                      f"{getattr(s[p], key):{fmt}}") if p < len(s) else "-" for s in stats]
            if fmt == "r":  # the CSV file in ASCII (a σ in a header trips spreadsheets)
                label = label.replace("σ", "std")
            rows.append([f"p{p} {label}" if n_panto > 1 else label, unit, *cells])
            if key == "max_uplift_at_supports_mm":  # where (at which support it was: unsaid,
                cells = [_uplift_place(r, p, fmt) if p < len(s) else "-"  # a designer's trial)
                         for r, s in zip(runs, stats, strict=True)]
                label = "max uplift: support at"
                rows.append([f"p{p} {label}" if n_panto > 1 else label, "m", *cells])
        if any(p < len(s) and s[p].covered_percent < 100.0 for s in stats):  # (a stopped run)
            cells = [(repr(s[p].covered_percent) if fmt == "r" else f"{s[p].covered_percent:.1f}")
                     if p < len(s) else "-" for s in stats]
            label = "stretch covered"
            rows.append([f"p{p} {label}" if n_panto > 1 else label, "%", *cells])
    return header, rows


def case_rows(runs: list, full: bool = False) -> list[list[str]]:
    """The rows that say what each run is: its speed, analysed stretch and every pantograph's
    static force (the figures below them depend on all three), and the keys they differ in
    (``difference_rows``)."""
    from .model import pantograph_role

    def speeds(r) -> str:
        return "/".join(f"{t.speed_km_h:g}" for t in r.model.case.run.all_trains())

    rows = [["speed", "km/h", *(speeds(r) for r in runs)],
            ["analysed stretch", "m", *(f"{r.model.stretch[0]:g}-{r.model.stretch[1]:g}"
                                       for r in runs)]]
    n_panto = max(r.model.n_pantographs for r in runs)
    named = set()
    for p in range(n_panto):
        names = [r.model.case.pantographs[p].name or "(unnamed)" if p < r.model.n_pantographs
                 else "-" for r in runs]  # (the columns are the files' stems: the pantographs
        if len(set(names)) > 1:  # compared were named in the figure's legend alone, a trial)
            rows.append([f"p{p} pantograph" if n_panto > 1 else "pantograph", "",
                         *(n if full or len(n) <= 24 else n[:21] + "..." for n in names)])
            named.add(f"pantographs[{p}]")
        rows.append([f"p{p} static force" if n_panto > 1 else "static force", "N",
                     *(f"{r.model.case.pantographs[p].static_force_N:g}"
                       if p < r.model.n_pantographs else "-" for r in runs)])
        # its dampers (an undamped pantograph explains much of a run's spread, and the runs
        # of one pantograph differ in no key that would say so: a trial)
        rows.append([f"p{p} dampers" if n_panto > 1 else "dampers", "N s/m",
                     *(_dampers(r.model.case.pantographs[p]) if p < r.model.n_pantographs
                       else "-" for r in runs)])
        roles = [pantograph_role(r.model, p) if p < r.model.n_pantographs else "-" for r in runs]
        if any(role not in ("", "-") for role in roles):  # (p0, p1 alone: which leads? a trial)
            rows.append([f"p{p} in its train", "", *(role or "alone" for role in roles)])
    # a pantograph one run has not is named above already: not again as 'pantographs[1]' (its
    # row of the differences, the same names: a trial)
    return rows + [r for r in difference_rows(runs, full) if r[0] not in named]


def _dampers(pantograph) -> str:
    """A pantograph's dampers for ``case_rows``: each level's, head first, and the roof
    damper's moving down where it differs; "none" for a pantograph without any."""
    values = list(pantograph.dampings_N_s_m)
    down = pantograph.roof_damping_down_N_s_m
    if not any(values) and not down:
        return "none"
    text = "/".join(f"{c:g}" for c in values)
    if down is not None and down != values[-1]:
        text += f" (roof down {down:g})"
    return text


#: keys the rows above show already, or that name rather than define a run
_SHOWN = re.compile(r"^(run\.name|run\.trains?(\[\d+\])?\.speed_km_h|run\.analysis\.stretch_(start|end)_m"
                    r"|pantographs\[\d+\]\.static_force_N"
                    r"|run\.trains?(\[\d+\])?\.pantographs\[\d+\]\."
                    r"static_force_N|line\.name|pantographs\[\d+\]\.name|source|run\.line"
                    r"|run\.trains?(\[\d+\])?\.pantographs\[\d+\]\.model"
                    r"|.*\bprovenance\b.*)$")  # (files: their
#: contents are the line.* and pantographs[i].* keys)
#: a key of one pantograph: of its file, or of its placement in a train
_PANTOGRAPH_KEY = re.compile(r"^(?:run\.trains?(?:\[\d+\])?\.)?pantographs\[(\d+)\]\.")
MAX_DIFFERENCES = 12  #: configuration keys shown one by one where the runs differ


def _flat(tree, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    items = tree.items() if isinstance(tree, dict) else enumerate(tree)
    for k, v in items:
        key = f"{prefix}[{k}]" if isinstance(k, int) else f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, (list, tuple)) and v and all(isinstance(x, (int, float, str))
                                                      for x in v):
            out[key] = tuple(v)  # (a list of numbers: one value)
        elif isinstance(v, (dict, list, tuple)) and v:
            out.update(_flat(v, key))
        else:
            out[key] = v
    return out


def _text(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def difference_rows(runs: list, full: bool = False) -> list[list[str]]:
    """A row for each configuration key whose value differs between the runs (the figures
    below differ for it; a run with a contact stiffness of 4000 against 50 000 N/m was told
    from the other by nothing in the table: a newcomer's trial): on the terminal at most
    ``MAX_DIFFERENCES``, each value to 24 characters; ``full`` (the CSV file) all of them, in
    full. A list a run leaves empty is 'none'; one it gives is in the rows of its items."""
    if len(runs) < 2:
        return []
    keys, flats = _differing_keys(runs)

    def cell(flat: dict, key: str) -> str:
        v = flat.get(key)
        if key not in flat and any(k.startswith((f"{key}[", f"{key}.")) for k in flat):
            text = "(below)"  # (a list of points: '-' read as none given, a newcomer's trial)
        elif v is None and key in flat:  # (left out: its default, which '-' read as 0, a
            text = "(default)"  # roof damper down the same as up: a trial)
        else:
            text = "-" if v is None else "none" if v in ([], (), {}) else \
                ", ".join(_text(x) for x in v) if isinstance(v, tuple) else _text(v)
        return text if full or len(text) <= 24 else text[:21] + "..."

    from .sweep import column_unit

    def unit(key: str) -> str:
        u = column_unit(re.sub(r"\[\d+\]$", "", key.split(".")[-1]))  # (an item's: its list's)
        return "" if u == "1" else u

    shown = keys if full else keys[:MAX_DIFFERENCES]
    rows = [[key.removeprefix("run."), unit(key), *(cell(f, key) for f in flats)]
            for key in shown]
    if len(keys) > len(shown):  # (their names follow the table: ``more_keys``)
        rows.append([f"and {len(keys) - len(shown)} more keys that differ (named under the "
                     "table)", "",
                     *("" for _ in runs)])
    return rows


def more_keys(runs: list) -> list[str]:
    """The keys the runs differ in beyond the terminal table's ``MAX_DIFFERENCES`` ("and 1 more
    keys that differ" left it to be found: a trial)."""
    return [k.removeprefix("run.") for k in _differing_keys(runs)[0][MAX_DIFFERENCES:]] \
        if len(runs) > 1 else []


def _differing_keys(runs: list) -> tuple[list[str], list[dict]]:
    """The keys the runs differ in, in the table's order, and each run's flat configuration."""
    flats = [_flat(r.model.case.to_dict()) for r in runs]
    keys = [k for k in dict.fromkeys(k for f in flats for k in f)
            if not _SHOWN.match(k) and len({repr(f.get(k)) for f in flats}) > 1]
    # a pantograph that one run has and another has not: one row, not a row for each of its
    # keys (a one-pantograph run against a two-pantograph run listed pantograph 1's masses,
    # stiffnesses... as differences: a trial)
    counts = [len(r.model.case.pantographs) for r in runs]
    absent = {}
    for k in keys:
        m = _PANTOGRAPH_KEY.match(k)
        if m and int(m.group(1)) >= min(counts):
            i = int(m.group(1))  # (folded only where the runs that have it agree: with three
            having = {repr(f.get(k)) for f, n in zip(flats, counts, strict=True) if i < n}
            if len(having) == 1:  # runs a mass of pantograph 1 that two differ in vanished)
                absent.setdefault(i, []).append(k)
    gone = {k for ks in absent.values() for k in ks}
    for i in sorted(absent):
        for f, r in zip(flats, runs, strict=True):
            if i < len(r.model.case.pantographs):  # (a run without it: '-')
                f[f"pantographs[{i}]"] = r.model.case.pantographs[i].name or "(unnamed)"
    keys = _items_after_their_list([f"pantographs[{i}]" for i in sorted(absent)]
                                   + [k for k in keys if k not in gone])
    # what is recorded after what is simulated (two pantographs' masses and springs came after
    # a list of output points, beyond the terminal's 12 rows: a trial)
    return sorted(keys, key=lambda k: k.startswith("run.output.")), flats


def _items_after_their_list(keys: list[str]) -> list[str]:
    """The keys, each list's items right after the list's own row (a run that leaves it empty:
    'none'; one that gives it: '(below)'): its items came before it, or after other keys (the
    first run's keys come first), and '(below)' pointed at nothing (a trial)."""
    def owner(k: str) -> str | None:
        return next((o for o in keys if o != k and k.startswith((f"{o}[", f"{o}."))), None)

    items: dict[str, list[str]] = {}
    for k in keys:
        o = owner(k)
        if o is not None:
            items.setdefault(o, []).append(k)
    placed = {k for ks in items.values() for k in ks}
    out = []
    for k in keys:
        if k not in placed:
            out += [k, *items.get(k, [])]
    return out


def format_table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(str(row[i])) for row in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) if i < 2 else str(c).rjust(w)
                       for i, (c, w) in enumerate(zip(row, widths, strict=True)))
             for row in [header, *rows]]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)


#: a run's line style: one run's curve under another's identical one is still seen
_STYLES = ("-", "--", ":", "-.")


def _legend_in_room(ax) -> None:
    """The legend in room made for it above the data (it hid the last supports' uplift; set
    above the axes it lay over the panels' titles: newcomers' trials)."""
    import textwrap

    handles, labels = ax.get_legend_handles_labels()
    if handles:
        # long labels (a scenario's, a path's) in one column, wrapped: in two they ran off the
        # figure's left edge (a trial)
        labels = [textwrap.fill(text, 90) for text in labels]
        ncol = 2 if max(len(text) for text in labels) <= 60 else 1
        lines = [text.count("\n") + 1 for text in labels]
        rows = max(-(-sum(lines) // 2), max(lines)) if ncol == 2 else sum(lines)
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + (hi - lo) * (0.12 + 0.09 * rows))
        ax.legend(handles, labels, fontsize=7, loc="upper right", ncol=ncol, framealpha=0.85)


@contextlib.contextmanager
def _said_once(logger: str):
    """Within the block, a message the logger gave already is not given again."""
    seen: set[str] = set()

    class Once(logging.Filter):
        def filter(self, record: logging.LogRecord) -> bool:
            text = record.getMessage()
            fresh = text not in seen
            seen.add(text)
            return fresh

    once = Once()
    logging.getLogger(logger).addFilter(once)
    try:
        yield
    finally:
        logging.getLogger(logger).removeFilter(once)


def _analysed_over(results, stretch: tuple[float, float]) -> None:
    """The run's results analysed over ``stretch`` (m) instead of its own stretch, in the table,
    the shading and the statistics alike (a stretch refused as ``Results.statistics`` refuses
    it, InputError)."""
    import copy

    from .driver import _checked_stretch
    from .output import InputError

    m = results.model
    try:
        lo_hi = _checked_stretch(stretch, m, m.pantograph_positions(results.step_time))
    except ValueError as exc:
        raise InputError(f"--stretch: {str(exc).removeprefix('stretch = ')}") from None
    m = copy.copy(m)
    object.__setattr__(m, "stretch", lo_hi)  # (a shallow copy of the frozen model)
    results.model = m


def compare_runs(paths: list[str | Path], out_dir: str | Path = ".",
                 stretch: tuple[float, float] | None = None) -> tuple[str, list[Path]]:
    """Overlay the runs and tabulate their statistics; returns (table text, files written).
    ``stretch`` (from, to in m): every run analysed over it instead of its own analysed
    stretch (a finished run analysed again, without running it again)."""
    from .output import InputError
    from .result_file import NoSteps, read_results

    if isinstance(paths, (str, Path)):  # (one path: its letters compared, 'l given more than
        paths = [paths]  # once': a researcher's trial)
    if not isinstance(paths, (list, tuple)):  # (a Results object: "not iterable", an audit)
        raise InputError(f"paths: a {type(paths).__name__} object; expected a list of result "
                         "files' paths (compare reads the files)")
    for p in paths:
        if not isinstance(p, (str, Path)):
            raise InputError(f"paths: a {type(p).__name__} object; expected result files' paths "
                             "(compare reads the files: a Results object's is the output its "
                             "simulate wrote)")
    paths = [Path(p) for p in paths]
    once: dict[Path, Path] = {}
    for p in paths:
        once.setdefault(p.resolve(), p)
    if len(once) < len(paths):  # (two columns of one name, without a word: a newcomer's trial)
        twice = [str(p) for k, p in once.items() if sum(q.resolve() == k for q in paths) > 1]
        log.warning("%s given more than once: compared once", ", ".join(twice))
        paths = list(once.values())
    summaries = [p for p in paths if is_sweep_summary(p)]
    if summaries and len(summaries) < len(paths):  # DIR/*.h5 of a sweep: its runs, said so
        given = {p.resolve() for p in paths}
        others = [q.resolve() for sm in summaries for q in sm.parent.glob("*.h5")
                  if q.resolve() != sm.resolve()]  # (its scenarios' files, all given: a glob)
        globbed = bool(others) and all(q in given for q in others)
        (log.info if globbed else log.warning)(  # (named by itself, it went missing from the
            "left out %s: a sweep's summary (one row per scenario), not a run's result; compare "
            "its scenarios' files (in its folder)", ", ".join(map(str, summaries)))  # table in
        # silence, said at -v only: a researcher's trial)
        paths = [p for p in paths if p not in summaries]
    runs, kept = [], []
    for p in paths:  # a run stopped before its first step is left out, said so
        try:
            runs.append(read_results(p, "compare"))
            kept.append(p)
        except NoSteps as exc:
            if len(paths) == 1:
                raise
            log.warning("left out %s", exc)
    if not runs:
        raise InputError(f"nothing to compare: none of {', '.join(map(str, paths))} holds a "
                         "time step")
    paths = kept
    if stretch is not None:  # (a warning of the stretch, alike for every run, said once: a
        with _said_once("taichi_ocl.driver"):  # km stretch was warned of twice, a trial)
            for r in runs:
                _analysed_over(r, stretch)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stats = [statistics_or_none(r) or [] for r in runs]  # (once: a warning of each said once)
    header, rows = statistics_table(paths, runs, stats=stats)
    with open(out_dir / "compare.csv", "w", newline="") as fh:  # in full, as export writes
        csv.writer(fh).writerows([header, *statistics_table(paths, runs, "r", stats)[1]])

    plt = pyplot()
    n_panto = max(r.model.n_pantographs for r in runs)
    fig, axes = plt.subplots(n_panto + 1, 1, figsize=(11, 3.2 * (n_panto + 1)), squeeze=False)
    same = len({r.model.stretch for r in runs}) == 1  # (one shade, else one a run, keyed:
    for p in range(n_panto):  # overlapping shades without a key puzzled a newcomer)
        ax = axes[p, 0]
        if same:
            lo, hi = runs[0].model.stretch
            ax.axvspan(lo, hi, color="0.93", zorder=0, label=f"analysed stretch {lo:g}-{hi:g} m")
        for i, (path, r) in enumerate(zip(paths, runs, strict=True)):
            if p >= r.model.n_pantographs:
                continue
            ax.plot(positions(r, p), r.filtered_contact_force(nan_if_short=True)[:, p], lw=0.9,
                    color=f"C{i}", ls=_STYLES[i % len(_STYLES)], label=_label(path, r))
            if not same:
                lo, hi = r.model.stretch
                ax.axvspan(lo, hi, color=f"C{i}", alpha=0.09, zorder=0,
                           label=f"{path.stem}: analysed stretch {lo:g}-{hi:g} m")
        targets = {}  # EN 50367's target mean at each run's speed (the table had it, the
        for i, st in enumerate(stats):  # figure not: a pantograph maker's trial)
            if p < len(st) and st[p] is not None:
                targets.setdefault(round(st[p].target_mean_N, 6), i)
        for aim, i in targets.items():
            ax.axhline(aim, color=f"C{i}" if len(targets) > 1 else "k", ls=":", lw=1.2,
                       label=f"EN 50367 target {aim:.4g} N"
                       + (f" ({paths[i].stem})" if len(targets) > 1 else ""))
        cutoff = runs[0].model.case.run.analysis.filter_cutoff_Hz
        ax.set(xlabel="position of the pantograph (m)",
               ylabel=f"contact force 0–{cutoff:g} Hz (N)", title=f"pantograph {p}")
        _legend_in_room(ax)
    ax = axes[n_panto, 0]
    if same:  # the stretch the table's uplift is of (the run's uplift figure shaded it, this
        lo, hi = runs[0].model.stretch  # one not: a designer's trial)
        ax.axvspan(lo, hi, color="0.93", zorder=0, label=f"analysed stretch {lo:g}-{hi:g} m")
    for i, (path, r) in enumerate(zip(paths, runs, strict=True)):
        sx = support_positions(r)  # at the supports themselves (bars side by side stood
        up = r._uplift()  # metres off them, a newcomer's trial)
        if len(sx) and len(up):
            # the supports a pantograph of the run reached: a stopped run's others were drawn
            # at 0 mm, a row of them to the line's end (a newcomer's trial)
            reach = max(float(positions(r, q)[-1]) for q in range(r.model.n_pantographs))
            seen = sx <= reach + 1e-6
            top = up.max(axis=0)[seen] * 1e3
            ax.vlines(sx[seen], 0.0, top, color=f"C{i}", lw=1.0, alpha=0.6)
            ax.plot(sx[seen], top, "os^vDx"[i % 6], color=f"C{i}", ms=5, ls="none",
                    label=_label(path, r))
    ax.set(xlabel="support position (m)", ylabel="largest uplift (mm)",
           title="uplift at the supports")
    _legend_in_room(ax)
    fig.tight_layout()
    png = out_dir / "compare.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    table = format_table(header, rows)
    more = more_keys(runs)
    if more:  # (in the table, the list made its first column 110 characters wide: a trial)
        import textwrap

        table += "\n" + textwrap.fill(f"and {len(more)} more keys that differ: "
                                       f"{', '.join(more)} (all in compare.csv)", width=100)
    return table, [out_dir / "compare.csv", png]
