"""Waves in the pre-tensioned beam: seed Fig. 3a / 4 (step load) and Eq. 16 dispersion."""

import numpy as np
import pytest
from scipy import signal

from taichi_ocl.analysis import lowpass
from taichi_ocl.elements import wave_speed
from taichi_ocl.simulate import simulate

from .cases import NO_DAMPING, beam_line, case

L1, L2, L3 = 95.0, 40.0, 265.0  # seed Fig. 3a
LENGTH = L1 + L2 + L3
T, RHO, EI = 12000.0, 0.987, 130.0
P = 100.0


def modal_acceleration(t, x, n_modes=650):
    """Seed Eq. 17: mode superposition for the step load P at L1."""
    j = np.arange(1, n_modes + 1)
    k = j * np.pi / LENGTH
    amp = 2.0 * P / LENGTH / (EI * k**4 + T * k**2)
    w = k * np.sqrt(T / RHO + k**2 * EI / RHO)
    return (amp * w**2 * np.sin(k * L1) * np.sin(k * x)) @ np.cos(np.outer(w, t))


def _step_load_run(dt, alpha):
    run = {"duration_s": 0.7, "solver": {"time_step_s": dt, "hht_alpha": alpha},
           "loads": [{"target": "contact", "x_m": L1, "amplitude_N": P, "kind": "step"}],
           "output": {"every_step": True, "points": [{"wire": "contact", "x_m": L1 + L2}]}}
    r = simulate(case(run, beam_line(LENGTH, damping=NO_DAMPING)))
    return r.samples["time"], r.samples["point_acceleration"][:, 0]


@pytest.fixture(scope="module")
def step_runs(taichi):
    return {key: _step_load_run(*key) for key in ((0.001, -0.1), (0.001, 0.0), (0.003, -0.1))}


def _onset(t, a, threshold):
    return t[np.argmax(np.abs(a) > threshold)]


def test_step_load_matches_modal_solution_at_1ms(step_runs):
    t, a = step_runs[(0.001, -0.1)]
    exact = modal_acceleration(t, L1 + L2)
    af, ef = lowpass(a, 1000.0, 20.0), lowpass(exact, 1000.0, 20.0)
    err = np.sqrt(np.mean((af - ef) ** 2) / np.mean(ef**2))
    assert err < 0.06
    # the dispersive precursor (fast high-frequency waves) arrives before the string speed does
    thr = 0.05 * np.abs(exact).max()
    string_arrival = L2 / np.sqrt(T / RHO)
    assert _onset(t, exact, thr) < 0.7 * string_arrival
    assert _onset(t, a, thr) < 0.7 * string_arrival


def test_3ms_step_disperses_the_wrong_way(step_runs):
    t1, a1 = step_runs[(0.001, -0.1)]
    t3, a3 = step_runs[(0.003, -0.1)]
    thr = 0.05 * np.abs(modal_acceleration(t1, L1 + L2)).max()
    string_arrival = L2 / np.sqrt(T / RHO)
    # seed Fig. 4b: with 3 ms the high frequencies no longer run ahead of the wave front
    assert _onset(t3, a3, thr) > 0.9 * string_arrival
    assert _onset(t3, a3, thr) > _onset(t1, a1, thr) + 0.08


def test_trapezoidal_rule_shows_spurious_oscillation(step_runs):
    sos = signal.butter(4, 120.0, "high", fs=1000.0, output="sos")  # above the 650th mode
    rms = {k: np.sqrt(np.mean(signal.sosfiltfilt(sos, step_runs[k][1]) ** 2))
           for k in ((0.001, -0.1), (0.001, 0.0))}
    assert rms[(0.001, 0.0)] > 3.0 * rms[(0.001, -0.1)]


def phase_speed(frequency, dt):
    """Phase speed fitted from the steady wave train 30-50 m from a sinusoidal force."""
    xs = np.arange(130.0, 150.01, 0.5)
    run = {"duration_s": 1.4, "solver": {"time_step_s": dt},
           "loads": [{"target": "contact", "x_m": 100.0, "amplitude_N": 10.0,
                      "kind": "ramped_sine", "frequency_Hz": frequency, "duration_s": 0.2}],
           "output": {"every_step": True, "points": [{"wire": "contact", "x_m": x} for x in xs]}}
    r = simulate(case(run, beam_line(400.0, damping=NO_DAMPING)))
    t, y = r.samples["time"], r.samples["point_displacement"]
    window = (t > 0.9) & (t < 1.4)  # after the front, before any reflection
    w = 2 * np.pi * frequency
    basis = np.column_stack([np.cos(w * t[window]), np.sin(w * t[window])])
    coef = np.linalg.lstsq(basis, y[window], rcond=None)[0]
    phase = np.unwrap(np.arctan2(-coef[1], coef[0]))
    return w / -np.polyfit(xs, phase, 1)[0]


def test_eq16_dispersion_at_1ms(taichi):
    c20, c50 = phase_speed(20.0, 0.001), phase_speed(50.0, 0.001)
    assert c20 == pytest.approx(wave_speed(20.0, T, RHO, EI), rel=0.01)
    assert c50 == pytest.approx(wave_speed(50.0, T, RHO, EI), rel=0.015)
    assert c50 > c20  # Table 3 trend: higher frequency, faster


def test_3ms_reverses_the_dispersion_trend(taichi):
    c20, c50 = phase_speed(20.0, 0.003), phase_speed(50.0, 0.003)
    assert c50 < c20  # seed Table 3: 3 ms gives decreasing speed with frequency
    assert c50 < 0.95 * wave_speed(50.0, T, RHO, EI)
