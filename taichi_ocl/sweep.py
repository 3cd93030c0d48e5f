"""Parameter studies: a base case, the keys to vary, one HDF5 file per scenario, a summary.

Sweep file (TOML)::

    base = "en50318_250.toml"          # a run file (relative to the sweep file, or bundled)
    mode = "grid"                      # every combination; "list": the [[scenarios]] tables
    output_dir = "sweep_speed"         # relative to the working directory
    [parameters]                       # any configuration key (see taichi_ocl.variants)
    "run.train.speed_km_h" = [200.0, 250.0, 300.0]
    "pantographs[0].static_force_N" = [100.0, 120.0]

Monte-Carlo: ``samples = N`` (and optionally ``seed = S``, default the base case's
``irregularity.seed``) runs every scenario N times with ``irregularity.seed`` = S, S + 1, ...;
the samples differ only in their drawn deviations, so those that share the catenary (height
deviations only) run as lanes of one kernel. ``montecarlo.csv`` and ``montecarlo.png`` give the
distribution of every statistic (mean, standard deviation, 95 % confidence interval of the mean,
percentiles, histograms).

Scenarios run on Dask distributed: a local cluster on this machine's cores by default, or an
existing scheduler. A scenario whose file is complete and records the same configuration is
not run again, so a stopped sweep restarts where it was.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import itertools
import json
import logging
import re
import shutil
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .config import BUNDLED, ConfigError, InputError, _read_toml, _resolve, case_key, load_case, to_dict
from .preflight import run_steps

log = logging.getLogger(__name__)

QUANTITIES = ("mean_N", "std_N", "mean_plus_3std_N", "mean_minus_3std_N", "max_N", "min_N",
              "contact_loss_percent", "max_uplift_at_supports_mm", "target_mean_N")


@dataclass(frozen=True)
class Sweep:
    base: Path  #: the base run file
    scenarios: tuple[dict[str, Any], ...]  #: the changed keys of each scenario
    keys: tuple[str, ...]  #: the swept keys, in order
    output_dir: Path
    samples: int = 1  #: Monte-Carlo samples of every scenario (the seed is the last key)
    #: a Monte-Carlo's scenarios also run once without their drawn deviations (``baseline``)
    baseline: bool = False


SEED_KEY = "run.irregularity.seed"  #: the key a Monte-Carlo sweep varies, one value per sample
#: what a Monte-Carlo's baseline run changes: the drawn deviations off (a measured profile,
#: which no seed draws, stays)
BASELINE = {"run.irregularity.rms_m": 0.0, "run.irregularity.dropper_position_std_m": 0.0,
            "run.irregularity.dropper_length_std_m": 0.0}


def is_baseline(scenario: dict) -> bool:
    """A Monte-Carlo's baseline run: its scenario with ``BASELINE`` and no seed."""
    return SEED_KEY not in scenario and all(scenario.get(k) == v for k, v in BASELINE.items())


def load_sweep(path: str | Path | dict, name: str = "sweep") -> Sweep:
    """Read and check a sweep file; every scenario is validated as a case. ``path`` may be the
    file's tables as a dict instead (``{"base": "en50318_250.toml", "parameters":
    {"train.speed_km_h": [200, 250]}}``): its base and output_dir are then relative to the
    working folder, and output_dir defaults to ``name``."""
    if isinstance(path, dict):  # (a study built in a script had to be written to a file
        data, path = dict(path), Path(name)  # first: a researcher's trial)
    else:
        path = Path(path)
        data = _read_toml(path)
    allowed = {"base", "mode", "output_dir", "parameters", "scenarios", "samples", "seed",
               "baseline"}
    if "base" not in data and "line" in data:
        shown = path.name if path.parent == BUNDLED else path
        raise ConfigError(f"{shown}: this is a run file, not a sweep file: run it with "
                          f"'taichi-ocl run {shown}', or vary it from a sweep file that names it "
                          f"(base = \"{path.name}\")")
    for key in data:
        if key not in allowed:
            import difflib

            near = difflib.get_close_matches(key, sorted(allowed), n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""  # (as a run file's keys)
            raise ConfigError(f"{path}: unknown key '{key}'{hint}; valid keys: "
                              f"{', '.join(sorted(allowed))}")
    if "base" not in data:
        raise ConfigError(f"{path}: missing key 'base': the run file the sweep varies")
    mode = data.get("mode", "grid")
    if mode not in ("grid", "list"):
        raise ConfigError(f"{path}: key 'mode' = {mode!r}: expected 'grid' or 'list'")
    base = _resolve(data["base"], path.parent)
    unused = {"grid": "scenarios", "list": "parameters"}[mode]
    if unused in data:
        table = "[[scenarios]] tables" if unused == "scenarios" else "a [parameters] table"
        raise ConfigError(f"{path}: mode = {mode!r} with {table}, which that mode would ignore; "
                          f"expected mode = {'list' if mode == 'grid' else 'grid'!r} or no "
                          f"'{unused}'")
    if mode == "grid":
        params = data.get("parameters")
        if not isinstance(params, dict) or not params:
            raise ConfigError(f"{path}: key 'parameters': expected a table of key = [values]")
        for k, v in params.items():
            if not isinstance(v, list) or not v:
                raise ConfigError(f"{path}: key 'parameters.{k}' = {v!r}: expected a non-empty "
                                  "list of values")
            twice = [x for i, x in enumerate(v) if x in v[:i]]
            if twice:  # (ran as two identical scenarios in silence: a newcomer's trial)
                log.warning("%s: key 'parameters.%s' lists %s more than once: each is run as a "
                            "scenario of its own, the same run", path, k,
                            ", ".join(dict.fromkeys(map(repr, twice))))
        keys = tuple(params)
        scenarios = tuple(dict(zip(keys, combo, strict=True))
                          for combo in itertools.product(*params.values()))
    else:
        listed = data.get("scenarios")
        if not isinstance(listed, list) or not listed or not all(isinstance(s, dict)
                                                                  for s in listed):
            raise ConfigError(f"{path}: key 'scenarios': expected [[scenarios]] tables")
        keys = tuple(dict.fromkeys(k for s in listed for k in s))
        scenarios = tuple(dict(s) for s in listed)
    scenarios = tuple(_files_beside(s, path.parent) for s in scenarios)
    out_dir = data.get("output_dir", path.stem)
    if not isinstance(out_dir, str) or not out_dir:
        raise ConfigError(f"{path}: key 'output_dir' = {out_dir!r}: expected a directory name")
    out = Path(out_dir)  # outputs go where the user works
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{path}: key 'output_dir' = {str(out)!r} is a file; expected a "
                          "directory (or a path to create)")
    try:
        case = load_case(base)
    except ConfigError as exc:  # it named a path the user never typed (base resolved)
        if not Path(base).exists():
            raise ConfigError(f"{path}: key 'base' = {data['base']!r}: {exc}") from None
        raise
    from .variants import with_values
    checked = []
    faults: dict[str, list[tuple[int, dict, str]]] = {}  # each fault, with its scenarios
    for i, s in enumerate(scenarios, start=1):  # (counted from 1: a slip in the second
        try:  # [[scenarios]] table was said of scenario 1, a newcomer's trial)
            checked.append(with_values(case, s, label=f"scenario {i}"))
        except ConfigError as exc:
            faults.setdefault(re.sub(r" \[scenario \d+\]", "", str(exc)), []).append((i, s, str(exc)))
    if faults:
        raise ConfigError(_scenario_faults(path, faults, len(scenarios)))
    samples = data.get("samples", 1)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(f"{path}: key 'samples' = {samples!r}: expected a whole number >= 1 "
                          "(Monte-Carlo samples of every scenario)")
    if "seed" in data and samples == 1:  # (said 'without samples' of samples = 1: a trial)
        given = "with 'samples' = 1" if "samples" in data else "without 'samples'"
        raise ConfigError(f"{path}: key 'seed' {given}: expected 'samples' = N > 1 (the seed "
                          "starts the Monte-Carlo samples' seeds; one sample is a run of "
                          "'irregularity.seed')")
    if samples > 1:
        if SEED_KEY in keys or "irregularity.seed" in keys:
            raise ConfigError(f"{path}: 'samples' = {samples} with 'irregularity.seed' among the "
                              "swept keys: the samples set the seed; sweep one or the other")
        for i, c in enumerate(checked, start=1):
            if not c.run.irregularity.stochastic:
                raise ConfigError(
                    f"{path}: key 'samples' = {samples}: scenario {i} draws no deviation "
                    "(its [irregularity] has rms_m, dropper_position_std_m and "
                    "dropper_length_std_m all 0), so every sample would be the same; expected "
                    "a stochastic irregularity in the base run file or the parameters")
        seed0 = data.get("seed", case.run.irregularity.seed)
        if isinstance(seed0, bool) or not isinstance(seed0, int) or seed0 < 0:
            raise ConfigError(f"{path}: key 'seed' = {seed0!r}: expected a whole number >= 0")
        baseline = data.get("baseline", False)
        if not isinstance(baseline, bool):
            raise ConfigError(f"{path}: key 'baseline' = {baseline!r}: expected true or false "
                              "(each scenario run once more without its drawn deviations)")
        plain = scenarios
        scenarios = tuple(dict(s, **{SEED_KEY: seed0 + k}) for s in scenarios
                          for k in range(samples))
        if baseline:  # (a study's nominal run beside its distribution: a designer's question)
            from .config.files import case_key

            scenarios += tuple({**{k: v for k, v in s.items() if case_key(k) not in BASELINE},
                                **BASELINE} for s in plain)
        keys = (*keys, SEED_KEY)
        return Sweep(base, scenarios, keys, out, samples, baseline)
    if "baseline" in data:
        raise ConfigError(f"{path}: key 'baseline' without 'samples' = N > 1: expected it in a "
                          "Monte-Carlo sweep (it runs each scenario once more without its drawn "
                          "deviations)")
    return Sweep(base, scenarios, keys, out, samples)


def _short_keys(keys: tuple[str, ...]) -> dict[str, str]:
    """The shortest tail of each dotted key that no other key of the sweep ends with."""
    out = {}
    for key in keys:
        parts = key.split(".")
        for n in range(1, len(parts) + 1):
            tail = ".".join(parts[-n:])
            if not any(k != key and (k == tail or k.endswith("." + tail)) for k in keys):
                break
        out[key] = tail
    return out


def file_stem(text: str) -> str:
    """``k=v_k=v`` as a file's stem: indices without brackets, other characters than word
    ones, '.', '=', '+' and '-' as '-', at most 120 characters (then a hash)."""
    text = re.sub(r"\[(\d+)\]", r"\1", text)  # pantographs[0] -> pantographs0
    text = re.sub(r"[^\w.=+-]+", "-", text).strip("-") or "base"
    if len(text) > 120:
        text = text[:100] + "-" + hashlib.sha1(text.encode()).hexdigest()[:8]
    return text


def _base_case(base):
    """The sweep's base case, loaded again: its warnings were said as the sweep file loaded
    (``load_sweep``), so they stay unsaid here (one slip in a base file was said eight times
    by one sweep: a designer's trial)."""
    from .config.notes import quietly

    with quietly():
        return load_case(base)


def _scenario_faults(path: Path, faults: dict, n: int) -> str:
    """The refusal of a sweep whose scenarios fail their checks: one fault as it was said, of
    its first scenario; several, each once with the scenarios it fails (two faults of value
    came one run at a time, the second after the first was mended: a trial)."""
    if len(faults) == 1:
        (first, *_), = faults.values()
        i, s, text = first
        return f"{path}: scenario {i} of {n} {s}: {text}"
    lines = [f"{path}: {len(faults)} faults in its scenarios (each of the first scenario that "
             "has it; a scenario is checked up to its first fault):"]
    for which in faults.values():
        i, s, text = which[0]
        more = f" (and {len(which) - 1} more)" if len(which) > 1 else ""
        lines.append(f"  - scenario {i}{more} of {n} {s}: {text}")
    return "\n".join(lines)


def _files_beside(changes: dict[str, Any], folder: Path) -> dict[str, Any]:
    """A scenario's line and pantograph files (``line``, ``train.pantographs[j].model``) as
    paths, where the sweep file's folder has them (else they are looked for beside the base
    run file, then among the bundled ones: ``with_values``)."""
    out = {}
    for key, value in changes.items():
        try:
            full = case_key(key)
        except ConfigError:  # (said with the scenario's other faults)
            full = key
        if isinstance(value, str) and (full == "run.line" or full.endswith(".model")) \
                and not Path(value).is_absolute() and (folder / value).is_file():
            value = str((folder / value).resolve())
        out[key] = value
    return out


def value_text(value: Any) -> str:
    """A value as a scenario's name shows it (a file by its stem)."""
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, str) and value.lower().endswith(".toml"):
        return Path(value).stem
    if isinstance(value, (int, str, bool)):
        return str(value)
    text = json.dumps(value, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:8]  # a table or a list: too long to read


def scenario_names(sweep_keys: tuple[str, ...], scenarios: tuple[dict[str, Any], ...]) -> list[str]:
    """File stems named after the varied values (``speed_km_h=200_static_force_N=70``),
    stable from one start of the sweep to the next (finished files are found again)."""
    short = _short_keys(sweep_keys)
    names = [file_stem("_".join([f"{short.get(k, k)}={value_text(v)}" for k, v in changes.items()
                                 if not (is_baseline(changes) and k in BASELINE)]
                                + (["baseline"] if is_baseline(changes) else [])))
             for changes in scenarios]
    seen: dict[str, int] = {}
    unique = []
    for name in names:  # equal values listed twice: number them
        seen[name] = seen.get(name, 0) + 1
        unique.append(f"{name}_{seen[name]}" if names.count(name) > 1 else name)
    return unique


def _file_state(path: Path, config_json: str) -> str:
    """What a scenario's file holds: "missing"; "finished" (complete, this very configuration:
    skipped); "resumable" (unfinished, this configuration, a checkpoint: continued from it);
    "unstarted" (unfinished, this configuration, no checkpoint yet: run from the start);
    "stale" (complete, this configuration, of an earlier version whose statistics followed
    other rules: each pantograph given the run's largest uplift, a long line's default stretch
    one span after the start; run again: kept, its summary row mixed the rules, a review);
    "other" (another configuration, or not a result that can be read). The configurations are
    compared without their ``source`` (the base file's path and the scenario's label): the same
    sweep run from another folder or another install finds its finished scenarios."""
    import h5py

    if not path.exists():
        return "missing"
    try:
        with h5py.File(path, "r") as f:
            if not _same_configuration(f.attrs.get("configuration"), config_json):
                return "other"
            if f.attrs.get("complete"):
                stats = f.get("pantographs/statistics")
                if stats is not None and "uplift_per_pantograph" not in stats.attrs:
                    return "stale"  # (its figures by an earlier version's rules)
                return "finished"
            if "checkpoint" in f and f["checkpoint"].attrs.get("step", 0) > 0:
                return "resumable"
            return "unstarted"
    except OSError:
        return "other"


def _unlabelled(config: dict) -> dict:
    """A configuration without its labels: its ``source``, the run's, line's and pantographs'
    names (a renamed base case, or one whose name follows a speed the sweep sets anyway, had
    every scenario refused as another configuration: a trial)."""
    out = {**config, "source": ""}
    for part in ("run", "line"):
        if isinstance(out.get(part), dict):
            out[part] = {**out[part], "name": ""}
    if isinstance(out.get("pantographs"), list):
        out["pantographs"] = [{**p, "name": ""} if isinstance(p, dict) else p
                              for p in out["pantographs"]]
    return out


def _as_read_now(config: dict) -> dict:
    """A stored configuration as this code reads it: keys added since at their defaults (a
    file of an earlier version, without them, is the same run; unreadable: as it is)."""
    from .config import build_case
    from .output import _json_default
    from .variants import _strip_none

    before = logging.root.manager.disable
    logging.disable(logging.WARNING)  # (the line's warnings were said for the scenario)
    try:
        case = build_case(_strip_none(config["run"]), _strip_none(config["line"]),
                          [_strip_none(p) for p in config["pantographs"]],
                          config.get("source", ""), stored=True)
        return json.loads(json.dumps(case.to_dict(), default=_json_default))
    except (ValueError, KeyError, TypeError):
        return config
    finally:
        logging.disable(before)


def _same_configuration(stored, config_json: str) -> bool:
    if stored == config_json:
        return True
    try:
        a, b = json.loads(stored), json.loads(config_json)
    except (TypeError, ValueError):
        return False
    if not (isinstance(a, dict) and isinstance(b, dict)):
        return False
    return _unlabelled(a) == _unlabelled(b) or _unlabelled(_as_read_now(a)) == _unlabelled(b)


def _summary_row(path: Path, changes: dict[str, Any], n_pantographs: int, skipped: bool,
                 resumed: bool = False) -> dict:
    import h5py

    row: dict[str, Any] = {"scenario": path.stem, "file": path.name, "skipped": skipped,
                           "resumed": resumed}
    row.update({k: v for k, v in changes.items()})
    if not path.exists():  # an interrupted sweep's scenario that never started
        row.update(complete=False, message="not run: the sweep was interrupted")
        return row
    with h5py.File(path, "r") as f:
        complete = bool(f.attrs.get("complete"))
        row["complete"] = complete
        row["message"] = str(f.attrs.get("message", ""))
        try:  # each pantograph's static force, as it ran (two pantograph files swept read
            # as dynamics what was mostly their static forces: a verification engineer's trial)
            pantos = json.loads(f.attrs["configuration"])["pantographs"]
        except (KeyError, TypeError, ValueError):
            pantos = []
        for p in range(n_pantographs):
            group = f.get(f"pantographs/statistics/{p}")
            attrs = dict(group.attrs) if group is not None else {}
            for q in QUANTITIES:
                row[f"p{p}_{q}"] = float(attrs.get(q, np.nan))
            force = pantos[p].get("static_force_N") if p < len(pantos) else None
            row[f"p{p}_static_force_N"] = float(force) if force is not None else np.nan
            aero = pantos[p].get("aero_coefficients") if p < len(pantos) else None
            row[f"p{p}_aerodynamic"] = bool(aero and any(aero))  # (format_grid's note)
    return row



def catenary_key(case) -> str:
    """What lanes of one kernel must share, from the configuration (the solver checks again)."""
    run = case.run
    return json.dumps([to_dict(case.line), to_dict(run.solver), to_dict(run.output),
                       len(case.pantographs)], sort_keys=True, default=str)


#: set on a worker by a sweep's client when the sweep is interrupted: signal by sweep (its
#: ``sweep_id``; a kept cluster runs several sweeps, at once or one after another, and a stop
#: must reach the interrupted one's scenarios alone, and not outlive it)
_stopped: dict[str, int] = {}


class _WorkerStop:
    """A worker's stop request, read as ``driver.StopRequest`` is by the chunk loop of the
    scenarios it steps (``signum``: set by ``_stop_scenarios`` for its sweep)."""

    def __init__(self, sweep_id: str = "") -> None:
        self.sweep_id = sweep_id

    @property
    def signum(self) -> int:
        return _stopped.get(self.sweep_id, 0)


def _stop_scenarios(signum: int, sweep_id: str = "") -> None:
    """Run on each worker (``Client.run``): the sweep's scenarios stop at the end of their
    chunk, their files flushed, checkpointed if due and marked interrupted (0: the request
    withdrawn)."""
    if signum:
        _stopped[sweep_id] = signum
    else:
        _stopped.pop(sweep_id, None)


def _ignore_sigint() -> None:
    """Run on each worker: a Ctrl-C at the terminal reaches the whole process group; the
    client stops the workers' scenarios in order (``_stop_scenarios``) instead of their dying
    mid-chunk."""
    import signal

    with contextlib.suppress(ValueError):  # (not the worker's main thread)
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class _LossInTheSummary(logging.Filter):
    """Leaves out the runs' contact-loss warnings (``contact_loss`` records): a sweep's summary
    says it once for all its scenarios (a 200-sample Monte-Carlo printed 166 such lines, which
    buried its table: a newcomer's trial)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not getattr(record, "contact_loss", False)


def contact_loss_line(rows: list[dict], what: str = "scenarios") -> str:
    """One line for the scenarios whose contact loss (any pantograph's, ``pP_contact_loss_percent``
    of the summary rows) is above the runs' warning level, or ''."""
    from .driver import CONTACT_LOSS_WARNING_PERCENT

    worst = [max((v for k, v in r.items() if k.endswith("_contact_loss_percent")
                  and not np.isnan(v)), default=np.nan) for r in rows]
    lossy = [w for w in worst if w > CONTACT_LOSS_WARNING_PERCENT]
    if not lossy:
        return ""
    span = f"{min(lossy):.2f}" + ("" if len(lossy) == 1 else f"-{max(lossy):.2f}")
    return (f"contact loss above {CONTACT_LOSS_WARNING_PERCENT:g} % in {len(lossy)} of "
            f"{len(rows)} {what} ({span} %, the worst pantograph of each; summary.csv has them "
            "all)")


def run_batch(base: str, changes: list[dict[str, Any]], outs: list[str], lanes: int | None = None,
              threads: int | None = None, sweep_id: str = "") -> list[dict]:
    """Run scenarios on one worker: those sharing a catenary and time step as lanes of one
    kernel (at most ``lanes`` per kernel), each into its own file; finished files are skipped.
    Returns the summary rows in the order given."""
    from . import runtime
    from .driver import simulate, simulate_batch
    from .model import build_model
    from .taichi_solver import shared_signature

    runtime.init(threads=threads)
    if not logging.getLogger().handlers:  # a worker process: warnings as the command shows them
        from . import LOG_FORMAT

        logging.basicConfig(level=logging.WARNING, format=LOG_FORMAT)
    base_case = _base_case(base)
    todo, skipped, cases, resumed = [], [], [], []
    for i, (ch, out) in enumerate(zip(changes, outs, strict=True)):
        case, state = _scenario(base_case, ch, out)
        cases.append(case)
        if state == "finished":
            skipped.append(i)
        elif state == "resumable":
            resumed.append(i)
        else:
            if state == "unstarted":  # stopped before its first checkpoint: nothing to keep
                log.info("scenario %s: its file stopped before its first checkpoint; run from "
                         "the start", Path(out).stem)
            elif state == "stale":
                log.info("scenario %s: its file is of an earlier version, whose statistics "
                         "followed other rules; run again", Path(out).stem)
            elif state == "other":  # an earlier sweep's scenario, of another configuration
                log.warning("scenario %s: its file holds a run of another configuration (the "
                            "base case or a swept value changed); run again, the file replaced "
                            "once the new run completes", Path(out).stem)
            todo.append(i)
    stop = _WorkerStop(sweep_id)
    quiet = _LossInTheSummary()
    logging.getLogger("taichi_ocl.driver").addFilter(quiet)
    try:
        for i in resumed:  # an interrupted sweep's scenario: from its last checkpoint
            log.info("scenario %s: resumed from its checkpoint", Path(outs[i]).stem)
            try:
                simulate(None, output=outs[i], resume=True, keep_samples=False, stop=stop)
            except Exception as exc:  # the file keeps what was computed and says why
                log.error("scenario %s: %s", Path(outs[i]).stem, exc)
        if lanes == 1 or cases[0].run.solver.backend != "taichi":
            for i in todo:
                try:
                    simulate(cases[i], output=outs[i], keep_samples=False, overwrite=True,
                             stop=stop)
                except Exception as exc:  # the file keeps what was computed and says why
                    log.error("scenario %s: %s", Path(outs[i]).stem, exc)
        else:
            groups: dict[str, list] = {}
            models = {}
            for i in todo:
                models[i] = build_model(cases[i])
                groups.setdefault(shared_signature(models[i]), []).append(i)
            for members in groups.values():
                size = lanes or len(members)
                for k in range(0, len(members), size):
                    part = members[k:k + size]
                    simulate_batch([models[i] for i in part], outputs=[outs[i] for i in part],
                                   keep_samples=False, overwrite=True, stop=stop)
    except KeyboardInterrupt:
        if not stop.signum:  # a Ctrl-C of one's own (run_batch called in a process)
            raise
        log.info("stopped: the sweep was interrupted")  # the client asked; the files say so
    finally:
        logging.getLogger("taichi_ocl.driver").removeFilter(quiet)
    return [_summary_row(Path(out), ch, len(c.pantographs), i in skipped, i in resumed)
            for i, (ch, out, c) in enumerate(zip(changes, outs, cases, strict=True))]


def run_batch_said(*args, cwd: str, umask: int, **kwargs
                   ) -> tuple[list[dict], list[tuple[int, str]]]:
    """``run_batch`` on a kept cluster's worker, as on a cluster of the sweep's own: in the
    sweep's folder (a scenario's relative path, a measured profile's, is the client's) and
    umask, the code version asked anew (a commit since the last sweep); and what it logged at
    WARNING and above (level, text), since such a worker writes to its server's log, not to
    the sweep's terminal."""
    import os

    from . import code_version

    said: list[tuple[int, str]] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            said.append((record.levelno, record.getMessage()))

    keep = Keep(logging.WARNING)
    ours = logging.getLogger("taichi_ocl")
    ours.addHandler(keep)
    here, mask = os.getcwd(), os.umask(umask)  # (one task at a time: a worker has one thread)
    try:
        os.chdir(cwd)
        code_version.cache_clear()
        return run_batch(*args, **kwargs), said
    except BaseException as exc:  # (its warnings went with it: they come back on the error)
        exc.worker_said = said
        raise
    finally:
        os.umask(mask)
        os.chdir(here)
        ours.removeHandler(keep)


def _say_worker(said) -> None:
    """Log here what a kept cluster's worker logged for a task (level, text)."""
    for level, text in said:
        log.log(level, "%s", text)


def _scenario(base_case, changes: dict[str, Any], out: str):
    """A scenario's case (labelled by its name) and what its file holds (``_file_state``)."""
    from .output import _json_default
    from .variants import with_values

    case = with_values(base_case, changes, label=f"scenario {Path(out).stem}")
    return case, _file_state(Path(out), json.dumps(case.to_dict(), default=_json_default))


def differing_keys(stored, config_json: str) -> list[str]:
    """The keys whose values differ between a file's stored configuration and ``config_json``
    (its ``source`` aside), each with both values: "train.speed_km_h (250 in the file, 200
    now)"; for a file that holds none, an empty list."""
    from .compare import _flat, _text

    try:
        a, b = json.loads(stored), json.loads(config_json)
    except (TypeError, ValueError):
        return []
    fa, fb = _flat(_unlabelled(_as_read_now(a))), _flat(_unlabelled(b))
    keys = [k for k in dict.fromkeys([*fa, *fb]) if repr(fa.get(k)) != repr(fb.get(k))]

    def text(flat, k):  # (a name with commas blurred the pair unquoted: a trial)
        v = flat.get(k)
        return "-" if v is None else repr(v) if isinstance(v, str) else _text(v)
    return [f"{k.removeprefix('run.')} ({text(fa, k)} in the file, {text(fb, k)} now)"
            for k in keys]


def refuse_other_files(sweep: Sweep, outs: list[str]) -> None:
    """Refuse (``InputError``) a sweep whose output folder holds, under a scenario's file name,
    a run of another configuration or a file that is no result: the sweep would replace it.
    They were replaced with a warning, an earlier sweep's finished results lost (the same
    folder for another base case: a trial); ``overwrite`` in ``run_sweep`` allows it."""
    import h5py

    from .output import _json_default

    base_case = _base_case(sweep.base)
    other = []
    for ch, out in zip(sweep.scenarios, outs, strict=True):
        case, state = _scenario(base_case, ch, out)
        if state == "other":
            other.append((Path(out), json.dumps(case.to_dict(), default=_json_default)))
    if not other:
        return
    path, config = other[0]
    try:
        with h5py.File(path, "r") as f:
            stored = f.attrs.get("configuration")
            done = "an HDF5 file that is no result of taichi-ocl" if stored is None else \
                "a finished run" if f.attrs.get("complete") else "an unfinished run"
    except OSError:
        stored, done = None, "no result taichi-ocl can read"
    keys = differing_keys(stored, config)
    shown = 6
    why = (f"{done} of another configuration (" + "; ".join(keys[:shown])
           + (f"; {len(keys) - shown} more" if len(keys) > shown else "") + ")") if keys \
        else done
    n = len(other) - 1
    more = f" ({n} more scenario file{'s' * (n > 1)} of this sweep hold{'s' * (n == 1)} other " \
        "runs too)" if n else ""
    cut = "; a scenario of this sweep cut short unreadable (a killed worker) is run again with " \
        "--overwrite too" if done.startswith("no result") else ""
    raise InputError(
        f"{path} holds {why}{more}, which this sweep would replace: expected --overwrite "
        f"to replace them, or another output folder (-o, or the sweep file's output_dir){cut}")


def _all_finished(sweep: Sweep, outs: list[str]) -> list[dict] | None:
    """The summary rows if every scenario's file is finished with its very configuration (as
    ``run_batch`` would find them, none rerun), else None."""
    base_case = _base_case(sweep.base)
    cases = []
    for ch, out in zip(sweep.scenarios, outs, strict=True):
        case, state = _scenario(base_case, ch, out)
        if state != "finished":
            return None
        cases.append(case)
    return [_summary_row(Path(out), ch, len(c.pantographs), True)
            for ch, out, c in zip(sweep.scenarios, outs, cases, strict=True)]


def balanced_tasks(members: list[int], steps: dict[int, int], size: int) -> list[list[int]]:
    """Split scenarios into tasks of at most ``size`` lanes with about equal time steps each.

    A lane stops at its own end, so a task's work is the sum of its lanes' steps: a speed sweep
    cut in order gives one worker all the slow (long) runs. Longest first, each to the task
    with the fewest steps that still has room; every task keeps ``size`` lanes but the last
    (one kernel size for all workers). Each task lists its scenarios in sweep order."""
    n_tasks = -(-len(members) // size)
    room = [size] * n_tasks
    room[-1] = len(members) - size * (n_tasks - 1)
    tasks: list[list[int]] = [[] for _ in range(n_tasks)]
    load = [0] * n_tasks
    for i in sorted(members, key=lambda i: (-steps[i], i)):
        t = min((t for t in range(n_tasks) if len(tasks[t]) < room[t]), key=lambda t: load[t])
        tasks[t].append(i)
        load[t] += steps[i]
    return [sorted(t) for t in tasks]


def run_sweep(sweep: Sweep, scheduler: str | None = None, n_workers: int | None = None,
              lanes: int | None = None, use_server: bool = False,
              overwrite: bool = False) -> list[dict]:
    """Run every scenario on Dask; write summary.csv, summary.h5 and plots; return the rows.
    ``sweep``: a ``Sweep`` (``load_sweep``), or a sweep file's path or tables, loaded so.

    Scenarios that share a catenary and time step are batched: each Dask task runs up to
    ``lanes`` of them as lanes of one kernel (default: the group split evenly over the
    workers); ``lanes=1`` runs them one at a time. ``use_server`` (the command line's): with
    no ``scheduler`` and a worker per core, the cluster the warm server keeps for sweeps
    (``server.kept_cluster``), if one serves this installation, instead of one of its own.
    A scenario's file that holds a run of another configuration is refused (``InputError``)
    unless ``overwrite`` (then it is replaced once its new run completes).
    """
    import os

    if isinstance(sweep, (str, Path, dict)):  # ('str' object has no attribute 'keys': a trial)
        sweep = load_sweep(sweep)
    elif not isinstance(sweep, Sweep):
        raise InputError(f"sweep = a {type(sweep).__name__} object: expected a Sweep "
                         "(load_sweep), or a sweep file's path")
    # (absolute: a kept or given cluster's workers run in folders of their own)
    outs = [str((sweep.output_dir / f"{name}.h5").resolve())
            for name in scenario_names(sweep.keys, sweep.scenarios)]
    if not overwrite:
        refuse_other_files(sweep, outs)
    finished = _all_finished(sweep, outs)
    if finished is None:  # a fault of every scenario told before any cluster or folder
        _check_first_scenario(sweep)
    sweep.output_dir.mkdir(parents=True, exist_ok=True)
    if finished is not None:  # a sweep run again: no cluster to start for nothing (7 s)
        from .driver import progress_log

        progress_log.info("%d scenario%s, every one finished before: none rerun",
                          len(sweep.scenarios), "s" * (len(sweep.scenarios) != 1))
        finished = _every_key(sweep, finished)
        write_summary(sweep, finished)
        if sweep.samples > 1:
            write_montecarlo(sweep, finished)
        return finished
    cores = os.cpu_count() or 1
    if scheduler is None and use_server and n_workers in (None, cores):
        import uuid

        from .server import kept_cluster

        sweep_id = uuid.uuid4().hex  # (its stop reaches its own scenarios on a shared cluster)
        with kept_cluster(cores, sweep_id) as address:
            if address is not None:
                return _run_on(sweep, outs, address, cores, lanes, kept=sweep_id)
    return _run_on(sweep, outs, scheduler, n_workers, lanes)


class DaskScratch:
    """A folder of its own for a cluster's scratch files, Dask's ``temporary-directory`` while
    it lives (Dask's default, ``/tmp/dask-scratch-space``, kept its lock files after every
    sweep: a trial); ``remove`` once the cluster is closed."""

    def __init__(self) -> None:
        import tempfile

        import dask

        self.path = tempfile.mkdtemp(prefix="taichi-ocl-dask-")
        self._before = dask.config.get("temporary-directory", None)
        dask.config.set({"temporary-directory": self.path})

    def remove(self) -> None:
        import dask

        dask.config.set({"temporary-directory": self._before})
        shutil.rmtree(self.path, ignore_errors=True)


def _check_first_scenario(sweep: Sweep) -> None:
    """The first scenario's model and its checks, in the client: a slip that every scenario
    shares (a Monte-Carlo's rms of 3 for 3 mm) was told by a worker, after the cluster's
    start, and left an empty folder (a newcomer's trial). Its warnings are the workers' to
    give."""
    from .model import build_model, range_warnings
    from .variants import with_values

    if not sweep.scenarios:
        return
    case = with_values(_base_case(sweep.base), sweep.scenarios[0])
    root = logging.getLogger("taichi_ocl")
    before = root.level
    root.setLevel(logging.ERROR)  # (said once, by the scenario's own run)
    try:
        range_warnings(build_model(case))
    finally:
        root.setLevel(before)


class ClusterLost(RuntimeError):
    """The cluster a sweep ran on ended under it (the server that kept it was stopped or
    died); what its scenarios computed is in their files."""


def stop_sweep_on(address: str, sweep_id: str) -> None:
    """Stop a sweep's scenarios on the cluster at ``address`` (its client died: a server's
    clean-up, so that its tasks do not step on for nothing and hold its files)."""
    from dask.distributed import Client

    with Client(address, timeout=30) as client:
        client.run(_stop_scenarios, int(signal.SIGTERM), sweep_id)


def _run_on(sweep: Sweep, outs: list[str], scheduler: str | None, n_workers: int | None,
            lanes: int | None, kept: str = "") -> list[dict]:
    """``run_sweep`` on a cluster of its own (``scheduler`` None), the server's kept one
    (``kept``: the sweep's id there) or the one at ``scheduler``."""
    import os

    from dask.distributed import Client, LocalCluster

    # Dask logs every start and stop of its scheduler and workers at INFO: keep the warnings
    # (after its import, which sets its loggers' levels)
    logging.getLogger("distributed").setLevel(logging.WARNING)
    if kept:  # (a kept cluster killed under the sweep: its client's reconnections logged
        # tracebacks, at ERROR from loggers of their own levels, above the one line that says
        # so; a task's own error comes through its future)
        for h in logging.getLogger().handlers:
            h.addFilter(_not_dask)
    cluster = None
    cores = os.cpu_count() or 1
    if scheduler is None:
        n_workers = n_workers or cores
        # no dashboard, and the scheduler's HTTP server on a free port (its default 8787 warns
        # "already in use" when two sweeps run at once)
        scratch = DaskScratch()
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", scheduler_kwargs={"dashboard": False},
                               silence_logs=logging.CRITICAL,  # a worker stopped mid-task
                               local_directory=scratch.path)
        # warns, and one whose scheduler closed first logs a heartbeat's CommClosedError at
        # length (after a resumed Monte-Carlo, 25 lines below its table: a newcomer's trial);
        # a task's own error reaches the client through its future
        client = Client(cluster)
        client.run(_ignore_sigint)  # a Ctrl-C reaches them too: the client stops them in order
    else:
        client = Client(scheduler)
        n_workers = n_workers or max(1, len(client.scheduler_info().get("workers", {})))
    # (a kept cluster's workers are this machine's, one a core, as a cluster of its own's)
    threads = max(1, cores // n_workers) if scheduler is None or kept else None
    from .variants import with_values
    base_case = _base_case(sweep.base)
    groups: dict[str, list[int]] = {}
    steps: dict[int, int] = {}
    for i, s in enumerate(sweep.scenarios):
        case = with_values(base_case, s)
        groups.setdefault(catenary_key(case), []).append(i)
        steps[i] = run_steps(case)
    tasks = []
    for members in groups.values():
        size = lanes or max(1, -(-len(members) // n_workers))
        tasks += balanced_tasks(members, steps, size)
    tasks.sort(key=lambda t: -sum(steps[i] for i in t))  # the longest first
    from distributed import as_completed

    from .driver import progress_log

    progress_log.info("%d scenario%s in %d task%s on %d worker%s%s", len(sweep.scenarios),
                      "s" * (len(sweep.scenarios) != 1), len(tasks), "s" * (len(tasks) != 1),
                      n_workers, "s" * (n_workers != 1),
                      " (the cluster the server keeps)" if kept else "")
    t0 = time.perf_counter()
    try:
        # (a kept cluster's workers write to the server's log: their warnings come back here;
        # they run in a folder of their own, under the server's umask)
        task = run_batch_said if kept else run_batch
        more: dict[str, Any] = {}
        if kept:
            mask = os.umask(0o022)
            os.umask(mask)
            more = {"cwd": os.getcwd(), "umask": mask, "sweep_id": kept}
        futures = [client.submit(task, str(Path(sweep.base).resolve()),
                                 [sweep.scenarios[i] for i in t],
                                 [outs[i] for i in t], lanes=1 if lanes == 1 else None,
                                 threads=threads, pure=False, **more) for t in tasks]
        # the summary's plotting library loads while the workers step (0.5-0.8 s after them)
        threading.Thread(target=_load_plotting, name="load matplotlib", daemon=True).start()
        done, told = 0, set()
        for fut in as_completed(futures):  # a line as each task ends
            if fut.status != "finished":
                break  # a task failed: gather raises its error now, not after the others
            if kept:
                _say_worker(fut.result()[1])
                told.add(fut.key)
            done += len(tasks[futures.index(fut)])
            progress_log.info("  %d of %d scenarios done (%.0f s)", done, len(sweep.scenarios),
                              time.perf_counter() - t0)
        parts = client.gather(futures)
        if kept:
            parts = [rows for rows, _said in parts]
    except BaseException as exc:
        _say_worker(getattr(exc, "worker_said", ()))  # (a failed task's, from its worker)
        if isinstance(exc, KeyboardInterrupt):  # Ctrl-C: the workers' scenarios stop at the end
            # of their chunk (files flushed and marked interrupted), then the workers stop, which
            # Dask reports at length; the command says in one line what is kept. Said at once:
            # the 4-9 s of it went by in silence (a newcomer's trial)
            progress_log.info("  stopping: the scenarios finish their chunk and checkpoint, "
                              "then the %s (a few seconds, longer while their kernels compile; "
                              "Ctrl-C again stops waiting)",
                              "sweep ends (the server keeps its cluster)" if kept else
                              "workers end")
            logging.getLogger("distributed").setLevel(logging.CRITICAL)
            # (and its event loop's, which once printed a NameError from Dask's shutdown)
            logging.getLogger("tornado.application").setLevel(logging.CRITICAL)
            _stop_workers(client, futures if "futures" in locals() else [], kept)
            if kept and "futures" in locals():  # what the stopped tasks' workers said (a
                _say_stopped(futures, told)  # speed's warnings went to the server's log only)
        client.close()
        if cluster is not None:
            cluster.close()
            scratch.remove()
        if kept and not isinstance(exc, KeyboardInterrupt) and _lost(exc):
            raise ClusterLost("the cluster the server kept for sweeps ended under this one (the "
                              "server was stopped or ended)") from None
        raise
    client.close()
    closing = None
    if cluster is not None:  # the workers stop (0.3-0.5 s) while the summary is written
        def close() -> None:
            cluster.close()
            scratch.remove()

        closing = threading.Thread(target=close, name="close the cluster")
        closing.start()
    try:
        by_index = {i: row for t, rows in zip(tasks, parts, strict=True)
                    for i, row in zip(t, rows, strict=True)}
        rows = _every_key(sweep, [by_index[i] for i in range(len(sweep.scenarios))])
        write_summary(sweep, rows)
        if sweep.samples > 1:
            write_montecarlo(sweep, rows)
    finally:
        if closing is not None:
            closing.join()
    return rows


STOP_WAIT_S = 30.0  #: how long an interrupted sweep waits for its scenarios' chunks to end


def _stop_workers(client, futures: list, sweep_id: str = "") -> None:
    """Ask every worker's scenarios of this sweep to stop at the end of their chunk and wait
    for them (a second Ctrl-C stops waiting); then withdraw the request (a scheduler of one's
    own keeps its workers for the next sweep; a request left by a second Ctrl-C names this
    sweep alone)."""
    from distributed import wait

    with contextlib.suppress(Exception, KeyboardInterrupt):
        client.run(_stop_scenarios, int(signal.SIGINT), sweep_id)
        if futures:
            wait(futures, timeout=STOP_WAIT_S)
        client.run(_stop_scenarios, 0, sweep_id)


def _say_stopped(futures: list, told: set) -> None:
    """Log what the kept cluster's workers said for the tasks of a stopped sweep not yet told,
    the ones that ended (interrupted, with their rows) or failed."""
    for fut in futures:
        if fut.key in told:
            continue
        with contextlib.suppress(Exception, KeyboardInterrupt):
            if fut.status == "finished":
                _say_worker(fut.result(timeout=5)[1])
            elif fut.status == "error":
                _say_worker(getattr(fut.exception(timeout=5), "worker_said", ()))


def _not_dask(record: logging.LogRecord) -> bool:
    """Leaves out Dask's, Tornado's and asyncio's records (a sweep on a kept cluster)."""
    return not record.name.startswith(("distributed", "tornado", "asyncio"))


def _lost(exc: BaseException) -> bool:
    """Whether a sweep's error is its cluster's end (its connection lost, its futures
    cancelled), not a task's own."""
    names = {t.__name__ for t in type(exc).__mro__}
    return bool(names & {"CommClosedError", "StreamClosedError", "FutureCancelledError",
                         "CancelledError", "TimeoutError", "OSError"})


def _load_plotting() -> None:
    from .plotting import pyplot

    pyplot()


#: a summary column's unit from its name's ending (the keys' and the statistics' names end in
#: their unit), longest first; "1" for counts and flags
_SUFFIX_UNITS = (("_N_s_m", "N s/m"), ("_N_m2", "N m^2"), ("_kg_m", "kg/m"), ("_km_h", "km/h"),
                 ("_m_s2", "m/s^2"), ("_N_m", "N/m"), ("_percent", "%"), ("_mm", "mm"),
                 ("_kg", "kg"), ("_Hz", "Hz"), ("_N", "N"), ("_m", "m"), ("_s", "s"),
                 ("aero_coefficients", "N, N h/km, N h^2/km^2"))


def column_unit(name: str) -> str:
    """The unit of a summary column (``summary.h5``'s ``unit`` attribute, as a result file's)."""
    return next((u for end, u in _SUFFIX_UNITS if name.endswith(end)), "1")


def _every_key(sweep: Sweep, rows: list[dict]) -> list[dict]:
    """The rows, each with every swept key first: in a list sweep whose scenarios set
    different keys, a scenario's row lacked the keys it left to the base run file, and the
    summary's plot ended in a KeyError (a newcomer's trial of docs/sweeps.md's example); such a
    key's cell is the value the scenario ran with, the base file's."""
    if all(k in r for r in rows for k in sweep.keys):
        return rows
    from .config.files import case_key, get_key
    from .variants import with_values

    base, out = _base_case(sweep.base), []
    for changes, row in zip(sweep.scenarios, rows, strict=True):
        tree = None
        keys = {}
        for k in sweep.keys:
            if k in row:
                keys[k] = row[k]
            else:
                tree = tree or with_values(base, changes).to_dict()
                keys[k] = get_key(tree, case_key(k))
        out.append({**keys, **{c: v for c, v in row.items() if c not in keys}})
    return out


#: row keys for the terminal table's notes, not columns of summary.csv or the HDF5 summary
TABLE_ONLY = ("_aerodynamic",)


def write_summary(sweep: Sweep, rows: list[dict]) -> None:
    import h5py

    from .output import SUMMARY_FORMAT

    rows = _every_key(sweep, rows)
    columns = list(dict.fromkeys(k for r in rows for k in r if not k.endswith(TABLE_ONLY)))
    with open(sweep.output_dir / "summary.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        # (floats to 12 significant digits: 140.71300000000002 for the target, a trial)
        w.writerows([{k: float(f"{v:.12g}") if isinstance(v, float) else v
                      for k, v in r.items()} for r in rows])
    with h5py.File(sweep.output_dir / "summary.h5", "w") as f:
        for c in columns:
            vals = [r.get(c) for r in rows]
            if all(isinstance(v, (bool, np.bool_)) for v in vals):  # flags as flags, whole
                f[c] = np.array(vals, dtype=bool)  # numbers as whole numbers (the seeds and
            elif all(isinstance(v, (int, np.integer)) and not isinstance(v, bool)  # 'complete'
                     for v in vals):  # were float64: a researcher's trial)
                f[c] = np.array(vals, dtype=np.int64)
                f[c].attrs["unit"] = column_unit(c)
            elif all(isinstance(v, (int, float, bool, np.floating)) for v in vals):
                f[c] = np.array(vals, dtype=float)
                f[c].attrs["unit"] = column_unit(c)
            else:
                f[c] = np.array([str(v) for v in vals], dtype=h5py.string_dtype())
        f.attrs["format"] = SUMMARY_FORMAT  # (read by output.inspect: not a run's result)
        f.attrs["base"] = str(sweep.base)
        f.attrs["keys"] = json.dumps(list(sweep.keys))
    if sweep.samples == 1:  # a Monte-Carlo sweep draws its distributions instead
        _plots(sweep, rows)


#: the statistics a Monte-Carlo summary describes, with their unit
#: the histograms' titles of MC_QUANTITIES
MC_TITLES = {"mean_N": "mean contact force Fm", "std_N": "standard deviation σ",
             "mean_plus_3std_N": "statistical maximum Fm + 3σ",
             "mean_minus_3std_N": "statistical minimum Fm − 3σ",
             "max_N": "actual maximum (filtered)", "min_N": "actual minimum (filtered)",
             "contact_loss_percent": "contact loss", "max_uplift_at_supports_mm":
             "largest uplift at the supports"}
FEW_SAMPLES = 20  #: below this many samples the 5 / 95 % percentiles are said to be rough
MC_QUANTITIES = (("mean_N", "N"), ("std_N", "N"), ("mean_plus_3std_N", "N"),
                 ("mean_minus_3std_N", "N"), ("max_N", "N"), ("min_N", "N"),
                 ("contact_loss_percent", "%"), ("max_uplift_at_supports_mm", "mm"))


#: how the Monte-Carlo table names each quantity ('mean_N mean 149.452 N' read oddly: a
#: designer's trial), and the decimals it shows them with
MC_LABELS = {"mean_N": "Fm", "std_N": "σ", "mean_plus_3std_N": "Fm+3σ",
             "mean_minus_3std_N": "Fm-3σ", "max_N": "Fmax", "min_N": "Fmin",
             "contact_loss_percent": "contact loss", "max_uplift_at_supports_mm": "uplift"}
MC_DECIMALS = {"N": 1, "%": 2, "mm": 1}

#: the range a quantity can take: its confidence interval is kept inside it (a contact loss
#: of '80.975 to 116.249 %' from 2 samples: a newcomer's trial)
BOUNDS = {"contact_loss_percent": (0.0, 100.0), "max_uplift_at_supports_mm": (0.0, np.inf)}


def distribution(values: np.ndarray, bounds: tuple[float, float] = (-np.inf, np.inf)
                 ) -> dict[str, float]:
    """Sample statistics of one quantity over the Monte-Carlo samples (NaN: a sample that did
    not finish is left out and counted): mean, standard deviation, the 95 % confidence interval
    of the mean (Student t, within ``bounds``, the values the quantity can take), the
    5 / 50 / 95 % percentiles, min and max."""
    from scipy import stats  # imported here: only a Monte-Carlo summary needs it

    v = np.asarray(values, dtype=float)
    ok = v[np.isfinite(v)]
    n = len(ok)
    out = {"samples": n, "missing": len(v) - n}
    if n == 0:
        return out | {k: float("nan") for k in ("mean", "std", "ci95_low", "ci95_high", "p05",
                                                "p50", "p95", "min", "max")}
    mean = float(ok.mean())
    std = float(ok.std(ddof=1)) if n > 1 else float("nan")
    half = float(stats.t.ppf(0.975, n - 1) * std / np.sqrt(n)) if n > 1 else float("nan")
    p05, p50, p95 = (float(q) for q in np.percentile(ok, [5.0, 50.0, 95.0]))
    low, high = max(mean - half, bounds[0]), min(mean + half, bounds[1])
    return out | {"mean": mean, "std": std, "ci95_low": low, "ci95_high": high,
                  "p05": p05, "p50": p50, "p95": p95, "min": float(ok.min()),
                  "max": float(ok.max())}


def montecarlo_groups(sweep: Sweep, rows: list[dict]) -> dict[tuple, list[dict]]:
    """The samples of every scenario, by the scenario's values (every key but the seed); the
    baseline runs are not samples (``montecarlo_baselines``)."""
    others = [k for k in sweep.keys if k != SEED_KEY]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if not _baseline_row(r):
            groups.setdefault(tuple(r.get(k) for k in others), []).append(r)
    return groups


def _baseline_row(row: dict) -> bool:
    """A summary row of a baseline run (named so by ``scenario_names``)."""
    return str(row.get("scenario", "")).split("_")[-1] == "baseline"


class Baselines:
    """The baseline run of every scenario (``baseline = true``), found by the scenario's
    values, as ``montecarlo_groups`` keys them (every key but the seed; those the baseline
    sets, a swept rms, left out of the match)."""

    def __init__(self, sweep: Sweep, rows: list[dict]):
        from .config.files import case_key

        others = [k for k in sweep.keys if k != SEED_KEY]
        self._kept = [i for i, k in enumerate(others) if case_key(k) not in BASELINE]
        self._rows = {self._key(tuple(r.get(k) for k in others)): r
                      for r in rows if _baseline_row(r)}

    def _key(self, values: tuple) -> tuple:
        return tuple(values[i] for i in self._kept)

    def __bool__(self) -> bool:
        return bool(self._rows)

    def __contains__(self, values: tuple) -> bool:
        return self._key(values) in self._rows

    def __getitem__(self, values: tuple) -> dict:
        return self._rows[self._key(values)]

    def get(self, values: tuple, default=None):
        return self._rows.get(self._key(values), default)


def montecarlo_baselines(sweep: Sweep, rows: list[dict]) -> Baselines:
    """The baseline run of every scenario (``baseline = true``), by the scenario's values."""
    return Baselines(sweep, rows)


def write_montecarlo(sweep: Sweep, rows: list[dict]) -> list[dict]:
    """``montecarlo.csv`` (one row per scenario, pantograph and statistic) and
    ``montecarlo.png`` (histograms); returns the csv rows."""
    others = [k for k in sweep.keys if k != SEED_KEY]
    pantos = sorted({int(c.split("_")[0][1:]) for r in rows for c in r
                     if c.startswith("p") and c.split("_")[0][1:].isdigit()})
    from . import code_version

    out = []
    nominal = montecarlo_baselines(sweep, rows)
    for values, members in montecarlo_groups(sweep, rows).items():
        # what a sample's rerun needs: the base case, its seed, the code (a report's reader
        # has the CSV alone)
        seeds = " ".join(str(m.get(SEED_KEY)) for m in members)
        for p in pantos:
            for q, unit in MC_QUANTITIES:
                d = distribution(np.array([m.get(f"p{p}_{q}", np.nan) for m in members]),
                                 BOUNDS.get(q, (-np.inf, np.inf)))
                if sweep.baseline:  # the scenario without its drawn deviations
                    d["baseline"] = float(nominal.get(values, {}).get(f"p{p}_{q}", np.nan))
                out.append({**dict(zip(others, values, strict=True)), "pantograph": p,
                            "quantity": q, "unit": unit, **d, "base": str(sweep.base),
                            "seeds": seeds, "code_version": code_version()})
    with open(sweep.output_dir / "montecarlo.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(dict.fromkeys(k for r in out for k in r)))
        w.writeheader()
        w.writerows(out)
    _histograms(sweep, rows, pantos)
    return out


def format_grid(rows: list[dict]) -> str:
    """Every scenario's contact-force statistics as a terminal table (per pantograph)."""
    cols = (("mean", "mean_N", 1), ("std", "std_N", 1), ("m+3s", "mean_plus_3std_N", 1),
            ("m-3s", "mean_minus_3std_N", 1), ("max", "max_N", 1), ("min", "min_N", 1),
            ("loss%", "contact_loss_percent", 2), ("uplift", "max_uplift_at_supports_mm", 1),
            ("target", "target_mean_N", 1),  # (EN 50367's, as run prints it: a newcomer's trial)
            ("static", "static_force_N", 1))  # (the pantograph's, as it ran: a trial)
    pantos = sorted({int(c.split("_")[0][1:]) for r in rows for c in r
                     if c.startswith("p") and c.split("_")[0][1:].isdigit()})
    width = max([len("scenario"), *(len(r["scenario"]) for r in rows)])
    lines = [f"{'scenario':<{width}}  p" + "".join(f"{h:>8}" for h, _, _ in cols),
             f"{'':<{width}}   " + "".join(f"{u:>8}" for u in ["N"] * 6 + ["", "mm", "N", "N"])]
    for r in rows:
        for p in pantos:
            cells = "".join(f"{r.get(f'p{p}_{q}', np.nan):8.{d}f}" for _, q, d in cols)
            note = "" if r.get("complete", True) else f"  (not complete: {r.get('message', '')})"
            lines.append(f"{r['scenario']:<{width}} {p:2d}{cells}{note}")
    for p in pantos:  # pantographs pressing with other static forces: said, as it moves every
        forces = {r.get(f"p{p}_static_force_N") for r in rows}  # statistic with it
        forces = sorted(f for f in forces if f is not None and np.isfinite(f))
        if len(forces) > 1:
            lines.append(f"pantograph {p} presses with another static force in some scenarios "
                         f"({forces[0]:g}-{forces[-1]:g} N: its mean force follows it)")
        lines += _no_aero_note(rows, p)
    return "\n".join(lines)


#: a mean this far from EN 50367's target, with no aerodynamic force, is said under the table
AERO_NOTE_SHARE = 0.1


def _no_aero_note(rows: list[dict], p: int) -> list[str]:
    """A pantograph without an aerodynamic force in every scenario, over speeds whose targets
    differ, and a mean far from the target: its mean stays at its static force while the
    target rises (a speed sweep's flat means beside the target read as the line's: a
    researcher's trial)."""
    if any(r.get(f"p{p}_aerodynamic", True) for r in rows):
        return []
    targets = [r.get(f"p{p}_target_mean_N", np.nan) for r in rows]
    means = [r.get(f"p{p}_mean_N", np.nan) for r in rows]
    far = [abs(m - t) > AERO_NOTE_SHARE * t for m, t in zip(means, targets, strict=True)
           if np.isfinite(m) and np.isfinite(t)]
    finite = [t for t in targets if np.isfinite(t)]
    if not any(far) or len(finite) < 2 or max(finite) - min(finite) < 1.0:
        return []
    return [f"pantograph {p} has no aerodynamic force in any scenario: its mean force stays near "
            "its static force while EN 50367's target rises with the speed (its file's "
            "aero_coefficients give the force that rises with it)"]


def format_montecarlo(sweep: Sweep, rows: list[dict]) -> str:
    """The distributions as a terminal table: mean, 95 % CI of the mean, std, 5-95 %."""
    others = [k for k in sweep.keys if k != SEED_KEY]
    lines = []
    nominal = montecarlo_baselines(sweep, rows)
    for values, members in montecarlo_groups(sweep, rows).items():
        label = ", ".join(key_value_label(k, v) for k, v in zip(others, values, strict=True))
        lines.append(f"Monte-Carlo, {len(members)} samples" + (f", {label}" if label else "")
                     + ":")
        pantos = sorted({int(c.split("_")[0][1:]) for r in members for c in r
                         if c.startswith("p") and c.split("_")[0][1:].isdigit()})
        for p in pantos:
            for q, unit in MC_QUANTITIES:
                d = distribution(np.array([m.get(f"p{p}_{q}", np.nan) for m in members]),
                                 BOUNDS.get(q, (-np.inf, np.inf)))
                k = MC_DECIMALS.get(unit, 3)
                lines.append(
                    f"  pantograph {p} {MC_LABELS.get(q, q):<13} mean over the samples "
                    f"{d['mean']:7.{k}f} {unit:<2} (its 95 % CI {d['ci95_low']:.{k}f} to "
                    f"{d['ci95_high']:.{k}f}), std {d['std']:.{k}f}, 5-95 % {d['p05']:.{k}f} "
                    f"to {d['p95']:.{k}f}"
                    + (f", {int(d['missing'])} missing" if d["missing"] else "")
                    + (f"; baseline {nominal[values].get(f'p{p}_{q}', np.nan):.{k}f}"
                       if values in nominal else ""))
        lines.append("  (each run's statistic, over the samples; CI: the Student-t 95 % "
                     "confidence interval of that mean, within the values a quantity can take, "
                     "contact loss 0-100 %; 5-95 %: the samples' percentiles, linear between "
                     "them: the spread of the samples; montecarlo.csv has every figure in full)")
        if len(members) < FEW_SAMPLES:
            lines.append(f"  ({len(members)} samples: the 5-95 % ranges rest on few of them; "
                         "the mean's confidence interval allows for it)")
        if values in nominal:
            lines.append(f"  (baseline: the same scenario without its drawn deviations, "
                         f"{nominal[values]['file']})")
    return "\n".join(lines)


def _histograms(sweep: Sweep, rows: list[dict], pantos: list[int]) -> None:
    """Every statistic's histogram over the samples, its mean (solid) and 5 / 95 % percentiles
    (dotted) marked, the EN 50367 target on the mean's panel; counts in whole samples."""
    from matplotlib.ticker import MaxNLocator

    from .plotting import pyplot

    plt = pyplot()

    others = [k for k in sweep.keys if k != SEED_KEY]
    fig, axes = plt.subplots(2, 4, figsize=(17, 8))
    groups = montecarlo_groups(sweep, rows)
    nominal = montecarlo_baselines(sweep, rows)
    # the legends name the keys whose values differ between the scenarios, the title the
    # others (every key in every legend spilled over the panels: a researcher's trial)
    varying = [i for i in range(len(others)) if len({v[i] for v in groups}) > 1]
    for ax, (q, unit) in zip(axes.ravel(), MC_QUANTITIES, strict=True):
        for colour, (values, members) in enumerate(groups.items()):
            label = ", ".join(key_value_label(others[i], values[i]) for i in varying)
            for p in pantos:
                data = np.array([m.get(f"p{p}_{q}", np.nan) for m in members], dtype=float)
                data = data[np.isfinite(data)]
                if not len(data):
                    continue
                who = f"pantograph {p}" if len(pantos) > 1 else ""
                d = distribution(data, BOUNDS.get(q, (-np.inf, np.inf)))
                c = f"C{(colour * len(pantos) + pantos.index(p)) % 10}"
                # the scenario's values in the legend only if there are several (else in
                # the title: long labels squeezed the panels)
                text = "; ".join(t for t in (label if len(groups) > 1 else "", who) if t)
                ax.hist(data, bins=max(5, min(30, len(data) // 5)), alpha=0.5, color=c,
                        label=(f"{text}: " if text else "") + f"mean {d['mean']:.4g}, its 95 % CI "
                              f"±{(d['ci95_high'] - d['ci95_low']) / 2:.2g}")
                ax.axvline(d["mean"], color=c, lw=1.2)
                for pq in ("p05", "p95"):
                    ax.axvline(d[pq], color=c, lw=0.9, ls=":")
                plain = nominal.get(values, {}).get(f"p{p}_{q}")
                if plain is not None and np.isfinite(plain):  # the run without the deviations
                    ax.axvline(plain, color=c, lw=1.6, ls="-.",
                               label=f"{text + ': ' if text else ''}baseline {plain:.4g}")
                target = [m.get(f"p{p}_target_mean_N") for m in members]
                if q == "mean_N" and target and target[0] is not None:
                    aim = float(target[0])
                    span = max(float(np.ptp(data)), 1e-9)
                    label = f"EN 50367 target {aim:.4g} N"
                    if data.min() - 2.0 * span <= aim <= data.max() + 2.0 * span:
                        ax.axvline(aim, color="k", ls="--", lw=1.0, label=label)
                    else:  # far off: said in the legend (drawn, it squashed the histogram to a
                        # sliver: a newcomer's trial)
                        side = "above" if aim > data.max() else "below"
                        ax.plot([], [], color="k", ls="--", lw=1.0,
                                label=f"{label} (far {side} these samples)")
        ax.set(title=MC_TITLES[q], xlabel=f"{MC_TITLES[q].split(' (')[0]} ({unit})",
               ylabel="samples")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # whole samples
        ax.xaxis.set_major_locator(MaxNLocator(nbins=4))  # (the labels overlapped)
        ax.ticklabel_format(axis="x", useOffset=False)
        if ax.get_legend_handles_labels()[0]:  # (a statistic NaN in every sample has none:
            ax.legend(fontsize=7)  # matplotlib's "no artists" warning reached the terminal)
    n = max(len(m) for m in groups.values())
    few = " (few: the 5-95 % percentiles, dotted, are rough)" if n < FEW_SAMPLES else ""
    values = next(iter(groups))
    only = ", ".join(key_value_label(others[i], values[i]) for i in range(len(others))
                     if i not in varying)
    import textwrap

    title = (f"Monte-Carlo of {sweep.base.name}" + (f", {only}" if only else "")
             + f": {n} samples per scenario{few}; mean solid, 5 and 95 % dotted"
             + ("; the baseline (no drawn deviation) dash-dotted" if nominal else ""))
    fig.suptitle("\n".join(textwrap.wrap(title, 150)))  # (a long one was cut off at both
    # ends: a pantograph maker's trial)
    import warnings

    with warnings.catch_warnings():  # (matplotlib's "tight layout not applied" reached the
        warnings.simplefilter("ignore", UserWarning)  # user's terminal: a trial)
        fig.tight_layout()
    fig.savefig(sweep.output_dir / "montecarlo.png", dpi=100)
    plt.close(fig)


#: unit suffixes of configuration keys, longest first
_KEY_UNITS = (("_N_s_m", "N s/m"), ("_N_m2", "N m²"), ("_kg_m", "kg/m"), ("_km_h", "km/h"),
              ("_m_s2", "m/s²"), ("_m_s", "m/s"), ("_N_m", "N/m"), ("_Hz", "Hz"), ("_kg", "kg"),
              ("_mm", "mm"), ("_N", "N"), ("_s", "s"), ("_m", "m"))

#: the summary panels: title, unit, [(quantity, label, style)]
_PANELS = (
    # (the target is an aim for a pantograph whose uplift grows with speed; a constant static
    # force, as the EN 50318 reference pantograph's, does not follow it: a newcomer asked)
    ("mean contact force Fm", "N", [("mean_N", "Fm", "o-"),
                                    ("target_mean_N", "EN 50367 target mean force",
                                     "k--")]),
    ("standard deviation σ", "N", [("std_N", "σ", "o-")]),
    ("statistical extremes Fm ± 3σ", "N", [("mean_plus_3std_N", "Fm + 3σ", "o-"),
                                           ("mean_minus_3std_N", "Fm − 3σ", "s-")]),
    ("actual extremes (0–20 Hz)", "N", [("max_N", "max", "o-"), ("min_N", "min", "s-")]),
    ("contact loss", "%", [("contact_loss_percent", "loss", "o-")]),
    ("largest uplift at the supports", "mm", [("max_uplift_at_supports_mm", "uplift", "o-")]),
)
_MIN_SPAN = {"N": 20.0, "mm": 10.0, "%": 1.0}  #: smallest y range shown, so noise looks small


def _base_said(sweep: Sweep) -> list[str]:
    """The speed and analysed stretch of the scenarios where all share them, for the summary's
    title (it gave neither: a trial; a stretch a swept line key moved was given as the base
    case's: a review)."""
    from .preflight import analysed_stretch
    from .variants import with_values

    try:
        base = _base_case(sweep.base)
        cases = [with_values(base, ch) for ch in sweep.scenarios] or [base]
    except (ConfigError, OSError):
        return []
    speeds = {"/".join(f"{t.speed_km_h:g}" for t in c.run.all_trains()) for c in cases}
    stretches = {analysed_stretch(c, run_steps(c)) for c in cases}
    out = [f"{next(iter(speeds))} km/h"] if len(speeds) == 1 else []
    if len(stretches) == 1:
        s0, s1 = next(iter(stretches))
        out.append(f"stretch {s0:g}-{s1:g} m")
    return out


def _key_words(key: str) -> tuple[str, str]:
    """``run.train.speed_km_h`` -> ``("train speed", "km/h")``."""
    parts = [p for p in key.split(".") if p != "run"]
    leaf, unit = parts[-1], ""
    for suffix, name in _KEY_UNITS:
        if leaf.endswith(suffix):
            leaf, unit = leaf[: -len(suffix)], name
            break
    words = " ".join(parts[:-1] + [leaf]).replace("_", " ")
    # 'pantograph 1 offset', not 'pantographs[1] offset' (an axis label read as code: a trial)
    return re.sub(r"\b(pantograph|train|section)s\[(\d+)\]", r"\1 \2", words), unit


def key_label(key: str) -> str:
    """An axis label: ``train speed (km/h)``."""
    words, unit = _key_words(key)
    return f"{words} ({unit})" if unit else words


def key_value_label(key: str, value: Any) -> str:
    """A legend entry: ``pantograph 0 static force = 70 N``."""
    words, unit = _key_words(key)
    return f"{words} = {value_text(value)}{' ' + unit if unit else ''}"


def _y_limits(ax, values: list[float], unit: str) -> None:
    vals = [v for v in values if np.isfinite(v)]
    if not vals:
        return
    lo, hi = min(vals), max(vals)
    span = max(hi - lo, _MIN_SPAN.get(unit, 0.0), 0.1 * max(abs(lo), abs(hi)))
    mid = 0.5 * (lo + hi)
    bottom = mid - 0.6 * span
    if unit in ("%", "mm") or (lo >= 0 and bottom < 0):
        bottom = max(bottom, 0.0) if lo >= 0 else bottom
    if bottom == 0.0 and lo == 0.0:  # a line at 0 (no contact loss) above the axis, not on it
        bottom = -0.03 * span  # (hidden there: a trial)
    ax.set_ylim(bottom, bottom + 1.2 * span)


def _plots(sweep: Sweep, rows: list[dict]) -> None:
    from .plotting import pyplot

    plt = pyplot()

    numeric = [k for k in sweep.keys if all(isinstance(r[k], (int, float)) for r in rows)]
    if not numeric:
        return
    x_key, others = numeric[0], [k for k in sweep.keys if k != numeric[0]]
    # a key of one value goes in the title, not in every legend entry (a newcomer's trial)
    fixed = [k for k in others if len({repr(r.get(k)) for r in rows}) == 1]
    others = [k for k in others if k not in fixed]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in others), []).append(r)
    pantos = sorted({int(c.split("_")[0][1:]) for r in rows for c in r if c.startswith("p")
                     and c.split("_")[0][1:].isdigit()})
    fig, axes = plt.subplots(2, 3, figsize=(14, 8))
    for ax, (title, unit, lines) in zip(axes.ravel(), _PANELS, strict=True):
        values: list[float] = []
        for colour, (g, members) in enumerate(groups.items()):
            members = sorted(members, key=lambda r: r[x_key])
            xs = [m[x_key] for m in members]
            for p in pantos:
                label = ", ".join(key_value_label(k, v) for k, v in zip(others, g, strict=True))
                who = f"pantograph {p}" if len(pantos) > 1 else ""
                for q, name, style in lines:
                    target = q == "target_mean_N"
                    if target and (p != pantos[0] or colour > 0):
                        continue  # the target depends on the speed and supply only: drawn once
                    ys = [m[f"p{p}_{q}"] for m in members]  # (the uplift is each
                    values += ys  # pantograph's own, nearest to the support)
                    text = name if target else "; ".join(t for t in (name, who, label) if t)
                    colour_of = {} if style.startswith("k") else \
                        {"color": f"C{(colour * len(pantos) + pantos.index(p)) % 10}"}
                    ax.plot(xs, ys, style, ms=3, lw=1.2, label=text, **colour_of)
        _y_limits(ax, values, unit)
        ax.set(title=title, xlabel=key_label(x_key), ylabel=f"{title.split(' (')[0]} ({unit})")
        ax.grid(alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()  # the target last (it came between
        order = sorted(range(len(labels)), key=lambda i: labels[i].startswith("EN 50367"))
        ax.legend([handles[i] for i in order], [labels[i] for i in order],  # the pantographs)
                  fontsize=6 if len(groups) * len(pantos) > 4 else 7, loc="best", framealpha=0.6)
    also = ", ".join([key_value_label(k, rows[0].get(k)) for k in fixed] + _base_said(sweep))
    fig.suptitle(f"sweep of {sweep.base.name}: contact-force statistics over the analysed stretch"
                 + (f" ({also})" if also else ""))
    # fixed margins for this fixed grid (tight_layout took 0.3-0.4 s of a 19 s sweep)
    fig.subplots_adjust(left=0.05, right=0.985, bottom=0.07, top=0.92, wspace=0.24, hspace=0.3)
    fig.savefig(sweep.output_dir / "summary.png", dpi=100)
    plt.close(fig)
