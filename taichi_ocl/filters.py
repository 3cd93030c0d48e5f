"""The zero-phase Butterworth low-pass of EN 50317 / EN 50318 (the 0-20 Hz contact force).

The same filter as ``scipy.signal.butter(order, cutoff, fs=fs, output="sos")`` followed by
``scipy.signal.sosfiltfilt`` (odd extension of 3 (2 sections + 1) samples at both ends, the
steady-state initial conditions of ``sosfilt_zi``), written with numpy and a sparse triangular
solve: importing ``scipy.signal`` costs about 0.45 s (it imports ``scipy.stats``), a quarter of
a whole EN 50318 run's start-up. Tested against scipy.signal to 1e-12.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve_triangular


def butterworth_lowpass_sos(order: int, cutoff: float, fs: float) -> np.ndarray:
    """Second-order sections (rows b0 b1 b2 a0 a1 a2) of a digital Butterworth low-pass of even
    ``order`` with -3 dB at ``cutoff`` (Hz) for the sample rate ``fs`` (Hz): the analogue
    poles on the circle of the pre-warped frequency, mapped by the bilinear transform; the
    sections ordered with the poles nearest the unit circle last, the gain in the first."""
    if order < 2 or order % 2:
        raise ValueError(f"order must be even and at least 2, got {order}")
    if not 0.0 < cutoff < 0.5 * fs:
        raise ValueError(f"cutoff {cutoff} Hz must lie in (0, {0.5 * fs}) Hz (Nyquist)")
    warped = 4.0 * np.tan(np.pi * cutoff / fs)  # rad/s of the prototype at fs = 2
    m = np.arange(-order + 1, order, 2)
    poles = -np.exp(1j * np.pi * m / (2 * order)) * warped
    z_poles = (4.0 + poles) / (4.0 - poles)
    gain = np.real(warped**order / np.prod(4.0 - poles))
    upper = z_poles[z_poles.imag > 0]
    upper = upper[np.argsort(-np.abs(1.0 - np.abs(upper)))]  # farthest from the circle first
    sos = np.zeros((order // 2, 6))
    for k, p in enumerate(upper):
        sos[k] = 1.0, 2.0, 1.0, 1.0, -2.0 * p.real, abs(p) ** 2
    sos[0, :3] *= gain
    return sos


def _initial_states(sos: np.ndarray) -> np.ndarray:
    """Per section, the state (direct form II transposed) of a unit step at rest, scaled by
    the sections before it: ``scipy.signal.sosfilt_zi``."""
    zi = np.empty((len(sos), 2))
    scale = 1.0
    for k, (b0, b1, b2, _, a1, a2) in enumerate(sos):
        zi[k] = scale * np.linalg.solve([[1.0 + a1, -1.0], [a2, 1.0]],
                                        [b1 - a1 * b0, b2 - a2 * b0])
        scale *= (b0 + b1 + b2) / (1.0 + a1 + a2)
    return zi


def _section(coefficients: np.ndarray, x: np.ndarray, state: np.ndarray) -> np.ndarray:
    """One second-order section run over the columns of x from ``state`` (2, columns): the
    recurrence ``y_n + a1 y_n-1 + a2 y_n-2 = b0 x_n + b1 x_n-1 + b2 x_n-2`` as a banded
    lower-triangular solve."""
    b0, b1, b2, _, a1, a2 = coefficients
    n = len(x)
    rhs = b0 * x
    rhs[1:] += b1 * x[:-1]
    rhs[2:] += b2 * x[:-2]
    rhs[0] += state[0]
    rhs[1] += state[1]
    a = sp.diags([np.ones(n), np.full(n - 1, a1), np.full(n - 2, a2)], [0, -1, -2], format="csr")
    return spsolve_triangular(a, rhs, lower=True, unit_diagonal=True)


def _cascade(sos: np.ndarray, zi: np.ndarray, x: np.ndarray) -> np.ndarray:
    y = x
    for k in range(len(sos)):
        y = _section(sos[k], y, zi[k][:, None] * x[0][None, :])
    return y


def sosfiltfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Forward-backward filtering of x (along axis 0) by the sections: zero phase, the
    magnitude squared; edges as ``scipy.signal.sosfiltfilt`` (odd extension, steady start)."""
    x = np.asarray(x, dtype=float)
    flat = x.ndim == 1
    pad = 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))
    if len(x) <= pad:
        raise ValueError(f"{len(x)} samples are too few to filter: more than {pad} needed")
    x2 = x.reshape(len(x), -1)
    ext = np.concatenate([2 * x2[0] - x2[pad:0:-1], x2, 2 * x2[-1] - x2[-2:-pad - 2:-1]])
    zi = _initial_states(sos)
    y = _cascade(sos, zi, ext)
    y = _cascade(sos, zi, y[::-1].copy())[::-1]
    out = y[pad:-pad]
    return out.ravel() if flat else out.reshape(x.shape)


def lowpass(x: np.ndarray, fs: float, cutoff: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass of ``order`` (Hz, along axis 0); unchanged if the cut-off
    is at or above the Nyquist frequency."""
    if cutoff >= 0.5 * fs:
        return np.asarray(x, dtype=float).copy()
    return sosfiltfilt(butterworth_lowpass_sos(order, cutoff, fs), x)
