"""What the studies share: what a study returns, the Honam case, simple beams, running a case,
saving a plot."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import BUNDLED, Case, load_case
from ..variants import with_values

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Study:
    """What a study computes: the numbers it reports (``<study>.json``) and the curves its
    plot draws (arrays, or dicts and tuples of them, by name)."""

    numbers: dict
    curves: dict = field(default_factory=dict)

# seed Fig. 3a: the pre-tensioned beam
L1, L2, L3 = 95.0, 40.0, 265.0
BEAM_T, BEAM_RHO, BEAM_EI = 12000.0, 0.987, 130.0


NO_DAMPING = {"model": "rayleigh", "mass_coefficient": 0.0, "stiffness_coefficient": 0.0}


DSA380 = (7.12, 6.0, 5.8, 9430.0, 14100.0, 0.1, 70.0)  # m_u, m_m, m_l, k_u, k_m, k_l, c_l


def _simulate(case: Case):
    from ..driver import simulate, tabulated_runs

    with tabulated_runs():
        return simulate(case)


def beam_line(length: float, damping: dict | None = None, **wire) -> dict:
    """A single pinned-pinned tensioned beam with the seed's contact-wire data."""
    cw = {"tension_N": BEAM_T, "linear_density_kg_m": BEAM_RHO,
          "bending_stiffness_N_m2": BEAM_EI, "damping": damping or NO_DAMPING}
    cw.update(wire)
    return {"n_spans": 1, "span_length_m": length, "contact_wire": cw}


def honam_case(speed_km_h: float, static_force_N: float = 70.0, **changes) -> Case:
    """The Honam line with the DSA380 at a speed (the seed's Sec. 3-4 studies)."""
    base = load_case(BUNDLED / "honam_dsa380_160.toml")
    values = {"run.train.speed_km_h": speed_km_h, "pantographs[0].static_force_N": static_force_N}
    values.update(changes)
    return with_values(base, values)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: Path, name: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{name}.png", dpi=110)
    _pyplot().close(fig)


def _source(study: str) -> str:
    """What a study's cases are called in messages and result files."""
    return f"paper: {study}"


HONAM_SPAN = 50.0


MID_SPAN_START = 250.0  #: span 6 of the 10-span Honam model: the studied span


HONAM_CW = {"tension_N": 12000.0, "linear_density_kg_m": 0.987, "bending_stiffness_N_m2": 130.0}


def _strip(line) -> dict:
    """A line's [line] table without the keys left at None."""
    from ..variants import _strip_none

    return _strip_none(line.to_table())


def _intervals(flags: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) times of the runs where flags is true."""
    edges = np.diff(np.concatenate([[0], flags.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(t[a]), float(t[b])) for a, b in zip(starts, ends, strict=True)]
