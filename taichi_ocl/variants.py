"""Variants of a resolved case: change any configuration key, re-validate.

Keys are dotted paths into ``Case.to_dict()``: ``line.supports.registration_arm_mass_kg``,
``run.contact.stiffness_N_m``, ``pantographs[0].static_force_N``, ``run.train.speed_km_h``.
"""

from __future__ import annotations

import re
from typing import Any

from .config import Case, ConfigError, build_case

_PART = re.compile(r"^(\w+)(?:\[(\d+)\])?$")


def _strip_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [_strip_none(v) for v in obj]
    return obj


def _set(tree: dict, key: str, value: Any) -> None:
    node: Any = tree
    parts = key.split(".")
    for depth, part in enumerate(parts):
        m = _PART.match(part)
        if m is None:
            raise ConfigError(f"variant: key '{key}' is not a dotted path")
        name, index = m.group(1), m.group(2)
        last = depth == len(parts) - 1 and index is None
        if not isinstance(node, dict) or (name not in node and not last):
            raise ConfigError(f"variant: key '{key}': '{name}' does not exist here")
        if last:
            node[name] = value
            return
        if node[name] is None:
            node[name] = {}
        node = node[name]
        if index is not None:
            if not isinstance(node, list) or int(index) >= len(node):
                raise ConfigError(f"variant: key '{key}': no element [{index}]")
            if depth == len(parts) - 1:
                node[int(index)] = value
                return
            node = node[int(index)]


def with_values(case: Case, changes: dict[str, Any], label: str = "") -> Case:
    """A new, validated case with the given keys changed."""
    tree = case.to_dict()
    for key, value in changes.items():
        _set(tree, key, value)
    source = f"{case.source} [{label or ', '.join(f'{k}={v}' for k, v in changes.items())}]"
    return build_case(_strip_none(tree["run"]), _strip_none(tree["line"]),
                      [_strip_none(p) for p in tree["pantographs"]], source)
