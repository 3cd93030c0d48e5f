"""Seed Eq. 20 / Table 4: reflection of a contact-wire wave at a dropper (m_cl = 0)."""

import numpy as np
import pytest

from taichi_ocl.simulate import simulate

from .cases import CW_HONAM, NO_DAMPING, case


def reflection_coefficient(rho_m, tension_m):
    """Incident and reflected velocity pulses 50 m before a rigid, massless dropper."""
    line = {"n_spans": 1, "span_length_m": 400.0, "dropper_positions_m": [200.0],
            "gravity_m_s2": 0.5, "system_height_m": 3.0,  # a long span: keep the statics sane
            "contact_wire": dict(CW_HONAM, damping=NO_DAMPING),
            "messenger_wire": {"tension_N": tension_m, "linear_density_kg_m": rho_m,
                               "bending_stiffness_N_m2": 29.0, "damping": NO_DAMPING},
            "droppers": {"stiffness_N_m": 1e8, "damping_N_s_m": 0.0, "mass_kg": 0.0}}
    run = {"duration_s": 1.8,
           "loads": [{"target": "contact", "x_m": 100.0, "amplitude_N": 10.0, "kind": "gaussian",
                      "start_s": 0.2, "duration_s": 0.02}],
           "output": {"every_step": True, "droppers": [0],
                      "points": [{"wire": "contact", "x_m": 150.0}]}}
    r = simulate(case(run, line))
    assert not r.samples["dropper_slack"].any()
    t, u = r.samples["time"], r.samples["point_velocity"][:, 0]
    c = np.sqrt(CW_HONAM["tension_N"] / CW_HONAM["linear_density_kg_m"])
    incident = np.abs(t - (0.2 + 50.0 / c)) < 0.15
    reflected = np.abs(t - (0.2 + 150.0 / c)) < 0.15
    sign = np.sign(u[reflected][np.argmax(np.abs(u[reflected]))]
                   * u[incident][np.argmax(np.abs(u[incident]))])
    # energy ratio: insensitive to the slight dispersion of the pulse by bending stiffness
    return sign * np.sqrt(np.sum(u[reflected] ** 2) / np.sum(u[incident] ** 2))


def eq20(rho_m, tension_m, rho_c=0.987, tension_c=12000.0):
    zm, zc = np.sqrt(rho_m * tension_m), np.sqrt(rho_c * tension_c)
    return -2 * zm / (2 * zm + 2 * zc)


@pytest.mark.parametrize("rho_m,tension_m,table4", [(0.605, 12000.0, -0.4391),
                                                    (0.968, 19200.0, -0.5561)])
def test_reflection_at_a_dropper(taichi, rho_m, tension_m, table4):
    assert eq20(rho_m, tension_m) == pytest.approx(table4, abs=1e-4)
    assert reflection_coefficient(rho_m, tension_m) == pytest.approx(table4, rel=0.005)
