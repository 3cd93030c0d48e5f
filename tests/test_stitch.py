"""Stitch wires: the known evening of the elasticity, statics that balance with the stitch
wire's weight and droppers, runs through slackening stitch droppers (both backends equal), the
band the fast backend stores, and the errors."""

import numpy as np
import pytest

from taichi_ocl import reference
from taichi_ocl.config import ConfigError
from taichi_ocl.driver import simulate
from taichi_ocl.elasticity import elasticity
from taichi_ocl.model import build_model
from taichi_ocl.statics import dropper_lengths
from taichi_ocl.taichi_solver import make_solver

from .cases import DSA380, case, honam_line

STITCH = {"length_m": 12.0, "tension_N": 2000.0, "linear_density_kg_m": 0.3,
          "bending_stiffness_N_m2": 5.0}


def _model(line, run=None):
    return build_model(case(run or {"duration_s": 0.01}, line, [DSA380] if run else []))


def test_the_stitch_wire_evens_the_elasticity_along_the_span():
    plain = elasticity(_model(honam_line(5)))
    stitched = elasticity(_model(dict(honam_line(5), stitch_wire=STITCH)))
    assert stitched.nonuniformity < 0.6 * plain.nonuniformity  # 0.20 against 0.39
    # softer near the supports (the stiff spot), about as soft at mid-span
    near = np.abs(plain.x_m - 102.5) < 0.3
    assert stitched.elasticity_mm_N[near].min() > 1.3 * plain.elasticity_mm_N[near].max()
    mid = np.abs(plain.x_m - 125.0) < 0.3
    assert stitched.elasticity_mm_N[mid] == pytest.approx(plain.elasticity_mm_N[mid], rel=0.15)


def test_statics_balance_with_the_stitch_wire_hanging_under_the_messenger():
    m = _model(dict(honam_line(5), stitch_wire=STITCH))
    s, st = m.static, m.stations
    assert s.out_of_balance_N <= 1e-9 * s.weight
    assert s.contact_reaction.sum() + s.messenger_reaction.sum() == pytest.approx(s.weight,
                                                                                  rel=1e-12)
    plain = _model(honam_line(5))
    stitch_weight = 0.3 * 9.81 * 12.0 * 4  # four intermediate supports
    assert s.weight - plain.static.weight == pytest.approx(stitch_weight, rel=1e-12)
    assert m.n_catenary > 4 * st.n
    # the droppers 2.5 m from every intermediate support hang from the stitch wire, which
    # runs below the messenger there; the others from the messenger
    x = st.x[st.dropper]
    near = np.isclose(np.abs((x + 25.0) % 50.0 - 25.0), 2.5) & (x > 3.0) & (x < 247.0)
    assert near.sum() == 8
    assert np.all(m.dropper_mw[near] >= 4 * st.n) and np.all(m.dropper_mw[~near] < 4 * st.n)
    top = s.dropper_top
    assert np.all(top[near] < s.messenger_v[st.dropper[near]] - 0.05)
    assert np.allclose(top[~near], s.messenger_v[st.dropper[~near]], atol=0.0, rtol=0.0)
    assert np.all(dropper_lengths(s, st) > 0.3)
    # the contact wire's targets and so its dropper forces do not depend on the stitch wire
    assert np.allclose(s.dropper_force, plain.static.dropper_force, rtol=1e-12)


def test_a_run_through_slackening_stitch_droppers_on_the_reference_backend(tmp_path):
    run = {"duration_s": 0.35, "solver": {"backend": "reference"},
           "train": {"speed_km_h": 200.0, "start_position_m": 88.0,
                     "pantographs": [{"model": "a", "static_force_N": 160.0}]},
           "output": {"every_step": True, "all_droppers": True}}
    c = case(run, dict(honam_line(5), stitch_wire=STITCH), [DSA380])
    r = simulate(c, output=tmp_path / "st.h5")
    # the export has the stitch wires' static heights and the droppers that hang from them
    # (in the HDF5 file only: a pantograph maker's trial)
    import csv

    from taichi_ocl.export import export_csv

    export_csv(tmp_path / "st.h5")
    with open(tmp_path / "st_static_stitch.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(row["stitch wire height [m]"]) for row in rows] == r.model.static.stitch_v.tolist()
    x = np.array([float(row["x [m]"]) for row in rows])
    assert np.all(np.abs((x + 25.0) % 50.0 - 25.0) <= 6.0 + 1e-9)  # within 6 m of a support
    with open(tmp_path / "st_static_droppers.csv") as fh:
        hangs = [row["hangs from"] for row in csv.DictReader(fh)]
    assert hangs.count("stitch wire") == 8
    m = r.model
    on_stitch = m.dropper_mw >= 4 * m.stations.n
    slack = r.samples["dropper_slack"] > 0
    assert slack[:, on_stitch].any(), "a stitch dropper must go slack under the pantograph"
    f = r.step_contact_force
    assert 0.6 * 160.0 < f.mean() < 1.4 * 160.0 and f.min() > 0.0  # contact kept (start transient)


@pytest.mark.parametrize("threads", [1, 2])
def test_the_fast_backend_equals_the_reference_through_slackening_stitch_droppers(taichi,
                                                                                  threads):
    """The Taichi backend steps the stitch wire in its band (its DOFs between the stations'),
    on one thread and on two (the twisted factor)."""
    run = {"duration_s": 0.35, "solver": {"backend": "reference"},
           "train": {"speed_km_h": 200.0, "start_position_m": 88.0,
                     "pantographs": [{"model": "a", "static_force_N": 160.0}]},
           "output": {"every_step": True, "all_droppers": True,
                      "points": [{"wire": "contact", "x_m": 100.0},
                                 {"wire": "messenger", "x_m": 101.0}],
                      "strain_points_m": [97.5]}}
    line = dict(honam_line(5), stitch_wire=STITCH)
    ref = simulate(case(run, line, [DSA380]))
    fast = simulate(case(dict(run, solver={"backend": "taichi", "threads": threads}), line,
                         [DSA380]))
    m = ref.model
    on_stitch = m.dropper_mw >= 4 * m.stations.n
    slack = ref.samples["dropper_slack"] > 0
    assert slack[:, on_stitch].any() and slack[:, ~on_stitch].any()
    assert np.array_equal(fast.samples["dropper_slack"], ref.samples["dropper_slack"])
    scale = np.abs(ref.step_contact_force).max()
    assert np.abs(fast.step_contact_force - ref.step_contact_force).max() < 1e-9 * scale
    for name, values in ref.samples.items():
        if name != "iterations":
            tol = 1e-9 * max(np.abs(values).max(), 1e-30)
            assert np.abs(fast.samples[name] - values).max() <= tol, name
    # the whole state, stitch wire included, in the model's numbering
    solver = make_solver(m, 200)
    solver.advance(200)
    got, want = solver.state(), reference.run(m, 200)
    for name in ("v", "vd", "a", "g"):
        a, b = getattr(got, name), getattr(want, name)
        assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max(), name


def test_a_stitched_band_steps_the_same_on_one_thread_and_on_two(taichi):
    """One thread sweeps the halves' backward passes interleaved, run by run of the stitched
    band (``_backward_runs_both``), two threads each its half: the same results bit for bit,
    through slackening stitch droppers."""
    run = {"duration_s": 0.3, "train": {"speed_km_h": 200.0, "start_position_m": 88.0,
                                        "pantographs": [{"model": "a", "static_force_N": 160.0}]},
           "output": {"every_step": True, "all_droppers": True}}
    line = dict(honam_line(5), stitch_wire=STITCH)
    runs = [simulate(case(dict(run, solver={"backend": "taichi", "threads": t,
                                            "adaptive_threads": False}), line, [DSA380]))
            for t in (1, 2)]
    one, two = runs
    assert one.extras["threads"] == 1 and two.extras["steps_two_threads"] == two.model.n_steps
    assert one.samples["dropper_slack"].any()
    assert np.array_equal(two.step_contact_force, one.step_contact_force)
    for name, values in one.samples.items():
        assert np.array_equal(two.samples[name], values), name


def test_the_band_order_puts_the_stitch_wire_between_the_stations():
    """Half-bandwidth 7 in the fields' order (5 without the stitch wire), from the stations'
    order of the DOFs (which would be a band as wide as the section)."""
    from taichi_ocl import banded
    from taichi_ocl.solvers.fast.binding import half_bandwidth, in_band_order

    plain = _model(honam_line(5))
    assert plain.band_order is None and half_bandwidth(plain) == banded.HB
    m = _model(dict(honam_line(5), stitch_wire=STITCH))
    assert sorted(m.band_order) == list(range(m.n_catenary))
    assert half_bandwidth(m) == banded.STITCHED_HB
    for a in (m.mass, m.stiffness, m.damping):
        coo = in_band_order(m, a).tocoo()
        assert np.abs(coo.row - coo.col).max() == banded.STITCHED_HB
        coo = a.tocoo()
        assert np.abs(coo.row - coo.col).max() > 100
    # a clamp has the stitch wire's rotation only: two more rotations than displacements a support
    rot = m.dof_rotation[m.band_order]
    assert rot.sum() - (~rot).sum() == 2 * 4
    assert not rot[0] and rot[1]  # the first station's contact-wire v and th


@pytest.mark.parametrize("change,expected", [
    ({"length_m": 4.0}, "clamps beyond the stitch droppers and short of the next droppers at "
                        "support 1: a length between 5 and 15"),
    ({"length_m": 16.0}, "a length between 5 and 15"),
    ({"droppers_per_side": 11}, "droppers_per_side' = 11: expected at most the droppers"),
])
def test_stitch_wires_that_cannot_be_built_are_refused(change, expected):
    with pytest.raises(ConfigError, match=expected):
        _model(dict(honam_line(5), stitch_wire=dict(STITCH, **change)))
    line = dict(honam_line(1), stitch_wire=STITCH)
    del line["messenger_wire"], line["droppers"], line["dropper_positions_m"]
    with pytest.raises(ConfigError, match="needs a 'messenger_wire'"):
        _model(line)
