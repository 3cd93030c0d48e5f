"""A run file: trains, contact, solver, loads, output, analysis."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..kinds import Supply
from .schema import ConfigError, _fail, param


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

    stiffness_N_m: float = param("N/m", "penalty stiffness kc (0, no contact, only with a "
                                 "load on a pantograph)", 50000.0, lo=0.0,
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
        "for each other in spin loops, which collapses when another process wants a core "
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
    x_m: float = param("m", "position along the line (in an overlap: on the wire of the "
                       "section whose contact wire is the running one there)")


@dataclass(frozen=True, kw_only=True)
class OutputConfig:
    """What is written, and how often."""

    sample_spacing_m: float = param("m", "sampling interval in distance travelled (EN 50318: 0.2), "
                                    "rounded to whole time steps at the fastest train's speed "
                                    "(0.2 m at 300 km/h and 1 ms: every 2 steps, 0.167 m; the "
                                    "result file's sample_every_steps)", 0.2, lo=0.0, lo_open=True)
    every_step: bool = param("", "sample every time step instead", False)
    points: tuple[PointRequest, ...] = param("", "wire points: displacement, velocity, acceleration",
                                             factory=tuple)
    droppers: tuple[int, ...] = param(
        "", "dropper indices to record (0 = the first): span by span along a tension section, "
        "section after section (a section's droppers follow all of the one before it, its "
        "overlap spans included; the result file's sections/dropper_range gives each "
        "section's); on a line of one section with n droppers a span, dropper j of span k "
        "(both from 0) is n k + j. The result's droppers/x gives each one's position",
        factory=tuple, lo=0)
    all_droppers: bool = param("", "record every dropper", False)
    strain_points_m: tuple[float, ...] = param(
        "m", "contact-wire points for the strain of its upper surface, seed Eq. 18b: eps = "
        "-w'' y + (w')^2 / 2 of the wire's displacement w from its static equilibrium (the strain "
        "the passage adds to the static one; positive: stretched; y: contact_wire."
        "distance_to_top_m); in an overlap, of the running contact wire there",
        factory=tuple)
    checkpoint_interval_s: float = param("s", "simulated time between checkpoints in the output "
                                         "file (0: none; a stop by Ctrl-C or SIGTERM checkpoints "
                                         "where it stops); 'run --resume' continues from the last",
                                         5.0, lo=0.0)


@dataclass(frozen=True, kw_only=True)
class IrregularityConfig:
    """Deviations of the built line from its drawing (EN 50318 leaves them out; real lines
    have them). The contact-wire height deviation is added to the static height the contact
    law sees (the wires' equilibrium is unchanged); dropper deviations change the mesh and the
    statics. Stochastic parts are drawn from ``seed`` (contact wire first, then dropper
    positions, then lengths), so a sample is rerun exactly from its configuration."""

    measured_csv: str | None = param(
        "", "CSV of the measured contact-wire height deviation: columns position_m and "
        "deviation_m (or deviation_mm, or named with their units: 'Position [km]', 'Deviation "
        "[mm]'; ';' or tab separated with decimal commas too), '#' comment lines; linear "
        "between rows, zero outside (relative to the run file)", None)
    measured_shift_m: float = param(
        "m", "added to the measured profile's positions: a profile recorded by the line's "
        "chainage is moved onto the run's positions, which start at 0 at the line's start "
        "(minus the chainage of the line's start; as taichi-ocl measured --shift)", 0.0)
    measured_sha256: str | None = param(
        "", "SHA-256 of the measured profile's file as it was read (set on load: a profile "
        "changed since makes another configuration, and a result's case rebuilt from its file "
        "says so)", None)
    rms_m: float = param("m", "rms of a stochastic height deviation drawn from the one-sided "
                         "PSD S(k) ~ k^-psd_exponent between the two wavelengths", 0.0, lo=0.0,
                         physics="0: no stochastic deviation")
    wavelength_min_m: float = param("m", "shortest wavelength of the stochastic deviation", 3.0,
                                    lo=0.0, lo_open=True)
    wavelength_max_m: float = param("m", "longest wavelength of the stochastic deviation", 60.0,
                                    lo=0.0, lo_open=True)
    psd_exponent: float = param("", "slope of the PSD in spatial frequency (0: flat)", 2.0,
                                lo=0.0, hi=6.0)
    dropper_position_std_m: float = param("m", "standard deviation of each dropper's position "
                                          "along its span (Gaussian)", 0.0, lo=0.0,
                                          physics="0: droppers where drawn")
    dropper_length_std_m: float = param("m", "standard deviation of each dropper's length "
                                        "(Gaussian; a longer dropper lowers the contact wire "
                                        "there)", 0.0, lo=0.0,
                                        physics="0: droppers of their design length")
    seed: int = param("", "seed of the stochastic deviations (a Monte-Carlo sweep sets one per "
                      "sample)", 0, lo=0)

    def check(self, ctx: str, path: str) -> None:
        if self.wavelength_min_m >= self.wavelength_max_m:
            raise _fail(ctx, f"{path}.wavelength_min_m", self.wavelength_min_m,
                        f"a wavelength below wavelength_max_m = {self.wavelength_max_m}", "m")

    @property
    def stochastic(self) -> bool:
        return self.rms_m > 0.0 or self.dropper_position_std_m > 0.0 \
            or self.dropper_length_std_m > 0.0

    @property
    def any(self) -> bool:
        return self.measured_csv is not None or self.stochastic


@dataclass(frozen=True, kw_only=True)
class AnalysisConfig:
    """Contact-force statistics (EN 50317 / EN 50367) over the analysed stretch."""

    #: old names, read with a deprecation message ("section" is a tension section)
    RENAMED_KEYS: ClassVar[dict[str, str]] = {"section_start_m": "stretch_start_m",
                                              "section_end_m": "stretch_end_m"}
    stretch_start_m: float | None = param("m", "analysed stretch start (default: on a line of "
                                          "one tension section the two central spans, or the "
                                          "whole line below 4 spans; on a line of several, from "
                                          "two spans after the leading pantograph's start, past "
                                          "its start transient, to where it is at the run's "
                                          "end; one given within a pantograph's first span is "
                                          "warned of)", None)
    stretch_end_m: float | None = param("m", "analysed stretch end", None)
    filter_cutoff_Hz: float = param("Hz", "low-pass cut-off of the contact force", 20.0,
                                    lo=0.0, lo_open=True)
    supply: str = param("", "supply system for the EN 50367 target mean force", "AC",
                        choices=tuple(s.value for s in Supply))
    partial_coverage_expected: bool = param(
        "", "each pantograph's statistics are meant over the part of the given stretch it "
        "travels (a train whose pantographs cannot all cover it): no warning of it", False)
    start_transient_expected: bool = param(
        "", "a given stretch that begins within a pantograph's first span of travel, where its "
        "start transient is, is meant (a line too short for a run-in, a strain test): no "
        "warning of it", False)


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
    irregularity: IrregularityConfig = param("", "deviations of the built line: contact-wire "
                                             "height (measured or stochastic), droppers",
                                             factory=IrregularityConfig)

    def check(self, ctx: str, path: str) -> None:
        if self.trains and self.train.pantographs:
            raise ConfigError(f"{ctx}: give either 'train' or 'trains', not both")

    def all_trains(self) -> tuple[TrainConfig, ...]:
        return self.trains if self.trains else (self.train,)

    def placements(self) -> list[tuple[int, PantographPlacement]]:
        """(train index, placement) of every pantograph, in pantograph order."""
        return [(t, pl) for t, tr in enumerate(self.all_trains()) for pl in tr.pantographs]
