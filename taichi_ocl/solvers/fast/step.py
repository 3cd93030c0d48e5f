"""The step as a recipe of named sub-steps inside one kernel launch (prologue, forward halves,
interfaces, backward halves, constraints, update, epilogue), the words the two threads of a
split step send each other, and the launches."""

import time

import numpy as np

from ..._taichi import ti
from ...kinds import LaneSetting, Setting, Status, StepError, Switch
from .layout import CPU_BLOCK, NCH, SIGNAL_STRIDE

WORDS_PER_STEP = 3  #: words each thread of a split step sends the other per step (``_run``)
GIVE_UP = 1  #: entry of ``bar`` set once a wait spun too long
# what a launch of the step kernel does (its ``what``): step, or one of two set-up jobs that
# share the step's code instead of being kernels of their own (each kernel costs every process
# its front end and code generation: about 0.03 s each, docs/performance.md)
STEP, LOCATE, RECORD = 0, 1, 2
# ``go``, thread 0's word to thread 1 for a step: not (0), step (1), give up (2); the jobs' (3, 4)
GO_RECORD, GO_LOCATE = 3, 4


class Stepping:
    """Part of ``TaichiSolver`` (``solver``): the step as a recipe of named sub-steps inside one
    kernel launch (prologue, forward halves, interfaces, backward halves, constraints, update,
    epilogue), the words the two threads of a split step send each other, and the launches."""

    @ti.func
    def _prologue(self, lane: ti.i32, locate: ti.i32):
        """Sections a pantograph reaches in this step start moving now (they were at rest);
        the step's point loads. ``locate`` 1: instead, the channels found afresh where the
        pantographs are at the state's own step (after a state is loaded: ``_locate``)."""
        t1 = (self.status[lane, Status.STEP] + 1 - locate) * self.prm[Setting.DT]
        for p in range(self.np_):
            contact = ti.Vector([0] * NCH, dt=ti.i32)
            if locate == 1:
                self.first[lane, p] = 0
                for c in ti.static(range(NCH)):
                    self.csec[lane, p * NCH + c] = -1
                    self.elem[lane, p * NCH + c] = 0
                    contact[c] = self.contact[lane, p * NCH + c]
            self._update_channels(lane, p, t1)  # (one copy of its code for both)
            if locate == 1:  # the stored contact flags stand where the channel is on a wire
                for c in ti.static(range(NCH)):
                    if self.csec[lane, p * NCH + c] >= 0:
                        self.contact[lane, p * NCH + c] = contact[c]
        if locate == 1:
            self._locate(lane, t1)
        else:
            self._step_prologue(lane, t1)

    @ti.func
    def _locate(self, lane: ti.i32, t: ti.f64):
        """After a state is loaded (its channels just found): no contact column stored is of
        its steps; the sections to step, unless the state brought its scheduling."""
        self.cstep[lane, 0] = -1
        self.cstep[lane, 1] = -1
        for s in range(self.nsec):
            if self.restored[lane] == 0 and (self.iprm[Switch.SCHEDULE] == 0 or self.sec_always[s] == 1
                                             or self._near(lane, s, t) == 1):
                self.active[lane, s] = 1
                self.fresh[lane, s] = 0

    @ti.func
    def _step_prologue(self, lane: ti.i32, t1: ti.f64):
        """The prologue's part after the channels, for the step to t1."""
        n = self.n
        alpha = self.prm[Setting.ALPHA]
        for s in range(self.nsec):
            if self.active[lane, s] == 0 and self._reachable(lane, s, t1) == 1:
                self.active[lane, s] = 1
                if self.fresh[lane, s] == 1:  # at rest: stepped up to a front ahead of the heads
                    self.fresh[lane, s] = 0
                    self.front[lane, s] = self._row0(s) + 1
            # the update measures a section's motion only where the epilogue may freeze it
            # (no pantograph near it at the step's end; the same test as the epilogue's)
            self.watch[lane, s] = 0
            if self.active[lane, s] == 1 and self.iprm[Switch.SCHEDULE] == 1 \
                    and self.sec_always[s] == 0 and self._near(lane, s, t1) == 0:
                self.watch[lane, s] = 1
        # an entering section's front stays a margin ahead of every head on it
        for ch in range(self.np_ * NCH):
            s = self.csec[lane, ch]
            if s >= 0:
                if self.front[lane, s] > 0:
                    dofs = self._elem_dofs(self.elem[lane, ch])
                    self.front[lane, s] = self._front_rows(
                        s, ti.max(self.front[lane, s], dofs.max() + 1 + self.pad + self.front_margin))
        if ti.static(self.nsec > 1):
            self._choose_cuts(lane)
        for i in range(self.nl):
            d = self.l_dof[i]
            if d < n:
                self.fx[lane, d + self.pad] += (1.0 + alpha) * self._load_value(lane, i, t1)

    @ti.func
    def _middle(self, lane: ti.i32):
        """Between the forward sweeps: loads cleared, the interfaces solved."""
        for i in range(self.nl):
            d = self.l_dof[i]
            if d < self.n:
                self.fx[lane, d + self.pad] = 0.0
        for s in range(self.nsec):
            if self.active[lane, s] == 1:
                f = self.front[lane, s]
                if f > 0:
                    self.srows[lane, 0] += ti.cast(f - self._row0(s), ti.f64)
                else:
                    self._interface(lane, s)
                    self.srows[lane, 0] += ti.cast(self._row1(s) - self._row0(s), ti.f64)
                self.status[lane, Status.SECTION_STEPS] += 1

    @ti.func
    def _epilogue(self, lane: ti.i32):
        """After the update passes: the pantographs' update, freezes, the step count."""
        alpha, dt = self.prm[Setting.ALPHA], self.prm[Setting.DT]
        bb, gg = self.prm[Setting.BETA_DT2], self.prm[Setting.GAMMA_DT]
        step = self.status[lane, Status.STEP]
        t1 = (step + 1) * dt
        for p in range(self.np_):
            self.q[lane, p] = self.qt[lane, p] + bb * self.ap[lane, p]
            self.qd[lane, p] = self.qdt[lane, p] + gg * self.ap[lane, p]
            self.qa[lane, p] = self.ap[lane, p]
            self.qg[lane, p] = (alpha * self.qg[lane, p] - self.pm[lane, p] @ self.ap[lane, p]) \
                / (1.0 + alpha)
        for s in range(self.nsec):
            # a section no pantograph is on is frozen once its motion has decayed (or, if
            # asked, once every pantograph is freeze_behind_m past its end, or has left its
            # service and cannot reach its wire)
            if self.active[lane, s] == 1 and self.iprm[Switch.SCHEDULE] == 1 and self.sec_always[s] == 0:
                gone = 0
                if self.iprm[Switch.FREEZE_OUT_OF_SERVICE] == 1:
                    gone = self._out_of_service(lane, s, t1)
                if gone == 1 or self._near(lane, s, t1) == 0:
                    vmax = ti.max(self.sec_vmax[lane, 2 * s], self.sec_vmax[lane, 2 * s + 1])
                    vdmax = ti.max(self.sec_vdmax[lane, 2 * s], self.sec_vdmax[lane, 2 * s + 1])
                    at_rest = vmax < self.prm[Setting.FREEZE_DISPLACEMENT] \
                        and vdmax < self.prm[Setting.FREEZE_VELOCITY]
                    if gone == 1 or at_rest \
                            or (self.prm[Setting.FREEZE_BEHIND] >= 0.0 and self._behind(lane, s, t1) == 1):
                        self.active[lane, s] = 0
                        self.frozen_at[lane, s] = step + 1
                        self.front_next[lane, s] = 0
            if self.front[lane, s] > 0:
                self.front[lane, s] = self.front_next[lane, s]
        self.status[lane, Status.STEP] = step + 1

    @ti.func
    def _signal(self, split: ti.i32, me: ti.i32, sent: ti.i32) -> ti.i32:
        """Thread ``me``'s word to the other thread of a split step: "my part up to here is
        done" (its counter, on a cache line of its own, one up; a sequentially consistent
        atomic, so everything the thread wrote before is visible to the other once it sees the
        word). Returns the words sent. No-op when not split."""
        out = sent
        if split == 1:
            ti.atomic_add(self.bar[SIGNAL_STRIDE * (1 + me)], 1)
            out = sent + 1
        return out

    @ti.func
    def _wait(self, split: ti.i32, me: ti.i32, seen: ti.i32, spin_yield: ti.i32) -> ti.i32:
        """Wait for the other thread's next word (``_signal``; a spin on its counter: Taichi has
        no barrier in CPU kernels). Returns the words seen. No-op when not split. A wait of
        more than ``spin_yield`` polls (SPIN_YIELD) means the other thread lost its core to
        another process: the flag makes thread 0 end the launch at the next step (``threads``)."""
        out = seen
        if split == 1:
            target = seen + 1
            polls = 0
            while ti.atomic_add(self.bar[SIGNAL_STRIDE * (2 - me)], 0) < target:
                polls += 1
                if polls == spin_yield and seen >= WORDS_PER_STEP:  # (the first step: the
                    self.bar[GIVE_UP] = 1  # other thread's wake-up, 10-20 ms after a pause)
            out = target
            if ti.static(self.count_waits):  # the waits of a step in turn (WORDS_PER_STEP)
                self.polls[me, seen % WORDS_PER_STEP] += ti.cast(polls, ti.f64)
        return out

    @ti.func
    def _halves(self, lane: ti.i32, me: ti.i32, split: ti.i32, phase: ti.template()):
        """Phase 0 (forward), 1 (backward) or 2 (update) of this thread's half, or of both halves
        in turn when the step is not split (the backward passes of the halves interleaved,
        ``_backward_both``)."""
        if ti.static(phase == 1):
            if split == 0:
                self._backward_both(lane)
            else:
                self._backward_half(lane, me)
        else:
            for half in range(2):
                if split == 0 or half == me:
                    if ti.static(phase == 0):
                        self._forward_half(lane, half)
                    if ti.static(phase == 1):
                        self._backward_half(lane, half)
                    if ti.static(phase == 2):
                        self._update_half(lane, half)

    @ti.func
    def _run(self, lane: ti.i32, me: ti.i32, split: ti.i32, k0: ti.i32, n_steps: ti.i32,
             spin_yield: ti.i32, what: ti.i32):
        """Steps k0 .. n_steps - 1 of the launch's buffer, of one lane, by thread ``me`` of 1
        (split = 0) or 2 (split = 1); two threads stop early, at a step boundary, once a wait
        spun too long (status column 6 says so). ``what`` LOCATE or RECORD (one thread, one
        pass of the loop): the lane's channels found afresh, or its sample at its current step
        into the buffer's first row (``_locate_all``, ``initial_samples``), with the step's own
        copies of that code.

        Split: each thread sweeps its half of every stepped section (the twisted factor); thread
        0 alone does the serial parts (loads, interfaces, the constraints, freezes, output).
        Each thread waits only for the word (``_signal``) that the data it reads next are
        ready, three a step each way, and never for the other to reach a point (every wait of
        a step was a two-way barrier before: measured, 0.75 us each on this host, see
        docs/performance.md). The second thread computes the next step's contact columns while
        the first solves the constraints (``_columns``; the first step after a state is loaded
        computes its own first).
        Unsplit, thread 0 does both halves in turn: same arithmetic, so the results do not
        depend on the number of threads."""
        sent, seen = 0, 0  # words sent to and seen from the other thread (``_signal``)
        it = 0
        if me == 0:
            self.status[lane, Status.GAVE_UP] = 0
            if k0 == 0:
                self.status[lane, Status.SAMPLES] = 0
        for k in range(k0, n_steps):
            if me == 0:
                go = 0
                if what == LOCATE:
                    go = GO_LOCATE
                elif what == RECORD:
                    go = GO_RECORD
                elif self.status[lane, Status.ERROR] == StepError.NONE \
                        and self.status[lane, Status.STEP] < self.liprm[lane, LaneSetting.N_STEPS]:
                    go = 1
                    if split == 1 and self.bar[GIVE_UP] == 1:
                        go = 2
                        self.status[lane, Status.GAVE_UP] = 1
                if go == 1 or go == GO_LOCATE:
                    self._prologue(lane, go // GO_LOCATE)
                self.go[lane] = go
                sent = self._signal(split, me, sent)  # 1: the step's sections, cuts, loads
            else:
                seen = self._wait(split, me, seen, spin_yield)
            if self.go[lane] == 2:
                break
            if self.go[lane] == 1:
                self._halves(lane, me, split, 0)
                if me == 0:
                    seen = self._wait(split, me, seen, spin_yield)  # 2: the bottom halves
                    self._middle(lane)
                    sent = self._signal(split, me, sent)  # 3: the interfaces
                else:
                    sent = self._signal(split, me, sent)
                    seen = self._wait(split, me, seen, spin_yield)
                self._halves(lane, me, split, 1)
                if me == split:  # the second thread, or the only one: the contact columns
                    for ahead in range(2):  # (one copy of their code in the kernel)
                        if ahead == 1 and split == 1:
                            sent = self._signal(split, me, sent)
                        self._columns(lane, ahead)  # the next step's beside the constraints
                if me == 0:
                    seen = self._wait(split, me, seen, spin_yield)  # 4: bottom halves, columns
                    it = self._constraints(lane)
                    sent = self._signal(split, me, sent)  # 5: the corrected solution
                else:
                    seen = self._wait(split, me, seen, spin_yield)
                self._halves(lane, me, split, 2)
                if me == 0:
                    seen = self._wait(split, me, seen, spin_yield)  # 6: the bottom halves
                    self._epilogue(lane)
                    for p in range(self.np_):
                        self.fc_steps[lane, k, p] = self._step_force(lane, p)
                else:
                    sent = self._signal(split, me, sent)
            if me == 0 and (self.go[lane] == 1 or self.go[lane] == GO_RECORD):
                row = -1  # the output row of this step's sample (-1: none)
                if self.go[lane] == GO_RECORD:
                    self._contact_now(lane)
                    row = 0
                elif self.status[lane, Status.STEP] % self.liprm[lane, LaneSetting.SAMPLE_EVERY] == 0:
                    row = self.status[lane, Status.SAMPLES]
                    self.status[lane, Status.SAMPLES] += 1
                if row >= 0:
                    self._record(lane, row, it)  # (one copy of its code for both)

    @ti.kernel
    def _advance(self, k0: ti.i32, n_steps: ti.i32, split: ti.i32, spin_yield: ti.i32,
                 what: ti.i32):
        """Advance every lane by the launch buffer's steps k0 .. n_steps - 1 (a lane stops at its
        own end or on an error); ``split``: one lane's step on two threads. ``what``: STEP, or
        a set-up job of ``_run`` (split 0, k0 1, n_steps 2)."""
        # the two threads' words start from nothing in every launch (a task of its own on
        # the launching thread, not a parallel loop)
        ti.loop_config(serialize=True)
        for i in range(3 * SIGNAL_STRIDE):
            self.bar[i] = 0
        # Taichi's CPU backend hands a parallel loop out in blocks of CPU_BLOCK iterations
        # (loop_config(block_dim) is not honoured there), so worker w is iteration w * CPU_BLOCK:
        # one per block, the blocks spread over the threads. Several lanes: a worker per lane.
        # One lane: two workers, the halves of a split step (the second idles unless split).
        for task in range(ti.static(max(self.lanes, 2)) * CPU_BLOCK):
            if task % CPU_BLOCK == 0:
                w = task // CPU_BLOCK
                lane, me = w, 0
                if ti.static(self.lanes == 1):
                    lane, me = 0, w
                if me == 0 or split == 1:
                    self._run(lane, me, split, k0, n_steps, spin_yield, what)

    def advance(self, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Advance up to chunk_steps steps; returns lane 0's (samples, per-step contact forces)."""
        return self.advance_lanes(n_steps)[0]

    def advance_lanes(self, n_steps: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Advance every lane up to n_steps; (samples, per-step contact forces) of each lane."""
        if n_steps > self.chunk_steps:
            raise ValueError("n_steps exceeds the buffer")
        status = self._status
        start = status[:, Status.STEP].copy()
        choice, k = self.thread_choice, 0
        while True:  # launches on one thread or two, chosen by measured times (bit for bit alike)
            threads, m = choice.launch(n_steps - k)
            t0 = time.perf_counter()
            self._advance(k, k + m, 1 if threads == 2 else 0, self.spin_yield, STEP)
            seconds = time.perf_counter() - t0
            before, status = status, self._status_io.download()[0]
            self._status = status
            gave_up = bool(status[0, Status.GAVE_UP])
            done = int(status[0, Status.STEP] - before[0, Status.STEP])
            choice.record(threads, done, seconds, gave_up)
            k = k + done if gave_up else k + m
            stopped = (status[0, Status.ERROR] != StepError.NONE
                       or status[0, Status.STEP] >= self.models[0].n_steps)
            if k >= n_steps or (self.lanes == 1 and stopped):
                break
        samples, fc = self._output_io.download()
        out = []
        for lane in range(self.lanes):
            done = int(status[lane, Status.STEP] - start[lane])
            out.append((samples[lane, : status[lane, Status.SAMPLES]].copy(),
                        fc[lane, :done, : self.np_].copy()))
        return out

    def waits(self) -> np.ndarray:
        """Polls each thread of a split step has spun at each of its three waits of a step,
        summed over the steps since the solver was made (``count_waits``; zeros otherwise):
        row 0, the first thread's waits for the bottom halves' forward passes, their backward
        passes and contact columns, their update; row 1, the second thread's waits for the
        step's start (sections, loads), the interfaces, the corrected solution."""
        if not self.count_waits:
            return np.zeros((2, WORDS_PER_STEP))
        return self.polls.to_numpy()[:, :WORDS_PER_STEP].copy()

    def _job(self, what: int) -> None:
        """Run a set-up job of the step kernel (LOCATE or RECORD) on every lane."""
        self._advance(1, 2, 0, self.spin_yield, what)  # (status: only its GAVE_UP reset)

    def lane_error(self, lane: int) -> tuple[StepError, int]:
        """(why the lane stopped stepping, the step it happened in; -1: none)."""
        return (StepError(int(self._status[lane, Status.ERROR])),
                int(self._status[lane, Status.ERROR_STEP]))

    @property
    def error(self) -> tuple[int, int]:
        return self.lane_error(0)

    def stop_lane(self, lane: int) -> None:
        """Stop stepping a lane (code 3): its trouble was found outside the kernel."""
        if int(self._status[lane, Status.ERROR]) == StepError.NONE:
            self._status[lane, Status.ERROR] = StepError.STOPPED
            self._status[lane, Status.ERROR_STEP] = self._status[lane, Status.STEP]
            self._status_io.upload([self._status])

    def lane_step(self, lane: int) -> int:
        return int(self._status[lane, Status.STEP])

    @property
    def step_index(self) -> int:
        return self.lane_step(0)

    @property
    def max_iterations_seen(self) -> int:
        return int(self._status[:, Status.MAX_ITERATIONS].max())
