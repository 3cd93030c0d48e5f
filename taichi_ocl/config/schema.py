"""Typed, documented, validated fields: :func:`param`, conversion of TOML tables into
frozen dataclasses (:func:`from_table`), the errors that name key, value, expectation and unit."""

from __future__ import annotations

import dataclasses
import difflib
import fractions
import logging
import math
import numbers
import re
import sys
import typing
from dataclasses import field
from typing import Any

_REQUIRED = dataclasses.MISSING
log = logging.getLogger(__name__)


class InputError(ValueError):
    """A file or path the user named cannot be used (a result to resume, an output path); the
    base of every refusal of the user's input (``ConfigError`` too)."""


class ConfigError(InputError):
    """A configuration value is missing, of the wrong type or out of range (an ``InputError``,
    so ``except InputError`` catches every refusal of the user's input)."""
    # (a subclass since a newcomer's trial: ``except InputError`` caught a missing result but
    # not a mistyped key)


def param(unit: str = "", doc: str = "", default: Any = _REQUIRED, *, lo: float | None = None,
          hi: float | None = None, lo_open: bool = False, choices: tuple | None = None,
          factory: Any = None, physics: str = "") -> Any:
    """A configuration field with its unit, meaning and admissible range.

    ``physics`` says what the default means for the results when leaving the key out changes
    the physics (a mass or a damping that defaults to zero); ``config-doc`` flags it.
    """
    meta = {"unit": unit, "doc": doc, "lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices,
            "physics": physics}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    if default is _REQUIRED:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


def toml_text(value: Any) -> str:
    """A value as the TOML file spells it (true, not Python's True), for messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_text(v) for v in value) + "]"
    return repr(value)


def _fail(ctx: str, key: str, value: Any, expected: str, unit: str = "", note: str = ""
          ) -> ConfigError:
    unit_txt = f" [{unit}]" if unit else ""
    return ConfigError(f"{ctx}: key '{key}' = {toml_text(value)}: expected {expected}{unit_txt}"
                       f"{note}")


#: a unit a value may be written in, and its factor to the key's own unit
_PREFIXED = {"N": {"kN": 1e3, "MN": 1e6}, "m": {"mm": 1e-3, "cm": 1e-2, "km": 1e3},
             "km/h": {"m/s": 3.6}, "kg/m": {"g/m": 1e-3}, "kg": {"g": 1e-3},
             "N/m": {"kN/m": 1e3, "N/mm": 1e3}, "s": {"ms": 1e-3}, "Hz": {"kHz": 1e3},
             "N m^2": {"kN m^2": 1e3}}


def _unit_hint(value: Any, unit: str) -> str:
    """For a number written with a unit ('25kN', '300 km/h'): the number the key takes ('25kN'
    for a tension was refused as 'expected a number' alone: a designer's trial)."""
    if not isinstance(value, str):
        return ""
    m = re.fullmatch(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s].*?)\s*", value)
    if m is None:
        return ""
    number, written = float(m.group(1)), m.group(2)
    if written == unit:
        return f" (the key's own unit: write {number:g})"
    factor = _PREFIXED.get(unit, {}).get(written)
    if factor is None:
        return f" (a number alone, in {unit})" if unit else " (a number alone)"
    return f" (in {unit}: write {number * factor:g})"


def _check_number(ctx: str, key: str, value: Any, kind: type, meta: dict) -> float | int:
    unit = meta.get("unit", "")
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, int, float)) \
            and type(value).__module__ == "numpy" and type(value).__name__ != "bool_":
        value = value.item()  # (np.int64 of an np.arange loop, a float32: refused as "not a
        # number", a researcher's trial)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(ctx, key, value, f"a number ({kind.__name__})", unit, _unit_hint(value, unit))
    if kind is int and not float(value).is_integer():
        raise _fail(ctx, key, value, "a whole number", unit)
    if not math.isfinite(value):
        raise _fail(ctx, key, value, "a finite number", unit)
    lo, hi = meta.get("lo"), meta.get("hi")
    # what the number is: 'presag_ratio' = 1000 is a sag / span length, not a span / sag
    what = f": {meta['doc']}" if meta.get("doc") else ""
    if lo is not None:
        if meta.get("lo_open") and not value > lo:
            raise _fail(ctx, key, value, f"a number > {bound_text(lo)}", unit, what)
        if not meta.get("lo_open") and value < lo:
            raise _fail(ctx, key, value, f"a number >= {bound_text(lo)}", unit, what)
    if hi is not None and value > hi:
        raise _fail(ctx, key, value, f"a number <= {bound_text(hi)}", unit, what)
    return kind(value)


def bound_text(x: float, fmt=str) -> str:
    """A range's bound as a reader writes it: ``-1/3``, not ``-0.3333333333333333`` (a
    fraction where the decimals would run on; else ``fmt(x)``)."""
    frac = fractions.Fraction(x).limit_denominator(1000)
    if frac.denominator > 1 and float(frac) == x and len(str(x)) > 8:
        return f"{frac.numerator}/{frac.denominator}"
    return fmt(x)


def _convert(ctx: str, key: str, value: Any, tp: Any, meta: dict,
             root: tuple[type, str] | None = None) -> Any:
    origin = typing.get_origin(tp)
    if origin is typing.Union or (sys.version_info >= (3, 10) and origin is __import__("types").UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None and len(args) < len(typing.get_args(tp)):  # (an optional key left
            return None  # out, as a result file stores it: build_case(stored=True) refused it)
        return _convert(ctx, key, value, args[0], meta, root)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _fail(ctx, key, value, "a table", "")
        return from_table(tp, value, ctx, key, root)
    if origin in (list, tuple):
        (item_tp, *_) = typing.get_args(tp) or (Any,)
        if type(value).__name__ == "ndarray" and getattr(value, "ndim", 0) == 1:
            value = value.tolist()  # (a numpy array of values, from a script)
        elif isinstance(value, tuple):
            value = list(value)
        if not isinstance(value, list):
            raise _fail(ctx, key, value, "a list", meta.get("unit", ""))
        items = [_convert(ctx, f"{key}[{i}]", v, item_tp, meta, root) for i, v in enumerate(value)]
        return tuple(items)
    if tp is float or tp is int:
        return _check_number(ctx, key, value, tp, meta)
    if tp is bool:
        if type(value).__name__ in ("bool_", "bool") and type(value).__module__ == "numpy":
            value = bool(value)  # (from a script's array)
        if not isinstance(value, bool):
            raise _fail(ctx, key, value, "true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise _fail(ctx, key, value, "a string")
        choices = meta.get("choices")
        if choices and value not in choices:
            raise _fail(ctx, key, value, "one of " + ", ".join(repr(c) for c in choices))
        return value
    return value


def _renamed(cls: type, table: dict, ctx: str, path: str) -> dict:
    """The table with the keys ``cls.RENAMED_KEYS`` (old name: new name) under their new names;
    each old key read logs a deprecation message."""
    renamed = getattr(cls, "RENAMED_KEYS", {})
    if not any(key in table for key in renamed):
        return table
    table = dict(table)
    for old, new in renamed.items():
        if old not in table:
            continue
        where_old, where_new = (f"{path}.{k}" if path else k for k in (old, new))
        if new in table:
            raise ConfigError(f"{ctx}: give '{where_new}' only: '{where_old}' is its old name")
        log.warning("%s: key '%s' is deprecated, read as '%s' (rename it; the old name will go)",
                    ctx, where_old, where_new)
        table[new] = table.pop(old)
    return table


#: what a designer may look for that the model leaves out, by a word of the key
NOT_MODELLED = (
    ("stagger", "the model is vertical only: stagger, the wire's lateral zigzag, is not modelled"),
    ("zigzag", "the model is vertical only: stagger, the wire's lateral zigzag, is not modelled"),
    ("wind", "wind loads on the wires are not modelled (the pantograph's aerodynamic force is "
             "'aero_coefficients' of its file)"),
    ("temperature", "wire temperature is not modelled: the tensions are constant (as with "
                    "tensioning devices); give the tension at the temperature studied"),
)


def key_homes(cls: type, key: str, path: str = "") -> list[str]:
    """The tables of the schema under ``cls`` (at ``path``) that have a key ``key``: their paths,
    a list's items as ``name[]``."""
    homes = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.name == key:
            homes.append(path)
        tp, where = hints[f.name], f"{path}.{f.name}" if path else f.name
        while True:  # through Optional and lists to a table's type
            origin = typing.get_origin(tp)
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if origin in (list, tuple) and args:
                tp, where = args[0], where + "[]"
            elif args and (origin is typing.Union or type(tp).__name__ == "UnionType"):
                tp = args[0]
            else:
                break
        if dataclasses.is_dataclass(tp) and tp is not cls:
            homes += key_homes(tp, key, where)
    return homes


def _home_hint(root: tuple[type, str] | None, key: str, path: str) -> str:
    """Where a key unknown at ``path`` belongs, if the schema has it elsewhere: in TOML a key
    belongs to the last [table] above it, so a top-level key written at the end of a file lands
    in its last table (a newcomer's trial: 'output.end_position_m')."""
    if root is None:
        return ""
    homes = [h for h in key_homes(root[0], key, root[1]) if h != path]
    if not homes:
        return ""
    def table(h: str) -> str:  # as a TOML header: [a.b], [[a.list]] (no indices in either)
        name = re.sub(r"\[\d*\]", "", h)
        return f"[[{name}]]" if h.endswith("]") else f"[{name}]"

    names = ["the top level (above the first [table])" if not h else table(h) for h in homes[:3]]
    dotted = f"{homes[0]}.{key}".replace("[]", "[0]").lstrip(".")
    return (f" ('{key}' is a key of {' or '.join(names)}: in a file, a key belongs to the [table] "
            f"above it; as an override, '{dotted}')")


def from_table(cls: type, table: dict, ctx: str, path: str = "",
               root: tuple[type, str] | None = None) -> Any:
    """Build dataclass ``cls`` from a TOML table, validating every key. ``root``: the file's
    top table (its class and path; default this one), where an unknown key is looked for.

    Several unknown keys, in the table and the tables in it, are said in one refusal (a file
    with two slips of the pen needed a run for each: a trial)."""
    root = root or (cls, path)
    if root == (cls, path):  # (the file's top table: every key below it looked at once)
        unknown = _unknown_keys(cls, table, ctx, path, root)
        if len(unknown) > 1:
            raise ConfigError(f"{ctx}: {len(unknown)} unknown keys:\n" + "\n".join(unknown))
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    table = _renamed(cls, table, ctx, path) if isinstance(table, dict) else table
    for key in table:
        if key not in fields:
            raise ConfigError(_unknown_key(cls, key, ctx, path, root))
    values = {}
    for name, f in fields.items():
        where = f"{path}.{name}" if path else name
        if name in table:
            values[name] = _convert(ctx, where, table[name], hints[name], dict(f.metadata), root)
        elif f.default is _REQUIRED and f.default_factory is _REQUIRED:
            unit = f.metadata.get("unit", "")
            unit_txt = f" [{unit}]" if unit else ""
            raise ConfigError(f"{ctx}: missing key '{where}'{unit_txt}: {f.metadata.get('doc', '')}")
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if check is not None:
        check(ctx, path)
    return obj


def _unknown_key(cls: type, key: str, ctx: str, path: str, root: tuple[type, str]) -> str:
    """The refusal of an unknown key of table ``path`` (of class ``cls``): its likely home or
    the key meant, and the valid keys."""
    known = sorted(f.name for f in dataclasses.fields(cls) if f.init)
    where = f"{path}.{key}" if path else key
    hint = _home_hint(root, key, path)
    near = difflib.get_close_matches(key, known, n=1)
    if near and not hint:  # (the whole key, as an override or --set takes it)
        hint = f" (did you mean '{path + '.' if path else ''}{near[0]}'?)"
    words = set(key.lower().replace("-", "_").split("_"))  # ('window' is not 'wind')
    hint += next((f" ({why})" for word, why in NOT_MODELLED if word in words), "")
    return f"{ctx}: unknown key '{where}'{hint}; valid keys here: {', '.join(known)}"


def _table_class(tp: Any) -> tuple[type | None, bool]:
    """The dataclass a field's value is a table of, and whether it is a list of them."""
    origin = typing.get_origin(tp)
    if origin is typing.Union or (sys.version_info >= (3, 10)
                                  and origin is __import__("types").UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _table_class(args[0]) if args else (None, False)
    if dataclasses.is_dataclass(tp):
        return tp, False
    if origin in (list, tuple):
        (item, *_) = typing.get_args(tp) or (Any,)
        return (item, True) if dataclasses.is_dataclass(item) else (None, False)
    return None, False


def _unknown_keys(cls: type, table: Any, ctx: str, path: str, root: tuple[type, str]
                  ) -> list[str]:
    """The refusals of every unknown key of ``table`` and of the tables in it (their values
    are not read: ``from_table`` does that)."""
    if not isinstance(table, dict):
        return []
    renamed = getattr(cls, "RENAMED_KEYS", {})  # (an old name: its new one, said by from_table)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls)
    out = []
    for key, value in table.items():
        key = renamed.get(key, key)
        if key not in fields:
            out.append(_unknown_key(cls, key, ctx, path, root))
            continue
        sub, many = _table_class(hints[key])
        where = f"{path}.{key}" if path else key
        if sub is not None and many and isinstance(value, list):
            for i, item in enumerate(value):
                out += _unknown_keys(sub, item, ctx, f"{where}[{i}]", root)
        elif sub is not None and not many:
            out += _unknown_keys(sub, value, ctx, where, root)
    return out


def to_dict(obj: Any) -> Any:
    """Plain-data copy of a configuration (for HDF5 attributes and reproducibility)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj
