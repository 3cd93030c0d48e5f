"""Named codes shared by the fast kernel, the reference stepper and the messages.

The kernel reads them as compile-time constants (an ``IntEnum`` member is an int to Taichi),
so a code means one thing everywhere and the message for it is written once.
"""

from enum import Enum, IntEnum


class LoadKind(IntEnum):
    """Time law of a point load (``loads[].kind``; the names are the configuration's)."""

    STEP = 0
    SINE = 1
    GAUSSIAN = 2
    HALF_SINE = 3
    RAMPED_SINE = 4

    @property
    def key(self) -> str:
        return self.name.lower()


class Supply(str, Enum):
    """Supply system (``analysis.supply``), which sets the EN 50367 target mean force."""

    AC = "AC"
    DC_3KV = "DC3kV"
    DC_1_5KV = "DC1.5kV"


class StepError(IntEnum):
    """Why a lane stopped stepping (``TaichiSolver.lane_error``)."""

    NONE = 0
    TOO_MANY_SLACK = 1  #: more slack droppers at once than the active set holds
    NOT_SETTLED = 2  #: the dropper / contact / damper states did not settle
    STOPPED = 3  #: stopped from outside (trouble found in the chunk's output)
    UNSTEPPED_CONTACT = 4  #: a pantograph touched a section that was not being stepped
    TOO_MANY_CONTACTS = 5  #: more contacting pantograph channels than the active set holds


class Status(IntEnum):
    """Columns of the fast solver's per-lane status row."""

    STEP = 0  #: steps done
    ERROR = 1  #: a StepError
    ERROR_STEP = 2  #: the step it happened in
    MAX_ITERATIONS = 3  #: most active-set iterations one step took
    SAMPLES = 4  #: samples in the output buffer of this launch
    SECTION_STEPS = 5  #: section-steps done (an entering section counts as one)
    GAVE_UP = 6  #: 1: two threads ended the launch early (a wait spun too long)


STATUS_COLUMNS = len(Status)
MAX_ACTIVE = 96  #: slack droppers plus contacting pantograph channels one step of the fast path holds


class Setting(IntEnum):
    """The fast solver's shared float settings (its ``prm`` field)."""

    ALPHA = 0  #: HHT alpha
    DT = 1  #: time step (s)
    BETA_DT2 = 2  #: beta dt^2
    GAMMA_DT = 3  #: gamma dt
    BETA = 4
    GAMMA = 5
    STRAIN_DISTANCE = 6  #: neutral axis to the contact wire's upper surface (m)
    FREEZE_DISPLACEMENT = 7  #: m
    FREEZE_VELOCITY = 8  #: m/s
    FREEZE_BEHIND = 9  #: m behind the last pantograph (-1: off)


class Switch(IntEnum):
    """The fast solver's shared integer settings (its ``iprm`` field)."""

    MAX_ITERATIONS = 0  #: active-set iterations per step
    SCHEDULE = 1  #: 1: step only the sections that need it
    FREEZE_OUT_OF_SERVICE = 2  #: 1: freeze a section once out of service and out of reach


class LaneSetting(IntEnum):
    """Per-lane integer settings (the ``liprm`` field); the lane's float one, the contact
    stiffness, is ``lprm[lane, 0]``."""

    BILATERAL = 0  #: 1: the penalty also pulls
    SAMPLE_EVERY = 1  #: steps between samples
    N_STEPS = 2  #: the lane's last step
