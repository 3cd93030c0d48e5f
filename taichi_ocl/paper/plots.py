"""The figures of the seed paper's studies, one function per study: ``figN(study)`` draws
the ``Study`` that the computing function of the same name returned.

matplotlib is imported on the first plot, not with the package (``common._pyplot``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .catenary import FIG8_WINDOW_S
from .common import MID_SPAN_START, Study, _pyplot

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _laid_out(fig: Figure) -> Figure:
    fig.tight_layout()
    return fig


def fig4(study: Study) -> Figure:
    """Seed Fig. 4: the modal solution against the alpha method and the trapezoidal rule."""
    nums, c = study.numbers, study.curves
    t_ref, exact, runs = c["t_ref"], c["exact"], c["runs"]
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    axes[0].plot(t_ref, exact, "k", lw=0.8)
    axes[0].set_title("(a) mode superposition, 650 modes (Eq. 17)")
    for ax, dt, tag in ((axes[1], 0.003, "(b) Δt = 3 ms"), (axes[2], 0.001, "(c) Δt = 1 ms")):
        t, acc = runs[(dt, -0.1)]
        ax.plot(t, acc, "b", lw=0.8, label="α = −0.1")
        t, acc = runs[(dt, 0.0)]
        ax.plot(t, acc, "r--", lw=0.6, label="trapezoidal")
        ax.set_title(tag)
        ax.legend(fontsize=8)
    for ax in axes:
        ax.set_ylabel("acceleration (m/s²)")
        ax.axvline(nums["string_arrival_s"], color="0.6", lw=0.6)
    axes[-1].set_xlabel("time (s)")
    return _laid_out(fig)


def table3(study: Study) -> Figure:
    """Seed Table 3: phase and front speeds against Eq. 16 and the group speed."""
    rows, fr = study.numbers, study.curves["frequency_Hz"]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(fr, study.curves["eq16_phase_speed"], "k", label="Eq. 16")
    ax.plot(fr, study.curves["group_speed"], "k--", label="group speed")
    for dt, mk in ((0.001, "o"), (0.003, "s")):
        sel = [r for r in rows.values() if r["dt_s"] == dt and r["alpha"] != 0]
        ax.plot([r["frequency_Hz"] for r in sel], [r["phase_speed"] for r in sel], mk,
                label=f"phase, Δt = {dt * 1e3:g} ms")
        ax.plot([r["frequency_Hz"] for r in sel], [r["front_speed"] for r in sel], mk,
                mfc="none", label=f"front, Δt = {dt * 1e3:g} ms")
    ax.set(xlabel="frequency (Hz)", ylabel="speed (m/s)", title="Table 3: wave speeds (α = −0.1)")
    ax.legend(fontsize=8)
    return _laid_out(fig)


def fig6(study: Study) -> Figure:
    """Seed Fig. 6: the moving mass's contact force for each speed, element and time step."""
    runs = study.curves["runs"]
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for ax, (speed, h), tag in zip(axes.ravel(), [(198.0, 0.5), (198.0, 1.0), (396.0, 0.5),
                                                  (396.0, 1.0)], "abcd", strict=True):
        for dt, style in ((0.001, "b-"), (0.0005, "g:"), (0.003, "r--o")):
            x, f = runs[(speed, h, dt)]
            ax.plot(x, f, style, lw=0.8, ms=2, markevery=20, label=f"Δt = {dt * 1e3:g} ms")
        ax.set(title=f"({tag}) {speed:g} km/h, element {h:g} m", xlabel="position (m)",
               ylabel="contact force (N)")
        ax.legend(fontsize=8)
    return _laid_out(fig)


def fig7(study: Study) -> Figure:
    """Seed Fig. 7: the DSA380's receptance, Eq. 19 and simulated."""
    c = study.curves
    freqs, sim0, sim60 = c["frequency_Hz"], c["simulated_cu0"], c["simulated_cu60"]
    fine = c["fine_frequency_Hz"]
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    axes[0].semilogy(fine, np.abs(c["eq19_fine"]), "k", label="Eq. 19")
    axes[0].semilogy(freqs, np.abs(sim0), "o", label="simulation")
    axes[0].set_title("(a) c_u = 0")
    axes[1].semilogy(freqs, np.abs(sim60), "o", label="simulation")
    axes[1].set_title("(b) c_u = 60 N s/m")
    for ax in axes:
        ax.set(xlabel="frequency (Hz)", ylabel="|y_u / f_c| (m/N)")
        ax.legend(fontsize=8)
    return _laid_out(fig)


def fig8(study: Study) -> Figure:
    """Seed Fig. 8: the dropper force around the passage, slack intervals shaded."""
    nums, t, f = study.numbers, study.curves["time"], study.curves["force"]
    t_pass, spans, x_drop = nums["passage_time_s"], nums["slack_intervals_s"], nums["dropper_x_m"]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    w = np.abs(t - t_pass) < FIG8_WINDOW_S
    ax.plot(t[w] - t_pass, f[w], "k", lw=0.8)
    ax.set(xlabel="time from passage (s)", ylabel="dropper force (N)",
           title=f"Fig. 8: dropper at {x_drop:g} m (next to the support), 160 km/h")
    for a, b in spans:
        ax.axvspan(a - t_pass, b - t_pass, color="r", alpha=0.15)
    return _laid_out(fig)


def fig10(study: Study) -> Figure:
    """Seed Fig. 10: the acceleration PSDs, the predicted stop bands in grey."""
    nums, spectra = study.numbers, study.curves["spectra"]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    for d, (f, p) in spectra.items():
        ax.semilogy(f, p, lw=0.9, label=f"{d:g} m from the impact")
    for a, b in nums["predicted_stop_bands_Hz"]:
        ax.axvspan(a, b, color="0.85", zorder=0)
    ax.set(xlim=(0, 50), xlabel="frequency (Hz)", ylabel="PSD ((m/s²)²/Hz)",
           title="Fig. 10: acceleration PSD; grey: stop bands of the periodic droppers")
    ax.legend(fontsize=8)
    return _laid_out(fig)


def fig11(study: Study) -> Figure:
    """Seed Fig. 11: the registration arm's uplift for both sag-to-span ratios."""
    hist = study.curves["uplift_history"]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for tag, (t, up) in hist.items():
        ax.plot(t, up * 1e3, lw=0.9, label=f"sag-to-span {tag}")
    ax.set(xlabel="time (s)", ylabel="uplift (mm)",
           title=f"Fig. 11: registration arm at {MID_SPAN_START:g} m, 160 km/h")
    ax.legend(fontsize=8)
    return _laid_out(fig)


def fig12(study: Study) -> Figure:
    """Seed Fig. 12: the strain at the registration arm, the passages marked."""
    t, eps, passages = study.curves["time"], study.curves["strain"], study.numbers["passage_times_s"]
    x_arm = MID_SPAN_START
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, eps * 1e6, "k", lw=0.7)
    for tp in passages:
        ax.axvline(tp, color="r", lw=0.5, alpha=0.5)
    ax.set(xlabel="time (s)", ylabel="strain (µε)",
           title=f"Fig. 12: six pantographs at 91 km/h, registration arm at {x_arm:g} m")
    return _laid_out(fig)


def fig13(study: Study) -> Figure:
    """Seed Fig. 13: the contact force (0-20 Hz) over 200-300 m for both uplift forces."""
    hist = study.curves["contact_force_by_position"]
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6))
    for ax, speed in zip(axes, (198.0, 278.0), strict=True):
        for force, style in ((170.0, "-"), (100.0, "--")):
            x, f = hist[(speed, force)]
            w = (x >= 200.0) & (x <= 300.0)
            ax.plot(x[w], f[w], style, lw=0.9, label=f"uplift {force:g} N")
        ax.set(xlabel="position (m)", ylabel="contact force (N), 0-20 Hz",
               title=f"Fig. 13: {speed:g} km/h")
        ax.legend(fontsize=8)
    return _laid_out(fig)


def fig14(study: Study) -> Figure:
    """Seed Fig. 14: the static stiffness along a span for each uplift force."""
    xs, curves = study.curves["x_m"], study.curves["stiffness_N_m"]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for force, style in ((170.0, "-"), (100.0, "--"), (50.0, ":")):
        ax.plot(xs - MID_SPAN_START, curves[force], style, label=f"{force:g} N")
    ax.set(xlabel="position in span (m)", ylabel="static stiffness (N/m)",
           title="Fig. 14: stiffness along a span (slackening droppers)")
    ax.legend(fontsize=8)
    return _laid_out(fig)


def fig15(study: Study) -> Figure:
    """Seed Fig. 15: the dropper force for each clamp mass and each MW impedance."""
    hist = study.curves["dropper_force_by_time"]
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, pair, title in ((axes[0], ("clamp_1.2kg", "clamp_0.2kg"), "(a) clamp mass"),
                            (axes[1], ("impedance_136.3", "impedance_85.2"),
                             "(b) MW impedance")):
        for name, style in zip(pair, ("-", "--"), strict=True):
            ax.plot(*hist[name], style, lw=0.8, label=name.replace("_", " "))
        ax.set(ylabel="dropper force (N)", title=f"Fig. 15 {title}, 220 km/h")
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("time from passage (s)")
    return _laid_out(fig)


def fig16(study: Study) -> Figure:
    """Seed Fig. 16: the strain at both points against the pantograph's distance."""
    hist = study.curves["strain_by_distance"]
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax, (name, (d, eps)) in zip(axes, hist.items(), strict=True):
        w = np.abs(d) < 25.0
        ax.plot(d[w], eps[w] * 1e6, "k", lw=0.8)
        ax.set(ylabel="strain (µε)", title=name.replace("_", " "))
    axes[-1].set_xlabel("pantograph position relative to the point (m)")
    return _laid_out(fig)
