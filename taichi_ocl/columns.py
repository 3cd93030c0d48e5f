"""Columns of the CSV files a user brings (a measured contact force, a measured height
profile): names with their units ('Position [km]', 'Force (kN)', 'time / s', 'position_km')
and the separator (',' or, in a European export, ';' or a tab with decimal commas)."""

from __future__ import annotations

import re

#: a name and its unit: 'Position [km]', 'Force (kN)', 'time / s'
NAMED = re.compile(r"^(?P<q>[A-Za-z][A-Za-z _.-]*?)\s*(?:[\[(](?P<u>[^\])]*)[\])]|/\s*(?P<s>\S+))$")


def separator(line: str) -> str:
    """A header line's separator: ';' or a tab if it has one, else ','."""
    for sep in (";", "\t"):
        if sep in line:
            return sep
    return ","


def named_quantity(quantity: str, unit: str | None, names: dict[str, tuple[str, ...]]
                   ) -> tuple[str | None, str | None]:
    """(the column of ``names`` a quantity's name stands for, or None; its unit in lower
    case)."""
    words = " ".join(re.split(r"[\s_.-]+", quantity.strip().lower()))
    unit = None if unit is None else unit.strip().lower().replace(" ", "")
    column = next((c for c, said in names.items()
                   if words in said or words.replace(" ", "_") in said), None)
    return column, unit


def known_column(name: str, names: dict[str, tuple[str, ...]],
                 units: dict[str, dict[str, float]]) -> tuple[str, float] | None:
    """(column, factor to its unit) of a header cell that names one of ``names``' quantities
    and one of its ``units``, or None."""
    match = NAMED.match(name)
    quantity, unit = (match["q"], match["u"] or match["s"]) if match else (name, None)
    if unit is None and "_" in name:  # position_km, contact_force_kN, speed_m_s
        suffixes = sorted({u for table in units.values() for u in table}, key=len)
        for u in reversed(suffixes):
            if name.lower().endswith("_" + u):
                quantity, unit = name[: -len(u) - 1], u
                break
    column, unit = named_quantity(quantity, unit, names)
    factor = units[column].get(unit) if column and unit is not None else None
    return None if factor is None else (column, factor)
