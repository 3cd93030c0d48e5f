"""CSV export of a result file: the contact-force time series and the statistics.

``taichi-ocl export OUT.h5 --csv`` writes, next to the file (or into ``-o DIR``):

- ``OUT_contact_force.csv``: every time step: time, then per pantograph its position, the
  contact force and the filtered contact force (the one the statistics use);
- ``OUT_samples.csv``: every output sample: time, then every recorded quantity (pantograph
  heads and levels, uplift at the supports, wire points, droppers, strains), one column per
  component, the unit in the header (a support's, dropper's, wire point's or strain point's
  column with its place along the line: ``supports/uplift[3] at 180 m [m]``; a dropper's
  with its index on the line, as ``output.droppers`` names it: ``droppers/force[36] at 219 m
  [N]``);
- ``OUT_statistics.csv``: one row per pantograph (its index, train and role, leading or
  trailing, and name), the EN 50317 / EN 50367 quantities, and
  whether the run is complete (on a line of several tension sections, a ``section`` column:
  ``all`` for the analysed stretch, then a row per section and pantograph, as ``run`` prints
  them) (an interrupted run's figures cover what it computed; a run that
  stopped before its pantographs passed the analysed stretch has none, and no such file).
"""

from __future__ import annotations

import csv
import logging
from pathlib import Path

import numpy as np

from .output import _SAMPLE_DATASETS, UNITS

log = logging.getLogger(__name__)


def _header(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit and unit != "1" else name


def _write(path: Path, header: list[str], columns: list[np.ndarray]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        # each column in its own type: flags, counts and sections as whole numbers
        w.writerows(zip(*(c.tolist() for c in columns), strict=True))
    return path


def _places(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The labels and places ("at 300 m"; a wire point's "contact wire at 300 m") of the
    supports, wire points, droppers and strain points of a result file: the samples' columns
    say both. A dropper is labelled by its
    index on the line (the one ``output.droppers`` names), the others by their place in their
    list."""
    import h5py

    from .mesh import CONTACT

    with h5py.File(path, "r") as f:
        out = {}
        for g in ("supports", "points", "droppers", "strain"):
            if f"{g}/x" in f:
                x = f[f"{g}/x"][()]
                index = f["droppers/index"][()] if g == "droppers" and "droppers/index" in f \
                    else np.arange(len(x))
                where = [f"at {xi:g} m" for xi in x]
                if g == "points" and "points/wire" in f and len(f["points/wire"]) == len(x):
                    where = [f"{'contact' if w == CONTACT else 'messenger'} wire {w_at}"
                             for w, w_at in zip(f["points/wire"][()], where, strict=True)]
                out[g] = (index, where)  # (a point's wire too: two columns 'at 300 m' were
        return out  # the contact and the messenger wire's, unsaid: a newcomer's trial)


def _static_csv(m, out_dir: Path, stem: str) -> list[Path]:
    """The static state the run started from, at every station (the heights, and with an
    [irregularity] the deviation the contact law added) and at every dropper (its force,
    length and, where a sample's lengths leave it slack, its gap): the drawn profile and the
    pre-sag were in the HDF5 file only (a Monte-Carlo sample's wire could not be checked from
    the CSV files: a trial)."""
    from .statics import dropper_lengths

    st, static = m.stations, m.static
    section = np.zeros(st.n, dtype=int)
    for sec in m.sections:
        section[sec.stations[0]:sec.stations[1]] = sec.index
    header = ["x [m]", "section", "contact wire height [m]", "messenger wire height [m]"]
    cols = [st.x, section, static.contact_v, static.messenger_v]
    if m.case.run.irregularity.any:
        header += ["contact wire height deviation [m]", "its slope [1]"]
        cols += [m.deviation, m.deviation_slope]
    out = [_write(out_dir / f"{stem}_static.csv", header, cols)]
    if static.stitch_v is not None:  # (in the HDF5 file only: a pantograph maker's trial)
        out.append(_write(out_dir / f"{stem}_static_stitch.csv",
                          ["x [m]", "stitch wire height [m]"], [static.stitch_x, static.stitch_v]))
    if m.n_droppers:
        gap = np.zeros(m.n_droppers) if static.dropper_gap is None else static.dropper_gap
        header = ["dropper", "x [m]", "hangs from", "static force [N]", "static length [m]",
                  "slack gap [m]"]
        upper = np.where(m.dropper_mw >= 4 * st.n, "stitch wire", "messenger wire")  # (a
        # stitch wire's DOFs come after the stations': which dropper hangs from it, a trial)
        cols = [np.arange(m.n_droppers), st.x[st.dropper], upper, static.dropper_force,
                dropper_lengths(static, st), gap]
        out.append(_write(out_dir / f"{stem}_static_droppers.csv", header, cols))
    return out


def export_csv(path: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write the CSV files of a result file (every step's contact force, the samples, the
    static state at the stations and the droppers, the statistics); returns their paths."""
    from .model import support_sections
    from .plotting import statistics_or_none
    from .result_file import read_results

    path = Path(path)
    r = read_results(path, "export")
    out_dir = Path(out_dir or path.parent)
    out_dir.mkdir(parents=True, exist_ok=True)
    m = r.model
    written = []
    header, cols = ["time [s]"], [r.step_time]
    filtered = r.filtered_contact_force(nan_if_short=True)
    for p in range(m.n_pantographs):
        header += [f"p{p} position [m]", f"p{p} contact force [N]",
                   f"p{p} contact force 0-{m.case.run.analysis.filter_cutoff_Hz:g} Hz [N]"]
        cols += [m.pantograph_positions(r.step_time)[:, p], r.step_contact_force[:, p],
                 filtered[:, p]]
    written.append(_write(out_dir / f"{path.stem}_contact_force.csv", header, cols))

    header, cols = [], []
    places = _places(path)
    if "supports" in places and len(m.sections) > 1:  # (an overlap's two supports at a place)
        index, at = places["supports"]
        places["supports"] = (index, [f"{a} (section {k})" for a, k in
                                      zip(at, support_sections(m), strict=True)])
    for name, where in _SAMPLE_DATASETS.items():
        data = np.asarray(r.samples[name])
        data = data.astype(float if data.dtype.kind == "f" else int)  # (no True/False)
        flat = data.reshape(len(data), int(np.prod(data.shape[1:])))  # (0 rows: no -1)
        unit = UNITS.get(where, "1")
        index, x = places.get(where.split("/")[0], (None, None))
        if flat.shape[1] == 1 and data.ndim == 1:
            header.append(_header(where, unit))
        elif data.ndim == 2 and x is not None and len(x) == data.shape[1]:  # where each one is
            header += [_header(f"{where}[{i}] {at}", unit) for i, at in zip(index, x, strict=True)]
        else:
            idx = np.ndindex(*data.shape[1:])
            header += [_header(f"{where}[{','.join(map(str, i))}]", unit) for i in idx]
        cols += list(flat.T)
    written.append(_write(out_dir / f"{path.stem}_samples.csv", header, cols))

    written += _static_csv(r.model, out_dir, path.stem)

    # an incomplete run's statistics cover what was computed (marked); none if its
    # pantographs never passed the analysed stretch (then no file, and a warning says why)
    stats = statistics_or_none(r) or []
    from .model import pantograph_role

    def who(p: int) -> dict:  # (two rows of one model told apart by their index alone: a trial)
        return dict(pantograph=p, train=int(m.panto_train[p]), role=pantograph_role(m, p),
                    name=m.case.pantographs[p].name)
    rows = [dict(**who(p), **s.as_dict(), complete=r.complete, message=r.message)
            for p, s in enumerate(stats)]
    if rows and len(m.sections) > 1:  # and per tension section, as run prints them (they were
        # in the HDF5 file only: a newcomer's trial)
        rows = [dict(section="all", **row) for row in rows]
        for k, per in enumerate(r.section_statistics()):
            rows += [dict(section=k, **who(p), **s.as_dict(), complete=r.complete,
                          message=r.message)
                     for p, s in enumerate(per) if s is not None]
    target = out_dir / f"{path.stem}_statistics.csv"
    if rows:
        with open(target, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        written.append(target)
    else:
        target.unlink(missing_ok=True)  # (an old export's file would pass for this run's)
        log.warning("%s not written: no statistics in the file", target.name)
    return written
