"""The seed paper's studies (Cho 2008), each reproduced by one function, plotted by another.

``taichi-ocl paper FIGURE`` (or ``all``) writes ``reports/paper/<figure>.png`` and
``<figure>.json`` (the numbers behind the plot). Computing and plotting are apart: a study
function (``fig14()``, registered in ``STUDIES``) only computes and returns a ``Study``, its
numbers (``.numbers``, the JSON) and the curves of its figure (``.curves``); the function of the
same name in ``plots`` (registered in ``PLOTS``; Table 4 has no figure) draws that ``Study`` into
a matplotlib figure. ``reproduce`` runs both. The tests check the same numbers the report shows,
and neither importing the package nor computing a study imports matplotlib.

The seed does not publish its Korean tilting pantograph: the studies on the Honam line use
the DSA380 3-mass pantograph (docs/provenance.md) instead, so forces and displacements are
compared by trend and feature (peak positions, slack intervals, orderings), not by value.

One module per topic: ``waves``, ``moving_mass``, ``pantograph``, ``catenary``,
``reflection``, ``stop_bands``; what they share is in ``common``; the figures in ``plots``.
"""

from __future__ import annotations

import contextlib
import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import plots
from .catenary import fig8, fig11, fig12, fig13, fig14, fig16
from .common import (
    BEAM_EI,
    BEAM_RHO,
    BEAM_T,
    DSA380,
    L1,
    L2,
    L3,
    NO_DAMPING,
    Study,
    _save,
    beam_line,
    honam_case,
)
from .moving_mass import MOVING_MASS, fig6, moving_mass_run, reflection_peaks
from .pantograph import fig7, simulated_receptance
from .reflection import eq20, fig15, reflection_coefficient, table4
from .stop_bands import bloch_bands, fig10, in_pass_band
from .waves import (
    fig4,
    front_speed,
    modal_acceleration,
    onset,
    phase_speed,
    step_load_run,
    stft_magnitude,
    table3,
    wave_train,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

log = logging.getLogger(__name__)

__all__ = [
    "BEAM_EI", "BEAM_RHO", "BEAM_T", "DSA380", "L1", "L2", "L3", "MOVING_MASS", "NO_DAMPING",
    "PLOTS", "STUDIES", "Study", "beam_line", "bloch_bands", "eq20", "fig10", "fig11", "fig12",
    "fig13", "fig14", "fig15", "fig16", "fig4", "fig6", "fig7", "fig8", "front_speed", "honam_case",
    "in_pass_band", "modal_acceleration", "moving_mass_run", "onset", "phase_speed",
    "reflection_coefficient", "reflection_peaks", "reproduce", "simulated_receptance",
    "step_load_run", "stft_magnitude", "summary", "table3", "table4",
    "wave_train"
]


STUDIES: dict[str, Callable[[], Study]] = {
    "fig4": fig4, "table3": table3, "fig6": fig6, "fig7": fig7, "fig8": fig8, "fig10": fig10, "fig11": fig11,
    "fig12": fig12, "fig13": fig13, "fig14": fig14, "table4": table4, "fig15": fig15,
    "fig16": fig16,
}

#: the figure of each study that has one (the seed's Table 4 is a table only)
PLOTS: dict[str, Callable[[Study], Figure]] = {
    "fig4": plots.fig4, "table3": plots.table3, "fig6": plots.fig6, "fig7": plots.fig7,
    "fig8": plots.fig8, "fig10": plots.fig10, "fig11": plots.fig11, "fig12": plots.fig12,
    "fig13": plots.fig13, "fig14": plots.fig14, "fig15": plots.fig15, "fig16": plots.fig16,
}


def _finite(obj):
    """Plain JSON: numpy scalars to floats, NaN (not measurable) to null."""
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return None if not np.isfinite(obj) else float(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _brief(value, depth: int = 0) -> str:
    """A number, a short list or a nested dict, readable in a terminal."""
    if isinstance(value, dict):
        pad = "  " * (depth + 1)
        return "".join(f"\n{pad}{k}:{'' if isinstance(v, dict) else ' '}{_brief(v, depth + 1)}"
                       for k, v in value.items())
    if isinstance(value, (list, tuple)):
        if len(value) <= 6 and all(not isinstance(v, (list, dict)) for v in value):
            return "[" + ", ".join(_brief(v) for v in value) + "]"
        return f"{len(value)} values (in the JSON)"
    if isinstance(value, (float, np.floating)):
        return f"{value:.4g}"
    return str(value)


def summary(name: str, numbers: dict) -> str:
    """The numbers of a study as indented lines (the JSON holds them in full)."""
    return f"{name}:{_brief(numbers)}"


class _Counter(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.count = 0

    def emit(self, record) -> None:
        self.count += 1


class _Once(logging.Filter):
    """Lets a warning of the package through once (a study's runs repeated each: 10 lines of 3
    warnings, a newcomer's trial); other records pass."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: dict[str, logging.LogRecord] = {}  #: each text's first record (one filter
        # of several handlers sees a record once for each)

    def filter(self, record) -> bool:
        if record.levelno < logging.WARNING or not record.name.startswith("taichi_ocl"):
            return True
        return self.seen.setdefault(record.getMessage(), record) is record


@contextlib.contextmanager
def _warnings_counted():
    """The warnings taichi-ocl logs meanwhile, each shown and counted once."""
    counter = _Counter()
    counter.addFilter(_Once())
    shown, handlers = _Once(), list(logging.getLogger().handlers)
    for h in handlers:
        h.addFilter(shown)
    ours = logging.getLogger("taichi_ocl")
    ours.addHandler(counter)
    try:
        yield counter
    finally:
        ours.removeHandler(counter)
        for h in handlers:
            h.removeFilter(shown)


def reproduce(name: str, out_dir: str | Path = "reports/paper") -> dict:
    """Run one study (or 'all'), write its PNG (if it has a figure) and JSON; returns the
    numbers."""
    import time

    from ..driver import progress_log

    out = Path(out_dir)
    names = list(STUDIES) if name == "all" else [name]
    result = {}
    for n in names:
        if n not in STUDIES:
            raise KeyError(f"unknown study '{n}'; choose one of {', '.join(STUDIES)} or 'all'")
    if len(names) > 1:  # the warnings come first, each study's note after them: said at once
        progress_log.info("%d studies; they use the paper's own settings, some on purpose beyond "
                          "a design's limits: the warnings they print are expected (each study "
                          "counts its own)", len(names))
    for k, n in enumerate(names, 1):
        progress_log.info("study %s (%d of %d) ...", n, k, len(names))
        t0 = time.perf_counter()
        with _warnings_counted() as warned:
            study = STUDIES[n]()
        if warned.count:  # said only where they came (every study said it: a newcomer's trial)
            progress_log.info("  (%s uses the paper's own settings, some on purpose beyond a "
                              "design's limits: the %d warning%s above %s expected)", n,
                              warned.count, "s" * (warned.count != 1),
                              "are" if warned.count != 1 else "is")
        nums = study.numbers
        if n in PLOTS:
            _save(PLOTS[n](study), out, n)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{n}.json").write_text(json.dumps(_finite(nums), indent=2))
        result[n] = nums
        progress_log.info("  %s done (%.0f s)", n, time.perf_counter() - t0)
    return result
