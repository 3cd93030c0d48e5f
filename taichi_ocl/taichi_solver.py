"""The fast stepper's public names, where they have always been imported from (the code is in
``taichi_ocl.solvers.fast``, one file per part)."""

from .solvers import fast as _fast
from .solvers.fast import *  # noqa: F403

__all__ = _fast.__all__
