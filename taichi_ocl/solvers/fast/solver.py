"""The fast stepper: the parts, composed, and the cache of compiled solvers."""

from ..._taichi import ti
from ...model import Model
from ...state import State
from ...system import initial_state
from .active_set import ActiveSet
from .binding import Binding, structure_key
from .channels import Channels
from .forces import Forces
from .layout import Fields
from .recording import Recording
from .scheduling import Scheduling
from .states import StateTransfer
from .step import Stepping
from .sweeps import Sweeps


@ti.data_oriented
class TaichiSolver(Fields, Binding, StateTransfer, Channels, Forces, Scheduling, Sweeps, ActiveSet,
                   Recording, Stepping):
    """Owns the Taichi fields of one model, or of a batch of models in lanes, and advances them.

Lanes are models that share the catenary and the time step (``shared_signature``): the
catenary matrices, D0's factor and the dropper columns are stored once; every lane has its
own state, pantographs, speeds, loads, active set and active sections. The outermost loop
of the step kernel runs over the lanes, so Taichi spreads them over the CPU's threads.
    """

    def __init__(self, models: Model | list[Model], chunk_steps: int, states: list | None = None,
                 count_waits: bool = False):
        models = [models] if isinstance(models, Model) else list(models)
        self.count_waits = count_waits  # compiled in: the split step's waits counted (``waits``)
        self.key = structure_key(models[0], chunk_steps) + (len(models),)
        self._allocate(models[0], chunk_steps, len(models))
        self.bind(models, states)


_SOLVERS: dict[tuple, TaichiSolver] = {}
_MAX_CACHED = 4


def make_solver(model: Model | list[Model], chunk_steps: int,
                state: State | list[State] | None = None, count_waits: bool = False
                ) -> TaichiSolver:
    """A solver for a model (or a batch of lanes), reusing compiled kernels of equal structure.

    A reused solver is re-bound, so at most one model (batch) per structure is live at a time.
    ``count_waits``: a step kernel that also counts how long each thread of a split step waits
    for the other (``Stepping.waits``; a diagnostic: ``tools/profile_step.py --waits``).
    """
    models = [model] if isinstance(model, Model) else list(model)
    key = structure_key(models[0], chunk_steps) + (len(models), count_waits)
    if state is None:
        state = [initial_state(m) for m in models]
    states = [state] if isinstance(state, State) else list(state)
    solver = _SOLVERS.get(key)
    if solver is None:  # (the data and the states in one launch: ``Binding._upload``)
        solver = TaichiSolver(models, chunk_steps, states, count_waits)
        if len(_SOLVERS) >= _MAX_CACHED:
            _SOLVERS.pop(next(iter(_SOLVERS)))
        _SOLVERS[key] = solver
    else:
        solver.bind(models, states)
    return solver
