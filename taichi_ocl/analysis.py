"""Contact-force statistics (EN 50317 / EN 50367 quantities) and filtering."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .filters import lowpass
from .kinds import Supply

SUPPLY_OFFSET_N = {Supply.AC: 70.0, Supply.DC_3KV: 110.0, Supply.DC_1_5KV: 140.0}


__all__ = ["ContactStatistics", "contact_statistics", "en50367_target_mean", "lowpass"]


def en50367_target_mean(speed_km_h: float, supply: str = "AC") -> float:
    """EN 50367 target mean contact force ``0.00097 v^2 + c`` (N), v in km/h."""
    return float(0.00097 * speed_km_h**2 + SUPPLY_OFFSET_N[supply])  # (a plain float, as shown)


@dataclass(frozen=True)
class ContactStatistics:
    """Statistics of one pantograph's contact force over the analysed stretch (EN 50317 /
    EN 50367 quantities), from the force at every time step filtered 0 to
    ``analysis.filter_cutoff_Hz`` (zero phase), not from the output's distance samples.

    ``mean_N``, ``std_N``: mean Fm and standard deviation σ of the filtered force (N);
    ``mean_plus_3std_N``, ``mean_minus_3std_N``: Fm ± 3σ (N); ``max_N``, ``min_N``: the actual
    maximum and minimum of the filtered force (N); ``contact_loss_percent``: the share of time
    steps with zero unfiltered force (%); ``max_uplift_at_supports_mm``: the contact wire's
    largest uplift at the steady arms of the stretch in the whole run while this pantograph was
    the nearest to the support (mm, where the samples' ``support_uplift`` is in m; with one
    pantograph, the whole run's; NaN without a support in the stretch); ``target_mean_N``: the
    EN 50367 target at the speed and supply (N); ``samples``: the time steps the statistics
    count (at 1 ms, some 1 700 for 120 m at 250 km/h), not the output's distance samples;
    ``covered_from_m``, ``covered_to_m``, ``covered_percent``: the part of the stretch the
    pantograph travelled over in the steps computed (m, and % of the stretch's length): the
    stretch itself, 100 %, for a run that passed it whole; less for a run stopped on it, or one
    that starts or ends inside it (its statistics are of that part only).
    """

    mean_N: float  #: mean contact force Fm of the filtered force (N)
    std_N: float  #: its standard deviation σ (N; of the population: over n, not n - 1)
    mean_plus_3std_N: float  #: Fm + 3σ (N)
    mean_minus_3std_N: float  #: Fm - 3σ (N)
    max_N: float  #: actual maximum of the filtered force (N)
    min_N: float  #: actual minimum of the filtered force (N)
    contact_loss_percent: float  #: share of time steps with zero (unfiltered) force (%)
    #: largest CW uplift at the steady arms in the stretch while this pantograph was the nearest
    max_uplift_at_supports_mm: float  #: (mm)
    target_mean_N: float  #: EN 50367 target for the speed and supply (N)
    samples: int  #: time steps in the stretch (not the output's distance samples)
    covered_from_m: float  #: where in the stretch the counted steps begin (m; its start if whole)
    covered_to_m: float  #: where they end (m; the stretch's end if the run passed it)
    covered_percent: float  #: the share of the stretch's length they cover (%; 100 if whole)

    def as_dict(self) -> dict:
        return asdict(self)


def uplift_by_nearest(uplift: np.ndarray, position: np.ndarray, support_x: np.ndarray,
                      block: int = 4096) -> np.ndarray:
    """(P, supports): the largest uplift of each support (samples, supports) while each
    pantograph was the nearest to it, from the pantographs' positions (samples, P); -inf where
    none was (as the EN 50318:2018 report gives the uplift of each pantograph). A tie goes to
    the lower index. In blocks of samples, one pantograph at a time: a (samples, P, supports)
    array of distances took 371 MB and 5 s for the 10 km line's sections (a review)."""
    n_p = position.shape[1]
    out = np.full((n_p, uplift.shape[1]), -np.inf)
    for a in range(0, len(uplift), block):
        up, pos = uplift[a:a + block], position[a:a + block]
        best = np.full(up.shape, np.inf)
        who = np.zeros(up.shape, dtype=np.intp)
        for p in range(n_p):
            d = np.abs(pos[:, p, None] - support_x[None, :])
            closer = d < best
            best = np.where(closer, d, best)
            who[closer] = p
        for p in range(n_p):
            np.maximum(out[p], np.where(who == p, up, -np.inf).max(axis=0, initial=-np.inf),
                       out=out[p])
    return out


def contact_statistics(position: np.ndarray, force: np.ndarray, fs: float,
                       stretch: tuple[float, float], cutoff: float,
                       support_x: np.ndarray, support_uplift: np.ndarray,
                       speed_km_h: float, supply: str,
                       filtered: np.ndarray | None = None) -> ContactStatistics:
    """Statistics of a force history sampled at ``fs`` (Hz), restricted to the analysed
    stretch (from-to, m).

    The filter is applied to the whole history before cutting the stretch, so the
    stretch carries no filter edge effects; ``filtered``: that filtered history, if the
    caller has it already.
    """
    if filtered is None:
        filtered = lowpass(force, fs, cutoff)
    inside = (position >= stretch[0]) & (position <= stretch[1])
    if not np.any(inside):
        raise ValueError(f"no sample of the pantograph lies in the analysed stretch {stretch}")
    f = filtered[inside]
    mean, std = float(f.mean()), float(f.std())
    loss = 100.0 * float(np.mean(force[inside] <= 0.0))
    sup = (support_x >= stretch[0]) & (support_x <= stretch[1])
    uplift = float(support_uplift[:, sup].max()) * 1e3 if np.any(sup) and len(support_uplift) \
        else float("nan")
    if uplift == -np.inf:  # (no sample of a support in the stretch came to this pantograph)
        uplift = float("nan")
    # (the stretch's own ends where the pantograph was on both sides of them: a run that
    # passed it is counted whole, not from its first step inside, a fraction of a step on)
    where = position[inside]
    # (within one sample's travel of an end is the end: a run to where the stretch ends stops
    # a fraction of a step short of it, its steps counted down; it warned of part of the
    # stretch only, 99.98 %, a newcomer's trial)
    gap = float(np.max(np.abs(np.diff(position)))) if len(position) > 1 else 0.0
    tol = max(1e-6, gap * (1.0 + 1e-9))
    lo = stretch[0] if np.any(position < stretch[0]) or where.min() - stretch[0] < tol \
        else float(where.min())
    hi = stretch[1] if np.any(position > stretch[1]) or stretch[1] - where.max() < tol \
        else float(where.max())
    covered = 100.0 * (hi - lo) / (stretch[1] - stretch[0]) if stretch[1] > stretch[0] else 100.0
    return ContactStatistics(mean, std, mean + 3 * std, mean - 3 * std, float(f.max()),
                             float(f.min()), loss, uplift, en50367_target_mean(speed_km_h, supply),
                             int(inside.sum()), float(lo), float(hi), float(covered))
