"""Reading a result file back: the same ``Results`` a run returns, from its HDF5 file."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import h5py
import numpy as np

from .driver import Results
from .model import build_model
from .output import _SAMPLE_DATASETS, UNITS, InputError, Writer, inspect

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
        warnings = tuple(json.loads(attrs["warnings"])) if "warnings" in attrs else ()
    if not complete:  # (plot, export and compare say so too)
        log.warning("%s: an incomplete run (%s; up to step %d of %d): what it shows covers "
                    "only what was computed; continue it with: taichi-ocl run --resume %s",
                    path, message, max(len(forces) - 1, 0), model.n_steps, path)  # (the
        # forces of steps 0..n: "22001 of 116400" beside the interruption's "up to step 22000")
    results = Results(model, samples, forces, complete, message,
                      float(attrs.get("wall_time_s", 0.0)), 0.0, extras)
    results.warnings = warnings  # (what the run warned of, as simulate gave them)
    return results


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


def history_differences(original: Results, rerun: Results) -> list[str]:
    """How the histories of a rerun differ from those of the file it reran: one line per history
    that is not the same bit for bit over the steps and samples both hold (an interrupted
    original is compared over what it holds), its largest difference; empty when all agree."""
    out = []
    pairs = [("step_contact_force", original.step_contact_force, rerun.step_contact_force)]
    pairs += [(name, original.samples[name], rerun.samples[name]) for name in original.samples
              if name in rerun.samples]
    for name, a, b in pairs:
        a, b = np.asarray(a), np.asarray(b)
        rows = min(len(a), len(b))
        if a.shape[1:] != b.shape[1:]:
            out.append(f"{name}: other columns ({a.shape[1:]} against {b.shape[1:]})")
            continue
        a, b = a[:rows], b[:rows]
        if np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
            continue
        unit = UNITS.get(_SAMPLE_DATASETS.get(name, "pantographs/step_contact_force"), "1")
        with np.errstate(invalid="ignore"):
            diff = np.abs(a.astype(float) - b.astype(float))
        nan = np.isnan(a.astype(float)) != np.isnan(b.astype(float))
        largest = np.nanmax(diff) if np.isfinite(diff).any() else float("nan")
        where = f"largest difference {largest:.3g}" + ("" if unit == "1" else f" {unit}")
        if nan.any():
            where += f", NaN in one file only at {int(nan.sum())} entries"
        out.append(f"{name}: {where}")
    return out
