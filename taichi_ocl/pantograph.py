"""Lumped mass-spring-damper pantographs (seed Eq. 1-3, Fig. 2a).

Levels are numbered from the head (0) down. The spring and damper below level
i connect it to level i + 1, or to the roof for the lowest level. The roof
damper is one-way: its value depends on the direction of the lowest mass.
Matrices are padded to ``MAX_LEVELS`` with inert unit-mass levels so that the
solver handles 1, 2 and 3 levels alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import PantographConfig

MAX_LEVELS = 3


@dataclass(frozen=True)
class PantographModel:
    """What does not change for one pantograph during a run."""

    levels: int  #: number of real levels
    mass: np.ndarray  #: (3, 3) mass matrix, padded
    stiffness: np.ndarray  #: (3, 3) stiffness matrix, padded
    damping: np.ndarray  #: (3, 3) damping matrix without the roof damper
    roof_damping_up: float  #: roof damper while the lowest mass moves up (N s/m)
    roof_damping_down: float  #: roof damper while it moves down (N s/m)
    load: np.ndarray  #: (3,) constant forces: static uplift and aerodynamic force (N)
    static_contact_force: float  #: P0 + aerodynamic force (N)
    offset_m: float  #: distance behind the leading pantograph (m)

    @property
    def lowest(self) -> int:
        return self.levels - 1


def chain_matrices(values: tuple[float, ...]) -> np.ndarray:
    """Matrix of a chain of elements, each below one level, the last to ground."""
    n = len(values)
    a = np.zeros((MAX_LEVELS, MAX_LEVELS))
    for i, v in enumerate(values):
        a[i, i] += v
        if i + 1 < n:
            a[i + 1, i + 1] += v
            a[i, i + 1] -= v
            a[i + 1, i] -= v
    return a


def build_pantograph(cfg: PantographConfig, speed_km_h: float, offset_m: float) -> PantographModel:
    n = cfg.levels
    mass = np.eye(MAX_LEVELS)
    mass[:n, :n] = np.diag(cfg.masses_kg)
    stiffness = chain_matrices(cfg.stiffnesses_N_m)
    damping = chain_matrices(tuple(cfg.dampings_N_s_m[:-1]) + (0.0,))
    up = cfg.dampings_N_s_m[-1]
    down = up if cfg.roof_damping_down_N_s_m is None else cfg.roof_damping_down_N_s_m
    aero_level = cfg.aero_level if cfg.aero_level is not None else (1 if n > 1 else 0)
    load = np.zeros(MAX_LEVELS)
    load[n - 1] += cfg.static_force_N
    aero = cfg.aero_force(speed_km_h)
    load[aero_level] += aero
    return PantographModel(n, mass, stiffness, damping, up, down, load,
                           cfg.static_force_N + aero, offset_m)


def static_displacements(p: PantographModel) -> np.ndarray:
    """Level displacements in static equilibrium with contact force P0 + F_aero on the head.

    Displacements are measured from the unstretched springs; with a roof spring of
    zero stiffness the (free) rigid-body position is set to zero.
    """
    n = p.levels
    f = p.load.copy()
    f[0] -= p.static_contact_force
    q = np.zeros(MAX_LEVELS)
    q[:n] = np.linalg.lstsq(p.stiffness[:n, :n], f[:n], rcond=None)[0]
    return q


def receptance(p: PantographModel, frequency_hz, roof_damping: float | None = None):
    """Head displacement per unit head force, ``y_u / f_c`` (m/N), from the matrices."""
    n = p.levels
    c_roof = p.roof_damping_up if roof_damping is None else roof_damping
    out = []
    for f in np.atleast_1d(frequency_hz):
        w = 2.0 * np.pi * f
        c = p.damping.copy()
        c[n - 1, n - 1] += c_roof
        a = (p.stiffness - w**2 * p.mass + 1j * w * c)[:n, :n]
        rhs = np.zeros(n, dtype=complex)
        rhs[0] = 1.0
        out.append(np.linalg.solve(a, rhs)[0])
    return np.array(out)


def receptance_eq19(m_u, m_m, m_l, k_u, k_m, k_l, c_l, frequency_hz):
    """Seed Eq. 19: receptance of the 3-level pantograph with c_u = c_m = 0."""
    w = 2.0 * np.pi * np.asarray(frequency_hz, dtype=float)
    low = k_m + k_l + 1j * w * c_l - m_l * w**2
    num = (k_u + k_m - m_m * w**2) * low - k_m**2
    den = ((k_u - m_u * w**2) * (k_u + k_m - m_m * w**2) - k_u**2) * low \
        - k_m**2 * (k_u - m_u * w**2)
    return num / den
