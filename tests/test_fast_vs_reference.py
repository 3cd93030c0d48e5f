"""The Taichi path reproduces the plain scipy reference (verification item 10)."""

import numpy as np
import pytest

from taichi_ocl import reference
from taichi_ocl.driver import simulate
from taichi_ocl.model import build_model
from taichi_ocl.taichi_solver import make_solver

from .cases import DSA380, EN_PANTOGRAPH, case, honam_line


@pytest.fixture(scope="module")
def small_case():
    run = {"duration_s": 0.45, "train": {
        "speed_km_h": 200.0, "start_position_m": 40.0,
        "pantographs": [{"model": "a", "static_force_N": 170.0},
                        {"model": "b", "offset_m": 12.0}]},
        "output": {"every_step": True, "all_droppers": True,
                   "points": [{"wire": "contact", "x_m": 52.5}, {"wire": "messenger", "x_m": 60.0}],
                   "strain_points_m": [57.5, 60.0]}}
    one_way = dict(DSA380, roof_damping_down_N_s_m=140.0)  # one-way roof damper
    aero = dict(EN_PANTOGRAPH, aero_coefficients=[0.0, 0.0, 4e-4])  # +16 N at 200 km/h
    return case(run, honam_line(3), [one_way, aero])


def test_taichi_matches_reference_on_a_small_catenary(taichi, small_case):
    fast = simulate(small_case, backend="taichi")
    ref = simulate(small_case, backend="reference")
    assert fast.samples["slack_count"].max() >= 2, "the case must slacken droppers"
    assert fast.samples["dropper_slack"].any()
    scale = np.abs(ref.step_contact_force).max()
    assert np.abs(fast.step_contact_force - ref.step_contact_force).max() < 1e-9 * scale
    for name, values in ref.samples.items():
        if name == "iterations":
            continue
        tol = 1e-9 * max(np.abs(values).max(), 1e-30)
        assert np.abs(fast.samples[name] - values).max() <= tol, name
    assert np.array_equal(fast.samples["dropper_slack"], ref.samples["dropper_slack"])


def test_state_after_many_steps_matches(taichi, small_case):
    model = build_model(small_case)
    solver = make_solver(model, 2000)
    solver.advance(300)
    fast = solver.state()
    ref = reference.run(model, 300)
    for name in ("v", "vd", "a", "g"):
        a, b = getattr(fast, name), getattr(ref, name)
        assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max(), name
    assert np.array_equal(fast.flags.slack, ref.flags.slack)


def test_window_columns_equal_full_solves(taichi, small_case):
    import scipy.sparse.linalg as spla

    from taichi_ocl.taichi_solver import effective_matrix
    model = build_model(small_case)
    solver = make_solver(model, 2000)
    d0 = effective_matrix(model).tocsc()
    lu = spla.splu(d0)
    win = solver.dwin.to_numpy()
    lo, hi = solver.dlo.to_numpy(), solver.dhi.to_numpy()
    for d in (0, model.n_droppers // 2, model.n_droppers - 1):
        e = np.zeros(model.n_catenary)
        e[model.dropper_mw[d]], e[model.dropper_cw[d]] = 1.0, -1.0
        full = lu.solve(e)
        approx = np.zeros_like(full)
        approx[lo[d]:hi[d]] = win[d, : hi[d] - lo[d]]
        assert np.abs(approx - full).max() < 1e-15 * np.abs(full).max()
