"""Variants of a resolved case: change any configuration key, re-validate.

Keys are dotted paths into ``Case.to_dict()``: ``line.supports.registration_arm_mass_kg``,
``run.contact.stiffness_N_m`` (or ``contact.stiffness_N_m``: a key that is not ``line.…`` or
``pantographs[i].…`` is a run-file key), ``pantographs[0].static_force_N``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .config import (
    Case,
    ConfigError,
    build_case,
    case_key,
    flatten,
    load_line,
    load_pantograph,
    set_key,
    shown_source,
    to_dict,
)
from .config.files import _referenced, _speeds, changes_text, checked_changes, follow_speeds
from .config.line import mark_said, said


def _strip_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [_strip_none(v) for v in obj]
    return obj


def _static_force_follows(tree: dict, flat: dict[str, Any], ctx: str) -> None:
    """A pantograph's static force is its file's ``static_force_N`` unless its placement in the
    run file overrides it (``train.pantographs[j].static_force_N``): a change of
    ``pantographs[i].static_force_N`` then goes to the placement too, else the override would
    win and the change be lost without a word; both changed to different values is refused."""
    run = tree["run"]
    trains = run["trains"] if run.get("trains") else [run.get("train") or {}]
    placements = [(f"run.trains[{t}]" if run.get("trains") else "run.train", j, pl)
                  for t, tr in enumerate(trains) for j, pl in enumerate(tr.get("pantographs") or [])]
    for i, (where, j, pl) in enumerate(placements):
        mine, theirs = f"pantographs[{i}].static_force_N", f"{where}.pantographs[{j}].static_force_N"
        if mine not in flat:
            continue
        if theirs in flat and flat[theirs] != flat[mine]:
            raise ConfigError(f"{ctx}: '{mine}' = {flat[mine]!r} and "
                              f"'{theirs.removeprefix('run.')}' = {flat[theirs]!r}: the same "
                              "pantograph's static force twice; expected one of them")
        if isinstance(pl, dict) and pl.get("static_force_N") is not None:
            pl["static_force_N"] = flat[mine]


def _named_files(run: dict) -> tuple[Any, list]:
    """The line file and each placement's pantograph file (train order) a run table names."""
    trains = run.get("trains") or [run.get("train") or {}]
    models = [pl.get("model") if isinstance(pl, dict) else None
              for tr in trains if isinstance(tr, dict) for pl in (tr.get("pantographs") or [])]
    return run.get("line"), models


def _run_folder(case: Case) -> Path:
    """The folder of the run file a case was read from (where the files it names are looked
    for first, as ``load_case`` does); the working folder for a case of no file."""
    path = Path(case.source.split(" [", 1)[0])
    return path.parent if path.is_file() else Path.cwd()


def _files_named_anew(tree: dict, case: Case, source: str) -> None:
    """A change of the line file or of a placement's pantograph file (``line``,
    ``train.pantographs[j].model``, or a whole train) reads that file into the tree: the
    resolved tables were the old files' (a sweep over line files ran the base line in every
    scenario, labelled with the other's name: a designer's trial)."""
    line, models = _named_files(tree["run"])
    old_models = [pl.model for _, pl in case.run.placements()]
    folder, shown = _run_folder(case), shown_source(source)
    if isinstance(line, str) and line != case.run.line:
        tree["line"] = load_line(_referenced(line, folder, shown, "line", "line")).to_table()
    if models != old_models:
        run, tables = tree["run"], []
        where = [f"trains[{t}]" if run.get("trains") else "train"
                 for t, tr in enumerate(run.get("trains") or [run.get("train") or {}])
                 if isinstance(tr, dict) for _ in (tr.get("pantographs") or [])]
        for i, model in enumerate(models):
            if i < len(old_models) and model == old_models[i] or not isinstance(model, str):
                tables.append(tree["pantographs"][i] if i < len(tree["pantographs"]) else {})
                continue
            j = sum(w == where[i] for w in where[:i])
            file = _referenced(model, folder, shown, f"{where[i]}.pantographs[{j}].model",
                               "pantograph")
            tables.append(to_dict(load_pantograph(file)))
        tree["pantographs"] = tables


def _one_section_key(key: str, tree: dict) -> str:
    """``line.sections[0].KEY`` of a line of one tension section is ``line.KEY`` (its table
    has the section's keys directly: ``Line.to_table``), as a file of ``[[line.sections]]``
    and its messages name it (refused as "no list 'sections'": a designer's trial)."""
    if key.startswith("line.sections[0].") and "sections" not in tree["line"]:
        return "line." + key.removeprefix("line.sections[0].")
    return key


def with_values(case: Case, changes: dict[str, Any], label: str = "",
                source: str | None = None) -> Case:
    """A new, validated case with the given keys changed (the syntax of ``load_case``'s
    overrides: ``"train.speed_km_h"`` or ``"run.train.speed_km_h"``, ``"line.…"``,
    ``"pantographs[0].…"``; a dict value merges into the table it names). ``source`` names
    the case (default: the base case's source and the changes). A changed line or pantograph
    file (``"line"``, ``"train.pantographs[0].model"``) is read, from the run file's folder
    or the bundled ones, before the ``line.…`` and ``pantographs[i].…`` changes apply to it.
    ``case`` may be a run file's path (or a bundled name), as ``simulate`` takes it."""
    from .config import Case, load_case
    from .config.schema import InputError

    if isinstance(case, (str, Path)):  # (a path failed with an AttributeError: a trial)
        case = load_case(case)
    elif not isinstance(case, Case):
        raise InputError(f"case = {type(case).__name__} object: expected a Case (load_case) "
                         "or a run file's path")
    changes = checked_changes(changes, "changes")
    tree = case.to_dict()
    before = _speeds(tree["run"])
    flat = {case_key(key): value for key, value in flatten(changes).items()}
    if source is None:
        source = f"{case.source} [{label or changes_text(changes)}]"
    for key, value in flat.items():  # the run file's keys first (its faults named 'variant',
        if key.startswith("run."):  # not the case: a newcomer's trial)
            set_key(tree, key, value, shown_source(source))
    _files_named_anew(tree, case, source)
    for key, value in flat.items():  # then the line's and the pantographs'
        if not key.startswith("run."):
            set_key(tree, _one_section_key(key, tree), value, shown_source(source))
    _static_force_follows(tree, flat, source)
    if any(k.endswith("irregularity.measured_csv") for k in flat) \
            and not any(k.endswith("irregularity.measured_sha256") for k in flat):
        tree["run"]["irregularity"]["measured_sha256"] = None  # (another file: hashed anew)
    follow_speeds(tree["run"], before)
    from .config.notes import note, noting
    with noting() as notes:  # (what its own checks warn of: noted on it, as a load's is)
        new = build_case(_strip_none(tree["run"]), _strip_none(tree["line"]),
                         [_strip_none(p) for p in tree["pantographs"]], source)
    note(new, notes)
    if new.line == case.line:  # what its file said is said (a sweep's scenarios, each its own
        mark_said(new.line, said(case.line))  # case, repeated the base line's warnings)
    return new
