"""Eq. 18b strain and the EN 50317/50367 statistics on closed-form inputs."""

import numpy as np
import pytest

from taichi_ocl.analysis import contact_statistics, en50367_target_mean, lowpass
from taichi_ocl.strain import upper_surface_strain


def test_eq18b_strain_of_a_cubic():
    # v(x) = a x^2 + b x^3 on one element: curvature 2a + 6 b x, slope 2 a x + 3 b x^2
    a, b, h, y = 1e-3, -2e-4, 0.5, 0.006
    nodal = np.array([0.0, 0.0, a * h**2 + b * h**3, 2 * a * h + 3 * b * h**2])
    for xi in (0.0, 0.3, 1.0):
        x = xi * h
        expected = -(2 * a + 6 * b * x) * y + 0.5 * (2 * a * x + 3 * b * x**2) ** 2
        assert upper_surface_strain(nodal, xi, h, y) == pytest.approx(expected, rel=1e-12)
    # an upward bump (negative curvature) stretches the upper surface
    assert upper_surface_strain(np.array([0.0, 0.0, -a * h**2, -2 * a * h]), 0.5, h, y) > 0


def test_en50367_target_mean():
    assert en50367_target_mean(300.0) == pytest.approx(157.3)
    assert en50367_target_mean(250.0, "DC3kV") == pytest.approx(170.625)
    assert en50367_target_mean(0.0, "DC1.5kV") == 140.0


def test_statistics_of_a_known_signal():
    fs, speed = 1000.0, 50.0
    t = np.arange(0, 10.0, 1 / fs)
    x = speed * t
    force = 100.0 + 20.0 * np.sin(2 * np.pi * 2.0 * t) + 15.0 * np.sin(2 * np.pi * 80.0 * t)
    force[(x > 200) & (x < 205)] = 0.0  # 5 m of contact loss in a 300 m section
    s = contact_statistics(x, force, fs, (100.0, 400.0), 20.0, np.array([150.0, 600.0]),
                           np.array([[0.01, 0.5], [0.03, 0.2]]), 180.0, "AC")
    assert s.contact_loss_percent == pytest.approx(100 * 5 / 300, rel=0.02)
    assert s.max_uplift_at_supports_mm == pytest.approx(30.0)  # only the support inside
    # the 80 Hz part is filtered out; the 2 Hz part stays: std close to 20/sqrt(2) + the gap
    assert 12.0 < s.std_N < 22.0
    assert s.mean_plus_3std_N == pytest.approx(s.mean_N + 3 * s.std_N)
    filtered = lowpass(force, fs, 20.0)
    keep = (t > 1) & (t < 3)
    assert np.allclose(filtered[keep], 100 + 20 * np.sin(2 * np.pi * 2.0 * t[keep]), atol=0.5)


def test_the_statistics_say_which_part_of_the_stretch_they_cover():
    """The stretch itself where the pantograph passed it whole (not from its first step
    inside), else from where it started or to where the run stopped."""
    fs, speed = 1000.0, 50.0
    force = np.full(10_000, 100.0)
    none = np.zeros((0, 0))

    def covered(x0, steps):
        x = x0 + speed * np.arange(steps) / fs
        s = contact_statistics(x, force[:steps], fs, (100.0, 300.0), 20.0, np.zeros(0), none,
                               180.0, "AC")
        return s.covered_from_m, s.covered_to_m, s.covered_percent

    assert covered(0.0, 10_000) == (100.0, 300.0, 100.0)  # (0-500 m: the whole stretch)
    lo, hi, share = covered(0.0, 5_001)  # stopped at 250 m
    assert (lo, hi) == (100.0, pytest.approx(250.0)) and share == pytest.approx(75.0)
    lo, hi, share = covered(140.0, 6_000)  # starts at 140 m, passes the end
    assert (lo, hi) == (140.0, 300.0) and share == pytest.approx(80.0)
    # a run to the stretch's end stops short of it by less than a step's travel (its steps
    # counted down: 0.05 m here): the whole stretch, not 99.98 % of it (a newcomer's trial)
    assert covered(0.0, 6_000)[1:] == (300.0, 100.0)  # (its last step at 299.95 m)
    assert covered(0.0, 5_998)[1:] == (pytest.approx(299.85), pytest.approx(99.925))  # 3 steps


def test_a_run_to_the_stretch_s_end_is_not_warned_of_part_of_it(tmp_path):
    """The run's end position is the stretch's end; the steps, counted down, stop a fraction
    of a step short of it: no warning of 'part of the analysed stretch only' (a newcomer ran
    the 250 km/h case at 230 km/h to 540 m and was warned of 240-540 m in 240-540 m)."""
    from taichi_ocl.config import load_case
    from taichi_ocl.model import build_model, covered_stretch, range_warnings
    from taichi_ocl.variants import with_values

    case = with_values(load_case("en50318_250.toml"), {
        "train.speed_km_h": 230.0, "end_position_m": 540.0, "analysis.stretch_end_m": 540.0})
    m = build_model(case)
    assert m.panto_x0[0] + m.panto_speed[0] * m.n_steps * m.hht.dt < 540.0  # (short of it)
    assert covered_stretch(m, 0) == (240.0, 540.0)
    assert not [w for w in range_warnings(m) if "part of the analysed stretch" in w]
