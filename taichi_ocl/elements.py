"""Two-node Hermite (Euler-Bernoulli) beam element: shape functions and matrices.

Element DOFs are ``(v_i, theta_i, v_j, theta_j)`` with ``theta = dv/dx``.
The wires of the seed paper (Eq. 4, 5) are tensioned beams: the element
stiffness is the bending stiffness plus the geometric (tension) stiffness.
"""

from __future__ import annotations

import numpy as np


def hermite_shape(xi: float, h: float) -> np.ndarray:
    """Shape functions ``N(xi)`` at local coordinate ``xi`` in [0, 1] of an element of length h.

    >>> hermite_shape(0.0, 0.5)
    array([1., 0., 0., 0.])
    """
    return np.array(
        [
            1.0 - 3.0 * xi**2 + 2.0 * xi**3,
            h * (xi - 2.0 * xi**2 + xi**3),
            3.0 * xi**2 - 2.0 * xi**3,
            h * (-(xi**2) + xi**3),
        ]
    )


def hermite_shape_dx(xi: float, h: float) -> np.ndarray:
    """First derivative ``dN/dx`` of the shape functions."""
    return np.array(
        [
            (-6.0 * xi + 6.0 * xi**2) / h,
            1.0 - 4.0 * xi + 3.0 * xi**2,
            (6.0 * xi - 6.0 * xi**2) / h,
            -2.0 * xi + 3.0 * xi**2,
        ]
    )


def hermite_shape_dxx(xi: float, h: float) -> np.ndarray:
    """Second derivative ``d2N/dx2`` of the shape functions."""
    return np.array(
        [
            (-6.0 + 12.0 * xi) / h**2,
            (-4.0 + 6.0 * xi) / h,
            (6.0 - 12.0 * xi) / h**2,
            (-2.0 + 6.0 * xi) / h,
        ]
    )


def beam_mass(linear_density: float, h: float) -> np.ndarray:
    """Consistent mass matrix of a Hermite element (kg, kg m, kg m^2)."""
    return (linear_density * h / 420.0) * np.array(
        [
            [156.0, 22.0 * h, 54.0, -13.0 * h],
            [22.0 * h, 4.0 * h**2, 13.0 * h, -3.0 * h**2],
            [54.0, 13.0 * h, 156.0, -22.0 * h],
            [-13.0 * h, -3.0 * h**2, -22.0 * h, 4.0 * h**2],
        ]
    )


def beam_bending_stiffness(bending_stiffness: float, h: float) -> np.ndarray:
    """Bending stiffness matrix ``EI/h^3 [...]`` of a Hermite element."""
    return (bending_stiffness / h**3) * np.array(
        [
            [12.0, 6.0 * h, -12.0, 6.0 * h],
            [6.0 * h, 4.0 * h**2, -6.0 * h, 2.0 * h**2],
            [-12.0, -6.0 * h, 12.0, -6.0 * h],
            [6.0 * h, 2.0 * h**2, -6.0 * h, 4.0 * h**2],
        ]
    )


def beam_tension_stiffness(tension: float, h: float) -> np.ndarray:
    """Geometric stiffness of a constant axial tension T (the string term of Eq. 4)."""
    return (tension / (30.0 * h)) * np.array(
        [
            [36.0, 3.0 * h, -36.0, 3.0 * h],
            [3.0 * h, 4.0 * h**2, -3.0 * h, -(h**2)],
            [-36.0, -3.0 * h, 36.0, -3.0 * h],
            [3.0 * h, -(h**2), -3.0 * h, 4.0 * h**2],
        ]
    )


def beam_stiffness(tension: float, bending_stiffness: float, h: float) -> np.ndarray:
    """Stiffness of a tensioned Euler-Bernoulli element: bending plus tension."""
    return beam_bending_stiffness(bending_stiffness, h) + beam_tension_stiffness(tension, h)


def beam_consistent_load(q: float, h: float) -> np.ndarray:
    """Nodal loads of a uniform distributed load q (N/m) on the element."""
    return q * np.array([h / 2.0, h**2 / 12.0, h / 2.0, -(h**2) / 12.0])


def pinned_beam_frequency(mode: int, length: float, tension: float, linear_density: float,
                          bending_stiffness: float) -> float:
    """Natural circular frequency of a pinned-pinned tensioned beam, seed Eq. 17c (rad/s)."""
    k = mode * np.pi / length
    return k * np.sqrt(tension / linear_density + k**2 * bending_stiffness / linear_density)


def wave_speed(frequency_hz: float, tension: float, linear_density: float,
               bending_stiffness: float) -> float:
    """Phase speed of a bending wave in a tensioned beam at frequency f, seed Eq. 16 (m/s)."""
    t, rho, ei = tension, linear_density, bending_stiffness
    return float(np.sqrt((t + np.sqrt(t**2 + 16.0 * rho * ei * np.pi**2 * frequency_hz**2))
                         / (2.0 * rho)))


def group_speed(frequency_hz: float, tension: float, linear_density: float,
                bending_stiffness: float) -> float:
    """Group (energy) speed of the same dispersion relation ``rho w^2 = T k^2 + EI k^4``."""
    omega = 2.0 * np.pi * frequency_hz
    k = omega / wave_speed(frequency_hz, tension, linear_density, bending_stiffness)
    return float((2.0 * tension * k + 4.0 * bending_stiffness * k**3) / (2.0 * linear_density * omega))
