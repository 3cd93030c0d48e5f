"""The catenary: wires, droppers, supports, a tension section, a line of sections."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .schema import ConfigError, _fail, param, to_dict


@dataclass(frozen=True, kw_only=True)
class DampingConfig:
    """Per-wire damping matrix ``C = a M + b K`` (Rayleigh)."""

    model: str = param("", "'rayleigh' (give a, b) or 'modal' (ratio matched at two frequencies)",
                       "modal", choices=("rayleigh", "modal"))
    mass_coefficient: float = param("1/s", "Rayleigh a (model='rayleigh')", 0.0, lo=0.0,
                                    physics="0: no mass-proportional damping")
    stiffness_coefficient: float = param("s", "Rayleigh b (model='rayleigh')", 0.0, lo=0.0,
                                         physics="0: no stiffness-proportional damping")
    ratio: float = param("", "damping ratio (model='modal'; the seed's field tests gave 0.01 for "
                         "a contact wire, the bundled lines use 0.01-0.05)", 0.0, lo=0.0, hi=1.0,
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

    tension_N: float = param("N", "axial tension (in service: contact wires 7-35 kN, messenger "
                             "wires 7-25 kN)", lo=0.0, lo_open=True)
    linear_density_kg_m: float = param("kg/m", "mass per unit length (contact wires 0.6-1.4, "
                                       "messenger wires 0.3-1.1 kg/m)", lo=0.0, lo_open=True)
    bending_stiffness_N_m2: float = param("N m^2", "flexural rigidity EI (the bundled lines: "
                                          "contact wires 130-195, messenger wires 10-132 N m^2)",
                                          lo=0.0)
    distance_to_top_m: float = param("m", "neutral axis to upper surface (strain, Eq. 18b)",
                                     0.006, lo=0.0)
    damping: DampingConfig = param("", "damping model of this wire", factory=DampingConfig,
                                   physics="left out: modal, ratio 0, an undamped wire")

    def wave_speed(self) -> float:
        """Transverse wave speed sqrt(T/rho) (m/s)."""
        return math.sqrt(self.tension_N / self.linear_density_kg_m)


@dataclass(frozen=True, kw_only=True)
class DropperConfig:
    """Droppers: tension-only spring-damper between the wires (seed Sec. 2.4).

    The stiffness and the mass are either the same for every dropper (``stiffness_N_m``,
    ``mass_kg``) or follow from each dropper's static length L, the messenger-wire minus the
    contact-wire height at the dropper in the static equilibrium (``axial_stiffness_N``: k = EA
    / L; ``mass_per_length_kg_m``: m = rho L)."""

    stiffness_N_m: float | None = param(
        "N/m", "stiffness in tension (zero in compression: slack), the same for every dropper; "
        "give it or axial_stiffness_N", None, lo=0.0, lo_open=True)
    axial_stiffness_N: float | None = param(
        "N", "axial stiffness EA: each dropper then has k = EA / L in tension, L its static "
        "length (its upper end's height, messenger or stitch wire, minus the contact wire's at "
        "it; plus its gap where a sample's lengths leave it slack); instead of "
        "stiffness_N_m", None, lo=0.0, lo_open=True)
    damping_N_s_m: float = param("N s/m", "viscous damping while taut", 0.0, lo=0.0,
                                 physics="0: undamped droppers")
    mass_kg: float | None = param("kg", "dropper mass with clamps, the same for every dropper; "
                                  "half lumped on each wire", None, lo=0.0,
                                  physics="left out (and no mass_per_length_kg_m): massless "
                                  "droppers")
    mass_per_length_kg_m: float | None = param(
        "kg/m", "dropper mass per length: each dropper then has m = rho L (L its static length), "
        "half lumped on each wire; instead of mass_kg", None, lo=0.0)
    contact_wire_clamp_mass_kg: float = param("kg", "extra clamp mass lumped on the contact wire "
                                              "at each dropper", 0.0, lo=0.0,
                                              physics="0: no contact-wire clamp mass")
    messenger_wire_clamp_mass_kg: float = param("kg", "extra clamp mass lumped on the messenger "
                                                "wire at each dropper", 0.0, lo=0.0,
                                                physics="0: no messenger-wire clamp mass")

    def check(self, ctx: str, path: str) -> None:
        prefix = f"{path}." if path else ""
        if self.stiffness_N_m is not None and self.axial_stiffness_N is not None:
            raise ConfigError(f"{ctx}: give either '{prefix}stiffness_N_m' = "
                              f"{self.stiffness_N_m!r} (one stiffness for every dropper) or "
                              f"'{prefix}axial_stiffness_N' = {self.axial_stiffness_N!r} (EA, "
                              "k = EA / L per dropper), not both")
        if self.stiffness_N_m is None and self.axial_stiffness_N is None:
            raise ConfigError(f"{ctx}: missing key '{prefix}stiffness_N_m' [N/m] (one stiffness "
                              f"for every dropper) or '{prefix}axial_stiffness_N' [N] (EA, k = EA "
                              "/ L per dropper)")
        if self.mass_kg is not None and self.mass_per_length_kg_m is not None:
            raise ConfigError(f"{ctx}: give either '{prefix}mass_kg' = {self.mass_kg!r} (one mass "
                              f"for every dropper) or '{prefix}mass_per_length_kg_m' = "
                              f"{self.mass_per_length_kg_m!r} (m = rho L per dropper), not both")

    @property
    def by_length(self) -> bool:
        """The stiffness or the mass follows from each dropper's static length."""
        return self.axial_stiffness_N is not None or self.mass_per_length_kg_m is not None

    def stiffness(self, length_m):
        """Stiffness in tension (N/m) of droppers of static length ``length_m`` (m): k = EA / L,
        or ``stiffness_N_m`` whatever the length."""
        if self.axial_stiffness_N is not None:
            return self.axial_stiffness_N / length_m
        return self.stiffness_N_m

    def mass(self, length_m=None):
        """Mass (kg) of droppers of static length ``length_m`` (m): rho L, or ``mass_kg`` (0 when
        left out) whatever the length."""
        if self.mass_per_length_kg_m is not None:
            return self.mass_per_length_kg_m * length_m
        return 0.0 if self.mass_kg is None else self.mass_kg


@dataclass(frozen=True, kw_only=True)
class SupportConfig:
    """Registration (steady) arms on the contact wire, brackets on the messenger wire."""

    registration_arm_stiffness_N_m: float = param("N/m", "steady-arm vertical stiffness (the "
                                                  "bundled lines: 213-300 N/m)", lo=0.0)
    registration_arm_mass_kg: float = param("kg", "steady-arm mass lumped on the contact wire",
                                            0.0, lo=0.0, physics="0: massless steady arms")
    bracket_stiffness_N_m: float = param("N/m", "bracket vertical stiffness on the messenger wire "
                                         "(the bundled lines: 5e4-2e6 N/m)", lo=0.0)


@dataclass(frozen=True, kw_only=True)
class StitchWireConfig:
    """A stitch wire at every intermediate support: a short tensioned wire clamped to the
    messenger wire at ``length_m / 2`` on both sides of the support, carrying the droppers
    nearest the support (``droppers_per_side`` on each side) instead of the messenger wire."""

    length_m: float = param("m", "clamp to clamp, centred on the support (typically 12-25 m)",
                            lo=0.0, lo_open=True)
    tension_N: float = param("N", "axial tension (typically 10-20 % of the messenger's)", lo=0.0,
                             lo_open=True)
    linear_density_kg_m: float = param("kg/m", "mass per unit length", lo=0.0, lo_open=True)
    bending_stiffness_N_m2: float = param("N m^2", "flexural rigidity EI", 0.0, lo=0.0,
                                          physics="0: a string")
    droppers_per_side: int = param("", "droppers hanging from it on each side of the support",
                                   1, lo=1)
    damping: DampingConfig = param("", "damping model of the stitch wire", factory=DampingConfig,
                                   physics="left out: modal, ratio 0, an undamped wire")


@dataclass(frozen=True, kw_only=True)
class TensionSection:
    """One tension section of a catenary: spans between supports, both wires anchored (pinned)
    at its two ends. A [line] file that gives these keys directly is a line of one section."""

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
    presag_ratio: float = param("", "contact-wire sag at the middle of the pre-sag parabola / "
                                "span length (e.g. 1/2000); the droppers hold the wire on the "
                                "parabola, between them it sags a little below it under its "
                                "own weight (a 55 m span at 1/1000 with 6 droppers: 55 mm "
                                "on the parabola, some 5 mm more at mid-span)", 0.0, lo=0.0, hi=0.05,
                                physics="0: a level contact wire (no pre-sag)")
    presag_between: str = param(
        "", "where the pre-sag parabola is zero: 'supports' (from support to support, deepest at "
        "mid-span) or 'end_droppers' (from the span's first to its last dropper, deepest half way "
        "between them; the droppers are the pre-sag's targets, so the wire runs nearly level "
        "from each support to its nearest dropper)", "supports",
        choices=("supports", "end_droppers"))
    system_height_m: float = param("m", "messenger-wire height above the contact wire at supports "
                                   "(typically 0.3-2 m)", 1.2, lo=0.0, lo_open=True)
    gravity_m_s2: float = param("m/s^2", "gravitational acceleration (statics)", 9.81, lo=0.0)
    contact_wire: WireConfig = param("", "the contact wire (CW)")
    messenger_wire: WireConfig | None = param("", "the messenger wire (MW); omit for a single beam",
                                              None)
    droppers: DropperConfig | None = param("", "dropper properties (needed if there are droppers)",
                                           None)
    supports: SupportConfig | None = param("", "supports at the intermediate span ends "
                                           "(needed with more than one span)", None)
    stitch_wire: StitchWireConfig | None = param(
        "", "a stitch wire at every intermediate support (none at the anchors)", None)
    provenance: dict | None = param("", "free-form source notes, copied into the output", None)

    def check(self, ctx: str, path: str) -> None:
        prefix = f"{path}." if path else ""
        if self.span_dropper_positions_m is not None and \
                len(self.span_dropper_positions_m) != self.n_spans:
            n = len(self.span_dropper_positions_m)  # (it said '= 1', a count read as a value)
            given = " ('dropper_positions_m' is given too: this key replaces it, span by span)" \
                if self.dropper_positions_m else ""
            raise ConfigError(f"{ctx}: key '{prefix}span_dropper_positions_m' holds {n} "
                              f"list{'s' * (n != 1)}: expected {self.n_spans}, one per span "
                              f"('{prefix}n_spans' = {self.n_spans}){given}")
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
                    # (a span in km failed here first, its warning never seen: a newcomer's
                    # trial)
                    short = lengths[s] < SPAN_LOWEST_M and x >= lengths[s]
                    raise _fail(ctx, f"{key}[{i}]", x,
                                f"a position strictly inside span {s} (0, {lengths[s]})", "m",
                                f" (a span of {lengths[s]:g} m: is it in km?)" if short else "")
            if any(b <= a for a, b in zip(pos, pos[1:], strict=False)):
                raise _fail(ctx, key, list(pos), "strictly increasing positions", "m")
        if self.presag_between == "end_droppers" and self.presag_ratio > 0.0:
            for s, layout in enumerate(self.layouts(self._cycle())):
                if len(layout) == 1:
                    raise _fail(ctx, f"{prefix}presag_between", self.presag_between,
                                f"'supports' here: span {s} has one dropper ({layout[0]} m), and "
                                "a pre-sag between the end droppers needs two of them", "")
        pos = [x for layout in self.layouts(self._cycle()) for x in layout]
        if pos and self.messenger_wire is None:
            raise ConfigError(f"{ctx}: droppers are listed but there is no 'messenger_wire' table")
        if pos and self.droppers is None:
            raise ConfigError(f"{ctx}: droppers are listed but there is no 'droppers' table")
        if not pos and self.messenger_wire is not None:  # the wires would hang apart
            key = "span_dropper_positions_m" if self.span_dropper_positions_m is not None \
                else "dropper_pattern_m" if self.dropper_pattern_m is not None \
                else "dropper_positions_m"
            raise ConfigError(
                f"{ctx}: key '{prefix}{key}' lists no dropper, but the line has a "
                f"'{prefix}messenger_wire': expected the droppers' positions [m] from each span's "
                "first support (e.g. dropper_positions_m = [5.0, 15.0, 25.0]); a contact wire "
                "without droppers hangs from nothing between the supports")
        if self.n_spans > 1 and self.supports is None:
            raise ConfigError(f"{ctx}: {self.n_spans} spans need a 'supports' table "
                              "(registration arm and bracket stiffness)")
        if self.stitch_wire is not None:
            self._check_stitch(ctx, prefix)

    def _check_stitch(self, ctx: str, prefix: str) -> None:
        """Each clamp lies inside the span beside its support, beyond the stitch droppers and
        short of the next ones."""
        sw = self.stitch_wire
        key = f"{prefix}stitch_wire.length_m"
        if self.messenger_wire is None:
            raise ConfigError(f"{ctx}: a '{prefix}stitch_wire' needs a 'messenger_wire' to hang from")
        half = 0.5 * sw.length_m
        lengths = self.span_lengths(self._cycle())
        layouts = self.layouts(self._cycle())
        for s in range(min(self._cycle() + 1, self.n_spans)):
            if s == 0:
                continue  # no stitch wire at the first anchor
            before, after = layouts[(s - 1) % len(layouts)], layouts[s % len(layouts)]
            span_b, span_a = lengths[(s - 1) % len(lengths)], lengths[s % len(lengths)]
            k = sw.droppers_per_side
            if len(before) < k or len(after) < k:
                raise _fail(ctx, f"{prefix}stitch_wire.droppers_per_side", k,
                            f"at most the droppers of the spans beside support {s} "
                            f"({min(len(before), len(after))})")
            inner = max(span_b - before[-k], after[k - 1])  # the stitch droppers' reach
            outer = min(span_b - before[-k - 1] if len(before) > k else span_b,
                        after[k] if len(after) > k else span_a)
            if not inner < half < outer:
                raise _fail(ctx, key, sw.length_m,
                            f"clamps beyond the stitch droppers and short of the next droppers "
                            f"at support {s}: a length between {2 * inner:g} and {2 * outer:g}",
                            "m")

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

    @property
    def n_droppers(self) -> int:
        return int(self._per_cycle([len(layout) for layout in self.layouts(self._cycle())]))


#: below this contact-wire wave speed a line's tension or density is likely in the wrong unit
#: (catenaries in service: 250-600 km/h)
LOWEST_WAVE_SPEED_KM_H = 150.0
#: a span shorter than this is likely in km (m)
SPAN_LOWEST_M = 5.0
#: (key, lowest, highest, what is typical, the likely slip) of values a line file should hold
TYPICAL = (
    ("contact_wire.tension_N", 1000.0, 60000.0, "contact wires run at 7-35 kN", ("kN", None)),
    ("messenger_wire.tension_N", 1000.0, 60000.0, "messenger wires run at 7-25 kN", ("kN", None)),
    ("stitch_wire.tension_N", 300.0, 10000.0, "stitch wires run at 1.5-4 kN", ("kN", None)),
    ("contact_wire.linear_density_kg_m", 0.1, 5.0, "contact wires weigh 0.6-1.4 kg/m", "g/m"),
    ("messenger_wire.linear_density_kg_m", 0.1, 5.0, "messenger wires weigh 0.3-1.1 kg/m", "g/m"),
    ("stitch_wire.linear_density_kg_m", 0.05, 5.0, "stitch wires weigh 0.2-0.5 kg/m", "g/m"),
    ("system_height_m", 0.1, 5.0, "system heights are 0.3-2 m", "mm"),
    ("span_length_m", SPAN_LOWEST_M, 200.0, "spans are 20-80 m", ("km", "feet")),
    # (each of these ran in silence, or failed in the statics with a fix that did not name it:
    # a newcomer's trial; 0 is a value of its own for the stiffnesses and masses, not a slip)
    ("contact_wire.bending_stiffness_N_m2", 10.0, 2000.0, "contact wires have EI = 100-250 "
     "N m^2 (EN 50318: 195)", ("kN m^2", None)),
    ("messenger_wire.bending_stiffness_N_m2", 0.0, 2000.0, "messenger wires have EI = 0-200 "
     "N m^2", ("kN m^2", None)),
    ("droppers.stiffness_N_m", 5000.0, 5.0e6, "droppers are 50-500 kN/m in tension (EN 50318: "
     "100 kN/m)", ("kN/m", None)),
    ("droppers.mass_kg", 0.0, 5.0, "droppers weigh 0.1-1 kg with their clamps", ("kg", "g")),
    ("droppers.contact_wire_clamp_mass_kg", 0.0, 5.0, "dropper clamps weigh 0.1-0.5 kg",
     ("kg", "g")),
    ("droppers.messenger_wire_clamp_mass_kg", 0.0, 5.0, "dropper clamps weigh 0.1-0.5 kg",
     ("kg", "g")),
    ("supports.registration_arm_stiffness_N_m", 10.0, 1.0e5, "steady arms are 100-500 N/m "
     "stiff vertically (EN 50318's reconstruction: 300 N/m)", ("kN/m", None)),
    ("supports.registration_arm_mass_kg", 0.0, 30.0, "steady arms weigh 0.5-3 kg",
     ("kg", "g")),
    ("supports.bracket_stiffness_N_m", 5000.0, 1.0e8, "messenger-wire brackets are 50 kN/m to "
     "2 MN/m stiff", ("kN/m", None)),
)  #: (a slip's unit, or the ones below and above the range: 400 m 'in mm or feet?' read oddly;
#: None: no unit to guess, the value is said to be far out of range)


def mark_said(line: Line, texts: list[str]) -> None:
    """Note on the line (the object loaded from its file) the warnings its load gave, so that
    the run's own check (``model.plausibility_warnings``) does not repeat them; a line changed
    by an override is a new object and is checked afresh."""
    object.__setattr__(line, "_said", frozenset(texts))


def said(line: Line) -> frozenset[str]:
    """The warnings ``mark_said`` noted on this line object (none for any other)."""
    return getattr(line, "_said", frozenset())


def implausible_values(line: Line) -> list[str]:
    """What in a line looks like a slip of unit (a tension in kN, a height in mm): the key,
    its value, what is typical. Warnings only: an unusual line may be meant."""
    out = []
    for k, sec in enumerate(line.sections):
        where = "line." if len(line.sections) == 1 else f"line.sections[{k}]."
        for key, lo, hi, typical, slip in TYPICAL:
            obj = sec
            for part in key.split(".")[:-1]:
                obj = getattr(obj, part)
            if obj is None:
                continue
            value = getattr(obj, key.split(".")[-1])
            if value is None or value == 0.0 and lo > 0.0 and "stiffness" in key \
                    and "bending" not in key:
                continue  # (left out, or 0: no spring there)
            if not lo <= value <= hi:
                unit = slip if isinstance(slip, str) else slip[value > hi]
                ask = f"is it in {unit}?" if unit else "far out of range: is its unit the key's?"
                out.append(f"key '{where}{key}' = {value:g}: {typical} ({ask})")
    return out


def undamped_wires(line: Line) -> list[str]:
    """The running wires with no damping at all (their 'damping' left out or zero): a run then
    has only HHT-alpha's numerical damping, which nothing else in the output says (a newcomer
    left the tables out and read the results as those of a damped line). Warnings only, one per
    run of sections alike (a repeated section once)."""
    found = []  # (first, last section, the wires)
    for k, sec in enumerate(line.sections):
        names = tuple(n for n in ("contact_wire", "messenger_wire", "stitch_wire")  # (a line
                      if getattr(sec, n) is not None  # may have no messenger wire; a bundled
                      # stitch wire was undamped unsaid: a designer's trial)
                      and getattr(sec, n).damping.rayleigh() == (0.0, 0.0))
        if names and found and found[-1][1] == k - 1 and found[-1][2] == names:
            found[-1] = (found[-1][0], k, names)
        elif names:
            found.append((k, k, names))
    out = []
    for first, last, names in found:
        where = "line." if len(line.sections) == 1 else \
            f"line.sections[{first}]." if first == last else f"line.sections[{first}-{last}]."
        keys = " and ".join(f"'{where}{n}.damping'" for n in names)
        wires = " and ".join(n.split("_")[0] for n in names)
        out.append(f"{keys} left out or zero: the {wires} wire{'s are' if len(names) > 1 else ' is'}"
                   " undamped, only HHT-alpha's numerical damping acts (the bundled lines: modal "
                   "ratio 0.01-0.05, or Rayleigh a = 0.0125 1/s, b = 1e-4 s)")
    return out


@dataclass(frozen=True, kw_only=True)
class Line:
    """A line: tension sections in line order, consecutive ones joined by overlaps. A simple
    catenary is a line of one section.

    Section k + 1 starts ``overlap_spans`` spans before section k ends: those spans (their
    supports are shared) carry both contact wires. The wire leaving service rises from the
    overlap's middle (level there, or over ``overlap_level_m`` about it) to ``overlap_rise_m``
    at its anchor support, still climbing into it; the wire taking over falls in the same way
    from its own anchor to running height at the middle. The raised heights are targets of the
    static solve: the steady arms hold the wire at them and the droppers, shorter there (the
    messenger stays at system height at the brackets), carry the forces that keep the raised
    wire in equilibrium at its tension.
    """

    name: str = param("", "description", "")
    sections: tuple[TensionSection, ...] = param("", "the tension sections, in line order")
    overlap_spans: int = param("", "spans shared by consecutive sections", 3, lo=1)
    overlap_rise_m: float = param("m", "height of the out-of-running contact wire at its anchor "
                                  "support above the running wire", 0.3, lo=0.0)
    overlap_level_m: float = param("m", "length about the overlap's middle over which both "
                                   "contact wires run level at running height; the rise to "
                                   "each anchor starts at its end (e.g. one span: the central "
                                   "span of a 3-span overlap level, the wires rising in the "
                                   "outer spans)", 0.0, lo=0.0,
                                   physics="0: the wires level only at the middle")
    provenance: dict | None = param("", "free-form source notes, copied into the output", None)

    @classmethod
    def of_one_section(cls, section: TensionSection) -> Line:
        """The line of a [line] file that gives one section's keys directly."""
        return cls(name=section.name, sections=(section,), provenance=section.provenance)

    def _entry_note(self, k: int) -> str:
        """' (section 1 of the line: [[line.sections]] entry 0, repeated)' for a section that a
        ``repeat`` made (the file has no sections[1] to edit: a trial)."""
        sec = self.sections[k]
        if sum(s is sec for s in self.sections) < 2:
            return ""
        entry = sum(1 for i in range(1, k + 1) if self.sections[i] is not self.sections[i - 1])
        return f" (section {k} of the line: [[line.sections]] entry {entry}, repeated)"

    def check(self, ctx: str, path: str) -> None:
        prefix = f"{path}." if path else ""
        if len(self.sections) < 1:
            raise _fail(ctx, f"{prefix}sections", [], "at least one section")
        last = len(self.sections) - 1
        for k, sec in enumerate(self.sections):
            if last == 0:
                break
            if 0 < k < last and sec.n_spans < 2 * self.overlap_spans:
                raise _fail(ctx, f"{prefix}sections[{k}].n_spans", sec.n_spans,
                            f"at least 2 x overlap_spans = {2 * self.overlap_spans} spans for "
                            "a section between two overlaps, so that they do not overlap "
                            "each other", note=self._entry_note(k))
            if k in (0, last) and sec.n_spans <= self.overlap_spans:
                raise _fail(ctx, f"{prefix}sections[{k}].n_spans", sec.n_spans,
                            f"at least overlap_spans + 1 = {self.overlap_spans + 1} spans for "
                            "the line's first or last section (one overlap and at least a "
                            "span of its own)", note=self._entry_note(k))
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
            if self.overlap_level_m >= sum(tail):
                raise _fail(ctx, f"{prefix}overlap_level_m", self.overlap_level_m,
                            f"less than the overlap of sections {k} and {k + 1}, "
                            f"{sum(tail):g} m ({self.overlap_spans} spans), so that the wire "
                            "out of running can rise to its anchor", "m")

    def to_table(self) -> dict:
        """The [line] table this line is read from: one section's keys directly, or
        ``sections = [...]`` (so that ``line.droppers.mass_kg`` addresses a simple catenary)."""
        if len(self.sections) == 1:
            return to_dict(self.sections[0])
        return to_dict(self)

    def section_starts(self) -> tuple[float, ...]:
        """Position of every section's first support along the line (m)."""
        out, x = [0.0], 0.0
        for k in range(len(self.sections) - 1):
            starts = self.sections[k].span_starts()
            x += starts[len(starts) - self.overlap_spans]
            out.append(x)
        return tuple(out)

    @property
    def length_m(self) -> float:
        return self.section_starts()[-1] + self.sections[-1].length_m

    @property
    def n_spans(self) -> int:
        return sum(s.n_spans for s in self.sections) - self.overlap_spans * (len(self.sections) - 1)

    @property
    def n_droppers(self) -> int:
        return sum(s.n_droppers for s in self.sections)

    @property
    def last_span_m(self) -> float:
        """Length of the line's last span (m)."""
        return self.sections[-1].span_lengths()[-1]

    @property
    def has_messenger_wire(self) -> bool:
        """Every section has a messenger wire."""
        return all(s.messenger_wire is not None for s in self.sections)

    def slowest_contact_wire(self) -> WireConfig:
        """The contact wire of lowest wave speed (the speed limits are set by it)."""
        return min((s.contact_wire for s in self.sections), key=lambda w: w.wave_speed())

    def slowest_contact_wire_key(self) -> str:
        """The key of that wire in the line file ('line.contact_wire', or of its section)."""
        k = min(range(len(self.sections)), key=lambda k: self.sections[k].contact_wire.wave_speed())
        return "line.contact_wire" if len(self.sections) == 1 else \
            f"line.sections[{k}].contact_wire"
