"""The two-thread step: the twisted factorisation and the split sweeps against one thread."""

import numpy as np
import pytest
import scipy.sparse as sp

from taichi_ocl import banded, runtime
from taichi_ocl.banded import HB, PAD, W
from taichi_ocl.driver import simulate
from taichi_ocl.model import build_model
from taichi_ocl.solvers.fast import binding
from taichi_ocl.taichi_solver import make_solver
from taichi_ocl.threads import ThreadChoice

from .cases import DSA380, case, sectioned_line


def _block_band(sizes, seed=3, hb=HB):
    rng = np.random.default_rng(seed)
    blocks = []
    for n in sizes:
        a = sp.diags([rng.uniform(-1, 1, n - k) for k in range(1, hb + 1)],
                     list(range(1, hb + 1)), shape=(n, n))
        blocks.append(a + a.T + sp.diags(np.full(n, 6.0)))
    edges = np.cumsum([0, *sizes])
    return sp.block_diag(blocks, format="csr"), list(zip(edges[:-1], edges[1:], strict=True))


@pytest.mark.parametrize("hb", [HB, banded.STITCHED_HB])
def test_twisted_solve_matches_a_dense_solve(hb):
    """At every cut (the share of each block's rows above its interface), for the two-wire band
    and the stitched one."""
    a, blocks = _block_band([43, 44, 64], hb=hb)
    rhs = np.random.default_rng(4).normal(size=a.shape[0])
    twisted = banded.twisted_factor(a, blocks, banded.CUTS, hb)
    for cut, share in enumerate(banded.CUTS):
        x = banded.solve_twisted_numpy(banded.cholesky_band(a, hb), twisted, blocks, rhs, cut, hb)
        assert np.allclose(x, np.linalg.solve(a.toarray(), rhs), rtol=0, atol=1e-13), share
        for (r0, r1), m in zip(blocks, twisted[3][:, cut], strict=True):  # rows above the cut
            assert abs((m - r0) - share * (r1 - r0 - hb)) <= 1
    mids = banded.twisted_factor(a, blocks, hb=hb)[3][:, 0]
    for (r0, r1), m in zip(blocks, mids, strict=True):  # two halves of (nearly) equal rows
        assert abs((m - r0) - (r1 - m - hb)) <= 1
    with pytest.raises(ValueError, match=f"{6 * hb - 1} rows is too short to split"):
        banded.twisted_split(0, 6 * hb - 1, hb=hb)


def test_identical_sections_share_their_band_rows():
    """pack_sections: blocks equal to an earlier one read its rows; every block's rows come back
    bit for bit through its shift; distinct blocks keep their own rows."""
    a, _ = _block_band([37, 30])
    b, _ = _block_band([37], seed=9)
    blocks_a = a[:37, :37]
    full = sp.block_diag([blocks_a, a[37:, 37:], blocks_a, b, blocks_a], format="csr")
    edges = np.cumsum([0, 37, 30, 37, 37, 37])
    blocks = list(zip(edges[:-1], edges[1:], strict=True))
    arrays = [banded.sym_band(full), *banded.cholesky_band(full)]
    packed, shifts = banded.pack_sections(arrays, blocks)
    first = shifts + edges[:-1]  # packed first row of each block
    assert first[2] == first[4] == first[0] and len(set(first)) == 3  # blocks 0, 2, 4 share
    used = PAD + 37 + 30 + 37
    for arr, pk in zip(arrays, packed, strict=True):
        arr, pk = arr.reshape(-1, W), pk.reshape(-1, W)
        for (r0, r1), sh in zip(blocks, shifts, strict=True):
            rows = np.arange(r0, r1) + PAD
            assert np.array_equal(pk[rows + sh], arr[rows])
        assert not pk[used:].any() and not pk[:PAD].any()


def _handover(threads, adaptive=False):
    run = {"train": {"speed_km_h": 200.0, "start_position_m": 120.0,
                     "pantographs": [{"model": "a", "static_force_N": 120.0},
                                     {"model": "a", "offset_m": 30.0}]},
           "duration_s": 2.2,
           "output": {"every_step": True, "checkpoint_interval_s": 0.0, "all_droppers": True},
           "solver": {"threads": threads, "steps_per_launch": 300,
                      "adaptive_threads": adaptive}}
    return simulate(case(run, sectioned_line(2, 6, 3, rise=0.15), [DSA380, DSA380]))


def test_an_entering_section_moves_the_other_sections_cut(taichi):
    """While the second thread sweeps an entering section's rows (up to its front), the stepped
    section beside it is cut lower, so the first thread takes more of its rows: the share above
    the cut is the nearest cut to 1/2 + (entering rows) / (2 x full rows)."""
    run = {"train": {"speed_km_h": 200.0, "start_position_m": 120.0,
                     "pantographs": [{"model": "a", "static_force_N": 120.0},
                                     {"model": "a", "offset_m": 30.0}]},
           "duration_s": 2.2, "solver": {"threads": 2}}
    m = build_model(case(run, sectioned_line(2, 6, 3, rise=0.15), [DSA380, DSA380]))
    solver = make_solver(m, 20)
    (a0, a1), (b0, b1) = (sec.rows for sec in m.sections)
    seen = []
    while solver.step_index < m.n_steps:
        solver.advance(min(20, m.n_steps - solver.step_index))
        active, front, share = solver.active_sections(), solver.fronts(), solver.cut_shares()
        if active.all() and front[1] > 0 and solver.step_index < m.n_steps:
            want = 0.5 + 0.5 * front[1] / (a1 - a0)
            assert abs(share[0] - want) <= 0.5 * (banded.CUTS[1] - banded.CUTS[0]) + 1e-12 \
                or share[0] == banded.CUTS[-1]
            seen.append(share[0])
        elif active.all():
            assert np.all(share == 0.5)
    assert len(seen) >= 3 and max(seen) > 0.5


def test_split_step_equals_one_thread(taichi):
    """Two pantographs through an overlap (two sections stepped, both wires in contact): the
    halves swept on two threads give the one-thread results bit for bit (both run the same
    compiled passes; one thread interleaves the halves' backward passes row by row,
    ``banded.sweep_pair``), so a run's results do not depend on the threads it had."""
    assert runtime.threads() >= 2  # the session fixture asks for two
    one, two = _handover(1), _handover(2)
    assert one.extras["threads"] == 1 and two.extras["threads"] == 2
    assert two.extras["steps_two_threads"] == two.model.n_steps  # not adaptive: every step
    f_ch = one.samples["channel_force"]
    assert ((f_ch[:, :, 0] > 0) & (f_ch[:, :, 1] > 0)).sum() > 100  # the handover is in it
    assert np.array_equal(two.step_contact_force, one.step_contact_force)
    for name, values in one.samples.items():
        assert np.array_equal(two.samples[name], values), name
    assert one.samples["dropper_slack"].any()  # slack droppers are in it too
    rows = one.model.sections[1].rows[1] - one.model.sections[1].rows[0]
    assert 0 < one.extras["row_steps"] < one.extras["section_steps"] * rows  # and
    # an entering section stepped up to its front (cutting the other lower, as tested above)


class _Alternating(ThreadChoice):
    """Two threads and one in turn, a few steps a launch, as a loaded machine makes the choice."""

    turn = 0

    def launch(self, remaining):
        self.turn += 1
        return (2 if self.turn % 2 else 1), min(remaining, 3 + self.turn % 7)


def test_threads_changed_between_launches_and_given_up_change_nothing(taichi, monkeypatch):
    """The adaptive choice (``threads`` module) may change the threads between any two steps,
    and two threads give up mid-launch when a wait spins too long: both are exact. Here the
    threads alternate every few steps and every wait counts as too long, so almost every
    two-thread launch gives up after its first step; the run equals the one-thread run bit for
    bit through the overlap handover, slack droppers and an entering section."""
    one = _handover(1)
    monkeypatch.setattr(binding, "ThreadChoice", _Alternating)
    monkeypatch.setattr(binding, "SPIN_YIELD", 1)
    mixed = _handover(2, adaptive=True)
    ex = mixed.extras
    assert ex["two_thread_yields"] > 20 and ex["steps_two_threads"] > 100
    assert ex["steps_one_thread"] + ex["steps_two_threads"] == mixed.model.n_steps
    assert np.array_equal(mixed.step_contact_force, one.step_contact_force)
    for name, values in one.samples.items():
        assert np.array_equal(mixed.samples[name], values), name


@pytest.mark.parametrize("hb", [HB, banded.STITCHED_HB])
def test_the_unit_factors_twisted_solve_matches_a_dense_solve(hb):
    """The stitched band's form (``unit_band``, ``twisted_factor(unit=True)``): A = L D L^T with
    one array per half, the backward sweeps reading its columns; at every cut."""
    a, blocks = _block_band([43, 44, 64], hb=hb)
    rhs = np.random.default_rng(4).normal(size=a.shape[0])
    u = banded.unit_band(a, hb)
    n, pad = a.shape[0], hb + 1
    rows = u.reshape(-1, hb + 1)[pad:pad + n]
    lower = np.eye(n)
    for k in range(1, hb + 1):
        lower[np.arange(k, n), np.arange(n - k)] = rows[k:, k]
    assert np.allclose(lower @ np.diag(1.0 / rows[:, 0]) @ lower.T, a.toarray(), rtol=0,
                       atol=1e-12)
    twisted = banded.twisted_factor(a, blocks, banded.CUTS, hb, unit=True)
    assert twisted[1] is None  # no second array
    plain = banded.twisted_factor(a, blocks, banded.CUTS, hb)
    assert np.array_equal(twisted[3], plain[3])  # the same interfaces
    assert np.array_equal(twisted[2][:, :, 2], plain[2][:, :, 2])
    for cut, share in enumerate(banded.CUTS):
        x = banded.solve_twisted_unit_numpy(u, twisted, blocks, rhs, cut, hb)
        assert np.allclose(x, np.linalg.solve(a.toarray(), rhs), rtol=0, atol=1e-13), share



def test_counted_waits_change_nothing(taichi):
    """A step kernel that also counts the split step's waits (``make_solver(count_waits=True)``,
    the diagnostic of ``tools/profile_step.py --waits``) steps bit for bit as the one that does
    not, and counts: polls of both threads at three waits a step; none without counting."""
    run = {"train": {"speed_km_h": 200.0, "start_position_m": 120.0,
                     "pantographs": [{"model": "a", "static_force_N": 120.0}]},
           "duration_s": 0.6, "solver": {"threads": 2, "adaptive_threads": False}}
    m = build_model(case(run, sectioned_line(2, 6, 3, rise=0.15), [DSA380]))
    forces = []
    for count in (False, True):
        solver = make_solver(m, 100, count_waits=count)
        fc = [solver.advance(min(100, m.n_steps - solver.step_index))[1]
              for _ in range(-(-m.n_steps // 100))]
        forces.append(np.concatenate(fc))
        waits = solver.waits()
        assert waits.shape == (2, 3) and (waits >= 0).all()
        assert (waits.sum() > 0) == count
    assert solver.step_index == m.n_steps
    assert np.array_equal(forces[0], forces[1]) and (forces[0] > 0).any()
