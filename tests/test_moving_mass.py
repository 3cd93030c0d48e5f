"""Seed Fig. 3b / Fig. 6: a moving mass on a 50 m tensioned beam, reflections from the support."""

import numpy as np
import pytest
from scipy.signal import find_peaks

from taichi_ocl.simulate import simulate

from .cases import beam_line, case

MASS = {"name": "moving mass", "masses_kg": [3.0], "stiffnesses_N_m": [0.0],
        "dampings_N_s_m": [0.0], "static_force_N": 50.0}


def _run(speed, dt, h=0.5):
    run = {"train": {"speed_km_h": speed, "start_position_m": 0.0}, "end_position_m": 50.0,
           "contact": {"bilateral": True},  # seed Sec. 2.5: penalty irrespective of sign
           "solver": {"time_step_s": dt, "element_length_m": h}, "output": {"every_step": True}}
    r = simulate(case(run, beam_line(50.0), [MASS]))
    return r.samples["position"][:, 0], r.samples["contact_force"][:, 0]


def test_reflected_wave_peaks_at_198_km_h(taichi):
    x, f = _run(198.0, 0.001)
    dx = x[1] - x[0]
    peaks, _ = find_peaks(f, distance=int(4.0 / dx), prominence=20.0)
    peaks = peaks[x[peaks] > 20.0]
    two = np.sort(x[peaks[np.argsort(f[peaks])[::-1][:2]]])
    # seed: first peak from the reflected wave at 33.2 m, the next at 44.3 m
    assert two == pytest.approx([33.2, 44.3], abs=0.3)


def test_force_at_the_support_at_wave_speed(taichi):
    # 396 km/h is the wave speed sqrt(T/rho): the force near the support climbs to thousands
    # of newtons with dt <= 1 ms, and is lowered by the coarse step of 3 ms
    x1, f1 = _run(396.0, 0.001)
    x3, f3 = _run(396.0, 0.003)
    assert f1[x1 > 48.0].max() > 1500.0
    assert f1.max() == f1[x1 > 48.0].max()
    assert f3.max() < 0.5 * f1.max()
