"""Configuration: bundled files load; bad input gives messages that name key, value, unit."""

import dataclasses
import logging
from pathlib import Path

import pytest

from taichi_ocl.config import BUNDLED, ConfigError, DampingConfig, load_case, load_pantograph

from .cases import DSA380, beam_line, case, honam_line

RUNS = sorted(p.name for p in BUNDLED.glob("*.toml")
              if "[line]" not in p.read_text() and "[pantograph]" not in p.read_text()
              and not p.name.startswith("sweep_"))


@pytest.mark.parametrize("name", RUNS)
def test_bundled_run_files_load(name):
    c = load_case(BUNDLED / name)
    assert c.line.n_spans >= 1 and c.pantographs


def test_run_files_found():
    assert {"en50318_250.toml", "en50318_300.toml", "honam_dsa380_160.toml"} <= set(RUNS)


def _run(speed=100.0, **kw):
    run = {"train": {"speed_km_h": speed, "start_position_m": 5.0}, "duration_s": 0.1}
    run.update(kw)
    return {k: v for k, v in run.items() if v is not None}


BAD = [
    # (run overrides, line overrides, pantograph overrides, expected text in the message)
    ({}, {"span_length_m": -50.0}, {}, "span_length_m' = -50.0: expected a number > 0.0 [m]"),
    ({}, {"n_spans": 2.5}, {}, "n_spans' = 2.5: expected a whole number"),
    ({}, {"contact_wire": {"tension_N": "12kN", "linear_density_kg_m": 1.0,
                           "bending_stiffness_N_m2": 1.0}}, {}, "tension_N' = '12kN'"),
    ({}, {"dropper_positions_m": [2.5, 60.0]}, {}, "dropper_positions_m[1]' = 60.0"),
    ({}, {"dropper_positions_m": [7.5, 2.5]}, {}, "strictly increasing"),
    ({}, {"spam_length_m": 50.0}, {}, "did you mean 'line.span_length_m'"),
    ({}, {}, {"masses_kg": [7.0, -1.0, 5.0]}, "masses_kg[1]' = -1.0: expected a number > 0.0 [kg]"),
    ({}, {}, {"stiffnesses_N_m": [1.0]}, "3 values, one per mass"),
    ({"train": {"speed_km_h": 100.0, "start_position_m": 500.0}}, {}, {},
     "a start position on the line [0, 150.0] [m]"),
    # with no duration: the start is checked before the end position the message would ask
    # for (which could not help: a newcomer's trial)
    ({"duration_s": None, "train": {"speed_km_h": 100.0, "start_position_m": 500.0}}, {}, {},
     "key 'train.start_position_m' = 500: expected a position on the line, before its end at "
     "150 m [m]"),
    ({"duration_s": None, "train": {"speed_km_h": 100.0, "start_position_m": 120.0}}, {}, {},
     "starts at 120 m, at or beyond the end position 100 m (the default: the line's end at "
     "150 m less its last span); set 'end_position_m' (up to 150 m)"),
    ({"solver": {"hht_alpha": -0.5}}, {}, {}, "hht_alpha' = -0.5: expected a number >= -1/3"),
    ({"solver": {"time_step": 0.001}}, {}, {}, "did you mean 'solver.time_step_s'"),
    ({"duration_s": 0.0}, {}, {}, "duration_s' = 0.0: expected a number > 0.0 [s]"),
    ({"contact": {"bilateral": "yes"}}, {}, {}, "bilateral' = 'yes': expected true or false"),
    ({}, {"contact_wire": {"tension_N": 1.0, "linear_density_kg_m": 0.0,
                           "bending_stiffness_N_m2": 1.0}}, {},
     "linear_density_kg_m' = 0.0: expected a number > 0.0 [kg/m]"),
    ({}, {"contact_wire": {"tension_N": 1.0, "linear_density_kg_m": 1.0,
                           "bending_stiffness_N_m2": -5.0}}, {},
     "bending_stiffness_N_m2' = -5.0: expected a number >= 0.0 [N m^2]"),
    ({}, {"contact_wire": {"tension_N": 1.0, "linear_density_kg_m": 1.0,
                           "bending_stiffness_N_m2": 1.0, "damping": {"model": "viscous"}}}, {},
     "model' = 'viscous': expected one of 'rayleigh', 'modal'"),
    ({}, {"contact_wire": {"tension_N": 1.0, "linear_density_kg_m": 1.0,
                           "bending_stiffness_N_m2": 1.0, "damping": {"ratio": 1.5}}}, {},
     "ratio' = 1.5: expected a number <= 1.0"),
    ({}, {"contact_wire": {"tension_N": 1.0, "linear_density_kg_m": 1.0,
                           "bending_stiffness_N_m2": 1.0,
                           "damping": {"ratio": 0.01, "frequencies_Hz": [20.0, 1.0]}}}, {},
     "two increasing frequencies"),
    ({}, {"messenger_wire": None}, {}, "there is no 'messenger_wire' table"),
    ({}, {"droppers": {"stiffness_N_m": 0.0}}, {},
     "stiffness_N_m' = 0.0: expected a number > 0.0 [N/m]"),
    ({}, {"presag_ratio": 0.1}, {}, "presag_ratio' = 0.1: expected a number <= 0.05"),
    ({}, {"n_spans": 0}, {}, "n_spans' = 0: expected a number >= 1"),
    ({}, {"supports": None}, {}, "3 spans need a 'supports' table"),
    ({}, {"droppers": {"stiffness_N_m": 1e5, "mass_kg": "heavy"}}, {}, "mass_kg' = 'heavy'"),
    ({}, {"droppers": {"stiffness_N_m": 1e5, "axial_stiffness_N": 2e5}}, {},
     "give either 'line.droppers.stiffness_N_m' = 100000.0 (one stiffness for every dropper) or "
     "'line.droppers.axial_stiffness_N' = 200000.0 (EA, k = EA / L per dropper), not both"),
    ({}, {"droppers": {"damping_N_s_m": 5.0}}, {},
     "missing key 'line.droppers.stiffness_N_m' [N/m] (one stiffness for every dropper) or "
     "'line.droppers.axial_stiffness_N' [N]"),
    ({}, {"droppers": {"axial_stiffness_N": 0.0}}, {},
     "axial_stiffness_N' = 0.0: expected a number > 0.0 [N]"),
    ({}, {"droppers": {"stiffness_N_m": 1e5, "mass_kg": 0.4, "mass_per_length_kg_m": 0.117}}, {},
     "give either 'line.droppers.mass_kg' = 0.4 (one mass for every dropper) or "
     "'line.droppers.mass_per_length_kg_m' = 0.117 (m = rho L per dropper), not both"),
    ({}, {"droppers": {"stiffness_N_m": 1e5, "mass_per_length_kg_m": -0.1}}, {},
     "mass_per_length_kg_m' = -0.1: expected a number >= 0.0 [kg/m]"),
    ({}, {"presag_between": "anchors"}, {},
     "presag_between' = 'anchors': expected one of 'supports', 'end_droppers'"),
    ({}, {"presag_between": "end_droppers", "span_dropper_positions_m": [[10.0, 40.0], [25.0],
                                                                        [10.0, 40.0]]}, {},
     "presag_between' = 'end_droppers': expected 'supports' here: span 1 has one dropper (25.0 m)"),
    ({}, {}, {"masses_kg": [1.0, 1.0, 1.0, 1.0], "stiffnesses_N_m": [1.0] * 4,
              "dampings_N_s_m": [1.0] * 4}, "expected 1, 2 or 3 masses [kg]"),
    ({}, {}, {"aero_level": 5}, "aero_level' = 5: expected a level index below 3"),
    ({}, {}, {"aero_coefficients": [1.0, 2.0]}, "expected three values"),
    ({}, {}, {"static_force_N": -70.0}, "static_force_N' = -70.0: expected a number >= 0.0 [N]"),
    ({}, {}, {"dampings_N_s_m": "70"}, "dampings_N_s_m' = '70': expected a list [N s/m]"),
    ({"solver": {"element_length_m": 0.0}}, {}, {}, "element_length_m' = 0.0: expected a number > 0.0 [m]"),
    ({"solver": {"backend": "gpu"}}, {}, {}, "backend' = 'gpu': expected one of 'taichi', 'reference'"),
    ({"end_position_m": 900.0}, {}, {}, "end_position_m' = 900.0: expected a position between"),
    ({"loads": [{"target": "catenary", "amplitude_N": 1.0}]}, {}, {},
     "target' = 'catenary': expected one of 'contact', 'messenger', 'pantograph'"),
    ({"loads": [{"target": "contact", "x_m": -3.0, "amplitude_N": 1.0}]}, {}, {},
     "loads[0].x_m' = -3.0: expected a position in [0, 150.0] [m]"),
    ({"loads": [{"target": "contact", "x_m": 3.0}]}, {}, {}, "missing key 'loads[0].amplitude_N' [N]"),
    ({"loads": [{"target": "pantograph", "pantograph": 2, "amplitude_N": 1.0}]}, {}, {},
     "loads[0].pantograph' = 2: expected an index below 1"),
    ({"output": {"points": [{"wire": "contact", "x_m": 400.0}]}}, {}, {},
     "output.points[0].x_m' = 400.0"),
    ({"output": {"droppers": [99]}}, {}, {}, "output.droppers[0]' = 99: expected a dropper index below 30"),
    ({"output": {"strain_points_m": [-1.0]}}, {}, {}, "output.strain_points_m[0]' = -1.0"),
    ({"train": {"speed_km_h": 100.0, "pantographs": [{"model": "x", "offset_m": 10.0}]}}, {}, {},
     "0 for the leading pantograph"),
    ({"train": {"speed_km_h": 0.0}, "duration_s": None}, {}, {}, "'duration_s' is required"),
    ({"train": 5}, {}, {}, "train' = 5: expected a table"),
    ({"analysis": {"supply": "DC750"}}, {}, {}, "supply' = 'DC750': expected one of 'AC'"),
    ({"output": {"sample_spacing_m": -0.2}}, {}, {}, "sample_spacing_m' = -0.2: expected a number > 0.0 [m]"),
    # nonsense that used to be accepted silently
    ({"contact": {"stiffness_N_m": 0.0}}, {}, {},
     "contact.stiffness_N_m' = 0.0: expected a number > 0 (0 decouples the pantographs"),
    ({}, {}, {"aero_coefficients": [0.0, 0.0, -0.02]},
     "give -200 N at 100 km/h, which with the static uplift 70 N pulls the pantograph down"),
    ({"analysis": {"filter_cutoff_Hz": 600.0}}, {}, {},
     "filter_cutoff_Hz' = 600.0: expected a frequency below the Nyquist frequency"),
    ({"analysis": {"stretch_start_m": -10.0, "stretch_end_m": 50.0}}, {}, {},
     "stretch_start_m' = -10.0: expected a position on the line [0, 150.0] [m]"),
    ({"analysis": {"stretch_start_m": 100.0, "stretch_end_m": 50.0}}, {}, {},
     "analysed stretch 100-50 m: expected analysis.stretch_start_m < analysis.stretch_end_m"),
    ({"analysis": {"stretch_start_m": 100.0, "stretch_end_m": 140.0}}, {}, {},
     "pantograph 0 travels only 5-7.77778 m during the run and never reaches it"),
    ({}, {"n_spans": 10_000_000}, {}, "the mesh would have 1e+09 stations"),
    ({"solver": {"element_length_m": 1e-5}}, {}, {}, "the mesh would have 1.5e+07 stations"),
    ({"duration_s": 1e9}, {}, {}, "contact-force history (duration) 1.49e+04"),
    ({"solver": {"steps_per_launch": 10**9}}, {}, {}, "launch buffers (solver.steps_per_launch) 380"),
]


@pytest.mark.parametrize("run_kw,line_kw,panto_kw,expected", BAD)
def test_bad_input_messages(run_kw, line_kw, panto_kw, expected):
    line = honam_line(3)
    line.update(line_kw)
    line = {k: v for k, v in line.items() if v is not None}
    with pytest.raises(ConfigError) as err:
        case(_run(**run_kw), line, [dict(DSA380, **panto_kw)])
    assert expected in str(err.value)


def test_old_key_names_of_the_analysed_stretch_are_read_with_a_deprecation_message(caplog):
    old = case(_run(duration_s=0.5, analysis={"section_start_m": 10.0, "section_end_m": 40.0}),
               honam_line(3), [DSA380])
    new = case(_run(duration_s=0.5, analysis={"stretch_start_m": 10.0, "stretch_end_m": 40.0}),
               honam_line(3), [DSA380])
    assert old.run.analysis == new.run.analysis
    assert "key 'analysis.section_start_m' is deprecated, read as 'analysis.stretch_start_m'" \
        in caplog.text
    with pytest.raises(ConfigError, match="give 'analysis.stretch_end_m' only: "
                                          "'analysis.section_end_m' is its old name"):
        case(_run(analysis={"section_end_m": 40.0, "stretch_end_m": 40.0}), honam_line(3),
             [DSA380])
    bundled = load_case("en50318_250.toml", overrides={"analysis.section_start_m": 250.0})
    assert bundled.run.analysis.stretch_start_m == 250.0  # an old-name override of a new key
    assert "override 'analysis.section_start_m' is deprecated" in caplog.text


def test_a_simple_catenary_is_a_line_of_one_section():
    c = case(_run(), honam_line(3), [DSA380])
    assert len(c.line.sections) == 1 and c.line.n_spans == 3 and c.line.length_m == 150.0
    assert c.to_dict()["line"]["n_spans"] == 3  # the file form: keys such as line.n_spans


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


def test_range_warnings():
    from taichi_ocl.model import build_model, range_warnings

    fine = build_model(case(_run(speed=160.0), honam_line(3), [DSA380]))
    assert range_warnings(fine) == []
    fast = build_model(case(_run(speed=320.0, solver={"time_step_s": 0.003,
                                                      "element_length_m": 1.0}),
                            honam_line(3), [DSA380]))
    text = " ".join(range_warnings(fast))
    assert "of the contact-wire wave speed" in text and "above 1 ms" in text
    assert "longer than 0.5 m" in text and "per step" in text
    # just over the limit: not rounded to it ("278 km/h is 70% ... asks for at most 70 %")
    edge = build_model(case(_run(speed=278.0), honam_line(3), [DSA380]))
    assert "speed 278 km/h is 70.03 % of the contact-wire wave speed 397 km/h" in \
        " ".join(range_warnings(edge))
    # a trailing pantograph the run takes over part of the stretch: said, and its part shown
    # beside the table (its statistics were of 45 of 120 m, unsaid: a newcomer's trial)
    from taichi_ocl.cli import format_statistics
    from taichi_ocl.driver import simulate

    run = _run(speed=180.0, duration_s=1.5, analysis={"stretch_start_m": 30.0,
                                                      "stretch_end_m": 90.0})
    run["train"] = {"speed_km_h": 180.0, "start_position_m": 20.0,
                    "pantographs": [{"model": "a"}, {"model": "b", "offset_m": 15.0}]}
    two = case(run, honam_line(3), [DSA380, DSA380])
    warned = [w for w in range_warnings(build_model(two)) if "over part of" in w]
    assert warned == ["the run takes pantograph 1 (30-80 m) over part of the analysed stretch "
                      "30-90 m only: its statistics are of that part (a longer 'duration_s', or "
                      "analysis.stretch_start_m / stretch_end_m, for the whole; "
                      "analysis.partial_coverage_expected = true where it is meant)"]
    assert "part of the stretch only, where the run takes the pantograph: pantograph 1 over " \
        "30-80 m" in format_statistics(simulate(two))
    # a stretch the trailing pantograph cannot reach on the line: no longer run advised (one
    # was, and refused: a trial)
    far = case(dict(run, analysis={"stretch_start_m": 30.0, "stretch_end_m": 145.0}),
               honam_line(3), [DSA380, DSA380])
    (said,) = [w for w in range_warnings(build_model(far)) if "over part of" in w]
    assert "(pantograph 1 can reach 135 m at most, behind its train's first on the line: " \
        "analysis.stretch_start_m / stretch_end_m, for the whole;" in said
    assert "duration_s" not in said
    del run["analysis"]  # the default stretch, the line: where each pantograph runs, unwarned
    assert not [w for w in range_warnings(build_model(case(run, honam_line(3), [DSA380, DSA380])))
                if "over part of" in w]


FILE_FAULTS = [
    # (files to write, run file name, expected text)
    ({}, "absent.toml", "absent.toml: file not found"),
    ({"run.toml": "line = \"honam.toml\"\n[train\nspeed_km_h = 1\n"}, "run.toml", "not valid TOML"),
    ({"run.toml": "line = \"nowhere.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 0.0\n"},
     "run.toml", "key 'line' = 'nowhere.toml': no such file in "),
    ({"sub/run.toml": "line = \"nowhere.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 0.0\n"},
     "sub/run.toml", "sub (a path in a file is relative to that file's folder), nor a bundled "
                     "line file: "),
    ({"run.toml": "line = \"honam.tom\"\nduration_s = 1.0\n[train]\nspeed_km_h = 10.0\n"
                  "pantographs = [{ model = \"dsa380.toml\" }]\n"},
     "run.toml", "(did you mean 'honam.toml'?), nor a bundled line file: "),
    ({"run.toml": "line = \"honam.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 10.0\n"
                  "pantographs = [{ model = \"dsa380.toml\" }, { model = \"dsa38.toml\", "
                  "offset_m = 20.0 }]\n"},
     "run.toml", "key 'train.pantographs[1].model' = 'dsa38.toml': no such file in "),
    ({"run.toml": "line = \"l.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 0.0\n",
      "l.toml": "[pantograph]\nmasses_kg = [1.0]\n"}, "run.toml", "expected a single [line] table"),
    ({"run.toml": "line = \"honam.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 10.0\n"
                  "pantographs = [{ model = \"dsa380.toml\", offset_m = 0.0 },"
                  " { model = \"dsa380.toml\", offset_m = 600.0 }]\n"},
     "run.toml", "train.pantographs[1].offset_m' = 600.0 [m]: this pantograph runs 600 m behind "
                 "the leading one, which starts at 'train.start_position_m' = 0 m, so it would "
                 "start at -600 m, before the line's start (0 m). Set 'train.start_position_m' "
                 "to at least 600 m"),
    ({"run.toml": "line = \"honam.toml\"\nduration_s = 60.0\n[train]\nspeed_km_h = 100.0\n"
                  "pantographs = [{ model = \"dsa380.toml\" }]\n"}, "run.toml",
     "pantograph 0 would leave the line"),
    ({"run.toml": "line = \"honam.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 10.0\n"},
     "run.toml", "key 'train.pantographs' = []: expected at least one pantograph"),
    ({"run.toml": "line = \"honam.toml\"\nduration_s = 1.0\n"},
     "run.toml", "run.toml: no [train] table: expected one with 'speed_km_h' and 'pantographs'"),
    ({"run.toml": "line = \"honam.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 10.0\n"
                  "start_position_m = 60.0\npantographs = [{ model = \"dsa380.toml\" },"
                  " { model = \"dsa380.toml\", offset_m = 0.0 }]\n"},
     "run.toml", "train.pantographs[1].offset_m' = 0.0: expected a place of its own (pantograph 1 "
     "would run at the same position and speed as pantograph 0) [m]"),
    ({"run.toml": b"\x89HDF\r\n\x1a\n\x00\x00\x00\xff"}, "run.toml",
     "run.toml: not UTF-8 text (byte 0x89 at offset 0; it looks like an HDF5 file, a result "
     "perhaps"),
    ({"run.toml": b"\x89PNG\r\n\x1a\n\x00\x00\x00\xff"}, "run.toml",
     "run.toml: not UTF-8 text (byte 0x89 at offset 0; it looks like binary data)"),
    ({"run.toml": "line = \"honam.toml\"\n".encode("utf-16")}, "run.toml",
     "it looks like UTF-16 text): expected a TOML file in UTF-8"),
    ({"run.toml/x": ""}, "run.toml", "run.toml: is a directory; expected a TOML file"),
    ({"run.toml": "line = \"\"\nduration_s = 1.0\n[train]\nspeed_km_h = 0.0\n"}, "run.toml",
     "run.toml: key 'line' = '': names the folder "),  # ('.: is a directory', no key)
    ({"run.toml": "line = \"honam.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 10.0\n"
                  "pantographs = [{ model = \"../\" }]\n"}, "run.toml",
     "key 'train.pantographs[0].model' = '../': names the folder "),
    ({"run.toml": "line = \"l.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 0.0\n",
      "l.toml": "[line]\nn_spans = 1\n".encode("utf-16")}, "run.toml", "l.toml: not UTF-8 text"),
    ({"run.toml": "line = \"l.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 0.0\n",
      "l.toml/x": ""}, "run.toml", "key 'line' = 'l.toml': names the folder "),
    ({"run.toml": "line = \"honam.toml\"\nduration_s = 1.0\n[train]\nspeed_km_h = 0.0\n"
                  "pantographs = [{ model = \"p.toml\" }]\n", "p.toml": b"\x00\xff\xfe\x01"},
     "run.toml", "p.toml: not UTF-8 text"),
]


@pytest.mark.parametrize("files,run,expected", FILE_FAULTS)
def test_file_faults_reach_the_user_as_one_line(tmp_path, capsys, files, run, expected):
    from taichi_ocl import cli

    for name, text in files.items():
        path = tmp_path / name
        path.parent.mkdir(exist_ok=True)
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text)
    assert cli.main(["run", str(tmp_path / run), "-q", "-o", str(tmp_path / "o.h5")]) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err
    assert str(tmp_path) in err or "statics" in err  # the message names the file


def test_springs_the_time_step_cannot_resolve_are_warned():
    """sqrt(k/m) against 1/dt: the EN 50318 penalty and the Honam droppers are resolved, a
    contact stiffness of 1e12 N/m or a dropper of 1e14 N/m is not (the issue's runs: 22 %
    contact loss and 600 N spikes without a word)."""
    from taichi_ocl.model import stiffness_warnings

    assert stiffness_warnings(case(_run(), honam_line(3), [DSA380])) == []
    stiff = case(_run(contact={"stiffness_N_m": 1e12}),
                 honam_line(3, droppers={"stiffness_N_m": 1e14}), [DSA380])
    contact, dropper = stiffness_warnings(stiff)
    assert contact.startswith("contact.stiffness_N_m (pantograph 'DSA380') = 1e+12 N/m")
    assert "sqrt(k/m) = 1.47e+06 rad/s, above 1/dt = 1e+03 1/s" in contact
    assert dropper.startswith("droppers.stiffness_N_m = 1e+14 N/m") and "cannot resolve" in dropper
    # by length: the estimate takes L = the system height, the longest a dropper can be
    by_ea = case(_run(), honam_line(3, droppers={"axial_stiffness_N": 1.2e14}), [DSA380])
    (dropper,) = stiffness_warnings(by_ea)
    assert dropper.startswith("droppers.axial_stiffness_N / system_height_m = 1e+14 N/m")
    assert stiffness_warnings(case(_run(), honam_line(3, droppers={"axial_stiffness_N": 2e5}),
                                   [DSA380])) == []


def test_a_line_of_ten_million_spans_is_refused_at_once():
    import time

    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"need about 1\.5\de\+04 GiB \(mesh .*\) and .* GiB are available"):
        case(_run(), honam_line(10_000_000), [DSA380])
    assert time.perf_counter() - t0 < 2.0


def test_a_line_of_a_billion_tension_sections_is_refused_before_it_is_built():
    from .cases import sectioned_line

    with pytest.raises(ConfigError, match=r"sections\[0\].repeat' = 1000000000: expected at "
                                          "most 100000 tension sections"):
        case(_run(), sectioned_line(10**9, 6, 3), [DSA380])


def test_catalogue_has_at_least_30_faults():
    assert len(BAD) + len(FILE_FAULTS) >= 30


def test_a_name_follows_a_changed_speed_and_a_stale_one_is_told(tmp_path, caplog):
    from taichi_ocl.config import load_case
    from taichi_ocl.variants import with_values

    c = load_case("en50318_250.toml", overrides={"train.speed_km_h": 230.0})
    assert c.run.name == "EN 50318 reference, 230 km/h"
    assert with_values(c, {"train.speed_km_h": 262.5}).run.name == "EN 50318 reference, 262.5 km/h"
    assert with_values(c, {"train.pantographs[0].static_force_N": 100.0}).run.name == c.run.name
    run = (BUNDLED / "en50318_250.toml").read_text().replace("speed_km_h = 250.0",
                                                             "speed_km_h = 260.0")
    (tmp_path / "copy.toml").write_text(run.replace('"en50318_', f'"{BUNDLED}/en50318_'))
    with caplog.at_level("WARNING"):
        copied = load_case(tmp_path / "copy.toml")  # edited speed, name left as it was
    assert copied.run.name == "EN 50318 reference, 250 km/h"  # the user's name is theirs
    assert "says 250 km/h, but the train runs at 260 km/h (key 'train.speed_km_h')" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING"):
        load_case("en50318_250.toml")
    assert "says" not in caplog.text


def test_a_speed_above_the_contact_wire_wave_speed_is_refused():
    # 2 500 km/h ran before with only warnings (a 0.69 m step, a 6 kN "target"); a speed above
    # sqrt(T/rho) of the contact wire is no catenary's case
    for speed in (2500.0, 2.5e6):
        with pytest.raises(ConfigError, match=r"key 'train.speed_km_h' = .*: expected a speed "
                           r"below the contact-wire wave speed sqrt\(T/rho\) = 438.2 km/h .*"
                           r"the line's 'line.contact_wire.tension_N' = 20000 N and "
                           r"'line.contact_wire.linear_density_kg_m' = 1.35 kg/m give$"):
            load_case("en50318_250.toml", overrides={"train.speed_km_h": speed})
    assert load_case("en50318_250.toml", overrides={"train.speed_km_h": 430.0})  # warned only
    # a result file written before the check still opens (plot, export, resume rebuild it)
    from taichi_ocl.config import build_case
    from taichi_ocl.variants import _strip_none

    tree = load_case("en50318_250.toml").to_dict()
    tree["run"]["train"]["speed_km_h"] = 2500.0
    parts = (_strip_none(tree["run"]), _strip_none(tree["line"]),
             [_strip_none(p) for p in tree["pantographs"]])
    with pytest.raises(ConfigError, match="wave speed"):
        build_case(*parts)
    assert build_case(*parts, stored=True).run.train.speed_km_h == 2500.0


def test_a_name_follows_each_train_it_names():
    import numpy as np

    from taichi_ocl.config.files import follow_speeds

    def renamed(name, before, after):
        run = {"name": name, "trains": [{"speed_km_h": v} for v in after]}
        follow_speeds(run, before)
        return run["name"]

    assert renamed("A 250 km/h vs B 300 km/h", [250, 300], [300, 320]) == "A 300 km/h vs B 320 km/h"
    assert renamed("A 250 km/h vs B 300 km/h", [250, 300], [300, 250]) == "A 300 km/h vs B 250 km/h"
    assert renamed("both at 250 km/h", [250, 250], [230, 250]) == "both at 250 km/h"  # one kept
    assert renamed("both at 250 km/h", [250, 250], [230, 230]) == "both at 230 km/h"
    assert renamed("at 250.0 km/h", [250.0], [np.int64(230)]) == "at 230 km/h"
    assert renamed("250 km/h, then 250 km/h", [250.0], [230.0]) == "250 km/h, then 250 km/h"
    assert renamed("no speed", [250.0], [262.5]) == "no speed"


def _own_line(tmp_path, **changes) -> Path:
    """A copy of the bundled EN 50318 line with some lines of its text replaced, and a run file
    of the bundled case that uses it."""
    text = (BUNDLED / "en50318_catenary.toml").read_text()
    for old, new in changes.items():
        assert old in text, old
        text = text.replace(old, new, 1)
    (tmp_path / "line.toml").write_text(text)
    run = (BUNDLED / "en50318_250.toml").read_text().replace('"en50318_catenary.toml"',
                                                              '"line.toml"')
    run = run.replace('"en50318_', f'"{BUNDLED}/en50318_')
    (tmp_path / "run.toml").write_text(run)
    return tmp_path / "run.toml"


def test_a_catenary_without_droppers_is_refused(tmp_path):
    # a newcomer's line file without dropper positions ran with the contact wire hanging from
    # nothing between supports, the pre-sag ignored, and no word
    text = (BUNDLED / "en50318_catenary.toml").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("dropper_positions_m"))
    run = _own_line(tmp_path, **{line: ""})
    with pytest.raises(ConfigError, match=r"line.toml: key 'line.dropper_positions_m' lists no "
                       r"dropper, but the line has a 'line.messenger_wire': expected the "
                       r"droppers' positions \[m\]"):
        load_case(run)


def test_values_in_the_wrong_unit_are_named_with_their_keys(tmp_path, caplog):
    # a tension in kN, a system height in mm: the warning names the key, the value and what is
    # typical; the wave-speed refusal names the line's keys it comes from, not only the speed
    run = _own_line(tmp_path, **{"tension_N = 20000.0": "tension_N = 20.0",
                                 "system_height_m = 1.2": "system_height_m = 1200.0"})
    with caplog.at_level(logging.WARNING), pytest.raises(
            ConfigError, match=r"run.toml: key 'line.contact_wire.tension_N' = 20: is it in "
            r"kN\? \(asked for in N\) With it and 'line.contact_wire.linear_density_kg_m' = 1.35 "
            r"kg/m the contact wire's wave speed sqrt\(T/rho\) is 13.9 km/h, below the train's "):
        load_case(run)
    said = caplog.text
    assert "key 'line.contact_wire.tension_N' = 20: contact wires run at 7-35 kN (is it in kN?)" \
        in said
    assert "key 'line.system_height_m' = 1200: system heights are 0.3-2 m (is it in mm?)" in said
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        load_case("en50318_250.toml")  # the bundled line warns of nothing
    assert "is it in" not in caplog.text and "undamped" not in caplog.text


def test_wires_left_undamped_are_said(tmp_path):
    """Leaving the wires' 'damping' out gives undamped wires (ratio 0): said, as it changes
    every statistic (a newcomer's trial: std 21.4 against 20.1 N, without a word); of the case
    as run (overrides and sweep scenarios included), a repeated section once."""
    from taichi_ocl.model import build_model, range_warnings
    from taichi_ocl.variants import with_values

    def said(c):
        return [w for w in range_warnings(build_model(c)) if "left out or zero" in w]

    line = tmp_path / "bare.toml"
    line.write_text("\n".join(row for row in (BUNDLED / "en50318_catenary.toml").read_text()
                              .splitlines() if not row.startswith("damping =")))
    run = tmp_path / "run.toml"
    run.write_text((BUNDLED / "en50318_250.toml").read_text().replace(
        'line = "en50318_catenary.toml"', 'line = "bare.toml"'))
    assert said(load_case(run)) == [
        "'line.contact_wire.damping' and 'line.messenger_wire.damping' left out or zero: the "
        "contact and messenger wires are undamped, only HHT-alpha's numerical damping acts (the "
        "bundled lines: modal ratio 0.01-0.05, or Rayleigh a = 0.0125 1/s, b = 1e-4 s)"]
    damped = {"line.contact_wire.damping": {"ratio": 0.01},
              "line.messenger_wire.damping": {"ratio": 0.02}}
    assert said(load_case(run, damped)) == []  # damped by an override: nothing to say
    zero = {"line.contact_wire.damping": {"mass_coefficient": 0.0, "stiffness_coefficient": 0.0}}
    assert [w[:34] for w in said(load_case("en50318_250.toml", zero))] == [
        "'line.contact_wire.damping' left o"]
    assert len(said(with_values(load_case("en50318_250.toml"), zero))) == 1  # a sweep's
    sections = tmp_path / "long.toml"
    sections.write_text('[line]\n[[line.sections]]\ncatenary = "bare.toml"\nrepeat = 4\n')
    run.write_text(run.read_text().replace('line = "bare.toml"', 'line = "long.toml"'))
    (only,) = said(load_case(run))
    assert only.startswith("'line.sections[0-3].contact_wire.damping'")
    for name in ("en50318_250.toml", "honam_dsa380_160.toml", "en50318_2018_stitched_275.toml",
                 "metro_6panto_91.toml"):
        assert said(load_case(name)) == [], name
    # a stitch wire too (the bundled one was undamped, unsaid, where the other wires' damping
    # was: a designer's trial)
    bare = {"line.stitch_wire.damping": {"model": "modal", "ratio": 0.0}}
    assert said(load_case("en50318_2018_stitched_275.toml", bare)) == [
        "'line.stitch_wire.damping' left out or zero: the stitch wire is undamped, only "
        "HHT-alpha's numerical damping acts (the bundled lines: modal ratio 0.01-0.05, or "
        "Rayleigh a = 0.0125 1/s, b = 1e-4 s)"]


def test_a_slip_of_unit_is_said_wherever_the_value_came_from(tmp_path, caplog):
    """An override's or a sweep scenario's value in the wrong unit went without a word, where
    the same value in a file was warned (a newcomer's trial); and a run's own values (static
    force, irregularity, a stretch in km) had no check. Said once: a file's value as it loads,
    not again as its run starts."""
    from taichi_ocl.model import build_model, range_warnings
    from taichi_ocl.variants import with_values

    def said(c):
        return range_warnings(build_model(c))

    base = load_case("en50318_250.toml")
    assert said(base) == []
    assert "key 'line.system_height_m' = 1200: system heights are 0.3-2 m (is it in mm?)" in \
        said(load_case("en50318_250.toml", {"line.system_height_m": 1200.0}))
    assert "key 'line.system_height_m' = 1300: system heights are 0.3-2 m (is it in mm?)" in \
        said(with_values(base, {"line.system_height_m": 1300.0}))
    assert "key 'pantographs[0].static_force_N' = 0.13 (changed for this run): pantographs " \
        "press with 40-250 N (is it in kN?)" in said(with_values(
            base, {"pantographs[0].static_force_N": 0.13}))  # (it named the file: a trial)
    low = load_pantograph(BUNDLED / "en50318_pantograph.toml")  # a file's own value
    low = dataclasses.replace(low, static_force_N=0.13)
    assert "key 'pantographs[0].static_force_N' = 0.13 (pantograph file en50318_pantograph.toml)" \
        ": pantographs press with 40-250 N (is it in kN?)" in said(dataclasses.replace(
            base, pantographs=(low,)))
    # the masses and the springs between levels: g for kg, kN/m or N/mm for N/m (a pantograph
    # maker's trial: 6000 for 6 kg ran with 2.6 % contact loss and no word of a unit)
    assert "key 'masses_kg' = [7200, 15000] (pantograph 0, changed for this run): the levels " \
        "of pantographs weigh 3-20 kg each (is it in g?)" \
        in said(with_values(base, {"pantographs[0].masses_kg": [7200.0, 15000.0]}))
    assert "key 'stiffnesses_N_m' = [4.2, 50] (pantograph 0, changed for this run): the " \
        "springs between a pantograph's levels are 3-20 kN/m (the last, to the roof, may be " \
        "small), given in N/m (is it in kN/m or N/mm?)" in said(with_values(
            base, {"pantographs[0].stiffnesses_N_m": [4.2, 50.0]}))
    assert "a spring of 0 between two levels holds the levels above it by their dampers " \
        "alone" in " ".join(said(with_values(base, {"pantographs[0].stiffnesses_N_m": [0.0, 50.0]})))
    assert not [w for w in said(with_values(base, {"pantographs[0].stiffnesses_N_m": [4200.0, 0.0]}))
                if "stiffnesses" in w]  # (the roof spring may be 0)
    for name in ("honam_dsa380_160.toml", "en50318_2018_275.toml", "metro_6panto_91.toml"):
        assert not [w for w in said(load_case(name)) if "pantograph" in w], name
    assert "key 'irregularity.rms_m' = 0.3: contact-wire height deviations are a few mm rms " \
        "(is it in mm?)" in said(with_values(load_case("en50318_300.toml"),
                                             {"irregularity.rms_m": 0.3}))
    with pytest.raises(ConfigError, match=r"the drawn height deviation reaches .* the system "
                       r"height 1.2 m"):  # (3 'mm' ran with 94 % contact loss: a trial)
        said(with_values(load_case("en50318_300.toml"), {"irregularity.rms_m": 3.0}))
    assert "key 'contact.stiffness_N_m' = 50: penalty contact stiffnesses are 50 000-200 000 " \
        "N/m (EN 50318: 50 000) (is it in kN/m?)" in said(with_values(
            base, {"contact.stiffness_N_m": 50.0}))  # (it ran with sigma 0.6 N, without a word)
    assert said(with_values(base, {"contact.stiffness_N_m": 200_000.0})) == []
    assert "the analysed stretch 0.12-0.24 m is shorter than a tenth of a span (60 m): its " \
        "statistics are of a few samples (are its ends in km?)" in said(with_values(base, {
            "analysis.stretch_start_m": 0.12, "analysis.stretch_end_m": 0.24}))
    assert said(with_values(base, {"analysis.stretch_start_m": 270.0,  # about a support: meant
                                   "analysis.stretch_end_m": 310.0})) == []
    # the line's stiffnesses, masses and EI (each ran in silence, or failed in the statics
    # with a fix that did not name it: a newcomer's trial); 0 where it means no spring is no slip
    for key, value, text in (
            ("supports.bracket_stiffness_N_m", 50.0, "brackets are 50 kN/m to 2 MN/m stiff (is it "
             "in kN/m?)"),
            ("droppers.stiffness_N_m", 100.0, "droppers are 50-500 kN/m in tension (EN 50318: 100 "
             "kN/m) (is it in kN/m?)"),
            ("supports.registration_arm_stiffness_N_m", 0.3, "(is it in kN/m?)"),
            ("contact_wire.bending_stiffness_N_m2", 195000.0, "contact wires have EI = 100-250 "
             "N m^2 (EN 50318: 195) (far out of range: is its unit the key's?)"),
            ("contact_wire.tension_N", 2.7e6, "contact wires run at 7-35 kN (far out of range"),
            ("droppers.mass_kg", 8.0, "droppers weigh 0.1-1 kg with their clamps (is it "
             "in g?)")):
        assert any(f"key 'line.{key}' = {value:g}: " in w and text in w for w in said(with_values(
            base, {f"line.{key}": value}))), key
    assert said(with_values(base, {"line.supports.registration_arm_stiffness_N_m": 0.0})) == []
    # a pantograph's dampers in kN s/m (or as ratios), its aerodynamic force 1000 times too
    # large, a static force far above (not 'in kN?'): they ran without a word (a maker's trial)
    assert any("key 'dampings_N_s_m' = [0.015, 0.025] (pantograph 0, changed for this run): a "
               "pantograph's dampers are 5-100 N s/m" in w for w in said(with_values(
                   base, {"pantographs[0].dampings_N_s_m": [0.015, 0.025]})))
    assert any("key 'aero_coefficients' = [0, 0, 0.7]" in w and "an aerodynamic force of "
               "43750 N at 250 km/h" in w for w in said(with_values(
                   base, {"pantographs[0].aero_coefficients": [0.0, 0.0, 0.7]})))
    assert any("key 'pantographs[0].static_force_N' = 2000 (changed for this run): pantographs "
               "press with 40-250 N (far out of range" in w for w in said(with_values(
                   base, {"pantographs[0].static_force_N": 2000.0})))
    for name in ("en50318_2018_275.toml", "honam_dsa380_160.toml"):  # (no dampers: meant)
        assert not [w for w in said(load_case(name)) if "dampings" in w or "aero" in w], name
    # a sample spacing in mm: the sampled histories (uplift, droppers, strains) miss their peaks
    assert any(w.startswith("key 'output.sample_spacing_m' = 200: a sample every 200 m of travel "
                            "(2880 steps); the contact-force statistics take every step, but the "
                            "uplift") for w in said(with_values(base, {"output.sample_spacing_m":
                                                                        200.0})))
    assert said(with_values(base, {"output.sample_spacing_m": 1.0})) == []
    # where the slip stops the statics, their message names it first (a dropper length std
    # in mm was blamed on the messenger wire: a researcher's trial)
    with pytest.raises(ConfigError, match=r"\): key 'irregularity.dropper_length_std_m' = "
                       r"2: dropper lengths are within millimetres \(is it in mm\?\); that is "
                       r"the likely cause of this: statics: "):
        build_model(with_values(base, {"irregularity.dropper_length_std_m": 2.0}))
    with pytest.raises(ConfigError, match=r": key 'line.droppers.mass_kg' = 200: droppers weigh "
                       r"0.1-1 kg.*; that is the likely cause of this: .*the messenger wire sags"):
        build_model(with_values(base, {"line.droppers.mass_kg": 200.0}))
    # the statics' own remedy comes last, as one for a value that is meant (a messenger tension
    # in kN was followed by "expected a dropper weight far below the wires'": a trial)
    with pytest.raises(ConfigError) as info:
        build_model(load_case("en50318_2018_stitched_320.toml",
                              {"line.messenger_wire.tension_N": 16.0}))
    first, cause = str(info.value).split("; that is the likely cause of this: ")
    assert first.endswith("key 'line.messenger_wire.tension_N' = 16: messenger wires run at "
                          "7-25 kN (is it in kN?)")
    assert cause.startswith("statics: the dropper lengths did not settle")
    assert cause.endswith("(if the value is meant: expected a dropper weight far below the "
                          "wires' (kg/m))") and "; expected" not in cause
    line = tmp_path / "tall.toml"  # in a file: said as it loads, not again
    line.write_text((BUNDLED / "en50318_catenary.toml").read_text().replace(
        "system_height_m = ", "system_height_m = 1400.0 #"))
    run = tmp_path / "run.toml"
    run.write_text((BUNDLED / "en50318_250.toml").read_text().replace(
        'line = "en50318_catenary.toml"', 'line = "tall.toml"'))
    with caplog.at_level(logging.WARNING):
        tall = load_case(run)
    assert caplog.text.count("system heights are 0.3-2 m") == 1
    assert not any("system heights" in w for w in said(tall))
    assert not any("system heights" in w for w in said(with_values(tall, {"train.speed_km_h": 200.0})))


def test_a_messenger_too_slack_names_the_files_and_the_tension(tmp_path):
    from taichi_ocl.model import build_model

    run = _own_line(tmp_path, **{"tension_N = 16000.0": "tension_N = 16.0"})
    with pytest.raises(ConfigError, match=r"run.toml \(line line.toml\): statics: dropper 0 "
                       r"\(the 1st of span 0\) at x = .* m: the messenger wire sags .* m below "
                       r"the contact wire; increase the messenger tension "
                       r"\('messenger_wire.tension_N' = 16 N"):
        build_model(load_case(run))


def test_a_number_out_of_range_says_what_the_key_means():
    with pytest.raises(ConfigError, match=r"presag_ratio' = 1000.0: expected a number <= 0.05: "
                       r"contact-wire sag at the middle of the pre-sag parabola / span length"):
        load_case("en50318_250.toml", overrides={"line.presag_ratio": 1000.0})


def test_a_placement_key_under_pantographs_names_the_train_s_key():
    """'pantographs[1].offset_m' named 'pantograph.offset_m' and listed the pantograph file's
    keys (a trial); a pantograph file's own key there is taken as before."""
    from taichi_ocl.variants import with_values

    meant = r"'offset_m' is not a key of a pantograph file .*expected 'train.pantographs\[1\]"
    with pytest.raises(ConfigError, match=r"unknown key 'pantographs\[1\].offset_m': " + meant):
        load_case("en50318_2018_275_2panto.toml", overrides={"pantographs[1].offset_m": 100.0})
    base = load_case("en50318_2018_275_2panto.toml")
    with pytest.raises(ConfigError, match=meant):
        with_values(base, {"pantographs[1].offset_m": 100.0})
    moved = load_case("en50318_2018_275_2panto.toml",
                      overrides={"train.pantographs[1].offset_m": 100.0,
                                 "pantographs[1].static_force_N": 100.0})
    assert moved.run.train.pantographs[1].offset_m == 100.0


def test_a_mistyped_path_suggests_the_users_own_file_beside_it(tmp_path, monkeypatch):
    # '../my_lin.toml' was answered with a bundled file's name while '../my_line.toml' lay
    # right beside the path given
    (tmp_path / "my_line.toml").write_text((BUNDLED / "en50318_catenary.toml").read_text())
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    from taichi_ocl.config import find_run_file

    with pytest.raises(ConfigError, match=r"did you mean '\.\./my_line\.toml'\?"):
        find_run_file("../my_lin.toml", "line or run")
    with pytest.raises(ConfigError, match=r"did you mean 'en50318_250\.toml'\?"):
        find_run_file("en50318_25.toml")  # nothing of the user's near: the bundled one
    # a run file's line mistyped, the file one folder up (no hint: a designer's trial)
    (tmp_path / "work" / "run.toml").write_text((BUNDLED / "en50318_250.toml").read_text()
                                                .replace('"en50318_catenary.toml"', '"my_lne.toml"'))
    with pytest.raises(ConfigError, match=r"key 'line' = 'my_lne.toml': no such file in .* \(did "
                       r"you mean '\.\./my_line\.toml'\?\)"):
        load_case(tmp_path / "work" / "run.toml")


def test_a_key_for_what_the_model_leaves_out_says_so():
    from taichi_ocl.config import from_table
    from taichi_ocl.config.line import TensionSection

    with pytest.raises(ConfigError, match=r"unknown key 'line.stagger_m' \(the model is vertical "
                       r"only: stagger, the wire's lateral zigzag, is not modelled\)"):
        from_table(TensionSection, {"stagger_m": 0.3}, "l.toml", "line")


def test_a_mistyped_override_is_named_as_one():
    """An override's fault names the override beside the file (it read as a fault of the
    bundled file: a newcomer's trial)."""
    with pytest.raises(ConfigError, match=r"en50318_250.toml \[train.sped_km_h=230.0\]: unknown "
                       r"key 'train.sped_km_h' \(did you mean 'train.speed_km_h'\?\)"):
        load_case("en50318_250.toml", {"train.sped_km_h": 230.0})
    with pytest.raises(ConfigError, match=r"en50318_250.toml \[line.droppers.mass_kg=-1\]: key "
                       r"'line.droppers.mass_kg' = -1: expected a number >= 0"):
        load_case("en50318_250.toml", {"line.droppers.mass_kg": -1})


def test_a_pantograph_s_static_force_changed_where_its_placement_overrides_it():
    # two keys hold a pantograph's static force (its file's, its placement's in the run file):
    # both given, the placement's won without a word; a change of the file's key under a
    # placement override was lost (a newcomer's trial)
    from taichi_ocl import with_values

    with pytest.raises(ConfigError, match=r"en50318_250.toml \[.*=130.0\]: "  # (its overrides)
                       r"'pantographs\[0\].static_force_N' "
                       r"= 110.0 and 'train.pantographs\[0\].static_force_N' = 130.0: the same "
                       r"pantograph's static force twice"):
        load_case("en50318_250.toml", {"pantographs[0].static_force_N": 110.0,
                                       "train.pantographs[0].static_force_N": 130.0})
    placed = load_case("en50318_250.toml", {"train.pantographs[0].static_force_N": 130.0})
    assert placed.pantographs[0].static_force_N == 130.0
    changed = with_values(placed, {"pantographs[0].static_force_N": 110.0})
    assert changed.pantographs[0].static_force_N == 110.0  # the change is not lost
    assert changed.run.train.pantographs[0].static_force_N == 110.0


def test_trains_that_would_run_through_each_other_are_refused():
    # a 300 km/h train behind a 200 km/h one ran, exit 0, both pantographs at 450 m at 5.4 s
    # (a newcomer's trial); trains that keep apart still load
    base = {"line": "en50318_catenary.toml", "duration_s": 6.0,
            "trains": [{"speed_km_h": 200.0, "start_position_m": 150.0,
                        "pantographs": [{"model": "en50318_pantograph.toml"}]},
                       {"speed_km_h": 300.0, "start_position_m": 0.0,
                        "pantographs": [{"model": "en50318_pantograph.toml"}]}]}
    import copy

    from taichi_ocl.config import files

    def load(tree):
        path = BUNDLED / "en50318_250.toml"  # (the bundled files' folder resolves the names)
        data = copy.deepcopy(tree)
        run = files.from_table(files.RunConfig, data, str(path))
        line = files.load_line(BUNDLED / "en50318_catenary.toml")
        pantos = [files.load_pantograph(BUNDLED / "en50318_pantograph.toml")] * 2
        return files.assemble_case(run, line, pantos, "trains.toml")

    with pytest.raises(ConfigError, match=r"trains.toml: trains\[1\] \(300 km/h, from 0 m\) and "
                       r"trains\[0\] \(200 km/h, from 150 m\) meet at 5.40 s, x = 450.0 m: "
                       r"trains on one line cannot pass each other"):
        load(base)
    apart = copy.deepcopy(base)
    apart["duration_s"] = 5.0  # the run ends before they meet
    assert load(apart)
    same = copy.deepcopy(base)
    same["trains"][1]["start_position_m"] = 150.0
    with pytest.raises(ConfigError, match=r"overlap at the start"):
        load(same)


def test_a_bundled_file_is_named_in_messages_by_the_name_a_command_takes():
    """``shown_source``: a warning about a sweep's scenario of a bundled case read
    '/…/site-packages/taichi_ocl/configs/en50318_250.toml [{"run.train.speed_km_h": 320}]: …'."""
    from taichi_ocl.config import BUNDLED, shown_source

    bundled = str(BUNDLED / "en50318_250.toml")
    assert shown_source(bundled) == "en50318_250.toml"
    assert shown_source(bundled + " [scenario speed_km_h=320]") == \
        "en50318_250.toml [scenario speed_km_h=320]"
    assert shown_source("/tmp/mine/run.toml [a]") == "/tmp/mine/run.toml [a]"
    assert shown_source("") == ""


def test_a_key_in_the_wrong_table_is_told_where_it_belongs(tmp_path):
    """A top-level key appended at the end of a run file lands in its last table (TOML): the
    message says where the key belongs, in the file and as an override (a newcomer's trial)."""
    from taichi_ocl.config import from_table, load_line
    from taichi_ocl.config.line import TensionSection

    run = tmp_path / "run.toml"
    run.write_text((BUNDLED / "en50318_250.toml").read_text() + "\nend_position_m = 500.0\n")
    last = [line for line in run.read_text().splitlines() if line.startswith("[")][-1]
    with pytest.raises(ConfigError, match=rf"unknown key '{last.strip('[]')}.end_position_m' "
                       r"\('end_position_m' is a key of the top level \(above the first \[table\]\): "
                       r"in a file, a key belongs to the \[table\] above it; as an override, "
                       r"'end_position_m'\)"):
        load_case(run)
    with pytest.raises(ConfigError, match=r"'speed_km_h' is a key of \[train\] or \[\[trains\]\]: "
                       r".*as an override, 'train.speed_km_h'\)"):
        load_case("en50318_250.toml", {"speed_km_h": 230.0})
    with pytest.raises(ConfigError, match=r"'offset_m' is a key of \[\[train.pantographs\]\] .*"
                       r"'train.pantographs\[0\].offset_m'"):
        load_case("en50318_250.toml", {"train.offset_m": 10.0})
    with pytest.raises(ConfigError, match=r"unknown key 'line.tension_N' \('tension_N' is a key "
                       r"of \[line.contact_wire\] or \[line.messenger_wire\] or \[line.stitch_wire\]"):
        from_table(TensionSection, {"tension_N": 2e4}, "l.toml", "line")
    line = tmp_path / "line.toml"
    line.write_text('[line]\n[[line.sections]]\ncatenary = "en50318_catenary.toml"\nrepeat = 2\n'
                    "[line.contact_wire]\ntension_N = 2e4\n")
    with pytest.raises(ConfigError, match=r"unknown key 'line.contact_wire' \('contact_wire' is a "
                       r"key of \[\[line.sections\]\]"):
        load_line(line)
    line.write_text('[line]\n[[line.sections]]\ncatenary = "en50318_catenary.toml"\nrepeat = 2\n'
                    "overlap_spans = 3\n")  # a [line] key after a section: in the section
    with pytest.raises(ConfigError, match=r"unknown key 'line.sections\[0\].overlap_spans' "
                       r"\('overlap_spans' is a key of \[line\]: .* 'line.overlap_spans'\)"):
        load_line(line)
    line.write_text('[line]\n[[line.sections]]\ncatenary = "en50318_catenary.toml"\n'
                    "tension_N = 2e4\n")  # a wire's key: its table named without an index
    with pytest.raises(ConfigError, match=r"'tension_N' is a key of \[line.sections.contact_wire\] "
                       r"or \[line.sections.messenger_wire\]"):
        load_line(line)
    with pytest.raises(ConfigError, match=r"'train.sped_km_h' \(did you mean 'train.speed_km_h'\?\)"):
        load_case("en50318_250.toml", {"train.sped_km_h": 230.0})  # a misspelling stays one


def test_an_override_past_a_lists_end_says_how_long_the_list_is():
    """'no element [1]' alone left a newcomer to count the pantographs (from 0)."""
    with pytest.raises(ConfigError, match=r"key 'pantographs\[1\].static_force_N': no element "
                       r"\[1\]: 'pantographs' has 1 \(index 0 only; counted from 0; to add "
                       r"one, give the whole list as 'pantographs'\)"):
        load_case("en50318_250.toml", {"pantographs[1].static_force_N": 100.0})
    # a list inside an element: its own key ('pantographs' was advised: a pantograph maker)
    with pytest.raises(ConfigError, match=r"to add one, give the whole list as "
                       r"'pantographs\[0\].masses_kg'\)"):
        load_case("en50318_250.toml", {"pantographs[0].masses_kg[3]": 5.0})
    with pytest.raises(ConfigError, match=r"'speed_km_h' is not a list, it has no \[0\]"):
        load_case("en50318_250.toml", {"train.speed_km_h[0]": 100.0})
    with pytest.raises(ConfigError, match=r"no element \[5\]: 'pantographs' has 2 \(indices 0-1;"):
        load_case("en50318_2018_275_2panto.toml", {"train.pantographs[5].offset_m": 10.0})
    with pytest.raises(ConfigError, match=r"there is no list 'sections' to take element \[1\] of "
                       r"\(a line of one tension section: 'line.contact_wire.tension_N'\)"):
        load_case("en50318_250.toml", {"line.sections[1].contact_wire.tension_N": 2e4})
    # ([0] is the one section: the key as a [[line.sections]] file names it)
    assert load_case("en50318_250.toml", {"line.sections[0].contact_wire.tension_N": 2e4}) \
        .line.sections[0].contact_wire.tension_N == 2e4
    with pytest.raises(ConfigError, match=r"no list 'trains' .*\(a file of one \[train\]: "
                       r"'train.speed_km_h'\)"):
        load_case("en50318_250.toml", {"trains[0].speed_km_h": 200.0})


def test_all_droppers_beside_a_dropper_list_is_said(tmp_path, caplog):
    """Both in one file: the list is left aside, said; an override of all_droppers on a file
    that lists droppers is meant, not said (found by review)."""
    run = tmp_path / "run.toml"
    run.write_text((BUNDLED / "en50318_250.toml").read_text().replace(
        "droppers = [36, 37, 44]", "droppers = [36, 37, 44]\nall_droppers = true"))
    with caplog.at_level(logging.WARNING):
        c = load_case(run)
    assert "'output.droppers' = [36, 37, 44] is left aside: 'output.all_droppers' = true " \
        "records every dropper" in caplog.text
    assert c.run.output.all_droppers
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        load_case("en50318_250.toml", {"output.all_droppers": True})
    assert "left aside" not in caplog.text


def test_no_bundled_run_file_warns_before_it_runs():
    """A shipped case that warns on every run teaches users to pass over warnings (the
    six-pantograph case warned of its pantographs' parts of the stretch: newcomers' trials);
    ``analysis.partial_coverage_expected`` says that it is meant, and only that warning goes."""
    from taichi_ocl.config import BUNDLED
    from taichi_ocl.model import build_model, range_warnings
    from taichi_ocl.variants import with_values

    for path in sorted(BUNDLED.glob("*.toml")):
        try:
            case = load_case(path.name)
        except ConfigError:  # (a line, a pantograph or a sweep file)
            continue
        assert range_warnings(build_model(case)) == [], path.name
    metro = with_values(load_case("metro_6panto_91.toml"),
                        {"analysis.partial_coverage_expected": False})
    (warned,) = range_warnings(build_model(metro))
    assert "over part of the analysed stretch 50-450 m only" in warned
    assert "analysis.partial_coverage_expected = true where it is meant" in warned


def test_a_span_in_km_is_asked_about_where_its_droppers_do_not_fit(tmp_path):
    """0.055 for a 55 m span failed on its first dropper, 'strictly inside span 0 (0, 0.055)',
    and its 'is it in km?' came only once the droppers fitted (a newcomer's trial)."""
    run = _own_line(tmp_path, **{"span_length_m = 60.0": "span_length_m = 0.06"})
    with pytest.raises(ConfigError, match=r"dropper_positions_m\[0\]' = 5.0: expected a position "
                       r"strictly inside span 0 \(0, 0.06\) \[m\] \(a span of 0.06 m: is it in "
                       r"km\?\)"):
        load_case(run)
    run = _own_line(tmp_path, **{"span_length_m = 60.0": "span_length_m = 6.0"})
    with pytest.raises(ConfigError, match=r"\(0, 6.0\) \[m\]$"):  # a span that may be meant
        load_case(run)
    # a first dropper nearer the support than the lowest plausible span (4.5 m in a 0.055 km
    # span was not asked about: a newcomer's trial)
    run = _own_line(tmp_path, **{"span_length_m = 60.0": "span_length_m = 0.055",
                                 "dropper_positions_m = [5.0,": "dropper_positions_m = [4.5,"})
    with pytest.raises(ConfigError, match=r"= 4.5: .*\(a span of 0.055 m: is it in km\?\)"):
        load_case(run)


def test_numpy_numbers_and_a_stored_configuration_are_taken_as_given():
    """A parameter loop over np.arange gave np.int64 values, refused as 'expected a number',
    and an array for a list of masses as 'expected a list'; the configuration a result file
    stores (its left-out keys as null) was refused by build_case(stored=True) (a researcher's
    trial). A numpy boolean stays no number."""
    import json

    import numpy as np

    from taichi_ocl.config import build_case
    from taichi_ocl.variants import with_values

    base = load_case("en50318_250.toml")
    for value in (np.int64(200), np.float32(200.0), np.int32(200)):
        c = with_values(base, {"train.speed_km_h": value})
        assert c.run.train.speed_km_h == 200.0 and type(c.run.train.speed_km_h) is float
    c = with_values(base, {"pantographs[0].masses_kg": np.array([7.0, 15.0]),
                           "contact.stiffness_N_m": np.float32(60000.0)})
    assert c.pantographs[0].masses_kg == (7.0, 15.0) and c.run.contact.stiffness_N_m == 60000.0
    with pytest.raises(ConfigError, match=r"key 'train.speed_km_h' = np.True_: expected a number"):
        with_values(base, {"train.speed_km_h": np.bool_(True)})
    assert with_values(base, {"output.all_droppers": np.bool_(True)}).run.output.all_droppers is True
    stored = json.loads(json.dumps(base.to_dict()))  # as the file holds it
    assert stored["run"]["train"]["pantographs"][0]["static_force_N"] is None
    again = build_case(stored["run"], stored["line"], stored["pantographs"], stored=True)
    assert {**again.to_dict(), "source": ""} == {**base.to_dict(), "source": ""}


def test_changes_are_a_dict_and_a_long_list_of_them_is_cut_in_the_source():
    """Overrides as a list of pairs ended in an AttributeError; 30 output points made every
    message of the case some 2 000 characters long (a researcher's trial)."""
    from taichi_ocl.config import InputError
    from taichi_ocl.variants import with_values

    with pytest.raises(InputError, match=r"overrides = \[\('train.speed_km_h', 270.0\)\]: "
                       r"expected a dict of dotted keys to values"):
        load_case("en50318_250.toml", overrides=[("train.speed_km_h", 270.0)])
    base = load_case("en50318_250.toml")
    with pytest.raises(InputError, match=r"changes = .*: expected a dict"):
        with_values(base, ["train.speed_km_h"])
    c = with_values(base, {"output.points": [{"wire": "contact", "x_m": 300.0 + k}
                                             for k in range(30)], "train.speed_km_h": 200.0})
    label = c.source.split(" [", 1)[1]
    assert len(label) < 220 and label.endswith("train.speed_km_h=200.0]")
    assert "output.points=[{'wire': 'contact', 'x_m': 300.0}, {..." in label


def test_run_keys_are_checked_against_the_line_as_changed():
    """A stretch, a strain point on a line lengthened by an override was refused as off the
    base file's line (0-600 m for 1 800 m), the message blaming the bundled file (a trial)."""
    over = {"line.n_spans": 30, "analysis.stretch_start_m": 900.0,
            "analysis.stretch_end_m": 1020.0, "output.strain_points_m": [300.0, 900.0]}
    c = load_case("en50318_250.toml", overrides=over)
    assert c.line.n_spans == 30 and c.run.analysis.stretch_start_m == 900.0
    with pytest.raises(ConfigError, match=r"\[line.n_spans=30, analysis.stretch_start_m=1900.0\]: "
                       r"key 'analysis.stretch_start_m' = 1900.0: expected a position on the "
                       r"line \[0, 1800.0\]"):
        load_case("en50318_250.toml", overrides={"line.n_spans": 30,
                                                 "analysis.stretch_start_m": 1900.0})


def test_build_case_takes_a_list_of_pantographs():
    """One pantograph's table for the list read "unknown key 'pantograph.n'" (a trial)."""
    from taichi_ocl.config import InputError, build_case

    d = load_case("en50318_250.toml").to_dict()
    with pytest.raises(InputError, match=r"pantographs = a table \(name, masses_kg, "
                       r"stiffnesses_N_m\.\.\.\); expected a list of pantograph tables"):
        build_case(d["run"], d["line"], d["pantographs"][0], stored=True)


def test_a_one_section_line_s_keys_may_be_named_as_its_file_names_them():
    """A line file of [[line.sections]] with one section (the bundled stitched 2018 one) names
    its keys 'line.sections[0]....' in its messages; the same key as an override or a sweep's
    was refused ("no list 'sections'": a designer's trial)."""
    from taichi_ocl.variants import with_values

    base = load_case("en50318_2018_stitched_275.toml")
    for key in ("line.sections[0].stitch_wire.tension_N", "line.stitch_wire.tension_N"):
        assert with_values(base, {key: 2000.0}).line.sections[0].stitch_wire.tension_N == 2000.0
        assert load_case("en50318_2018_stitched_275.toml", overrides={key: 2100.0}) \
            .line.sections[0].stitch_wire.tension_N == 2100.0
    with pytest.raises(ConfigError, match=r"no list 'sections' to take element \[1\] of"):
        with_values(base, {"line.sections[1].stitch_wire.tension_N": 2000.0})


def test_a_contact_wire_s_density_in_g_per_m_is_named_first_in_the_wave_speed_refusal(tmp_path):
    """The refusal of a wave speed no line has led with the train's speed, which was right
    (a trial): it names the likelier slip's key first."""
    run = _own_line(tmp_path, **{"linear_density_kg_m = 1.35 ": "linear_density_kg_m = 1350.0 "})
    with pytest.raises(ConfigError, match=r"run.toml: key 'line.contact_wire.linear_density_kg_m'"
                       r" = 1350: is it in g/m\? \(asked for in kg/m\) With it and "
                       r"'line.contact_wire.tension_N' = 20000 N the contact wire's wave speed"):
        load_case(run)


def test_every_unknown_key_of_a_file_is_said_at_once(tmp_path):
    """A run file with two slips of the pen needed two runs to find both (a trial): one refusal
    names every unknown key, of the top table and of the tables in it, and not what followed
    from them (a required key missing as it was misspelt)."""
    text = (BUNDLED / "en50318_250.toml").read_text().replace(
        '"en50318_', f'"{BUNDLED}/en50318_')
    assert "time_step_s" in text and "speed_km_h" in text
    run = tmp_path / "run.toml"
    run.write_text(text.replace("speed_km_h", "sped_km_h", 1).replace("time_step_s", "time_stp_s",
                                                                      1))
    with pytest.raises(ConfigError) as info:
        load_case(run)
    lines = str(info.value).splitlines()
    assert len(lines) == 3 and lines[0] == f"{run}: 2 unknown keys:", lines
    assert "unknown key 'train.sped_km_h' (did you mean 'train.speed_km_h'?)" in lines[1]
    assert "unknown key 'solver.time_stp_s' (did you mean 'solver.time_step_s'?)" in lines[2]
    assert "missing key" not in str(info.value)
    run.write_text(text.replace("speed_km_h", "sped_km_h", 1))  # one: said as before
    with pytest.raises(ConfigError, match=r"run.toml: unknown key 'train.sped_km_h' \(did you "
                                          r"mean 'train.speed_km_h'\?\); valid keys here: "):
        load_case(run)


def test_a_number_written_with_its_unit_is_refused_with_the_number_the_key_takes():
    """'--set line.contact_wire.tension_N=25kN' was refused as 'expected a number' alone (a
    designer's trial): the number in the key's unit is given."""
    cases = {("line.contact_wire.tension_N", "25kN"): "[N] (in N: write 25000)",
             ("line.contact_wire.tension_N", "22000 N"): "[N] (the key's own unit: write 22000)",
             ("train.speed_km_h", "300km/h"): "[km/h] (the key's own unit: write 300)",
             ("line.system_height_m", "120 cm"): "[m] (in m: write 1.2)",
             ("line.contact_wire.tension_N", "3 bananas"): "[N] (a number alone, in N)",
             ("line.contact_wire.tension_N", "strong"): "[N]"}
    for (key, value), end in cases.items():
        with pytest.raises(ConfigError) as info:
            load_case("en50318_250.toml", {key: value})
        assert str(info.value).endswith(f"= '{value}': expected a number (float) {end}"), info.value
