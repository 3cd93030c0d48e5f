"""Wire strain on the upper surface, seed Eq. 18b: ``eps = -w'' y + 1/2 (w')^2``.

The law is written once, on the curvature ``w''`` and slope ``w'`` at a point, in numpy
(:func:`surface_strain`) and as its kernel twin (:func:`surface_strain_ti`, the same arithmetic
in the same order, so the same bits); :func:`upper_surface_strain` evaluates it on a Hermite
element, as the reference recorder does.
"""

import numpy as np

from .elements import hermite_shape_dx, hermite_shape_dxx
from .twins import kernel_twin


def surface_strain(curvature, slope, distance_to_top):
    """Eq. 18b from the curvature (1/m) and slope at a point, the surface ``distance_to_top``
    (m) above the neutral axis."""
    return -curvature * distance_to_top + 0.5 * slope * slope


def _surface_strain_twin():
    from ._taichi import ti

    @ti.func
    def surface_strain_ti(curvature: ti.f64, slope: ti.f64, distance_to_top: ti.f64) -> ti.f64:
        """``surface_strain`` in a kernel."""
        return -curvature * distance_to_top + 0.5 * slope * slope

    return surface_strain_ti


# made at its first import (the fast path's): commands that do not step load no Taichi
__getattr__ = kernel_twin(__name__, "surface_strain_ti", _surface_strain_twin)


def upper_surface_strain(v_element: np.ndarray, xi: float, h: float, distance_to_top: float):
    """Eq. 18b on a Hermite element of length ``h`` at ``xi``, for element DOFs
    v = (v_i, th_i, v_j, th_j). ``v_element`` may have a trailing time axis."""
    curvature = hermite_shape_dxx(xi, h) @ v_element
    slope = hermite_shape_dx(xi, h) @ v_element
    return surface_strain(curvature, slope, distance_to_top)
