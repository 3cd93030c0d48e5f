"""Reading a result file back: the same ``Results`` a run returns, from its HDF5 file."""

from __future__ import annotations

import logging
from pathlib import Path

import h5py

from .driver import Results
from .model import build_model
from .output import _SAMPLE_DATASETS, Writer

log = logging.getLogger(__name__)


def read_results(path: str | Path) -> Results:
    """The ``Results`` of a run from its result file (the model is rebuilt from the
    configuration the file records; statistics and plots work as on the returned object)."""
    case, _backend = Writer.stored_case(path)
    model = build_model(case)
    with h5py.File(path, "r") as f:
        samples = {name: f[where][()] for name, where in _SAMPLE_DATASETS.items()}
        forces = f["pantographs/step_contact_force"][()]
        attrs = f.attrs
        extras = {}
        if "sections" in f and "section_steps" in f["sections"].attrs:
            extras["section_steps"] = int(f["sections"].attrs["section_steps"])
            extras["row_steps"] = float(f["sections"].attrs["row_steps"])
        if "step_threads" in attrs:
            extras["threads"] = int(attrs["step_threads"])
        complete, message = bool(attrs["complete"]), str(attrs["message"])
    if not complete:  # (plot, export and compare say so too)
        log.warning("%s: an incomplete run (%s; %d of %d time steps): its figures cover only "
                    "what was computed; continue it with: taichi-ocl run --resume %s",
                    path, message, len(forces), model.n_steps, path)
    return Results(model, samples, forces, complete, message,
                   float(attrs.get("wall_time_s", 0.0)), 0.0, extras)
