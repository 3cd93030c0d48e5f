"""What a run records: the per-sample columns, shared by both backends.

The Taichi kernel writes the same columns in the same order (``TaichiSolver._record``);
``sample_row`` is the plain-numpy recorder used by the reference backend and the tests.
"""

from __future__ import annotations

import numpy as np

from . import system
from .elements import hermite_shape
from .model import Model
from .pantograph import MAX_LEVELS
from .state import State
from .strain import upper_surface_strain


def sample_columns(model: Model) -> dict[str, int]:
    """Width of each recorded quantity (shared by both backends)."""
    p = model.n_pantographs
    return {"time": 1, "position": p, "contact_force": p,
            "channel_force": p * system.MAX_CHANNELS, "channel_section": p * system.MAX_CHANNELS,
            "head_height": p,
            "levels": p * MAX_LEVELS, "support_uplift": len(model.support_cw),
            "point_displacement": len(model.probes), "point_velocity": len(model.probes),
            "point_acceleration": len(model.probes),
            "dropper_force": len(model.recorded_droppers),
            "dropper_slack": len(model.recorded_droppers),
            "strain": len(model.strain_probes), "slack_count": 1, "iterations": 1}


def sample_row(model: Model, state: State) -> np.ndarray:
    """One output sample computed from a state with plain numpy (reference recorder)."""
    t = state.step * model.hht.dt
    nc = model.n_catenary
    v, vd, a = state.v, state.vd, state.a
    x = model.pantograph_positions(t)
    chan = system.channel_forces(model, v, state.flags, t)
    sections = [[cp.section for cp in system.contact_points(model, xp)] for xp in x]
    parts = [[t], x, chan.sum(axis=1), chan, sections]
    heads = [model.head_base[p] + v[nc + MAX_LEVELS * p] for p in range(model.n_pantographs)]
    parts += [heads, v[nc:nc + MAX_LEVELS * model.n_pantographs], v[model.support_cw]]
    for vec in (v, vd, a):
        parts.append([hermite_shape(pr.xi, pr.h) @ vec[pr.dofs()] for pr in model.probes])
    d = model.recorded_droppers
    force = system.dropper_linear_force_at(model, v, vd)[d] if len(d) else np.zeros(0)
    slack = state.flags.slack[d] if len(d) else np.zeros(0)
    parts += [np.where(slack, 0.0, np.maximum(force, 0.0)), slack.astype(float)]
    parts.append([upper_surface_strain(v[pr.dofs()], pr.xi, pr.h, model.strain_distance)
                  for pr in model.strain_probes])
    parts += [[float(state.flags.slack.sum())], [float(state.iterations)]]
    return np.concatenate([np.asarray(x, dtype=float).ravel() for x in parts])


class Samples(dict):
    """A run's sample columns by name; a name it does not have is a KeyError that lists those it
    has (a bare KeyError before: a newcomer's trial)."""

    def __missing__(self, key):
        import difflib

        near = difflib.get_close_matches(str(key), list(self), n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise KeyError(f"{key!r}: no such sample column{hint} (the columns: {', '.join(self)}; "
                       "help(taichi_ocl.Results) says what each holds)")


def split_samples(model: Model, rows: np.ndarray) -> dict[str, np.ndarray]:
    out, col = Samples(), 0
    for name, width in sample_columns(model).items():
        out[name] = rows[:, col:col + width]
        col += width
    out["time"] = out["time"][:, 0]
    out["slack_count"] = out["slack_count"][:, 0]
    out["iterations"] = out["iterations"][:, 0]
    out["levels"] = out["levels"].reshape(len(rows), model.n_pantographs, MAX_LEVELS)
    for name in ("channel_force", "channel_section"):
        out[name] = out[name].reshape(len(rows), model.n_pantographs, system.MAX_CHANNELS)
    return out
