"""The lanes' states and section scheduling to and from numpy (one launch each way), and what a
caller may ask of them."""


import numpy as np

from ...kinds import Status
from ...pantograph import MAX_LEVELS
from ...state import Flags, Schedule, State
from .layout import NCH


class StateTransfer:
    """Part of ``TaichiSolver`` (``solver``): the lanes' states and section scheduling to and from
    numpy (one launch each way), and what a caller may ask of them."""

    def _state_fields(self) -> dict:
        """The fields that hold the lanes' states and scheduling, by name (one transfer)."""
        return {"v": self.v, "vd": self.vd, "a": self.a, "g": self.g, "q": self.q,
                "qd": self.qd, "qa": self.qa, "qg": self.qg, "down": self.down,
                "slack": self.slack, "contact": self.contact, "status": self.status,
                "active": self.active, "fresh": self.fresh, "front": self.front,
                "front_next": self.front_next, "cut": self.cut, "srows": self.srows,
                "frozen_at": self.frozen_at, "fx": self.fx, "x": self.x, "vt": self.vt,
                "vdt": self.vdt, "restored": self.restored}

    def load_state(self, state: State | list[State], more: dict | None = None) -> None:
        """Set the state of every lane (one State per lane, or one for a single lane); ``more``:
        other fields' arrays to upload in the same launch (``bind``)."""
        states = [state] if isinstance(state, State) else list(state)
        if len(states) != self.lanes:
            raise ValueError(f"{len(states)} states for {self.lanes} lanes")
        n, pad = self.n, self.pad
        names = self._state_fields()
        # zeros where nothing is set: a fresh section's rows read zeros
        up = {name: np.zeros(shape) if np.issubdtype(dtype, np.floating)
              else np.zeros(shape, dtype=np.int32)
              for name, (shape, dtype) in self._state_shapes.items()}
        up["frozen_at"][:] = -1
        order = self.model.band_order  # the fields' row r holds DOF order[r]
        for lane, s in enumerate(states):
            for name, q in (("v", "q"), ("vd", "qd"), ("a", "qa"), ("g", "qg")):
                cat = getattr(s, name)[:n]  # catenary, then pantographs
                up[name][lane, pad:pad + n] = cat if order is None else cat[order]
                up[q][lane, : self.np_] = getattr(s, name)[n:n + MAX_LEVELS * self.np_].reshape(
                    self.np_, MAX_LEVELS)
            up["down"][lane, : self.np_] = s.flags.damper_down
            up["contact"][lane, : self.np_ * NCH] = s.flags.contact.reshape(-1)
            up["slack"][lane, : self.nd] = s.flags.slack
            up["status"][lane] = 0
            up["status"][lane, Status.STEP], up["status"][lane, Status.ERROR_STEP] = s.step, -1
            # a section in motion is active; the kernel activates the others when a
            # pantograph comes near, and freezes them when they come to rest
            for sec in self.model.sections:
                r0, r1 = sec.rows
                own = slice(r0, r1) if order is None else order[r0:r1]  # (its DOFs)
                if np.any(s.v[own]) or np.any(s.vd[own]) or np.any(s.a[own]):
                    up["active"][lane, sec.index] = 1
            up["fresh"][lane] = (1 - up["active"][lane]) * (1 - self.sec_no_front)
            if s.schedule is not None and len(s.schedule.active) == self.nsec:
                sch = s.schedule  # the scheduling comes with the state
                up["active"][lane], up["fresh"][lane] = sch.active, sch.fresh
                up["front"][lane] = np.where(sch.front > 0, sch.front + self.sec_first, 0)
                up["frozen_at"][lane] = sch.frozen_at
                up["status"][lane, Status.SECTION_STEPS] = int(sch.section_steps)
                up["srows"][lane] = float(sch.row_steps)
                up["restored"][lane] = 1
        up["front_next"] = up["front"].copy()
        self._upload({**(more or {}), **{names[name]: up[name] for name in names}})
        self._status = up["status"].copy()
        self._locate_all()

    def _lane_state(self) -> dict:
        """Every lane's state and scheduling arrays, by name (one launch)."""
        return dict(zip(self._state_fields(), self._state_io.download(), strict=True))

    def state(self, lane: int = 0) -> State:
        """Copy one lane's current state back to numpy (for checks and checkpoints)."""
        return self.states([lane])[0]

    def states(self, lanes: list[int]) -> list[State]:
        """Several lanes' current states, from one download of every lane's."""
        arr = self._lane_state()
        return [self._state_of(arr, lane) for lane in lanes]

    def _state_of(self, arr: dict, lane: int) -> State:
        n, npn, ns = self.n, self.np_, self.nsec
        sl = slice(self.pad, self.pad + n)
        flags = Flags(arr["slack"][lane, : self.nd].astype(bool),
                      arr["contact"][lane, : npn * NCH].reshape(npn, NCH).astype(bool),
                      arr["down"][lane, :npn].astype(bool))
        front = arr["front"][lane, :ns]
        order = self.model.band_order

        def catenary(rows: np.ndarray) -> np.ndarray:  # in the model's numbering
            if order is None:
                return rows
            out = np.empty_like(rows)
            out[order] = rows
            return out

        schedule = Schedule(arr["active"][lane, :ns].copy(), arr["fresh"][lane, :ns].copy(),
                            np.where(front > 0, front - self.sec_first, 0),
                            arr["frozen_at"][lane, :ns].copy(),
                            np.int64(arr["status"][lane, Status.SECTION_STEPS]),
                            np.float64(arr["srows"][lane, 0]))
        return State(int(arr["status"][lane, Status.STEP]),
                     *(np.concatenate([catenary(arr[name][lane, sl]), arr[q][lane, :npn].ravel()])
                       for name, q in (("v", "q"), ("vd", "qd"), ("a", "qa"), ("g", "qg"))),
                     flags, schedule=schedule)

    def active_sections(self, lane: int = 0) -> np.ndarray:
        """Which sections are being stepped (0/1 per section)."""
        return self._lane_state()["active"][lane, : self.nsec].copy()

    def frozen_sections(self, lane: int = 0) -> dict[int, int]:
        """{section: step of its last freeze} for the sections frozen since the state was loaded
        (a frozen section a later train reaches is stepped again)."""
        at = self._lane_state()["frozen_at"][lane, : self.nsec]
        return {int(k): int(v) for k, v in enumerate(at) if v >= 0}

    def fronts(self, lane: int = 0) -> np.ndarray:
        """Per section: how many of its rows an entering section is stepped on (0: all rows)."""
        front = self._lane_state()["front"][lane, : self.nsec]
        return np.where(front > 0, front - self.sec_first, 0)

    def cut_shares(self, lane: int = 0) -> np.ndarray:
        """Per section: the share of its rows above the interface of the cut in use."""
        return np.asarray(self.cuts)[self._lane_state()["cut"][lane, : self.nsec]]

    def section_steps(self, lane: int = 0) -> int:
        """Section-steps done since the state was loaded (an entering section stepped on part
        of its rows counts as one)."""
        return int(self._status[lane, Status.SECTION_STEPS])

    def row_steps(self, lane: int = 0) -> float:
        """Row-steps done since the state was loaded (the measure of the scheduling: an entering
        section counts only the rows it was stepped on)."""
        return float(self._lane_state()["srows"][lane, 0])
