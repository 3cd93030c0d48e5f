"""How many threads one lane's step runs on: chosen launch by launch, from measured times.

The two-thread step (the halves of every stepped section swept at once) waits at spin
barriers. On an idle machine that is 1.5-2x faster than one thread; when another process
wants a core, a descheduled partner leaves the other thread spinning for whole scheduler time
slices, and the step becomes 10-45x slower. Both paths give the same results bit for bit, so
the choice can change between any two steps; this module makes it.

* The step kernel gives up two threads by itself: a barrier that spins for longer than
  ``SPIN_YIELD`` polls (about 0.4 ms here, far more than any wait between the halves of a
  step, far less than a time slice) makes the kernel return at the next step boundary.
* ``ThreadChoice`` then runs on one thread and tries two again after a back-off that doubles
  while the tries fail, and only once the other processes leave a core free
  (``others_busy_cores``: the machine's busy time from ``/proc/stat`` less our own).
* While two threads run, one launch in every ``REFRESH_S`` runs on one thread, so the two rates
  are compared on the work of the moment; two threads are kept only while they are faster.

Launches last about ``LAUNCH_S`` so that the choice follows the load within a fraction of a
second; a launch costs some 0.1 ms, so that is 0.3 % of the stepping.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

SPIN_YIELD = 1 << 15  #: barrier polls (13 ns each, measured) after which two threads give up
LAUNCH_S = 0.04  #: wall time aimed at per kernel launch
FIRST_STEPS = 32  #: steps of the first launch in a mode, before any timing
BACKOFF_S = (0.2, 3.2)  #: first and longest wait before two threads are tried again
REFRESH_S = 2.0  #: with two threads, a one-thread launch this often keeps the comparison fresh
FASTER = 0.95  #: two threads are kept while their step takes less than this share of one's
BUSY_CORES = 0.5  #: other processes using more than this leave no core for a second thread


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
    """The cores other processes kept busy since the last reading (steal time included)."""

    _last: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        self.others_busy_cores()

    def others_busy_cores(self) -> float:
        """Average cores busy with other processes since the last call (0 where unknown)."""
        busy = _cpu_busy_seconds()
        if busy is None:
            return 0.0
        now = (time.perf_counter(), busy, _own_cpu_seconds())
        last, self._last = self._last, now
        if last is None or now[0] - last[0] <= 0.0:
            return 0.0
        return max(0.0, ((now[1] - last[1]) - (now[2] - last[2])) / (now[0] - last[0]))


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

    def __post_init__(self) -> None:
        if self.allowed and self.adaptive and self.load is None:
            self.load = CoreLoad()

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
        steps = FIRST_STEPS if per_step is None else max(FIRST_STEPS, int(LAUNCH_S / per_step))
        return threads, min(remaining, steps)

    def record(self, threads: int, steps: int, seconds: float, gave_up: bool) -> None:
        """What a launch did: its threads, the steps it took and their wall time; ``gave_up``:
        two threads returned early because a barrier spun too long."""
        self.steps[threads] += steps
        if not (self.allowed and self.adaptive):
            return
        now = self.clock()
        if gave_up:
            self.yields += 1
            self._fall_back(now)
            return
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
        if self.load is not None:
            self.load.others_busy_cores()  # the next look at the load covers the time from now

    def report(self) -> dict:
        """Steps done on one and on two threads, and the launches two threads gave up."""
        return {"steps_one_thread": self.steps[1], "steps_two_threads": self.steps[2],
                "two_thread_yields": self.yields}
