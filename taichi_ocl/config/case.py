"""A resolved case (run, line, pantographs) and the checks that need them together."""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path

from .line import LOWEST_WAVE_SPEED_KM_H, Line
from .pantograph import PantographConfig
from .run import RunConfig
from .schema import ConfigError, _fail, to_dict

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class Case:
    """A fully resolved case: the run plus the line and pantographs it names.

    ``run`` (``RunConfig``: the run file's tables, ``run.train``, ``run.solver``,
    ``run.irregularity``...), ``line`` (``Line``: its tension sections, ``line.sections[0]``
    the first's wires, droppers and supports), ``pantographs`` (one ``PantographConfig`` per
    placement, in train order, a placement's static force applied), ``source`` (the run file,
    and a variant's changes in brackets). Frozen: ``with_values(case, {"train.speed_km_h":
    300})`` makes a changed one; ``taichi-ocl config-doc`` lists every key."""

    run: RunConfig
    line: Line
    pantographs: tuple[PantographConfig, ...]
    source: str = ""

    def to_dict(self) -> dict:
        """The case as plain tables (``run``, ``line``, ``pantographs``, ``source``): what a
        result file records, and what ``build_case`` builds a case from again."""
        return {"run": to_dict(self.run), "line": self.line.to_table(),
                "pantographs": to_dict(self.pantographs), "source": self.source}

    def __repr__(self) -> str:
        speeds = "/".join(f"{t.speed_km_h:g}" for t in self.run.all_trains())
        line = self.line.name or "line"
        changed = ""  # a variant's changes (with_values, load_case's overrides) are shown,
        if self.run.name and self.source.endswith("]") and " [" in self.source:  # all of them
            changed = self.source[self.source.find(" ["):]  # (the last alone: a trial)
            if len(changed) > REPR_CHANGES:
                changed = changed[:REPR_CHANGES - 4] + "...]"
        irr = self.run.irregularity
        drawn = ""  # (a seed variant read as the drawn line: a trial)
        if irr.any:
            drawn = "; irregularity" + (f" seed {irr.seed}" if irr.stochastic else " (measured)")
        return (f"Case({self.run.name + changed if self.run.name else self.source!r}: {line}, "
                f"{self.line.n_spans} spans, {self.line.length_m:g} m; "
                f"{len(self.pantographs)} pantograph(s) at {speeds} km/h{drawn})")


#: characters of a variant's changes a case's repr shows
REPR_CHANGES = 120


def assemble_case(run: RunConfig, line: Line, pantos: list[PantographConfig],
                  source: str, stored: bool = False, check: bool = True) -> Case:
    """Apply per-placement overrides and the checks that need run and line together
    (``stored``: a case a result file recorded, not refused by checks newer than the file;
    ``check`` False: none yet, as the line or pantographs are still to be changed)."""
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
    if check:
        check_case(case, source, stored)
        case = _profile_hashed(case, source)
    return case


def _profile_hashed(case: Case, source: str) -> Case:
    """The case with its measured profile's SHA-256 (``irregularity.measured_sha256``); one it
    records that the file no longer has is warned of. A profile corrected in its file gave the
    same configuration, so a sweep kept the result of the old one, and a rerun from the
    result's configuration differed without a word (a trial)."""
    irr = case.run.irregularity
    if irr.measured_csv is None:
        return case
    import hashlib

    try:
        digest = hashlib.sha256(Path(irr.measured_csv).read_bytes()).hexdigest()
    except OSError:
        return case  # (a stored case whose profile is gone: its samples are in the file)
    if irr.measured_sha256 == digest:
        return case
    if irr.measured_sha256 is not None:
        log.warning("%s: key 'irregularity.measured_csv' = '%s' has changed since this "
                    "configuration was recorded (its SHA-256 was %s..., it is %s...): a run of it "
                    "now differs from the recorded one", source, irr.measured_csv,
                    irr.measured_sha256[:12], digest[:12])
        return case
    return dataclasses.replace(case, run=dataclasses.replace(
        case.run, irregularity=dataclasses.replace(irr, measured_sha256=digest)))


def check_case(case: Case, ctx: str, stored: bool = False) -> None:
    """Checks that need the run and the line together (the mesh size first: it guards the
    cost of the others)."""
    from .. import preflight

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
        if ld.target == "messenger" and not line.has_messenger_wire:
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
    _check_trains_keep_apart(case, ctx)
    if run.irregularity.measured_csv is not None:  # read now: a bad file stops the load
        from ..irregularity import read_measured

        try:
            xs, ys = read_measured(run.irregularity.measured_csv)
        except ConfigError as exc:
            raise ConfigError(f"{ctx}: {exc}") from None
        _profile_on_line(run.irregularity, xs, length, ctx)
        height = min(sec.system_height_m for sec in case.line.sections)
        k = int(abs(ys).argmax())
        if abs(ys[k]) >= height:  # (8 m in mm under deviation_m ran: 100 % contact loss)
            # (upward it would pass the messenger wire; downward that was said too, of a wire
            # that would hang below its drawing: a researcher's trial)
            where = "where the contact wire would pass the messenger wire" if ys[k] > 0 else \
                "the contact wire at least as far below its drawn height as the messenger wire is above it"
            raise ConfigError(
                f"{ctx}: key 'irregularity.measured_csv' = '{run.irregularity.measured_csv}': "
                f"a height deviation of {ys[k]:g} m (at {xs[k]:g} m) reaches the system height "
                f"{height:g} m, {where}; expected deviations well below it (are they in mm? "
                "name the column deviation_mm)")
    nyquist = 0.5 / run.solver.time_step_s
    if run.analysis.filter_cutoff_Hz >= nyquist:
        raise _fail(ctx, "analysis.filter_cutoff_Hz", run.analysis.filter_cutoff_Hz,
                    f"a frequency below the Nyquist frequency 1/(2 solver.time_step_s) = "
                    f"{nyquist:g} (else the force is not filtered at all)", "Hz")
    wire = case.line.slowest_contact_wire()
    c_wave = wire.wave_speed()
    for t, tr in enumerate(run.all_trains()):
        # supercritical: not a catenary's case (a file written before this check still opens)
        if not stored and tr.speed_km_h / 3.6 > c_wave * (1.0 + 1e-9):
            key = case.line.slowest_contact_wire_key()
            if c_wave * 3.6 < LOWEST_WAVE_SPEED_KM_H:  # a slip of unit: named first (the
                # speed was, which was right: a trial)
                raise _wave_speed_slip(ctx, key, wire, c_wave, tr.speed_km_h)
            raise _fail(ctx, f"trains[{t}].speed_km_h" if run.trains else "train.speed_km_h",
                        tr.speed_km_h, f"a speed below the contact-wire wave speed sqrt(T/rho) = "
                        f"{c_wave * 3.6:.1f} km/h (the critical speed, at which the contact force "
                        "grows without bound; EN 50119 asks for at most 70 % of it), which the "
                        f"line's '{key}.tension_N' = {wire.tension_N:g} N and "
                        f"'{key}.linear_density_kg_m' = {wire.linear_density_kg_m:g} kg/m "
                        "give")
    preflight.check_travel(case, ctx)


def _wave_speed_slip(ctx: str, key: str, wire, c_wave: float, speed_km_h: float) -> ConfigError:
    """The refusal of a contact wire whose wave speed no line has, led by its likelier slip of
    unit: a tension in kN (below 1 kN) or else a density in g/m."""
    tension, density = f"{key}.tension_N", f"{key}.linear_density_kg_m"
    if wire.tension_N < 1000.0 or wire.linear_density_kg_m <= 5.0:
        first, value, unit, slip, other = tension, wire.tension_N, "N", "kN", \
            f"'{density}' = {wire.linear_density_kg_m:g} kg/m"
    else:
        first, value, unit, slip, other = density, wire.linear_density_kg_m, "kg/m", "g/m", \
            f"'{tension}' = {wire.tension_N:g} N"
    return ConfigError(
        f"{ctx}: key '{first}' = {value:g}: is it in {slip}? (asked for in {unit}) With it and "
        f"{other} the contact wire's wave speed sqrt(T/rho) is {c_wave * 3.6:.1f} km/h, below "
        f"the train's {speed_km_h:g} km/h (the critical speed, at which the contact force grows "
        "without bound; EN 50119 asks for at most 70 % of it); contact wires run at 7-35 kN "
        "and weigh 0.6-1.4 kg/m")


def _check_trains_keep_apart(case: Case, ctx: str) -> None:
    """Trains on one line keep their order: a faster train starting behind a slower one would
    run through it (it ran, exit 0, both pantographs at one place: a newcomer's trial)."""
    from ..preflight import run_steps

    run = case.run
    trains = run.all_trains()
    if len(trains) < 2:
        return
    duration = run_steps(case) * run.solver.time_step_s
    for a in range(len(trains)):
        for b in range(a + 1, len(trains)):
            ta, tb = trains[a], trains[b]
            head = {k: t.start_position_m for k, t in ((a, ta), (b, tb))}
            length = {k: max((pl.offset_m for pl in t.pantographs), default=0.0)
                      for k, t in ((a, ta), (b, tb))}
            speed = {a: ta.speed_km_h / 3.6, b: tb.speed_km_h / 3.6}
            front, rear = (a, b) if head[a] >= head[b] else (b, a)
            gap = head[front] - length[front] - head[rear]  # the front's last to the rear's first
            closing = speed[rear] - speed[front]
            meet = 0.0 if gap <= 0.0 else gap / closing if closing > 0.0 else None
            if meet is not None and meet <= duration:
                x = head[rear] + speed[rear] * meet
                where = "overlap at the start" if meet == 0.0 else \
                    f"meet at {meet:.2f} s, x = {x:.1f} m"
                raise ConfigError(
                    f"{ctx}: trains[{rear}] ({trains[rear].speed_km_h:g} km/h, from "
                    f"{head[rear]:g} m) and trains[{front}] ({trains[front].speed_km_h:g} km/h, "
                    f"from {head[front]:g} m" + (f", {length[front]:g} m long" if length[front]
                                                 else "") + f") {where}: trains on one "
                    "line cannot pass each other; expected them to keep apart during the run "
                    "(another 'start_position_m' or speed, or a shorter 'duration_s')")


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


def _profile_on_line(irr, xs, length: float, ctx: str) -> None:
    """A measured profile that misses the line altogether is refused: it changes nothing,
    and a profile by the line's chainage (12 345-12 945 m on a line of 600 m) ran as the
    drawing under the profile's name, with a warning only (a trial)."""
    x0, x1 = float(xs[0]) + irr.measured_shift_m, float(xs[-1]) + irr.measured_shift_m
    if x1 > 0.0 and x0 < length:
        return
    moved = f" (moved by irregularity.measured_shift_m = {irr.measured_shift_m:g})" \
        if irr.measured_shift_m else ""
    raise ConfigError(
        f"{ctx}: key 'irregularity.measured_csv' = '{irr.measured_csv}': the profile covers "
        f"{x0:g}-{x1:g} m{moved}, the line 0-{length:g} m: it misses the line and would change "
        "nothing; expected positions on the line (from 0 at its start). A profile by the line's "
        "chainage is moved onto them with irregularity.measured_shift_m = D (D m added to its "
        f"positions: {-float(xs[0]):g} puts its first row at the line's start)")
