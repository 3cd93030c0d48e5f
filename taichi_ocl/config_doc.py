"""The configuration reference, generated from the schema (the dataclasses of ``config``).

Every key of every file down to the leaves, with its type, unit, default (or *required*),
admissible range and meaning; defaults that change the physics (a mass or a damping left at
zero) are flagged. ``taichi-ocl config-doc`` prints it as text; ``tools/gen_config_doc.py``
writes it as Markdown to ``docs/configuration.md``.
"""

from __future__ import annotations

import dataclasses
import sys
import types
import typing
from dataclasses import dataclass

from . import config as cfg
from .config.schema import bound_text


@dataclass(frozen=True)
class KeyDoc:
    """One documented key (a leaf, or a table / list of tables that heads its sub-keys)."""

    key: str  #: dotted path, ``[]`` for the entries of a list of tables
    kind: str  #: number, whole number, list of numbers, table, list of tables, ...
    unit: str
    default: str  #: ``required``, or the default as written in TOML
    range: str  #: admissible values ("> 0", "[-0.333, 0]", "one of ...") or ""
    doc: str
    physics: str  #: what the default means for the physics, when leaving the key out changes it
    is_table: bool = False
    owner: str = ""  #: the schema class the key belongs to


def _unwrap(tp: typing.Any) -> tuple[typing.Any, bool]:
    """``(type without None, optional?)``."""
    origin = typing.get_origin(tp)
    union = origin is typing.Union or (sys.version_info >= (3, 10) and origin is types.UnionType)
    if union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0], True
    return tp, False


def _item(tp: typing.Any) -> typing.Any | None:
    """The item type of a ``tuple[X, ...]``, else None."""
    if typing.get_origin(tp) in (tuple, list):
        args = typing.get_args(tp)
        return args[0] if args else typing.Any
    return None


def _kind(tp: typing.Any) -> str:
    item = _item(tp)
    if item is not None:
        inner = _item(item)
        if inner is not None:
            return f"list of lists of {_kind(inner)}s"
        if dataclasses.is_dataclass(item):
            return "list of tables"
        return f"list of {_kind(item)}s"
    if dataclasses.is_dataclass(tp):
        return "table"
    return {float: "number", int: "whole number", bool: "true/false", str: "string",
            dict: "table (free-form)"}.get(tp, str(tp))


def _toml(value: typing.Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, float) and value != 0 and (abs(value) >= 1e5 or abs(value) < 1e-3):
        return f"{value:g}"
    return repr(value)


def _default(f: dataclasses.Field, optional: bool, tp: typing.Any) -> str:
    if f.default is not dataclasses.MISSING:
        if f.default is None:
            return "none (left out)"
        return _toml(f.default)
    if f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
        if dataclasses.is_dataclass(value):
            return "the defaults below"
        return _toml(value)
    return "required"


def _range(meta: dict) -> str:
    if meta.get("choices"):
        return "one of " + ", ".join(f'"{c}"' for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    def fmt(x):
        return bound_text(x, "{:.4g}".format)
    if lo is not None and hi is not None:
        return f"{'(' if meta.get('lo_open') else '['}{fmt(lo)}, {fmt(hi)}]"
    if lo is not None:
        return f"{'>' if meta.get('lo_open') else '>='} {fmt(lo)}"
    if hi is not None:
        return f"<= {fmt(hi)}"
    return ""


def keys(cls: type, prefix: str = "", seen: dict[type, str] | None = None) -> list[KeyDoc]:
    """Every key of ``cls``, depth first; a table type met again refers to its first place."""
    seen = {} if seen is None else seen
    seen.setdefault(cls, prefix.rstrip(".").removesuffix("[]") or "(top level)")
    hints = typing.get_type_hints(cls)
    old_names = {new: old for old, new in getattr(cls, "RENAMED_KEYS", {}).items()}
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        tp, optional = _unwrap(hints[f.name])
        meta = dict(f.metadata)
        key = f"{prefix}{f.name}"
        item = _item(tp)
        table = tp if dataclasses.is_dataclass(tp) else item if dataclasses.is_dataclass(item) \
            else None
        doc = meta.get("doc", "")
        if f.name in old_names:
            doc += f" (old name `{old_names[f.name]}`: still read, with a deprecation message)"
        # a list of tables already documented (trains like train, sections like a line) refers
        # to it; a table (the messenger wire like the contact wire) is listed again in full
        refer = table is not None and table in seen and item is not None
        if refer:
            doc += f" (each entry: the keys of `{seen[table]}`)"
        out.append(KeyDoc(key, _kind(tp), meta.get("unit", ""), _default(f, optional, tp),
                          _range(meta), doc, meta.get("physics", ""), table is not None,
                          cls.__name__))
        if table is not None and not refer:
            out += keys(table, key + ("[]." if item is not None else "."), seen)
    return out


#: keys of a ``[[line.sections]]`` entry that are not [line] keys
SECTION_ENTRY_KEYS = (
    KeyDoc("line.sections[].catenary", "string", "", "none (left out)", "",
           "a [line] file of one tension section whose keys this entry's keys override (nested "
           "tables merged)", ""),
    KeyDoc("line.sections[].repeat", "whole number", "", "1", ">= 1",
           "this many equal sections in a row", ""),
)


OVERRIDES = (
    "`load_case(path, overrides=...)` in Python and a sweep's `[parameters]` take the same keys: "
    "dotted paths such as `\"train.speed_km_h\"` or `\"run.train.speed_km_h\"` (run-file keys, "
    "with or without `run.`), `\"line.droppers.mass_kg\"` (the line file), "
    "`\"pantographs[0].static_force_N\"` (a pantograph file, by placement index), or nested "
    "dicts (merged into the tables they name). An index addresses an element the list has "
    "(`[0]` is the first); to add one (a pantograph, a point), give the whole list: "
    "`\"train.pantographs\": [{\"model\": \"a.toml\"}, {\"model\": \"a.toml\", \"offset_m\": 100.0}]`. "
    "A sweep file has `base` (a run file), `mode` "
    "(`\"grid\"`: every combination of `[parameters]`, or `\"list\"`: the `[[scenarios]]` "
    "tables) and `output_dir`; a Monte-Carlo sweep adds `samples` (N > 1: every scenario run N "
    "times with `irregularity.seed` = `seed`, `seed` + 1, ...) and optionally `seed` (the first "
    "sample's; default: the base case's `irregularity.seed`) and `baseline` (true: every "
    "scenario also run once without its drawn deviations, `..._baseline.h5`, its statistics "
    "beside the distribution).")


@dataclass(frozen=True)
class FileDoc:
    title: str
    intro: str
    keys: tuple[KeyDoc, ...]


def files() -> tuple[FileDoc, ...]:
    """The documented files, each with its keys."""
    sections = keys(cfg.Line, "line.", {cfg.TensionSection: "line"})
    return (
        FileDoc("Run file", "A case: the line and pantograph files it names, the train, the "
                "solver, the output and the analysis. The files it names are relative to the run "
                "file, or the names of bundled files (`taichi_ocl/configs/`).",
                tuple(keys(cfg.RunConfig))),
        FileDoc("Line file: one tension section", "A single `[line]` table.",
                tuple(keys(cfg.TensionSection, "line."))),
        FileDoc("Line file: tension sections joined by overlaps",
                "A `[line]` table with `sections = [...]` (`[[line.sections]]`). Each entry takes "
                "the keys of a one-section `[line]` table above, plus `catenary` and `repeat`.",
                tuple(sections) + SECTION_ENTRY_KEYS),
        FileDoc("Pantograph file", "A single `[pantograph]` table.",
                tuple(keys(cfg.PantographConfig, "pantograph."))),
    )


def all_fields() -> set[tuple[type, str]]:
    """(class, field) of every schema field reachable from the documented files (for tests)."""
    out: set[tuple[type, str]] = set()

    def walk(cls: type) -> None:
        if any(c is cls for c, _ in out):
            return
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.init:
                out.add((cls, f.name))
        for f in dataclasses.fields(cls):
            tp, _ = _unwrap(hints[f.name])
            for cand in (tp, _item(tp)):
                if dataclasses.is_dataclass(cand):
                    walk(cand)
    for cls in (cfg.RunConfig, cfg.TensionSection, cfg.Line, cfg.PantographConfig):
        walk(cls)
    return out


def _detail(k: KeyDoc) -> str:
    parts = [k.kind]
    if k.unit:
        parts.append(k.unit)
    if k.range:
        parts.append(k.range)
    return ", ".join(parts)


def text() -> str:
    """The reference as plain text (``taichi-ocl config-doc``)."""
    lines = []
    for fd in files():
        lines += [f"# {fd.title}", fd.intro.replace("`", "'"), ""]
        for k in fd.keys:
            if k.is_table:
                lines.append(f"[{k.key}] ({_detail(k)}; {k.default}): {k.doc}")
            else:
                lines.append(f"{k.key} ({_detail(k)}; {k.default}): {k.doc}")
            if k.physics:
                lines.append(f"    default changes the physics: {k.physics}")
        lines.append("")
    lines += ["# Overrides and sweep files", OVERRIDES, ""]
    return "\n".join(lines).replace('`"', '"').replace('"`', '"').replace("`", "'")


def _cell(s: str) -> str:
    return s.replace("|", "\\|")


def markdown() -> str:
    """The reference as Markdown (``docs/configuration.md``)."""
    lines = ["# Configuration reference", "",
             "Generated from the configuration schema (`taichi_ocl/config/`) by "
             "`python tools/gen_config_doc.py`; do not edit by hand. "
             "`taichi-ocl config-doc` prints the same in the terminal.", "",
             "Every value is checked on load: an error names the file, the key, the value, what "
             "was expected and the unit. Keys of a list of tables are written `key[].sub`. "
             "**Defaults marked ⚠ change the physics**: leaving the key out is not neutral "
             "(a mass or a damping of zero, a contact stiffness from the standard).", ""]
    for fd in files():
        lines += [f"## {fd.title}", "", fd.intro, "",
                  "| key | type, unit, range | default | meaning |",
                  "|---|---|---|---|"]
        for k in fd.keys:
            key = f"**`{k.key}`**" if k.is_table else f"`{k.key}`"
            default = "**required**" if k.default == "required" else f"`{k.default}`" \
                if not k.default.startswith(("none", "the ")) else k.default
            doc = k.doc + (f" ⚠ *default changes the physics: {k.physics}*" if k.physics else "")
            lines.append(f"| {key} | {_cell(_detail(k))} | {_cell(default)} | {_cell(doc)} |")
        lines.append("")
    lines += ["## Overrides and sweeps", "", OVERRIDES + " See [sweeps](sweeps.md).", ""]
    return "\n".join(lines)
