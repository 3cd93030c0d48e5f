"""Stations along the line and the assembly of the two wires.

Both wires share the stations (nodes at the same x). DOFs are numbered along the
line, four per station: ``[CW v, CW theta, MW v, MW theta]``, so the assembled
matrices are banded with half-bandwidth 5 (the dropper couples CW v and MW v of
one station).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .elements import beam_consistent_load, beam_mass, beam_stiffness

DOFS_PER_STATION = 4
HALF_BANDWIDTH = 5
CONTACT, MESSENGER = 0, 1


def dof(station: int | np.ndarray, wire: int, rotation: bool = False) -> int | np.ndarray:
    """Global DOF index of a wire's displacement (or rotation) at a station."""
    return DOFS_PER_STATION * station + 2 * wire + (1 if rotation else 0)


@dataclass(frozen=True)
class Stations:
    """Node positions and the stations of supports and droppers."""

    x: np.ndarray  #: station positions along the line (m)
    support: np.ndarray  #: station index of every support, ends included
    dropper: np.ndarray  #: station index of every dropper, in line order
    dropper_span: np.ndarray  #: span index of every dropper

    @property
    def n(self) -> int:
        return len(self.x)

    def element_lengths(self) -> np.ndarray:
        return np.diff(self.x)


def build_stations(span_lengths: tuple[float, ...],
                   dropper_layouts: tuple[tuple[float, ...], ...], max_element_length: float,
                   points: tuple[float, ...] = ()) -> Stations:
    """Nodes at every support, dropper and extra point (a stitch wire's clamps); gaps split
    into equal elements <= max length.

    ``dropper_layouts[s]`` lists the droppers of span s from its first support.
    """
    keys = []
    x0 = 0.0
    for s, length in enumerate(span_lengths):
        keys.append((x0, "support", s))
        keys += [(x0 + d, "dropper", s) for d in dropper_layouts[s]]
        x0 += length
    keys.append((x0, "support", len(span_lengths) - 1))
    if points:
        keys = sorted(keys + [(float(p), "point", -1) for p in points], key=lambda k: k[0])
    xs, support, dropper, dspan = [], [], [], []
    for k, (xk, kind, span) in enumerate(keys):
        if k > 0:
            gap = xk - keys[k - 1][0]
            n_el = max(1, math.ceil(gap / max_element_length - 1e-9))
            x_prev = keys[k - 1][0]
            xs += [x_prev + gap * j / n_el for j in range(1, n_el)]
        if kind == "support":
            support.append(len(xs))
        elif kind == "dropper":
            dropper.append(len(xs))
            dspan.append(span)
        xs.append(xk)
    return Stations(np.array(xs), np.array(support, dtype=np.int64),
                    np.array(dropper, dtype=np.int64), np.array(dspan, dtype=np.int64))


def assemble_wire(x: np.ndarray, wire: int, tension: float, linear_density: float,
                  bending_stiffness: float, n_dof: int) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Mass and stiffness of one wire over all elements, in global numbering.

    A mesh has few distinct element lengths: each element matrix is computed once per length
    (the same values as element by element) and the entries listed element by element, row by
    row, as the element loop listed them."""
    lengths, which = np.unique(np.diff(x), return_inverse=True)
    me = np.array([beam_mass(linear_density, h) for h in lengths]).reshape(-1, 4, 4)
    ke = np.array([beam_stiffness(tension, bending_stiffness, h) for h in lengths]
                  ).reshape(-1, 4, 4)
    e = np.arange(len(which))
    idx = np.stack([dof(e, wire), dof(e, wire, True), dof(e + 1, wire), dof(e + 1, wire, True)],
                   axis=1)
    rows = np.repeat(idx, 4, axis=1).ravel()
    cols = np.tile(idx, (1, 4)).ravel()
    mvals, kvals = me[which].ravel(), ke[which].ravel()
    shape = (n_dof, n_dof)
    m = sp.coo_matrix((mvals, (rows, cols)), shape=shape).tocsr()
    k = sp.coo_matrix((kvals, (rows, cols)), shape=shape).tocsr()
    return m, k


def wire_weight_load(x: np.ndarray, wire: int, weight_per_length: float, n_dof: int) -> np.ndarray:
    """Consistent nodal loads of a uniform downward weight (N/m) on one wire."""
    f = np.zeros(n_dof)
    lengths, which = np.unique(np.diff(x), return_inverse=True)  # once per element length
    load = np.array([beam_consistent_load(-weight_per_length, h) for h in lengths]).reshape(-1, 4)
    e = np.arange(len(which))
    idx = np.stack([dof(e, wire), dof(e, wire, True), dof(e + 1, wire), dof(e + 1, wire, True)],
                   axis=1)
    np.add.at(f, idx.ravel(), load[which].ravel())  # element by element, as a loop adds
    return f


def locate(x_stations: np.ndarray, xp: float) -> tuple[int, float]:
    """Element index and local coordinate xi in [0, 1] of a point on the line."""
    e = int(np.clip(np.searchsorted(x_stations, xp, side="right") - 1, 0, len(x_stations) - 2))
    h = x_stations[e + 1] - x_stations[e]
    return e, float((xp - x_stations[e]) / h)


def to_band(a: sp.spmatrix, half_bandwidth: int = HALF_BANDWIDTH) -> np.ndarray:
    """Lower band storage ``band[i, k] = A[i, i - k]`` of a symmetric matrix."""
    a = sp.csr_matrix(a)
    n = a.shape[0]
    band = np.zeros((n, half_bandwidth + 1))
    coo = a.tocoo()
    k = coo.row - coo.col
    if np.any(np.abs(k) > half_bandwidth):
        raise ValueError("matrix is wider than the band")
    low = k >= 0
    np.add.at(band, (coo.row[low], k[low]), coo.data[low])
    return band
