"""Waves in the pre-tensioned beam: seed Fig. 3a / 4 (step load), Eq. 16 and Table 3."""

import numpy as np
import pytest
from scipy import signal

from taichi_ocl.analysis import lowpass
from taichi_ocl.elements import wave_speed
from taichi_ocl.paper import (
    BEAM_EI,
    BEAM_RHO,
    BEAM_T,
    L1,
    L2,
    front_speed,
    modal_acceleration,
    onset,
    phase_speed,
    step_load_run,
    wave_train,
)

STRING_ARRIVAL = L2 / np.sqrt(BEAM_T / BEAM_RHO)


@pytest.fixture(scope="module")
def step_runs(taichi):
    return {key: step_load_run(*key) for key in ((0.001, -0.1), (0.001, 0.0), (0.003, -0.1))}


def test_step_load_matches_modal_solution_at_1ms(step_runs):
    t, a = step_runs[(0.001, -0.1)]
    exact = modal_acceleration(t, L1 + L2)
    af, ef = lowpass(a, 1000.0, 20.0), lowpass(exact, 1000.0, 20.0)
    assert np.sqrt(np.mean((af - ef) ** 2) / np.mean(ef**2)) < 0.06
    # the dispersive precursor (fast high-frequency waves) arrives before the string speed does
    thr = 0.05 * np.abs(exact).max()
    assert onset(t, exact, thr) < 0.7 * STRING_ARRIVAL
    assert onset(t, a, thr) < 0.7 * STRING_ARRIVAL


def test_3ms_step_disperses_the_wrong_way(step_runs):
    t1, a1 = step_runs[(0.001, -0.1)]
    t3, a3 = step_runs[(0.003, -0.1)]
    thr = 0.05 * np.abs(modal_acceleration(t1, L1 + L2)).max()
    # seed Fig. 4b: with 3 ms the high frequencies no longer run ahead of the wave front
    assert onset(t3, a3, thr) > 0.9 * STRING_ARRIVAL
    assert onset(t3, a3, thr) > onset(t1, a1, thr) + 0.08


def test_trapezoidal_rule_shows_spurious_oscillation(step_runs):
    sos = signal.butter(4, 120.0, "high", fs=1000.0, output="sos")  # above the 650th mode
    rms = {k: np.sqrt(np.mean(signal.sosfiltfilt(sos, step_runs[k][1]) ** 2))
           for k in ((0.001, -0.1), (0.001, 0.0))}
    assert rms[(0.001, 0.0)] > 3.0 * rms[(0.001, -0.1)]


@pytest.fixture(scope="module")
def trains(taichi):
    return {(f, dt): wave_train(f, dt) for f, dt in
            ((20.0, 0.001), (50.0, 0.001), (100.0, 0.001), (20.0, 0.003), (50.0, 0.003))}


# seed Table 3, alpha method: simulated speeds and errors against Eq. 16 (the paper's km/h are m/s)
TABLE3 = {(20.0, 0.001): (111.0, 0.000), (50.0, 0.001): (121.0, 0.057),
          (100.0, 0.001): (143.0, 0.147), (20.0, 0.003): (102.0, -0.077),
          (50.0, 0.003): (95.0, -0.170)}


def test_eq16_phase_speeds_at_1ms_within_the_papers_error(trains):
    speeds = {}
    for f in (20.0, 50.0, 100.0):
        c = phase_speed(*trains[(f, 0.001)], f)
        theory = wave_speed(f, BEAM_T, BEAM_RHO, BEAM_EI)
        # as accurate as the paper's own 1 ms results (compared at the paper's 1 m/s rounding)
        assert abs(round(c) - round(theory)) / theory <= TABLE3[(f, 0.001)][1] + 0.005
        speeds[f] = c
    assert speeds[20.0] < speeds[50.0] < speeds[100.0]  # Table 3 trend: higher f, faster


def test_front_speeds_follow_table3(trains):
    # the seed's measure (delay of the band-passed signal over 40 m) at 50 and 100 Hz
    for f in (50.0, 100.0):
        assert front_speed(*trains[(f, 0.001)], f) == pytest.approx(TABLE3[(f, 0.001)][0],
                                                                     rel=0.05)
    assert front_speed(*trains[(20.0, 0.001)], 20.0) < front_speed(*trains[(50.0, 0.001)], 50.0)


def test_3ms_reverses_the_dispersion_trend(trains):
    c20, c50 = (phase_speed(*trains[(f, 0.003)], f) for f in (20.0, 50.0))
    assert c50 < c20  # seed Table 3: 3 ms gives decreasing speed with frequency
    assert c50 < 0.95 * wave_speed(50.0, BEAM_T, BEAM_RHO, BEAM_EI)
    f20, f50 = (front_speed(*trains[(f, 0.003)], f) for f in (20.0, 50.0))
    assert f50 < f20


def test_3ms_alpha_wave_at_100hz_is_too_weak_to_measure(taichi):
    # seed Table 3: "the wave propagation speed cannot be obtained at 100 Hz because the
    # frequency component in the measured beam is too weak" (alpha method, 3 ms)
    assert np.isnan(front_speed(*wave_train(100.0, 0.003, -0.1), 100.0))
    trapezoidal = front_speed(*wave_train(100.0, 0.003, 0.0), 100.0)
    assert trapezoidal == pytest.approx(66.0, rel=0.15)  # the paper's 66 m/s
