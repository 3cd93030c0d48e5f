"""Typed, documented, validated configuration (TOML).

A *run file* combines a *line file* (the catenary), one or more *pantograph
files*, a train speed and the solver settings. Every value is checked on load;
an error names the file, the key, the value, what was expected and the unit.

Each dataclass field documents itself through :func:`param`; ``config_doc`` renders that
documentation (``taichi-ocl config-doc``, ``docs/configuration.md``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import sys
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .kinds import Supply

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_REQUIRED = dataclasses.MISSING


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class InputError(ValueError):
    """A file or path the user named cannot be used (a result to resume, an output path)."""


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


def _fail(ctx: str, key: str, value: Any, expected: str, unit: str = "") -> ConfigError:
    unit_txt = f" [{unit}]" if unit else ""
    return ConfigError(f"{ctx}: key '{key}' = {value!r}: expected {expected}{unit_txt}")


def _check_number(ctx: str, key: str, value: Any, kind: type, meta: dict) -> float | int:
    unit = meta.get("unit", "")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(ctx, key, value, f"a number ({kind.__name__})", unit)
    if kind is int and not float(value).is_integer():
        raise _fail(ctx, key, value, "a whole number", unit)
    if not math.isfinite(value):
        raise _fail(ctx, key, value, "a finite number", unit)
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None:
        if meta.get("lo_open") and not value > lo:
            raise _fail(ctx, key, value, f"a number > {lo}", unit)
        if not meta.get("lo_open") and value < lo:
            raise _fail(ctx, key, value, f"a number >= {lo}", unit)
    if hi is not None and value > hi:
        raise _fail(ctx, key, value, f"a number <= {hi}", unit)
    return kind(value)


def _convert(ctx: str, key: str, value: Any, tp: Any, meta: dict) -> Any:
    origin = typing.get_origin(tp)
    if origin is typing.Union or (sys.version_info >= (3, 10) and origin is __import__("types").UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(ctx, key, value, args[0], meta)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _fail(ctx, key, value, "a table", "")
        return from_table(tp, value, ctx, key)
    if origin in (list, tuple):
        (item_tp, *_) = typing.get_args(tp) or (Any,)
        if not isinstance(value, list):
            raise _fail(ctx, key, value, "a list", meta.get("unit", ""))
        items = [_convert(ctx, f"{key}[{i}]", v, item_tp, meta) for i, v in enumerate(value)]
        return tuple(items)
    if tp is float or tp is int:
        return _check_number(ctx, key, value, tp, meta)
    if tp is bool:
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


def from_table(cls: type, table: dict, ctx: str, path: str = "") -> Any:
    """Build dataclass ``cls`` from a TOML table, validating every key."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    known = sorted(fields)
    for key in table:
        if key not in fields:
            near = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            where = f"{path}.{key}" if path else key
            raise ConfigError(f"{ctx}: unknown key '{where}'{hint}; valid keys here: {', '.join(known)}")
    values = {}
    for name, f in fields.items():
        where = f"{path}.{name}" if path else name
        if name in table:
            values[name] = _convert(ctx, where, table[name], hints[name], dict(f.metadata))
        elif f.default is _REQUIRED and f.default_factory is _REQUIRED:
            unit = f.metadata.get("unit", "")
            unit_txt = f" [{unit}]" if unit else ""
            raise ConfigError(f"{ctx}: missing key '{where}'{unit_txt}: {f.metadata.get('doc', '')}")
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if check is not None:
        check(ctx, path)
    return obj


def to_dict(obj: Any) -> Any:
    """Plain-data copy of a configuration (for HDF5 attributes and reproducibility)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


# ----------------------------------------------------------------------------- catenary


@dataclass(frozen=True, kw_only=True)
class DampingConfig:
    """Per-wire damping matrix ``C = a M + b K`` (Rayleigh)."""

    model: str = param("", "'rayleigh' (give a, b) or 'modal' (ratio matched at two frequencies)",
                       "modal", choices=("rayleigh", "modal"))
    mass_coefficient: float = param("1/s", "Rayleigh a (model='rayleigh')", 0.0, lo=0.0,
                                    physics="0: no mass-proportional damping")
    stiffness_coefficient: float = param("s", "Rayleigh b (model='rayleigh')", 0.0, lo=0.0,
                                         physics="0: no stiffness-proportional damping")
    ratio: float = param("", "damping ratio (model='modal')", 0.0, lo=0.0, hi=1.0,
                         physics="0: the wire is undamped (only HHT-alpha's numerical damping)")
    frequencies_Hz: tuple[float, ...] = param(
        "Hz", "two frequencies where the modal ratio is matched exactly (model='modal')",
        factory=lambda: (1.0, 20.0), lo=0.0, lo_open=True)

    def check(self, ctx: str, path: str) -> None:
        if self.model == "modal" and (len(self.frequencies_Hz) != 2
                                      or self.frequencies_Hz[0] >= self.frequencies_Hz[1]):
            raise _fail(ctx, f"{path}.frequencies_Hz", list(self.frequencies_Hz),
                        "two increasing frequencies", "Hz")

    def rayleigh(self) -> tuple[float, float]:
        """Rayleigh coefficients ``(a, b)``; modal: ratio exact at both frequencies."""
        if self.model == "rayleigh":
            return self.mass_coefficient, self.stiffness_coefficient
        w1, w2 = (2.0 * math.pi * f for f in self.frequencies_Hz)
        return 2.0 * self.ratio * w1 * w2 / (w1 + w2), 2.0 * self.ratio / (w1 + w2)


@dataclass(frozen=True, kw_only=True)
class WireConfig:
    """A tensioned wire modelled as an Euler-Bernoulli beam (seed Eq. 4, 5)."""

    tension_N: float = param("N", "axial tension", lo=0.0, lo_open=True)
    linear_density_kg_m: float = param("kg/m", "mass per unit length", lo=0.0, lo_open=True)
    bending_stiffness_N_m2: float = param("N m^2", "flexural rigidity EI", lo=0.0)
    distance_to_top_m: float = param("m", "neutral axis to upper surface (strain, Eq. 18b)",
                                     0.006, lo=0.0)
    damping: DampingConfig = param("", "damping model of this wire", factory=DampingConfig,
                                   physics="left out: modal, ratio 0, an undamped wire")

    def wave_speed(self) -> float:
        """Transverse wave speed sqrt(T/rho) (m/s)."""
        return math.sqrt(self.tension_N / self.linear_density_kg_m)


@dataclass(frozen=True, kw_only=True)
class DropperConfig:
    """Droppers: tension-only spring-damper between the wires (seed Sec. 2.4)."""

    stiffness_N_m: float = param("N/m", "stiffness in tension (zero in compression: slack)",
                                 lo=0.0, lo_open=True)
    damping_N_s_m: float = param("N s/m", "viscous damping while taut", 0.0, lo=0.0,
                                 physics="0: undamped droppers")
    mass_kg: float = param("kg", "dropper mass with clamps; half lumped on each wire", 0.0, lo=0.0,
                           physics="0: massless droppers")
    contact_wire_clamp_mass_kg: float = param("kg", "extra clamp mass lumped on the contact wire "
                                              "at each dropper", 0.0, lo=0.0,
                                              physics="0: no contact-wire clamp mass")
    messenger_wire_clamp_mass_kg: float = param("kg", "extra clamp mass lumped on the messenger "
                                                "wire at each dropper", 0.0, lo=0.0,
                                                physics="0: no messenger-wire clamp mass")


@dataclass(frozen=True, kw_only=True)
class SupportConfig:
    """Registration (steady) arms on the contact wire, brackets on the messenger wire."""

    registration_arm_stiffness_N_m: float = param("N/m", "steady-arm vertical stiffness", lo=0.0)
    registration_arm_mass_kg: float = param("kg", "steady-arm mass lumped on the contact wire",
                                            0.0, lo=0.0, physics="0: massless steady arms")
    bracket_stiffness_N_m: float = param("N/m", "bracket vertical stiffness on the messenger wire",
                                         lo=0.0)


@dataclass(frozen=True, kw_only=True)
class LineConfig:
    """A catenary: spans between supports, both wires anchored (pinned) at the line ends."""

    name: str = param("", "description", "")
    n_spans: int = param("", "number of spans", lo=1)
    span_length_m: float = param("m", "span length (distance between supports)", lo=0.0,
                                 lo_open=True)
    dropper_positions_m: tuple[float, ...] = param(
        "m", "dropper positions measured from the span's first support (every span)",
        factory=tuple)
    span_dropper_positions_m: tuple[tuple[float, ...], ...] | None = param(
        "m", "per-span dropper layouts (one list per span), replacing dropper_positions_m", None)
    span_pattern_m: tuple[float, ...] | None = param(
        "m", "span lengths repeated cyclically over the spans, replacing span_length_m for the "
        "lengths (span_length_m stays the nominal span)", None, lo=0.0, lo_open=True)
    dropper_pattern_m: tuple[tuple[float, ...], ...] | None = param(
        "m", "dropper layouts repeated cyclically over the spans (the i-th layout goes with the "
        "i-th span of span_pattern_m), replacing dropper_positions_m", None)
    presag_ratio: float = param("", "contact-wire sag at mid-span / span length (e.g. 1/2000)",
                                0.0, lo=0.0, hi=0.05, physics="0: a level contact wire (no pre-sag)")
    system_height_m: float = param("m", "messenger-wire height above the contact wire at supports",
                                   1.2, lo=0.0, lo_open=True)
    gravity_m_s2: float = param("m/s^2", "gravitational acceleration (statics)", 9.81, lo=0.0)
    contact_wire: WireConfig = param("", "the contact wire (CW)")
    messenger_wire: WireConfig | None = param("", "the messenger wire (MW); omit for a single beam",
                                              None)
    droppers: DropperConfig | None = param("", "dropper properties (needed if there are droppers)",
                                           None)
    supports: SupportConfig | None = param("", "supports at the intermediate span ends "
                                           "(needed with more than one span)", None)
    provenance: dict | None = param("", "free-form source notes, copied into the output", None)

    def check(self, ctx: str, path: str) -> None:
        prefix = f"{path}." if path else ""
        if self.span_dropper_positions_m is not None and \
                len(self.span_dropper_positions_m) != self.n_spans:
            raise _fail(ctx, f"{prefix}span_dropper_positions_m",
                        len(self.span_dropper_positions_m), f"{self.n_spans} lists, one per span")
        if self.span_dropper_positions_m is not None and self.dropper_pattern_m is not None:
            raise ConfigError(f"{ctx}: give either '{prefix}span_dropper_positions_m' or "
                              f"'{prefix}dropper_pattern_m', not both")
        if self.dropper_pattern_m is not None and not self.dropper_pattern_m:
            raise _fail(ctx, f"{prefix}dropper_pattern_m", [], "at least one layout", "m")
        if self.span_pattern_m is not None and not self.span_pattern_m:
            raise _fail(ctx, f"{prefix}span_pattern_m", [], "at least one span length", "m")
        lengths = self.span_lengths(self._cycle())
        for s, pos in enumerate(self.layouts(self._cycle())):
            if self.span_dropper_positions_m:
                key = f"{prefix}span_dropper_positions_m[{s}]"
            elif self.dropper_pattern_m:
                key = f"{prefix}dropper_pattern_m[{s % len(self.dropper_pattern_m)}]"
            else:
                key = f"{prefix}dropper_positions_m"
            for i, x in enumerate(pos):
                if not 0.0 < x < lengths[s]:
                    raise _fail(ctx, f"{key}[{i}]", x,
                                f"a position strictly inside span {s} (0, {lengths[s]})", "m")
            if any(b <= a for a, b in zip(pos, pos[1:], strict=False)):
                raise _fail(ctx, key, list(pos), "strictly increasing positions", "m")
        pos = [x for layout in self.layouts(self._cycle()) for x in layout]
        if pos and self.messenger_wire is None:
            raise ConfigError(f"{ctx}: droppers are listed but there is no 'messenger_wire' table")
        if pos and self.droppers is None:
            raise ConfigError(f"{ctx}: droppers are listed but there is no 'droppers' table")
        if self.n_spans > 1 and self.supports is None:
            raise ConfigError(f"{ctx}: {self.n_spans} spans need a 'supports' table "
                              "(registration arm and bracket stiffness)")

    def _cycle(self) -> int:
        """Spans after which lengths and dropper layouts repeat (checks look at one cycle, so a
        line of millions of spans is checked, and refused for its size, at once)."""
        if self.span_dropper_positions_m is not None:
            return self.n_spans
        spans = len(self.span_pattern_m) if self.span_pattern_m else 1
        layouts = len(self.dropper_pattern_m) if self.dropper_pattern_m else 1
        return min(self.n_spans, math.lcm(spans, layouts))

    def _per_cycle(self, per_span: list[float]) -> float:
        """Sum over every span of a quantity given for the spans of one cycle."""
        whole, rest = divmod(self.n_spans, len(per_span))
        return whole * math.fsum(per_span) + math.fsum(per_span[:rest])

    @property
    def length_m(self) -> float:
        return float(sum(self.span_lengths()))

    def span_lengths(self, n: int | None = None) -> tuple[float, ...]:
        """Length of every span (the pattern cycled, or span_length_m throughout); of the
        first ``n`` spans if given."""
        n = self.n_spans if n is None else n
        if self.span_pattern_m is not None:
            pat = self.span_pattern_m
            return tuple(pat[s % len(pat)] for s in range(n))
        return (self.span_length_m,) * n

    def span_starts(self) -> tuple[float, ...]:
        """Position of every span's first support, from the line start (m)."""
        out, x = [], 0.0
        for length in self.span_lengths():
            out.append(x)
            x += length
        return tuple(out)

    def layouts(self, n: int | None = None) -> tuple[tuple[float, ...], ...]:
        """Dropper positions of every span (of the first ``n`` if given), measured from the
        span's first support."""
        n = self.n_spans if n is None else n
        if self.span_dropper_positions_m is not None:
            return self.span_dropper_positions_m[:n]
        if self.dropper_pattern_m is not None:
            pat = self.dropper_pattern_m
            return tuple(pat[s % len(pat)] for s in range(n))
        return (self.dropper_positions_m,) * n

    # a line of one tension section (see SectionedLine)
    def section_list(self) -> tuple[LineConfig, ...]:
        return (self,)

    def section_starts(self) -> tuple[float, ...]:
        return (0.0,)

    @property
    def overlap_spans(self) -> int:
        return 0

    @property
    def n_droppers(self) -> int:
        return int(self._per_cycle([len(layout) for layout in self.layouts(self._cycle())]))


@dataclass(frozen=True, kw_only=True)
class SectionedLine:
    """A line of tension sections joined by overlaps.

    Section k + 1 starts ``overlap_spans`` spans before section k ends: those spans (their
    supports are shared) carry both contact wires. The wire leaving service rises smoothly from
    the overlap's middle to ``overlap_rise_m`` at its anchor support; the wire taking over
    falls from ``overlap_rise_m`` at its own anchor support to running height at the middle.
    The rise is geometric (shorter droppers, higher registration): it changes the static
    height under the pantograph, not the wires' stiffness.
    """

    name: str = param("", "description", "")
    sections: tuple[LineConfig, ...] = param("", "the tension sections, in line order")
    overlap_spans: int = param("", "spans shared by consecutive sections", 3, lo=1)
    overlap_rise_m: float = param("m", "height of the out-of-running contact wire at its anchor "
                                  "support above the running wire", 0.3, lo=0.0)
    provenance: dict | None = param("", "free-form source notes, copied into the output", None)

    def check(self, ctx: str, path: str) -> None:
        prefix = f"{path}." if path else ""
        if len(self.sections) < 1:
            raise _fail(ctx, f"{prefix}sections", [], "at least one section")
        for k, sec in enumerate(self.sections):
            if len(self.sections) > 1 and sec.n_spans < 2 * self.overlap_spans:
                raise _fail(ctx, f"{prefix}sections[{k}].n_spans", sec.n_spans,
                            f"at least 2 x overlap_spans = {2 * self.overlap_spans} spans, so "
                            "that overlaps do not overlap each other")
        pairs = set()  # repeated sections are one object: each pair of them is checked once
        for k in range(len(self.sections) - 1):
            a, b = self.sections[k], self.sections[k + 1]
            if (id(a), id(b)) in pairs:
                continue
            pairs.add((id(a), id(b)))
            cycle = a.span_lengths(a._cycle())
            tail = [cycle[s % len(cycle)] for s in range(a.n_spans - self.overlap_spans, a.n_spans)]
            head = list(b.span_lengths(min(self.overlap_spans, b.n_spans)))
            if any(abs(x - y) > 1e-9 for x, y in zip(tail, head, strict=True)):
                raise _fail(ctx, f"{prefix}sections[{k + 1}]", list(head),
                            f"overlap spans equal to the last {self.overlap_spans} spans of "
                            f"section {k} {list(tail)} (the supports are shared)", "m")

    def section_list(self) -> tuple[LineConfig, ...]:
        return self.sections

    def section_starts(self) -> tuple[float, ...]:
        """Position of every section's first support along the line (m)."""
        out, x = [0.0], 0.0
        for k in range(len(self.sections) - 1):
            starts = self.sections[k].span_starts()
            x += starts[len(starts) - self.overlap_spans]
            out.append(x)
        return tuple(out)

    # summary properties, so that code written for one section reads a whole line
    @property
    def length_m(self) -> float:
        return self.section_starts()[-1] + self.sections[-1].length_m

    @property
    def n_spans(self) -> int:
        return sum(s.n_spans for s in self.sections) - self.overlap_spans * (len(self.sections) - 1)

    @property
    def span_length_m(self) -> float:
        return self.sections[-1].span_lengths()[-1]

    @property
    def n_droppers(self) -> int:
        return sum(s.n_droppers for s in self.sections)

    @property
    def contact_wire(self) -> WireConfig:
        return min((s.contact_wire for s in self.sections), key=lambda w: w.wave_speed())

    @property
    def messenger_wire(self) -> WireConfig | None:
        return self.sections[0].messenger_wire


# ----------------------------------------------------------------------------- pantograph


@dataclass(frozen=True, kw_only=True)
class PantographConfig:
    """Lumped mass-spring-damper pantograph of 1-3 levels, head first (seed Eq. 1-3)."""

    name: str = param("", "description", "")
    masses_kg: tuple[float, ...] = param("kg", "masses, head first", lo=0.0, lo_open=True)
    stiffnesses_N_m: tuple[float, ...] = param(
        "N/m", "spring below each mass (the last one connects to the roof)", lo=0.0)
    dampings_N_s_m: tuple[float, ...] = param(
        "N s/m", "damper below each mass; the last is the roof damper moving up", lo=0.0)
    roof_damping_down_N_s_m: float | None = param(
        "N s/m", "one-way roof damper while the lowest mass moves down (default: same as up)",
        None, lo=0.0, physics="left out: the roof damper is symmetric")
    static_force_N: float = param("N", "static uplift P0 on the lowest mass", lo=0.0)
    aero_level: int | None = param("", "level carrying the aerodynamic force (0 = head); "
                                   "default 1 (upper frame), or 0 for one level", None, lo=0)
    aero_coefficients: tuple[float, ...] = param(
        "N, N h/km, N h^2/km^2", "aerodynamic force c0 + c1 v + c2 v^2, v in km/h",
        factory=lambda: (0.0, 0.0, 0.0), physics="(0, 0, 0): no aerodynamic uplift")
    provenance: dict | None = param("", "free-form source notes", None)

    def check(self, ctx: str, path: str) -> None:
        n = len(self.masses_kg)
        if not 1 <= n <= 3:
            raise _fail(ctx, f"{path}.masses_kg" if path else "masses_kg", list(self.masses_kg),
                        "1, 2 or 3 masses", "kg")
        for key in ("stiffnesses_N_m", "dampings_N_s_m"):
            if len(getattr(self, key)) != n:
                raise _fail(ctx, f"{path}.{key}" if path else key, list(getattr(self, key)),
                            f"{n} values, one per mass")
        if self.aero_level is not None and self.aero_level >= n:
            raise _fail(ctx, "aero_level", self.aero_level, f"a level index below {n}")
        if len(self.aero_coefficients) != 3:
            raise _fail(ctx, "aero_coefficients", list(self.aero_coefficients), "three values")

    @property
    def levels(self) -> int:
        return len(self.masses_kg)

    def aero_force(self, speed_km_h: float) -> float:
        """Aerodynamic uplift at the given speed (N)."""
        c0, c1, c2 = self.aero_coefficients
        return c0 + c1 * speed_km_h + c2 * speed_km_h**2


# ----------------------------------------------------------------------------- run


@dataclass(frozen=True, kw_only=True)
class PantographPlacement:
    """One pantograph of the train."""

    model: str = param("", "pantograph file (relative to the run file) or bundled name")
    offset_m: float = param("m", "distance behind the leading pantograph", 0.0, lo=0.0)
    static_force_N: float | None = param("N", "override of the model's static uplift", None, lo=0.0)


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """The train: one speed, pantographs at fixed spacing."""

    speed_km_h: float = param("km/h", "running speed", lo=0.0)
    start_position_m: float = param("m", "position of the leading pantograph at t = 0", 0.0)
    pantographs: tuple[PantographPlacement, ...] = param("", "pantographs, leading first",
                                                         factory=tuple)


@dataclass(frozen=True, kw_only=True)
class ContactConfig:
    """Penalty contact (seed Eq. 6, EN 50318)."""

    stiffness_N_m: float = param("N/m", "penalty stiffness kc", 50000.0, lo=0.0,
                                 physics="50 000 N/m, the EN 50318 value")
    bilateral: bool = param("", "keep the penalty when the force is negative (seed Fig. 6 test)",
                            False)


@dataclass(frozen=True, kw_only=True)
class SolverConfig:
    """Discretisation and HHT-alpha settings (seed Sec. 2.5)."""

    time_step_s: float = param("s", "time step", 0.001, lo=0.0, lo_open=True, hi=0.1)
    hht_alpha: float = param("", "HHT alpha in [-1/3, 0]; 0 is the trapezoidal rule", -0.1,
                             lo=-1.0 / 3.0, hi=0.0,
                             physics="-0.1: numerical damping of the high frequencies (seed "
                             "Sec. 2.5)")
    element_length_m: float = param("m", "largest element length", 0.5, lo=0.0, lo_open=True)
    max_iterations: int = param("", "active-set iterations per step (dropper/contact/damper state)",
                                50, lo=1)
    backend: str = param("", "'taichi' (fast) or 'reference' (plain scipy)", "taichi",
                         choices=("taichi", "reference"))
    steps_per_launch: int = param("", "time steps advanced per kernel launch", 2000, lo=1)
    schedule_sections: bool = param(
        "", "step only the tension sections a pantograph has reached and whose motion has not "
        "decayed (false: step every section every step)", True)
    freeze_displacement_m: float = param(
        "m", "a section no pantograph is on stops being stepped once every wire displacement "
        "is below this ...", 1e-4, lo=0.0)
    freeze_velocity_m_s: float = param("m/s", "... and every wire velocity below this", 1e-3,
                                       lo=0.0)
    freeze_behind_m: float | None = param(
        "m", "also freeze a section once every pantograph is this far past its end, whatever its "
        "motion (its histories then stop; the pantographs never feel it again, so their contact "
        "forces are unchanged). Default: only the motion criterion", None, lo=0.0)
    freeze_out_of_service: bool = param(
        "", "also freeze a section once every pantograph has passed the end of its service (the "
        "middle of the overlap after it) and none can reach its contact wire (every head more than "
        "the reach margin, 0.1 m, below it), whatever its motion: from there the wire rises to its "
        "anchor, so the pantographs never touch it again and their contact forces are unchanged "
        "(its histories stop; a head that comes within reach again steps it again)", False)
    threads: int | None = param(
        "", "CPU threads for one run's time step: with 2, the two halves of every stepped tension "
        "section are swept at once (a twisted factorisation; the results are the same as with "
        "1). More than 2 are not used by one run. Default: what the Taichi runtime has", None,
        lo=1)
    adaptive_threads: bool = param(
        "", "with two threads, choose one or two launch by launch (about every 0.04 s) from the "
        "measured step times and the load other processes put on the cores: two threads wait "
        "for each other at spin barriers, which collapses when another process wants a core "
        "(the results are the same either way). false: always the two threads (benchmarks)",
        True)


@dataclass(frozen=True, kw_only=True)
class LoadConfig:
    """An external point load, for verification runs."""

    target: str = param("", "'contact', 'messenger' (wire) or 'pantograph'",
                        choices=("contact", "messenger", "pantograph"))
    x_m: float = param("m", "position on the wire (snapped to the nearest node)", 0.0)
    pantograph: int = param("", "pantograph index (target='pantograph')", 0, lo=0)
    level: int = param("", "pantograph level, 0 = head (target='pantograph')", 0, lo=0)
    amplitude_N: float = param("N", "force amplitude, positive upwards")
    kind: str = param("", "time law", "step",
                      choices=("step", "sine", "gaussian", "half_sine", "ramped_sine"))
    frequency_Hz: float = param("Hz", "frequency (sine, ramped_sine)", 0.0, lo=0.0)
    start_s: float = param("s", "start time (step, sine, half_sine) or centre (gaussian)", 0.0)
    duration_s: float = param("s", "pulse length (half_sine), std dev (gaussian), ramp "
                              "(ramped_sine)", 0.0, lo=0.0)


@dataclass(frozen=True, kw_only=True)
class PointRequest:
    """A wire point whose history is written to the output."""

    wire: str = param("", "'contact' or 'messenger'", choices=("contact", "messenger"))
    x_m: float = param("m", "position along the line")


@dataclass(frozen=True, kw_only=True)
class OutputConfig:
    """What is written, and how often."""

    sample_spacing_m: float = param("m", "sampling interval in distance travelled (EN 50318: 0.2)",
                                    0.2, lo=0.0, lo_open=True)
    every_step: bool = param("", "sample every time step instead", False)
    points: tuple[PointRequest, ...] = param("", "wire points: displacement, velocity, acceleration",
                                             factory=tuple)
    droppers: tuple[int, ...] = param("", "dropper indices (0 = first of the line) to record",
                                      factory=tuple, lo=0)
    all_droppers: bool = param("", "record every dropper", False)
    strain_points_m: tuple[float, ...] = param("m", "contact-wire points for Eq. 18b strain",
                                               factory=tuple)
    checkpoint_interval_s: float = param("s", "simulated time between checkpoints in the output "
                                         "file (0: none); 'run --resume' continues from the last",
                                         1.0, lo=0.0)


@dataclass(frozen=True, kw_only=True)
class AnalysisConfig:
    """Contact-force statistics (EN 50317 / EN 50367)."""

    section_start_m: float | None = param("m", "analysed section start (default: the two "
                                          "central spans, or the whole line below 4 spans)", None)
    section_end_m: float | None = param("m", "analysed section end", None)
    filter_cutoff_Hz: float = param("Hz", "low-pass cut-off of the contact force", 20.0,
                                    lo=0.0, lo_open=True)
    supply: str = param("", "supply system for the EN 50367 target mean force", "AC",
                        choices=tuple(s.value for s in Supply))


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """A complete case."""

    name: str = param("", "case name", "")
    line: str = param("", "line file (relative to the run file) or bundled name")
    train: TrainConfig = param("", "speed and pantographs", factory=lambda: TrainConfig(speed_km_h=0.0))
    trains: tuple[TrainConfig, ...] = param(
        "", "several trains, each with its own speed, start and pantographs ([[trains]]), "
        "instead of 'train'; pantographs are numbered train by train", factory=tuple)
    contact: ContactConfig = param("", "contact law", factory=ContactConfig)
    solver: SolverConfig = param("", "time integration", factory=SolverConfig)
    duration_s: float | None = param("s", "simulated time (default: until the leading pantograph "
                                     "reaches end_position_m)", None, lo=0.0, lo_open=True)
    end_position_m: float | None = param("m", "stop when the leading pantograph reaches this "
                                         "position (default: one span before the line end)", None)
    loads: tuple[LoadConfig, ...] = param("", "external point loads", factory=tuple)
    output: OutputConfig = param("", "output selection", factory=OutputConfig)
    analysis: AnalysisConfig = param("", "statistics", factory=AnalysisConfig)

    def check(self, ctx: str, path: str) -> None:
        if self.trains and self.train.pantographs:
            raise ConfigError(f"{ctx}: give either 'train' or 'trains', not both")

    def all_trains(self) -> tuple[TrainConfig, ...]:
        return self.trains if self.trains else (self.train,)

    def placements(self) -> list[tuple[int, PantographPlacement]]:
        """(train index, placement) of every pantograph, in pantograph order."""
        return [(t, pl) for t, tr in enumerate(self.all_trains()) for pl in tr.pantographs]


@dataclass(frozen=True, kw_only=True)
class Case:
    """A fully resolved case: the run plus the line and pantographs it names."""

    run: RunConfig
    line: LineConfig
    pantographs: tuple[PantographConfig, ...]
    source: str = ""

    def to_dict(self) -> dict:
        return {"run": to_dict(self.run), "line": to_dict(self.line),
                "pantographs": to_dict(self.pantographs), "source": self.source}

    def __repr__(self) -> str:
        speeds = "/".join(f"{t.speed_km_h:g}" for t in self.run.all_trains())
        line = self.line.name or "line"
        return (f"Case({self.run.name or self.source!r}: {line}, {self.line.n_spans} spans, "
                f"{self.line.length_m:g} m; {len(self.pantographs)} pantograph(s) at {speeds} "
                "km/h)")


# ----------------------------------------------------------------------------- loading

BUNDLED = Path(__file__).parent / "configs"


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
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
                          f"{exc.start}; it looks like {what}): expected a TOML file in "
                          "UTF-8") from None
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


def _single_table(data: dict, name: str, path: Path) -> dict:
    if set(data) != {name}:
        extra = sorted(set(data) - {name})
        raise ConfigError(f"{path}: expected a single [{name}] table, found {extra or 'nothing'}")
    return data[name]


def load_line(path: str | Path) -> LineConfig | SectionedLine:
    path = Path(path)
    return line_from_table(_single_table(_read_toml(path), "line", path), str(path), path.parent)


MAX_SECTIONS = 100_000  #: tension sections of one line (a mesh of more does not fit in memory)


def line_from_table(table: dict, ctx: str, base: Path | None = None
                    ) -> LineConfig | SectionedLine:
    """A [line] table: one tension section, or ``sections = [...]`` joined by overlaps.

    A section entry is a table of [line] keys, optionally ``catenary = "file"`` (a [line] file
    whose keys the entry's keys override, nested tables merged) and ``repeat = N`` (N equal
    sections in a row).
    """
    if not isinstance(table, dict) or "sections" not in table:
        return from_table(LineConfig, table, ctx, "line")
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
            file = _resolve(catenary, base or Path("."))
            inner = _single_table(_read_toml(file), "line", file)
            if "sections" in inner:
                raise _fail(ctx, f"{where}.catenary", catenary, "a file of one tension section")
            entry = merge(inner, entry)
        sec = from_table(LineConfig, entry, ctx, where)
        if len(sections) + repeat > MAX_SECTIONS:
            raise _fail(ctx, f"{where}.repeat", repeat, f"at most {MAX_SECTIONS} tension sections "
                        "in all (more would not fit in memory as a mesh)")
        sections += [sec] * repeat
    values = {}
    fields = {f.name: f for f in dataclasses.fields(SectionedLine)}
    hints = typing.get_type_hints(SectionedLine)
    for key, value in table.items():
        if key == "sections":
            continue
        if key not in fields:
            near = difflib.get_close_matches(key, sorted(fields), n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise ConfigError(f"{ctx}: unknown key 'line.{key}'{hint}; valid keys here: "
                              f"{', '.join(sorted(fields))}")
        values[key] = _convert(ctx, f"line.{key}", value, hints[key], dict(fields[key].metadata))
    line = SectionedLine(sections=tuple(sections), **values)
    line.check(ctx, "line")
    return line


def load_pantograph(path: str | Path) -> PantographConfig:
    path = Path(path)
    table = _single_table(_read_toml(path), "pantograph", path)
    return from_table(PantographConfig, table, str(path), "pantograph")


def find_run_file(name: str | Path, kind: str = "run") -> Path:
    """A run file (``kind="sweep"``: a sweep file) by path, or by the name of a bundled file
    (``honam_dsa380_160.toml``, with or without ``.toml``)."""
    path = Path(name)
    if path.exists():  # a file, or something the reader names as not one (a directory)
        return path
    bundled = _resolve(path.name, BUNDLED) if path.parent == Path(".") else path
    if bundled.is_file():
        return bundled
    key = "base" if kind == "sweep" else "line"  # a run file names its line, a sweep its base
    names = ", ".join(sorted(p.name for p in BUNDLED.glob("*.toml")
                             if isinstance(_read_toml(p).get(key), str)))
    raise ConfigError(f"{path}: file not found (nor a bundled {kind} file: {names})")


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
        if node.get(name) is None:
            node[name] = {}
        node = node[name]
        if index is not None:
            if not isinstance(node, list) or int(index) >= len(node):
                raise ConfigError(f"{ctx}: key '{key}': no element [{index}]")
            if depth == len(parts) - 1:
                node[int(index)] = value
                return
            node = node[int(index)]


#: first parts of a dotted key that address the resolved case rather than the run file
CASE_PARTS = ("run", "line", "pantographs")


def case_key(key: str) -> str:
    """The one override syntax: a run-file key (``train.speed_km_h``) is the same as the case
    key ``run.train.speed_km_h``; ``line.…`` and ``pantographs[i].…`` address the line and the
    pantograph files. Returns the case key."""
    head = _PART.match(key.split(".", 1)[0])
    first = head.group(1) if head else ""
    if first == "line" and "." not in key:
        return "run.line"  # the run file's line file name
    return key if first in CASE_PARTS else f"run.{key}"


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


def load_case(path: str | Path, overrides: dict | None = None) -> Case:
    """Load a run file (a path or a bundled name) and the line and pantograph files it names.

    ``overrides`` change keys before validation, in the syntax of sweeps: dotted keys of the
    run file (``"train.speed_km_h"``, same as ``"run.train.speed_km_h"``), of the line
    (``"line.droppers.mass_kg"``) or of a pantograph (``"pantographs[0].static_force_N"``), or
    nested dicts of run-file keys (``{"train": {"speed_km_h": 300.0}}``).
    """
    path = find_run_file(path)
    data = _read_toml(path)
    run_keys, case_keys = {}, {}
    for key, value in flatten(overrides or {}).items():
        full = case_key(key)
        if full.startswith("run."):
            run_keys[full[4:]] = value
        else:
            case_keys[full] = value
    for key, value in run_keys.items():
        set_key(data, key, value, str(path))
    run = from_table(RunConfig, data, str(path))
    line = load_line(_resolve(run.line, path.parent))
    pantos = [load_pantograph(_resolve(pl.model, path.parent)) for _, pl in run.placements()]
    if not pantos and not run.loads:  # (a state set up in Python may still move: build_case)
        key = "trains[0].pantographs" if run.trains else "train.pantographs"
        raise ConfigError(f"{path}: key '{key}' = []: expected at least one pantograph (a run "
                          "file with neither pantographs nor 'loads' leaves the line at rest)")
    case = assemble_case(run, line, pantos, str(path))
    if case_keys:
        from .variants import with_values

        case = with_values(case, case_keys, source=str(path))
    return case


def build_case(run: dict, line: dict, pantographs: list[dict] | tuple = (),
               source: str = "<dict>") -> Case:
    """A case from plain tables (the [line] and [pantograph] contents), e.g. for tests."""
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
    pantos = [from_table(PantographConfig, p, source, "pantograph") for p in pantographs]
    return assemble_case(run_cfg, line_cfg, pantos, source)


def assemble_case(run: RunConfig, line: LineConfig, pantos: list[PantographConfig],
                  source: str) -> Case:
    """Apply per-placement overrides and the checks that need run and line together."""
    placements = run.placements()
    if len(pantos) != len(placements):
        raise ConfigError(f"{source}: {len(placements)} pantograph placements but "
                          f"{len(pantos)} pantograph models")
    out = []
    for (_, pl), panto in zip(placements, pantos, strict=True):
        if pl.static_force_N is not None:
            panto = dataclasses.replace(panto, static_force_N=pl.static_force_N)
        out.append(panto)
    for t, tr in enumerate(run.all_trains()):
        key = f"trains[{t}]" if run.trains else "train"
        if tr.pantographs and tr.pantographs[0].offset_m != 0.0:
            raise _fail(source, f"{key}.pantographs[0].offset_m", tr.pantographs[0].offset_m,
                        "0 for the leading pantograph", "m")
    case = Case(run=run, line=line, pantographs=tuple(out), source=source)
    check_case(case, source)
    return case


def merge(base: dict, overrides: dict) -> dict:
    """Recursive dict update (overrides win)."""
    out = dict(base)
    for k, v in overrides.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def check_case(case: Case, ctx: str) -> None:
    """Checks that need the run and the line together (the mesh size first: it guards the
    cost of the others)."""
    from . import preflight

    preflight.check_size(case, ctx)
    run, line = case.run, case.line
    length = line.length_m
    trains = run.all_trains()
    for t, tr in enumerate(trains):
        key = f"trains[{t}]" if run.trains else "train"
        last = max((pl.offset_m for pl in tr.pantographs), default=0.0)
        for i, pl in enumerate(tr.pantographs):
            x = tr.start_position_m - pl.offset_m
            if x < 0.0:
                raise ConfigError(
                    f"{ctx}: key '{key}.pantographs[{i}].offset_m' = {pl.offset_m!r} [m]: this "
                    f"pantograph runs {pl.offset_m:g} m behind the leading one, which starts at "
                    f"'{key}.start_position_m' = {tr.start_position_m:g} m, so it would start at "
                    f"{x:g} m, before the line's start (0 m). Set '{key}.start_position_m' to at "
                    f"least {last:g} m (the largest offset), or shorten the offset")
            if x > length:
                raise _fail(ctx, f"{key}.pantographs[{i}]", x,
                            f"a start position on the line [0, {length}]", "m")
    lead = trains[0]
    end = run.end_position_m
    if end is not None and not lead.start_position_m <= end <= length:
        raise _fail(ctx, "end_position_m", end,
                    f"a position between the start {lead.start_position_m} and the line end "
                    f"{length}", "m")
    for i, ld in enumerate(run.loads):
        if ld.target == "pantograph":
            if ld.pantograph >= len(case.pantographs):
                raise _fail(ctx, f"loads[{i}].pantograph", ld.pantograph,
                            f"an index below {len(case.pantographs)}")
            if ld.level >= case.pantographs[ld.pantograph].levels:
                raise _fail(ctx, f"loads[{i}].level", ld.level, "an existing level index")
        elif not 0.0 <= ld.x_m <= length:
            raise _fail(ctx, f"loads[{i}].x_m", ld.x_m, f"a position in [0, {length}]", "m")
        if ld.target == "messenger" and line.messenger_wire is None:
            raise _fail(ctx, f"loads[{i}].target", ld.target, "'contact' (no messenger wire)")
    for i, p in enumerate(run.output.points):
        if not 0.0 <= p.x_m <= length:
            raise _fail(ctx, f"output.points[{i}].x_m", p.x_m, f"a position in [0, {length}]", "m")
    for i, x in enumerate(run.output.strain_points_m):
        if not 0.0 <= x <= length:
            raise _fail(ctx, f"output.strain_points_m[{i}]", x, f"a position in [0, {length}]", "m")
    n_drop = line.n_droppers
    for i, d in enumerate(run.output.droppers):
        if d >= n_drop:
            raise _fail(ctx, f"output.droppers[{i}]", d, f"a dropper index below {n_drop}")
    _check_pantographs(case, ctx)
    nyquist = 0.5 / run.solver.time_step_s
    if run.analysis.filter_cutoff_Hz >= nyquist:
        raise _fail(ctx, "analysis.filter_cutoff_Hz", run.analysis.filter_cutoff_Hz,
                    f"a frequency below the Nyquist frequency 1/(2 solver.time_step_s) = "
                    f"{nyquist:g} (else the force is not filtered at all)", "Hz")
    preflight.check_travel(case, ctx)


def _check_pantographs(case: Case, ctx: str) -> None:
    """Pantographs press on the wire (contact stiffness > 0, static contact force >= 0), each
    at a place of its own."""
    run = case.run
    on_pantograph = any(ld.target == "pantograph" for ld in run.loads)
    if case.pantographs and run.contact.stiffness_N_m == 0.0 and not on_pantograph:
        raise _fail(ctx, "contact.stiffness_N_m", 0.0, "a number > 0 (0 decouples the "
                    "pantographs from the wire: allowed only with a load on a pantograph, for "
                    "verification)", "N/m")
    places: dict[tuple[float, float], int] = {}
    pantos = iter(enumerate(case.pantographs))
    for t, tr in enumerate(run.all_trains()):
        key = f"trains[{t}]" if run.trains else "train"
        for j, pl in enumerate(tr.pantographs):
            i, panto = next(pantos)
            aero = panto.aero_force(tr.speed_km_h)
            if panto.static_force_N + aero < 0.0:
                raise ConfigError(
                    f"{ctx}: pantograph {i} ({panto.name or pl.model}): aero_coefficients = "
                    f"{list(panto.aero_coefficients)} give {aero:g} N at {tr.speed_km_h:g} km/h, "
                    f"which with the static uplift {panto.static_force_N:g} N pulls the "
                    f"pantograph down from the wire ({panto.static_force_N + aero:g} N): expected "
                    "a static contact force >= 0 [N]")
            place = (tr.start_position_m - pl.offset_m, tr.speed_km_h)
            if place in places:
                raise _fail(ctx, f"{key}.pantographs[{j}].offset_m", pl.offset_m,
                            f"a place of its own (pantograph {i} would run at the same position "
                            f"and speed as pantograph {places[place]})", "m")
            places[place] = i
