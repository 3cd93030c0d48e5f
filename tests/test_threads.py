"""The choice of one or two threads per launch (``threads``), on a clock and a load we set."""

import os
import time

import pytest

from taichi_ocl.threads import (
    BACKOFF_S,
    BUSY_CORES,
    FIRST_STEPS,
    LAUNCH_S,
    REFRESH_S,
    STALLS,
    CoreLoad,
    ThreadChoice,
)


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class Load:
    """Other processes' busy cores, as set by the test."""

    def __init__(self, cores=0.0):
        self.cores = cores

    def others_busy_cores(self):
        return self.cores


def run(choice, clock, per_step, launches, gave_up=lambda threads: False):
    """Launches with a step time per thread count; returns the threads of each launch."""
    used = []
    for _ in range(launches):
        threads, steps = choice.launch(10**6)
        clock.now += steps * per_step[threads]
        choice.record(threads, steps, steps * per_step[threads], gave_up(threads))
        used.append(threads)
    return used


def test_an_idle_machine_keeps_two_threads_and_checks_one_now_and_then():
    clock = Clock()
    choice = ThreadChoice(True, clock=clock, load=Load(0.0))
    used = run(choice, clock, {1: 140e-6, 2: 95e-6}, 200)  # about 40 s of stepping
    assert used[:2] == [2, 1]  # two tried first, one timed to compare
    assert choice.mode == 2 and used.count(1) <= 2 + 40 / REFRESH_S
    threads, steps = choice.launch(10**6)
    assert threads == 2 and steps == int(LAUNCH_S[2] / 95e-6)  # launches of about LAUNCH_S


def test_a_launch_leaves_no_short_launch_behind_it():
    """A chunk's rest shorter than a quarter launch (or FIRST_STEPS) goes with the launch
    before it: two threads' last 21 steps of a chunk, timed with the second thread's 10-20 ms
    wake-up in them, looked twice as slow as one thread and sent a run to one (measured)."""
    clock = Clock()
    choice = ThreadChoice(True, clock=clock, load=Load(0.0))
    run(choice, clock, {1: 140e-6, 2: 95e-6}, 4)
    full = int(LAUNCH_S[2] / 95e-6)
    assert choice.mode == 2 and choice.launch(10**6) == (2, full)
    assert choice.launch(full + 21) == (2, full + 21)
    assert choice.launch(full + full // 4 + 1) == (2, full)
    assert choice.launch(500) == (2, 500)


def test_two_threads_no_faster_than_one_are_dropped():
    clock = Clock()
    choice = ThreadChoice(True, clock=clock, load=Load(0.0))
    used = run(choice, clock, {1: 100e-6, 2: 101e-6}, 100)
    assert choice.mode == 1 and used.count(2) < 10


def test_given_up_on_a_busy_machine_falls_back_and_tries_again_with_a_longer_backoff():
    clock = Clock()
    load = Load(0.0)
    choice = ThreadChoice(True, clock=clock, load=load)
    run(choice, clock, {1: 140e-6, 2: 95e-6}, 3)
    assert choice.mode == 2
    load.cores = 1.0  # a neighbour starts: the next launch gives up, one thread from there
    used = run(choice, clock, {1: 140e-6, 2: 3e-3}, 1, gave_up=lambda t: t == 2)
    assert used == [2] and choice.mode == 1 and choice.yields == 1
    used = run(choice, clock, {1: 140e-6, 2: 3e-3}, 200, gave_up=lambda t: t == 2)
    assert used == [1] * 200  # never tried while the neighbour keeps its core busy
    load.cores = 0.0  # it stops; tries come back, fail (say the host is busy), back off
    used = run(choice, clock, {1: 140e-6, 2: 3e-3}, 300, gave_up=lambda t: t == 2)
    assert choice.backoff == BACKOFF_S[1] and 4 <= used.count(2) <= 2 * 8
    choice.record(2, 100, 100 * 95e-6, False)  # a try that succeeds resets the back-off
    assert choice.mode == 2 and choice.backoff == BACKOFF_S[0]


def test_a_stall_of_an_idle_machine_keeps_two_threads():
    """A launch given up while no other process is busy (the host's own work) is run again on
    two threads; only STALLS in a row fall back."""
    clock = Clock()
    choice = ThreadChoice(True, clock=clock, load=Load(0.0))
    run(choice, clock, {1: 140e-6, 2: 95e-6}, 3)
    choice.record(2, 3, 0.01, True)
    assert choice.mode == 2 and choice.launch(10**6)[0] == 2
    for _ in range(STALLS - 1):
        choice.record(2, 3, 0.01, True)
    assert choice.mode == 1


def test_no_second_thread_while_other_processes_keep_a_core_busy():
    clock, load = Clock(), Load(1.0)
    choice = ThreadChoice(True, clock=clock, load=load)
    assert run(choice, clock, {1: 140e-6, 2: 95e-6}, 100) == [1] * 100
    load.cores = BUSY_CORES / 2  # the neighbour finished
    clock.now += BACKOFF_S[0]
    assert 2 in run(choice, clock, {1: 140e-6, 2: 95e-6}, 3)


def test_one_thread_when_two_are_not_allowed_and_two_when_not_adaptive():
    clock = Clock()
    assert ThreadChoice(False, clock=clock).launch(500) == (1, 500)
    fixed = ThreadChoice(True, adaptive=False, clock=clock)
    assert fixed.launch(500) == (2, 500)
    fixed.record(2, 500, 1.0, True)
    assert fixed.launch(7) == (2, 7) and fixed.report()["steps_two_threads"] == 500
    assert ThreadChoice(True, clock=clock, load=Load()).launch(10) == (2, min(10, FIRST_STEPS))


def test_core_load_does_not_count_our_own_work(monkeypatch):
    """Other processes' load is the machine's busy time less this process's own CPU time
    (Linux /proc/stat), over whole windows: a busy loop of ours is not someone else's load.
    The readings are set here (a live reading depends on whatever else the machine runs:
    under a parallel test run another worker may keep the second core busy)."""
    import types

    from taichi_ocl import threads

    clock = {"t": 0.0, "busy": 10.0, "own": 2.0}
    monkeypatch.setattr(threads, "_cpu_busy_seconds", lambda: clock["busy"])
    monkeypatch.setattr(threads, "_own_cpu_seconds", lambda: clock["own"])
    monkeypatch.setattr(threads, "time", types.SimpleNamespace(perf_counter=lambda: clock["t"]))
    load = CoreLoad()
    clock.update(t=0.1, busy=10.3, own=2.1)  # a window not yet full: no reading
    assert load.others_busy_cores() == 0.0
    clock.update(t=1.0, busy=11.3, own=3.0)  # 1 s: ours 1.0 core, the machine 1.3
    assert load.others_busy_cores() == pytest.approx(0.3)
    clock.update(t=2.0, busy=12.3, own=4.0)  # only ours
    assert load.others_busy_cores() == pytest.approx(0.0)
    monkeypatch.undo()
    live = CoreLoad()
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 0.5:  # longer than a window
        pass
    assert 0.0 <= live.others_busy_cores() <= (os.cpu_count() or 1)