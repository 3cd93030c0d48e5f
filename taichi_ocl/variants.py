"""Variants of a resolved case: change any configuration key, re-validate.

Keys are dotted paths into ``Case.to_dict()``: ``line.supports.registration_arm_mass_kg``,
``run.contact.stiffness_N_m`` (or ``contact.stiffness_N_m``: a key that is not ``line.…`` or
``pantographs[i].…`` is a run-file key), ``pantographs[0].static_force_N``.
"""

from __future__ import annotations

from typing import Any

from .config import Case, build_case, case_key, flatten, set_key
from .config.files import _speeds, follow_speeds


def _strip_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [_strip_none(v) for v in obj]
    return obj


def with_values(case: Case, changes: dict[str, Any], label: str = "",
                source: str | None = None) -> Case:
    """A new, validated case with the given keys changed (the syntax of ``load_case``'s
    overrides: ``"train.speed_km_h"`` or ``"run.train.speed_km_h"``, ``"line.…"``,
    ``"pantographs[0].…"``; a dict value merges into the table it names). ``source`` names
    the case (default: the base case's source and the changes)."""
    tree = case.to_dict()
    before = _speeds(tree["run"])
    for key, value in flatten(changes).items():
        set_key(tree, case_key(key), value, "variant")
    follow_speeds(tree["run"], before)
    if source is None:
        source = f"{case.source} [{label or ', '.join(f'{k}={v}' for k, v in changes.items())}]"
    return build_case(_strip_none(tree["run"]), _strip_none(tree["line"]),
                      [_strip_none(p) for p in tree["pantographs"]], source)
