"""A measured contact force beside a simulated one (EN 50317): ``taichi-ocl measured MEAS.csv``.

A measured contact-force series by position (the CSV format is in docs/output.md) is filtered
as a run's force is (0 to the cut-off, zero phase: ``filters.lowpass``) and given the same
statistics (``analysis.contact_statistics``) over the analysed stretch. With a result file
(``against``) the run's cut-off, supply and analysed stretch apply, and the measured and
simulated forces, their spectra and their statistics are put side by side in
``<stem>_measured.png`` and ``<stem>_measured.csv``.

The filter works on a sampling frequency: the position spacing is turned into time with the
speed (``speed``, else the file's ``speed_km_h`` column or comment, else its ``time_s``
column, else the run's speed). A series that is not uniformly spaced is first resampled
(linearly) onto a uniform position grid.
"""

from __future__ import annotations

import csv
import dataclasses
import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .analysis import ContactStatistics, contact_statistics
from .columns import NAMED, known_column, named_quantity, separator
from .compare import QUANTITIES, format_table
from .config import InputError
from .kinds import Supply

log = logging.getLogger(__name__)

REQUIRED = ("position_m", "contact_force_N")
LOWEST_MEAN_FORCE_N = 10.0  #: a measured mean below this is likely in kN (warned)
OPTIONAL = ("time_s", "uplift_m", "uplift_mm", "speed_km_h")
#: comment keys that are read (``# key = value``); others are kept as text
METADATA_KEYS = {"speed_km_h": "km/h", "sampling_m": "m"}
#: the zero-phase filter pads 15 samples at each end (4th order, odd extension)
MIN_SAMPLES = 16
UNIFORM_TOLERANCE = 1e-3  #: largest spacing deviation, relative, still taken as uniform
SPEED_SPREAD = 0.02  #: relative spread of a speed column beyond which a warning is given
DEFAULT_CUTOFF_HZ = 20.0
GAP = 3.0  #: spacings: a longer gap between samples is warned of when resampling

_META = re.compile(r"^#\s*([A-Za-z_]\w*)\s*[:=]\s*(.*?)\s*$")


@dataclass(frozen=True)
class MeasuredSeries:
    """A measured series as read, sorted by position (every array one value per row)."""

    source: Path
    position_m: np.ndarray
    contact_force_N: np.ndarray
    line: np.ndarray  #: the file's line number of every sample (for messages)
    uplift_m: np.ndarray | None = None
    time_s: np.ndarray | None = None
    speed_km_h: np.ndarray | None = None
    metadata: dict[str, str] = field(default_factory=dict)
    reordered: bool = False  #: the rows were not in order of position
    read_notes: tuple[str, ...] = ()  #: how the file was read (separator, columns with units)


@dataclass(frozen=True)
class Uniform:
    """A series on a uniform position grid."""

    position_m: np.ndarray
    contact_force_N: np.ndarray
    uplift_m: np.ndarray | None
    spacing_m: float
    resampled: bool


@dataclass(frozen=True)
class MeasuredComparison:
    """What ``compare_measured`` found and wrote."""

    measured: ContactStatistics
    simulated: ContactStatistics | None  #: the run's pantograph over the same stretch
    stretch: tuple[float, float]  #: m, where both statistics are taken
    cutoff_Hz: float
    speed_km_h: float  #: the measured series' speed
    speed_source: str
    sampling_Hz: float  #: speed / spacing: the rate the filter is designed for
    spacing_m: float
    #: largest uplift of the contact point in the stretch (mm): measured, simulated (or None);
    #: None without an uplift column
    max_uplift_mm: tuple[float, float | None] | None
    table: str  #: the statistics side by side, as printed
    notes: tuple[str, ...] = ()  #: what was done to the series (sorted, resampled, ...)
    warnings: tuple[str, ...] = ()  #: also logged
    paths: tuple[Path, ...] = ()

    def report(self) -> str:
        """The text ``taichi-ocl measured`` prints (the warnings were logged)."""
        lo, hi = self.stretch
        head = (f"Contact force over {lo:g}-{hi:g} m (0-{self.cutoff_Hz:g} Hz, zero phase), "
                f"measured at {self.speed_km_h:g} km/h ({self.speed_source}), "
                f"every {self.spacing_m:g} m = {self.sampling_Hz:.1f} Hz:")
        return "\n".join([*self.notes, head, self.table])


# ---- reading ---------------------------------------------------------------------------------


def _text(path: Path) -> str:
    if path.is_dir():
        raise InputError(f"{path}: is a directory; expected a measured series (CSV)")
    if not path.exists():
        raise InputError(f"{path}: file not found; expected a measured series (CSV)")
    try:
        # (utf-8-sig: a spreadsheet's "CSV UTF-8" starts with a byte-order mark, which made
        # the first column '\ufeffPosition [m]', unknown: a verification engineer's trial)
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        hdf5 = path.read_bytes()[:8] == b"\x89HDF\r\n\x1a\n"  # (a result given as the series:
        # "byte 0" read as a value, and --against went unsaid, a newcomer's trial)
        raise InputError(f"{path}: not UTF-8 text (at offset {exc.start}); expected a measured "
                         "series (CSV)" + ("; it is an HDF5 file, a result perhaps: give it as "
                                           "--against RUN.h5" if hdf5 else "")) from None


def _metadata(path: Path, number: int, line: str, into: dict[str, str]) -> None:
    """``# key = value`` (or ``key: value``) comments; other comments are ignored."""
    match = _META.match(line)
    if match:
        key, value = match.groups()
        if key in METADATA_KEYS:
            unit = METADATA_KEYS[key]  # ('250 km/h' was refused: a pantograph maker's trial)
            if value.lower().endswith(unit.lower()):
                value = value[: -len(unit)].strip()
            if "," in value and "." not in value:  # (a decimal comma, as the file's cells)
                value = value.replace(",", ".")
            _positive(f"{path}, line {number}, comment '{key}'", value, unit)
        into[key] = value


def _positive(where: str, text: str, unit: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise InputError(f"{where}: {text!r}; expected a number > 0 ({unit})")
    return value


#: what a column's name may call each quantity (lower case, words joined by one space), and the
#: units it may be given in, with their factor to the column's own unit
QUANTITY_NAMES = {
    "position_m": ("position", "distance", "chainage", "location", "pos", "x"),
    "contact_force_N": ("contact force", "contact_force", "force", "fc", "f"),
    "time_s": ("time", "t"),
    "uplift_m": ("uplift", "contact wire uplift", "wire uplift"),
    "speed_km_h": ("speed", "velocity", "v"),
}
UNIT_FACTORS = {
    "position_m": {"m": 1.0, "km": 1000.0, "mm": 1e-3},
    "contact_force_N": {"n": 1.0, "kn": 1000.0},
    "time_s": {"s": 1.0, "ms": 1e-3},
    "uplift_m": {"m": 1.0, "mm": 1e-3, "cm": 1e-2},
    "speed_km_h": {"km/h": 1.0, "kmh": 1.0, "km_h": 1.0, "m/s": 3.6, "m_s": 3.6},
}


def _known_column(name: str) -> tuple[str, float] | None:
    """(column, factor to its unit) of a header cell that names a quantity and its unit
    ('Position [km]', 'Force (kN)', 'time / s', 'position_km'), or None. A test department's
    export named them so, and was refused (a pantograph maker's trial)."""
    if name in REQUIRED + OPTIONAL:
        return None
    return known_column(name, QUANTITY_NAMES, UNIT_FACTORS)


def _number_like(cell: str) -> bool:
    """A cell that reads as a number, with a decimal point or a decimal comma."""
    try:
        float(cell.replace(",", "."))
    except ValueError:
        return False
    return True


def _unknown_units(names: list[str]) -> str:
    """'; the unit of 'Position [ft]' is not known for position_m (known: m, km, mm)': a
    quantity named with a unit not read (it was 'no column', a trial)."""
    out = []
    for name in names:
        match = NAMED.match(name)
        if match and (match["u"] or match["s"]):
            column, unit = named_quantity(match["q"], match["u"] or match["s"], QUANTITY_NAMES)
            if column and unit not in UNIT_FACTORS[column]:
                out.append(f"; the unit of {name!r} is not known for {column} (known: "
                           f"{', '.join(UNIT_FACTORS[column])})")
    return "".join(out)


def _pantograph_prefix(path: Path, number: int, names: list[str]) -> list[str]:
    """The names without a 'p0 ' prefix, as ``taichi-ocl export`` writes one pantograph's
    columns ('p0 position [m]': the tool's own export was refused, a trial); columns of
    several pantographs are refused."""
    found = {m[1] for n in names if (m := re.match(r"^p(\d+) ", n))}
    if len(found) > 1:
        raise InputError(f"{path}, line {number}: columns of pantographs "
                         f"{', '.join('p' + f for f in sorted(found))}; expected one "
                         "pantograph's series (leave the others' columns out)")
    return [re.sub(r"^p\d+ ", "", n) for n in names]


def _header(path: Path, number: int, cells: list[str], warn: bool = True
            ) -> tuple[dict[str, int], dict[str, tuple[str, float]]]:
    """The used columns' indices, and the columns named with their units: {column: (the
    header's name, factor to the column's unit)}."""
    names = _pantograph_prefix(path, number, [c.strip() for c in cells])
    renamed = {}  # header cell -> (column, factor): named with their units
    for i, name in enumerate(names):
        known = _known_column(name)
        if known is not None and known[0] not in names:
            renamed[i] = (name, *known)
    if len({col for _, col, _ in renamed.values()}) < len(renamed):
        raise InputError(f"{path}, line {number}: columns {[n for n, _, _ in renamed.values()]} "
                         "name one quantity twice; expected each quantity once")
    for i, (_, column, _) in renamed.items():
        names[i] = column
    units = {column: (name, factor) for name, column, factor in renamed.values()}
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if name in seen:
            raise InputError(f"{path}, line {number}: column {name!r} appears twice (columns "
                             f"{seen[name] + 1} and {i + 1}); expected each column once")
        seen[name] = i
    missing = [c for c in REQUIRED if c not in seen]
    if missing:
        hint = ""
        written = [c.strip() for c in cells]  # (the header as the file has it, not as read:
        # half of it was shown under the names it was read as, a verification engineer's trial)
        if written and all(_number_like(c) for c in written):
            raise InputError(f"{path}, line {number}: the first line is all numbers "
                             f"({', '.join(written[:4])}{', ...' if len(written) > 4 else ''}): "
                             f"the header row is missing; expected a first line naming the "
                             f"columns, e.g. {', '.join(REQUIRED)} (optional: "
                             f"{', '.join(OPTIONAL)}), or 'Position [m]', 'Force [N]'")
        if any(sep in "".join(names) for sep in ";\t") and len(names) == 1:
            hint = ("; the line is one cell: the file looks separated by ';' or tabs, and "
                    "commas are expected (with a decimal point)")
        elif not any(c in seen for c in REQUIRED + OPTIONAL) and len(names) == 1:
            hint = ("; a title line before the header needs a '#' in front (a comment: "
                    "'# speed_km_h = 250' and '# sampling_m = 0.25' are read, other comments "
                    "kept as text)")
        else:
            hint = _unknown_units(names) or (
                "; a column may also be named with its unit: 'Position [m]' or [km], "
                "'Force [N]' or [kN], 'Time [s]', 'Uplift [mm]', 'Speed [km/h]' or [m/s]")
        raise InputError(f"{path}, line {number}: no column {', '.join(map(repr, missing))} in "
                         f"the header {written}; expected the columns {', '.join(REQUIRED)} "
                         f"(optional: {', '.join(OPTIONAL)}){hint}")
    if "uplift_m" in seen and "uplift_mm" in seen:
        raise InputError(f"{path}, line {number}: both 'uplift_m' and 'uplift_mm'; expected one "
                         "uplift column")
    unused = [n for n in names if n not in REQUIRED + OPTIONAL]
    if unused and warn:
        log.warning("%s, line %d: column(s) %s not used (known: %s)", path, number,
                    ", ".join(map(repr, unused)), ", ".join(REQUIRED + OPTIONAL))
    return {name: i for name, i in seen.items() if name in REQUIRED + OPTIONAL}, units


def _value(path: Path, number: int, column: str, cell: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise InputError(f"{path}, line {number}, column {column}: {cell!r} is not a number; "
                         "expected a finite number") from None
    if not math.isfinite(value):
        raise InputError(f"{path}, line {number}, column {column}: {cell.strip()!r}; expected a "
                         "finite number")
    return value


def _title_line(path: Path, number: int, text: str, exc: InputError) -> None:
    """Raise ``exc``, or, if one of the next lines is a header, that line ``number`` is a title
    line that needs a '#' ('Measurement car XY, run 12' above the header)."""
    later = [(n, ln) for n, ln in enumerate(text.splitlines(), start=1)
             if n > number and ln.strip() and not ln.strip().startswith("#")][:5]
    for n, line in later:
        sep = separator(line)
        cells = [c.replace(",", ".") if sep != "," else c
                 for c in next(csv.reader([line], delimiter=sep))]
        try:
            _header(path, n, cells, warn=False)
        except InputError:
            continue
        raise InputError(f"{path}, line {number}: {text.splitlines()[number - 1].strip()!r} "
                         f"is not a header, and line {n} is one; a title line before the "
                         "header needs a '#' in front (a comment: '# speed_km_h = 250' and "
                         "'# sampling_m = 0.25' are read, other comments kept as text)") from None
    raise exc


def _rows(path: Path, text: str):
    """The header's columns and those named with units (``_header``), the data rows with their
    line numbers, the metadata. Separated by ',' or (as the header is) by ';' or tabs, then
    with a decimal point or comma."""
    header, rows, meta, sep = None, [], {}, ","
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            _metadata(path, number, stripped, meta)
            continue
        if header is None:
            sep = separator(line)
        cells = next(csv.reader([line], delimiter=sep))
        if header is None and sep != ",":
            cells = [c.replace(",", ".") for c in cells]
        if header is None:
            try:
                header = (number, len(cells), _header(path, number, cells))
            except InputError as exc:
                _title_line(path, number, text, exc)
            if sep != ",":
                meta["_separator"] = "tabs" if sep == "\t" else "';'"
            continue
        if len(cells) != header[1]:
            raise InputError(f"{path}, line {number}: {len(cells)} cells ({line.strip()!r}); "
                             f"expected {header[1]}, one per column of the header (line "
                             f"{header[0]})")
        rows.append((number, cells))
    if header is None:
        raise InputError(f"{path}: no header row; expected a line naming the columns "
                         f"{', '.join(REQUIRED)} (optional: {', '.join(OPTIONAL)})")
    if sep != ",":
        rows, commas = _decimal_points(path, rows, header[2][0])
        meta["_decimal"] = "decimal commas" if commas else "decimal points"
    return (*header[2], rows, meta)


def _decimal_points(path: Path, rows: list, columns: dict[str, int]) -> tuple[list, bool]:
    """The used cells of a ';' or tab separated file with a decimal point: its decimal commas
    as points; a file with both marks is refused at its first '.' (1.000 for a thousand was
    read as 1 m, in silence: a trial)."""
    used = list(columns.values())
    commas = any("," in cells[i] for _, cells in rows for i in used)
    if commas:
        for number, cells in rows:
            for name, i in columns.items():
                if "." in cells[i]:
                    raise InputError(f"{path}, line {number}, column {name}: {cells[i]!r} has a "
                                     "'.' in a file of decimal commas; expected no thousands "
                                     "separator (1000,5, not 1.000,5)")
    return [(n, [c.replace(",", ".") for c in cells]) for n, cells in rows], commas


def _check_order(path: Path, x: np.ndarray, lines: np.ndarray, t: np.ndarray | None) -> None:
    """No two samples at one position; with a time column, the position grows with time."""
    same = np.flatnonzero(np.diff(x) == 0.0)
    if len(same):
        i = same[0]
        raise InputError(f"{path}, lines {lines[i]} and {lines[i + 1]}, column position_m: "
                         f"{x[i]:g} m twice; expected one sample per position")
    if t is None:
        return
    same = np.flatnonzero(np.diff(np.sort(t)) == 0.0)
    if len(same):
        at = np.sort(t)[same[0]]
        a, b = sorted(lines[t == at])[:2]
        raise InputError(f"{path}, lines {a} and {b}, column time_s: {at:g} s twice; expected "
                         "one sample per time")
    back = np.flatnonzero(np.diff(t) < 0.0)
    if len(back):
        i = back[0]
        first, second = (i + 1, i)  # in time: the later sample lies behind
        raise InputError(f"{path}, line {lines[second]}, column position_m: {x[second]:g} m at "
                         f"time_s {t[second]:g} lies behind line {lines[first]}'s {x[first]:g} m "
                         f"at {t[first]:g} s: the position decreases with time; expected a run "
                         "towards increasing position_m")


def read_measured(path: str | Path) -> MeasuredSeries:
    """A measured series from its CSV file (docs/output.md), checked and sorted by position;
    InputError naming the file, the line, the column and the value otherwise."""
    path = Path(path)
    columns, units, rows, meta = _rows(path, _text(path))
    notes = []
    if "_separator" in meta:
        notes.append(f"  read as separated by {meta.pop('_separator')}, with "
                     f"{meta.pop('_decimal', 'decimal points')}")  # (it said 'a decimal point
        # or comma', not which: a researcher's trial)
    for column, (name, factor) in units.items():
        notes.append(f"  column {name!r} read as {column}"
                     + ("" if factor == 1.0 else f" (times {factor:g})"))
    rows = _without_missing(path, rows, columns)
    if len(rows) < MIN_SAMPLES:
        raise InputError(f"{path}: {len(rows)} samples; expected at least {MIN_SAMPLES} (the "
                         "zero-phase filter pads 15 samples at each end)")
    values = {name: np.array([_value(path, n, name, cells[i]) for n, cells in rows])
              * units.get(name, ("", 1.0))[1] for name, i in columns.items()}
    lines = np.array([n for n, _ in rows])
    order = np.argsort(values["position_m"], kind="stable")
    values = {name: v[order] for name, v in values.items()}
    lines = lines[order]
    _check_order(path, values["position_m"], lines, values.get("time_s"))
    if "speed_km_h" in values and np.any(values["speed_km_h"] <= 0.0):
        i = int(np.argmax(values["speed_km_h"] <= 0.0))
        raise InputError(f"{path}, line {lines[i]}, column speed_km_h: "
                         f"{values['speed_km_h'][i]:g}; expected a speed > 0 (km/h)")
    uplift = values.get("uplift_m")
    if "uplift_mm" in values:
        uplift = values["uplift_mm"] * 1e-3
    mean = float(np.mean(values["contact_force_N"]))
    if abs(mean) < LOWEST_MEAN_FORCE_N:  # (a column in kN ran on in silence: a newcomer's trial)
        log.warning("%s: column contact_force_N has a mean of %.3g N; pantographs press with "
                    "40-250 N (is it in kN?)", path, mean)
    return MeasuredSeries(path, values["position_m"], values["contact_force_N"], lines, uplift,
                          values.get("time_s"), values.get("speed_km_h"), meta,
                          bool(np.any(order != np.arange(len(order)))), tuple(notes))


def _without_missing(path: Path, rows: list, columns: dict[str, int]) -> list:
    """The rows without an empty or NaN cell in a used column, the others warned of (a test
    department's record with missing samples was refused at the first: a pantograph maker's
    trial); they are resampled across like a gap (``uniform``)."""
    def missing(cell: str) -> bool:
        return cell.strip().lower() in ("", "nan")

    kept, dropped = [], []
    for number, cells in rows:
        empty = [name for name, i in columns.items() if missing(cells[i])]
        (dropped if empty else kept).append((number, empty[0] if empty else None))
    if dropped:
        shown = ", ".join(str(n) for n, _ in dropped[:5]) + (", ..." if len(dropped) > 5 else "")
        names = sorted({name for _, name in dropped})
        log.warning("%s: %d row(s) without a value (empty or NaN) in column(s) %s left out "
                    "(line%s %s); the series is resampled across them", path, len(dropped),
                    ", ".join(names), "s" if len(dropped) > 1 else "", shown)
    keep = {n for n, _ in kept}
    return [(n, cells) for n, cells in rows if n in keep]


# ---- preparing -------------------------------------------------------------------------------


def uniform(series: MeasuredSeries) -> Uniform:
    """The series on a uniform position grid: as it is if its spacing is uniform (to 0.1 %),
    else linearly resampled at its median spacing (the first and last positions kept)."""
    x = series.position_m
    dx = np.diff(x)
    mean = (x[-1] - x[0]) / (len(x) - 1)
    if np.max(np.abs(dx - mean)) <= UNIFORM_TOLERANCE * mean:
        return Uniform(x, series.contact_force_N, series.uplift_m, float(mean), False)
    step = float(np.median(dx))
    n = int(round((x[-1] - x[0]) / step)) + 1
    if n < MIN_SAMPLES:
        raise InputError(f"{series.source}: resampled every {step:g} m, {n} samples; expected at "
                         f"least {MIN_SAMPLES}")
    grid = np.linspace(x[0], x[-1], n)
    uplift = None if series.uplift_m is None else np.interp(grid, x, series.uplift_m)
    return Uniform(grid, np.interp(grid, x, series.contact_force_N), uplift,
                   float(grid[1] - grid[0]), True)


def _option(name: str, value: float | None, unit: str) -> float | None:
    if value is None:
        return None
    if not (math.isfinite(value) and value > 0.0):
        raise InputError(f"{name} {value:g}: expected a number > 0 ({unit})")
    return float(value)


def _file_speeds(series: MeasuredSeries) -> list[tuple[float, str]]:
    """The speeds the file gives (km/h), in the order they are taken."""
    out = []
    if series.speed_km_h is not None:
        out.append((float(series.speed_km_h.mean()), "the mean of the speed_km_h column"))
    if "speed_km_h" in series.metadata:
        out.append((float(series.metadata["speed_km_h"]), "the '# speed_km_h' comment"))
    if series.time_s is not None:
        x, t = series.position_m, series.time_s
        out.append((3.6 * float((x[-1] - x[0]) / (t[-1] - t[0])), "the time_s column"))
    return out


def measured_speed(series: MeasuredSeries, speed: float | None = None,
                   run_speed: float | None = None) -> tuple[float, str, list[str]]:
    """(km/h, where it came from, warnings): ``speed``, the file's speed_km_h column (its mean)
    or comment, the speed its time_s column gives, the run's; InputError if none is known.
    The file's other speeds are checked against the one taken (warned beyond 1 %)."""
    known = [(speed, "--speed")] if speed is not None else []
    known += _file_speeds(series)
    if run_speed is not None:
        known.append((run_speed, "the run's speed"))
    if not known:
        raise InputError(f"{series.source}: the speed is not known; expected a speed_km_h or "
                         "time_s column, a '# speed_km_h = ...' comment, --speed, or --against "
                         "a run")
    value, source = known[0]
    warnings = [f"{series.source}: {where} gives {other:.4g} km/h, {source} {value:.4g} km/h; "
                f"the filter uses {value:.4g} km/h"
                for other, where in known[1:] if where != "the run's speed"
                and abs(other - value) > 0.01 * value]
    v = series.speed_km_h
    if v is not None and (v.max() - v.min()) > SPEED_SPREAD * v.mean():
        warnings.append(f"{series.source}: the speed_km_h column runs {v.min():g}-{v.max():g} "
                        f"km/h; the filter is designed for one speed ({value:.4g} km/h)")
    return value, source, warnings


def _sampling(series: MeasuredSeries, grid: Uniform, speed_km_h: float, cutoff: float) -> float:
    fs = speed_km_h / 3.6 / grid.spacing_m
    if cutoff >= 0.5 * fs:
        # a speed in m/s would pass as km/h: say so (a newcomer's trial gave 69.4 for 250 km/h)
        slip = (f"; a speed in m/s? {speed_km_h:g} m/s is {3.6 * speed_km_h:.4g} km/h, and the "
                "speed is read in km/h") if cutoff < 0.5 * 3.6 * fs and speed_km_h < 150 else ""
        raise InputError(f"{series.source}: every {grid.spacing_m:g} m at {speed_km_h:g} km/h is "
                         f"{fs:.1f} Hz; the cut-off {cutoff:g} Hz must lie below its Nyquist "
                         f"frequency {0.5 * fs:.1f} Hz (expected samples closer than "
                         f"{speed_km_h / 3.6 / (2 * cutoff):.3g} m, or a lower --cutoff){slip}")
    return fs


def _stretch(value: tuple[float, float] | None) -> tuple[float, float] | None:
    if value is None:
        return None
    lo, hi = (float(v) for v in value)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InputError(f"--stretch {lo:g} {hi:g}: expected two finite positions A < B (m)")
    return lo, hi


#: a series shorter than this is read as a slip of unit (positions in km in 'position_m')
SHORTEST_SERIES_M = 2.0


def _unit_hint(grid: Uniform) -> str:
    span = float(grid.position_m[-1] - grid.position_m[0])
    return (f"; its {span:g} m are too short for a contact-force record: are the positions in "
            "km? 'position_m' is in m") if span < SHORTEST_SERIES_M else ""


def _covered(series: MeasuredSeries, grid: Uniform, stretch: tuple[float, float],
             what: str, of_run: bool = False) -> None:
    x, tol = grid.position_m, grid.spacing_m
    if x[0] > stretch[0] + tol or x[-1] < stretch[1] - tol:
        apart = x[0] > stretch[1] or x[-1] < stretch[0]
        shift = (f"; positions of another origin (the line's chainage) are moved onto the "
                 f"run's with --shift D, which adds D m to them (--shift {stretch[0] - x[0]:g} "
                 "would start it at the stretch)") if apart and of_run else ""
        if _unit_hint(grid):  # the likelier slip first (a shift was offered before the km
            # hint: a verification engineer's trial)
            raise InputError(f"{series.source}: the series runs {x[0]:g}-{x[-1]:g} m, "
                             f"{x[-1] - x[0]:g} m: too short for a contact-force record: are "
                             f"the positions in km? 'position_m' is in m (name the column "
                             f"'Position [km]' to have them read in km); expected the series "
                             f"to cover {what} {stretch[0]:g}-{stretch[1]:g} m")
        raise InputError(f"{series.source}: the series runs {x[0]:g}-{x[-1]:g} m; expected it to "
                         f"cover {what} {stretch[0]:g}-{stretch[1]:g} m (give --stretch A B "
                         f"inside it){shift}{_unit_hint(grid)}")


def _long_enough(series: MeasuredSeries, grid: Uniform, speed_km_h: float, cutoff: float
                 ) -> None:
    """The zero-phase filter needs some periods of its cut-off: a record shorter than two of
    them at the speed gives no statistics worth printing (0.3 m gave a 'mean' of 204 N for a
    force of 60-170 N, exit 0: positions in km, a newcomer's trial)."""
    span = float(grid.position_m[-1] - grid.position_m[0])
    needed = 2.0 * speed_km_h / 3.6 / cutoff
    if span < needed:
        raise InputError(f"{series.source}: the series runs {grid.position_m[0]:g}-"
                         f"{grid.position_m[-1]:g} m, {span:g} m; expected at least two periods "
                         f"of the {cutoff:g} Hz cut-off at {speed_km_h:g} km/h, {needed:.3g} m, "
                         f"for the filter{_unit_hint(grid)}")


def _spacing_warning(series: MeasuredSeries) -> list[str]:
    """The ``# sampling_m`` comment against the file's median spacing (beyond 1 %)."""
    if "sampling_m" not in series.metadata:
        return []
    nominal = float(series.metadata["sampling_m"])
    median = float(np.median(np.diff(series.position_m)))
    if abs(median - nominal) <= 0.01 * nominal:
        return []
    return [f"{series.source}: the '# sampling_m' comment says {nominal:g} m, the positions are "
            f"{median:.4g} m apart (median); the positions are used"]


def _gap_warning(series: MeasuredSeries, grid: Uniform) -> list[str]:
    """A gap of more than ``GAP`` median spacings is bridged by a straight line in resampling."""
    dx = np.diff(series.position_m)
    i = int(np.argmax(dx))
    if not grid.resampled or dx[i] <= GAP * grid.spacing_m:
        return []
    return [f"{series.source}, lines {series.line[i]} and {series.line[i + 1]}: a gap of "
            f"{dx[i]:g} m ({series.position_m[i]:g}-{series.position_m[i + 1]:g} m), "
            f"{dx[i] / grid.spacing_m:.0f} times the spacing; the resampled series is a straight "
            "line there"]


def _edge_warning(series: MeasuredSeries, grid: Uniform, stretch, speed_km_h, cutoff) -> list[str]:
    """The filter's edges (about two periods of the cut-off) should lie outside the stretch."""
    edge = 2.0 * speed_km_h / 3.6 / cutoff
    x = grid.position_m
    margin = min(stretch[0] - x[0], x[-1] - stretch[1])
    if margin >= edge:
        return []
    where = f"{stretch[0]:g}-{stretch[1]:g} m"
    reach = f"ends where the stretch {where} does" if margin <= 0.0 else \
        f"reaches only {margin:.3g} m beyond the stretch {where}"  # ("0 m beyond": a trial)
    return [f"{series.source}: the series {reach}; the filter's edges (about {edge:.3g} m at "
            "this speed) fall inside it"]


# ---- the run ---------------------------------------------------------------------------------


def _run(against: Path, pantograph: int):
    from .plotting import positions
    from .result_file import read_results

    results = read_results(against)
    if not results.complete:
        raise InputError(f"{against}: the run is not complete (message {results.message!r}); "
                         "expected a finished result (continue it with taichi-ocl run --resume)")
    n = results.model.n_pantographs
    if not 0 <= pantograph < n:
        raise InputError(f"--pantograph {pantograph}: {against} has {n} pantograph(s); expected "
                         f"0 to {n - 1}")
    x = positions(results, pantograph)
    return results, (float(x.min()), float(x.max()))


def _same(name: str, given, of_run, against: Path, key: str):
    if given is not None and given != of_run:
        raise InputError(f"{name} {given}: differs from {key} = {of_run} of {against}; with "
                         f"--against the measured series is analysed as the run was (leave "
                         f"{name} out)")
    return of_run


def contact_point_uplift(results, p: int) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and uplift (m) of the contact wire at pantograph ``p``'s contact point at
    every output sample: the head's height less the contact's penetration (force / contact
    stiffness) less the wire's static height there (one wire: an overlap's second is not
    counted)."""
    m = results.model
    x = m.pantograph_positions(results.samples["time"])[:, p]
    force = results.samples["contact_force"][:, p]
    penetration = force / m.contact_stiffness if m.contact_stiffness > 0 else 0.0
    static = np.array([m.static_height(float(xi)) for xi in x])
    return x, results.samples["head_height"][:, p] - penetration - static


def _supports(results, stretch) -> np.ndarray:
    from .plotting import support_positions

    sx = support_positions(results)
    return sx[(sx >= stretch[0]) & (sx <= stretch[1])]


# ---- the table, the plot ---------------------------------------------------------------------


def _number(value: float, digits: int) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.{digits}f}"


def _cells(stats: ContactStatistics | None, digits: int) -> list[str]:
    if stats is None:
        return []
    return [_number(getattr(stats, key), digits) for key, _, _ in QUANTITIES] + [str(stats.samples)]


def statistics_rows(measured: ContactStatistics, simulated: ContactStatistics | None,
                    max_uplift_mm: tuple[float, float | None] | None,
                    digits: int = 1) -> tuple[list[str], list[list]]:
    """Header and rows: one row per quantity; measured, simulated and their difference."""
    header = ["quantity", "unit", "measured"]
    if simulated is not None:
        header += ["simulated", "measured - simulated"]
    rows = []
    meas, sim = _cells(measured, digits), _cells(simulated, digits)
    for i, (key, label, unit) in enumerate([*QUANTITIES, ("samples", "samples in the stretch",
                                                           "1")]):  # (a count: "1", as the files)
        row = [label, unit, meas[i]]
        if simulated is not None:
            diff = getattr(measured, key) - getattr(simulated, key)  # (the target is the
            # speed's, not a result: its difference of two speeds was printed, a trial)
            row += [sim[i], _number(diff, digits) if key not in ("samples", "target_mean_N")
                    else "-"]
        rows.append(row)
    if max_uplift_mm is not None:
        meas_up, sim_up = max_uplift_mm
        row = ["max uplift of the contact point", "mm", _number(meas_up, digits)]
        if simulated is not None:
            row += (["-", "-"] if sim_up is None else
                    [_number(sim_up, digits), _number(meas_up - sim_up, digits)])
        rows.append(row)
    return header, rows


def amplitude_spectrum(force: np.ndarray, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum (N) of a force sampled every ``spacing_m`` against spatial
    frequency (1/m): mean removed, Hann window (as plotting.spectrum_panel)."""
    window = np.hanning(len(force))
    amp = 2.0 * np.abs(np.fft.rfft((force - force.mean()) * window)) / window.sum()
    return np.fft.rfftfreq(len(force), spacing_m), amp


@dataclass(frozen=True)
class _Run:
    """The run's pantograph as the plot draws it."""

    results: object
    pantograph: int
    label: str

    @property
    def position(self) -> np.ndarray:
        from .plotting import positions

        return positions(self.results, self.pantograph)

    @property
    def spacing_m(self) -> float:
        m = self.results.model
        return float(m.panto_speed[self.pantograph] * m.hht.dt)


def _marks(ax, lo: float, hi: float, supports: np.ndarray) -> None:
    ax.axvspan(lo, hi, color="0.93", zorder=0, label="stretch")
    for i, xs in enumerate(supports):
        ax.axvline(xs, color="0.6", lw=0.6, ls=":", zorder=1, label="supports" if i == 0 else None)


def _force_panel(ax, grid: Uniform, filtered: np.ndarray, result: MeasuredComparison,
                 run: _Run | None) -> None:
    """Measured (raw and filtered) and simulated (filtered) force against position, the means
    over the stretch dashed."""
    lo, hi = result.stretch
    x = grid.position_m
    ax.plot(x, grid.contact_force_N, color="0.6", lw=0.4, label="measured, unfiltered")
    ax.plot(x, filtered, color="C0", lw=1.1, label=f"measured 0–{result.cutoff_Hz:g} Hz")
    ax.hlines(result.measured.mean_N, lo, hi, color="C0", ls="--", lw=1.0,
              label=f"measured mean {result.measured.mean_N:.1f} N")
    if run is not None:
        xs = run.position
        inside = (xs >= x[0]) & (xs <= x[-1])
        force = run.results.filtered_contact_force(nan_if_short=True)[inside, run.pantograph]
        ax.plot(xs[inside], force, color="C1", lw=1.1,
                label=f"{run.label} 0–{result.cutoff_Hz:g} Hz")
        ax.hlines(result.simulated.mean_N, lo, hi, color="C1", ls="--", lw=1.0,
                  label=f"simulated mean {result.simulated.mean_N:.1f} N")
    ax.set(xlabel="position (m)", ylabel="contact force (N)", xlim=(x[0], x[-1]),
           title="contact force against position")
    shown = [ln.get_ydata() for ln in ax.get_lines()]
    values = np.concatenate([np.asarray(y, dtype=float) for y in shown]) if shown else []
    if len(values) and np.isfinite(values).any():  # room above the traces for the legend
        top, low = float(np.nanmax(values)), float(np.nanmin(values))  # (it covered them)
        span = max(top - low, 1.0)
        ax.set_ylim(low - 0.05 * span, top + 0.45 * span)
    ax.legend(fontsize=7, loc="upper right", ncol=2)


def _spectrum_panel(ax, grid: Uniform, result: MeasuredComparison, run: _Run | None) -> None:
    """Unfiltered amplitude spectra over the stretch against spatial frequency (1/m): the
    cut-off at the measured speed marked, with a run its span and dropper spacing."""
    lo, hi = result.stretch
    x = grid.position_m
    spectra = [("measured", grid.contact_force_N[(x >= lo) & (x <= hi)], grid.spacing_m, "C0")]
    if run is not None:
        xs = run.position
        spectra.append((run.label, run.results.step_contact_force[(xs >= lo) & (xs <= hi),
                                                                  run.pantograph],
                        run.spacing_m, "C1"))
    peak = 0.0
    for name, force, spacing, colour in spectra:
        if len(force) < MIN_SAMPLES:
            continue
        k, amp = amplitude_spectrum(force, spacing)
        ax.semilogy(k[1:], amp[1:], color=colour, lw=0.9, label=f"{name}, unfiltered")
        peak = max(peak, float(amp[1:].max()))
    k_cut = result.cutoff_Hz / (result.speed_km_h / 3.6)
    ax.axvline(k_cut, color="k", lw=0.8, ls=":",
               label=f"cut-off {result.cutoff_Hz:g} Hz at {result.speed_km_h:g} km/h")
    if run is not None:
        from .plotting import passing_frequencies

        f_span, f_drop = passing_frequencies(run.results)
        v = float(run.results.model.panto_speed[run.pantograph])
        ax.axvline(f_span / v, color="C2", lw=0.8, ls="--", label=f"span {v / f_span:.3g} m")
        if np.isfinite(f_drop):
            ax.axvline(f_drop / v, color="C3", lw=0.8, ls="--",
                       label=f"dropper spacing {v / f_drop:.3g} m")
    ax.set(xlim=(0, min(0.5 / result.spacing_m, 2.0 * k_cut)), xlabel="spatial frequency (1/m)",
           ylabel="amplitude (N)", title=f"contact-force amplitude spectra against spatial "
           f"frequency (1/m), {lo:g}–{hi:g} m")
    if peak > 0:
        ax.set_ylim(peak * 1e-3, peak * 3)
    ax.legend(fontsize=7, loc="upper right")


def _uplift_panel(ax, grid: Uniform, run: _Run | None) -> None:
    x = grid.position_m
    ax.plot(x, grid.uplift_m * 1e3, color="C0", lw=0.9, label="measured")
    if run is not None:
        xs, up = contact_point_uplift(run.results, run.pantograph)
        inside = (xs >= x[0]) & (xs <= x[-1])
        ax.plot(xs[inside], up[inside] * 1e3, color="C1", lw=0.9, label=run.label)
    ax.set(xlabel="position (m)", ylabel="uplift (mm)", xlim=(x[0], x[-1]),
           title="uplift of the contact wire at the contact point")
    ax.legend(fontsize=7, loc="upper right")


def _plot(path: Path, series: MeasuredSeries, grid: Uniform, filtered: np.ndarray,
          result: MeasuredComparison, run: _Run | None) -> Path:
    """Force against position, spectra and (with an uplift column) uplift, in one PNG."""
    from .plotting import pyplot, support_positions

    plt = pyplot()
    rows = 3 if grid.uplift_m is not None else 2
    fig, axes = plt.subplots(rows, 1, figsize=(11, 3.4 * rows))
    x = grid.position_m
    supports = support_positions(run.results) if run is not None else np.array([])
    supports = supports[(supports >= x[0]) & (supports <= x[-1])]
    for ax in (axes[0], *axes[2:]):
        _marks(ax, *result.stretch, supports)
    _force_panel(axes[0], grid, filtered, result, run)
    _spectrum_panel(axes[1], grid, result, run)
    if grid.uplift_m is not None:
        _uplift_panel(axes[2], grid, run)
    fig.suptitle(f"{series.source.name}" + (f" beside {run.label}" if run else ""), fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _write_csv(path: Path, measured, simulated, max_uplift_mm) -> Path:
    header, rows = statistics_rows(measured, simulated, max_uplift_mm, digits=4)
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows([header, *rows])
    return path


# ---- the whole -------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Settings:
    """How a measured series is analysed: from the options, the file and the run."""

    cutoff: float
    supply: str
    stretch: tuple[float, float]
    speed_km_h: float
    speed_source: str
    sampling_Hz: float
    run: object = None  #: the run's Results (with --against)
    pantograph: int = 0
    warnings: tuple[str, ...] = ()


def _settings(series: MeasuredSeries, grid: Uniform, against: Path | None, cutoff, speed,
              stretch, pantograph, supply) -> _Settings:
    """Every option checked and resolved; InputError before anything is written."""
    speed = _option("--speed", speed, "km/h")
    cutoff = _option("--cutoff", cutoff, "Hz")
    stretch = _stretch(stretch)
    if stretch is not None and stretch[1] - stretch[0] < SHORTEST_SERIES_M:  # (0.24 0.36 was
        # offered a --shift to the chainage: a researcher's trial)
        lo, hi = stretch
        raise InputError(f"--stretch {lo:g} {hi:g}: {hi - lo:g} m, too short for contact-force "
                         f"statistics: is it in km? --stretch is in m (--stretch {lo * 1e3:g} "
                         f"{hi * 1e3:g})")
    if supply is not None and supply not in {s.value for s in Supply}:
        raise InputError(f"--supply {supply!r}: expected one of {[s.value for s in Supply]}")
    run, run_speed, what = None, None, "the stretch"
    clipped: list[str] = []
    if against is not None:
        pantograph = 0 if pantograph is None else pantograph
        run, travel = _run(against, pantograph)
        an = run.model.case.run.analysis
        cutoff = _same("--cutoff", cutoff, an.filter_cutoff_Hz, against,
                       "analysis.filter_cutoff_Hz")
        supply = _same("--supply", supply, Supply(an.supply).value, against, "analysis.supply")
        base = stretch or run.model.stretch
        what = "the stretch" if stretch else f"the analysed stretch of {against}"
        given = stretch
        stretch = (max(base[0], travel[0]), min(base[1], travel[1]))
        if given is not None and stretch != tuple(given) and stretch[0] < stretch[1]:
            clipped = [f"--stretch {given[0]:g} {given[1]:g}: pantograph {pantograph} of "
                       f"{against} runs {travel[0]:g}-{travel[1]:g} m, so both statistics are "
                       f"over {stretch[0]:g}-{stretch[1]:g} m"]  # (it went unsaid: a trial)
        if stretch[0] >= stretch[1]:  # (a stretch in the file's chainage was given, as the
            # message above asked: a pantograph maker's trial)
            shift = ("; a series of another origin (the line's chainage) is moved onto the "
                     "run's positions with --shift D (D m added to the file's positions)") \
                if stretch is not None else ""
            raise InputError(f"{against}: pantograph {pantograph} runs {travel[0]:g}-"
                             f"{travel[1]:g} m, outside {what} {base[0]:g}-{base[1]:g} m; "
                             f"expected a stretch it runs through (--stretch A B){shift}")
        run_speed = float(run.model.panto_speed[pantograph]) * 3.6
    elif pantograph is not None:
        raise InputError(f"--pantograph {pantograph}: picks a pantograph of the run; expected "
                         "--against OUT.h5 with it")
    cutoff = DEFAULT_CUTOFF_HZ if cutoff is None else cutoff
    supply = supply or Supply.AC.value
    whole = (float(grid.position_m[0]), float(grid.position_m[-1]))
    stretch = stretch or whole
    _covered(series, grid, stretch, what, against is not None)
    speed_km_h, source, warnings = measured_speed(series, speed, run_speed)
    warnings += clipped + _spacing_warning(series) + _gap_warning(series, grid)
    fs = _sampling(series, grid, speed_km_h, cutoff)
    _long_enough(series, grid, speed_km_h, cutoff)
    if run_speed is not None and abs(speed_km_h - run_speed) > 0.01 * run_speed:
        warnings.append(f"{series.source}: measured at {speed_km_h:g} km/h, the run at "
                        f"{run_speed:g} km/h")
    if stretch != whole:
        warnings += _edge_warning(series, grid, stretch, speed_km_h, cutoff)
    return _Settings(cutoff, supply, stretch, speed_km_h, source, fs, run, pantograph or 0,
                     tuple(warnings))


def _measured_statistics(grid: Uniform, s: _Settings) -> ContactStatistics:
    """As a run's: the force filtered over the whole series, then cut to the stretch; the
    uplift at the supports is the contact point's where it passes the run's supports."""
    supports = _supports(s.run, s.stretch) if s.run is not None else np.array([])
    uplift = (np.interp(supports, grid.position_m, grid.uplift_m)[None, :]
              if grid.uplift_m is not None and len(supports) else np.zeros((0, 0)))
    return contact_statistics(grid.position_m, grid.contact_force_N, s.sampling_Hz, s.stretch,
                              s.cutoff, supports, uplift, s.speed_km_h, s.supply)


def _simulated_statistics(s: _Settings, against: Path) -> ContactStatistics:
    try:
        return s.run.statistics(s.stretch)[s.pantograph]
    except ValueError as exc:
        raise InputError(f"{against}: {exc}") from None


def _max_uplift(grid: Uniform, s: _Settings) -> tuple[float, float | None] | None:
    """Largest uplift of the contact point in the stretch (mm): measured, simulated."""
    if grid.uplift_m is None:
        return None
    lo, hi = s.stretch
    inside = (grid.position_m >= lo) & (grid.position_m <= hi)
    simulated = None
    if s.run is not None:
        x, up = contact_point_uplift(s.run, s.pantograph)
        run_inside = (x >= lo) & (x <= hi)
        simulated = float(up[run_inside].max()) * 1e3 if np.any(run_inside) else None
    return float(grid.uplift_m[inside].max()) * 1e3, simulated


def _notes(series: MeasuredSeries, grid: Uniform, against: Path | None, s: _Settings) -> list:
    x = series.position_m
    notes = [f"{series.source}: {len(x)} samples, {x[0]:g}-{x[-1]:g} m"
             + (f"; beside pantograph {s.pantograph} of {against}" if against else "")]
    notes += list(series.read_notes)
    if series.reordered:
        notes.append("  rows sorted by position (they were not in order)")
    if grid.resampled:
        dx = np.diff(x)
        notes.append(f"  resampled linearly onto a uniform grid of {grid.spacing_m:.6g} m, "
                     f"{len(grid.position_m)} samples (spacing {dx.min():g}-{dx.max():g} m in "
                     "the file)")
    return notes


def _shifted(series: MeasuredSeries, shift: float) -> MeasuredSeries:
    if not math.isfinite(shift):
        raise InputError(f"--shift {shift:g}: expected a finite distance (m)")
    if shift == 0.0:
        return series
    return dataclasses.replace(series, position_m=series.position_m + shift, read_notes=(
        *series.read_notes, f"  positions shifted by {shift:+g} m (--shift)"))


def compare_measured(path: str | Path, against: str | Path | None = None,
                     out_dir: str | Path = ".", *, cutoff: float | None = None,
                     speed: float | None = None, stretch: tuple[float, float] | None = None,
                     pantograph: int | None = None, supply: str | None = None,
                     shift: float = 0.0, write: bool = True) -> MeasuredComparison:
    """Filter a measured series and compute its EN 50317 statistics; ``against`` a result
    file, beside the run's pantograph ``pantograph`` (default 0) over the same stretch;
    ``shift`` (m) is added to the file's positions first (a record in the line's chainage onto
    the run's positions). Writes
    ``<stem>_measured.png`` and ``<stem>_measured.csv`` into ``out_dir`` (unless ``write`` is
    false). Every input is checked before anything is written (InputError otherwise)."""
    from .output import check_output

    for name, value in (("path", path), ("against", against)):
        if value is not None and not isinstance(value, (str, Path)):
            raise InputError(f"{name} = a {type(value).__name__} object: expected a file's path"
                             + (" (the result file its simulate wrote)" if name == "against"
                                else " (the measured CSV)"))
    path = Path(path)
    against = None if against is None else Path(against)
    series = _shifted(read_measured(path), shift)
    grid = uniform(series)
    s = _settings(series, grid, against, cutoff, speed, stretch, pantograph, supply)
    out_dir = Path(out_dir)
    png, table = out_dir / f"{path.stem}_measured.png", out_dir / f"{path.stem}_measured.csv"
    if write:
        for target in (png, table):
            check_output(target, [path] + ([against] if against else []), overwrite=True,
                         result=False)
    measured = _measured_statistics(grid, s)
    simulated = _simulated_statistics(s, against) if against is not None else None
    max_uplift = _max_uplift(grid, s)
    for text in s.warnings:
        log.warning("%s", text)
    header, rows = statistics_rows(measured, simulated, max_uplift)
    result = MeasuredComparison(measured, simulated, s.stretch, s.cutoff, s.speed_km_h,
                                s.speed_source, s.sampling_Hz, grid.spacing_m, max_uplift,
                                format_table(header, rows), tuple(_notes(series, grid, against, s)),
                                s.warnings)
    if not write:
        return result
    from .filters import lowpass

    out_dir.mkdir(parents=True, exist_ok=True)
    filtered = lowpass(grid.contact_force_N, s.sampling_Hz, s.cutoff)
    run = (_Run(s.run, s.pantograph, f"simulated ({against.name}, pantograph {s.pantograph})")
           if against else None)
    paths = (_write_csv(table, measured, simulated, max_uplift),
             _plot(png, series, grid, filtered, result, run))
    return dataclasses.replace(result, paths=paths)
