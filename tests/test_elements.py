"""Element formulas against closed forms, and the pinned-beam frequencies of Eq. 17c."""

import numpy as np
import pytest
import scipy.linalg as sla

from taichi_ocl.elements import (
    beam_bending_stiffness,
    beam_consistent_load,
    beam_mass,
    beam_stiffness,
    beam_tension_stiffness,
    group_speed,
    hermite_shape,
    hermite_shape_dx,
    hermite_shape_dxx,
    pinned_beam_frequency,
    wave_speed,
)
from taichi_ocl.model import build_model

from .cases import beam_line, case


def test_shape_functions_interpolate_cubics_exactly():
    h = 0.7
    coeff = [0.3, -1.2, 0.8, 2.5]  # v(x) = c0 + c1 x + c2 x^2 + c3 x^3

    def v(x):
        return coeff[0] + coeff[1] * x + coeff[2] * x**2 + coeff[3] * x**3

    def dv(x):
        return coeff[1] + 2 * coeff[2] * x + 3 * coeff[3] * x**2

    nodal = np.array([v(0), dv(0), v(h), dv(h)])
    for xi in (0.0, 0.25, 0.6, 1.0):
        x = xi * h
        assert hermite_shape(xi, h) @ nodal == pytest.approx(v(x), abs=1e-12)
        assert hermite_shape_dx(xi, h) @ nodal == pytest.approx(dv(x), abs=1e-12)
        assert hermite_shape_dxx(xi, h) @ nodal == pytest.approx(
            2 * coeff[2] + 6 * coeff[3] * x, abs=1e-10)


def test_mass_matrix_carries_element_mass_and_stiffness_has_rigid_modes():
    h, rho = 0.5, 1.35
    m = beam_mass(rho, h)
    ones = np.array([1.0, 0.0, 1.0, 0.0])
    assert ones @ m @ ones == pytest.approx(rho * h)
    k = beam_stiffness(20000.0, 195.0, h)
    rotation = np.array([0.0, 1.0, h, 1.0])  # rigid rotation v = x: bends nothing
    assert np.allclose(k @ ones, 0.0)
    assert np.allclose(beam_bending_stiffness(195.0, h) @ rotation, 0.0, atol=1e-9)
    # a rotated string is stretched: tension energy T h / 2 for unit slope
    assert rotation @ beam_tension_stiffness(20000.0, h) @ rotation == pytest.approx(20000.0 * h)
    assert np.allclose(k, k.T) and np.allclose(m, m.T)
    assert beam_consistent_load(2.0, h)[[0, 2]].sum() == pytest.approx(2.0 * h)


def test_eq16_wave_speeds_of_notes():
    # seed Table 3 (its columns are m/s): T = 12 kN, rho = 0.987, EI = 130 give 111.0, 115,
    # 125 m/s at 20, 50, 100 Hz
    for f, c in ((20, 111.0), (50, 115.0), (100, 125.0)):
        assert wave_speed(f, 12000.0, 0.987, 130.0) == pytest.approx(c, abs=0.6)
    assert wave_speed(0.0, 12000.0, 0.987, 130.0) == pytest.approx(np.sqrt(12000 / 0.987))
    # group speed exceeds phase speed in a stiff string
    assert group_speed(50, 12000.0, 0.987, 130.0) > wave_speed(50, 12000.0, 0.987, 130.0)


def _fe_frequencies(length, h, n_modes, **wire):
    model = build_model(case({"duration_s": 0.1, "solver": {"element_length_m": h}},
                             beam_line(length, **wire)))
    free = np.setdiff1d(np.arange(model.n_catenary), model.fixed)
    k = model.stiffness[free][:, free].toarray()
    m = model.mass[free][:, free].toarray()
    return np.sqrt(sla.eigh(k, m, eigvals_only=True, subset_by_index=[0, n_modes - 1]))


def _rate(tension, ei, mode=10, sizes=(2.5, 1.25, 0.625)):
    exact = pinned_beam_frequency(mode, 50.0, tension, 0.987, ei)
    err = [abs(_fe_frequencies(50.0, h, mode, tension_N=tension,
                               bending_stiffness_N_m2=ei)[mode - 1] - exact) / exact
           for h in sizes]
    return np.diff(np.log(err))[-1] / np.diff(np.log(sizes))[-1]


def test_pinned_beam_frequencies_match_eq17c():
    length, T, rho, ei = 50.0, 12000.0, 0.987, 130.0
    exact = np.array([pinned_beam_frequency(j, length, T, rho, ei) for j in range(1, 41)])
    fe = _fe_frequencies(length, 0.5, 40)
    assert np.allclose(fe[:10], exact[:10], rtol=1e-6)
    assert np.allclose(fe, exact, rtol=2e-4)


def test_frequency_convergence_rates():
    # Hermite cubics: eigenvalue error ~ h^(2(p+1-m)), p = 3: h^4 for bending (m = 2),
    # h^6 for the tension (string) term (m = 1); the tensioned beam lies in between.
    assert 3.8 < _rate(1e-6, 130.0) < 4.2
    assert 5.5 < _rate(12000.0, 0.0) < 6.3
    assert 4.0 < _rate(12000.0, 130.0) < 6.0


def test_wire_assembly_equals_the_element_by_element_loop():
    """assemble_wire and wire_weight_load compute each element length's matrices once; on an
    uneven mesh they give exactly (bit for bit) what a plain loop over the elements gives."""
    import scipy.sparse as sp

    from taichi_ocl.mesh import assemble_wire, dof, wire_weight_load

    x = np.concatenate([np.arange(0.0, 10.0, 0.5), [10.2, 10.7, 11.0], 11.0 + np.arange(1, 9) * 0.45])
    n = 4 * len(x)
    rows, cols, mv, kv, f = [], [], [], [], np.zeros(n)
    for e, h in enumerate(np.diff(x)):
        idx = [dof(e, 1), dof(e, 1, True), dof(e + 1, 1), dof(e + 1, 1, True)]
        me, ke = beam_mass(1.35, h), beam_stiffness(20000.0, 195.0, h)
        for a in range(4):
            for b in range(4):
                rows.append(idx[a])
                cols.append(idx[b])
                mv.append(me[a, b])
                kv.append(ke[a, b])
        f[idx] += beam_consistent_load(-13.2, h)
    m, k = assemble_wire(x, 1, 20000.0, 1.35, 195.0, n)
    for got, vals in ((m, mv), (k, kv)):
        want = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
        assert np.array_equal(got.indptr, want.indptr) and np.array_equal(got.indices, want.indices)
        assert np.array_equal(got.data, want.data)
    assert np.array_equal(wire_weight_load(x, 1, 13.2, n), f)
