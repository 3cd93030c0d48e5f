"""The fast stepper's public names, where they have always been imported from (the code is in
``taichi_ocl.solvers.fast``, one file per part)."""

from .solvers.fast import (
                           ACTIVATION_MARGIN,
                           CPU_BLOCK,
                           CUT_STEP,
                           FRONT_TOL,
                           NCH,
                           REACH_MARGIN,
                           WINDOW_TOL,
                           SampleLayout,
                           TaichiSolver,
                           effective_matrix,
                           make_solver,
                           shared_signature,
                           split_step,
                           structure_key,
                           window_half_width,
)

__all__ = ["ACTIVATION_MARGIN", "CPU_BLOCK", "CUT_STEP", "FRONT_TOL", "NCH", "REACH_MARGIN",
           "WINDOW_TOL", "SampleLayout", "TaichiSolver", "effective_matrix", "make_solver",
           "shared_signature", "split_step", "structure_key", "window_half_width"]
