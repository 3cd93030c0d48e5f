"""Supports: registration (steady) arms on the contact wire, brackets on the messenger.

Intermediate supports carry a steady arm (mass + spring on the CW displacement)
and a bracket (spring on the MW displacement). The line ends are anchors: both
wires pinned (vertical displacement fixed, rotation free).
"""

from __future__ import annotations

import numpy as np

from .mesh import CONTACT, MESSENGER, dof


def support_springs(support_stations: np.ndarray, arm_stiffness: float, bracket_stiffness: float,
                    has_messenger: bool) -> list[tuple[int, float]]:
    """(DOF, stiffness) of every intermediate support spring."""
    springs = []
    for s in support_stations[1:-1]:
        springs.append((int(dof(s, CONTACT)), arm_stiffness))
        if has_messenger:
            springs.append((int(dof(s, MESSENGER)), bracket_stiffness))
    return springs


def support_masses(support_stations: np.ndarray, arm_mass: float) -> list[tuple[int, float]]:
    """(DOF, mass) of every steady arm, lumped on the contact wire."""
    return [(int(dof(s, CONTACT)), arm_mass) for s in support_stations[1:-1]]


def anchor_dofs(support_stations: np.ndarray, n_stations: int, has_messenger: bool) -> list[int]:
    """DOFs fixed by the end anchors, and every messenger DOF when there is no messenger."""
    ends = [int(support_stations[0]), int(support_stations[-1])]
    fixed = [int(dof(s, CONTACT)) for s in ends]
    if has_messenger:
        fixed += [int(dof(s, MESSENGER)) for s in ends]
    else:
        for s in range(n_stations):
            fixed += [int(dof(s, MESSENGER)), int(dof(s, MESSENGER, True))]
    return sorted(fixed)
