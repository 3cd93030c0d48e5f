"""The seed paper's studies (Cho 2008), each reproduced by one function.

``taichi-ocl paper FIGURE`` (or ``all``) writes ``reports/paper/<figure>.png`` and
``<figure>.json`` (the numbers behind the plot). Each study function returns that dict of
numbers, so the tests check the same computation the report shows.

The seed does not publish its Korean tilting pantograph: the studies on the Honam line use
the DSA380 3-mass pantograph (docs/provenance.md) instead, so forces and displacements are
compared by trend and feature (peak positions, slack intervals, orderings), not by value.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .analysis import lowpass
from .config import BUNDLED, Case, build_case, load_case
from .elements import group_speed, wave_speed
from .pantograph import receptance_eq19
from .variants import with_values

log = logging.getLogger(__name__)

# seed Fig. 3a: the pre-tensioned beam
L1, L2, L3 = 95.0, 40.0, 265.0
BEAM_T, BEAM_RHO, BEAM_EI = 12000.0, 0.987, 130.0
NO_DAMPING = {"model": "rayleigh", "mass_coefficient": 0.0, "stiffness_coefficient": 0.0}
DSA380 = (7.12, 6.0, 5.8, 9430.0, 14100.0, 0.1, 70.0)  # m_u, m_m, m_l, k_u, k_m, k_l, c_l


def _simulate(case: Case):
    from .driver import simulate

    return simulate(case)


def beam_line(length: float, damping: dict | None = None, **wire) -> dict:
    """A single pinned-pinned tensioned beam with the seed's contact-wire data."""
    cw = {"tension_N": BEAM_T, "linear_density_kg_m": BEAM_RHO,
          "bending_stiffness_N_m2": BEAM_EI, "damping": damping or NO_DAMPING}
    cw.update(wire)
    return {"n_spans": 1, "span_length_m": length, "contact_wire": cw}


# ----------------------------------------------------------------------------- Fig. 4


def modal_acceleration(t: np.ndarray, x: float, load: float = 100.0,
                       n_modes: int = 650) -> np.ndarray:
    """Seed Eq. 17: mode superposition for a step load at L1 on the Fig. 3a beam."""
    length = L1 + L2 + L3
    j = np.arange(1, n_modes + 1)
    k = j * np.pi / length
    amp = 2.0 * load / length / (BEAM_EI * k**4 + BEAM_T * k**2)
    w = k * np.sqrt(BEAM_T / BEAM_RHO + k**2 * BEAM_EI / BEAM_RHO)
    return (amp * w**2 * np.sin(k * L1) * np.sin(k * x)) @ np.cos(np.outer(w, t))


def step_load_run(dt: float, alpha: float, load: float = 100.0, duration: float = 0.7):
    """Fig. 3a: a step load at L1, acceleration at L1 + L2 (time, acceleration)."""
    run = {"duration_s": duration, "solver": {"time_step_s": dt, "hht_alpha": alpha},
           "loads": [{"target": "contact", "x_m": L1, "amplitude_N": load, "kind": "step"}],
           "output": {"every_step": True, "points": [{"wire": "contact", "x_m": L1 + L2}]}}
    r = _simulate(build_case(run, beam_line(L1 + L2 + L3), source=_source("step-loaded beam (Fig. 4)")))
    return r.samples["time"], r.samples["point_acceleration"][:, 0]


def onset(t: np.ndarray, a: np.ndarray, threshold: float) -> float:
    """First time |a| exceeds the threshold."""
    return float(t[np.argmax(np.abs(a) > threshold)])


def fig4(out: Path | None = None) -> dict:
    """Step-loaded beam: modal solution against the alpha method and the trapezoidal rule."""
    runs = {(dt, a): step_load_run(dt, a) for dt in (0.003, 0.001) for a in (-0.1, 0.0)}
    t_ref = np.arange(0.0, 0.7, 0.0005)
    exact = modal_acceleration(t_ref, L1 + L2)
    thr = 0.05 * np.abs(exact).max()
    nums = {"string_arrival_s": L2 / np.sqrt(BEAM_T / BEAM_RHO),
            "modal_onset_s": onset(t_ref, exact, thr)}
    for (dt, a), (t, acc) in runs.items():
        key = f"dt{dt * 1e3:g}ms_{'alpha' if a else 'trapezoidal'}"
        ex = modal_acceleration(t, L1 + L2)
        fs = 1.0 / dt
        err = np.sqrt(np.mean((lowpass(acc, fs, 20.0) - lowpass(ex, fs, 20.0)) ** 2)
                      / np.mean(lowpass(ex, fs, 20.0) ** 2))
        nums[key] = {"onset_s": onset(t, acc, thr), "rms_error_0_20Hz": float(err)}
    if out is not None:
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
        _save(fig, out, "fig4")
    return nums


# ----------------------------------------------------------------------------- Table 3


def wave_train(frequency: float, dt: float, alpha: float = -0.1):
    """Sinusoidal force at 100 m on a 400 m beam; displacement at 100 m and 130-150 m."""
    xs = np.concatenate([[100.0], np.arange(130.0, 150.01, 0.5)])
    run = {"duration_s": 1.4, "solver": {"time_step_s": dt, "hht_alpha": alpha},
           "loads": [{"target": "contact", "x_m": 100.0, "amplitude_N": 10.0,
                      "kind": "sine", "frequency_Hz": frequency}],
           "output": {"every_step": True, "points": [{"wire": "contact", "x_m": x} for x in xs]}}
    r = _simulate(build_case(run, beam_line(400.0), source=_source("wave train (Table 3)")))
    return r.samples["time"], xs, r.samples["point_displacement"]


def phase_speed(t, xs, y, frequency: float) -> float:
    """Phase speed fitted from the steady wave train 30-50 m from the source (m/s)."""
    window = (t > 0.9) & (t < 1.4)  # after the front, before any reflection
    w = 2 * np.pi * frequency
    # the abrupt start leaves a constant offset on a string: fit it too
    basis = np.column_stack([np.cos(w * t[window]), np.sin(w * t[window]),
                             np.ones(window.sum())])
    coef = np.linalg.lstsq(basis, y[window][:, 1:], rcond=None)[0]
    phase = np.unwrap(np.arctan2(-coef[1], coef[0]))
    return float(w / -np.polyfit(xs[1:], phase, 1)[0])


def stft_magnitude(x: np.ndarray, fs: float, frequency: float, periods: float = 4.0) -> np.ndarray:
    """Short-time Fourier transform magnitude at one frequency, hop of one sample.

    A Hann window of ``periods`` periods slides over the signal (the seed's spectrogram at the
    excitation frequency, Fig. 5b).
    """
    n = max(8, int(round(periods * fs / frequency)))
    tau = np.arange(n) / fs
    kernel = np.hanning(n) * np.exp(-2j * np.pi * frequency * tau)
    return np.abs(np.convolve(x, kernel[::-1], mode="same")) / np.sum(np.hanning(n))


def front_speed(t, xs, y, frequency: float) -> float:
    """The seed's measure: band-pass both signals, take their STFT at the excitation
    frequency, and time the rise of the spectrogram between the source and a point 40 m away
    (the speed of the front, i.e. of energy: close to the group speed)."""
    from scipy import signal  # imported here: 0.45 s, for studies only

    fs = 1.0 / (t[1] - t[0])
    sos = signal.butter(4, [0.7 * frequency, 1.3 * frequency], "bandpass", fs=fs, output="sos")
    times, levels = [], []
    for col in (0, int(np.argmin(np.abs(xs - 140.0)))):
        mag = stft_magnitude(signal.sosfiltfilt(sos, y[:, col]), fs, frequency)
        steady = np.median(mag[(t > 0.9) & (t < 1.3)])
        times.append(t[np.argmax(mag > 0.5 * steady)])
        levels.append(steady)
    if levels[1] < 0.01 * levels[0]:  # the seed: "the frequency component ... is too weak"
        return float("nan")
    return float(40.0 / (times[1] - times[0]))


def table3(out: Path | None = None) -> dict:
    """Wave speeds at 20, 50, 100 Hz for dt = 1 and 3 ms, alpha and trapezoidal."""
    rows = {}
    for dt in (0.001, 0.003):
        for alpha in (-0.1, 0.0):
            for f in (20.0, 50.0, 100.0):
                t, xs, y = wave_train(f, dt, alpha)
                key = f"dt{dt * 1e3:g}ms_{'alpha' if alpha else 'trapezoidal'}_{f:g}Hz"
                try:
                    front = front_speed(t, xs, y, f)
                except (ValueError, ZeroDivisionError):
                    front = float("nan")
                phase = phase_speed(t, xs, y, f)
                if phase <= 0.0:  # no coherent wave train over 30-50 m: not measurable
                    phase = float("nan")
                rows[key] = {"frequency_Hz": f, "dt_s": dt, "alpha": alpha,
                             "phase_speed": phase, "front_speed": front,
                             "eq16_phase_speed": wave_speed(f, BEAM_T, BEAM_RHO, BEAM_EI),
                             "group_speed": group_speed(f, BEAM_T, BEAM_RHO, BEAM_EI)}
    if out is not None:
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(7, 4))
        fr = np.linspace(5, 110, 100)
        ax.plot(fr, [wave_speed(f, BEAM_T, BEAM_RHO, BEAM_EI) for f in fr], "k", label="Eq. 16")
        ax.plot(fr, [group_speed(f, BEAM_T, BEAM_RHO, BEAM_EI) for f in fr], "k--",
                label="group speed")
        for dt, mk in ((0.001, "o"), (0.003, "s")):
            sel = [r for r in rows.values() if r["dt_s"] == dt and r["alpha"] != 0]
            ax.plot([r["frequency_Hz"] for r in sel], [r["phase_speed"] for r in sel], mk,
                    label=f"phase, Δt = {dt * 1e3:g} ms")
            ax.plot([r["frequency_Hz"] for r in sel], [r["front_speed"] for r in sel], mk,
                    mfc="none", label=f"front, Δt = {dt * 1e3:g} ms")
        ax.set(xlabel="frequency (Hz)", ylabel="speed (m/s)", title="Table 3: wave speeds (α = −0.1)")
        ax.legend(fontsize=8)
        _save(fig, out, "table3")
    return rows


# ----------------------------------------------------------------------------- Fig. 6

MOVING_MASS = {"name": "moving mass", "masses_kg": [3.0], "stiffnesses_N_m": [0.0],
               "dampings_N_s_m": [0.0], "static_force_N": 50.0}


def moving_mass_run(speed_km_h: float, dt: float, element: float = 0.5):
    """Fig. 3b: 3 kg, 50 N moving mass, bilateral penalty, 50 m beam (position, force)."""
    run = {"train": {"speed_km_h": speed_km_h, "start_position_m": 0.0},
           "end_position_m": 50.0, "contact": {"bilateral": True},
           "solver": {"time_step_s": dt, "element_length_m": element},
           "output": {"every_step": True}}
    r = _simulate(build_case(run, beam_line(50.0), [MOVING_MASS], source=_source("moving mass (Fig. 6)")))
    return r.samples["position"][:, 0], r.samples["contact_force"][:, 0]


def reflection_peaks(x: np.ndarray, f: np.ndarray, n: int = 2) -> list[float]:
    """Positions of the n largest contact-force peaks beyond 20 m (the reflected waves)."""
    from scipy import signal  # imported here: 0.45 s, for studies only

    dx = x[1] - x[0]
    peaks, _ = signal.find_peaks(f, distance=max(1, int(4.0 / dx)), prominence=20.0)
    peaks = peaks[x[peaks] > 20.0]
    return sorted(float(v) for v in x[peaks[np.argsort(f[peaks])[::-1][:n]]])


def fig6(out: Path | None = None) -> dict:
    """Moving mass: 198 and 396 km/h, 0.5 and 1 m elements, dt 1, 0.5 and 3 ms."""
    nums, runs = {}, {}
    for speed in (198.0, 396.0):
        for h in (0.5, 1.0):
            for dt in (0.001, 0.0005, 0.003):
                x, f = moving_mass_run(speed, dt, h)
                runs[(speed, h, dt)] = (x, f)
                nums[f"{speed:g}kmh_h{h:g}_dt{dt * 1e3:g}ms"] = {
                    "max_force_N": float(f.max()), "at_m": float(x[np.argmax(f)]),
                    "reflection_peaks_m": reflection_peaks(x, f)}
    if out is not None:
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
        _save(fig, out, "fig6")
    return nums


# ----------------------------------------------------------------------------- Fig. 7


def simulated_receptance(frequencies: np.ndarray, head_damping: float = 0.0) -> np.ndarray:
    """DSA380 receptance from a simulated multi-sine force on the head (no contact)."""
    loads = [{"target": "pantograph", "amplitude_N": 1.0, "kind": "ramped_sine",
              "frequency_Hz": float(f), "duration_s": 5.0} for f in frequencies]
    table = {"name": "DSA380", "masses_kg": list(DSA380[:3]), "stiffnesses_N_m": list(DSA380[3:6]),
             "dampings_N_s_m": [head_damping, 0.0, DSA380[6]], "static_force_N": 0.0}
    run = {"duration_s": 20.0, "contact": {"stiffness_N_m": 0.0}, "loads": loads,
           "train": {"speed_km_h": 0.0, "start_position_m": 10.0},
           "output": {"every_step": True}}
    r = _simulate(build_case(run, beam_line(20.0), [table], source=_source("receptance (Fig. 7)")))
    t, y = r.samples["time"], r.samples["head_height"][:, 0]
    w = t > 10.0
    cols = [np.ones(w.sum()), t[w]]
    for f in frequencies:
        cols += [np.cos(2 * np.pi * f * t[w]), np.sin(2 * np.pi * f * t[w])]
    coef = np.linalg.lstsq(np.column_stack(cols), y[w], rcond=None)[0]
    return coef[3::2] + 1j * coef[2::2]  # force sin(wt) = Re(-j e^{jwt})


def fig7(out: Path | None = None) -> dict:
    """Receptance of a 3-level pantograph (DSA380): Eq. 19 and simulation, c_u = 0 and 60."""
    freqs = np.array([1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0])
    sim0 = simulated_receptance(freqs, 0.0)
    sim60 = simulated_receptance(freqs, 60.0)
    eq19 = receptance_eq19(*DSA380, freqs)
    nums = {"frequency_Hz": freqs.tolist(), "eq19_abs": np.abs(eq19).tolist(),
            "simulated_cu0_abs": np.abs(sim0).tolist(),
            "simulated_cu60_abs": np.abs(sim60).tolist(),
            "max_relative_error_cu0": float(np.max(np.abs(sim0 - eq19) / np.abs(eq19)))}
    if out is not None:
        plt = _pyplot()
        fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
        fine = np.linspace(1.5, 20, 400)
        axes[0].semilogy(fine, np.abs(receptance_eq19(*DSA380, fine)), "k", label="Eq. 19")
        axes[0].semilogy(freqs, np.abs(sim0), "o", label="simulation")
        axes[0].set_title("(a) c_u = 0")
        axes[1].semilogy(freqs, np.abs(sim60), "o", label="simulation")
        axes[1].set_title("(b) c_u = 60 N s/m")
        for ax in axes:
            ax.set(xlabel="frequency (Hz)", ylabel="|y_u / f_c| (m/N)")
            ax.legend(fontsize=8)
        _save(fig, out, "fig7")
    return nums


# ----------------------------------------------------------------------------- Honam line

HONAM_SPAN = 50.0
MID_SPAN_START = 250.0  #: span 6 of the 10-span Honam model: the studied span


def _intervals(flags: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) times of the runs where flags is true."""
    edges = np.diff(np.concatenate([[0], flags.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(t[a]), float(t[b])) for a, b in zip(starts, ends, strict=True)]


def fig8(out: Path | None = None) -> dict:
    """Force on the dropper next to a support during a passage at 160 km/h (Honam, DSA380)."""
    index = int(MID_SPAN_START / HONAM_SPAN) * 10  # first dropper of the studied span, 2.5 m
    case = with_values(honam_case(160.0), {"run.output": {"every_step": True,
                                                          "droppers": [index]}})
    r = _simulate(case)
    t, f = r.samples["time"], r.samples["dropper_force"][:, 0]
    slack = r.samples["dropper_slack"][:, 0] > 0
    x_drop = MID_SPAN_START + 2.5
    t_pass = (x_drop - r.model.start_position) / r.model.speed
    spans = _intervals(slack, t)
    after = t > (spans[0][1] if spans else t_pass)
    nums = {"dropper_x_m": x_drop, "static_force_N": float(r.model.dropper_f0[index]),
            "passage_time_s": t_pass, "slack_intervals_s": spans,
            "min_force_N": float(f.min()), "peak_after_retension_N": float(f[after].max())
            if np.any(after) else float("nan")}
    if out is not None:
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(8, 3.5))
        w = np.abs(t - t_pass) < 0.6
        ax.plot(t[w] - t_pass, f[w], "k", lw=0.8)
        ax.set(xlabel="time from passage (s)", ylabel="dropper force (N)",
               title=f"Fig. 8: dropper at {x_drop:g} m (next to the support), 160 km/h")
        for a, b in spans:
            ax.axvspan(a - t_pass, b - t_pass, color="r", alpha=0.15)
        _save(fig, out, "fig8")
    return nums


def fig11(out: Path | None = None) -> dict:
    """CW displacement at a registration arm at 160 km/h for sag-to-span 1:2000 and 1:20 000."""
    nums, hist = {}, {}
    for ratio, tag in ((0.0005, "1:2000"), (0.00005, "1:20000")):
        r = _simulate(honam_case(160.0, **{"line.presag_ratio": ratio}))
        sx = r.model.stations.x[r.model.support_cw // 4]
        col = int(np.argmin(np.abs(sx - MID_SPAN_START)))
        up = r.samples["support_uplift"][:, col]
        nums[tag] = {"support_x_m": float(sx[col]), "max_uplift_mm": float(up.max() * 1e3)}
        hist[tag] = (r.samples["time"], up)
    if out is not None:
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for tag, (t, up) in hist.items():
            ax.plot(t, up * 1e3, lw=0.9, label=f"sag-to-span {tag}")
        ax.set(xlabel="time (s)", ylabel="uplift (mm)",
               title=f"Fig. 11: registration arm at {MID_SPAN_START:g} m, 160 km/h")
        ax.legend(fontsize=8)
        _save(fig, out, "fig11")
    return nums


def static_uplift(model, x: float, force: float, max_iter: int = 50) -> float:
    """Static CW uplift under an upward force at x, droppers allowed to go slack (m)."""
    import scipy.sparse.linalg as spla

    from .reference import contact_point, tangent
    from .state import Flags

    cp = contact_point(model, x, model.service_section(x))
    f_ext = np.zeros(model.n_total)
    f_ext[cp.dofs] = force * cp.shape
    w = np.zeros((model.n_total, model.n_droppers))
    w[model.dropper_mw, np.arange(model.n_droppers)] = 1.0
    w[model.dropper_cw, np.arange(model.n_droppers)] = -1.0
    slack = np.zeros(model.n_droppers, dtype=bool)
    for _ in range(max_iter):
        flags = Flags(slack, np.zeros((0, 2), dtype=bool), np.zeros(0, dtype=bool))
        k, _ = tangent(model, flags, 0.0)
        k = k + _fixed_unit(model)
        u = spla.spsolve(k.tocsc(), f_ext + w[:, slack] @ model.dropper_f0[slack])
        new = model.dropper_f0 + model.dropper_kd * (w.T @ u) < 0.0
        if np.array_equal(new, slack):
            return float(cp.shape @ u[cp.dofs])
        slack = new
    raise RuntimeError(f"static dropper states did not settle at x = {x} m")


def _fixed_unit(model):
    import scipy.sparse as sp

    d = np.zeros(model.n_total)
    d[model.fixed] = 1.0
    return sp.diags(d)


def fig14(out: Path | None = None) -> dict:
    """Static stiffness along a span for uplift 50, 100, 170 N, droppers slackening."""
    from .model import build_model

    base = honam_case(160.0)
    case = build_case({"duration_s": 0.1}, _strip(base.line), source=base.source)
    model = build_model(case)
    xs = MID_SPAN_START + np.arange(0.0, HONAM_SPAN + 0.01, 0.5)
    nums, curves = {}, {}
    for force in (50.0, 100.0, 170.0):
        k = np.array([force / static_uplift(model, x, force) for x in xs])
        curves[force] = k
        nums[f"{force:g}N"] = {"min_N_m": float(k.min()), "max_N_m": float(k.max()),
                               "mean_N_m": float(k.mean()),
                               "variation": float((k.max() - k.min()) / (k.max() + k.min()))}
    if out is not None:
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for force, style in ((170.0, "-"), (100.0, "--"), (50.0, ":")):
            ax.plot(xs - MID_SPAN_START, curves[force], style, label=f"{force:g} N")
        ax.set(xlabel="position in span (m)", ylabel="static stiffness (N/m)",
               title="Fig. 14: stiffness along a span (slackening droppers)")
        ax.legend(fontsize=8)
        _save(fig, out, "fig14")
    return nums


def _strip(line) -> dict:
    from .config import to_dict
    from .variants import _strip_none

    return _strip_none(to_dict(line))


def fig16(out: Path | None = None) -> dict:
    """Upper-surface CW strain at mid-dropper and at the dropper next to the bracket, 198 km/h."""
    points = {"mid_dropper": MID_SPAN_START + 25.0, "dropper_next_to_bracket": MID_SPAN_START + 2.5}
    case = honam_case(198.0, 100.0, **{"run.output": {
        "every_step": True, "strain_points_m": list(points.values())}})
    r = _simulate(case)
    pos = r.samples["position"][:, 0]
    nums, hist = {}, {}
    for i, (name, x) in enumerate(points.items()):
        eps = r.samples["strain"][:, i]
        before = (pos > x - 5.0) & (pos < x - 0.5)
        at = np.abs(pos - x) < 0.5
        nums[name] = {"x_m": x, "min_before_passage": float(eps[before].min()),
                      "max_at_passage": float(eps[at].max())}
        hist[name] = (pos - x, eps)
    if out is not None:
        plt = _pyplot()
        fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        for ax, (name, (d, eps)) in zip(axes, hist.items(), strict=True):
            w = np.abs(d) < 25.0
            ax.plot(d[w], eps[w] * 1e6, "k", lw=0.8)
            ax.set(ylabel="strain (µε)", title=name.replace("_", " "))
        axes[-1].set_xlabel("pantograph position relative to the point (m)")
        _save(fig, out, "fig16")
    return nums


def fig12(out: Path | None = None, spacing_m: float = 40.0) -> dict:
    """Six pantographs at 91 km/h passing a registration arm: CW upper-surface strain.

    The seed's Korean Metro line and its pantograph spacing are not published: the Honam
    line and a 40 m spacing (pantographs on every other 20 m car) stand in.
    """
    x_arm = MID_SPAN_START
    from .config import to_dict

    pantos = [{"model": "dsa380.toml", "offset_m": spacing_m * i} for i in range(6)]
    dsa = to_dict(honam_case(91.0).pantographs[0])
    case = honam_case(91.0, **{"run.train.pantographs": pantos, "pantographs": [dsa] * 6,
                               "run.train.start_position_m": x_arm - 45.0,
                               "run.end_position_m": x_arm + 10.0 + 5 * spacing_m,
                               "run.output": {"every_step": True, "strain_points_m": [x_arm]}})
    r = _simulate(case)
    t, eps = r.samples["time"], r.samples["strain"][:, 0]
    m = r.model
    passages = [(x_arm - (m.start_position - p.offset_m)) / m.speed for p in m.pantographs]
    peaks = [float(eps[np.abs(t - tp) < 0.1].max()) for tp in passages]
    nums = {"passage_times_s": passages, "peak_strain_at_passages": peaks,
            "strain_between_passages_abs_max": float(np.abs(eps[np.all(
                [np.abs(t - tp) > 0.3 for tp in passages], axis=0)]).max()),
            "spacing_m": spacing_m}
    if out is not None:
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t, eps * 1e6, "k", lw=0.7)
        for tp in passages:
            ax.axvline(tp, color="r", lw=0.5, alpha=0.5)
        ax.set(xlabel="time (s)", ylabel="strain (µε)",
               title=f"Fig. 12: six pantographs at 91 km/h, registration arm at {x_arm:g} m")
        _save(fig, out, "fig12")
    return nums


def fig13(out: Path | None = None) -> dict:
    """Contact force for uplift 100 and 170 N at 198 and 278 km/h (section 200-300 m)."""
    nums, hist = {}, {}
    for speed in (198.0, 278.0):
        for force in (100.0, 170.0):
            r = _simulate(honam_case(speed, force))
            s = r.statistics()[0]
            nums[f"{speed:g}kmh_{force:g}N"] = {"std_N": s.std_N, "max_N": s.max_N,
                                                "min_N": s.min_N,
                                                "contact_loss_percent": s.contact_loss_percent,
                                                "std_over_mean": s.std_N / s.mean_N}
            m = r.model
            hist[(speed, force)] = (m.start_position + m.speed * r.step_time,
                                    lowpass(r.step_contact_force[:, 0], 1.0 / m.hht.dt, 20.0))
    if out is not None:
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
        _save(fig, out, "fig13")
    return nums


HONAM_CW = {"tension_N": 12000.0, "linear_density_kg_m": 0.987, "bending_stiffness_N_m2": 130.0}


def eq20(rho_m: float, tension_m: float, rho_c: float = 0.987, tension_c: float = 12000.0,
         clamp_mass: float = 0.0, omega: float = 0.0) -> complex:
    """Seed Eq. 20: reflection coefficient of a CW wave at a rigid dropper."""
    zm, zc = np.sqrt(rho_m * tension_m), np.sqrt(rho_c * tension_c)
    num = -(1j * omega * clamp_mass + 2 * zm)
    return complex(num / (1j * omega * clamp_mass + 2 * zm + 2 * zc))


def reflection_coefficient(rho_m: float, tension_m: float) -> float:
    """Reflection of a velocity pulse on the CW at one stiff, massless dropper (simulated).

    A 400 m two-wire line with one dropper at 200 m (kd = 1e8 N/m, no damping); a Gaussian
    force pulse at 100 m; incident and reflected pulses 50 m before the dropper, compared by
    energy (insensitive to the slight dispersion by bending stiffness).
    """
    line = {"n_spans": 1, "span_length_m": 400.0, "dropper_positions_m": [200.0],
            "gravity_m_s2": 0.5, "system_height_m": 3.0,  # a long span: keep the statics sane
            "contact_wire": dict(HONAM_CW, damping=NO_DAMPING),
            "messenger_wire": {"tension_N": tension_m, "linear_density_kg_m": rho_m,
                               "bending_stiffness_N_m2": 29.0, "damping": NO_DAMPING},
            "droppers": {"stiffness_N_m": 1e8, "damping_N_s_m": 0.0, "mass_kg": 0.0}}
    run = {"duration_s": 1.8,
           "loads": [{"target": "contact", "x_m": 100.0, "amplitude_N": 10.0, "kind": "gaussian",
                      "start_s": 0.2, "duration_s": 0.02}],
           "output": {"every_step": True, "droppers": [0],
                      "points": [{"wire": "contact", "x_m": 150.0}]}}
    r = _simulate(build_case(run, line, source=_source("reflection at a dropper (Table 4)")))
    if r.samples["dropper_slack"].any():
        raise RuntimeError("the dropper went slack: the pulse is too strong")
    t, u = r.samples["time"], r.samples["point_velocity"][:, 0]
    c = np.sqrt(HONAM_CW["tension_N"] / HONAM_CW["linear_density_kg_m"])
    incident = np.abs(t - (0.2 + 50.0 / c)) < 0.15
    reflected = np.abs(t - (0.2 + 150.0 / c)) < 0.15
    sign = np.sign(u[reflected][np.argmax(np.abs(u[reflected]))]
                   * u[incident][np.argmax(np.abs(u[incident]))])
    return float(sign * np.sqrt(np.sum(u[reflected] ** 2) / np.sum(u[incident] ** 2)))


def table4(out: Path | None = None) -> dict:
    """Seed Table 4: MW impedance cases; Eq. 20 against the simulated reflection (m_cl = 0)."""
    nums = {}
    for case_no, (rho, tension, paper_r) in enumerate(((0.605, 12000.0, -0.4391),
                                                        (0.968, 19200.0, -0.5561)), start=1):
        nums[f"case{case_no}"] = {
            "rho_m_kg_m": rho, "tension_m_N": tension,
            "wave_speed_m_s": float(np.sqrt(tension / rho)),
            "impedance": float(np.sqrt(rho * tension)), "table4_r": paper_r,
            "eq20_r": eq20(rho, tension).real, "simulated_r": reflection_coefficient(rho, tension)}
    return nums


def fig15(out: Path | None = None) -> dict:
    """Force on the dropper next to a bracket at 220 km/h: clamp mass and MW impedance."""
    index = int(MID_SPAN_START / HONAM_SPAN) * 10
    variants = {
        "clamp_0.2kg": {},
        "clamp_1.2kg": {"line.droppers.contact_wire_clamp_mass_kg": 1.0},
        "impedance_85.2": {},
        "impedance_136.3": {"line.messenger_wire.linear_density_kg_m": 0.968,
                            "line.messenger_wire.tension_N": 19200.0},
    }
    nums, hist = {}, {}
    for name, changes in variants.items():
        changes = dict(changes, **{"run.output": {"every_step": True, "droppers": [index]}})
        r = _simulate(honam_case(220.0, **changes))
        f = r.samples["dropper_force"][:, 0]
        t = r.samples["time"]
        slack = r.samples["dropper_slack"][:, 0] > 0
        x_drop = MID_SPAN_START + 2.5
        t_pass = (x_drop - r.model.start_position) / r.model.speed
        w = np.abs(t - t_pass) < 1.0
        nums[name] = {"range_N": float(f[w].max() - f[w].min()), "std_N": float(f[w].std()),
                      "slack_intervals": len(_intervals(slack, t)),
                      "static_force_N": float(r.model.dropper_f0[index])}
        hist[name] = (t[w] - t_pass, f[w])
    if out is not None:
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
        _save(fig, out, "fig15")
    return nums


def bloch_bands(line, spacing: float = 5.0, element: float = 0.5, n_mu: int = 121) -> np.ndarray:
    """Frequencies (Hz) of the Bloch waves of one dropper cell of the two-wire line.

    One cell of ``spacing`` m (CW and MW Hermite beams, one dropper with its lumped masses)
    with the Floquet condition ``q(right) = exp(i mu) q(left)`` for mu in [0, pi]; returns an
    (n_mu, n_modes) array. Frequencies no branch reaches are the stop bands that the periodic
    droppers create.
    """
    import scipy.linalg as sla

    from .elements import beam_mass, beam_stiffness

    ne = int(round(spacing / element))
    n = 4 * (ne + 1)
    k = np.zeros((n, n))
    m = np.zeros((n, n))
    for w, wire in enumerate((line.contact_wire, line.messenger_wire)):
        for e in range(ne):
            idx = [4 * e + 2 * w, 4 * e + 2 * w + 1, 4 * e + 4 + 2 * w, 4 * e + 5 + 2 * w]
            k[np.ix_(idx, idx)] += beam_stiffness(wire.tension_N, wire.bending_stiffness_N_m2,
                                                  spacing / ne)
            m[np.ix_(idx, idx)] += beam_mass(wire.linear_density_kg_m, spacing / ne)
    kd, md = line.droppers.stiffness_N_m, line.droppers.mass_kg
    k[np.ix_([0, 2], [0, 2])] += kd * np.array([[1.0, -1.0], [-1.0, 1.0]])
    m[0, 0] += md / 2 + line.droppers.contact_wire_clamp_mass_kg
    m[2, 2] += md / 2
    out = []
    for mu in np.linspace(0.0, np.pi, n_mu):
        t = np.zeros((n, n - 4), dtype=complex)
        t[: n - 4, : n - 4] = np.eye(n - 4)
        t[n - 4:, :4] = np.exp(1j * mu) * np.eye(4)
        w2 = sla.eigh(t.conj().T @ k @ t, t.conj().T @ m @ t, eigvals_only=True)
        out.append(np.sqrt(np.maximum(w2, 0.0)) / (2 * np.pi))
    return np.array(out)


def in_pass_band(bands: np.ndarray, f: np.ndarray) -> np.ndarray:
    covered = np.zeros(f.shape, dtype=bool)
    for b in range(bands.shape[1]):
        covered |= (f >= bands[:, b].min()) & (f <= bands[:, b].max())
    return covered


def fig10(out: Path | None = None) -> dict:
    """Acceleration PSD (Welch, 1024 samples at 200 Hz) after an impact on the Honam CW."""
    from scipy import signal  # imported here: 0.45 s, for studies only

    line = _strip(honam_case(160.0).line)
    impact, points = MID_SPAN_START + 10.0, (MID_SPAN_START + 15.0, MID_SPAN_START + 30.0)
    run = {"duration_s": 20.0,
           "loads": [{"target": "contact", "x_m": impact, "amplitude_N": 10.0,
                      "kind": "gaussian", "start_s": 0.02, "duration_s": 0.002}],
           "output": {"every_step": True,
                      "points": [{"wire": "contact", "x_m": x} for x in points]}}
    r = _simulate(build_case(run, line, source=_source("impact on a catenary (Fig. 10)")))
    bands = bloch_bands(r.model.case.line)
    step = int(round(1.0 / (200.0 * r.model.hht.dt)))
    nums, spectra = {"impact_x_m": impact}, {}
    for i, x in enumerate(points):
        a = signal.decimate(r.samples["point_acceleration"][:, i], step, ftype="fir")
        f, p = signal.welch(a, fs=200.0, nperseg=1024)
        sel = (f > 5.0) & (f < 45.0)
        passing = in_pass_band(bands, f)
        nums[f"{x - impact:g}m"] = {
            "droppers_between": int(np.sum((r.model.stations.x[r.model.stations.dropper] > impact)
                                           & (r.model.stations.x[r.model.stations.dropper] < x))),
            "median_psd_ratio_stop_to_pass": float(np.median(p[sel & ~passing])
                                                   / np.median(p[sel & passing]))}
        spectra[x - impact] = (f, p)
    fr = np.arange(0.5, 50.0, 0.05)
    cov = in_pass_band(bands, fr)
    edges = np.flatnonzero(np.diff(np.concatenate([[1], cov.astype(int), [1]])))
    nums["predicted_stop_bands_Hz"] = [(float(fr[a]), float(fr[b - 1]))
                                       for a, b in zip(edges[::2], edges[1::2], strict=True)]
    if out is not None:
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(8, 4))
        for d, (f, p) in spectra.items():
            ax.semilogy(f, p, lw=0.9, label=f"{d:g} m from the impact")
        for a, b in nums["predicted_stop_bands_Hz"]:
            ax.axvspan(a, b, color="0.85", zorder=0)
        ax.set(xlim=(0, 50), xlabel="frequency (Hz)", ylabel="PSD ((m/s²)²/Hz)",
               title="Fig. 10: acceleration PSD; grey: stop bands of the periodic droppers")
        ax.legend(fontsize=8)
        _save(fig, out, "fig10")
    return nums


# ----------------------------------------------------------------------------- plumbing


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: Path, name: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=110)
    _pyplot().close(fig)


def honam_case(speed_km_h: float, static_force_N: float = 70.0, **changes) -> Case:
    """The Honam line with the DSA380 at a speed (the seed's Sec. 3-4 studies)."""
    base = load_case(BUNDLED / "honam_dsa380_160.toml")
    values = {"run.train.speed_km_h": speed_km_h, "pantographs[0].static_force_N": static_force_N}
    values.update(changes)
    return with_values(base, values)


STUDIES: dict[str, Callable[[Path | None], dict]] = {
    "fig4": fig4, "table3": table3, "fig6": fig6, "fig7": fig7, "fig8": fig8, "fig10": fig10, "fig11": fig11,
    "fig12": fig12, "fig13": fig13, "fig14": fig14, "table4": table4, "fig15": fig15,
    "fig16": fig16,
}


def _finite(obj):
    """Plain JSON: numpy scalars to floats, NaN (not measurable) to null."""
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return None if not np.isfinite(obj) else float(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _brief(value, depth: int = 0) -> str:
    """A number, a short list or a nested dict, readable in a terminal."""
    if isinstance(value, dict):
        pad = "  " * (depth + 1)
        return "".join(f"\n{pad}{k}:{'' if isinstance(v, dict) else ' '}{_brief(v, depth + 1)}"
                       for k, v in value.items())
    if isinstance(value, (list, tuple)):
        if len(value) <= 6 and all(not isinstance(v, (list, dict)) for v in value):
            return "[" + ", ".join(_brief(v) for v in value) + "]"
        return f"{len(value)} values (in the JSON)"
    if isinstance(value, (float, np.floating)):
        return f"{value:.4g}"
    return str(value)


def summary(name: str, numbers: dict) -> str:
    """The numbers of a study as indented lines (the JSON holds them in full)."""
    return f"{name}:{_brief(numbers)}"


def _source(study: str) -> str:
    """What a study's cases are called in messages and result files."""
    return f"{Path(__file__).name}: {study}"


def reproduce(name: str, out_dir: str | Path = "reports/paper") -> dict:
    """Run one study (or 'all'), write its PNG and JSON; returns the numbers."""
    out = Path(out_dir)
    names = list(STUDIES) if name == "all" else [name]
    result = {}
    for n in names:
        if n not in STUDIES:
            raise KeyError(f"unknown study '{n}'; choose one of {', '.join(STUDIES)} or 'all'")
        log.info("study %s", n)
        nums = STUDIES[n](out)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{n}.json").write_text(json.dumps(_finite(nums), indent=2))
        result[n] = nums
    return result
