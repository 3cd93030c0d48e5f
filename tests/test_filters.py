"""The EN 50317 low-pass (``filters``) against scipy.signal's Butterworth and sosfiltfilt."""

import subprocess
import sys

import numpy as np
import pytest
from scipy import signal

from taichi_ocl import filters


@pytest.mark.parametrize("order, cutoff, fs", [(4, 20.0, 1000.0), (4, 20.0, 333.3),
                                                (2, 5.0, 100.0), (6, 40.0, 1000.0)])
def test_sections_and_filtered_signal_equal_scipy(order, cutoff, fs):
    sos = filters.butterworth_lowpass_sos(order, cutoff, fs)
    assert np.allclose(sos, signal.butter(order, cutoff, fs=fs, output="sos"), rtol=0, atol=1e-15)
    rng = np.random.default_rng(order)
    x = 120.0 + rng.normal(scale=30.0, size=(3000, 2)).cumsum(axis=0) * 0.1
    want = signal.sosfiltfilt(signal.butter(order, cutoff, fs=fs, output="sos"), x, axis=0)
    got = filters.lowpass(x, fs, cutoff, order)
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
    assert np.allclose(filters.lowpass(x[:, 0], fs, cutoff, order), want[:, 0], rtol=1e-12)


def test_the_filter_passes_the_band_and_stops_above():
    """Zero phase and the digital Butterworth's gain, squared by the two passes:
    1 / (1 + (tan(pi f / fs) / tan(pi fc / fs))^(2 order)), so 1/2 at the cut-off."""
    fs, fc, order, t = 1000.0, 20.0, 4, np.arange(20000) / 1000.0
    for f in (2.0, 20.0, 80.0):
        gain = 1.0 / (1.0 + (np.tan(np.pi * f / fs) / np.tan(np.pi * fc / fs)) ** (2 * order))
        x = np.sin(2 * np.pi * f * t)
        y = filters.lowpass(x, fs, fc, order)[5000:15000]  # whole periods, away from the ends
        assert np.isclose(np.sqrt(2.0 * np.mean(y**2)), gain, rtol=1e-6), f
        assert np.allclose(y, gain * x[5000:15000], atol=1e-6)  # no phase shift


def test_bad_filters_and_short_signals_are_refused():
    with pytest.raises(ValueError, match="even"):
        filters.butterworth_lowpass_sos(3, 20.0, 1000.0)
    with pytest.raises(ValueError, match="Nyquist"):
        filters.butterworth_lowpass_sos(4, 600.0, 1000.0)
    with pytest.raises(ValueError, match="too few"):
        filters.lowpass(np.ones(10), 1000.0, 20.0)
    assert np.array_equal(filters.lowpass(np.arange(5.0), 10.0, 5.0), np.arange(5.0))  # >= Nyquist


def test_a_run_does_not_import_scipy_signal():
    """Its import costs about 0.45 s of every run's start-up (see ``filters``)."""
    code = ("import sys, taichi_ocl.cli, taichi_ocl.driver, taichi_ocl.taichi_solver, "
            "taichi_ocl.output; print(sorted(m for m in ('scipy.signal', 'scipy.stats', "
            "'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
