"""Checks of a resolved case that need no mesh: its length in time steps, the size of the mesh
it asks for, and whether the run's travel covers the analysed stretch.

They run on load (``config.check_case``), so a case that cannot run, or would exhaust the
memory, is refused with the estimate before any long work starts.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

from .config import Case, ConfigError, _fail
from .mesh import DOFS_PER_STATION

#: memory a run needs per DOF: the model's sparse matrices and statics (about 0.8 kB measured
#: on build_model) plus the fast stepper's band factors, columns and state (about 3 kB in all
#: measured on the 10 km line)
BYTES_PER_DOF = 4096


def run_steps(case: Case) -> int:
    """Time steps of the run: its duration, or until the leading pantograph reaches the end
    position (a run to an end position never passes it)."""
    run, line = case.run, case.line
    dt = run.solver.time_step_s
    lead = run.all_trains()[0]
    if run.duration_s is not None:
        return int(round(run.duration_s / dt))
    if lead.speed_km_h <= 0:
        raise ConfigError(f"{case.source}: key 'duration_s' is required when the (first) train's "
                          "speed_km_h is 0")
    end = run.end_position_m
    start = lead.start_position_m
    if start >= line.length_m:  # (asked for an end position first, which could not help)
        key = "trains[0]" if run.trains else "train"
        raise ConfigError(f"{case.source}: key '{key}.start_position_m' = {start:g}: expected a "
                          f"position on the line, before its end at {line.length_m:g} m [m]")
    default = end is None
    if default:
        end = line.length_m - line.last_span_m if line.n_spans > 1 else line.length_m
    duration = (end - start) / (lead.speed_km_h / 3.6)
    if duration <= 0:
        why = (f" (the default: the line's end at {line.length_m:g} m less its last span)"
               if default else "")
        raise ConfigError(f"{case.source}: the leading pantograph starts at {start:g} m, at or "
                          f"beyond the end position {end:g} m{why}; set 'end_position_m' (up "
                          f"to {line.length_m:g} m) or 'duration_s'")
    return int(math.floor(duration / dt + 1e-9))


def _span_stations(length: float, layout: tuple[float, ...], h: float) -> int:
    """Stations of one span without its last support (as ``mesh.build_stations`` places them)."""
    points = (0.0, *layout, length)
    return sum(max(1, math.ceil((b - a) / h - 1e-9)) for a, b in zip(points, points[1:],
                                                                       strict=False))


def mesh_size(case: Case) -> int:
    """Stations of the mesh, counted on one cycle of each section's span and dropper patterns
    (so that a line of millions of spans is measured at once)."""
    h = case.run.solver.element_length_m
    counted: dict[int, int] = {}  # a repeated section is one object: counted once
    total = 0
    for sec in case.line.sections:
        if id(sec) not in counted:
            cycle = sec._cycle()
            per_span = [_span_stations(length, layout, h)
                        for length, layout in zip(sec.span_lengths(cycle), sec.layouts(cycle),
                                                  strict=True)]
            counted[id(sec)] = int(sec._per_cycle(per_span)) + 1
        total += counted[id(sec)]
    return total


def available_memory() -> int:
    """Bytes of memory available to a new allocation (MemAvailable), or the physical memory."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def sample_width(case: Case) -> int:
    """Values in one output sample (as ``recording.sample_columns`` counts them, from the
    configuration)."""
    out = case.run.output
    p = max(1, len(case.pantographs))
    recorded = case.line.n_droppers if out.all_droppers else len(out.droppers)
    return (3 + 10 * p + case.line.n_spans + 3 * len(out.points) + 2 * recorded
            + len(out.strain_points_m))


def memory_parts(case: Case, stations: int, n_steps: int) -> dict[str, int]:
    """Bytes a run needs: the mesh, the kernel's launch buffers (a sample row and the contact
    forces of every step of a launch, copied out twice) and every step's contact force, which
    the statistics keep in memory."""
    run = case.run
    p = max(1, len(case.pantographs))
    width = sample_width(case)
    return {"mesh": DOFS_PER_STATION * stations * BYTES_PER_DOF,
            "launch buffers (solver.steps_per_launch)":
                3 * 8 * (run.solver.steps_per_launch + 1) * (width + p),
            "contact-force history (duration)": 2 * 8 * (n_steps + 1) * p}


def output_bytes(case: Case) -> int:
    """Size of the result file: the samples and every step's contact force and time."""
    run, out = case.run, case.run.output
    n_steps = run_steps(case)
    p = max(1, len(case.pantographs))
    fastest = max((tr.speed_km_h / 3.6 for tr in run.all_trains()), default=0.0)
    dt = run.solver.time_step_s
    every = 1 if out.every_step or fastest == 0 else max(1, round(out.sample_spacing_m
                                                                  / (fastest * dt)))
    width = sample_width(case)
    return 8 * (n_steps + 1) * (p + 1) + 8 * (n_steps // every + 1) * width


def disk_warning(case: Case, output: str | Path) -> str:
    """A warning if the result file would not fit on the output's file system, or ''."""
    need = output_bytes(case)
    folder = Path(output).resolve().parent
    while not folder.exists():
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if need <= free:
        return ""
    return (f"{output}: the result file will need about {need / 2**30:.3g} GiB and {folder} has "
            f"{free / 2**30:.3g} GiB free: the run will stop when the disk is full (it can then "
            "be resumed); raise output.sample_spacing_m or free space")


def check_size(case: Case, ctx: str, memory: int | None = None) -> None:
    """Refuse a run whose estimated memory exceeds what the machine has available."""
    stations = mesh_size(case)
    n_steps = run_steps(case)
    parts = memory_parts(case, stations, n_steps)
    need = sum(parts.values())
    memory = available_memory() if memory is None else memory
    if need > memory:
        gib = ", ".join(f"{name} {b / 2**30:.3g}" for name, b in parts.items())
        raise ConfigError(
            f"{ctx}: the run would need about {need / 2**30:.3g} GiB ({gib}) and "
            f"{memory / 2**30:.3g} GiB are available; the mesh would have {stations:.3g} "
            f"stations ({DOFS_PER_STATION * stations:.3g} DOFs: {case.line.n_spans} spans, elements "
            f"of at most {case.run.solver.element_length_m:g} m), the run {n_steps:.3g} steps: "
            "shorten the line or the run, lengthen 'solver.element_length_m' or lower "
            "'solver.steps_per_launch'")


def check_travel(case: Case, ctx: str) -> None:
    """Every pantograph stays on the line, and the analysed stretch is ordered, on the line and
    passed by every pantograph during the run (else its statistics cannot be computed)."""
    run, line = case.run, case.line
    length = line.length_m
    dt = run.solver.time_step_s
    n_steps = run_steps(case)
    travels = []
    for i, (t, pl) in enumerate(run.placements()):
        tr = run.all_trains()[t]
        x0, speed = tr.start_position_m - pl.offset_m, tr.speed_km_h / 3.6
        x_end = x0 + speed * n_steps * dt
        if x_end > length + 1e-9:
            raise ConfigError(f"{ctx}: pantograph {i} would leave the line (x = {x_end:.1f} m > "
                              f"{length} m) before the run ends; shorten 'duration_s' or "
                              "'end_position_m'")
        travels.append((x0, x_end))
    s0, s1 = analysed_stretch(case, n_steps)
    an = run.analysis
    keys = [key for key, x in (("analysis.stretch_start_m", an.stretch_start_m),
                               ("analysis.stretch_end_m", an.stretch_end_m)) if x is not None]
    if not keys:
        return  # the default section: range_warnings says if the run does not cover it
    for key, x in zip(("analysis.stretch_start_m", "analysis.stretch_end_m"), (s0, s1),
                      strict=True):
        if key in keys and not 0.0 <= x <= length:
            raise _fail(ctx, key, x, f"a position on the line [0, {length}]", "m")
    if not s0 < s1:
        defaults = "" if len(keys) == 2 else " (the other end is its default)"
        raise ConfigError(f"{ctx}: analysed stretch {s0:g}-{s1:g} m{defaults}: expected "
                          "analysis.stretch_start_m < analysis.stretch_end_m [m]")
    for i, (x0, x1) in enumerate(travels):
        if x1 < s0 or x0 > s1:
            raise ConfigError(
                f"{ctx}: analysed stretch {s0:g}-{s1:g} m ({' and '.join(keys)}): pantograph {i} "
                f"travels only {x0:g}-{x1:g} m during the run and never reaches it; expected a "
                "stretch every pantograph passes [m] (or a longer 'duration_s' / "
                "'end_position_m')")


#: spans between the leading pantograph's start and a long line's default analysed stretch: the
#: start transient (a pantograph set moving at full speed under a wire at rest) is over after
#: one (measured: the first span's largest force 228 N against 166-181 N further on, the support
#: one span on 64.4 mm against 49-55 mm, those after two spans as the rest)
RUN_IN_SPANS = 2


def span_at(line, x: float) -> float:
    """The length of the span that ``x`` (m along the line) lies in, of the last tension
    section that begins at or before it (the first span before the line, the last after)."""
    starts = line.section_starts()
    k = max([i for i, x0 in enumerate(starts) if x0 <= x] or [0])
    sec = line.sections[k]
    spans = sec.span_lengths()
    at = [i for i, s0 in enumerate(sec.span_starts()) if s0 <= x - starts[k]]
    return float(spans[at[-1] if at else 0])


def default_stretch(n_spans: int, span: float) -> tuple[float, float]:
    """The two central spans (EN 50318 practice for the 10-span model), or the whole line."""
    if n_spans < 4:
        return 0.0, n_spans * span
    s = (n_spans - 1) // 2
    return s * span, (s + 2) * span


def analysed_stretch(case: Case, n_steps: int) -> tuple[float, float]:
    """The stretch the statistics cover: the keys given, else the two central spans of one
    tension section, or from two spans after the start to the end of the run on a long line."""
    run, line = case.run, case.line
    if len(line.sections) == 1:
        s0, s1 = default_stretch(line.n_spans, line.sections[0].span_length_m)
    else:
        lead = run.all_trains()[0]
        s0 = lead.start_position_m + RUN_IN_SPANS * span_at(line, lead.start_position_m)
        s1 = lead.start_position_m + lead.speed_km_h / 3.6 * n_steps * run.solver.time_step_s
    an = run.analysis
    return (s0 if an.stretch_start_m is None else an.stretch_start_m,
            s1 if an.stretch_end_m is None else an.stretch_end_m)


def check(case: Case, ctx: str) -> None:
    """All the checks above, the size first (it guards the others' cost)."""
    check_size(case, ctx)
    check_travel(case, ctx)
