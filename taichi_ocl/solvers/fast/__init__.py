"""The fast path: the whole HHT-alpha time loop inside one Taichi kernel launch.

Per step (seed Eq. 15a), for the catenary unknowns ``a`` (accelerations at n+1):

``(D0 - sum_slack s_d w_d w_d^T + sum_contact sigma_p N_p N_p^T) a = r + sum rho_j u_j``

``D0 = M + (1 + alpha)(beta dt^2 K + gamma dt C)`` with every dropper taut and no
contact is factorised once (banded Cholesky). Slack droppers (vectors ``w_d``)
and contacting pantographs (Hermite vectors ``N_p``, pantograph DOFs condensed)
are low-rank corrections solved in capacitance (Woodbury) form. The columns
``D0^-1 u`` are local because D0's inverse decays fast: they are stored on a
window whose width is measured on D0 itself (``window_half_width``). Dropper
columns are computed once; a pantograph's column is recomputed each step.
The dropper / contact / one-way-damper states are iterated to consistency with
the step's solution. The history term uses ``g_{n+1} = (alpha g_n - M a) / (1 + alpha)``,
which is Eq. 15a itself.

A line of several tension sections is one block-diagonal D0 (the sections are mechanically
separate); every pass runs section by section over the *active* sections only. A section
becomes active in the step in which a pantograph on it could touch its contact wire (head
within REACH_MARGIN of the wire's static height; before that the section is exactly at rest:
zero state, zero load, and a contact with it stops the run as an error) and, with scheduling
on, is frozen again once no pantograph is on it and its motion is below the freeze tolerances.
A section entered from rest is stepped only on its rows up to a front: ``front_margin`` rows
(256, 32 m of line) ahead of its last row moving more than FRONT_TOL, of every head on it and of
every column window in use. The rows ahead stay exactly at rest, as the truncated system (the
leading rows of the ordinary factor) assumes; D0's inverse falls by 1e-18 over
``window_half_width`` rows (96 on the bundled lines), so by about 1e-48 over the margin, and
the neglected coupling is far below rounding. The front only advances; once it reaches the
section's interface every row is stepped again (the twisted step). An entering section's rows
are swept by the second thread, beside the other sections' bottom halves.
A pantograph touches up to two contact wires (an overlap): the wire of section k is its
channel k % 2; with both in contact the condensed pantograph couples the two corrections
through a 2 x 2 block.

A line with stitch wires keeps one band: its rows hold the DOFs in ``Model.band_order`` (at
every station the contact wire's v, theta, the messenger wire's, then those of a stitch-wire
node beside it), so a stitch wire's elements and droppers reach at most 7 rows from the diagonal
(``banded.STITCHED_HB``) instead of 5 (``banded.HB``). The half-bandwidth is a compile-time
constant of each solver; a stitched band is stored and swept in runs (``binding.band_runs``):
rows that no entry beyond 5 reaches (narrow) with the two-wire sums and 6 entries a row, the
others (where a stitch wire runs, and around every interface) with 7 and 8. States and outputs
are permuted between DOF order and band order at the boundary (``states``, ``binding``).

The parts, one file each: ``layout`` (the fields), ``binding`` (a model into them),
``states`` (states to and from numpy), ``channels`` (where the pantographs touch which wire),
``forces`` (loads, roof damper), ``scheduling`` (which sections, rows and cuts are stepped),
``sweeps`` (the banded passes), ``active_set`` (slack droppers and contacts), ``recording``
(the output buffer), ``step`` (the kernel's recipe and its launches) and ``solver`` (the
composed ``TaichiSolver`` and ``make_solver``).
"""

from .binding import effective_matrix, shared_signature, split_step, structure_key, window_half_width
from .layout import (
                     ACTIVATION_MARGIN,
                     CPU_BLOCK,
                     CUT_STEP,
                     FRONT_TOL,
                     NCH,
                     REACH_MARGIN,
                     WINDOW_TOL,
                     SampleLayout,
)
from .solver import TaichiSolver, make_solver

__all__ = ["ACTIVATION_MARGIN", "CPU_BLOCK", "CUT_STEP", "FRONT_TOL", "NCH", "REACH_MARGIN",
           "WINDOW_TOL", "SampleLayout", "TaichiSolver", "effective_matrix", "make_solver",
           "shared_signature", "split_step", "structure_key", "window_half_width"]
