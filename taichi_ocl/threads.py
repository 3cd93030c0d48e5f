"""How many threads one lane's step runs on: chosen launch by launch, from measured times.

The two-thread step (the halves of every stepped section swept at once) has each thread wait
in a spin loop for the other's word that the data it needs are ready. On an idle machine that
is 1.5-2x faster than one thread; when another process wants a core, a descheduled partner
leaves the other thread spinning for whole scheduler time slices, and the step becomes 10-45x
slower. Both paths give the same results bit for bit, so the choice can change between any two
steps; this module makes it.

* The step kernel gives up two threads by itself: a wait that spins for longer than
  ``SPIN_YIELD`` polls (about 1.7 ms here: far more than any wait between the halves of a
  step, less than the time slices a partner loses its core for) makes the kernel return at
  the next step boundary.
* ``ThreadChoice`` then runs on one thread if other processes keep a core busy
  (``CoreLoad``: the machine's busy time from ``/proc/stat`` less our own), or after
  ``STALLS`` launches given up in a row, and tries two again after a back-off that doubles
  while the tries fail, and only once the other processes leave a core free. A launch given
  up on an otherwise idle machine (a stall of the host, measured a few times a minute here)
  is simply run again on two threads.
* While two threads run, one launch in every ``REFRESH_S`` runs on one thread, so the two rates
  are compared on the work of the moment; two threads are kept only while they are faster.

Launches last about ``LAUNCH_S`` (0.2 s on two threads, 0.05 s on one), so the choice follows
the load within a fraction of a second; a launch costs some 0.1 ms of Python and kernel calls,
and a launch given up costs its first step. ``adaptive = False`` keeps two threads always.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

SPIN_YIELD = 1 << 17  #: polls of a wait (13 ns each, measured: 1.7 ms) before two threads give up,
#: from the second step of a launch on
LAUNCH_S = {1: 0.05, 2: 0.2}  #: wall time aimed at per launch on one thread, on two: a launch
#: on two threads after a pause of the second starts with a stall of 10-20 ms (the idle core's
#: wake-up, measured on this virtual machine), which a longer launch makes small
FIRST_STEPS = 128  #: steps of the first launch on one thread, before any timing
SPEEDUP_GUESS = 1.5  #: two threads' speed-up assumed for the length of their first launch
BACKOFF_S = (0.2, 3.2)  #: first and longest wait before two threads are tried again
REFRESH_S = 3.0  #: with two threads, a one-thread launch this often keeps the comparison fresh
FASTER = 1.0  #: two threads are kept while their step is faster than one thread's
BUSY_CORES = 0.5  #: other processes using more than this leave no core for a second thread
LOAD_WINDOW_S = 0.2  #: the other processes' load is averaged over windows this long
STALLS = 2  #: launches given up in a row on an otherwise idle machine before one thread is used


def _cpu_busy_seconds() -> float | None:
    """Busy CPU time of the whole machine since boot (s), or None where /proc/stat is absent."""
    try:
        with open("/proc/stat", "rb") as f:
            fields = f.readline().split()[1:]
    except OSError:
        return None
    ticks = [int(x) for x in fields]
    idle = ticks[3] + (ticks[4] if len(ticks) > 4 else 0)  # idle + iowait
    guest = sum(ticks[8:10]) if len(ticks) > 9 else 0  # already counted in user and nice
    return (sum(ticks) - idle - guest) / os.sysconf("SC_CLK_TCK")


def _own_cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system


@dataclass
class CoreLoad:
    """The cores other processes keep busy (steal time included), over windows of at least
    ``window_s`` (``/proc/stat`` counts in 10 ms ticks, so shorter windows are too coarse)."""

    window_s: float = LOAD_WINDOW_S
    _last: tuple[float, float, float] | None = None
    _value: float = 0.0

    def __post_init__(self) -> None:
        self._last = self._reading()

    @staticmethod
    def _reading() -> tuple[float, float, float] | None:
        busy = _cpu_busy_seconds()
        return None if busy is None else (time.perf_counter(), busy, _own_cpu_seconds())

    def others_busy_cores(self) -> float:
        """Average cores busy with other processes over the last full window (0 where
        unknown); a window is closed, and the next begun, once ``window_s`` has passed."""
        now = self._reading()
        if now is None or self._last is None:
            return 0.0
        span = now[0] - self._last[0]
        if span >= self.window_s:
            self._value = max(0.0, ((now[1] - self._last[1]) - (now[2] - self._last[2])) / span)
            self._last = now
        return self._value


_PROCESS_LOAD: CoreLoad | None = None


def process_load() -> CoreLoad:
    """The process's one ``CoreLoad``: its windows run on across runs, so a run started right
    after another (a sweep, a script) knows the load from its first launch."""
    global _PROCESS_LOAD
    if _PROCESS_LOAD is None:
        _PROCESS_LOAD = CoreLoad()
    return _PROCESS_LOAD


@dataclass
class ThreadChoice:
    """Chooses the threads (1 or 2) and the length of each launch of a one-lane step.

    ``allowed``: two threads may be used at all (one lane, a runtime with two threads, not
    ``run.solver.threads = 1``). ``adaptive = False`` always uses two when allowed (as the
    benchmarks do to time each path).
    """

    allowed: bool
    adaptive: bool = True
    clock: object = time.perf_counter
    load: CoreLoad | None = None
    step_s: dict = field(default_factory=dict)  #: threads -> (seconds per step, when measured)
    mode: int = 1  #: the threads in use; a try of two starts from one
    next_try: float = 0.0  #: when two threads may be tried (again)
    backoff: float = BACKOFF_S[0]
    steps: dict = field(default_factory=lambda: {1: 0, 2: 0})  #: steps done on 1 and 2 threads
    yields: int = 0  #: launches two threads gave up (a partner thread lost its core)
    stalls: int = 0  #: of them, in a row

    def __post_init__(self) -> None:
        if self.allowed and self.adaptive and self.load is None:
            self.load = process_load()

    def launch(self, remaining: int) -> tuple[int, int]:
        """(threads, steps) of the next launch, at most ``remaining`` steps."""
        if not self.allowed:
            return 1, remaining
        if not self.adaptive:
            return 2, remaining
        now = self.clock()
        threads = self.mode
        if self.mode == 2 and now - self.step_s.get(1, (0.0, -1e9))[1] > REFRESH_S:
            threads = 1  # a fresh one-thread rate to compare with
        elif self.mode == 1 and now >= self.next_try:
            if self.load is None or self.load.others_busy_cores() < BUSY_CORES:
                threads = 2
            else:  # the other processes take a core: look again later
                self.next_try = now + self.backoff
        per_step = self.step_s.get(threads, (None, 0.0))[0]
        one = self.step_s.get(1, (None, 0.0))[0]
        if per_step is None and threads == 2 and one is not None:
            per_step = one / SPEEDUP_GUESS
        steps = FIRST_STEPS if per_step is None else max(FIRST_STEPS,
                                                         int(LAUNCH_S[threads] / per_step))
        if remaining - steps < max(FIRST_STEPS, steps // 4):  # no short launch left over: two
            steps = remaining  # threads' last 21 steps of a chunk, timed with the 10-20 ms
        return threads, min(remaining, steps)  # wake-up in them, sent a run to one thread

    def record(self, threads: int, steps: int, seconds: float, gave_up: bool) -> None:
        """What a launch did: its threads, the steps it took and their wall time; ``gave_up``:
        two threads returned early because a wait spun too long."""
        self.steps[threads] += steps
        if not (self.allowed and self.adaptive):
            return
        now = self.clock()
        busy = self.load.others_busy_cores() if self.load is not None else 0.0
        if gave_up:
            self.yields += 1
            self.stalls += 1
            if busy >= BUSY_CORES or self.stalls >= STALLS:
                self._fall_back(now)  # another process holds a core: one thread, try later
            return  # else a stall of an idle machine (the host's own work): two threads again
        self.stalls = 0
        if steps > 0:
            self.step_s[threads] = (seconds / steps, now)
        one, two = self.step_s.get(1), self.step_s.get(2)
        if one is not None and two is not None and two[0] > FASTER * one[0]:
            if threads == 2 or self.mode == 2:
                self._fall_back(now)  # two threads lose to one: a busy machine, or little work
        elif threads == 2:
            self.mode, self.backoff = 2, BACKOFF_S[0]

    def _fall_back(self, now: float) -> None:
        """One thread from now; two are tried again after the back-off, which doubles with
        every try that fails."""
        if self.mode == 1:
            self.backoff = min(2.0 * self.backoff, BACKOFF_S[1])
        self.mode = 1
        self.next_try = now + self.backoff

    def report(self) -> dict:
        """Steps done on one and on two threads, and the launches two threads gave up."""
        return {"steps_one_thread": self.steps[1], "steps_two_threads": self.steps[2],
                "two_thread_yields": self.yields}
