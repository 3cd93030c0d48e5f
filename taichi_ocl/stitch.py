"""Stitch wires: a short tensioned wire at every intermediate support, clamped to the messenger
wire on both sides of it, carrying the droppers nearest the support.

Its nodes are the stations from one clamp to the other. At a clamp it shares the messenger
wire's vertical displacement (a pin: its own rotation); between the clamps every node has its
own displacement and rotation. These DOFs are numbered after the section's four per station,
so the stitch droppers' upper ends are the stitch wire's DOFs. Each element is a tensioned
Hermite beam, like the other wires (seed Eq. 4, 5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .elements import beam_consistent_load, beam_mass, beam_stiffness
from .mesh import DOFS_PER_STATION, MESSENGER, Stations, dof


@dataclass(frozen=True)
class StitchLayout:
    """The stitch wires of one tension section in its numbering."""

    n_extra: int  #: DOFs after the 4 per station
    elements: np.ndarray  #: (n_elements, 4) DOFs of every stitch element (v, th, v, th)
    lengths: np.ndarray  #: (n_elements,) element lengths (m)
    node_v: np.ndarray  #: displacement DOF of every stitch node (clamps: the messenger's)
    node_th: np.ndarray  #: rotation DOF of every stitch node
    node_station: np.ndarray  #: station of every stitch node
    left_clamps: np.ndarray  #: station of every stitch wire's first clamp
    upper: np.ndarray  #: upper-end DOF of every dropper (the messenger's, or the stitch's)


def clamp_points(section) -> tuple[float, ...]:
    """Positions of the stitch wires' clamps along the section (m), two per intermediate
    support."""
    sw = section.stitch_wire
    if sw is None:
        return ()
    starts = section.span_starts()
    half = 0.5 * sw.length_m
    return tuple(x for s in starts[1:] for x in (s - half, s + half))


def layout(section, st: Stations) -> StitchLayout | None:
    """Numbering of the section's stitch wires (None without one)."""
    upper = np.asarray(dof(st.dropper, MESSENGER), dtype=np.int64)
    sw = section.stitch_wire
    if sw is None:
        return None
    base = DOFS_PER_STATION * st.n
    half = 0.5 * sw.length_m
    nxt = base
    elements, lengths, node_v, node_th, node_station, left = [], [], [], [], [], []
    for s in st.support[1:-1]:
        xs = st.x[s]
        a = int(np.argmin(np.abs(st.x - (xs - half))))
        b = int(np.argmin(np.abs(st.x - (xs + half))))
        v, th = {}, {}
        left.append(a)
        for j in range(a, b + 1):
            if j in (a, b):
                v[j] = dof(j, MESSENGER)
            else:
                v[j], nxt = nxt, nxt + 1
            th[j], nxt = nxt, nxt + 1
            node_v.append(v[j])
            node_th.append(th[j])
            node_station.append(j)
        for j in range(a, b):
            elements.append((v[j], th[j], v[j + 1], th[j + 1]))
            lengths.append(st.x[j + 1] - st.x[j])
        hanging = (st.dropper > a) & (st.dropper < b)
        upper[hanging] = [v[int(j)] for j in st.dropper[hanging]]
    ints = [np.array(x, dtype=np.int64) for x in (node_v, node_th, node_station, left)]
    return StitchLayout(nxt - base, np.array(elements, dtype=np.int64), np.array(lengths),
                        *ints[:3], ints[3], upper)


def band_order(lay: StitchLayout, n_stations: int) -> np.ndarray:
    """The section's DOFs in an order along the line (row r holds DOF ``order[r]``) in which its
    matrices are banded with half-bandwidth 7 (``banded.STITCHED_HB``) (numbered as above, the
    stitch wires' DOFs come after every station's and the band is the whole section).

    Station by station: contact wire (v, th), messenger wire (v, th), then the stitch wire's own
    DOFs there (v, th; a clamp has th only). At a stitch wire's first clamp the messenger's th
    comes before its v: the stitch wire's first element joins that v to the next node's stitch
    DOFs, which are then 7 rows on (8 the other way round)."""
    base = DOFS_PER_STATION * n_stations
    station = np.concatenate([np.repeat(np.arange(n_stations), DOFS_PER_STATION),
                              np.zeros(lay.n_extra, dtype=np.int64)])
    rank = np.concatenate([np.tile(np.arange(DOFS_PER_STATION), n_stations),
                           np.zeros(lay.n_extra, dtype=np.int64)])
    first = lay.left_clamps
    mv, mt = dof(first, MESSENGER), dof(first, MESSENGER, rotation=True)
    rank[mv], rank[mt] = 3, 2
    own = lay.node_v >= base  # the nodes between the clamps have a displacement of their own
    station[lay.node_v[own]], rank[lay.node_v[own]] = lay.node_station[own], 4
    station[lay.node_th], rank[lay.node_th] = lay.node_station, 5
    return np.lexsort((rank, station))


def rotations(lay: StitchLayout | None, n_stations: int) -> np.ndarray:
    """Which of the section's DOFs are rotations."""
    rot = np.tile([False, True], 2 * n_stations)
    if lay is None:
        return rot
    extra = np.zeros(lay.n_extra, dtype=bool)
    extra[lay.node_th - DOFS_PER_STATION * n_stations] = True
    return np.concatenate([rot, extra])


def assemble(lay: StitchLayout, sw, n_dof: int) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Mass and stiffness of the stitch wires in the section's numbering."""
    rows, cols, mv, kv = [], [], [], []
    for idx, h in zip(lay.elements, lay.lengths, strict=True):
        me = beam_mass(sw.linear_density_kg_m, h)
        ke = beam_stiffness(sw.tension_N, sw.bending_stiffness_N_m2, h)
        r, c = np.meshgrid(idx, idx, indexing="ij")
        rows.append(r.ravel())
        cols.append(c.ravel())
        mv.append(me.ravel())
        kv.append(ke.ravel())
    if not rows:
        z = sp.csr_matrix((n_dof, n_dof))
        return z, z
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    m = sp.coo_matrix((np.concatenate(mv), (rows, cols)), shape=(n_dof, n_dof)).tocsr()
    k = sp.coo_matrix((np.concatenate(kv), (rows, cols)), shape=(n_dof, n_dof)).tocsr()
    return m, k


def weight_load(lay: StitchLayout, weight_per_length: float, n_dof: int) -> np.ndarray:
    """Consistent nodal loads of the stitch wires' weight (N/m) in the section's numbering."""
    f = np.zeros(n_dof)
    for idx, h in zip(lay.elements, lay.lengths, strict=True):
        np.add.at(f, idx, beam_consistent_load(-weight_per_length, h))
    return f
