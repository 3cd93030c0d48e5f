"""Pantograph: Eq. 19 receptance, closed form against matrices and against the simulation."""

import numpy as np
import pytest

from taichi_ocl.config import PantographConfig, from_table
from taichi_ocl.driver import simulate
from taichi_ocl.pantograph import build_pantograph, receptance, receptance_eq19, static_displacements
from taichi_ocl.paper import simulated_receptance

from .cases import DSA380, EN_PANTOGRAPH, beam_line, case

DSA = (7.12, 6.0, 5.8, 9430.0, 14100.0, 0.1, 70.0)  # m_u, m_m, m_l, k_u, k_m, k_l, c_l
FREQS = np.array([1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0])


def _model(table):
    return build_pantograph(from_table(PantographConfig, table, "test"), 0.0, 0.0)


def test_matrix_receptance_equals_eq19():
    assert np.allclose(receptance(_model(DSA380), FREQS), receptance_eq19(*DSA, FREQS), rtol=1e-12)


def test_static_equilibrium_passes_the_uplift_to_the_head():
    for table in (DSA380, EN_PANTOGRAPH):
        p = _model(table)
        q = static_displacements(p)
        f = p.load.copy()
        f[0] -= p.static_contact_force
        assert np.allclose(p.stiffness[:p.levels, :p.levels] @ q[:p.levels], f[:p.levels])


def test_the_static_levels_are_measured_from_the_unstretched_springs():
    """docs/output.md: the lowest mass at 0, each above it lower by the static force over the
    springs below it (the EN 50318 head at -120 N / 4200 N/m = -28.6 mm), not zero."""
    from taichi_ocl.config import BUNDLED, load_case
    from taichi_ocl.model import build_model

    p = build_model(load_case(BUNDLED / "en50318_250.toml")).pantographs[0]
    q = static_displacements(p)
    assert q[0] == pytest.approx(-120.0 / 4200.0, rel=1e-12) and abs(q[1]) < 1e-12
    assert round(q[0] * 1e3, 1) == -28.6


def test_aero_force_on_upper_frame():
    p = build_pantograph(from_table(PantographConfig, dict(DSA380, aero_coefficients=[0, 0, 1e-3]),
                                    "test"), 300.0, 0.0)
    assert p.load[1] == pytest.approx(90.0) and p.static_contact_force == pytest.approx(160.0)


def test_simulated_receptance_matches_eq19(taichi):
    # multi-sine force on the head, slowly ramped in; no contact, no static uplift
    measured = simulated_receptance(FREQS, head_damping=0.0)
    expected = receptance_eq19(*DSA, FREQS)
    assert np.all(np.abs(measured - expected) / np.abs(expected) < 0.03)


def test_one_way_roof_damper(taichi):
    """The lowest mass is damped harder moving down than up (here 280 against 70 N s/m)."""
    peaks = {}
    for sign in (1.0, -1.0):
        run = {"duration_s": 0.6, "contact": {"stiffness_N_m": 0.0},
               "loads": [{"target": "pantograph", "level": 2, "amplitude_N": 50.0 * sign,
                          "kind": "half_sine", "start_s": 0.01, "duration_s": 0.05}],
               "train": {"speed_km_h": 0.0, "start_position_m": 10.0,
                         "pantographs": [{"model": "dsa380", "static_force_N": 0.0}]},
               "output": {"every_step": True}}
        table = dict(DSA380, roof_damping_down_N_s_m=280.0)
        r = simulate(case(run, beam_line(20.0), [table]))
        low = r.samples["levels"][:, 0, 2]
        peaks[sign] = np.abs(low).max()
    # the same impulse moves the lowest mass much less downwards than upwards
    assert peaks[-1.0] < 0.5 * peaks[1.0]
