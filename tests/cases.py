"""Small cases shared by the tests, built from plain tables."""

from taichi_ocl.config import build_case

CW_HONAM = {"tension_N": 12000.0, "linear_density_kg_m": 0.987, "bending_stiffness_N_m2": 130.0}
MW_HONAM = {"tension_N": 12000.0, "linear_density_kg_m": 0.605, "bending_stiffness_N_m2": 29.0}
NO_DAMPING = {"model": "rayleigh", "mass_coefficient": 0.0, "stiffness_coefficient": 0.0}
HONAM_DROPPERS = [2.5, 7.5, 12.5, 17.5, 22.5, 27.5, 32.5, 37.5, 42.5, 47.5]

DSA380 = {"name": "DSA380", "masses_kg": [7.12, 6.0, 5.8],
          "stiffnesses_N_m": [9430.0, 14100.0, 0.1], "dampings_N_s_m": [0.0, 0.0, 70.0],
          "static_force_N": 70.0}
#: a script that starts the runtime and compiles one small kernel (run in a subprocess by the
#: tests of the offline cache and of the process's end)
FILL_KERNEL_SCRIPT = """
from taichi_ocl import runtime
runtime.init(threads=1)
import taichi as ti
x = ti.field(ti.f64, shape=4)
@ti.kernel
def fill():
    for i in x:
        x[i] = 2.0
fill()
"""
EN_PANTOGRAPH = {"name": "EN 50318", "masses_kg": [7.2, 15.0],
                 "stiffnesses_N_m": [4200.0, 50.0], "dampings_N_s_m": [10.0, 90.0],
                 "static_force_N": 120.0}


def beam_line(length, damping=None, **cw):
    """A single pinned-pinned tensioned beam (contact wire only)."""
    wire = dict(CW_HONAM, **cw)
    if damping is not None:
        wire["damping"] = damping
    return {"n_spans": 1, "span_length_m": length, "contact_wire": wire}


def honam_line(n_spans=3, damping=True, **overrides):
    """Honam simple catenary (seed Table 2) with a few spans."""
    cw, mw = dict(CW_HONAM), dict(MW_HONAM)
    if not damping:
        cw["damping"] = mw["damping"] = NO_DAMPING
    else:
        cw["damping"] = {"model": "modal", "ratio": 0.01}
        mw["damping"] = {"model": "modal", "ratio": 0.05}
    line = {"n_spans": n_spans, "span_length_m": 50.0, "dropper_positions_m": HONAM_DROPPERS,
            "presag_ratio": 0.0005, "contact_wire": cw, "messenger_wire": mw,
            "droppers": {"stiffness_N_m": 1e5, "damping_N_s_m": 5.0, "mass_kg": 0.4},
            "supports": {"registration_arm_stiffness_N_m": 213.0,
                         "registration_arm_mass_kg": 2.6, "bracket_stiffness_N_m": 2e6}}
    line.update(overrides)
    return line


def case(run, line, pantographs=()):
    return build_case(run, line, list(pantographs))


def sectioned_line(n_sections=2, spans=6, overlap=3, rise=0.3, **section_overrides):
    """Honam tension sections joined by overlaps (a [line] table of sections)."""
    sec = honam_line(spans, **section_overrides)
    return {"name": "test line", "overlap_spans": overlap, "overlap_rise_m": rise,
            "sections": [dict(sec, repeat=n_sections)]}
