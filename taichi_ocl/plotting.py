"""Plots of one run: contact force along the line, uplift at the supports, force spectrum.

``taichi-ocl plot OUT.h5`` writes three PNGs next to the file (or into ``-o DIR``). The panels
are functions of a ``Results`` and an axes, so the validation report and ``compare`` draw the
same pictures. matplotlib is imported only here, with the Agg backend.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

RAW_COLOUR, FILTERED_COLOUR, STAT_COLOUR = "0.6", "C0", "C3"


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def positions(results, p: int) -> np.ndarray:
    """Position of pantograph ``p`` at every time step (m)."""
    m = results.model
    return m.pantograph_positions(results.step_time)[:, p]


def support_positions(results) -> np.ndarray:
    m = results.model
    return m.stations.x[m.support_cw // 4]


def statistics_or_none(results) -> list | None:
    try:
        return results.statistics()
    except ValueError as exc:  # an incomplete run that never reached the analysed stretch
        log.warning("no statistics: %s", exc)
        return None


def pantograph_label(results, p: int) -> str:
    """'pantograph 1, trailing – NAME': its role in its train as run's table says it (its name
    in parentheses nested in the name's own: a trial)."""
    from .model import pantograph_role

    name = results.model.case.pantographs[p].name
    role = pantograph_role(results.model, p)
    return f"pantograph {p}" + (f", {role}" if role else "") + (f" – {name}" if name else "")


def contact_force_panel(ax, results, p: int, stats=None, filtered: np.ndarray | None = None,
                        band: dict | None = None) -> None:
    """Raw and filtered contact force of pantograph ``p`` against its position: the analysed
    stretch shaded, supports dotted, mean and mean ± 3σ over the stretch; ``band`` (EN 50318
    ranges, keys of ``ContactStatistics``) shades the acceptance ranges of those lines."""
    m = results.model
    x = positions(results, p)
    raw = results.step_contact_force[:, p]
    filtered = results.filtered_contact_force(nan_if_short=True)[:, p] if filtered is None \
        else filtered
    cutoff = m.case.run.analysis.filter_cutoff_Hz
    lo, hi = m.stretch
    ax.axvspan(lo, hi, color="0.93", zorder=0, label="analysed stretch")
    for i, xs in enumerate(support_positions(results)):
        ax.axvline(xs, color="0.75", lw=0.6, ls=":", zorder=1,
                   label="supports" if i == 0 else None)
    ax.plot(x, raw, color=RAW_COLOUR, lw=0.4, label="unfiltered")
    ax.plot(x, filtered, color=FILTERED_COLOUR, lw=1.1, label=f"0–{cutoff:g} Hz")
    if stats is not None:
        for value, style, label in ((stats.mean_N, "-", f"mean {stats.mean_N:.1f} N"),
                                    (stats.mean_plus_3std_N, "--",
                                     f"mean ± 3σ ({stats.mean_minus_3std_N:.1f}, "
                                     f"{stats.mean_plus_3std_N:.1f} N)"),
                                    (stats.mean_minus_3std_N, "--", None)):
            ax.hlines(value, lo, hi, color=STAT_COLOUR, ls=style, lw=1.2, zorder=3, label=label)
    if band:
        for key, alpha in (("mean_N", 0.25), ("mean_plus_3std_N", 0.15),
                           ("mean_minus_3std_N", 0.15)):
            if key in band:
                b_lo, b_hi = band[key]
                ax.fill_between([lo, hi], b_lo, b_hi, color="C2", alpha=alpha, lw=0, zorder=2,
                                label="EN 50318 ranges" if key == "mean_N" else None)
    ax.set(xlabel="position of the pantograph (m)", ylabel="contact force (N)",
           xlim=(x.min(), x.max()) if len(x) > 1 else None)
    ax.legend(fontsize=7, loc="upper right", ncol=2)


#: supports up to which every bar of the uplift figure carries its value
LABELLED_BARS = 40


def uplift_panel(ax, results, band: tuple[float, float] | None = None) -> None:
    """Largest contact-wire uplift at every support (mm), the analysed stretch shaded; the
    supports outside it (not in its statistics) pale."""
    m = results.model
    sx = support_positions(results)
    up = results._uplift()
    peak = up.max(axis=0) * 1e3 if len(up) else np.zeros(len(sx))
    spacing = float(np.median(np.diff(sx))) if len(sx) > 1 else 10.0
    ax.axvspan(*m.stretch, color="0.93", zorder=0, label="analysed stretch")
    if len(np.unique(sx)) == len(sx):
        bars = [ax.bar(sx, peak, width=0.4 * spacing, color="C0", label="largest uplift")]
        groups = [np.ones(len(sx), bool)]
    else:  # overlaps: two sections' supports at one place, side by side (they lay over each
        # other, their labels too: a newcomer's trial), the sections alternating in colour
        from .model import support_sections

        sec = support_sections(m)
        bars, groups = [], []
        for parity in (0, 1):
            on = sec % 2 == parity
            groups.append(on)
            names = sorted({int(k) for k in sec[on]})
            shown = ", ".join(map(str, names[:4])) + (", ..." if len(names) > 4 else "")
            bars.append(ax.bar(sx[on] + (parity - 0.5) * 0.2 * spacing, peak[on],
                               width=0.2 * spacing, color=f"C{parity}",
                               label=f"largest uplift, section{'s' * (len(names) > 1)} {shown}"))
    counted = (sx >= m.stretch[0]) & (sx <= m.stretch[1])  # as the statistics count them
    for b, on in zip(bars, groups, strict=True):
        for patch, inside in zip(b.patches, counted[on], strict=True):
            if not inside:  # a bar beside the shaded stretch's edge counted or not: said by its
                patch.set_alpha(0.35)  # shade (it straddled the edge either way)
    if len(sx) <= LABELLED_BARS:
        for b in bars:
            ax.bar_label(b, fmt="%.1f", fontsize=6 if len(bars) > 1 else 7)
    elif np.isfinite(peak).any():  # (the labels of a long line's bars ran into each other)
        inside = counted & np.isfinite(peak)
        where = "in the analysed stretch" if inside.any() else "on the line"
        pick = np.where(inside if inside.any() else np.isfinite(peak), peak, -np.inf)
        k = int(np.argmax(pick))
        ha = "left" if sx[k] < 0.25 * m.length else "right" if sx[k] > 0.75 * m.length \
            else "center"
        ax.annotate(f"largest {where}: {peak[k]:.1f} mm at {sx[k]:g} m", (sx[k], peak[k]),
                    xytext=(0, 3), textcoords="offset points", ha=ha, fontsize=7)
    ax.set_xlim(0.0, m.length)
    top = max([float(np.nanmax(peak)) if len(peak) else 0.0] + list(band or []))
    if top > 0:
        ax.set_ylim(0.0, 1.4 * top)  # room for the legend above the bars
    if band is not None:
        ax.axhspan(*band, color="C2", alpha=0.2, label="EN 50318 range")
    ax.set(xlabel="support position (m)", ylabel="largest uplift (mm)",
           title="uplift of the contact wire at the supports")
    # the bars' keys in full colour (a bar's key takes its first bar's shade), and the pale one
    from matplotlib.patches import Patch

    handles, labels = ax.get_legend_handles_labels()
    handles = [Patch(color=h.patches[0].get_facecolor()[:3]) if h in bars else h
               for h in handles]
    if not counted.all():
        handles.append(Patch(color="C0", alpha=0.35))
        labels.append("outside the stretch: not in its statistics")
    ax.legend(handles, labels, fontsize=7, loc="upper right")


def passing_frequencies(results) -> tuple[float, float]:
    """Span-passing and dropper-passing frequencies of the first train (Hz)."""
    m = results.model
    v = float(m.panto_speed[0]) if m.n_pantographs else m.speed
    sx = support_positions(results)
    span = float(np.median(np.diff(sx))) if len(sx) > 1 else m.case.line.sections[0].span_length_m
    dx = np.diff(np.sort(m.stations.x[m.stations.dropper])) if m.n_droppers > 1 else np.array([])
    dx = dx[dx < 0.9 * span]  # spacing inside a span, not across a support
    dropper = float(np.median(dx)) if len(dx) else float("nan")
    return v / span, v / dropper


def spectrum_panel(ax, results) -> None:
    """Amplitude spectrum of each pantograph's contact force while it runs between the first
    and the last support (the end spans left out), with the span-passing frequency and its
    harmonics and the dropper-passing frequency marked."""
    m = results.model
    fs = 1.0 / m.hht.dt
    sx = support_positions(results)
    lo, hi = (sx[0], sx[-1]) if len(sx) > 1 else m.stretch
    peak = 0.0
    for p in range(m.n_pantographs):
        x = positions(results, p)
        f = results.step_contact_force[(x >= lo) & (x <= hi), p]
        if len(f) < 16:
            continue
        window = np.hanning(len(f))
        amp = 2.0 * np.abs(np.fft.rfft((f - f.mean()) * window)) / window.sum()
        freq = np.fft.rfftfreq(len(f), 1.0 / fs)
        ax.semilogy(freq[1:], amp[1:], lw=0.9, label=pantograph_label(results, p))
        peak = max(peak, float(amp[1:].max()))
    f_span, f_drop = passing_frequencies(results)
    cutoff = m.case.run.analysis.filter_cutoff_Hz
    top = min(fs / 2, max(1.5 * cutoff, 1.3 * f_drop if np.isfinite(f_drop) else 0.0))
    for k in range(1, int(cutoff / f_span) + 1):
        ax.axvline(k * f_span, color="0.45", lw=1.0 if k == 1 else 0.4, ls="--", zorder=0,
                   label=f"span passing {f_span:.2f} Hz and its harmonics" if k == 1 else None)
    if np.isfinite(f_drop):
        ax.axvline(f_drop, color="C3", lw=1.4, label=f"dropper passing {f_drop:.2f} Hz")
    # (in grey and red: the span passing's orange was pantograph 1's trace's, a trial)
    ax.axvline(cutoff, color="k", lw=0.8, ls=":", label=f"filter cut-off {cutoff:g} Hz")
    ax.set(xlim=(0, top), xlabel="frequency (Hz)", ylabel="amplitude (N)",
           title=f"contact-force spectrum (unfiltered), {lo:g}–{hi:g} m")
    if peak > 0:
        ax.set_ylim(peak * 1e-3, peak * 3)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.9)


def title(results) -> str:
    """The run's name, or its file and speed; what a sweep's scenario or ``--set`` changed
    (the case's source says it: a scenario's figures carried the base case's name alone, its
    '150 m apart' for a scenario 100 m apart, a trial); an incomplete run says so."""
    m = results.model
    if m.case.run.name:
        source = str(m.case.source)
        cut = source.find(" [")
        name = m.case.run.name + (source[cut:] if cut >= 0 else "")
    else:
        speeds = "/".join(f"{t.speed_km_h:g}" for t in m.case.run.all_trains())
        name = f"{m.case.source}, {speeds} km/h"
    return name if results.complete else f"{name} (incomplete: {results.message})"


def plot_run(results, out_dir: str | Path, stem: str) -> list[Path]:
    """Write ``{stem}_contact_force.png``, ``{stem}_uplift.png``, ``{stem}_spectrum.png``."""
    plt = pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    m = results.model
    stats = statistics_or_none(results)
    filtered = results.filtered_contact_force(nan_if_short=True)
    paths = []
    n = m.n_pantographs
    fig, axes = plt.subplots(n, 1, figsize=(11, 3.4 * n), squeeze=False)
    for p, ax in enumerate(axes[:, 0]):
        contact_force_panel(ax, results, p, stats[p] if stats else None, filtered[:, p])
        ax.set_title(_fit(f"{pantograph_label(results, p)}: {title(results)}"), fontsize=10)
    if n > 1:  # the panels on the same axes, to be compared at a glance (each had its own: a
        for get, put in ((lambda a: a.get_xlim(), lambda a, v: a.set_xlim(v)),  # trial)
                         (lambda a: a.get_ylim(), lambda a, v: a.set_ylim(v))):
            limits = [get(ax) for ax in axes[:, 0]]
            common = (min(v[0] for v in limits), max(v[1] for v in limits))
            for ax in axes[:, 0]:
                put(ax, common)
    fig.tight_layout()
    paths.append(_save(fig, out_dir / f"{stem}_contact_force.png"))
    fig, ax = plt.subplots(figsize=(11, 3.6))
    uplift_panel(ax, results)
    ax.set_title(_fit(f"uplift of the contact wire at the supports: {title(results)}"),
                 fontsize=10)
    fig.tight_layout()
    paths.append(_save(fig, out_dir / f"{stem}_uplift.png"))
    fig, ax = plt.subplots(figsize=(11, 3.8))
    spectrum_panel(ax, results)
    ax.set_title(_fit(f"{ax.get_title()}: {title(results)}"), fontsize=10)
    fig.tight_layout()
    paths.append(_save(fig, out_dir / f"{stem}_spectrum.png"))
    return paths


def _fit(text: str, width: int = 110) -> str:
    """A title on lines of at most ``width`` characters (an 11-inch figure at 10 points: a long
    pantograph and run name was cut off at the figure's edge)."""
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return path


def plot_file(path: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """The plots of a result file (``taichi-ocl plot``)."""
    from .result_file import read_results

    path = Path(path)
    return plot_run(read_results(path, "plot"), out_dir or path.parent, path.stem)
