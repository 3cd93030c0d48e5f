"""Configuration: bundled files load; bad input gives messages that name key, value, unit."""

import pytest

from taichi_ocl.config import BUNDLED, ConfigError, DampingConfig, load_case

from .cases import DSA380, beam_line, case, honam_line

RUNS = sorted(p.name for p in BUNDLED.glob("*.toml")
              if "[line]" not in p.read_text() and "[pantograph]" not in p.read_text())


@pytest.mark.parametrize("name", RUNS)
def test_bundled_run_files_load(name):
    c = load_case(BUNDLED / name)
    assert c.line.n_spans >= 1 and c.pantographs


def test_run_files_found():
    assert {"en50318_250.toml", "en50318_300.toml", "honam_dsa380_160.toml"} <= set(RUNS)


def _run(speed=100.0, **kw):
    run = {"train": {"speed_km_h": speed, "start_position_m": 5.0}, "duration_s": 0.1}
    run.update(kw)
    return run


BAD = [
    # (run overrides, line overrides, pantograph overrides, expected text in the message)
    ({}, {"span_length_m": -50.0}, {}, "span_length_m' = -50.0: expected a number > 0.0 [m]"),
    ({}, {"n_spans": 2.5}, {}, "n_spans' = 2.5: expected a whole number"),
    ({}, {"contact_wire": {"tension_N": "12kN", "linear_density_kg_m": 1.0,
                           "bending_stiffness_N_m2": 1.0}}, {}, "tension_N' = '12kN'"),
    ({}, {"dropper_positions_m": [2.5, 60.0]}, {}, "dropper_positions_m[1]' = 60.0"),
    ({}, {"dropper_positions_m": [7.5, 2.5]}, {}, "strictly increasing"),
    ({}, {"spam_length_m": 50.0}, {}, "did you mean 'span_length_m'"),
    ({}, {}, {"masses_kg": [7.0, -1.0, 5.0]}, "masses_kg[1]' = -1.0: expected a number > 0.0 [kg]"),
    ({}, {}, {"stiffnesses_N_m": [1.0]}, "3 values, one per mass"),
    ({"train": {"speed_km_h": 100.0, "start_position_m": 500.0}}, {}, {},
     "a start position on the line [0, 150.0] [m]"),
    ({"solver": {"hht_alpha": -0.5}}, {}, {}, "hht_alpha' = -0.5: expected a number >= -0.333"),
    ({"solver": {"time_step": 0.001}}, {}, {}, "did you mean 'time_step_s'"),
    ({"duration_s": 0.0}, {}, {}, "duration_s' = 0.0: expected a number > 0.0 [s]"),
    ({"contact": {"bilateral": "yes"}}, {}, {}, "bilateral' = 'yes': expected true or false"),
]


@pytest.mark.parametrize("run_kw,line_kw,panto_kw,expected", BAD)
def test_bad_input_messages(run_kw, line_kw, panto_kw, expected):
    line = honam_line(3)
    line.update(line_kw)
    with pytest.raises(ConfigError) as err:
        case(_run(**run_kw), line, [dict(DSA380, **panto_kw)])
    assert expected in str(err.value)


def test_missing_key_names_unit_and_meaning():
    line = beam_line(50.0)
    del line["contact_wire"]["tension_N"]
    with pytest.raises(ConfigError, match=r"missing key 'line.contact_wire.tension_N' \[N\]"):
        case(_run(), line)


def test_modal_damping_is_exact_at_both_frequencies():
    import math
    d = DampingConfig(model="modal", ratio=0.02, frequencies_Hz=(1.0, 20.0))
    a, b = d.rayleigh()
    for f in (1.0, 20.0):
        w = 2 * math.pi * f
        assert a / (2 * w) + b * w / 2 == pytest.approx(0.02)
