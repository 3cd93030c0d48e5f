"""What changes during a run: the state both steppers advance, checkpoints hold and the
writer stores (kept apart from either stepper, so that neither imports the other)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Flags:
    """The piecewise-linear states of a step."""

    slack: np.ndarray  #: dropper slack
    contact: np.ndarray  #: (P, channels) pantograph in contact with a wire (penalty active)
    damper_down: np.ndarray  #: lowest pantograph mass moving down

    def same(self, other: Flags) -> bool:
        return (np.array_equal(self.slack, other.slack)
                and np.array_equal(self.contact, other.contact)
                and np.array_equal(self.damper_down, other.damper_down))


@dataclass(frozen=True)
class Schedule:
    """The fast backend's section scheduling, per tension section, so that a resumed run steps
    exactly the rows the uninterrupted one steps."""

    active: np.ndarray  #: 1: stepped
    fresh: np.ndarray  #: 1: at rest since the start (stepped up to a front once reached)
    front: np.ndarray  #: rows an entering section is stepped on (0: all)
    frozen_at: np.ndarray  #: step of the last freeze (-1: never)
    section_steps: int  #: section-steps done
    row_steps: float  #: row-steps done

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class State:
    """The unknowns of a step and their history."""

    step: int
    v: np.ndarray  #: displacements (deviation from statics)
    vd: np.ndarray  #: velocities
    a: np.ndarray  #: accelerations
    g: np.ndarray  #: residual force f_int - f_ext at this step (HHT history term)
    flags: Flags
    iterations: int = 0
    schedule: Schedule | None = None  #: None: derived from the motion on loading
