"""The public API: lazy imports, one override syntax, short reprs, results read back."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

import taichi_ocl as ocl
from taichi_ocl.analysis import lowpass

from .cases import DSA380, case, honam_line

RUN = {"name": "api test", "duration_s": 0.3,
       "train": {"speed_km_h": 160.0, "start_position_m": 30.0},
       "output": {"points": [{"wire": "contact", "x_m": 50.0}], "droppers": [9, 10]}}


def test_import_is_light():
    code = ("import sys, taichi_ocl as o; c = o.load_case('honam_dsa380_160.toml'); "
            "print(','.join(m for m in ('taichi', 'scipy.signal', 'matplotlib', 'dask') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_commands_that_do_not_step_load_no_taichi():
    """Reading, plotting, exporting, the reference backend and a sweep's client need the laws'
    numpy forms only: Taichi (about 0.5 s of start-up) loads with the fast path, whose kernels
    make the laws' twins on their first import."""
    code = ("import sys; import taichi_ocl.cli, taichi_ocl.output, taichi_ocl.model, "
            "taichi_ocl.sweep, taichi_ocl.export, taichi_ocl.compare, taichi_ocl.elasticity, "
            "taichi_ocl.reference, taichi_ocl.result_file; "
            "from taichi_ocl.model import build_model; from taichi_ocl.config import load_case; "
            "m = build_model(load_case('honam_dsa380_160.toml')); print('taichi' in sys.modules); "
            "from taichi_ocl.droppers import dropper_linear_force_ti as f; import taichi_ocl.droppers "
            "as d; print('taichi' in sys.modules, d.dropper_linear_force_ti is f)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-2:] == ["False", "True True"]
    from taichi_ocl import strain

    with pytest.raises(AttributeError, match="has no attribute 'surface_strain_kernel'"):
        strain.surface_strain_kernel  # noqa: B018  (only the twin is made on demand)


def test_simulate_is_the_function():
    import taichi_ocl.driver  # noqa: F401  (the module that defines it)

    assert callable(ocl.simulate) and ocl.simulate.__module__ == "taichi_ocl.driver"
    assert "simulate" in dir(ocl) and "read_results" in ocl.__all__
    import taichi_ocl.compare  # noqa: F401  (a submodule of the name: not the function)

    assert ocl.compare_runs.__module__ == "taichi_ocl.compare"  # (the command's, in Python)
    assert not {"os", "subprocess", "Path", "Any", "functools"} & set(dir(ocl))  # its own imports


def test_one_override_syntax():
    variants = [{"run.train.speed_km_h": 230.0}, {"train.speed_km_h": 230.0},
                {"train": {"speed_km_h": 230.0}}]
    cases = [ocl.load_case("en50318_250.toml", overrides=v) for v in variants]
    assert all(c.to_dict()["run"] == cases[0].to_dict()["run"] for c in cases)
    assert cases[0].run.train.speed_km_h == 230.0
    c = ocl.load_case("en50318_250.toml", overrides={"line.droppers.mass_kg": 0.3,
                                                     "pantographs[0].static_force_N": 110.0})
    assert c.line.sections[0].droppers.mass_kg == 0.3 and c.pantographs[0].static_force_N == 110.0
    base = ocl.load_case("en50318_250.toml")
    for key in ("train.speed_km_h", "run.train.speed_km_h"):  # sweeps: the same keys
        assert ocl.with_values(base, {key: 230.0}).to_dict()["run"] == cases[0].to_dict()["run"]
    with pytest.raises(ocl.ConfigError, match="did you mean 'train'"):
        ocl.load_case("en50318_250.toml", overrides={"trian.speed_km_h": 1.0})


def test_reprs_are_short_and_the_message_matches_the_file(taichi, tmp_path):
    out = tmp_path / "run.h5"
    c = case(RUN, honam_line(3), [DSA380])
    r = ocl.simulate(c, output=out)
    for obj in (c, r, r.model):
        assert len(repr(obj)) < 200, repr(obj)
    assert "api test" in repr(r) and "complete" in repr(r)
    with h5py.File(out) as f:
        assert r.message == f.attrs["message"] == "complete"


def test_simulate_keeps_an_existing_result_unless_told(taichi, tmp_path):
    """As on the command line: a finished result is not replaced unless overwrite=True (and
    then only once the new run completes); an unfinished one points to resume; in the API's
    words (it said '--overwrite' to a Python caller: a newcomer's trial)."""
    out = tmp_path / "run.h5"
    c = case(RUN, honam_line(3), [DSA380])
    first = ocl.simulate(c, output=out)
    with pytest.raises(ocl.InputError, match="is a finished result; not overwritten without "
                       "overwrite=True"):
        ocl.simulate(c, output=out)
    with h5py.File(out) as f:
        assert np.array_equal(f["pantographs/step_contact_force"][()], first.step_contact_force)
    again = ocl.simulate(c, output=out, overwrite=True)
    assert np.array_equal(again.step_contact_force, first.step_contact_force)
    with h5py.File(out, "a") as f:
        f.attrs["complete"] = False
    with pytest.raises(ocl.InputError):  # a mistyped key too (ConfigError is an InputError)
        ocl.load_case("en50318_250.toml", overrides={"train.sped_km_h": 1.0})
    with pytest.raises(ocl.InputError, match=r"continue it with: simulate\(None, output=.*, "
                       r"resume=True\)"):
        ocl.simulate_batch([c], outputs=[out])


def test_result_file_reads_back_into_the_same_results(taichi, tmp_path):
    out = tmp_path / "run.h5"
    r = ocl.simulate(case(RUN, honam_line(3), [DSA380]), output=out)
    back = ocl.read_results(out)
    assert isinstance(back, ocl.Results) and back.complete and back.message == r.message
    assert np.array_equal(back.step_contact_force, r.step_contact_force)
    for name, value in r.samples.items():
        assert np.array_equal(back.samples[name], value), name
    assert back.statistics() == r.statistics()


def test_every_dataset_has_a_unit_and_the_filtered_force_is_stored(taichi, tmp_path):
    out = tmp_path / "run.h5"
    r = ocl.simulate(case(RUN, honam_line(3), [DSA380]), output=out)
    with h5py.File(out) as f:
        names = []
        f.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        assert names and all("unit" in f[n].attrs for n in names)
        assert f["pantographs/contact_force"].attrs["unit"] == "N"
        assert f["points/acceleration"].attrs["unit"] == "m/s^2"
        filtered = f["pantographs/step_contact_force_filtered"][()]
    expected = lowpass(r.step_contact_force[:, 0], 1000.0, 20.0)
    assert np.array_equal(filtered[:, 0], expected)


def test_results_compare_and_tell_where_their_columns_are(taichi, tmp_path, caplog):
    # 'r1 == r2' raised "truth value of an array is ambiguous"; supports' and droppers'
    # positions were in the HDF5 file only; a stretch beyond the line was cut to the run
    # silently, a reversed one named no cause (a newcomer's trial)
    import logging

    from taichi_ocl.output import _SAMPLE_DATASETS

    c = case(RUN, honam_line(3), [DSA380])
    r = ocl.simulate(c, output=tmp_path / "a.h5")
    again, back = ocl.simulate(c), ocl.read_results(tmp_path / "a.h5")
    assert r == again and r == back and r != 3
    other = ocl.simulate(ocl.with_values(c, {"train.speed_km_h": 150.0}))
    assert r != other
    import dataclasses  # the same run from another source (a sweep's sample rerun from a run
    relabelled = dataclasses.replace(c, source="elsewhere.toml [scenario x]")  # file of its own)
    assert ocl.simulate(relabelled) == r
    with h5py.File(tmp_path / "a.h5") as f:
        assert np.array_equal(r.support_x, f["supports/x"][()])
        assert np.array_equal(r.dropper_x, f["droppers/x"][()])
        assert np.array_equal(r.point_x, f["points/x"][()])
    assert np.allclose(r.step_position[:, 0], c.run.train.start_position_m
                       + r.step_time * c.run.train.speed_km_h / 3.6, rtol=0.0, atol=1e-9)
    for name in _SAMPLE_DATASETS:  # every sample key is described in Results' docstring
        assert f"``{name}``" in ocl.Results.__doc__, name
    with pytest.raises(ValueError, match=r"stretch = \(60, 40\): expected from < to \(m\)"):
        r.statistics(stretch=(60.0, 40.0))
    with pytest.raises(ValueError, match=r"expected a stretch on the line, 0-150 m"):
        r.statistics(stretch=(30.0, 9999.0))
    with caplog.at_level(logging.WARNING):
        r.statistics(stretch=(31.0, 100.0))
    assert "the run's pantographs ran 30-43.3333 m" in caplog.text
    # InputError as every refusal of input; strings refused; a stretch the run never reached
    # refused (it said 'the part they ran', then 'no sample lies in it'); one in km said (a
    # researcher's trial: 0.3-0.42 gave statistics of 2 samples without a word)
    with pytest.raises(ocl.InputError, match=r"stretch = \('31', '40'\): expected two numbers"):
        r.statistics(stretch=("31", "40"))
    with pytest.raises(ocl.InputError, match=r"stretch = \(60, 100\): pantograph 0 ran "
                       r"30-43.3333 m, not through it"):
        r.statistics(stretch=(60.0, 100.0))
    # one that starts where the run ended: statistics of one sample (a researcher's trial)
    with pytest.raises(ocl.InputError, match=r"stretch = \(43.3333, 100\): pantograph 0 ran "
                       r"30-43.3333 m, over 0 m of it only"):
        r.statistics(stretch=(r.model.pantograph_positions(r.step_time)[-1, 0], 100.0))
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        r.statistics(stretch=(31.0, 31.5))
    assert "stretch 31-31.5 m is shorter than a tenth of a span (50 m): its statistics " \
        "are of a few samples (are its ends in km?)" in caplog.text
    # one shorter than a step's travel: refused with the km hint (a stretch in km, 0.24-0.36,
    # was said to be 'ran over 0 m of it only', which it had run through: a researcher's trial)
    with pytest.raises(ocl.InputError, match=r"stretch = \(31, 31.02\): [01] contact-force "
                       r"sample of pantograph 0 lies in it \(one every 0.0444 m of travel\); "
                       r"expected a stretch of many \(are its ends in km\?\)"):
        r.statistics(stretch=(31.0, 31.02))


def test_uplift_by_pantograph_counts_each_support_for_the_nearest(taichi, tmp_path):
    """The 2018 report's per-pantograph uplift was not to be had in Python (a newcomer's
    trial); the statistics (the run's table, the file, export, compare, a sweep's summary) gave
    every pantograph the whole run's largest (the trailing pantograph's 63 mm read as the
    leading one's: a trial). Each now has its own, in a run that streams its samples too."""
    run = dict(RUN, duration_s=0.6, train={"speed_km_h": 160.0, "start_position_m": 45.0,
               "pantographs": [{"model": "a"}, {"model": "b", "offset_m": 20.0}]},
               analysis={"stretch_start_m": 20.0, "stretch_end_m": 130.0})
    r = ocl.simulate(case(run, honam_line(3), [DSA380, DSA380]))
    got = r.uplift_by_pantograph()
    best = [-np.inf, -np.inf]  # the rule, sample by sample, support by support
    for row, pos in zip(r.samples["support_uplift"], r.samples["position"], strict=True):
        for x, up in zip(r.support_x, row, strict=True):
            if 20.0 <= x <= 130.0:
                p = int(np.argmin(np.abs(pos - x)))
                best[p] = max(best[p], up * 1e3)
    assert got == pytest.approx(best, rel=0, abs=1e-12) and got[0] != got[1]
    assert got == [s.max_uplift_at_supports_mm for s in r.statistics()]
    import logging  # each pantograph that ran over part of a stretch is said (one of six was
    # not, where a single pantograph's run was: a trial)

    log = logging.getLogger("taichi_ocl.driver")
    said = []
    handler = logging.Handler()
    handler.emit = lambda record: said.append(record.getMessage())
    log.addHandler(handler)
    try:
        r.statistics(stretch=(40.0, 60.0))
    finally:
        log.removeHandler(handler)
    assert said == ["stretch 40-60 m: pantographs 0 (45-60 m), 1 (40-52 m) ran over part of it "
                    "only; their statistics cover that part"]
    out = tmp_path / "two.h5"
    streamed = ocl.simulate(case(run, honam_line(3), [DSA380, DSA380]), output=out,
                            keep_samples=False)
    assert not len(streamed.samples.get("support_uplift", ()))  # (only the largest kept)
    assert streamed.uplift_by_pantograph() == got
    assert ocl.read_results(out).uplift_by_pantograph() == got
    with h5py.File(out) as f:
        assert [f[f"pantographs/statistics/{p}"].attrs["max_uplift_at_supports_mm"]
                for p in (0, 1)] == got


def test_a_misspelt_sample_column_lists_the_columns():
    """``results.samples['contact_forse']`` was a bare KeyError (a newcomer's trial)."""
    from taichi_ocl.driver import Results
    from taichi_ocl.recording import Samples

    r = Results(None, {"time": np.zeros(2), "contact_force": np.zeros((2, 1))}, np.zeros((2, 1)))
    assert isinstance(r.samples, Samples) and r.samples["time"].shape == (2,)
    with pytest.raises(KeyError, match=r"'contact_forse': no such sample column; did you mean "
                       r"'contact_force'\? \(the columns: time, contact_force; help"):
        r.samples["contact_forse"]
    assert r.samples.get("nothing") is None  # (get, in, keys: a dict's)


def test_a_script_reads_what_the_run_warned_of(taichi):
    """A warning (a contact stiffness typed in kN/m) reached standard error only, where a
    script could not check it (a newcomer's trial): ``Results.warnings`` holds it."""
    soft = ocl.with_values(case(RUN, honam_line(3), [DSA380]), {"contact.stiffness_N_m": 4000.0})
    results = ocl.simulate(soft)
    (warned,) = [w for w in results.warnings if "contact.stiffness_N_m" in w]
    assert "= 4000" in warned and warned.endswith("(is it in kN/m?)")
    assert [w for w in ocl.simulate(case(RUN, honam_line(3), [DSA380])).warnings
            if "stiffness" in w] == []


def test_the_wrong_kind_of_argument_is_refused_saying_what_is_expected(taichi, tmp_path):
    """A misspelt backend ran the reference backend and wrote a file nothing could read back;
    a Results object given for a case, a single path to compare_runs, a sweep file's path to
    run_sweep failed with AttributeErrors and TypeErrors (a researcher's trial)."""
    c = case(RUN, honam_line(3), [DSA380])
    for backend in ("taich", 1):
        with pytest.raises(ocl.InputError, match=rf"backend = {backend!r}: expected one of "
                                                 "'taichi', 'reference'"):
            ocl.simulate(c, backend=backend, output=tmp_path / "never.h5")
    assert not (tmp_path / "never.h5").exists()
    r = ocl.simulate(c, output=tmp_path / "r.h5")
    with pytest.raises(ocl.InputError, match="case = a Results object: expected a Case .* "
                                             "results.model.case is the case a result ran"):
        ocl.simulate(r)
    with pytest.raises(ocl.InputError, match="cases = one Case: expected a list of cases"):
        ocl.simulate_batch(c)
    with pytest.raises(ocl.InputError, match="paths: a Results object; expected result files' "
                                             "paths"):
        ocl.compare_runs([r, r], out_dir=tmp_path)
    with pytest.raises(ocl.InputError, match="paths: a Results object; expected a list"):
        ocl.compare_runs(r, out_dir=tmp_path)
    text, _ = ocl.compare_runs(str(tmp_path / "r.h5"), out_dir=tmp_path)  # one path: that run
    assert text.splitlines()[0].split()[-1] == "r"  # (its column, not its letters)
    with pytest.raises(ocl.InputError, match="against = a Results object: expected a file's "
                                             "path"):
        ocl.compare_measured(tmp_path / "m.csv", against=r)
    from taichi_ocl.sweep import run_sweep

    with pytest.raises(ocl.InputError, match="sweep = a int object: expected a Sweep"):
        run_sweep(3)
    # supports as a pair: a range of them (it raised 'too many indices')
    assert r.statistics(supports=(0, 1))[0].max_uplift_at_supports_mm == \
        r.statistics(supports=slice(0, 1))[0].max_uplift_at_supports_mm
    with pytest.raises(ocl.InputError, match="supports = 'x': expected a slice"):
        r.statistics(supports="x")
    # a range past the line's supports (its uplift came back NaN without a word: a trial)
    with pytest.raises(ocl.InputError, match=r"supports = slice\(20, 30, None\): expected a "
                       r"slice of the line's 2 intermediate supports .*, 0-1"):
        r.statistics(supports=slice(20, 30))
    # a path where a case is expected, a case where a path is (an AttributeError and a
    # TypeError from pathlib: a researcher's trial)
    moved = ocl.with_values("en50318_250.toml", {"train.speed_km_h": 260.0})
    assert moved.run.train.speed_km_h == 260.0
    with pytest.raises(ocl.InputError, match="path = Case object: expected a run file's path or "
                                             r"a bundled name; with_values\(case, changes\)"):
        ocl.load_case(moved)
    with pytest.raises(ocl.InputError, match="case = int object: expected a Case"):
        ocl.with_values(3, {})


def test_an_uplift_beyond_half_the_system_height_is_warned_of(taichi, tmp_path):
    """A static force of 2000 N lifted the wire 2.3 m above a support of a 1.2 m system, and an
    aerodynamic force 1000 times too large 77 m, without a word (a pantograph maker's trial)."""
    run = {"duration_s": 0.5, "train": {"speed_km_h": 160.0, "start_position_m": 40.0},
           "analysis": {"stretch_start_m": 45.0, "stretch_end_m": 60.0,
                        "start_transient_expected": True}}
    r = ocl.simulate(case(run, honam_line(3), [dict(DSA380, static_force_N=3000.0)]),
                     output=tmp_path / "up.h5")
    up = r.statistics()[0].max_uplift_at_supports_mm
    assert any(f"pantograph 0 lifts the contact wire {up:.0f} mm at a support, beyond half the "
               "system height" in w for w in r.warnings)
    ok = ocl.simulate(case(run, honam_line(3), [DSA380]), output=tmp_path / "ok.h5")
    assert not any("beyond half the system height" in w for w in ok.warnings)


def test_a_script_s_run_says_and_keeps_what_the_command_line_warns_of(taichi, tmp_path):
    """A script's run with 95 % contact loss said nothing of it: the warning came only with an
    output file, went to no standard error (the run's own handler hid Python's last resort),
    and a result file read back had none (a researcher's trial)."""
    import subprocess
    import sys
    from pathlib import Path

    light = ocl.with_values(case(RUN, honam_line(3), [DSA380]),
                            {"pantographs[0].static_force_N": 0.12})
    lost = [w for w in ocl.simulate(light).warnings if "loses contact" in w]
    assert len(lost) == 1 and "pantograph 0 loses contact" in lost[0]
    from taichi_ocl.driver import tabulated_runs

    with tabulated_runs():  # (the paper's studies and a validation's variants: tabulated)
        assert not any("loses contact" in w for w in ocl.simulate(light).warnings)
    out = tmp_path / "light.h5"
    r = ocl.simulate(light, output=out)
    assert any("loses contact" in w for w in r.warnings)
    assert ocl.read_results(out).warnings == r.warnings
    root = Path(__file__).resolve().parents[1]
    code = ("import taichi_ocl as o; from tests.cases import case, honam_line, DSA380; "
            "from tests.test_api import RUN; "
            "o.simulate(o.with_values(case(RUN, honam_line(3), [DSA380]), "
            "{'pantographs[0].static_force_N': 0.12}))")
    done = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "pantograph 0 loses contact" in done.stderr and "(is it in kN?)" in done.stderr


def test_what_a_file_warned_of_as_it_loaded_is_in_the_run_s_warnings(taichi, tmp_path, caplog):
    """The screen said a copied run file's name gives another speed, as the file loaded; the
    result file and ``Results.warnings`` had nothing of it (a designer's trial)."""
    from pathlib import Path

    from taichi_ocl.config.notes import load_warnings

    src = Path(ocl.__file__).parent / "configs" / "en50318_250.toml"
    mine = tmp_path / "mine.toml"
    mine.write_text(src.read_text().replace("speed_km_h = 250.0", "speed_km_h = 240.0"))
    caplog.set_level("WARNING")
    c = ocl.load_case(mine, {"line.n_spans": 6, "analysis.stretch_start_m": 120.0,
                             "analysis.stretch_end_m": 240.0, "output.points": [],
                             "output.droppers": [], "output.strain_points_m": []})
    (said,) = [w for w in load_warnings(c) if "says 250 km/h, but the train runs at 240" in w]
    assert said in caplog.text
    out = tmp_path / "mine.h5"
    r = ocl.simulate(c, output=out)
    assert r.warnings.count(said) == 1  # (once, though the run may say it again)
    assert ocl.read_results(out).warnings == r.warnings
