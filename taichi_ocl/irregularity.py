"""Deviations of the built line from its drawing (``[irregularity]`` of a run file).

* The contact-wire height deviation, measured (a CSV of position and deviation, linear between
  rows) or stochastic (a seeded sample of a one-sided PSD), is added to the static height the
  contact law sees. The wires' static equilibrium is not recomputed for it: it is the wire's
  departure from the designed shape, as a measurement car records it.
* Dropper deviations (Gaussian positions and lengths) change the mesh and the statics: a
  longer dropper holds the contact wire lower at its clamp.

The stochastic parts come from one generator seeded with ``irregularity.seed``: the height
first, then the dropper positions, then the lengths. The same configuration gives the same
sample, and the output records the configuration and the height profile.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from .columns import known_column, separator
from .config import ConfigError, IrregularityConfig

#: spectral lines of a stochastic sample per decade of wavelength (enough for a smooth PSD)
LINES_PER_DECADE = 400


#: what a height profile's columns may be called, and their units (``columns``)
PROFILE_NAMES = {"position_m": ("position", "distance", "chainage", "location", "pos", "x"),
                 "deviation_m": ("deviation", "height deviation", "deviation from design",
                                 "height error", "dz")}
PROFILE_UNITS = {"position_m": {"m": 1.0, "km": 1000.0, "mm": 1e-3},
                 "deviation_m": {"m": 1.0, "mm": 1e-3, "cm": 1e-2}}


def read_measured(path: str | Path, ctx: str = "irregularity.measured_csv"
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Positions (m) and height deviations (m) of a measured profile, sorted by position."""
    x, y, _ = _read_profile(path, ctx)
    return x, y


def _read_profile(path: str | Path, ctx: str) -> tuple[np.ndarray, np.ndarray, str]:
    """``read_measured``, and how its columns were read (for ``describe_measured``)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"key '{ctx}' = '{path}': file not found (a CSV of position_m and "
                          "deviation_m or deviation_mm)")
    lines = [(n, line) for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ConfigError(f"{path}: no header row: expected columns position_m and deviation_m "
                          "(or deviation_mm)")
    sep = separator(lines[0][1])  # (';' or tabs, then decimal commas: as measured's files)
    header = [h.strip() for h in next(csv.reader([lines[0][1]], delimiter=sep))]
    named = {}  # column -> (index, factor): canonical names, or names with their units
    for i, name in enumerate(header):
        known = {"position_m": ("position_m", 1.0), "deviation_m": ("deviation_m", 1.0),
                 "deviation_mm": ("deviation_m", 1e-3)}.get(name) \
            or known_column(name, PROFILE_NAMES, PROFILE_UNITS)
        if known is not None and known[0] not in named:
            named[known[0]] = (i, known[1])
    if set(named) != {"position_m", "deviation_m"}:
        raise ConfigError(f"{path}: header {header}: expected columns position_m and "
                          "deviation_m (or deviation_mm; or named with their units: "
                          "'Position [m]' or [km], 'Deviation [mm]' or [m])")
    (ix, x_scale), (iy, scale) = named["position_m"], named["deviation_m"]
    col = header[iy]
    units = {"m": 1.0, "km": 1000.0, "mm": 1e-3, "cm": 1e-2}
    unit = {v: k for k, v in units.items()}
    read = (f"'{header[ix]}' read in {unit.get(x_scale, f'{x_scale:g} m')}, "
            f"'{col}' in {unit.get(scale, f'{scale:g} m')}")
    xs, ys = [], []
    for n, line in lines[1:]:
        cells = [c.strip() for c in next(csv.reader([line], delimiter=sep))]
        if sep != ",":
            cells = [c.replace(",", ".") for c in cells]
        try:
            x, y = float(cells[ix]) * x_scale, float(cells[iy])
        except (ValueError, IndexError):
            raise ConfigError(f"{path}: row {n}: {line!r}: expected numbers in columns "
                              f"position_m and {col}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ConfigError(f"{path}: row {n}: {line!r}: expected finite numbers")
        xs.append(x)
        ys.append(y * scale)
    if len(xs) < 2:
        raise ConfigError(f"{path}: {len(xs)} data row(s): expected at least 2")
    x, y = np.array(xs), np.array(ys)
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    if np.any(np.diff(x) <= 0.0):
        dup = float(x[np.flatnonzero(np.diff(x) <= 0.0)[0]])
        raise ConfigError(f"{path}: position {dup} m appears twice: expected one deviation per "
                          "position")
    return x, y, read


def measured_profile(cfg: IrregularityConfig) -> tuple[np.ndarray, np.ndarray]:
    """The measured profile of ``cfg`` on the run's positions: its positions moved by
    ``measured_shift_m`` (m), its deviations (m)."""
    x, y = read_measured(cfg.measured_csv)
    return x + cfg.measured_shift_m, y


def describe_measured(cfg: IrregularityConfig) -> str:
    """How the measured profile was read, as a run says it before stepping: rows, positions
    on the run's (with the shift), the columns' units, rms and extremes of the deviation (the
    run said only the file's name; the units could be checked only in an export: a trial)."""
    x, y, read = _read_profile(cfg.measured_csv, "irregularity.measured_csv")
    shift = cfg.measured_shift_m
    moved = f", moved by {shift:+g} m (irregularity.measured_shift_m)" if shift else ""
    rms = float(np.sqrt(np.mean(y ** 2)))
    return (f"{len(x)} rows at {x[0] + shift:g}-{x[-1] + shift:g} m{moved} ({read}); deviation "
            f"rms {rms * 1e3:.3g} mm, {y.min() * 1e3:+.3g} to {y.max() * 1e3:+.3g} mm")


@dataclasses.dataclass(frozen=True)
class Profile:
    """A stochastic height deviation: cosines of wavenumbers ``k`` (rad/m), amplitudes ``amp``
    (m) and phases ``phase`` (rad)."""

    k: np.ndarray
    amp: np.ndarray
    phase: np.ndarray

    def at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height deviation and slope at x (m), summed line by line in a fixed order: a
        matrix product (BLAS) sums in an order that depends on its threads, so a sample rerun
        by ``taichi-ocl run`` (BLAS on every core) differed from the sweep's (one thread a
        worker) by 1e-18 m, and its contact force by 5e-12 N."""
        x = np.asarray(x, dtype=float)
        dev, slope = np.zeros_like(x), np.zeros_like(x)
        for k, amp, phase in zip(self.k, self.amp, self.phase, strict=True):
            arg = x * k + phase
            dev += amp * np.cos(arg)
            slope -= amp * k * np.sin(arg)
        return dev, slope


def draw_profile(cfg: IrregularityConfig, rng: np.random.Generator) -> Profile:
    """A sum of cosines with random phases whose one-sided PSD is ``S(k) ~ k^-psd_exponent``
    between the wavelengths, scaled so that its variance is ``rms_m^2`` (the spectral
    representation method, on log-spaced lines)."""
    k_lo, k_hi = 2.0 * np.pi / cfg.wavelength_max_m, 2.0 * np.pi / cfg.wavelength_min_m
    n = max(16, int(LINES_PER_DECADE * math.log10(k_hi / k_lo)))
    edges = np.geomspace(k_lo, k_hi, n + 1)
    k = np.sqrt(edges[:-1] * edges[1:])
    power = k ** (-cfg.psd_exponent) * np.diff(edges)  # S(k) dk, up to a scale
    amp = np.sqrt(2.0 * power / power.sum()) * cfg.rms_m  # sum amp^2 / 2 = rms^2
    return Profile(k, amp, rng.uniform(0.0, 2.0 * np.pi, n))


def contact_wire_deviation(cfg: IrregularityConfig, x: np.ndarray, profile: Profile | None
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Height deviation and slope of the contact wire at the stations x (m): the measured
    profile plus the stochastic one."""
    dev, slope = np.zeros_like(x), np.zeros_like(x)
    if cfg.measured_csv is not None:
        mx, my = measured_profile(cfg)
        dev += np.interp(x, mx, my, left=0.0, right=0.0)
        seg = np.clip(np.searchsorted(mx, x, side="right") - 1, 0, len(mx) - 2)
        inside = (x >= mx[0]) & (x < mx[-1])
        slope += np.where(inside, np.diff(my)[seg] / np.diff(mx)[seg], 0.0)
    if profile is not None:
        d, s = profile.at(x)
        dev += d
        slope += s
    return dev, slope


def perturbed_layouts(section, cfg: IrregularityConfig, rng: np.random.Generator):
    """The section with every dropper moved by a Gaussian deviation along its span (kept
    inside the span and in order), and the dropper length deviations of its droppers (m)."""
    layouts = section.layouts()
    if cfg.dropper_position_std_m > 0.0:
        lengths = section.span_lengths()
        moved = []
        for s, layout in enumerate(layouts):
            pos = np.array(layout) + rng.normal(0.0, cfg.dropper_position_std_m, len(layout))
            ok = len(pos) == 0 or (pos[0] > 0.0 and pos[-1] < lengths[s]
                                   and np.all(np.diff(pos) > 0.0))
            if not ok:
                raise ConfigError(
                    f"irregularity.dropper_position_std_m = {cfg.dropper_position_std_m}: the "
                    f"sample (seed {cfg.seed}) moves a dropper of span {s} out of its span or "
                    "past its neighbour; expected a deviation well below the dropper spacing [m]")
            moved.append(tuple(float(p) for p in pos))
        section = dataclasses.replace(section, span_dropper_positions_m=tuple(moved),
                                      dropper_pattern_m=None, dropper_positions_m=())
    n = sum(len(layout) for layout in layouts)
    lengths = rng.normal(0.0, cfg.dropper_length_std_m, n) if cfg.dropper_length_std_m > 0.0 \
        else np.zeros(n)
    return section, lengths
