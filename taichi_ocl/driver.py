"""Run a case end to end: build the model, step it, stream the output, compute statistics."""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import logging
import numbers
import signal
import sys
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from . import reference
from .analysis import ContactStatistics, contact_statistics, lowpass, uplift_by_nearest
from .config import Case, InputError, load_case, shown_source
from .config.run import SolverConfig
from .kinds import MAX_ACTIVE, StepError
from .model import Model, build_model, range_warnings, support_sections
from .recording import Samples, sample_columns, sample_row, split_samples
from .state import State

log = logging.getLogger(__name__)


CONTACT_LOSS_WARNING_PERCENT = 0.1  #: warn above this share of contact loss


class SimulationError(RuntimeError):
    """The run stopped on numerical trouble (or its file could not be written); what was
    computed is kept."""


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal (SIGINT, SIGTERM); its file is flushed and marked."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signum)
        self.signum = int(signum)
        self.output: Path | None = None  #: the run's file (``simulate`` sets it), if it wrote one

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name

    def __str__(self) -> str:  # (it read "2"; and it said nothing of how to go on: a trial)
        if self.output is None:
            return f"interrupted by {self.signal_name}"
        return (f"interrupted by {self.signal_name}; {self.output} keeps what was computed: "
                f"simulate(None, output={str(self.output)!r}, resume=True) continues it")


@dataclass
class StopRequest:
    """Set by a signal handler; the chunk loop stops before its next chunk."""

    signum: int = 0
    #: a signal while the kernels compile ends the process at once (the command line's; a
    #: script's run, which stops itself on Ctrl-C, acts on it once they are ready instead: a
    #: notebook's kernel must not die of it)
    prompt: bool = True


@contextmanager
def stop_on_signals(signums=(signal.SIGINT, signal.SIGTERM)):
    """Within the block, SIGINT and SIGTERM ask a run given the yielded ``StopRequest`` to stop
    at the end of the chunk it is stepping (it then flushes, marks its file interrupted and
    raises ``Interrupted``); a second signal raises ``Interrupted`` at once."""
    request = StopRequest()

    def handler(signum, _frame):
        global SETUP_INTERRUPTED
        if request.signum:
            SETUP_INTERRUPTED = True  # (raised wherever the run is: a compile, maybe)
            raise Interrupted(signum)
        request.signum = signum

    previous = {s: signal.signal(s, handler) for s in signums}
    try:
        yield request
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


#: False in a warm server (``taichi_ocl.server``): a Ctrl-C while the kernels compile must end
#: its client's run, not the server, so there it is a stop request like any other
PROMPT_STOP = True
#: set when a signal's exception left a run's set-up, or a second signal's cut a run short
#: wherever it was (a kernel's compile cut short; a warm server then ends rather than keep what
#: Taichi had half built)
SETUP_INTERRUPTED = False
#: set when a run acted on a stop request where it stops cleanly (at a chunk's end, or before
#: its set-up): nothing was cut short (a warm server that compiled the run's kernels keeps them)
CLEAN_STOP = False
#: set while a warm server's client is stopped (Ctrl-Z, ``taichi_ocl.server``): its run waits
#: at the end of the chunk (the step, on the reference backend) until the client continues or a
#: stop request comes, as a run in a process of its own stops with its process
PAUSED = threading.Event()
PAUSE_POLL_S = 0.05  #: how often a paused run looks whether it may go on


def _wait_while_paused(stop: StopRequest | None) -> None:
    import time

    while PAUSED.is_set() and not (stop is not None and stop.signum):
        time.sleep(PAUSE_POLL_S)


@contextmanager
def _prompt_stop(stop: StopRequest | None):
    """While the kernels compile or load (5-30 s on a first run, inside Taichi's compiled code,
    where no Python signal handler runs, so a stop request would act only afterwards), SIGINT
    and SIGTERM end the process at once if the run was given ``stop`` (the command line): no
    step is computed yet, so nothing is lost (the output file is an unfinished run without a
    checkpoint; ``--resume`` runs it from step 0). A request made before raises ``Interrupted``.
    Without ``stop`` (Python, notebooks) signals keep their handlers."""
    global SETUP_INTERRUPTED, CLEAN_STOP
    if stop is not None and stop.signum:
        CLEAN_STOP = True
        raise Interrupted(stop.signum)
    main = threading.current_thread() is threading.main_thread()
    if stop is not None and not (PROMPT_STOP and getattr(stop, "prompt", True)) and main:
        # a warm server: every signal is a request, acted on once the kernels are ready (a
        # second one raising inside Taichi's front end would leave it half built)
        def request(signum, _frame):
            stop.signum = stop.signum or signum

        previous = {s: signal.signal(s, request) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
        return
    if stop is None or not PROMPT_STOP or not main:
        try:
            yield
        except KeyboardInterrupt:
            SETUP_INTERRUPTED = True
            raise
        return
    previous = {s: signal.signal(s, signal.SIG_DFL) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextmanager
def _said_while_compiling(writer, state):
    """The output file says what a stop while the kernels compile or load leaves (a Ctrl-C
    then ends the process at once, ``_prompt_stop``: the file said 'running' ever after); the
    message it had comes back once the kernels are ready."""
    if writer is None:
        yield
        return
    before = writer.f.attrs.get("message", "running")
    writer.f.attrs["message"] = (
        "stopped while its kernels compiled or loaded, before its first step (nothing computed)"
        if state is None else f"stopped while its kernels loaded for the resume at step "
        f"{state.step} (the file holds the run up to that step)")
    writer.f.flush()
    yield
    writer.f.attrs["message"] = before


def checkpoint_every(model: Model) -> int:
    """Steps between checkpoints (0: none); checkpoints fall on multiples of it."""
    interval = model.case.run.output.checkpoint_interval_s
    return max(1, int(round(interval / model.hht.dt))) if interval > 0 else 0


def chunk_end(step: int, chunk: int, n_steps: int, every: int) -> int:
    """Where a chunk starting at ``step`` ends: after ``chunk`` steps, at the run's end or at
    the next checkpoint, whichever comes first."""
    end = min(step + chunk, n_steps)
    return min(end, (step // every + 1) * every) if every else end


@dataclass(eq=False)
class Results:
    """Histories of a run: the contact force at every time step, and samples every
    ``run.output.sample_spacing_m`` of travel (rounded to whole steps).

    ``samples`` (each an array over the samples; P pantographs; positions along the line in
    ``support_x``, ``dropper_x``, ``point_x``, ``strain_x``):

    ========================  ================  ============================================
    ``time``                  (n,) s
    ``position``              (n, P) m          each pantograph's position along the line
    ``contact_force``         (n, P) N          raw (unfiltered) contact force at the sample
    ``channel_force``         (n, P, 2) N       on each contact wire touched (overlaps)
    ``channel_section``       (n, P, 2)         the section of that wire (-1: none)
    ``head_height``           (n, P) m          0 at the contact wire's height at the supports
    ``levels``                (n, P, 3) m       each mass's displacement, the head first
    ``support_uplift``        (n, s) m          contact-wire uplift at each steady arm (each
                                                section's: an overlap's supports twice)
    ``point_displacement``    (n, k) m          requested wire points
    ``point_velocity``        (n, k) m/s
    ``point_acceleration``    (n, k) m/s^2
    ``dropper_force``         (n, d) N          requested droppers (0 when slack)
    ``dropper_slack``         (n, d)            1 where slack
    ``strain``                (n, j)            Eq. 18b strain of the contact wire
    ``slack_count``           (n,)              slack droppers in the whole line
    ``iterations``            (n,)              active-set iterations of the step
    ========================  ================  ============================================

    The contact force of every step is ``step_contact_force`` at ``step_time`` and
    ``step_position``; the statistics filter it (``filtered_contact_force``). Two results are
    equal (``==``) when their case and every history are the same bit for bit. ``model`` is
    the model that ran, ``model.case`` its ``Case`` (of a result file: rebuilt from the
    configuration the file stores; ``simulate(results.model.case)`` runs it again).
    """

    model: Model
    samples: dict[str, np.ndarray]
    step_contact_force: np.ndarray  #: (n_steps + 1, P)
    complete: bool = True
    message: str = "complete"  #: as in the result file: "complete", or why the run stopped
    wall_time_s: float = 0.0  #: whole run, setup and compilation included
    stepping_time_s: float = 0.0  #: time stepping only
    extras: dict = field(default_factory=dict)
    #: (P, supports) largest uplift of every support while each pantograph was the nearest (m)
    support_uplift_max: np.ndarray | None = None
    #: what ``simulate`` warned of as it ran (the values' plausibility, the stretch, contact
    #: loss...), in order: a script can read them (they reached only standard error, where no
    #: script could check them: a newcomer's trial); empty for a file read back
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:  # a misspelt column: a KeyError that lists the columns
        if not isinstance(self.samples, Samples):
            self.samples = Samples(self.samples)

    def __repr__(self) -> str:  # short: the model and the histories are not printed
        m = self.model
        state = "complete" if self.complete else f"incomplete: {self.message}"
        return (f"Results({m.case.run.name or m.case.source!r}: {m.n_pantographs} pantograph(s), "
                f"{len(self.step_contact_force)} steps of {m.hht.dt * 1e3:g} ms, "
                f"{len(self.samples.get('time', ()))} samples; {state})")

    def __eq__(self, other) -> bool:
        """The same case and the same histories bit for bit (wall times, the machine's thread
        counts and the case's ``source`` aside: a sweep's sample rerun from a run file of its
        own is the same run, as the sweep counts it)."""
        if not isinstance(other, Results):
            return NotImplemented
        mine, theirs = self.model.case.to_dict(), other.model.case.to_dict()
        mine.pop("source", None)
        theirs.pop("source", None)
        if mine != theirs or \
                (self.complete, self.message) != (other.complete, other.message) or \
                set(self.samples) != set(other.samples):
            return False
        return _same_array(self.step_contact_force, other.step_contact_force) and all(
            _same_array(self.samples[k], other.samples[k]) for k in self.samples)

    __hash__ = None  # (mutable histories)

    @property
    def step_time(self) -> np.ndarray:
        """Time of every step (s): (n_steps + 1,)."""
        return np.arange(len(self.step_contact_force)) * self.model.hht.dt

    @property
    def step_position(self) -> np.ndarray:
        """Each pantograph's position along the line at every step (m): (n_steps + 1, P)."""
        return self.model.pantograph_positions(self.step_time)

    @property
    def support_x(self) -> np.ndarray:
        """Position of each support of ``samples["support_uplift"]`` along the line (m),
        section after section (an overlap's supports once for each; ``support_section``)."""
        m = self.model
        return m.stations.x[m.support_cw // 4]

    @property
    def support_section(self) -> np.ndarray:
        """The tension section of each support of ``support_x``."""
        return support_sections(self.model)

    @property
    def dropper_x(self) -> np.ndarray:
        """Position of each recorded dropper (``samples["dropper_force"]``) along the line (m);
        their indices in the line are ``model.recorded_droppers``."""
        st, d = self.model.stations, self.model.recorded_droppers
        return st.x[st.dropper[d]] if len(d) else np.zeros(0)

    @property
    def point_x(self) -> np.ndarray:
        """Position of each requested wire point (``samples["point_*"]``) along the line (m)."""
        return np.array([p.x for p in self.model.probes], dtype=float)

    @property
    def strain_x(self) -> np.ndarray:
        """Position of each strain point (``samples["strain"]``) along the line (m)."""
        return np.array([p.x for p in self.model.strain_probes], dtype=float)

    def filtered_contact_force(self, nan_if_short: bool = False) -> np.ndarray:
        """Contact force of every step low-passed as the statistics are (0 to the analysis
        cut-off, zero phase, over the whole history): (n_steps + 1, P) N. A history too short
        to filter (a run stopped in its first steps) raises ``ShortHistory``, or with
        ``nan_if_short`` gives NaN, with a warning (plots and exports show what there is)."""
        try:
            return self._filtered().copy()
        except ShortHistory as exc:
            if not nan_if_short:
                raise
            if not self.__dict__.get("_short_told"):  # once per result, however many figures
                log.warning("no filtered force: %s", exc)
                self.__dict__["_short_told"] = True
            return np.full(self.step_contact_force.shape, np.nan)

    def _filtered(self) -> np.ndarray:
        """The low-passed force, filtered once per history: the statistics of the stretch, of
        every section and the file's filtered force all cut it (a 10 km run filtered its
        117 000 steps 86 times, 6 of its 14 s outside the stepping, measured)."""
        force = self.step_contact_force
        cached = self.__dict__.get("_filtered_cache")
        if cached is not None and cached[0] is force:
            return cached[1]
        m = self.model
        cutoff = m.case.run.analysis.filter_cutoff_Hz
        out = np.empty_like(force)
        try:
            for p in range(force.shape[1]):
                out[:, p] = lowpass(force[:, p], 1.0 / m.hht.dt, cutoff)
        except ValueError as exc:  # the filter's edges need more samples than there are
            if "too few to filter" not in str(exc):
                raise
            raise ShortHistory(f"the run holds {len(force)} time step(s), too few for the "
                               f"statistics' 0-{cutoff:g} Hz filter ({exc.args[0].split(': ')[-1]})"
                               ) from None
        self.__dict__["_filtered_cache"] = (force, out)
        return out

    def _uplift(self) -> np.ndarray:
        """The supports' uplift (samples, supports), or (streamed) the largest of each."""
        if self.support_uplift_max is not None:
            return self.support_uplift_max
        return self.samples["support_uplift"]

    def _uplift_of(self, p: int) -> np.ndarray:
        """``_uplift`` where pantograph ``p`` was the nearest to the support, -inf elsewhere."""
        if self.support_uplift_max is not None:
            return self.support_uplift_max[p][None, :]
        up = self.samples["support_uplift"]
        if self.model.n_pantographs == 1 or not len(up):
            return up
        cached = self.__dict__.get("_uplift_by_nearest")  # (once for every statistic asked)
        if cached is None or cached[0] is not up:
            cached = (up, uplift_by_nearest(up, self.samples["position"], self.support_x))
            self.__dict__["_uplift_by_nearest"] = cached
        return cached[1][p][None, :]

    def statistics(self, stretch: tuple[float, float] | None = None,
                   supports: slice | None = None, warn: bool = True) -> list[ContactStatistics]:
        """EN 50317 / EN 50367 statistics of every pantograph over the analysed stretch (or
        ``stretch``, from-to in m), uplift over the supports in it (or the ``supports``
        range of the line's intermediate supports: ``slice(3, 5)`` or ``(3, 5)``, supports 3
        and 4, or a list of indices). Of an incomplete run (``complete`` False: stopped,
        interrupted) they cover what was computed only, and say how much: ``covered_from_m``,
        ``covered_to_m`` and
        ``covered_percent`` (100 for a run that passed the stretch); ``warn`` False leaves
        unsaid that the run's pantographs covered part of ``stretch`` only."""
        m = self.model
        an = m.case.run.analysis
        t = self.step_time
        if stretch is not None:
            stretch = _checked_stretch(stretch, m, m.pantograph_positions(t), warn)
        sup_x = m.stations.x[m.support_cw // 4]
        if supports is not None:
            if isinstance(supports, tuple) and len(supports) in (2, 3) \
                    and all(isinstance(v, numbers.Integral) for v in supports):
                supports = slice(*supports)  # ((3, 5) raised 'too many indices': a trial)
            mask = np.zeros(len(sup_x), dtype=bool)
            try:
                mask[supports] = True
            except (IndexError, TypeError, ValueError):
                mask = None
            if mask is None or not mask.any():  # (a slice past the line's end selected no
                # support, and the uplift came back NaN without a word: a researcher's trial)
                raise InputError(f"supports = {supports!r}: expected a slice of the line's "
                                 f"{len(sup_x)} intermediate supports (slice(3, 5), or (3, 5)), "
                                 f"or their indices, 0-{len(sup_x) - 1}") from None
            sup_x = np.where(mask, sup_x, np.nan)
        out = []
        positions = m.pantograph_positions(t)
        filtered = self._filtered()
        for p in range(m.n_pantographs):
            pos = positions[:, p]
            out.append(contact_statistics(pos, self.step_contact_force[:, p], 1.0 / m.hht.dt,
                                          stretch or m.stretch, an.filter_cutoff_Hz, sup_x,
                                          self._uplift_of(p), m.panto_speed[p] * 3.6, an.supply,
                                          filtered=filtered[:, p]))
        return out

    def uplift_peak(self, stretch: tuple[float, float] | None = None,
                    supports: slice | None = None, pantograph: int | None = None
                    ) -> dict | None:
        """Where the contact wire rose most at a support of the analysed stretch (or
        ``stretch``; of the ``supports`` range of the line's intermediate supports only, as
        ``statistics`` takes it): ``uplift_mm``, the support's index (``support``) and position
        (``x_m``), and the pantograph nearest to it then (``pantograph``); None without a
        sampled support there. Its ``uplift_mm`` is the largest of ``statistics()``'s
        ``max_uplift_at_supports_mm``; with ``pantograph``, that pantograph's (a support's
        uplift counted for the pantograph nearest to it, as there)."""
        lo, hi = stretch or self.model.stretch
        x = self.support_x
        mask = (x >= lo) & (x <= hi)
        if supports is not None:
            chosen = np.zeros(len(x), dtype=bool)
            chosen[supports] = True
            mask &= chosen
        best = None
        for p in range(self.model.n_pantographs) if pantograph is None else (pantograph,):
            up = self._uplift_of(p)
            if not len(up) or not mask.any():
                continue
            peak = np.where(mask, up.max(axis=0), -np.inf)
            k = int(np.argmax(peak))
            if np.isfinite(peak[k]) and (best is None or peak[k] > best["uplift_mm"] / 1e3):
                best = {"uplift_mm": float(peak[k]) * 1e3, "support": k, "x_m": float(x[k]),
                        "pantograph": p}
        return best

    def uplift_by_pantograph(self) -> list[float]:
        """Largest contact-wire uplift (mm) at the supports of the analysed stretch, per
        pantograph: each sample of each support counts for the pantograph nearest to it (the
        EN 50318:2018 report's figures), as ``statistics()`` gives it."""
        return [s.max_uplift_at_supports_mm for s in self.statistics()]

    def section_statistics(self) -> list[list[ContactStatistics | None]]:
        """Statistics per tension section (its running stretch within the analysed one) for
        every pantograph: ``[section][pantograph]``, None where a pantograph has no sample."""
        m = self.model
        out = []
        for sec in m.sections:
            lo, hi = max(sec.service[0], m.stretch[0]), min(sec.service[1], m.stretch[1])
            row: list[ContactStatistics | None] = [None] * m.n_pantographs
            if hi > lo:
                try:
                    # (each section the run did not reach warned on its own, twice: a trial)
                    row = list(self.statistics((lo, hi), slice(*sec.supports), warn=False))
                except ValueError:  # a pantograph without a sample there
                    pass
            out.append(row)
        return out

    def overlap_handovers(self, samples=None) -> list[dict]:
        """What each overlap that meets the analysed stretch did with each pantograph, from
        the sampled (raw) forces on each wire. Per overlap of sections k and k + 1
        (``sections``, ``from_m``, ``to_m``: both wires' extent; ``counted``: the part of it in
        the analysed stretch, which every figure is of), per pantograph with a sample there:
        where it touched both wires (``both_from_m``, ``both_to_m``, None if never), the
        position from which on section k + 1's wire carries more than section k's
        (``handover_m``: past the last sample where it carried less, a light touch of the next
        wire early in the overlap aside; None if it never does), the largest and smallest
        total force and the share of samples without contact (``max_N``, ``min_N``,
        ``loss_percent``). ``samples``: the samples ``position``, ``channel_force`` and
        ``channel_section`` if the run kept none (``keep_samples=False``: from its file)."""
        # (a run's summary gave per-section statistics, nothing of the handover: a trial)
        m = self.model
        samples = self.samples if samples is None else samples
        if len(samples.get("position", ())) == 0:
            return []
        x = np.asarray(samples["position"])
        force = np.asarray(samples["channel_force"])
        section = np.asarray(samples["channel_section"])
        out = []
        for k in range(len(m.sections) - 1):
            lo, hi = m.sections[k + 1].x0, m.sections[k].x1
            c0, c1 = max(lo, m.stretch[0]), min(hi, m.stretch[1])
            if c1 <= c0:
                continue
            rows = []
            for p in range(m.n_pantographs):
                inside = (x[:, p] >= c0) & (x[:, p] <= c1)
                if not inside.any():
                    continue
                xp = x[inside, p]
                on = [np.where(section[inside, p] == j, force[inside, p], 0.0).sum(axis=1)
                      for j in (k, k + 1)]
                total = force[inside, p].sum(axis=1)
                both = (on[0] > 0.0) & (on[1] > 0.0)
                # (a sample without contact is no wire carrying more: a contact lost after
                # the old wire's last touch put the handover 23 m late, a trial)
                less = np.flatnonzero((on[1] <= on[0]) & (total > 0.0))
                after = less[-1] + 1 if len(less) else 0
                rows.append({
                    "pantograph": p,
                    "both_from_m": float(xp[both].min()) if both.any() else None,
                    "both_to_m": float(xp[both].max()) if both.any() else None,
                    "handover_m": float(xp[after]) if after < len(xp) else None,
                    "max_N": float(total.max()), "min_N": float(total.min()),
                    "loss_percent": 100.0 * float(np.mean(total <= 0.0))})
            out.append({"sections": (k, k + 1), "from_m": float(lo), "to_m": float(hi),
                        "counted": (float(c0), float(c1)), "pantographs": rows})
        return out


def _same_array(a, b) -> bool:
    """Equal shapes and values bit for bit (NaN where the other has NaN)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def _checked_stretch(stretch, m: Model, positions: np.ndarray,
                     warn: bool = True) -> tuple[float, float]:
    """A stretch asked of ``Results.statistics``: from < to, on the line; said where the run's
    pantographs did not cover it (the statistics are of the part they ran; a stretch beyond the
    line's end was cut to the run silently: a newcomer's trial)."""
    # InputError (a ValueError) as every refusal of the user's input (a script's 'except
    # InputError' missed these, and strings were taken: a researcher's trial)
    if isinstance(stretch, str) or not hasattr(stretch, "__len__") or len(stretch) != 2 \
            or any(isinstance(v, (bool, str)) or not isinstance(v, numbers.Real) for v in stretch):
        raise InputError(f"stretch = {stretch!r}: expected two numbers, from and to (m)")
    lo, hi = (float(v) for v in stretch)
    if not lo < hi:
        raise InputError(f"stretch = ({lo:g}, {hi:g}): expected from < to (m)")
    if lo < 0.0 or hi > m.length:
        raise InputError(f"stretch = ({lo:g}, {hi:g}): expected a stretch on the line, "
                         f"0-{m.length:g} m")
    shortest = min(min(sec.span_lengths()) for sec in m.case.line.sections)
    km = " (are its ends in km?)" if hi - lo < 0.1 * shortest else ""
    for p in range(positions.shape[1] if positions.ndim == 2 else 0):
        x = positions[:, p]
        inside = x[(x >= lo) & (x <= hi)]
        # (it said 'the part they ran', then 'no sample lies in the stretch'; a stretch from
        # where the run ended gave statistics of one sample: trials); the part of it the run
        # covers, not its samples' spread (a stretch of 0.12 m 'ran over 0 m of it only')
        covered = min(hi, float(x.max())) - max(lo, float(x.min())) if x.size else 0.0
        if x.size and covered < MIN_COVERED_SHARE * (hi - lo):
            ran = f"{float(x.min()):g}-{float(x.max()):g} m"
            raise InputError(f"stretch = ({lo:g}, {hi:g}): pantograph {p} ran {ran}, "
                             + ("not through it" if covered < 0.0 or not inside.size else
                                f"over {max(covered, 0.0):.3g} m of it only")
                             + f"; expected a stretch every pantograph ran through{km}")
        if x.size and inside.size < 2:  # (a stretch shorter than a step's travel)
            step = float(np.abs(np.diff(x)).max()) if len(x) > 1 else 0.0
            raise InputError(f"stretch = ({lo:g}, {hi:g}): {inside.size} contact-force sample of "
                             f"pantograph {p} lies in it (one every {step:.3g} m of travel); "
                             f"expected a stretch of many{km}")
    if warn and hi - lo < 0.1 * shortest:  # (0.3-0.42 gave 'statistics' of 2 samples, a trial)
        log.warning("stretch %g-%g m is shorter than a tenth of a span (%g m): its statistics "
                    "are of a few samples (are its ends in km?)", lo, hi, shortest)
    ran = (float(positions.min()), float(positions.max())) if positions.size else (0.0, 0.0)
    # (to a sample's travel: a run to 300 m samples last at 299.958 m, and its 'cover the part
    # they ran' sat beside a coverage of 100 %: a trial)
    gap = float(np.abs(np.diff(positions, axis=0)).max()) if len(positions) > 1 else 0.0
    if warn and (lo < ran[0] - gap or hi > ran[1] + gap):
        log.warning("stretch %g-%g m: the run's pantographs ran %g-%g m; the statistics cover "
                    "the part of it they ran", lo, hi, *ran)
    elif warn and positions.ndim == 2 and positions.size:  # (one of six pantographs ran over
        # 4 % of it, unsaid, where a single pantograph's run was said: a trial)
        part = [f"{p} ({max(lo, float(x.min())):.0f}-{min(hi, float(x.max())):.0f} m)"
                for p, x in enumerate(positions.T) if x.min() > lo + gap or x.max() < hi - gap]
        if part:
            log.warning("stretch %g-%g m: pantograph%s %s ran over part of it only; %s "
                        "statistics cover that part", lo, hi, "s" * (len(part) > 1),
                        ", ".join(part), "their" if len(part) > 1 else "its")
    return lo, hi


#: the least share of a stretch asked of ``Results.statistics`` a pantograph must run over
MIN_COVERED_SHARE = 0.01


class ShortHistory(ValueError):
    """A contact-force history too short for the statistics' filter (a run stopped early)."""


class _Recorder:
    """What a run keeps in memory: the samples (unless streaming only), the contact force of
    every step (needed by the statistics) and the running largest uplift of every support."""

    def __init__(self, model: Model, keep_samples: bool = True):
        self.model, self.keep = model, keep_samples
        self.rows: list[np.ndarray] = []
        self.forces: list[np.ndarray] = []
        cols = sample_columns(model)
        start = 0
        for name, width in cols.items():
            if name == "support_uplift":
                self.uplift = slice(start, start + width)
            elif name == "position":
                self.position = slice(start, start + width)
            start += width
        self.width = start
        # the largest uplift of each support while each pantograph was the nearest to it
        self.uplift_max = np.full((model.n_pantographs, len(model.support_cw)), -np.inf)
        self.support_x = model.stations.x[model.support_cw // 4]
        self.extras: dict = {}

    def add(self, rows: np.ndarray, forces: np.ndarray) -> None:
        if self.keep:
            self.rows.append(rows)
        self.forces.append(forces)
        if len(rows) and self.uplift_max.size:
            up = rows[:, self.uplift]
            if len(self.uplift_max) == 1:
                self.uplift_max[0] = np.maximum(self.uplift_max[0], up.max(axis=0))
                return
            np.maximum(self.uplift_max,
                       uplift_by_nearest(up, rows[:, self.position], self.support_x),
                       out=self.uplift_max)

    def results(self, complete: bool, message: str, wall: float, stepping: float) -> Results:
        m = self.model
        rows = np.concatenate(self.rows) if self.rows else np.zeros((0, self.width))
        forces = np.concatenate(self.forces) if self.forces else np.zeros((0, m.n_pantographs))
        message = message or ("complete" if complete else "stopped")  # as in the result file
        return Results(m, split_samples(m, rows), forces, complete, message, wall, stepping,
                       extras=dict(self.extras),
                       support_uplift_max=None if self.keep else self.uplift_max)


def _progress(total: int, enabled: bool, backend: str = "taichi", prompt_stop: bool = False,
              terminal: bool | None = None, title: str = ""):
    """The progress bar (None if not ``enabled``); ``prompt_stop``: a Ctrl-C while the kernels
    compile ends the process at once (``_prompt_stop``), which its first words say: it ended
    without a word, leaving a file behind (a newcomer's trial). ``terminal``: standard error
    is a terminal or a notebook (None: find out); if not, a ``LineProgress`` writes lines a log
    can hold instead of a bar redrawn with carriage returns, the first with ``title`` (the run
    and its file: a log cut short by a kill said which only at its end)."""
    if not enabled:
        return None
    # until the first chunk is done the kernels compile (a first run: 5-30 s) or load
    desc = STARTING_REFERENCE if backend != "taichi" else \
        STARTING_STOPPABLE if prompt_stop else STARTING
    if not (_stderr_is_terminal() if terminal is None else terminal):
        return LineProgress(total, desc, title=title)
    from tqdm import tqdm
    return tqdm(total=total, unit="step", leave=True, desc=desc)


def _stderr_is_terminal() -> bool:
    """Standard error shows a redrawn bar: a terminal, or a notebook (whose stream is none)."""
    import sys

    if "ipykernel" in sys.modules:
        return True
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):  # (no stream, or a closed one)
        return False


LINE_EVERY_S = 10.0  #: a log's progress: a line at most this often while stepping


class LineProgress:
    """A run's progress for a log or a pipe (standard error no terminal): its first words
    once, a line as the stepping begins (the kernels ready), a line at most every
    ``LINE_EVERY_S`` while stepping (steps done, time so far and left), and when it closes
    one with the steps done (unless the run was short and complete). A tqdm bar there wrote
    every redraw, carriage returns and all, into the file (a batch job's log held one line of
    7 kB).

    The part of tqdm's interface ``_run`` uses: ``n``, ``total``, ``desc``,
    ``set_description``, ``update``, ``close`` and ``restart_clock``."""

    def __init__(self, total: int, desc: str, stream=None, clock=None, title: str = ""):
        import sys
        import time

        self.total, self.desc, self.n = total, desc, 0
        self._stream = stream if stream is not None else sys.stderr
        self._clock = clock or time.monotonic
        self._t0 = self._last = self._clock()
        self._n0 = 0
        self._closed = False
        self._said = False  #: a line while stepping
        self._say(f"{title}: {desc} ..." if title else f"{desc} ...")

    def _say(self, text: str) -> None:
        try:
            print(text, file=self._stream, flush=True)
        except (OSError, ValueError):  # (a closed pipe: progress is never worth an error)
            pass

    def restart_clock(self) -> None:
        """Rates and times from now on (the first step's), not from the kernels' compile."""
        self._t0 = self._last = self._clock()
        self._n0 = self.n

    def set_description(self, desc: str, refresh: bool = True) -> None:
        """A new stage (the first chunk stepped: the kernels are ready), said once."""
        if desc != self.desc:
            self._say(f"{desc} ...")
        self.desc = desc

    def _line(self, now: float) -> str:
        spent, done = now - self._t0, self.n - self._n0
        text = (f"{self.desc}: {self.n} of {self.total} steps "
                f"({100.0 * self.n / max(self.total, 1):.0f} %), {spent:.1f} s")
        if 0 < done and self.n < self.total:
            text += f", about {spent / done * (self.total - self.n):.0f} s left"
        return text

    def update(self, steps: int) -> None:
        self.n += steps
        now = self._clock()
        if now - self._last >= LINE_EVERY_S and self.n < self.total:
            self._last, self._said = now, True
            self._say(self._line(now))

    def close(self) -> None:
        """The last line, where the lines before leave it untold (a short complete run has its
        summary: none): the steps done, without a time (its wall time, the files' writes in
        it, read as a second stepping time beside the summary's: a newcomer's trial)."""
        if self._closed:
            return
        self._closed = True
        if self._said or self.n < self.total:
            self._say(f"{self.desc}: {self.n} of {self.total} steps "
                      f"({100.0 * self.n / max(self.total, 1):.0f} %)")


STARTING = "compiling or loading kernels (a first run compiles: 5-30 s)"  #: before the first chunk
#: the same on the command line, where a Ctrl-C then ends the run at once
STARTING_STOPPABLE = ("compiling or loading kernels (first run 5-30 s; Ctrl-C ends the run at once, "
                      "without a word, before its first step: run --resume then starts it)")
# (what a stop then leaves is said before: nothing can print once it comes, and a Ctrl-C at 3 s
# ended the command in silence, a newcomer left guessing: a trial)
#: the reference backend's (no kernels; it steps at some 0.1x real time)
STARTING_REFERENCE = "starting (the reference backend: plain scipy, some 100 times slower)"

#: one line per run of the commands that make many (validate): INFO, shown by the command line
#: unless -q
progress_log = logging.getLogger("taichi_ocl.progress")


def simulate_noted(case: Case, output: str | Path | None = None) -> Results:
    """``simulate``, with a line on ``progress_log`` when the run is done (its name, any variant
    label, the time taken)."""
    import time

    t0 = time.perf_counter()
    results = simulate(case, output=output, overwrite=True)
    progress_log.info("  ran %s: %.1f s", case_label(case), time.perf_counter() - t0)
    return results


def case_label(case: Case) -> str:
    """The case's name (or its run file's stem), with a variant's label (``with_values``:
    'run.toml [irregularity.measured_shift_m=-12345]' titled a run 'run.toml [irregularity',
    the stem of a path cut at the key's dot: a trial)."""
    source, label = case.source, ""
    if source.endswith("]") and " [" in source:
        source, label = source.rsplit(" [", 1)
        label = " [" + label
    return (case.run.name or Path(source).stem) + label


def simulate(case: Case | Model | str | Path, *, output: str | Path | None = None,
             backend: str | None = None, progress: bool = False,
             chunk_steps: int | None = None, resume: bool = False,
             keep_samples: bool = True, stop: StopRequest | None = None,
             overwrite: bool = False) -> Results:
    """Run a case; stream the histories to ``output`` (HDF5) if given. ``backend``:
    ``"taichi"`` (fast) or ``"reference"`` (plain scipy); None: the case's ``solver.backend``.

    An existing ``output`` is refused (``InputError``: a finished result, an unfinished one to
    continue with ``resume=True``, or another file) unless ``overwrite=True``; a finished
    result is then kept until the new run completes, as on the command line.

    With ``resume=True``, ``output`` is an existing, unfinished result file: the case is rebuilt
    from the configuration it records and the run continues from its last checkpoint (from step
    0 if it stopped before the first). With ``keep_samples=False`` the samples go to the file
    only (memory does not grow with the line or the run: ``Results.samples`` is empty, the
    statistics are still computed). A ``stop`` request (``taichi_ocl.stop_on_signals``) ends
    the run at the end of a chunk with ``Interrupted``, its file checkpointed there; a run with
    an ``output`` in the main thread of a script that left Ctrl-C to Python does so on its own
    (a second Ctrl-C while it steps interrupts at once). ``Results.warnings`` holds what the run warned of, as
    standard error showed it.
    """
    _check_run_arguments(case, backend, resume)
    ours = logging.getLogger("taichi_ocl")
    said = _Said(echo=not ours.hasHandlers())
    from .config.notes import load_warnings  # (said as the case loaded: the screen showed them,
    said.messages += load_warnings(case.case if isinstance(case, Model) else case)  # the file
    # had none, a designer's trial)
    ours.addHandler(said)
    token = _SAID.set(said)
    try:
        with contextlib.ExitStack() as stack:
            if stop is None and output is not None and _ctrl_c_is_pythons():
                stop = stack.enter_context(stop_on_signals((signal.SIGINT,)))
                stop.prompt = False
            try:
                results = _simulate(case, output=output, backend=backend, progress=progress,
                                    chunk_steps=chunk_steps, resume=resume,
                                    keep_samples=keep_samples, stop=stop, overwrite=overwrite)
            except Interrupted as exc:
                if output is not None and exc.output is None:
                    exc.output = Path(output)
                raise
    finally:
        ours.removeHandler(said)
        _SAID.reset(token)
    results.warnings = tuple(dict.fromkeys(said.messages))
    return results


#: whether a run without a file says what its statistics call for (``tabulated_runs``)
_RESULT_WARNINGS: contextvars.ContextVar[bool] = contextvars.ContextVar("result_warnings",
                                                                        default=True)


@contextmanager
def tabulated_runs():
    """Runs without a file whose statistics a table shows (the paper's studies, a validation's
    variants) leave the contact-loss and uplift warnings unsaid: a moving mass leaving its
    beam is the study (eleven such warnings in one figure's)."""
    token = _RESULT_WARNINGS.set(False)
    try:
        yield
    finally:
        _RESULT_WARNINGS.reset(token)


#: the warnings of the run ``simulate`` runs in this context (its file stores them as it closes)
_SAID: contextvars.ContextVar[_Said | None] = contextvars.ContextVar("run_warnings", default=None)


#: the backends ``simulate`` takes (``solver.backend``'s choices)
BACKENDS = next(f.metadata.get("choices") for f in dataclasses.fields(SolverConfig)
                if f.name == "backend") or ("taichi", "reference")


def _check_run_arguments(case, backend, resume: bool) -> None:
    """What a script passes to ``simulate``: a case of a kind it takes, a backend by name (a
    misspelt backend ran the reference one and wrote a file nothing could read back; a Results
    object given for its case failed with an AttributeError: a researcher's trial)."""
    if backend is not None and backend not in BACKENDS:
        raise InputError(f"backend = {backend!r}: expected one of "
                         f"{', '.join(repr(b) for b in BACKENDS)} (or None: the case's "
                         "'solver.backend')")
    if case is None and resume:
        return
    if isinstance(case, Results):
        raise InputError("case = a Results object: expected a Case (load_case, with_values), a "
                         "Model or a run file's path; results.model.case is the case a result "
                         "ran, to run it again")
    if not isinstance(case, (Case, Model, str, Path)):
        raise InputError(f"case = {type(case).__name__} object: expected a Case (load_case, "
                         "with_values), a Model or a run file's path")


def _ctrl_c_is_pythons() -> bool:
    """In the main thread, with Python's own SIGINT handler: a run with a file may stop itself
    at a chunk's end on Ctrl-C, checkpointed there (a script's KeyboardInterrupt lost up to a
    checkpoint interval's steps, which the command line keeps: a researcher's trial)."""
    return threading.current_thread() is threading.main_thread() \
        and signal.getsignal(signal.SIGINT) is signal.default_int_handler


class _Said(logging.Handler):
    """The package's warnings while a run is simulated; ``echo``: also on standard error, as
    Python shows a warning nobody handles (this handler's presence hid them: a script's run
    said nothing, a researcher's trial)."""

    def __init__(self, echo: bool = False) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []
        self.echo = echo

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())
        if self.echo:
            print(record.getMessage(), file=sys.stderr)


def _simulate(case, *, output, backend, progress, chunk_steps, resume, keep_samples, stop,
              overwrite) -> Results:
    import time

    from .output import InputError, Writer, check_output, inspect

    if output is not None and not resume:
        check_output(output, overwrite=overwrite, python=True)
    state, earlier, restart, info = None, None, False, None
    if resume:
        if output is None:
            raise ValueError("resume needs the output file to continue")
        info = inspect(output)
        if info.complete:
            raise InputError(f"{output}: the run is already complete; nothing to resume")
        given = case
        case, backend_saved = Writer.stored_case(output)
        if given is not None:  # (it was ignored without a word: a newcomer's trial)
            _same_as_stored(given, case, output)
        backend = backend or backend_saved
        if backend != backend_saved:  # (the other backend past an overflow of the fast one's
            log.warning("%s: stepped so far with the %s backend; the rest with the %s one (the "
                        "file records both)", output, backend_saved, backend)  # active set)
        restart = not info.checkpoint_step  # none, or one of step 0: nothing computed yet
    if isinstance(case, (str, Path)):
        case = load_case(case)
    model = case if isinstance(case, Model) else build_model(case)
    for text in range_warnings(model):
        log.warning("%s: %s", shown_source(model.case.source), text)
    run = model.case.run
    backend = backend or run.solver.backend
    if backend != run.solver.backend and not resume:  # the configuration records the backend
        # that runs it (a reference run's said 'taichi': compare showed no row for it, a trial)
        run = dataclasses.replace(run, solver=dataclasses.replace(run.solver, backend=backend))
        model = dataclasses.replace(model, case=dataclasses.replace(model.case, run=run))
    chunk = chunk_steps or run.solver.steps_per_launch
    writer = None
    if resume and not restart:
        writer, state, earlier = Writer.reopen(output, model, backend)
        log.info("resuming %s at step %d", output, state.step)
    elif output is not None:
        if restart:
            log.warning("%s: no checkpoint yet (the run stopped before its first one): running it "
                        "again from step 0 with the configuration stored in the file", output,
                        extra={"recall": False, "restart_note": True})  # (of the file, not
            # of the results: not
            # recalled under them as one to read before using them, a newcomer's trial)
        writer = Writer(output, model, backend, replaces=info.replaces if restart else None)
    title = case_label(model.case) + (f" (to {output})" if output is not None else "")
    bar = _progress(model.n_steps, progress, backend,  # (as _prompt_stop acts: main thread)
                    prompt_stop=stop is not None and PROMPT_STOP and getattr(stop, "prompt", True)
                    and threading.current_thread() is threading.main_thread(), title=title)
    if bar is not None and state is not None:
        bar.update(state.step)
    t0 = time.perf_counter()
    rec = _Recorder(model, keep_samples or output is None)
    if earlier is not None:
        rec.add(*earlier)
    message, complete = "stopped by an unexpected error", False
    timing = {"stepping": 0.0}
    stepper = None
    try:
        with _prompt_stop(stop), _said_while_compiling(writer, state):
            stepper = (TaichiStepper if backend == "taichi" else ReferenceStepper)(
                [model], chunk, None if state is None else [state])
        if isinstance(stepper, ReferenceStepper):  # (the fast one's launches last 0.2 s)
            stepper.stop = stop
        lane = _Lane(model, writer, rec)
        _run(stepper, [lane], bar, timing, stop)
        message, complete = lane.message, not lane.message
    except KeyboardInterrupt as exc:
        name = exc.signal_name if isinstance(exc, Interrupted) else "SIGINT"
        message = f"interrupted by {name}"
        python = stop is None or not getattr(stop, "prompt", True)  # (a script's own stop)
        if python and writer is not None and hasattr(exc, "add_note"):  # (Python 3.11+)
            exc.add_note(f"taichi-ocl: the run so far is kept in {writer.path}; continue it "
                         f"with simulate(None, output={str(writer.path)!r}, resume=True)")
        raise
    except OSError as exc:  # the disk is full, the file system went away, ...
        message = f"could not write {output}: {exc.strerror or exc}"
        raise SimulationError(message) from None
    finally:
        if stepper is not None:  # (an interrupted part's too: a resumed run sums its parts')
            rec.extras.update(stepper.report())
        results = _finish(rec, complete, message, time.perf_counter() - t0, timing["stepping"],
                          writer, bar)
    if message:
        raise SimulationError(message)
    return results


def _same_as_stored(given, stored: Case, output) -> None:
    """A case given with ``resume=True`` must be the one the file records (InputError naming
    the first keys that differ otherwise)."""
    import json

    from .config.files import flatten
    from .output import InputError, _json_default

    if isinstance(given, (str, Path)):
        given = load_case(given)
    if isinstance(given, Model):
        given = given.case

    def flat(c: Case) -> dict:
        return flatten(json.loads(json.dumps({**c.to_dict(), "source": ""}, default=_json_default)))

    a, b = flat(given), flat(stored)
    differ = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    if differ:
        shown = ", ".join(f"{k}: {a.get(k)!r} given, {b.get(k)!r} in the file" for k in differ[:3])
        more = f" and {len(differ) - 3} more" if len(differ) > 3 else ""
        raise InputError(f"{output}: resume=True continues the configuration the file records, "
                         f"and the case given differs ({shown}{more}); expected None as the case "
                         "(or this file's own), or overwrite=True to run the given case afresh")


def _finish(rec: _Recorder, complete: bool, message: str, wall: float, stepping: float, writer,
            bar=None) -> Results:
    """Results of a run (complete or not); statistics and the closing of its output file."""
    if bar is not None:
        bar.close()
    results = rec.results(complete, message, wall, stepping)
    if writer is not None:
        try:
            _close_output(rec, results, complete, message, wall, writer)
        except OSError as exc:  # e.g. the disk is still full: what was flushed stays valid
            log.error("%s could not be closed cleanly (%s); it holds every step up to the last "
                      "flush", writer.path, exc)
    elif complete and _RESULT_WARNINGS.get():  # without a file, the same warnings (a script's
        # run with 95 % contact loss said nothing of it, where the command line did: a trial)
        try:
            _result_warnings(rec.model, results.statistics())
        except ValueError:  # (no statistics: said when they are asked for)
            pass
    return results


def _result_warnings(model: Model, stats) -> None:
    """What a finished run's statistics call for: a contact loss above
    CONTACT_LOSS_WARNING_PERCENT, an uplift at a support beyond the model's reach."""
    for p, s in enumerate(stats or []):
        if s.contact_loss_percent > CONTACT_LOSS_WARNING_PERCENT:
            log.warning("%s: pantograph %d loses contact %.2f %% of the time in the "
                        "analysed stretch", shown_source(model.case.source), p,
                        s.contact_loss_percent, extra={"contact_loss": True})
    height = min(sec.system_height_m for sec in model.case.line.sections)
    lifted = [(p, s.max_uplift_at_supports_mm) for p, s in enumerate(stats or [])
              if s.max_uplift_at_supports_mm > 1e3 * UPLIFT_WARNING_SHARE * height]
    if lifted:  # (77 m of uplift under an aerodynamic force 1000 times too large ran
        p, up = max(lifted, key=lambda pu: pu[1])  # without a word: a pantograph maker)
        log.warning("%s: pantograph %d lifts the contact wire %.0f mm at a support, beyond "
                    "half the system height (%g m): the model (small motions, the "
                    "messenger wire above) does not hold there; check its static and "
                    "aerodynamic forces", shown_source(model.case.source), p, up, height)


def _close_output(rec: _Recorder, results: Results, complete: bool, message: str, wall: float,
                  writer) -> None:
    """Statistics, scheduling report and the final marks of a run's output file."""
    from .output import THREAD_COUNTS

    model = rec.model
    stats, per_section = None, None
    if complete:
        try:
            stats = results.statistics()
            per_section = results.section_statistics() if len(model.sections) > 1 else None
        except ValueError as exc:
            log.warning("statistics not computed: %s", exc)
        try:  # the force the statistics are computed from, for plots and exports
            filtered = results.filtered_contact_force()
            writer.put("pantographs/step_contact_force_filtered", filtered)  # (a resumed file
            # holds the first part's)
        except ValueError as exc:  # a history too short to filter
            log.warning("filtered contact force not stored: %s", exc)
        _result_warnings(model, stats)
    frozen = rec.extras.get("frozen_sections")
    if frozen is not None:  # when each section was last frozen (-1: stepped to the end)
        at = np.full(len(model.sections), -1.0)
        for k, step in frozen.items():
            at[k] = step * model.hht.dt
        writer.put("sections/frozen_at_s", at)
        writer.f["sections"].attrs["section_steps"] = int(rec.extras["section_steps"])
        writer.f["sections"].attrs["row_steps"] = float(rec.extras["row_steps"])
    if "threads" in rec.extras:
        writer.f.attrs["step_threads"] = int(rec.extras["threads"])
    for key in THREAD_COUNTS:
        if key in rec.extras:
            writer.f.attrs[key] = int(rec.extras[key]) + writer.counts_before.get(key, 0)
    said = _SAID.get()
    if said is not None:  # (read_results gives them back: a sweep's files read later said
        # nothing of a 95 % contact loss, a researcher's trial)
        import json

        writer.f.attrs["warnings"] = json.dumps(list(dict.fromkeys(said.messages)))
    writer.close(complete, message, stats, wall, per_section)


@dataclass
class _Lane:
    """Bookkeeping of one lane of a batched run."""

    model: Model
    writer: object
    rec: _Recorder
    message: str = ""
    checkpointed: int = -1  #: the step of the lane's last checkpoint in this process

    @property
    def every(self) -> int:
        return checkpoint_every(self.model)


def simulate_batch(cases: list[Case | Model | str | Path], *,
                   outputs: list[str | Path | None] | None = None, chunk_steps: int | None = None,
                   progress: bool = False, keep_samples: bool = True,
                   overwrite: bool = False, stop: StopRequest | None = None) -> list[Results]:
    """Run cases that share the catenary and the time step as lanes of one Taichi kernel
    (existing outputs: as ``simulate``'s ``overwrite``; ``stop``: as ``simulate``'s, for every
    lane still stepping, and with outputs a script's Ctrl-C stops them as ``simulate``'s).

    The lanes share D0's factor and the dropper columns and run on the CPU's threads. Each
    lane has its own output file, checkpoints and end; a lane stopped by numerical trouble
    keeps what it computed (its ``Results.message`` says why) and the others go on.
    """
    if stop is None and outputs is not None and any(o is not None for o in outputs) \
            and _ctrl_c_is_pythons():  # (as simulate's: its lanes checkpointed where they stop)
        with stop_on_signals((signal.SIGINT,)) as own:
            own.prompt = False
            return simulate_batch(cases, outputs=outputs, chunk_steps=chunk_steps,
                                  progress=progress, keep_samples=keep_samples,
                                  overwrite=overwrite, stop=own)
    import time

    from .output import Writer, check_output
    from .taichi_solver import shared_signature

    if isinstance(cases, (Case, Model, str, Path, Results)):  # (a TypeError: not iterable)
        raise InputError(f"cases = one {type(cases).__name__}: expected a list of cases (one a "
                         "lane), e.g. [case] or [with_values(case, ...) for ...]")
    for c in cases:
        _check_run_arguments(c, None, False)
    models = [c if isinstance(c, Model) else build_model(load_case(c) if isinstance(c, (str, Path))
                                                          else c) for c in cases]
    if not models:
        return []
    sig = shared_signature(models[0])
    for i, m in enumerate(models[1:], 1):
        if shared_signature(m) != sig:
            raise InputError(f"case {i} ({m.case.source}) does not share the catenary, time step "
                             f"and outputs of case 0 ({models[0].case.source}); run it apart")
    outputs = list(outputs) if outputs is not None else [None] * len(models)
    if len(outputs) != len(models):
        raise InputError(f"{len(outputs)} outputs for {len(models)} cases")
    for o in outputs:
        if o is not None:
            check_output(o, overwrite=overwrite, python=True)
    for m in models:
        for text in range_warnings(m):
            log.warning("%s: %s", shown_source(m.case.source), text)
    chunk = chunk_steps or models[0].case.run.solver.steps_per_launch
    lanes = [_Lane(m, Writer(o, m, "taichi") if o is not None else None,
                   _Recorder(m, keep_samples or o is None))
             for m, o in zip(models, outputs, strict=True)]
    bar = _progress(sum(m.n_steps for m in models), progress)
    t0 = time.perf_counter()
    timing = {"stepping": 0.0}
    stepper = None
    try:
        stepper = TaichiStepper(models, chunk, None)
        _run(stepper, lanes, bar, timing, stop)
        for i, lane in enumerate(lanes):
            lane.rec.extras.update(stepper.report(i))
    except BaseException as exc:
        why = f"interrupted by {exc.signal_name}" if isinstance(exc, Interrupted) else "interrupted"
        for i, lane in enumerate(lanes):  # (a lane already at its end stays complete)
            if stepper is None or stepper.lane_step(i) < lane.model.n_steps:
                lane.message = lane.message or why
        raise
    finally:
        wall = time.perf_counter() - t0
        if bar is not None:
            bar.close()
        results = [_finish(ln.rec, not ln.message, ln.message, wall, timing["stepping"],
                           ln.writer) for ln in lanes]
    for r in results:
        if not r.complete:
            log.error("%s: %s", r.model.case.source, r.message)
    return results


class Stepper(Protocol):
    """What the chunk loop asks of a stepper of one lane or many: ``TaichiStepper`` (the fast
    kernel, any number of lanes) and ``ReferenceStepper`` (the plain scipy path, one lane)."""

    chunk: int  #: most steps one call advances

    def lane_step(self, lane: int) -> int: ...

    def lane_error(self, lane: int) -> tuple[StepError, int]: ...

    def stop_lane(self, lane: int) -> None: ...

    def initial_samples(self) -> list[tuple[np.ndarray, np.ndarray]]: ...

    def advance_lanes(self, n: int) -> list[tuple[np.ndarray, np.ndarray]]: ...

    def state(self, lane: int = 0) -> State: ...

    def states(self, lanes: list[int]) -> list[State]: ...

    def report(self, lane: int = 0) -> dict: ...


def _run(stepper: Stepper, lanes: list[_Lane], bar, timing: dict,
         stop: StopRequest | None = None) -> None:
    """The one chunk loop, for one lane and for many, on either stepper: advance, stream,
    checkpoint, check. A lane in trouble stops alone (its ``message`` says why). Chunks end at
    every lane's checkpoint times, so checkpoints follow output.checkpoint_interval_s exactly."""
    global CLEAN_STOP
    import time

    if isinstance(bar, LineProgress):  # its clock from the first step on: its rate and the
        bar.restart_clock()  # time left would count the kernels' compile otherwise
    elif bar is not None:
        bar.start_t = bar.last_print_t = time.time()  # (tqdm's own timer is time.time)
        bar.last_print_n = bar.n
    if any(stepper.lane_step(i) == 0 for i in range(len(lanes))):
        for i, (lane, (r, f)) in enumerate(zip(lanes, stepper.initial_samples(), strict=True)):
            if stepper.lane_step(i) == 0:
                lane.rec.add(r, f)
                if lane.writer is not None:
                    lane.writer.append(r, f)

    def running(i: int) -> bool:
        return not lanes[i].message and stepper.lane_step(i) < lanes[i].model.n_steps

    while any(running(i) for i in range(len(lanes))):
        if PAUSED.is_set():
            _wait_while_paused(stop)
        if stop is not None and stop.signum:
            _checkpoint(stepper, lanes, [i for i in range(len(lanes)) if running(i)])
            CLEAN_STOP = True  # (a stop acted on here cuts nothing short)
            raise Interrupted(stop.signum)
        first = [stepper.lane_step(i) for i in range(len(lanes))]
        n = min(chunk_end(first[i], stepper.chunk, ln.model.n_steps, ln.every) - first[i]
                for i, ln in enumerate(lanes) if running(i))
        t0 = time.perf_counter()
        chunks = stepper.advance_lanes(n)
        timing["stepping"] += time.perf_counter() - t0
        due = []  # lanes whose checkpoint falls here
        for i, (lane, (r, f)) in enumerate(zip(lanes, chunks, strict=True)):
            if lane.message or (len(f) == 0 and len(r) == 0):
                continue
            lane.rec.add(r, f)
            if bar is not None:
                if bar.desc in (STARTING, STARTING_STOPPABLE, STARTING_REFERENCE):
                    bar.set_description("simulating", refresh=False)
                bar.update(len(f))
            lane.message = _check(lane.model, stepper.lane_error(i), r, f, first[i])
            if lane.message:
                stepper.stop_lane(i)
            step = stepper.lane_step(i)
            if lane.writer is not None:
                lane.writer.append(r, f)
                if lane.every and not lane.message and (
                        step % lane.every == 0 or step == lane.model.n_steps):
                    due.append(i)
        _checkpoint(stepper, lanes, due)


def _checkpoint(stepper: Stepper, lanes: list[_Lane], which: list[int]) -> None:
    """Checkpoint lanes ``which`` that write a file with checkpoints, unless their last one is
    of this step or they have not stepped yet: at their checkpoint times, and where a stop
    request ends the run (so that Ctrl-C or SIGTERM loses no step already computed, whatever the
    interval; a lane stopped before its first step has nothing to keep, and its resume runs
    from step 0, writing its initial sample once). The states in one download (each lane's
    alone read every lane's: 12 lanes, 12x)."""
    which = [i for i in which if lanes[i].writer is not None and lanes[i].every
             and not lanes[i].message and stepper.lane_step(i) > 0
             and lanes[i].checkpointed != stepper.lane_step(i)]
    for i, st in zip(which, stepper.states(which) if which else [], strict=True):
        lanes[i].writer.checkpoint(st)
        lanes[i].checkpointed = st.step


class TaichiStepper:
    """The fast path, for one lane or a batch of lanes that share the catenary."""

    def __init__(self, models: list[Model], chunk: int, states: list[State] | None):
        from . import runtime
        from .taichi_solver import make_solver

        runtime.init()
        self.solver = make_solver(models, chunk, states)
        self.solver.advance_lanes(0)  # compiles the step kernel outside the timed stepping
        self.chunk = chunk

    def lane_step(self, lane: int) -> int:
        return self.solver.lane_step(lane)

    def lane_error(self, lane: int) -> tuple[StepError, int]:
        return self.solver.lane_error(lane)

    def stop_lane(self, lane: int) -> None:
        self.solver.stop_lane(lane)

    def initial_samples(self):
        return self.solver.initial_samples()

    def advance_lanes(self, n: int):
        return self.solver.advance_lanes(n)

    def state(self, lane: int = 0) -> State:
        return self.solver.state(lane)

    def states(self, lanes: list[int]) -> list[State]:
        return self.solver.states(lanes)

    def report(self, lane: int = 0) -> dict:
        """How the sections were scheduled (frozen sections, section-steps and row-steps done),
        how many threads the step could use, how many steps ran on one and on two (``threads``
        module) and how many sections read an identical one's matrices."""
        return {"frozen_sections": self.solver.frozen_sections(lane),
                "section_steps": self.solver.section_steps(lane),
                "row_steps": self.solver.row_steps(lane),
                "threads": 2 if self.solver.split else 1,
                **self.solver.thread_choice.report(),
                "shared_sections": self.solver.shared_sections}


class ReferenceStepper:
    """The plain scipy path: one lane."""

    def __init__(self, models: list[Model], chunk: int, states: list[State] | None):
        if len(models) != 1:
            raise ValueError("the reference stepper runs one case at a time")
        self.model, self.chunk = models[0], chunk
        self._state = reference.initial_state(self.model) if states is None else states[0]
        self._error = (StepError.NONE, -1)
        self.stop: StopRequest | None = None  #: a stop request ends a chunk at the next step

    def lane_step(self, lane: int = 0) -> int:
        return self._state.step

    def lane_error(self, lane: int = 0) -> tuple[StepError, int]:
        return self._error

    def stop_lane(self, lane: int = 0) -> None:
        self._error = (StepError.STOPPED, self._state.step)

    def initial_samples(self):
        m, s = self.model, self._state
        return [(sample_row(m, s)[None],
                 reference.contact_forces(m, s.v, s.flags, s.step * m.hht.dt)[None])]

    def advance_lanes(self, n: int):
        m = self.model
        rows, forces = [], []
        for _ in range(n):  # a chunk takes some 10-20 s here: a Ctrl-C waited that long
            if PAUSED.is_set():
                _wait_while_paused(self.stop)
            if self.stop is not None and self.stop.signum:
                break
            self._state = reference.step(m, self._state)
            s = self._state
            forces.append(reference.contact_forces(m, s.v, s.flags, s.step * m.hht.dt))
            if s.step % m.sample_every == 0:
                rows.append(sample_row(m, s))
        width = sum(sample_columns(m).values())
        return [(np.array(rows).reshape(len(rows), width),
                 np.array(forces).reshape(len(forces), m.n_pantographs))]

    def state(self, lane: int = 0) -> State:
        return self._state

    def states(self, lanes: list[int]) -> list[State]:
        return [self._state for _ in lanes]

    def report(self, lane: int = 0) -> dict:
        n = len(self.model.sections)
        return {"frozen_sections": {}, "section_steps": n * self._state.step,
                "row_steps": float(self.model.n_catenary * self._state.step), "threads": 1,
                "shared_sections": 0}


#: a support uplift above this share of the system height is warned of as beyond the model
UPLIFT_WARNING_SHARE = 0.5
#: the default of 'solver.max_iterations' (``config.run``)
MAX_ITERATIONS_DEFAULT = next(f.default for f in dataclasses.fields(SolverConfig)
                              if f.name == "max_iterations")


def _check(model: Model, error: tuple[StepError, int], rows: np.ndarray, forces: np.ndarray,
           first_step: int = 0) -> str:
    """Message describing numerical trouble in the last chunk, or ''."""
    code, step = error
    if code in (StepError.TOO_MANY_SLACK, StepError.TOO_MANY_CONTACTS):
        what = ("slack droppers" if code == StepError.TOO_MANY_SLACK
                else "contacting pantograph channels (beside the slack droppers)")
        return (f"more {what} at once than the fast solver's active set holds ({MAX_ACTIVE} "
                f"in all) at t = {step * model.hht.dt:.4f} s; run with --backend reference")
    if code == StepError.NOT_SETTLED:
        t = step * model.hht.dt
        x = model.pantograph_positions(t)[0]
        default = model.max_iterations < MAX_ITERATIONS_DEFAULT  # (lowered: the key is the cause)
        fix = (f"raise 'solver.max_iterations' (= {model.max_iterations}; the default is "
               f"{MAX_ITERATIONS_DEFAULT}; most steps take 1 or 2)" if default else
               f"raise 'solver.max_iterations' (= {model.max_iterations}) or reduce the time step "
               "('solver.time_step_s')")
        return (f"dropper/contact states did not settle within {model.max_iterations} iterations "
                f"at t = {t:.4f} s, leading pantograph at x = {x:.2f} m; {fix}")
    if code == StepError.UNSTEPPED_CONTACT:
        return (f"a pantograph touched the contact wire of a tension section that was not being "
                f"stepped at t = {step * model.hht.dt:.4f} s (its head rose more than the reach "
                f"margin in one step); run with run.solver.schedule_sections = false")
    if not (np.all(np.isfinite(rows)) and np.all(np.isfinite(forces))):
        bad = np.flatnonzero(~np.all(np.isfinite(forces), axis=1))
        step = first_step + (int(bad[0]) + 1 if len(bad) else len(forces))
        t = step * model.hht.dt
        x = model.pantograph_positions(t)[0]
        return (f"the solution diverged (NaN or overflow) by t = {t:.4f} s, leading pantograph "
                f"at x = {x:.2f} m; check the loads, stiffnesses and the time step")
    return ""
