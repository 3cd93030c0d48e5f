"""Wire strain on the upper surface, seed Eq. 18b."""

from __future__ import annotations

import numpy as np

from .elements import hermite_shape_dx, hermite_shape_dxx


def upper_surface_strain(v_element: np.ndarray, xi: float, h: float, distance_to_top: float):
    """``eps = -N''.v y + 1/2 (N'.v)^2`` for element DOFs v = (v_i, th_i, v_j, th_j).

    ``v_element`` may have a trailing time axis.
    """
    curvature = hermite_shape_dxx(xi, h) @ v_element
    slope = hermite_shape_dx(xi, h) @ v_element
    return -curvature * distance_to_top + 0.5 * slope**2
