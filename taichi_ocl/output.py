"""HDF5 output: one file per run, written in chunks and flushed as the run goes.

Layout (n = samples, m = time steps + 1, P = pantographs)::

    /                     attrs: format, code_version, backend, complete, message (running,
                                 complete, interrupted by SIGINT / SIGTERM, why it stopped),
                                 configuration (JSON of the resolved case), solver (JSON),
                                 wall_time_s, step_threads (the threads a launch may use:
                                 1, or 2: it may split), steps_one_thread, steps_two_threads
                                 (how many did), two_thread_yields (how the launches were
                                 run: machine load, not results),
                                 replaces (only in OUT.partial.h5: the finished file it
                                 replaces once complete)
    /time                 (n,)        s
    /pantographs/position (n, P)      m      contact_force (n, P) N (all wires)
                /channel_force (n, P, 2) N, channel_section (n, P, 2): force on each contact
                 wire touched (section k is channel k % 2; section -1: none)
                /head_height (n, P)   m      levels (n, P, 3) m (deviation from spring rest)
                /step_time (m,)       s      step_contact_force (m, P) N (every step)
                /step_contact_force_filtered (m, P) N (0-cut-off Hz, zero phase: the
                 force the statistics are computed from; complete runs)
                /statistics           attrs per pantograph: EN 50317/50367 quantities
    /supports/x (s,)  /supports/uplift (n, s)  m  (contact wire at the steady arms)
    /points/x, /points/wire, /points/displacement, velocity, acceleration (n, k)
    /droppers/index, x, static_force, force (n, d) N, slack (n, d) 0/1, slack_count (n,)
    /strain/x, /strain/upper_surface (n, j)   Eq. 18b, contact wire
    /solver/iterations (n,)
    /static/x, contact_height, messenger_height (stations), dropper_x, dropper_force
    /sections/x_start, x_end, service_start, service_end, support_range, dropper_range
             (tension sections; a range [first, last + 1) of supports/x, of the droppers),
             frozen_at_s (last freeze, -1: stepped to the end), attrs section_steps,
             row_steps (an entering section counts the rows it was stepped on)

Every dataset carries its unit in the attribute "unit" ("1": counts, indices, flags, strain).
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from . import code_version
from .config import InputError
from .model import Model
from .pantograph import MAX_LEVELS
from .recording import sample_columns
from .system import MAX_CHANNELS

FORMAT = "taichi-ocl/1"
SUMMARY_FORMAT = "taichi-ocl sweep summary/1"  #: a sweep's summary.h5 (one row a scenario)

log = logging.getLogger(__name__)


#: the counts of how a run's launches were stepped (machine load, not results), summed over the
#: parts of a resumed run, as its wall time is (the last part's alone: a newcomer's trial)
THREAD_COUNTS = ("steps_one_thread", "steps_two_threads", "two_thread_yields")


@dataclass(frozen=True)
class ResultInfo:
    """What a result file holds, read without changing it."""

    complete: bool
    message: str  #: 'running', 'complete', why it stopped
    checkpoint_step: int | None  #: step of the last checkpoint (None: none written yet)
    replaces: str | None = None  #: the finished result this run replaces once complete
    n_steps: int = 0  #: time steps of the whole run (0: not recorded)
    time_step_s: float = 0.0  #: its time step (0: not recorded)


def _summary_attrs(attrs) -> bool:
    """A sweep's summary.h5 (marked so since it has a format; before, by its two attributes)."""
    fmt = attrs.get("format")
    return fmt == SUMMARY_FORMAT or (fmt is None and "base" in attrs and "keys" in attrs)


def is_sweep_summary(path: str | Path) -> bool:
    """Whether ``path`` is a sweep's summary.h5 (which lies among the sweep's result files)."""
    try:
        with h5py.File(path, "r") as f:
            return _summary_attrs(f.attrs)
    except (OSError, ValueError):
        return False


def _toml_kind(path: Path) -> str:
    """What a TOML file given for a result is: a run, line, pantograph or sweep file (a line
    file was called a run file: a trial)."""
    import tomllib

    from .config import BUNDLED

    if not path.exists() and (BUNDLED / path.name).exists():  # (a bundled file's name)
        path = BUNDLED / path.name
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "run file"
    if "base" in data:
        return "sweep file"
    for kind in ("line", "pantograph"):
        if isinstance(data.get(kind), dict):
            return f"{kind} file"
    return "run file"


def inspect(path: str | Path) -> ResultInfo:
    """Read the state of a result file; InputError if the path is not one."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a directory; expected a taichi-ocl result file (.h5)")
    if path.suffix.lower() == ".toml":  # a run file given where its result is meant
        kind = _toml_kind(path)
        wrote = "the result file (.h5) a run of it wrote ('taichi-ocl run FILE -o OUT.h5' " \
            "writes one)" if kind == "run file" else \
            "a result file (.h5), which 'taichi-ocl run RUN.toml -o OUT.h5' writes"
        raise InputError(f"{path}: a {kind} (TOML); expected {wrote}")
    if not path.exists():
        raise InputError(f"{path}: file not found; expected a taichi-ocl result file (.h5)")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: the file is empty; expected a taichi-ocl result file (.h5)")
    if not h5py.is_hdf5(path):
        raise InputError(f"{path}: not an HDF5 file; expected a taichi-ocl result file (.h5)")
    try:
        with h5py.File(path, "r") as f:
            fmt = f.attrs.get("format")
            if _summary_attrs(f.attrs):
                raise InputError(f"{path}: a sweep's summary (one row per scenario), not a run's "
                                 "result; expected a scenario's file (the sweep's other .h5 "
                                 "files)")
            if fmt != FORMAT or "configuration" not in f.attrs:
                raise InputError(f"{path}: an HDF5 file but not a taichi-ocl result (attribute "
                                 f"'format' = {fmt!r}; expected {FORMAT!r} and a stored "
                                 "configuration)")
            step = f["checkpoint"].attrs.get("step") if "checkpoint" in f else None
            replaces = f.attrs.get("replaces")
            try:
                solver = json.loads(f.attrs.get("solver", "{}"))
                n_steps, dt = int(solver.get("n_steps", 0)), float(solver.get("time_step_s", 0))
            except (TypeError, ValueError, AttributeError):
                n_steps, dt = 0, 0.0
            return ResultInfo(bool(f.attrs.get("complete", False)),
                              str(f.attrs.get("message", "")),
                              None if step is None else int(step),
                              None if replaces is None else str(replaces), n_steps, dt)
    except OSError as exc:
        if "unable to lock file" in str(exc).lower():  # HDF5 locks a file a process writes
            raise InputError(f"{path}: in use by another process (it holds HDF5's write lock: "
                             "a run or a resume still writing it?); wait for it to finish, or "
                             "stop it first") from None
        raise InputError(f"{path}: cannot be read as HDF5 ({exc}); the file is truncated or "
                         "damaged") from None


def partial_path(path: str | Path) -> Path:
    """Where a run replacing the finished result ``path`` is written until it completes."""
    path = Path(path)
    return path.with_name(f"{path.stem}.partial{path.suffix}")


def is_finished(path: str | Path) -> bool:
    """Whether ``path`` is a complete taichi-ocl result."""
    try:
        return inspect(path).complete
    except InputError:
        return False


RESULT_SUFFIXES = (".h5", ".hdf5")  #: a result file's names (HDF5)


def check_output(path: str | Path, inputs=(), overwrite: bool = False, result: bool = True,
                 python: bool = False, stem: str = "OUT") -> None:
    """Refuse an output path that is an input, a directory, unwritable, or (unless
    ``overwrite``) an existing file, or for a ``result`` a name not ending in .h5 (a result
    named run.toml took the place of the bundled run file of that name: found by a newcomer's
    trial): InputError naming the path and what to do, in the command line's words or (with
    ``python``) the Python API's (``overwrite=True``, not ``--overwrite``). ``stem``: the name
    a result in a folder given for it would take (the run file's)."""
    folder = str(path).endswith(("/", os.sep)) or Path(path).is_dir()
    path = Path(path)
    flag = {"-o": "the output argument", "--overwrite": "overwrite=True", "--resume": "resume=True"} \
        if python else {"-o": "-o", "--overwrite": "--overwrite", "--resume": "--resume"}
    for inp in inputs:
        if Path(inp).exists() and path.exists() and path.resolve() == Path(inp).resolve():
            raise InputError(f"{path}: the output would overwrite the input file {inp}; "
                             f"expected another output path ({flag['-o']})")
    if folder:  # (-o batch/ was told to be -o batch.h5: a newcomer's trial)
        name = str(path / (f"{stem}.h5" if result else "NAME"))
        what = "is a directory" if path.is_dir() else "names a folder (it ends in /)"
        raise InputError(f"{path}: the output path {what}; expected a file name in it "
                         f"({f'output={name!r}' if python else f'-o {name}'})")
    if result and path.suffix.lower() not in RESULT_SUFFIXES:
        name = path.with_suffix(".h5").name
        raise InputError(f"{path}: a result is an HDF5 file; expected a name ending in .h5 "
                         f"({f'output={name!r}' if python else f'-o {name}'})")
    check_can_create(path, path.parent, flag["-o"])
    if path.exists() and not overwrite:
        resume = (f"simulate(None, output={str(path)!r}, resume=True)" if python else
                  f"taichi-ocl run --resume {path}")  # (the whole command: --resume with
        # the run file too was refused: a newcomer's trial)
        what = ("a finished result" if is_finished(path) else
                f"an unfinished result (continue it with: {resume})" if _is_result(path)
                else "an existing file")
        other = "output='other.h5'" if python else "-o other.h5"
        raise InputError(f"{path}: is {what}; not overwritten without {flag['--overwrite']} "
                         f"(or write elsewhere: {other})")


def check_can_create(path: Path, folder: Path, flag: str = "-o") -> None:
    """``folder`` (``path``'s, made if absent) can be made and written in: the nearest folder
    that exists at or above it is one, and a file can be created in it (InputError naming
    ``path`` otherwise)."""
    parent = Path(folder)
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{path}: the output's folder {parent} is a file; expected a directory")
    try:  # a real write: permission bits do not tell for root or a read-only file system
        with tempfile.NamedTemporaryFile(dir=parent, prefix=".taichi-ocl-probe-"):
            pass
    except OSError as exc:
        raise InputError(f"{path}: no file can be created in {parent} "
                         f"({(exc.strerror or str(exc)).lower()}); "
                         f"expected a writable directory ({flag})") from None


def _is_result(path: Path) -> bool:
    try:
        inspect(path)
        return True
    except InputError:
        return False

_SAMPLE_DATASETS = {
    "time": "time",
    "position": "pantographs/position",
    "contact_force": "pantographs/contact_force",
    "channel_force": "pantographs/channel_force",
    "channel_section": "pantographs/channel_section",
    "head_height": "pantographs/head_height",
    "levels": "pantographs/levels",
    "support_uplift": "supports/uplift",
    "point_displacement": "points/displacement",
    "point_velocity": "points/velocity",
    "point_acceleration": "points/acceleration",
    "dropper_force": "droppers/force",
    "dropper_slack": "droppers/slack",
    "strain": "strain/upper_surface",
    "slack_count": "droppers/slack_count",
    "iterations": "solver/iterations",
}
_STEP_DATASETS = ("pantographs/step_contact_force", "pantographs/step_time")  #: one row a step


#: unit of every dataset ("1": a count, an index, a flag or a strain); set as its "unit" attribute
UNITS = {
    "time": "s", "pantographs/position": "m", "pantographs/contact_force": "N",
    "pantographs/channel_force": "N", "pantographs/channel_section": "1",
    "pantographs/head_height": "m", "pantographs/levels": "m", "pantographs/step_time": "s",
    "pantographs/step_contact_force": "N", "pantographs/step_contact_force_filtered": "N",
    "supports/x": "m", "supports/uplift": "m",
    "points/x": "m", "points/wire": "1", "points/displacement": "m", "points/velocity": "m/s",
    "points/acceleration": "m/s^2",
    "droppers/index": "1", "droppers/x": "m", "droppers/static_force": "N", "droppers/force": "N",
    "droppers/slack": "1", "droppers/slack_count": "1",
    "strain/x": "m", "strain/upper_surface": "1", "solver/iterations": "1",
    "static/x": "m", "static/contact_height": "m", "static/messenger_height": "m",
    "static/dropper_x": "m", "static/dropper_force": "N", "static/dropper_gap": "m",
    "static/contact_deviation": "m",
    "static/contact_deviation_slope": "1", "static/stitch_height": "m",
    "static/stitch_x": "m",
    "sections/x_start": "m", "sections/x_end": "m", "sections/service_start": "m",
    "sections/service_end": "m", "sections/support_range": "1", "sections/dropper_range": "1",
    "sections/frozen_at_s": "s",
    "checkpoint/v": "m, rad (per DOF)", "checkpoint/vd": "m/s, rad/s (per DOF)",
    "checkpoint/a": "m/s^2, rad/s^2 (per DOF)", "checkpoint/g": "N, N m (per DOF)",
}


def label_units(f: h5py.Group) -> None:
    """Set the "unit" attribute of every dataset of a result file, or of one of its groups
    (flags and counters: "1")."""
    def visit(_name, obj):
        if isinstance(obj, h5py.Dataset):
            obj.attrs["unit"] = UNITS.get(obj.name.lstrip("/"), "1")
    f.visititems(visit)


#: the samples stored as whole numbers (flags, counts, section indices; the kernel records
#: them among its floats, exactly)
_INTEGER_DATASETS = {"dropper_slack": "i1", "slack_count": "i4", "iterations": "i4",
                     "channel_section": "i4"}
_PER_PANTOGRAPH = {"levels": MAX_LEVELS, "channel_force": MAX_CHANNELS,
                   "channel_section": MAX_CHANNELS}  #: (samples, P, depth) datasets


def _json_default(obj):
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


class Writer:
    """Streams a run into an HDF5 file; the file is valid after every ``append``."""

    def __init__(self, path: str | Path, model: Model, backend: str, replaces: str | None = None):
        """``replaces``: the name of the finished result beside ``path`` that this run replaces
        once complete (a restarted OUT.partial.h5)."""
        self.model = model
        self.final = Path(path)
        # a finished result is replaced only once the new run is complete
        self.path = partial_path(self.final) if is_finished(self.final) else self.final
        if replaces:
            self.final = self.path.with_name(replaces)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.f = h5py.File(self.path, "w")
        f = self.f
        if self.path != self.final:
            f.attrs["replaces"] = self.final.name
        f.attrs["format"] = FORMAT
        f.attrs["code_version"] = code_version()
        f.attrs["backend"] = backend
        f.attrs["complete"] = False
        f.attrs["message"] = "running"
        f.attrs["configuration"] = json.dumps(model.case.to_dict(), default=_json_default)
        f.attrs["solver"] = json.dumps({
            "hht_alpha": model.hht.alpha, "hht_beta": model.hht.beta,
            "hht_gamma": model.hht.gamma, "time_step_s": model.hht.dt,
            "n_steps": model.n_steps, "sample_every_steps": model.sample_every,
            "n_dofs": model.n_total, "max_iterations": model.max_iterations})
        self.widths = sample_columns(model)
        p = model.n_pantographs
        for name, path_ in _SAMPLE_DATASETS.items():
            w = self.widths[name]
            if name in _PER_PANTOGRAPH:
                depth = _PER_PANTOGRAPH[name]
                shape, maxshape = (0, p, depth), (None, p, depth)
            elif name in ("time", "slack_count", "iterations"):
                shape, maxshape = (0,), (None,)
            else:
                shape, maxshape = (0, w), (None, w)
            f.create_dataset(path_, shape=shape, maxshape=maxshape,
                             dtype=_INTEGER_DATASETS.get(name, "f8"), chunks=True)
        f.create_dataset("pantographs/step_time", shape=(0,), maxshape=(None,), dtype="f8",
                         chunks=True)
        f.create_dataset("pantographs/step_contact_force", shape=(0, p), maxshape=(None, p),
                         dtype="f8", chunks=True)
        st = model.stations
        f["supports/x"] = st.x[model.support_cw // 4]
        f["points/x"] = np.array([pr.x for pr in model.probes], dtype=float)
        f["points/wire"] = np.array([pr.wire for pr in model.probes], dtype=np.int64)
        d = model.recorded_droppers
        f["droppers/index"] = d
        f["droppers/x"] = st.x[st.dropper[d]] if len(d) else np.zeros(0)
        f["droppers/static_force"] = model.static.dropper_force[d] if len(d) else np.zeros(0)
        f["strain/x"] = np.array([pr.x for pr in model.strain_probes], dtype=float)
        f["static/x"] = st.x
        f["static/contact_height"] = model.static.contact_v
        if model.case.run.irregularity.any:  # the profile the contact law saw, to rerun anywhere
            f["static/contact_deviation"] = model.deviation
            f["static/contact_deviation_slope"] = model.deviation_slope
        f["static/messenger_height"] = model.static.messenger_v
        if model.static.stitch_v is not None:  # every stitch-wire node, clamps included
            f["static/stitch_height"] = model.static.stitch_v
            f["static/stitch_x"] = model.static.stitch_x
        f["static/dropper_x"] = st.x[st.dropper]
        f["static/dropper_force"] = model.static.dropper_force
        if model.static.dropper_gap is not None:  # droppers a sample's lengths leave slack
            f["static/dropper_gap"] = model.static.dropper_gap
        secs = model.sections
        f["sections/x_start"] = np.array([sec.x0 for sec in secs])
        f["sections/x_end"] = np.array([sec.x1 for sec in secs])
        f["sections/service_start"] = np.array([sec.service[0] for sec in secs])
        f["sections/service_end"] = np.array([sec.service[1] for sec in secs])
        f["sections/support_range"] = np.array([sec.supports for sec in secs], dtype=np.int64)
        f["sections/dropper_range"] = np.array([sec.droppers for sec in secs], dtype=np.int64)
        self.n_steps_written = 0
        self.wall_before = 0.0  # of the parts of a resumed run before this one
        self.counts_before: dict[str, int] = {}  # and their launches' counts (``THREAD_COUNTS``)
        label_units(f)
        self._open_series()
        f.flush()

    def _open_series(self) -> None:
        """Keep the appended datasets' handles: looking one up by name costs as much as
        writing to it (an append of 20 datasets: 5.6 ms by name, 3.0 ms by handle, measured)."""
        self.series = {path_: self.f[path_] for path_ in (*_SAMPLE_DATASETS.values(),
                                                           *_STEP_DATASETS)}

    def append(self, rows: np.ndarray, step_forces: np.ndarray) -> None:
        col = 0
        n = len(rows)
        for name, path_ in _SAMPLE_DATASETS.items():
            w = self.widths[name]
            block = rows[:, col:col + w]
            col += w
            ds = self.series[path_]
            old = ds.shape[0]
            ds.resize(old + n, axis=0)
            if name in _PER_PANTOGRAPH:
                ds[old:] = block.reshape(n, self.model.n_pantographs, _PER_PANTOGRAPH[name])
            elif ds.ndim == 1:
                ds[old:] = block[:, 0] if n else block.reshape(0)
            else:
                ds[old:] = block
        m = len(step_forces)
        ds = self.series["pantographs/step_contact_force"]
        ds.resize(self.n_steps_written + m, axis=0)
        ds[self.n_steps_written:] = step_forces
        ts = self.series["pantographs/step_time"]
        ts.resize(self.n_steps_written + m, axis=0)
        ts[self.n_steps_written:] = (np.arange(m) + self.n_steps_written) * self.model.hht.dt
        self.n_steps_written += m
        self.f.flush()

    # ------------------------------------------------------------------ checkpoints

    def checkpoint(self, state) -> None:
        """Store the full state and how much history belongs to it (overwrites the last)."""
        if "checkpoint" in self.f:
            del self.f["checkpoint"]
        g = self.f.create_group("checkpoint")
        for name in ("v", "vd", "a", "g"):
            g[name] = getattr(state, name)
        g["slack"] = state.flags.slack.astype(np.int8)
        g["contact"] = state.flags.contact.astype(np.int8)
        g["damper_down"] = state.flags.damper_down.astype(np.int8)
        if state.schedule is not None:
            for key, value in state.schedule.as_dict().items():
                g[f"schedule/{key}"] = value
        g.attrs["step"] = state.step
        g.attrs["samples"] = self.f["time"].shape[0]
        g.attrs["steps_written"] = self.n_steps_written
        label_units(g)
        self.f.flush()

    def put(self, name: str, data) -> None:
        """Write dataset ``name`` (replacing one of that name), with its unit. The datasets of
        the file's start and its checkpoints are labelled as they are made, so the close does
        not visit the whole file again (14 ms a file, 0.3 s of a sweep worker of 12 lanes)."""
        if name in self.f:
            del self.f[name]
        self.f[name] = data
        self.f[name].attrs["unit"] = UNITS.get(name, "1")

    @staticmethod
    def stored_case(path: str | Path):
        """The case (and backend) recorded in a result file."""
        from .config import ConfigError, build_case
        from .variants import _strip_none

        inspect(path)
        with h5py.File(path, "r") as f:
            text = f.attrs["configuration"]
            backend = str(f.attrs.get("backend", "taichi"))
        try:
            cfg = json.loads(text)
            case = build_case(_strip_none(cfg["run"]), _strip_none(cfg["line"]),
                              [_strip_none(p) for p in cfg["pantographs"]],
                              cfg.get("source", str(path)), stored=True)
        except (ValueError, KeyError, TypeError) as exc:  # ConfigError is a ValueError
            why = exc if isinstance(exc, ConfigError) else f"{type(exc).__name__}: {exc}"
            raise InputError(f"{path}: the configuration stored in the file cannot be rebuilt "
                             f"({why})") from None
        return case, backend

    @classmethod
    def reopen(cls, path: str | Path, model: Model, backend: str | None = None):
        """Open a result file at its last checkpoint: (writer, state, (rows, step forces)).
        A ``backend`` other than the file's steps the rest: ``backend`` becomes it, and
        ``backend_history`` says which stepped what (``taichi to step 4000; reference from
        step 4000``)."""
        from .state import Flags, Schedule, State

        self = cls.__new__(cls)
        self.model = model
        self.path = Path(path)
        self.f = h5py.File(self.path, "r+")
        replaces = self.f.attrs.get("replaces")
        self.final = self.path.with_name(str(replaces)) if replaces else self.path
        self.widths = sample_columns(model)
        self.wall_before = float(self.f.attrs.get("wall_time_s", 0.0))  # the parts so far
        self.counts_before = {k: int(self.f.attrs.get(k, 0)) for k in THREAD_COUNTS}
        if "checkpoint" not in self.f:
            self.f.close()
            raise InputError(f"{path}: no checkpoint to resume from")
        g = self.f["checkpoint"]
        schedule = (Schedule(**{key: ds[()] for key, ds in g["schedule"].items()})
                    if "schedule" in g else None)
        state = State(int(g.attrs["step"]), g["v"][()], g["vd"][()], g["a"][()], g["g"][()],
                      Flags(g["slack"][()].astype(bool), g["contact"][()].astype(bool),
                            g["damper_down"][()].astype(bool)), schedule=schedule)
        n_samples, n_steps = int(g.attrs["samples"]), int(g.attrs["steps_written"])
        for path_ in _SAMPLE_DATASETS.values():
            self.f[path_].resize(n_samples, axis=0)
        for path_ in _STEP_DATASETS:
            self.f[path_].resize(n_steps, axis=0)
        self.n_steps_written = n_steps
        self._open_series()
        if "pantographs/statistics" in self.f:
            del self.f["pantographs/statistics"]
        self.f.attrs["complete"] = False
        self.f.attrs["message"] = f"running (resumed at step {state.step})"
        # every step the run was resumed at (a finished file said "complete" alone, with no
        # trace of its resumption, for an audit: a verification engineer's trial)
        earlier = [int(x) for x in np.atleast_1d(self.f.attrs.get("resumed_at_steps", []))]
        self.f.attrs["resumed_at_steps"] = np.array([*earlier, int(state.step)], dtype=np.int64)
        before = str(self.f.attrs.get("backend", "taichi"))
        if backend is not None and backend != before:
            history = str(self.f.attrs.get("backend_history", before))
            self.f.attrs["backend_history"] = (f"{history} to step {state.step}; {backend} from "
                                               f"step {state.step}")
            self.f.attrs["backend"] = backend
        rows = np.concatenate([self.f[p][()].reshape(n_samples, -1)
                               for p in _SAMPLE_DATASETS.values()], axis=1)
        forces = self.f["pantographs/step_contact_force"][()]
        return self, state, (rows, forces)

    def close(self, complete: bool, message: str, statistics, wall_time_s: float,
              per_section=None) -> None:
        """Mark the file complete (or not) and write the statistics: per pantograph over the
        analysed stretch, and per tension section in ``sections/statistics/{k}/{p}``."""
        f = self.f
        f.attrs["complete"] = bool(complete)
        f.attrs["message"] = message or "complete"
        f.attrs["wall_time_s"] = self.wall_before + float(wall_time_s)  # every part of the run
        if self.wall_before > 0.0:  # a resumed run: its last part alone too
            f.attrs["wall_time_last_s"] = float(wall_time_s)
        if statistics:
            g = f.require_group("pantographs/statistics")
            for p, s in enumerate(statistics):
                sub = g.require_group(str(p))
                for k, val in s.as_dict().items():
                    sub.attrs[k] = val
            g.attrs["stretch_m"] = np.array(self.model.stretch)
            # each pantograph's uplift its own (nearest to the support); files before it gave
            # every pantograph the run's largest, a sweep runs such a scenario again)
            g.attrs["uplift_per_pantograph"] = True
        for k, row in enumerate(per_section or []):
            for p, s in enumerate(row):
                if s is not None:
                    sub = f.require_group(f"sections/statistics/{k}/{p}")
                    for key, val in s.as_dict().items():
                        sub.attrs[key] = val
        if complete and self.path != self.final:
            del f.attrs["replaces"]
        f.close()
        if self.path != self.final:
            if complete:
                os.replace(self.path, self.final)
                self.path = self.final
            else:
                log.warning("%s is kept; this run is in %s (resume it with 'taichi-ocl run "
                            "--resume %s')", self.final, self.path, self.path)


def read(path: str | Path) -> dict:
    """Load a result file into a nested dict of numpy arrays (attributes under 'attrs')."""
    out: dict = {}
    with h5py.File(path, "r") as f:
        out["attrs"] = dict(f.attrs)

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
            else:
                out.setdefault("group_attrs", {})[name] = dict(obj.attrs)
        f.visititems(visit)
    return out
