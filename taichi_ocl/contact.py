"""Penalty contact between a pan-head and the contact wire (seed Eq. 6-9)."""

import numpy as np

from .elements import hermite_shape
from .twins import kernel_twin


def penetration(head_height: float, wire_height: float) -> float:
    """How far the pan-head is above the (statically sagged plus moving) wire (m)."""
    return head_height - wire_height


def contact_force(pen: float, stiffness: float, bilateral: bool = False) -> float:
    """Seed Eq. 6: ``kc * penetration`` when positive, zero otherwise (unless bilateral)."""
    if bilateral or pen > 0.0:
        return stiffness * pen
    return 0.0


def _contact_force_twin():
    from ._taichi import ti

    @ti.func
    def contact_force_ti(pen: ti.f64, stiffness: ti.f64, bilateral: ti.i32) -> ti.f64:
        """``contact_force`` in a kernel."""
        force = 0.0
        if bilateral == 1 or pen > 0.0:
            force = stiffness * pen
        return force

    return contact_force_ti


# made at its first import (the fast path's): commands that do not step load no Taichi
__getattr__ = kernel_twin(__name__, "contact_force_ti", _contact_force_twin)


def wire_height_at(v_nodes: np.ndarray, theta_nodes: np.ndarray, x_stations: np.ndarray,
                   element: int, xi: float) -> float:
    """Hermite interpolation of a nodal field (v, theta) inside an element."""
    h = x_stations[element + 1] - x_stations[element]
    n = hermite_shape(xi, h)
    ve = np.array([v_nodes[element], theta_nodes[element], v_nodes[element + 1],
                   theta_nodes[element + 1]])
    return float(n @ ve)
