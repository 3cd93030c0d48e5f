"""Reflection at a massive dropper: Eq. 20 against simulation (Table 4, Fig. 15)."""

from __future__ import annotations

import logging

import numpy as np

from ..config import build_case
from .common import (
    HONAM_CW,
    HONAM_SPAN,
    MID_SPAN_START,
    NO_DAMPING,
    Study,
    _intervals,
    _simulate,
    _source,
    honam_case,
)

log = logging.getLogger(__name__)


def eq20(rho_m: float, tension_m: float, rho_c: float = 0.987, tension_c: float = 12000.0,
         clamp_mass: float = 0.0, omega: float = 0.0) -> complex:
    """Seed Eq. 20: reflection coefficient of a CW wave at a rigid dropper."""
    zm, zc = np.sqrt(rho_m * tension_m), np.sqrt(rho_c * tension_c)
    num = -(1j * omega * clamp_mass + 2 * zm)
    return complex(num / (1j * omega * clamp_mass + 2 * zm + 2 * zc))


def reflection_coefficient(rho_m: float, tension_m: float) -> float:
    """Reflection of a velocity pulse on the CW at one stiff, massless dropper (simulated).

    A 400 m two-wire line with one dropper at 200 m (kd = 1e8 N/m, no damping); a Gaussian
    force pulse at 100 m; incident and reflected pulses 50 m before the dropper, compared by
    energy (insensitive to the slight dispersion by bending stiffness).
    """
    line = {"n_spans": 1, "span_length_m": 400.0, "dropper_positions_m": [200.0],
            "gravity_m_s2": 0.5, "system_height_m": 3.0,  # a long span: keep the statics sane
            "contact_wire": dict(HONAM_CW, damping=NO_DAMPING),
            "messenger_wire": {"tension_N": tension_m, "linear_density_kg_m": rho_m,
                               "bending_stiffness_N_m2": 29.0, "damping": NO_DAMPING},
            "droppers": {"stiffness_N_m": 1e8, "damping_N_s_m": 0.0, "mass_kg": 0.0}}
    run = {"duration_s": 1.8,
           "loads": [{"target": "contact", "x_m": 100.0, "amplitude_N": 10.0, "kind": "gaussian",
                      "start_s": 0.2, "duration_s": 0.02}],
           "output": {"every_step": True, "droppers": [0],
                      "points": [{"wire": "contact", "x_m": 150.0}]}}
    r = _simulate(build_case(run, line, source=_source("reflection at a dropper (Table 4)")))
    if r.samples["dropper_slack"].any():
        raise RuntimeError("the dropper went slack: the pulse is too strong")
    t, u = r.samples["time"], r.samples["point_velocity"][:, 0]
    c = np.sqrt(HONAM_CW["tension_N"] / HONAM_CW["linear_density_kg_m"])
    incident = np.abs(t - (0.2 + 50.0 / c)) < 0.15
    reflected = np.abs(t - (0.2 + 150.0 / c)) < 0.15
    sign = np.sign(u[reflected][np.argmax(np.abs(u[reflected]))]
                   * u[incident][np.argmax(np.abs(u[incident]))])
    return float(sign * np.sqrt(np.sum(u[reflected] ** 2) / np.sum(u[incident] ** 2)))


def table4() -> Study:
    """Seed Table 4: MW impedance cases; Eq. 20 against the simulated reflection (m_cl = 0)."""
    nums = {}
    for case_no, (rho, tension, paper_r) in enumerate(((0.605, 12000.0, -0.4391),
                                                        (0.968, 19200.0, -0.5561)), start=1):
        nums[f"case{case_no}"] = {
            "rho_m_kg_m": rho, "tension_m_N": tension,
            "wave_speed_m_s": float(np.sqrt(tension / rho)),
            "impedance": float(np.sqrt(rho * tension)), "table4_r": paper_r,
            "eq20_r": eq20(rho, tension).real, "simulated_r": reflection_coefficient(rho, tension)}
    return Study(nums)


def fig15() -> Study:
    """Force on the dropper next to a bracket at 220 km/h: clamp mass and MW impedance."""
    index = int(MID_SPAN_START / HONAM_SPAN) * 10
    variants = {
        "clamp_0.2kg": {},
        "clamp_1.2kg": {"line.droppers.contact_wire_clamp_mass_kg": 1.0},
        "impedance_85.2": {},
        "impedance_136.3": {"line.messenger_wire.linear_density_kg_m": 0.968,
                            "line.messenger_wire.tension_N": 19200.0},
    }
    nums, hist = {}, {}
    for name, changes in variants.items():
        changes = dict(changes, **{"run.output": {"every_step": True, "droppers": [index]}})
        r = _simulate(honam_case(220.0, **changes))
        f = r.samples["dropper_force"][:, 0]
        t = r.samples["time"]
        slack = r.samples["dropper_slack"][:, 0] > 0
        x_drop = MID_SPAN_START + 2.5
        t_pass = (x_drop - r.model.start_position) / r.model.speed
        w = np.abs(t - t_pass) < 1.0
        nums[name] = {"range_N": float(f[w].max() - f[w].min()), "std_N": float(f[w].std()),
                      "slack_intervals": len(_intervals(slack, t)),
                      "static_force_N": float(r.model.static.dropper_force[index])}
        hist[name] = (t[w] - t_pass, f[w])
    return Study(nums, {"dropper_force_by_time": hist})
