"""Run a case end to end: build the model, step it, stream the output, compute statistics."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import reference
from .analysis import ContactStatistics, contact_statistics
from .config import Case, load_case
from .model import Model, build_model, range_warnings
from .recording import sample_columns, sample_row, split_samples

log = logging.getLogger(__name__)


CONTACT_LOSS_WARNING_PERCENT = 0.1  #: warn above this share of contact loss


class SimulationError(RuntimeError):
    """The run stopped on numerical trouble; what was computed is kept."""


@dataclass
class Results:
    """Histories of a run (samples at the output interval; contact force at every step)."""

    model: Model
    samples: dict[str, np.ndarray]
    step_contact_force: np.ndarray  #: (n_steps + 1, P)
    complete: bool = True
    message: str = ""
    wall_time_s: float = 0.0  #: whole run, setup and compilation included
    stepping_time_s: float = 0.0  #: time stepping only
    extras: dict = field(default_factory=dict)

    @property
    def step_time(self) -> np.ndarray:
        return np.arange(len(self.step_contact_force)) * self.model.hht.dt

    def statistics(self) -> list[ContactStatistics]:
        m = self.model
        an = m.case.run.analysis
        t = self.step_time
        sup_x = m.stations.x[m.support_cw // 4]
        out = []
        for p in range(m.n_pantographs):
            pos = m.start_position + m.speed * t - m.pantographs[p].offset_m
            out.append(contact_statistics(pos, self.step_contact_force[:, p], 1.0 / m.hht.dt,
                                          m.section, an.filter_cutoff_Hz, sup_x,
                                          self.samples["support_uplift"],
                                          m.case.run.train.speed_km_h, an.supply))
        return out


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="step", desc="simulating", leave=True)


def simulate(case: Case | Model | str | Path, *, output: str | Path | None = None,
             backend: str | None = None, progress: bool = False,
             chunk_steps: int | None = None) -> Results:
    """Run a case; stream the histories to ``output`` (HDF5) if given."""
    import time

    if isinstance(case, (str, Path)):
        case = load_case(case)
    model = case if isinstance(case, Model) else build_model(case)
    for text in range_warnings(model):
        log.warning("%s: %s", model.case.source, text)
    run = model.case.run
    backend = backend or run.solver.backend
    chunk = chunk_steps or run.solver.steps_per_launch
    writer = None
    if output is not None:
        from .output import Writer
        writer = Writer(output, model, backend)
    bar = _progress(model.n_steps, progress)
    t0 = time.perf_counter()
    rows, forces, message, complete = [], [], "", True
    timing = {"stepping": 0.0}
    try:
        if backend == "taichi":
            rows, forces, message = _run_taichi(model, chunk, writer, bar, timing)
        else:
            rows, forces, message = _run_reference(model, chunk, writer, bar, timing)
        complete = not message
    except KeyboardInterrupt:
        complete, message = False, "interrupted"
        raise
    finally:
        wall = time.perf_counter() - t0
        if bar is not None:
            bar.close()
        results = Results(model, split_samples(model, np.concatenate(rows) if rows else
                                               np.zeros((0, sum(sample_columns(model).values())))),
                          np.concatenate(forces) if forces else np.zeros((0, model.n_pantographs)),
                          complete, message, wall, timing["stepping"])
        if writer is not None:
            stats = None
            if complete:
                try:
                    stats = results.statistics()
                except ValueError as exc:
                    log.warning("statistics not computed: %s", exc)
                for p, s in enumerate(stats or []):
                    if s.contact_loss_percent > CONTACT_LOSS_WARNING_PERCENT:
                        log.warning("pantograph %d loses contact %.2f %% of the time in the "
                                    "analysed section", p, s.contact_loss_percent)
            writer.close(complete, message, stats, wall)
    if message:
        raise SimulationError(message)
    return results


def _run_taichi(model: Model, chunk: int, writer, bar, timing: dict):
    import time

    from . import runtime
    from .taichi_solver import make_solver

    runtime.init()
    solver = make_solver(model, chunk)
    solver.advance(0)  # compiles the step kernel outside the timed stepping
    rows, forces = [], []
    first_rows, first_f = solver.initial_sample()
    rows.append(first_rows)
    forces.append(first_f)
    if writer is not None:
        writer.append(first_rows, first_f)
    message = ""
    remaining = model.n_steps
    while remaining > 0:
        n = min(chunk, remaining)
        t0 = time.perf_counter()
        r, f = solver.advance(n)
        timing["stepping"] += time.perf_counter() - t0
        rows.append(r)
        forces.append(f)
        if writer is not None:
            writer.append(r, f)
        remaining -= n
        if bar is not None:
            bar.update(len(f))
        message = _check(model, solver.error, r, f)
        if message:
            break
    return rows, forces, message


def _run_reference(model: Model, chunk: int, writer, bar, timing: dict):
    import time

    t0 = time.perf_counter()
    state = reference.initial_state(model)
    rows = [sample_row(model, state)[None]]
    forces = [reference.contact_forces(model, state.v, state.flags, 0.0)[None]]
    if writer is not None:
        writer.append(rows[0], forces[0])
    buf_r, buf_f = [], []
    message = ""
    for _ in range(model.n_steps):
        state = reference.step(model, state)
        buf_f.append(reference.contact_forces(model, state.v, state.flags,
                                              state.step * model.hht.dt))
        if state.step % model.sample_every == 0:
            buf_r.append(sample_row(model, state))
        if len(buf_f) == chunk or state.step == model.n_steps:
            r = np.array(buf_r).reshape(len(buf_r), -1)
            f = np.array(buf_f).reshape(len(buf_f), -1)
            rows.append(r)
            forces.append(f)
            if writer is not None:
                writer.append(r, f)
            if bar is not None:
                bar.update(len(f))
            buf_r, buf_f = [], []
            message = _check(model, (0, -1), r, f)
            if message:
                break
    timing["stepping"] = time.perf_counter() - t0
    return rows, forces, message


def _check(model: Model, error: tuple[int, int], rows: np.ndarray, forces: np.ndarray) -> str:
    """Message describing numerical trouble in the last chunk, or ''."""
    code, step = error
    if code == 1:
        return (f"more than the supported number of simultaneously slack droppers at t = "
                f"{step * model.hht.dt:.4f} s")
    if code == 2:
        t = step * model.hht.dt
        x = model.start_position + model.speed * t
        return (f"dropper/contact states did not settle within {model.max_iterations} iterations "
                f"at t = {t:.4f} s, leading pantograph at x = {x:.2f} m; reduce the time step")
    if not (np.all(np.isfinite(rows)) and np.all(np.isfinite(forces))):
        bad = np.flatnonzero(~np.all(np.isfinite(forces), axis=1))
        return f"non-finite values (NaN or overflow) in the solution near step {bad[:1]}"
    return ""
