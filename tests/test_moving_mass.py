"""Seed Fig. 3b / Fig. 6: a moving mass on a 50 m tensioned beam, reflections from the support."""

import pytest

from taichi_ocl.paper import moving_mass_run, reflection_peaks


def test_reflected_wave_peaks_at_198_km_h(taichi):
    x, f = moving_mass_run(198.0, 0.001)
    # seed: first peak from the reflected wave at 33.2 m, the next at 44.3 m
    assert reflection_peaks(x, f) == pytest.approx([33.2, 44.3], abs=0.3)


def test_force_at_the_support_at_wave_speed(taichi):
    # 396 km/h is the wave speed sqrt(T/rho): the force near the support climbs to thousands
    # of newtons with dt <= 1 ms, and is lowered by the coarse step of 3 ms
    x1, f1 = moving_mass_run(396.0, 0.001)
    x3, f3 = moving_mass_run(396.0, 0.003)
    assert f1[x1 > 48.0].max() > 1500.0
    assert f1.max() == f1[x1 > 48.0].max()
    assert f3.max() < 0.5 * f1.max()
