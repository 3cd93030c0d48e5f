"""Reading run, line and pantograph files; bundled files; overrides by dotted key."""

from __future__ import annotations

import dataclasses
import difflib
import logging
import numbers
import re
import sys
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib
from .case import Case, assemble_case
from .line import Line, TensionSection, implausible_values, mark_said
from .notes import note, noting
from .pantograph import PantographConfig
from .run import AnalysisConfig, RunConfig
from .schema import ConfigError, InputError, _convert, _fail, _home_hint, from_table

log = logging.getLogger(__name__)

BUNDLED = Path(__file__).parent.parent / "configs"


def shown_source(source: str) -> str:
    """A case's ``source`` for a message: a bundled file by its name (the name a command takes),
    any other path and a variant's label as they are."""
    path, bracket, label = source.partition(" [")
    try:
        inside = Path(path).resolve().parent == BUNDLED.resolve()
    except (OSError, ValueError):
        inside = False
    return (Path(path).name + bracket + label) if inside else source


#: a change's value, and the list of changes, are cut to these lengths in a case's source
CHANGE_VALUE_TEXT, CHANGES_TEXT = 40, 160


def changes_text(changes: dict) -> str:
    """The changes of a variant for its source, ``k=v, k=v``: each value to 40 characters and
    the list to about 160, then how many more (30 output points made every message of the case
    some 2 000 characters long, its advice at the very end: a researcher's trial)."""
    parts = []
    for k, v in changes.items():
        text = f"{v}"
        if len(text) > CHANGE_VALUE_TEXT:
            text = text[:CHANGE_VALUE_TEXT - 3] + "..."
        parts.append(f"{k}={text}")
    out = ""
    for i, part in enumerate(parts):
        if out and len(out) + len(part) > CHANGES_TEXT:
            return f"{out}, and {len(parts) - i} more"
        out = f"{out}, {part}" if out else part
    return out


def checked_changes(changes, what: str) -> dict:
    """``changes`` if a mapping of keys to values (a list of pairs ended in an AttributeError:
    a researcher's trial), else InputError."""
    if changes is None:
        return {}
    if not isinstance(changes, Mapping):
        raise InputError(f"{what} = {changes!r:.80}: expected a dict of dotted keys to values, "
                         "e.g. {'train.speed_km_h': 270.0}")
    return dict(changes)


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory; expected a TOML file") from None
    except UnicodeDecodeError as exc:
        what = "UTF-16 text" if exc.object[:2] in (b"\xff\xfe", b"\xfe\xff") else "binary data"
        if exc.object[:8] == b"\x89HDF\r\n\x1a\n":
            what = ("an HDF5 file, a result perhaps: taichi-ocl plot, export and compare read "
                    "results, and run --resume continues one")
        shadow = ("; a bundled file of this name exists, and this file in the working folder "
                  "takes its place" if Path(path).parent == Path(".")
                  and (BUNDLED / Path(path).name).is_file() else "")
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
                          f"{exc.start}; it looks like {what}): expected a TOML file in "
                          f"UTF-8{shadow}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror}); expected a readable TOML "
                          "file") from None


def _resolve(name: str, base: Path) -> Path:
    for candidate in (base / name, BUNDLED / name, BUNDLED / f"{name}.toml"):
        if candidate.is_file():
            return candidate
    return base / name


def _closest(name: str, names: list[str]) -> list[str]:
    """The one of ``names`` (TOML files) nearest ``name``, by their stems: the '.toml' they
    all share made 'foo.toml' near 'honam.toml' (a newcomer's trial)."""
    stems = {Path(n).stem: n for n in names}
    near = difflib.get_close_matches(Path(name).stem, sorted(stems), n=1)
    return [stems[near[0]]] if near else []


def _nearby(path: Path, base: Path) -> list[str]:
    """The TOML file beside a mistyped ``path`` (relative to ``base``) whose name is nearest,
    spelt as the user would write it (``../my_lin.toml``: ``../my_line.toml``); the user's own
    files come before any bundled one."""
    folder = base / path.parent
    if not folder.is_dir():
        return []
    names = sorted(p.name for p in folder.glob("*.toml"))
    near = _closest(path.name, names)
    return [str(path.parent / near[0]) if str(path.parent) != "." else near[0]] if near else []


def _referenced(name: str, base: Path, ctx: str, key: str, table: str,
                from_file: bool = True) -> Path:
    """The file that ``key`` of ``ctx`` names (``_resolve``: beside it, else bundled); where
    there is none, an error naming the key, the value, where it looked and the bundled files
    with a [table] (with the nearest name)."""
    path = _resolve(name, base)
    if path.is_dir():  # ('' or '../': "/tmp: is a directory", naming neither file nor key)
        raise ConfigError(f"{ctx}: key '{key}' = '{name}': names the folder {path.resolve()}; "
                          f"expected a {table} file (TOML), by its path or bundled name")
    if path.exists():
        return path
    found = sorted(p.name for p in BUNDLED.glob("*.toml")
                   if isinstance(_read_toml(p).get(table), dict))
    near = _nearby(Path(name), base) or _closest(Path(name).name, found) \
        or _nearby(Path("..") / name, base)  # (the file one folder up: a designer's trial)
    hint = f" (did you mean '{near[0]}'?)" if near else ""
    # (a path is read from the naming file's folder, not the working one: said, as a newcomer
    # who ran from elsewhere could not tell)
    where = " (a path in a file is relative to that file's folder)" if from_file else \
        " (the working folder: the tables came from no file)"
    raise ConfigError(f"{ctx}: key '{key}' = '{name}': no such file in {base.resolve()}{where}"
                      f"{hint}, nor a bundled {table} file: {', '.join(found)}")


#: a file's kind by a table (or key) only that kind has
_KINDS = {"line": "a line file", "pantograph": "a pantograph file", "base": "a sweep file",
          "train": "a run file", "trains": "a run file"}


def _single_table(data: dict, name: str, path: Path) -> dict:
    if set(data) != {name}:
        extra = sorted(set(data) - {name})
        kind = next((_KINDS[k] for k in data if k in _KINDS and k != name), None)
        if "train" in data or "trains" in data or isinstance(data.get("line"), str):
            kind = "a run file"  # (its 'line' key named it a line file: a pantograph maker's)
        this = f": this is {kind}, not a {name} file" if kind else ""
        raise ConfigError(f"{path}: expected a single [{name}] table, found "
                          f"{extra or 'nothing'}{this}")
    return data[name]


def load_line(path: str | Path) -> Line:
    path = Path(path)
    line = line_from_table(_single_table(_read_toml(path), "line", path), str(path), path.parent)
    texts = implausible_values(line)  # (said as the file loads, before a refusal they may
    for what in texts:  # explain; a run's values from elsewhere: model.plausibility_warnings)
        log.warning("%s: %s", shown_source(str(path)), what)
    mark_said(line, texts)
    return line


MAX_SECTIONS = 100_000  #: tension sections of one line (a mesh of more does not fit in memory)


def line_from_table(table: dict, ctx: str, base: Path | None = None) -> Line:
    """A [line] table: one tension section's keys directly, or ``sections = [...]`` joined by
    overlaps; either way a :class:`Line`.

    A section entry is a table of [line] keys, optionally ``catenary = "file"`` (a [line] file
    whose keys the entry's keys override, nested tables merged) and ``repeat = N`` (N equal
    sections in a row).
    """
    if not isinstance(table, dict) or "sections" not in table:
        return Line.of_one_section(from_table(TensionSection, table, ctx, "line"))
    entries = table["sections"]
    if not isinstance(entries, list) or not entries or not all(isinstance(e, dict)
                                                               for e in entries):
        raise _fail(ctx, "line.sections", entries, "a list of section tables ([[line.sections]])")
    sections = []
    for k, entry in enumerate(entries):
        where = f"line.sections[{k}]"
        entry = dict(entry)
        repeat = entry.pop("repeat", 1)
        if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
            raise _fail(ctx, f"{where}.repeat", repeat, "a whole number >= 1")
        catenary = entry.pop("catenary", None)
        if catenary is not None:
            if not isinstance(catenary, str):
                raise _fail(ctx, f"{where}.catenary", catenary, "a [line] file name")
            file = _referenced(catenary, base or Path("."), ctx, f"{where}.catenary", "line",
                               from_file=base is not None)
            inner = _single_table(_read_toml(file), "line", file)
            if "sections" in inner:
                raise _fail(ctx, f"{where}.catenary", catenary, "a file of one tension section")
            entry = merge(inner, entry)
        sec = from_table(TensionSection, entry, ctx, where, root=(Line, "line"))
        if len(sections) + repeat > MAX_SECTIONS:
            raise _fail(ctx, f"{where}.repeat", repeat, f"at most {MAX_SECTIONS} tension sections "
                        "in all (more would not fit in memory as a mesh)")
        sections += [sec] * repeat
    values = {}
    fields = {f.name: f for f in dataclasses.fields(Line)}
    hints = typing.get_type_hints(Line)
    for key, value in table.items():
        if key == "sections":
            continue
        if key not in fields:
            near = difflib.get_close_matches(key, sorted(fields), n=1)
            hint = _home_hint((Line, "line"), key, "line") \
                or (f" (did you mean '{near[0]}'?)" if near else "")
            raise ConfigError(f"{ctx}: unknown key 'line.{key}'{hint}; valid keys here: "
                              f"{', '.join(sorted(fields))}")
        values[key] = _convert(ctx, f"line.{key}", value, hints[key], dict(fields[key].metadata))
    line = Line(sections=tuple(sections), **values)
    line.check(ctx, "line")
    return line


def load_pantograph(path: str | Path) -> PantographConfig:
    path = Path(path)
    table = _single_table(_read_toml(path), "pantograph", path)
    return from_table(PantographConfig, table, str(path), "pantograph")


def find_run_file(name: str | Path, kind: str = "run") -> Path:
    """A run file (``kind="sweep"``: a sweep file; ``"line or run"``: either of them or a line
    file) by path, or by the name of a bundled file (``honam_dsa380_160.toml``, with or without
    ``.toml``)."""
    path = Path(name)
    if path.exists():  # a file, or something the reader names as not one (a directory)
        return path
    bundled = _resolve(path.name, BUNDLED) if path.parent == Path(".") else path
    if bundled.is_file():
        return bundled
    key = "base" if kind == "sweep" else "line"  # a run file names its line, a sweep its base
    types = (dict, str) if kind == "line or run" else str  # a line file holds a [line] table
    found = sorted(p.name for p in BUNDLED.glob("*.toml")
                   if isinstance(_read_toml(p).get(key), types))
    if path.name in found or f"{path.name}.toml" in found:  # configs/x.toml outside the checkout
        raise ConfigError(f"{path}: file not found; a bundled {kind} file has that name: give "
                          f"just '{path.name}' (bundled files are found by name)")
    near = _nearby(path, Path(".")) or _closest(path.name, found)
    hint = f"; did you mean '{near[0]}'?" if near else ""
    raise ConfigError(f"{path}: file not found, nor a bundled {kind} file of that name{hint}\n"
                      f"  the bundled {kind} files: {', '.join(found)}")


_PART = re.compile(r"^(\w+)(?:\[(\d+)\])?$")


def set_key(tree: dict, key: str, value: Any, ctx: str = "override") -> None:
    """Set the dotted ``key`` (``a.b[2].c``) in a nested dict/list tree; missing tables are
    created (the validation that follows names a misspelt key), a dict merges into a table."""
    node: Any = tree
    parts = key.split(".")
    for depth, part in enumerate(parts):
        m = _PART.match(part)
        if m is None:
            raise ConfigError(f"{ctx}: key '{key}' is not a dotted path (a.b[0].c)")
        name, index = m.group(1), m.group(2)
        if not isinstance(node, dict):
            raise ConfigError(f"{ctx}: key '{key}': '{name}' is inside a value, not a table")
        if depth == len(parts) - 1 and index is None:
            old = node.get(name)
            node[name] = merge(old, value) if isinstance(old, dict) and isinstance(value, dict) \
                else value
            return
        if node.get(name) is None and index is not None:  # (it said 'not a list': review)
            instead = {"sections": key.replace(f"sections[{index}].", "", 1),
                       "trains": key.replace(f"trains[{index}]", "train", 1)}.get(name)
            hint = f" (a line of one tension section: '{instead}')" if name == "sections" else \
                f" (a file of one [train]: '{instead}')" if name == "trains" else ""
            raise ConfigError(f"{ctx}: key '{key}': there is no list '{name}' to take element "
                              f"[{index}] of{hint}")
        if node.get(name) is None:
            node[name] = {}
        node = node[name]
        if index is not None:
            if not isinstance(node, list):
                raise ConfigError(f"{ctx}: key '{key}': '{name}' is not a list, it has no [{index}]")
            if int(index) >= len(node):
                has = f"indices 0-{len(node) - 1}" if len(node) > 1 else \
                    "index 0 only" if node else "none"
                whole = ".".join(parts[:depth] + [name])  # the list's own key ('pantographs'
                # was advised for 'pantographs[0].masses_kg[3]': a pantograph maker's trial)
                raise ConfigError(f"{ctx}: key '{key}': no element [{index}]: '{name}' has "
                                  f"{len(node)} ({has}; counted from 0; to add one, give the "
                                  f"whole list as '{whole}')")
            if depth == len(parts) - 1:
                node[int(index)] = value
                return
            node = node[int(index)]


def get_key(tree: dict, key: str) -> Any:
    """The value at the dotted ``key`` (``a.b[2].c``) of a nested dict/list tree (None where
    there is none)."""
    node: Any = tree
    for part in key.split("."):
        m = _PART.match(part)
        if m is None or not isinstance(node, dict):
            return None
        node = node.get(m.group(1))
        if m.group(2) is not None:
            if not isinstance(node, list) or int(m.group(2)) >= len(node):
                return None
            node = node[int(m.group(2))]
    return node


#: first parts of a dotted key that address the resolved case rather than the run file
CASE_PARTS = ("run", "line", "pantographs")


#: case keys under old names (read with a deprecation message): an override by its old name
#: replaces the file's key of the new name
RENAMED_CASE_KEYS = {f"run.analysis.{old}": f"run.analysis.{new}"
                     for old, new in AnalysisConfig.RENAMED_KEYS.items()}


def case_key(key: str) -> str:
    """The one override syntax: a run-file key (``train.speed_km_h``) is the same as the case
    key ``run.train.speed_km_h``; ``line.…`` and ``pantographs[i].…`` address the line and the
    pantograph files. Returns the case key."""
    head = _PART.match(key.split(".", 1)[0])
    first = head.group(1) if head else ""
    if re.fullmatch(r"(pantographs|trains)\d+", key.split(".", 1)[0]):  # (a file name's
        # spelling, 'pantographs0.static_force_N', was an unknown key: a pantograph maker's)
        part = key.split(".", 1)[0]
        name = re.sub(r"(\d+)$", r"[\1]", part)
        raise ConfigError(f"override '{key}': '{part}' is how a file name writes it; expected "
                          f"'{name}{key[len(part):]}'")
    if first == "pantograph" and "." in key:  # (a pantograph file's own table name: read as a
        # run-file key, it said the run file was a pantograph file: a pantograph maker's trial)
        rest = key.split(".", 1)[1]
        raise ConfigError(f"override '{key}': a pantograph's keys are given by its placement, "
                          f"'pantographs[0].{rest}' (the first pantograph of the run; "
                          "'pantographs[1]...' the second)")
    if first == "line" and "." not in key:
        return "run.line"  # the run file's line file name
    if first == "pantographs" and "." in key:
        _placement_key(key, head.group(2))
    full = key if first in CASE_PARTS else f"run.{key}"
    if full in RENAMED_CASE_KEYS:
        log.warning("override '%s' is deprecated, read as '%s' (rename it; the old name will "
                    "go)", key, RENAMED_CASE_KEYS[full].removeprefix("run."))
        return RENAMED_CASE_KEYS[full]
    return full


def _placement_key(key: str, index: str | None) -> None:
    """``pantographs[i].offset_m``: a key of the train's placement of a pantograph, not of its
    file, refused with the key meant (it named 'pantograph.offset_m' and listed the file's
    keys: a trial)."""
    from .pantograph import PantographConfig
    from .run import PantographPlacement

    name = _PART.match(key.split(".")[1])
    name = name.group(1) if name else ""
    own = {f.name for f in dataclasses.fields(PantographConfig)}
    placed = {f.name for f in dataclasses.fields(PantographPlacement)}
    if name not in own and name in placed:
        rest = key.split(".", 1)[1]
        raise ConfigError(f"unknown key '{key}': '{name}' is not a key of a pantograph file "
                          f"(pantographs[i].KEY) but of the train's placement of a pantograph: "
                          f"expected 'train.pantographs[{index or 0}].{rest}' (or "
                          f"'trains[t].pantographs[j].{rest}')")


def flatten(overrides: dict, prefix: str = "") -> dict[str, Any]:
    """Dotted keys of a (possibly nested) override dict: ``{"train": {"speed_km_h": 300}}``
    is ``{"train.speed_km_h": 300}``."""
    out: dict[str, Any] = {}
    for k, v in overrides.items():
        if isinstance(v, dict) and v:
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _not_a_run_file(data: dict, path: Path) -> None:
    """A line, pantograph or sweep file given where a run file is expected: say which it is."""
    what = None
    if isinstance(data.get("line"), dict):
        what = ("a line file (a [line] table)", "a run file that names it: line = "
                f"\"{path.name}\", a [train] and its pantographs (docs/cases.md); for its static "
                "elasticity: taichi-ocl elasticity")
    elif isinstance(data.get("pantograph"), dict):
        what = ("a pantograph file (a [pantograph] table)", "a run file whose train names it: "
                f"pantographs = [{{ model = \"{path.name}\" }}] (docs/cases.md)")
    elif "base" in data:
        what = ("a sweep file (it has 'base')", "a run file; run a sweep with taichi-ocl sweep")
    if what is not None:
        raise ConfigError(f"{path}: this is {what[0]}, not a run file: expected {what[1]}")


_SPEED_IN_NAME = re.compile(r"(?<![\d.])(\d+(?:\.\d+)?) km/h")


def _speeds(run: dict) -> list:
    """The trains' speeds of a run table (None where not given)."""
    trains = run.get("trains") or [run.get("train") or {}]
    return [t.get("speed_km_h") if isinstance(t, dict) else None for t in trains]


def follow_speeds(run: dict, before: list) -> None:
    """A run table's name follows a change of its trains' speeds: "EN 50318 reference, 250 km/h"
    run at 230 km/h is named "..., 230 km/h". A speed the name gives once is changed if every
    train that ran at it now runs at one new speed (another train kept at it: left alone)."""
    name = run.get("name")
    if not isinstance(name, str):
        return

    def real(x) -> bool:
        return isinstance(x, numbers.Real) and not isinstance(x, bool)

    news: dict[float, set[float]] = {}
    kept = set()
    for old, new in zip(before, _speeds(run), strict=False):
        if real(old) and real(new):
            if float(old) == float(new):
                kept.add(float(old))
            else:
                news.setdefault(float(old), set()).add(float(new))
    mapping = {old: next(iter(to)) for old, to in news.items() if len(to) == 1 and old not in kept}
    said = [float(m.group(1)) for m in _SPEED_IN_NAME.finditer(name)]

    def follow(m) -> str:  # every match against the original name, in one pass
        v = float(m.group(1))
        return f"{mapping[v]:.10g} km/h" if v in mapping and said.count(v) == 1 else m.group(0)

    run["name"] = _SPEED_IN_NAME.sub(follow, name)


def _warn_if_the_name_says_another_speed(run: RunConfig, path: Path) -> None:
    """A copied run file whose speed was edited but not its name says so at once."""
    said = {float(m.group(1)) for m in _SPEED_IN_NAME.finditer(run.name)}
    speeds = {float(t.speed_km_h) for t in run.all_trains()}
    if said and not said & speeds:
        key = "trains[i].speed_km_h" if run.trains else "train.speed_km_h"
        log.warning("%s: the name %r says %s km/h, but the train runs at %s km/h (key '%s'); "
                    "results and plots carry the name", path, run.name,
                    "/".join(f"{v:g}" for v in sorted(said)),
                    "/".join(f"{v:g}" for v in sorted(speeds)), key)


def load_case(path: str | Path, overrides: dict | None = None) -> Case:
    """Load a run file (a path or a bundled name) and the line and pantograph files it names.

    ``overrides`` change keys before validation, in the syntax of sweeps: dotted keys of the
    run file (``"train.speed_km_h"``, same as ``"run.train.speed_km_h"``), of the line
    (``"line.droppers.mass_kg"``) or of a pantograph (``"pantographs[0].static_force_N"``), or
    nested dicts of run-file keys (``{"train": {"speed_km_h": 300.0}}``).

    What the load warns of is noted on the case (``notes.load_warnings``): a run of it stores
    it with its own warnings (``Results.warnings``).
    """
    with noting() as notes:
        case = _load_case(path, overrides)
    note(case, notes)
    return case


def _load_case(path: str | Path, overrides: dict | None) -> Case:
    if not isinstance(path, (str, Path)):  # (a Case failed in pathlib with a TypeError: a trial)
        hint = "; with_values(case, changes) changes a case's keys" \
            if type(path).__name__ == "Case" else ""
        raise InputError(f"path = {type(path).__name__} object: expected a run file's path or "
                         f"a bundled name{hint}")
    overrides = checked_changes(overrides, "overrides")
    path = find_run_file(path)
    data = _read_toml(path)
    # messages name the overrides beside the file (a mistyped override read as a fault of the
    # bundled file: a newcomer's trial)
    changes = changes_text(flatten(overrides))
    source = f"{path} [{changes}]" if changes else str(path)
    run_keys, case_keys = {}, {}
    for key, value in flatten(overrides or {}).items():
        full = case_key(key)
        if full.startswith("run."):
            run_keys[full[4:]] = value
        else:
            case_keys[full] = value
    written = data.get("output", {}) if isinstance(data.get("output"), dict) else {}
    both = bool(written.get("all_droppers")) and bool(written.get("droppers"))  # in the file
    _not_a_run_file(data, path)  # (the file as written: an override of 'pantograph.…' made
    # it "a pantograph file, not a run file": a pantograph maker's trial)
    before = _speeds(data)
    for key, value in run_keys.items():
        if key.endswith("irregularity.measured_csv") and isinstance(value, str) \
                and not Path(value).is_absolute() and Path(value).is_file():
            value = str(Path(value).resolve())  # an override's file is the caller's folder's
            # (it was looked for beside the run file, a bundled one's folder: a researcher's
            # trial)
        set_key(data, key, value, source)
    follow_speeds(data, before)
    run = from_table(RunConfig, data, source)
    _warn_if_the_name_says_another_speed(run, path)
    if both:  # (taken in silence: a newcomer's trial; an override of one is meant)
        log.warning("%s: 'output.droppers' = %s is left aside: 'output.all_droppers' = true "
                    "records every dropper", shown_source(source), list(run.output.droppers))
    csv = run.irregularity.measured_csv
    if csv is not None and not Path(csv).is_absolute():  # relative to the run file, recorded
        run = dataclasses.replace(run, irregularity=dataclasses.replace(
            run.irregularity, measured_csv=str((path.parent / csv).resolve())))
    line = load_line(_referenced(run.line, path.parent, str(path), "line", "line"))
    pantos = []
    for t, train in enumerate(run.all_trains()):
        for j, pl in enumerate(train.pantographs):
            key = (f"trains[{t}]" if run.trains else "train") + f".pantographs[{j}].model"
            file = _referenced(pl.model, path.parent, str(path), key, "pantograph")
            try:
                pantos.append(load_pantograph(file))
            except ConfigError as exc:  # (the file's fault said without who named it: a trial)
                if str(exc).startswith(f"{file}: expected a single"):
                    raise ConfigError(f"{path}: key '{key}' = '{pl.model}': {exc}") from None
                raise
    if not pantos and not run.loads:  # (a state set up in Python may still move: build_case)
        if "train" not in data and "trains" not in data:
            raise ConfigError(f"{path}: no [train] table: expected one with 'speed_km_h' and "
                              "'pantographs' = [{ model = \"PANTOGRAPH.toml\" }] (or 'loads', "
                              "point loads on the line; 'taichi-ocl config-doc' lists the keys)")
        key = "trains[0].pantographs" if run.trains else "train.pantographs"
        raise ConfigError(f"{path}: key '{key}' = []: expected at least one pantograph (a run "
                          "file with neither pantographs nor 'loads' leaves the line at rest)")
    # the run's keys checked against the line as changed (a stretch on a line of 30 spans was
    # refused as off the bundled file's 10: a trial)
    case = assemble_case(run, line, pantos, source, check=not case_keys)  # (its messages name
    # the overrides too: a stretch a short run never reaches blamed the bundled file alone)
    if case_keys:
        from ..variants import with_values

        # a placement's static force beside its pantograph's: with_values tells a conflict
        forces = {k: v for k, v in run_keys.items() if k.endswith(".static_force_N")}
        case = with_values(case, {**forces, **case_keys}, source=source)
    if changes:  # its warnings (and repr) name the changes, not the bundled file alone
        case = dataclasses.replace(case, source=source)
    return case


def build_case(run: dict, line: dict, pantographs: list[dict] | tuple = (),
               source: str = "<dict>", stored: bool = False) -> Case:
    """A case from plain tables (the [line] and [pantograph] contents), e.g. for tests;
    ``stored``: one a result file recorded (``assemble_case``)."""
    if isinstance(pantographs, Mapping):  # (one table: "unknown key 'pantograph.n'", a trial)
        raise InputError(f"{source}: pantographs = a table ({', '.join(list(pantographs)[:3])}"
                         "...); expected a list of pantograph tables, one per placement")
    run = dict(run)
    run.setdefault("line", "<inline>")
    if "trains" not in run:
        train = run.get("train", {"speed_km_h": 0.0})
        if isinstance(train, dict):  # anything else is reported by the validation below
            train = dict(train)
            if pantographs and "pantographs" not in train:
                train["pantographs"] = [{"model": f"<inline {i}>"} for i in range(len(pantographs))]
        run["train"] = train
    run_cfg = from_table(RunConfig, run, source)
    line_cfg = line_from_table(line, source)
    # each one's keys named as an override names them ('pantograph.static_force_N' for
    # 'pantographs[0].static_force_N': a pantograph maker's trial)
    pantos = [from_table(PantographConfig, p, source, f"pantographs[{i}]")
              for i, p in enumerate(pantographs)]
    return assemble_case(run_cfg, line_cfg, pantos, source, stored)


def merge(base: dict, overrides: dict) -> dict:
    """Recursive dict update (overrides win)."""
    out = dict(base)
    for k, v in overrides.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
