"""Reading a result file back: the same ``Results`` a run returns, from its HDF5 file."""

from __future__ import annotations

import logging
from pathlib import Path

import h5py

from .driver import Results
from .model import build_model
from .output import _SAMPLE_DATASETS, InputError, Writer, inspect

log = logging.getLogger(__name__)


def read_results(path: str | Path, purpose: str | None = None) -> Results:
    """The ``Results`` of a run from its result file (the model is rebuilt from the
    configuration the file records; statistics and plots work as on the returned object).

    With a ``purpose`` ("plot", "export", ...), a file that holds no time step (a run stopped
    before its first) is refused with ``NoSteps`` (an ``InputError``) that says so and how to
    continue it, instead of empty figures and tables."""
    if purpose is not None:
        _refuse_if_empty(path, purpose)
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
        log.warning("%s: an incomplete run (%s; up to step %d of %d): what it shows covers "
                    "only what was computed; continue it with: taichi-ocl run --resume %s",
                    path, message, max(len(forces) - 1, 0), model.n_steps, path)  # (the
        # forces of steps 0..n: "22001 of 116400" beside the interruption's "up to step 22000")
    return Results(model, samples, forces, complete, message,
                   float(attrs.get("wall_time_s", 0.0)), 0.0, extras)


class NoSteps(InputError):
    """A result file that holds no time step (its run stopped before its first)."""


def _refuse_if_empty(path: str | Path, purpose: str) -> None:
    info = inspect(path)  # (InputError if not a result file)
    with h5py.File(path, "r") as f:
        steps = len(f["pantographs/step_contact_force"])
    if steps <= 1 and not info.complete:  # (the first entry is the state at t = 0; a run
        # stopped as its kernels were ready holds it alone: its plot was empty, exit 0)
        raise NoSteps(f"{path}: no time step computed yet, nothing to {purpose} (the file "
                         f"says: {info.message}); continue the run with: taichi-ocl run --resume "
                         f"{path}")
