"""Output file: layout, recorded configuration and version, reproducibility; the CLI."""

import json

import h5py
import numpy as np
import pytest

from taichi_ocl import cli
from taichi_ocl.driver import simulate
from taichi_ocl.output import read

from .cases import DSA380, case, honam_line

RUN = {"name": "output test", "duration_s": 0.3,
       "train": {"speed_km_h": 160.0, "start_position_m": 30.0},
       "output": {"points": [{"wire": "contact", "x_m": 50.0}], "droppers": [9, 10],
                  "strain_points_m": [50.0]}}


def test_file_layout_and_attributes(taichi, tmp_path):
    out = tmp_path / "run.h5"
    r = simulate(case(RUN, honam_line(3), [DSA380]), output=out)
    with h5py.File(out) as f:
        assert f.attrs["complete"] and f.attrs["format"] == "taichi-ocl/1"
        assert f.attrs["code_version"].startswith("0.1.0")
        cfg = json.loads(f.attrs["configuration"])
        assert cfg["run"]["train"]["speed_km_h"] == 160.0
        assert cfg["line"]["contact_wire"]["tension_N"] == 12000.0
        assert cfg["pantographs"][0]["masses_kg"] == [7.12, 6.0, 5.8]
        solver = json.loads(f.attrs["solver"])
        assert solver["hht_alpha"] == -0.1 and solver["time_step_s"] == 0.001
        n = len(f["time"])
        # default sampling every 0.2 m of travel: 160 km/h and 1 ms give every 4.5 -> 4 steps
        assert r.model.sample_every == 4 and n == 300 // 4 + 1
        assert f["pantographs/contact_force"].shape == (n, 1)
        assert f["pantographs/levels"].shape == (n, 1, 3)
        assert f["pantographs/step_contact_force"].shape == (301, 1)
        assert f["supports/uplift"].shape == (n, 2)
        assert np.allclose(f["supports/x"][()], [50.0, 100.0])
        assert f["droppers/force"].shape == (n, 2) and f["droppers/slack"].shape == (n, 2)
        assert f["strain/upper_surface"].shape == (n, 1)
        assert f["static/contact_height"].shape == f["static/x"].shape
        assert np.allclose(f["pantographs/contact_force"][()], r.samples["contact_force"])


def test_same_input_same_output(taichi, tmp_path):
    c = case(RUN, honam_line(3), [DSA380])
    simulate(c, output=tmp_path / "a.h5")
    simulate(c, output=tmp_path / "b.h5")
    a, b = read(tmp_path / "a.h5"), read(tmp_path / "b.h5")
    for key, val in a.items():
        if key in ("attrs", "group_attrs"):
            continue
        assert np.array_equal(val, b[key]), key
    assert a["attrs"]["configuration"] == b["attrs"]["configuration"]


def test_cli_runs_a_case_and_prints_statistics(taichi, tmp_path, capsys):
    run = tmp_path / "case.toml"
    run.write_text(
        'name = "cli"\nline = "honam.toml"\nend_position_m = 160.0\n'
        '[train]\nspeed_km_h = 160.0\nstart_position_m = 40.0\n'
        'pantographs = [{ model = "dsa380.toml" }]\n'
        '[analysis]\nstretch_start_m = 100.0\nstretch_end_m = 150.0\n')
    out = tmp_path / "cli.h5"
    assert cli.main(["run", str(run), "-o", str(out), "-q"]) == 0
    text = capsys.readouterr().out
    assert "mean" in text and "DSA380" in text and "written:" in text
    with h5py.File(out) as f:
        stats = dict(f["pantographs/statistics/0"].attrs)
    assert 40.0 < stats["mean_N"] < 110.0
    assert stats["target_mean_N"] == pytest.approx(0.00097 * 160**2 + 70)


def test_a_run_recalls_its_warnings_under_its_results(taichi, tmp_path, capsys):
    """A warning given as the case loads (a system height in mm) scrolled away above a full
    table of figures (a newcomer's trial): the run recalls it under its results."""
    from taichi_ocl.config import BUNDLED

    line = tmp_path / "tall.toml"
    line.write_text((BUNDLED / "honam.toml").read_text().replace(
        "system_height_m = ", "system_height_m = 1400.0 #"))
    run = tmp_path / "case.toml"
    run.write_text(
        'name = "cli"\nline = "tall.toml"\nend_position_m = 160.0\n'
        '[train]\nspeed_km_h = 160.0\nstart_position_m = 40.0\n'
        'pantographs = [{ model = "dsa380.toml" }]\n'
        '[analysis]\nstretch_start_m = 100.0\nstretch_end_m = 150.0\n')
    assert cli.main(["run", str(run), "-o", str(tmp_path / "o.h5"), "-q"]) == 0
    captured = capsys.readouterr()
    assert "written:" in captured.out
    recap = captured.err[captured.err.index("taichi-ocl: 1 warning above"):]
    assert recap.splitlines() == [
        "taichi-ocl: 1 warning above; read it before using these results:",
        f"  - {line}: key 'line.system_height_m' = 1400: system heights are 0.3-2 m (is it in mm?)"]
    assert cli.main(["run", str(run), "-o", str(tmp_path / "p.h5"), "-q"]) == 0
    assert captured.err.count("warning above") == 1  # (each run its own)


def test_cli_reports_configuration_errors(tmp_path, capsys):
    run = tmp_path / "bad.toml"
    run.write_text('line = "honam.toml"\n[train]\nspeed_km_h = -5.0\n')
    assert cli.main(["run", str(run), "-q"]) == 2
    assert "speed_km_h' = -5.0" in capsys.readouterr().err


def test_numerical_trouble_stops_with_a_message_and_keeps_the_file(taichi, tmp_path):
    from taichi_ocl.driver import SimulationError

    run = dict(RUN, solver={"max_iterations": 1, "steps_per_launch": 50}, duration_s=0.5,
               train={"speed_km_h": 160.0, "start_position_m": 30.0,
                      "pantographs": [{"model": "dsa", "static_force_N": 200.0}]})
    out = tmp_path / "stopped.h5"
    with pytest.raises(SimulationError, match=r"did not settle .* at t = .* s, leading pantograph "
                                              r"at x = .* m"):
        simulate(case(run, honam_line(3), [DSA380]), output=out)
    with h5py.File(out) as f:
        assert not f.attrs["complete"]
        assert "did not settle" in f.attrs["message"]
        assert len(f["time"]) > 1  # what was computed before the stop is kept


def test_divergence_names_time_and_position(taichi, tmp_path):
    from taichi_ocl.driver import SimulationError

    run = dict(RUN, loads=[{"target": "contact", "x_m": 50.0, "amplitude_N": float("inf"),
                            "kind": "step", "start_s": 0.1}])
    with pytest.raises(Exception) as err:
        simulate(case(run, honam_line(3), [DSA380]), output=tmp_path / "nan.h5")
    # an infinite load is refused on load; a NaN produced in the run is caught by the run
    assert "finite" in str(err.value)
    run = dict(RUN, loads=[{"target": "contact", "x_m": 50.0, "amplitude_N": 1e300,
                            "kind": "step", "start_s": 0.1}], solver={"steps_per_launch": 40})
    with pytest.raises(SimulationError, match=r"diverged .* by t = 0\.1\d* s, leading pantograph at"):
        simulate(case(run, honam_line(3), [DSA380]), output=tmp_path / "nan.h5")
    with h5py.File(tmp_path / "nan.h5") as f:
        assert not f.attrs["complete"] and len(f["time"]) > 10


def test_the_code_version_is_asked_of_git_once_per_process(monkeypatch):
    import subprocess

    import taichi_ocl

    calls = []
    real = subprocess.run
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: calls.append(a) or real(*a, **k))
    taichi_ocl.code_version.cache_clear()
    first = taichi_ocl.code_version()
    assert taichi_ocl.code_version() == first and len(calls) <= 1
    assert first.startswith(taichi_ocl.__version__)


def test_a_log_of_both_streams_holds_the_recall_under_the_results(tmp_path):
    """``taichi-ocl run ... > run.log 2>&1`` without PYTHONUNBUFFERED: a file's stdout was
    written when the process ended, so the warnings recalled "above" came before the results
    they were recalled under (a newcomer's trial, in a served run; our environment set
    PYTHONUNBUFFERED and hid it in a process of its own)."""
    import os
    import subprocess
    import sys

    from taichi_ocl.config import BUNDLED

    line = tmp_path / "tall.toml"
    line.write_text((BUNDLED / "honam.toml").read_text().replace(
        "system_height_m = ", "system_height_m = 1400.0 #"))
    (tmp_path / "case.toml").write_text(
        'name = "cli"\nline = "tall.toml"\nend_position_m = 160.0\n'
        '[train]\nspeed_km_h = 160.0\nstart_position_m = 40.0\n'
        'pantographs = [{ model = "dsa380.toml" }]\n'
        '[analysis]\nstretch_start_m = 100.0\nstretch_end_m = 150.0\n')
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    env["TAICHI_OCL_SERVER"] = "off"
    with open(tmp_path / "run.log", "w") as log:
        done = subprocess.run([sys.executable, "-m", "taichi_ocl.cli", "run", "case.toml", "-q"],
                              cwd=tmp_path, env=env, stdout=log, stderr=subprocess.STDOUT,
                              timeout=300)
    text = (tmp_path / "run.log").read_text()
    assert done.returncode == 0, text
    assert text.index("written:") < text.index("1 warning above") > text.index("mean")


def test_the_recall_keeps_each_warning_s_end_and_leaves_out_notes_of_the_file():
    """A long warning was cut off before its hint ("... (EN 50318: 50 000) (is ..."): cut in
    the middle now. A note of the file, not of the results (a resume from step 0), is not
    recalled as one to read before using them (newcomers' trials)."""
    import logging

    recall = cli._Recall()
    log = logging.getLogger("taichi_ocl.test")
    log.addHandler(recall)
    try:
        log.warning("key 'contact.stiffness_N_m' = 4000: " + "x" * 200 + " (is it in kN/m?)")
        log.warning("no checkpoint yet: running it again from step 0", extra={"recall": False})
    finally:
        log.removeHandler(recall)
    lines = recall.text().splitlines()
    assert lines[0] == "taichi-ocl: 1 warning above; read it before using these results:"
    assert lines[1].startswith("  - key 'contact.stiffness_N_m' = 4000: xxx")
    assert lines[1].endswith(" ... " + "x" * 33 + " (is it in kN/m?)")
    assert len(lines[1]) <= 4 + cli._Recall.WIDTH and len(lines) == 2
    # cut between words
    said = ("speed 300 km/h is 71 % of the contact wire's wave speed; EN 50367 expects at most 70 "
            "%: the Doppler factor grows, and the contact force grows without bound at 100 %")
    short = recall.shortened(said + " " + said)
    assert short.startswith("speed 300 km/h is 71 %") and " ... " in short
    assert short.endswith("the contact force grows without bound at 100 %")
    assert len(short) <= cli._Recall.WIDTH
    assert set(short.split()) - {"..."} <= set(said.split())  # whole words only
    # a long word where the end's part begins is kept whole ('artial_coverage_expected = true'
    # for 'analysis.partial_coverage_expected': a trial)
    key = "analysis.partial_coverage_expected"
    said = "pantograph 1 covers only 500-610 m of the analysed stretch " * 3 + \
        f"{key} = true (or longer)"
    short = recall.shortened(said)
    assert short.endswith(f" ... {key} = true (or longer)") and len(short) <= cli._Recall.WIDTH


def test_the_recall_names_a_quoted_path_by_its_file_and_keeps_the_numbers():
    """A profile's coverage warning was recalled as "...heights_short.csv': the ... m; outside
    it": its long path had pushed out the range it gives (a trial)."""
    recall = cli._Recall()
    said = ("key 'irregularity.measured_csv' = '/tmp/some/long/folder/of/a/user/heights_short.csv'"
            ": the profile covers 100-250 m, not the whole analysed stretch 240-360 m; outside it "
            "the deviation is 0 (the wire as drawn)")
    short = recall.shortened(said)
    assert short == said.replace("/tmp/some/long/folder/of/a/user/", "")
    assert recall.shortened("speed in km/h and 'N/m' stay") == "speed in km/h and 'N/m' stay"


def test_a_variant_s_title_keeps_its_run_file_s_stem_and_its_label():
    """'run.toml [irregularity.measured_shift_m=-12345]' titled the run's progress 'run.toml
    [irregularity': the stem of a path cut at the key's dot (a trial)."""
    import dataclasses

    from taichi_ocl.config import BUNDLED, load_case
    from taichi_ocl.driver import case_label
    from taichi_ocl.variants import with_values

    base = load_case(BUNDLED / "en50318_250.toml")
    unnamed = dataclasses.replace(base, run=dataclasses.replace(base.run, name=""))
    moved = with_values(unnamed, {"train.speed_km_h": 260.0})
    assert case_label(moved) == "en50318_250 [train.speed_km_h=260.0]"
    assert case_label(unnamed) == "en50318_250"
    named = with_values(base, {"train.speed_km_h": 260.0})
    assert case_label(named) == f"{named.run.name} [train.speed_km_h=260.0]"


def test_the_recall_counts_a_case_s_changes_rather_than_cut_out_its_message():
    """Three --set options in a case's name pushed the middle of its warning out of the recall,
    where it said which pantograph lost contact (a trial): the changes are counted instead."""
    recall = cli._Recall()
    changes = ", ".join(f"line.stitch_wire.damping.{k}={v}" for k, v in
                        (("model", "rayleigh"), ("mass_coefficient", 0.0125),
                         ("stiffness_coefficient", 0.0001)))
    said = (f"en50318_2018_stitched_320_2panto.toml [{changes}]: pantograph 0 loses contact "
            "3.31 % of the time in the analysed stretch")
    assert len(said) > cli._Recall.WIDTH
    assert recall.shortened(said) == ("en50318_2018_stitched_320_2panto.toml [3 changes]: "
                                      "pantograph 0 loses contact 3.31 % of the time in the "
                                      "analysed stretch")
    short = "run.toml [train.speed_km_h=300]: pantograph 0 loses contact 2 % of the time"
    assert recall.shortened(short) == short  # (short enough: as it is)


def test_each_pantograph_s_largest_uplift_says_where_it_was():
    """The summary placed the largest uplift but not each pantograph's (a trial)."""
    from types import SimpleNamespace

    stats = [SimpleNamespace(max_uplift_at_supports_mm=v) for v in (47.6, 49.3)]
    peaks = [{"uplift_mm": 47.6, "x_m": 495.0}, {"uplift_mm": 49.3, "x_m": 550.0}]
    text = cli._uplift_text(stats, roles=["leading", "trailing"], peak=peaks[1], peaks=peaks)
    assert text == ("49.3 mm at 550 m (leading 47.6 mm at 495 m, trailing 49.3 mm at 550 m; a "
                    "support's uplift counted for the pantograph nearest to it)")
    # a place that is not the figure's (another stretch's) is left unsaid
    assert cli._uplift_text(stats[:1], peak={"uplift_mm": 40.0, "x_m": 1.0}) == "47.6 mm"
