"""Droppers: tension-only spring-damper links from the messenger to the contact wire.

Seed Eq. 11: ``f = f0 + kd (vm - vc) + cd (vm' - vc')``. A dropper whose force
would be negative is slack and carries exactly zero force (this is the
physical statement behind seed Eq. 12-14: Eq. 14 removes the dropper's terms at f = 0).
"""

import numpy as np

from .twins import kernel_twin


def dropper_linear_force(f0, kd, cd, stretch, stretch_rate):
    """Force of the dropper if it were taut (positive = tension), seed Eq. 11."""
    return f0 + kd * stretch + cd * stretch_rate


def _dropper_linear_force_twin():
    from ._taichi import ti

    @ti.func
    def dropper_linear_force_ti(f0: ti.f64, kd: ti.f64, cd: ti.f64, stretch: ti.f64,
                                stretch_rate: ti.f64) -> ti.f64:
        """``dropper_linear_force`` in a kernel (the same arithmetic, so the same bits)."""
        return f0 + kd * stretch + cd * stretch_rate

    return dropper_linear_force_ti


# made at its first import (the fast path's): commands that do not step load no Taichi
__getattr__ = kernel_twin(__name__, "dropper_linear_force_ti", _dropper_linear_force_twin)


def dropper_force(f0, kd, cd, stretch, stretch_rate):
    """Actual dropper tension: the Eq. 11 force when positive, zero when slack."""
    return np.maximum(dropper_linear_force(f0, kd, cd, stretch, stretch_rate), 0.0)


def is_slack(f0, kd, cd, stretch, stretch_rate):
    """True where the dropper would have to push, i.e. it has gone slack."""
    return dropper_linear_force(f0, kd, cd, stretch, stretch_rate) < 0.0
