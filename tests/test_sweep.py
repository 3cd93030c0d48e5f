"""Sweeps on a real local Dask cluster with 2 workers; restart skips finished scenarios."""

import csv
import dataclasses
from pathlib import Path

import h5py
import pytest

from taichi_ocl.config import ConfigError, InputError
from taichi_ocl.sweep import balanced_tasks, load_sweep, run_sweep

LINE = """[line]
n_spans = 3
span_length_m = 50.0
dropper_positions_m = [2.5, 12.5, 25.0, 37.5, 47.5]
presag_ratio = 0.0005
contact_wire = { tension_N = 12000.0, linear_density_kg_m = 0.987, bending_stiffness_N_m2 = 130.0 }
messenger_wire = { tension_N = 12000.0, linear_density_kg_m = 0.605, bending_stiffness_N_m2 = 29.0 }
droppers = { stiffness_N_m = 1.0e5, damping_N_s_m = 5.0, mass_kg = 0.4 }
[line.supports]
registration_arm_stiffness_N_m = 213.0
registration_arm_mass_kg = 2.6
bracket_stiffness_N_m = 2.0e6
"""
RUN = """line = "line.toml"
end_position_m = 110.0
[train]
speed_km_h = 160.0
start_position_m = 20.0
pantographs = [{ model = "dsa380.toml" }]
[analysis]
stretch_start_m = 50.0
stretch_end_m = 100.0
"""
SWEEP = """base = "run.toml"
output_dir = "out"
[parameters]
"run.train.speed_km_h" = [120.0, 160.0]
"pantographs[0].static_force_N" = [70.0, 100.0]
"""


@pytest.fixture
def sweep_file(tmp_path):
    (tmp_path / "line.toml").write_text(LINE)
    (tmp_path / "run.toml").write_text(RUN)
    (tmp_path / "sweep.toml").write_text(SWEEP)
    return tmp_path / "sweep.toml"


@pytest.mark.slow
def test_sweep_on_a_local_cluster_and_restart(sweep_file, monkeypatch):
    monkeypatch.chdir(sweep_file.parent)
    sweep = load_sweep(sweep_file)
    assert len(sweep.scenarios) == 4
    rows = run_sweep(sweep, n_workers=2)
    assert len(rows) == 4 and not any(r["skipped"] for r in rows)
    out = sweep_file.parent / "out"
    with open(out / "summary.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4 and "p0_std_N" in table[0] and "run.train.speed_km_h" in table[0]
    with h5py.File(out / "summary.h5") as f:
        assert len(f["p0_mean_N"]) == 4 and f["p0_mean_N"].attrs["unit"] == "N"
        assert f["run.train.speed_km_h"].attrs["unit"] == "km/h"
    assert (out / "summary.png").stat().st_size > 10_000
    means = {(r["run.train.speed_km_h"], r["pantographs[0].static_force_N"]): r["p0_mean_N"]
             for r in rows}
    assert means[(160.0, 100.0)] > means[(160.0, 70.0)]  # more uplift, larger mean force
    import dask.distributed

    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster started for a sweep with nothing to run")

    with monkeypatch.context() as m:  # every scenario finished: no cluster (7 s for nothing)
        m.setattr(dask.distributed, "LocalCluster", no_cluster)  # (the name run_sweep takes)
        (out / "summary.csv").unlink()
        again = run_sweep(load_sweep(sweep_file), n_workers=2)
    assert all(r["skipped"] for r in again) and (out / "summary.csv").exists()
    assert [r["p0_std_N"] for r in again] == [r["p0_std_N"] for r in rows]
    # the default run batched 2 scenarios per kernel on each worker; one at a time agrees
    single = run_sweep(dataclasses.replace(sweep, output_dir=sweep_file.parent / "single"),
                       n_workers=2, lanes=1)
    for q in ("p0_mean_N", "p0_std_N", "p0_max_N", "p0_max_uplift_at_supports_mm"):
        assert [r[q] for r in single] == [r[q] for r in rows], q


def test_tasks_of_a_speed_sweep_share_its_steps_evenly():
    # the bundled 24-point sweep: cut in order, one worker would get 116 517 of the 193 940
    # steps (60 %); balanced, each task has 12 lanes and within 0.1 % of half the steps
    from taichi_ocl.config import load_case
    from taichi_ocl.config.files import BUNDLED
    from taichi_ocl.preflight import run_steps
    from taichi_ocl.variants import with_values

    sweep = load_sweep(BUNDLED / "sweep_en50318_speed.toml")
    base = load_case(sweep.base)
    steps = {i: run_steps(with_values(base, s)) for i, s in enumerate(sweep.scenarios)}
    tasks = balanced_tasks(list(steps), steps, 12)
    assert sorted(i for t in tasks for i in t) == list(range(24))
    assert [len(t) for t in tasks] == [12, 12] and all(t == sorted(t) for t in tasks)
    loads = [sum(steps[i] for i in t) for t in tasks]
    assert sum(steps[i] for i in range(12)) / sum(loads) > 0.59
    assert max(loads) / (sum(loads) / 2) < 1.001
    # uneven counts: every task full but the last, no scenario lost or repeated
    tasks = balanced_tasks([3, 5, 7, 8, 9], {3: 10, 5: 50, 7: 20, 8: 40, 9: 30}, 2)
    assert [len(t) for t in tasks] == [2, 2, 1]
    assert sorted(i for t in tasks for i in t) == [3, 5, 7, 8, 9]
    assert balanced_tasks([4], {4: 1}, 12) == [[4]]


def test_sweep_file_errors(tmp_path, sweep_file, caplog):
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "run.toml"\n[parameters]\n"run.train.speed_km_h" = 160.0\n')
    with pytest.raises(ConfigError, match="expected a non-empty list of values"):
        load_sweep(bad)
    bad.write_text('base = "run.toml"\n[parameters]\n"run.train.speed_km_h" = [-5.0]\n')
    with pytest.raises(ConfigError,
                       match=r"scenario 1 of 1 .*speed_km_h' = -5.0: expected a number >= 0.0 \[km/h\]"):
        load_sweep(bad)
    # two faults of value: both said at once, each with the scenarios it fails (they came one
    # run at a time: a trial)
    bad.write_text('base = "run.toml"\n[parameters]\n"run.train.speed_km_h" = [160.0, -5.0]\n'
                   '"line.contact_wire.tension_N" = [20000.0, -1.0]\n')
    with pytest.raises(ConfigError) as info:
        load_sweep(bad)
    lines = str(info.value).splitlines()
    assert lines[0].endswith("2 faults in its scenarios (each of the first scenario that has it; a "
                             "scenario is checked up to its first fault):")
    assert lines[1].startswith("  - scenario 2 of 4 ") and \
        "tension_N' = -1.0: expected a number > 0.0 [N]" in lines[1]
    assert lines[2].startswith("  - scenario 3 (and 1 more) of 4 ") and \
        "speed_km_h' = -5.0: expected a number >= 0.0 [km/h]" in lines[2]
    bad.write_text('base = "run.toml"\nmode = "random"\n')
    with pytest.raises(ConfigError, match="expected 'grid' or 'list'"):
        load_sweep(bad)
    # a mistyped base: the sweep file and its key first (it named only a path never typed)
    bad.write_text('base = "en50318_25.toml"\n[parameters]\n"run.train.speed_km_h" = [200]\n')
    with pytest.raises(ConfigError, match=r"bad.toml: key 'base' = 'en50318_25.toml': .*file not "
                       r"found.*did you mean 'en50318_250.toml'"):
        load_sweep(bad)
    # a misspelt key of the sweep file: the nearest named, as for a run file's (a newcomer's
    # trial); a value listed twice: said (it ran as two identical scenarios in silence)
    bad.write_text('base = "run.toml"\noutptu_dir = "x"\n[parameters]\n"run.train.speed_km_h" = [200]\n')
    with pytest.raises(ConfigError, match=r"unknown key 'outptu_dir' \(did you mean 'output_dir'\?\)"):
        load_sweep(bad)
    import logging

    bad.write_text('base = "run.toml"\n[parameters]\n"run.train.speed_km_h" = [200.0, 200.0]\n')
    with caplog.at_level(logging.WARNING):
        assert len(load_sweep(bad).scenarios) == 2
    assert "key 'parameters.run.train.speed_km_h' lists 200.0 more than once" in caplog.text


MC_SWEEP = """base = "run.toml"
output_dir = "mc"
samples = 6
seed = 10
baseline = true
[parameters]
"irregularity.rms_m" = [0.004]
"irregularity.wavelength_max_m" = [40.0]
"""


def test_montecarlo_samples_run_as_lanes_and_give_distributions(tmp_path, sweep_file, capsys):
    from taichi_ocl.cli import main

    mc = tmp_path / "mc.toml"
    mc.write_text(MC_SWEEP)
    sweep = load_sweep(mc)
    assert sweep.samples == 6 and sweep.keys[-1] == "run.irregularity.seed"
    assert [s["run.irregularity.seed"] for s in sweep.scenarios[:6]] == list(range(10, 16))
    assert sweep.baseline and sweep.scenarios[6] == {  # and once without the drawn deviation
        "irregularity.wavelength_max_m": 40.0, "run.irregularity.rms_m": 0.0,
        "run.irregularity.dropper_position_std_m": 0.0,
        "run.irregularity.dropper_length_std_m": 0.0}
    assert main(["sweep", str(mc), "--workers", "1", "-o", str(tmp_path / "mc")]) == 0
    out = capsys.readouterr().out
    assert "Monte-Carlo, 6 samples" in out and "95 % CI" in out
    with open(tmp_path / "mc" / "montecarlo.csv") as fh:
        table = {r["quantity"]: r for r in csv.DictReader(fh)}
    # each quantity by its name, to the decimals its unit has ('mean_N mean 149.452 N': a trial)
    mean = float(table["std_N"]["mean"])
    assert f"pantograph 0 σ             mean over the samples {mean:7.1f} N  (its 95 % CI " in out
    means = []
    for seed in range(10, 16):
        name = f"rms_m=0.004_wavelength_max_m=40_seed={seed}.h5"
        with h5py.File(tmp_path / "mc" / name) as f:
            means.append(f["pantographs/statistics/0"].attrs["std_N"])
            assert f["static/contact_deviation"][()].std() > 0.001
    import numpy as np
    assert float(table["std_N"]["mean"]) == pytest.approx(np.mean(means), rel=1e-12)
    assert float(table["std_N"]["std"]) == pytest.approx(np.std(means, ddof=1), rel=1e-12)
    assert len(set(means)) == 6  # each seed its own sample
    assert (tmp_path / "mc" / "montecarlo.png").stat().st_size > 0
    # what a rerun of a sample needs is in the CSV (a report's reader has it alone), and six
    # samples' percentiles are said to be rough
    from taichi_ocl import code_version
    assert table["std_N"]["seeds"] == "10 11 12 13 14 15"
    assert table["std_N"]["code_version"] == code_version()
    assert table["std_N"]["base"] == str(sweep.base)
    assert "6 samples: the 5-95 % ranges rest on few of them" in out
    assert "6 samples and 1 baseline run (" in out  # (the baseline counted as a sample: a trial)
    # the baseline: its own file, no deviation in it, its statistics beside the distribution
    plain = tmp_path / "mc" / "wavelength_max_m=40_baseline.h5"
    with h5py.File(plain) as f:
        assert "static/contact_deviation" not in f
        nominal = f["pantographs/statistics/0"].attrs["std_N"]
    assert float(table["std_N"]["baseline"]) == pytest.approx(nominal, rel=1e-12)
    assert "(baseline: the same scenario without its drawn deviations, " \
        "wavelength_max_m=40_baseline.h5)" in out and f"; baseline {nominal:.1f}" in out
    with h5py.File(tmp_path / "mc" / "summary.h5") as f:  # (seeds and flags were float64)
        assert f["run.irregularity.seed"].dtype.kind == "i" and f["complete"].dtype == bool
    # a sample, run alone from its file (one lane of six in the sweep's kernel), is the same run
    sample = tmp_path / "mc" / "rms_m=0.004_wavelength_max_m=40_seed=12.h5"
    assert main(["run", "-q", str(sample), "-o", str(tmp_path / "again.h5")]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == \
        f"the same histories as {sample}, bit for bit"
    # run again: every sample finished, none rerun (no cluster), the same distribution written
    (tmp_path / "mc" / "montecarlo.csv").unlink()
    assert main(["sweep", str(mc), "--workers", "1", "-o", str(tmp_path / "mc")]) == 0
    assert "7 scenarios, every one finished before: none rerun" in capsys.readouterr().err
    with open(tmp_path / "mc" / "montecarlo.csv") as fh:
        assert {r["quantity"]: r for r in csv.DictReader(fh)} == table


def test_montecarlo_distribution_is_the_student_interval():
    import numpy as np

    from taichi_ocl.sweep import distribution
    d = distribution(np.array([1.0, 2.0, 3.0, 4.0, 5.0, np.nan]))
    assert (d["samples"], d["missing"], d["mean"]) == (5.0, 1.0, 3.0)
    half = 2.7764451051977987 * np.sqrt(2.5) / np.sqrt(5.0)  # t(0.975, 4) s / sqrt(n)
    assert (d["ci95_low"], d["ci95_high"]) == pytest.approx((3.0 - half, 3.0 + half), rel=1e-12)
    assert (d["p05"], d["p50"], d["p95"]) == pytest.approx((1.2, 3.0, 4.8))
    # within what the quantity can take: a contact loss of '80.975 to 116.249 %' from two
    # samples (a newcomer's trial)
    from taichi_ocl.sweep import BOUNDS

    loss = distribution(np.array([97.0, 99.9]), BOUNDS["contact_loss_percent"])
    assert loss["ci95_high"] == 100.0 and 0.0 < loss["ci95_low"] < 97.0


@pytest.mark.parametrize("text,expected", [
    ("samples = 0\n", "key 'samples' = 0: expected a whole number >= 1"),
    ("seed = 3\n", "key 'seed' without 'samples'"),
    ("samples = 1\nseed = 3\n", "key 'seed' with 'samples' = 1: expected 'samples' = N > 1"),
    ("samples = 4\n", "scenario 1 draws no deviation"),
    ('samples = 4\nseed = -1\n[parameters]\n"irregularity.rms_m" = [0.002]\n',
     "key 'seed' = -1: expected a whole number >= 0"),
    ('samples = 4\n[parameters]\n"irregularity.seed" = [1, 2]\n"irregularity.rms_m" = [0.002]\n',
     "with 'irregularity.seed' among the swept keys"),
    ("baseline = true\n", "key 'baseline' without 'samples' = N > 1: expected it in a "
                          "Monte-Carlo sweep"),
    ('samples = 4\nbaseline = 1\n[parameters]\n"irregularity.rms_m" = [0.002]\n',
     "key 'baseline' = 1: expected true or false"),
])
def test_montecarlo_sweep_file_errors(tmp_path, sweep_file, text, expected):
    body = 'base = "run.toml"\n' + text
    if "[parameters]" not in text:
        body += '[parameters]\n"run.train.speed_km_h" = [120.0]\n'
    (tmp_path / "bad.toml").write_text(body)
    with pytest.raises(ConfigError, match=expected.replace("(", r"\(").replace(")", r"\)")):
        load_sweep(tmp_path / "bad.toml")


def test_a_fault_every_scenario_shares_is_told_before_a_cluster_or_a_folder(tmp_path,
                                                                          sweep_file, capsys):
    """An rms of 3 (for 3 mm) was refused by a worker, after '6 scenarios in 2 tasks on 2
    workers', and left an empty folder behind (a newcomer's trial)."""
    from taichi_ocl.cli import main

    mc = tmp_path / "mm.toml"
    mc.write_text('base = "run.toml"\noutput_dir = "mm"\nsamples = 3\n[parameters]\n'
                  '"irregularity.rms_m" = [3.0]\n')
    assert main(["sweep", str(mc), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "the drawn height deviation reaches" in err and "scenarios in" not in err
    assert not (tmp_path / "mm").exists()


def test_a_grid_sweep_says_how_far_it_is_and_tabulates_its_scenarios(tmp_path, sweep_file,
                                                                        capsys, monkeypatch):
    # it ran 25 s in silence and then printed file names only (a newcomer's finding)
    from taichi_ocl.cli import main

    grid = tmp_path / "grid.toml"
    grid.write_text('base = "run.toml"\noutput_dir = "g"\n[parameters]\n'
                    '"run.train.speed_km_h" = [120.0, 150.0]\n')
    out = ["-o", str(tmp_path / "g")]
    import tempfile

    (tmp_path / "tmp").mkdir()  # the workers' scratch folder: the sweep's own, removed after
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))  # (Dask's default stayed)
    assert main(["sweep", str(grid), "--workers", "1", "--lanes", "1", *out]) == 0
    assert list((tmp_path / "tmp").iterdir()) == []
    captured = capsys.readouterr()
    assert "2 scenarios in 2 tasks on 1 worker" in captured.err
    assert "1 of 2 scenarios done" in captured.err and "2 of 2 scenarios done" in captured.err
    lines = captured.out.splitlines()
    assert lines[0].split() == ["scenario", "p", "mean", "std", "m+3s", "m-3s", "max", "min",
                                "loss%", "uplift", "target", "static"]
    with open(tmp_path / "g" / "summary.csv") as fh:
        table = list(csv.DictReader(fh))
    for row, line in zip(table, lines[2:4], strict=True):
        assert line.split()[0] == row["scenario"]
        assert line.split()[2] == f"{float(row['p0_mean_N']):.1f}"  # the summary's figures
        assert line.split()[-1] == f"{float(row['p0_static_force_N']):.1f}"  # (as it ran)
    assert main(["sweep", str(grid), "--workers", "1", "-q", *out]) == 0  # quiet: no lines
    assert "scenarios done" not in capsys.readouterr().err


def test_an_interrupted_sweeps_scenario_continues_from_its_checkpoint(taichi, sweep_file,
                                                                       monkeypatch, caplog):
    # an unfinished scenario file of the same configuration was run again from step 0
    import numpy as np

    from taichi_ocl.driver import TaichiStepper
    from taichi_ocl.sweep import run_batch

    base = str(sweep_file.parent / "run.toml")
    change = [{"run.train.speed_km_h": 120.0, "run.output.checkpoint_interval_s": 1.0}]
    part, full = sweep_file.parent / "part.h5", sweep_file.parent / "full.h5"
    run_batch(base, change, [str(full)])
    original, calls = TaichiStepper.advance_lanes, []

    def interrupted(self, n):
        calls.append(n)
        if len(calls) > 1:  # after the first chunk (it ends at the first checkpoint)
            raise KeyboardInterrupt
        return original(self, n)

    monkeypatch.setattr(TaichiStepper, "advance_lanes", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_batch(base, change, [str(part)])
    with h5py.File(part) as f:
        assert not f.attrs["complete"] and f["checkpoint"].attrs["step"] > 0
        resumed_at = int(f["checkpoint"].attrs["step"])
    monkeypatch.setattr(TaichiStepper, "advance_lanes", original)
    with caplog.at_level("INFO", logger="taichi_ocl.sweep"):
        rows = run_batch(base, change, [str(part)])
    assert "part: resumed from its checkpoint" in caplog.text and rows[0]["complete"]
    assert rows[0]["resumed"] and not rows[0]["skipped"]  # the command's last line counts it
    with h5py.File(part) as f, h5py.File(full) as g:
        assert f.attrs["complete"] and resumed_at > 0
        for name in ("pantographs/step_contact_force", "pantographs/contact_force"):
            assert np.array_equal(f[name][()], g[name][()]), name


def test_a_scenario_file_of_another_configuration_is_run_again_and_said(taichi, sweep_file,
                                                                          caplog):
    from taichi_ocl.sweep import run_batch

    base, out = sweep_file.parent / "run.toml", sweep_file.parent / "s.h5"
    change = [{"run.train.speed_km_h": 120.0}]
    first = run_batch(str(base), change, [str(out)])
    assert not first[0]["skipped"]
    assert run_batch(str(base), change, [str(out)])[0]["skipped"]  # the same: not run again
    base.write_text(RUN.replace("[analysis]", "[contact]\nstiffness_N_m = 80000.0\n[analysis]"))
    with caplog.at_level("WARNING", logger="taichi_ocl.sweep"):
        rows = run_batch(str(base), change, [str(out)])
    assert "scenario s: its file holds a run of another configuration" in caplog.text
    assert not rows[0]["skipped"] and rows[0]["complete"]


def test_a_sweep_into_a_folder_of_another_configuration_s_results_is_refused(
        taichi, sweep_file, monkeypatch, capsys):
    """An earlier sweep's finished files, of another base case, were replaced with a warning
    (the 250 km/h results gone after a sweep of the 200 km/h base into the same folder: a
    trial). The command now refuses before any cluster starts, names the file and the key with
    both values, and keeps the file; ``--overwrite`` replaces them as before."""
    from taichi_ocl import cli
    from taichi_ocl import sweep as sweep_mod
    from taichi_ocl.sweep import run_batch, scenario_names

    monkeypatch.chdir(sweep_file.parent)
    (sweep_file.parent / "sweep.toml").write_text(
        'base = "run.toml"\noutput_dir = "out"\n[parameters]\n'
        '"run.train.speed_km_h" = [120.0]\n')
    sw = load_sweep(sweep_file)
    out = sweep_file.parent / "out" / f"{scenario_names(sw.keys, sw.scenarios)[0]}.h5"
    out.parent.mkdir()
    run_batch(str(sweep_file.parent / "run.toml"), sw.scenarios, [str(out)])
    before = out.read_bytes()
    (sweep_file.parent / "run.toml").write_text(RUN.replace("start_position_m = 20.0",
                                                            "start_position_m = 25.0"))
    started = []
    monkeypatch.setattr(sweep_mod, "_run_on", lambda *a, **k: started.append(a) or [])
    assert cli.main(["sweep", str(sweep_file)]) == 2
    err = capsys.readouterr().err
    assert f"{out} holds a finished run of another configuration (train.start_position_m (20 " \
           "in the file, 25 now)), which this sweep would replace: expected --overwrite" in err
    assert not started and out.read_bytes() == before  # no cluster, nothing lost
    with pytest.raises(InputError, match="another configuration"):
        run_sweep(load_sweep(sweep_file))
    run_sweep(load_sweep(sweep_file), overwrite=True)
    assert len(started) == 1
    assert cli.main(["sweep", str(sweep_file), "--overwrite"]) == 0 and len(started) == 2
    out.write_text("not a result")
    assert cli.main(["sweep", str(sweep_file)]) == 2
    err = capsys.readouterr().err
    assert "holds no result taichi-ocl can read, which this sweep would replace" in err
    assert "a scenario of this sweep cut short unreadable (a killed worker) is run again with " \
        "--overwrite too" in err
    out.unlink()
    with h5py.File(out, "w") as f:
        f["x"] = 1.0
    assert cli.main(["sweep", str(sweep_file)]) == 2
    assert "holds an HDF5 file that is no result of taichi-ocl, which" in capsys.readouterr().err


def test_a_renamed_base_case_s_finished_scenarios_are_kept(taichi, sweep_file, monkeypatch):
    """A name is a label: a base case renamed (or whose name follows a speed the sweep sets
    anyway) had every scenario refused as another configuration (a trial)."""
    from taichi_ocl import sweep as sweep_mod
    from taichi_ocl.sweep import run_batch, scenario_names

    monkeypatch.chdir(sweep_file.parent)
    base = sweep_file.parent / "run.toml"
    sw = load_sweep(sweep_file)
    outs = [str(sweep_file.parent / "out" / f"{n}.h5")
            for n in scenario_names(sw.keys, sw.scenarios)]
    (sweep_file.parent / "out").mkdir()
    run_batch(str(base), sw.scenarios, outs)
    base.write_text('name = "renamed, 160 km/h"\n' + RUN)
    monkeypatch.setattr(sweep_mod, "_run_on", lambda *a, **k: pytest.fail("rerun"))
    rows = run_sweep(load_sweep(sweep_file))
    assert all(r["skipped"] for r in rows) and len(rows) == len(outs)


def test_a_finished_scenario_is_found_whatever_its_source_says(taichi, sweep_file):
    """The configurations are compared without their ``source``: a scenario finished by the
    same sweep from another folder, another install, or before the scenario labels changed
    (they were the changes as JSON) is skipped, not run again; the label names the scenario."""
    import json

    from taichi_ocl.sweep import run_batch

    base, out = sweep_file.parent / "run.toml", sweep_file.parent / "moved.h5"
    change = [{"run.train.speed_km_h": 120.0}]
    run_batch(str(base), change, [str(out)])
    with h5py.File(out, "r+") as f:
        config = json.loads(f.attrs["configuration"])
        assert config["source"].endswith("run.toml [scenario moved]")
        config["source"] = '/elsewhere/run.toml [{"run.train.speed_km_h": 120.0}]'
        f.attrs["configuration"] = json.dumps(config)
    assert run_batch(str(base), change, [str(out)])[0]["skipped"]
    # a file of an earlier version, without a key added since (at its default): the same run,
    # skipped (every finished sweep of an older version was refused after an upgrade)
    with h5py.File(out, "r+") as f:
        config = json.loads(f.attrs["configuration"])
        assert config["run"]["analysis"].pop("start_transient_expected") is False
        f.attrs["configuration"] = json.dumps(config)
    assert run_batch(str(base), change, [str(out)])[0]["skipped"]
    with h5py.File(out, "r+") as f:  # one that differs is still told from it
        config["run"]["analysis"]["filter_cutoff_Hz"] = 10.0
        f.attrs["configuration"] = json.dumps(config)
    assert not run_batch(str(base), change, [str(out)])[0]["skipped"]


def test_a_finished_scenario_of_an_earlier_version_s_rules_runs_again(taichi, sweep_file, caplog):
    """Its statistics followed other rules (each pantograph the run's largest uplift, a long
    line's default stretch a span after the start): kept, its summary row mixed the rules (a
    review). Run again, said at INFO."""
    from taichi_ocl.sweep import run_batch

    base, out = sweep_file.parent / "run.toml", sweep_file.parent / "older.h5"
    change = [{"run.train.speed_km_h": 120.0}]
    run_batch(str(base), change, [str(out)])
    assert run_batch(str(base), change, [str(out)])[0]["skipped"]
    with h5py.File(out, "r+") as f:
        del f["pantographs/statistics"].attrs["uplift_per_pantograph"]
    with caplog.at_level("INFO", logger="taichi_ocl.sweep"):
        rows = run_batch(str(base), change, [str(out)])
    assert not rows[0]["skipped"] and rows[0]["complete"]
    assert "scenario older: its file is of an earlier version" in caplog.text
    with h5py.File(out) as f:
        assert f["pantographs/statistics"].attrs["uplift_per_pantograph"]


def test_a_scenario_stopped_before_its_first_checkpoint_runs_again_without_alarm(
        taichi, sweep_file, monkeypatch, caplog):
    """Its file holds this very configuration and no checkpoint: run from the start, said at
    INFO (it was warned as a file of another configuration: a newcomer's trial)."""
    from taichi_ocl.driver import TaichiStepper
    from taichi_ocl.sweep import run_batch

    base, out = str(sweep_file.parent / "run.toml"), sweep_file.parent / "early.h5"
    change = [{"run.train.speed_km_h": 120.0}]
    original = TaichiStepper.advance_lanes

    def stopped(self, n):
        raise KeyboardInterrupt  # before the first chunk: no checkpoint

    monkeypatch.setattr(TaichiStepper, "advance_lanes", stopped)
    with pytest.raises(KeyboardInterrupt):
        run_batch(base, change, [str(out)])
    with h5py.File(out) as f:
        assert not f.attrs["complete"] and "checkpoint" not in f
    monkeypatch.setattr(TaichiStepper, "advance_lanes", original)
    with caplog.at_level("INFO", logger="taichi_ocl.sweep"):
        rows = run_batch(base, change, [str(out)])
    assert "scenario early: its file stopped before its first checkpoint; run from the start" \
        in caplog.text
    assert "another configuration" not in caplog.text and rows[0]["complete"]


@pytest.mark.parametrize("lanes", [None, 1], ids=["lanes of one kernel", "one at a time"])
def test_a_worker_asked_to_stop_marks_its_scenarios_interrupted(taichi, sweep_file, monkeypatch,
                                                                  lanes):
    """What an interrupted sweep's client asks of every worker (``_stop_scenarios``): its
    scenarios stop at a chunk's end, their files say 'interrupted by SIGINT', and the summary
    row of one never started says why it is missing."""
    import signal

    from taichi_ocl import sweep as sw

    base = str(sweep_file.parent / "run.toml")
    changes = [{"run.train.speed_km_h": v} for v in (110.0, 120.0)]
    outs = [str(sweep_file.parent / f"stop{lanes}_{i}.h5") for i in range(2)]
    sw._stop_scenarios(int(signal.SIGINT), "other sweep")  # (another sweep's stop: not this one's)
    monkeypatch.setitem(sw._stopped, "this sweep", int(signal.SIGINT))
    rows = sw.run_batch(base, changes, outs, lanes=lanes, sweep_id="this sweep")
    assert not any(r["complete"] for r in rows)
    for row, out in zip(rows, outs, strict=True):
        if Path(out).exists():
            with h5py.File(out) as f:
                assert f.attrs["message"] == "interrupted by SIGINT" and not f.attrs["complete"]
        else:
            assert row["message"] == "not run: the sweep was interrupted"
    assert sw._WorkerStop("other sweep").signum == int(signal.SIGINT)
    assert sw._WorkerStop().signum == 0  # (nor a sweep of no name's, a cluster of its own's)
    sw._stop_scenarios(0, "other sweep")
    sw._stop_scenarios(0, "this sweep")
    assert sw._WorkerStop("other sweep").signum == 0 == sw._WorkerStop("this sweep").signum


def test_summary_columns_carry_their_units():
    from taichi_ocl.sweep import column_unit

    assert [column_unit(c) for c in ("run.train.speed_km_h", "p0_mean_N", "p1_contact_loss_percent",
                                     "p0_max_uplift_at_supports_mm", "p0_samples", "complete",
                                     "line.contact_wire.tension_N", "run.duration_s",
                                     "line.droppers.stiffness_N_m")] == \
        ["km/h", "N", "%", "mm", "1", "1", "N", "s", "N/m"]


def test_the_runs_contact_loss_warnings_give_way_to_one_summary_line(sweep_file, monkeypatch,
                                                                       tmp_path):
    """A 200-sample Monte-Carlo printed 166 'loses contact' warnings, one a sample, burying its
    table (a newcomer's trial): a sweep's workers leave them out and the summary says it once."""
    import logging

    from taichi_ocl import driver
    from taichi_ocl.sweep import _LossInTheSummary, contact_loss_line, run_batch

    rows = [{"p0_contact_loss_percent": 0.0, "p1_contact_loss_percent": 0.4},
            {"p0_contact_loss_percent": 2.5, "p1_contact_loss_percent": float("nan")},
            {"p0_contact_loss_percent": 0.05}]
    assert contact_loss_line(rows, "samples") == (
        "contact loss above 0.1 % in 2 of 3 samples (0.40-2.50 %, the worst pantograph of each; "
        "summary.csv has them all)")
    assert contact_loss_line(rows[2:]) == ""
    quiet = _LossInTheSummary()
    assert not quiet.filter(logging.makeLogRecord({"msg": "x", "contact_loss": True}))
    assert quiet.filter(logging.makeLogRecord({"msg": "another warning"}))
    seen = []

    def batch(models, **kw):  # what the worker's runs log through
        seen.append([type(f) for f in logging.getLogger("taichi_ocl.driver").filters])
        return []

    monkeypatch.setattr(driver, "simulate_batch", batch)
    run_batch(str(tmp_path / "run.toml"), [{"run.train.speed_km_h": 120.0}],
              [str(tmp_path / "a.h5")])
    assert seen == [[_LossInTheSummary]]
    assert not logging.getLogger("taichi_ocl.driver").filters  # taken off after the batch


def test_a_run_s_contact_loss_warning_is_marked_for_the_sweep_to_leave_out(taichi, caplog,
                                                                            tmp_path):
    from taichi_ocl.driver import simulate

    from .cases import DSA380, case, honam_line

    run = {"duration_s": 1.2, "train": {"speed_km_h": 250.0, "start_position_m": 10.0},
           "analysis": {"stretch_start_m": 30.0, "stretch_end_m": 90.0}}
    with caplog.at_level("WARNING", logger="taichi_ocl.driver"):
        simulate(case(run, honam_line(3), [{**DSA380, "static_force_N": 30.0}]),
                 output=tmp_path / "loss.h5")
    loss = [r for r in caplog.records if "loses contact" in r.getMessage()]
    assert len(loss) == 1 and loss[0].contact_loss
    assert "pantograph 0 loses contact 1.39 % of the time" in loss[0].getMessage()


def test_result_files_of_no_scenario_in_the_folder_are_said(tmp_path, monkeypatch, capsys):
    """An earlier sweep's files (a swept value changed) stayed beside the summary without a
    word (a newcomer's trial): they are left, and said."""
    from taichi_ocl import cli, sweep

    out = tmp_path / "out"
    out.mkdir()
    for name in ("speed_km_h=300.h5", "summary.h5"):
        (out / name).write_bytes(b"")
    monkeypatch.setattr(sweep, "run_sweep", lambda *a, **k: [])
    assert cli.main(["sweep", "sweep_en50318_example.toml", "-o", str(out), "-q"]) == 0
    assert (f"{out} also holds 1 result file of no scenario of this sweep (speed_km_h=300.h5): "
            "left as they are, outside its summary") in capsys.readouterr().err


def test_an_interrupted_sweep_says_how_far_its_scenarios_got(sweep_file, monkeypatch):
    """The message of a Ctrl-C said only that the scenarios were kept (a newcomer's trial)."""
    from taichi_ocl import cli, output
    from taichi_ocl.output import InputError, ResultInfo
    from taichi_ocl.sweep import load_sweep, scenario_names

    sweep = load_sweep(sweep_file)
    names = scenario_names(sweep.keys, sweep.scenarios)
    states = dict(zip(names, [ResultInfo(True, "complete", 500, n_steps=500),
                              ResultInfo(False, "interrupted by SIGINT", 200, n_steps=500),
                              ResultInfo(False, "interrupted by SIGINT", 300, n_steps=400),
                              None], strict=True))

    def inspect(path):
        if states[path.stem] is None:
            raise InputError(f"{path}: file not found")
        return states[path.stem]

    monkeypatch.setattr(output, "inspect", inspect)
    assert cli._sweep_progress(sweep) == ("of its 4 scenarios, 1 finished, 2 checkpointed at "
                                          "40-75 % of their steps, 1 not started")
    # stopped while the workers' kernels compiled: files, but nothing kept ("not started" was
    # said of the 24 files a newcomer found there)
    states[names[1]] = ResultInfo(False, "interrupted by SIGINT", 0, n_steps=500)
    assert cli._sweep_progress(sweep) == (
        "of its 4 scenarios, 1 finished, 1 checkpointed at 75 % of its steps, 1 stopped before "
        "its first checkpoint (it starts again), 1 not started")


def test_a_failed_task_on_a_kept_cluster_brings_its_warnings_back(tmp_path, monkeypatch, caplog):
    """A kept cluster's worker logs to its server's log, so its warnings come back with the
    task's rows; a task that failed lost them (a review's note): they come back on its error,
    and the sweep logs them before the error."""
    import logging
    import pickle

    import taichi_ocl.sweep as sweep_module

    def failing(*args, **kwargs):
        logging.getLogger("taichi_ocl.model").warning("scenario speed=400: a slip of unit?")
        raise RuntimeError("the task failed")

    monkeypatch.setattr(sweep_module, "run_batch", failing)
    with pytest.raises(RuntimeError) as error:
        sweep_module.run_batch_said("base.toml", [], [], cwd=str(tmp_path), umask=0o022)
    assert error.value.worker_said == [(logging.WARNING, "scenario speed=400: a slip of unit?")]
    back = pickle.loads(pickle.dumps(error.value))  # (as Dask sends a task's error)
    with caplog.at_level(logging.WARNING, logger="taichi_ocl"):
        sweep_module._say_worker(back.worker_said)
    assert "scenario speed=400: a slip of unit?" in caplog.text


def test_a_list_sweep_whose_scenarios_set_different_keys_is_summarised(taichi, tmp_path):
    """docs/sweeps.md's list example: the second scenario sets a key the first leaves to the
    base file. Every scenario ran, then the summary's plot ended in a KeyError (a newcomer's
    trial). A key a scenario left is the base file's value in its row."""
    from taichi_ocl.sweep import run_batch, scenario_names, write_summary

    (tmp_path / "line.toml").write_text(LINE)
    (tmp_path / "run.toml").write_text(RUN)
    (tmp_path / "list.toml").write_text(
        'base = "run.toml"\nmode = "list"\noutput_dir = "out"\n[[scenarios]]\n'
        '"train.speed_km_h" = 150.0\n[[scenarios]]\n"train.speed_km_h" = 160.0\n'
        '"pantographs[0].static_force_N" = 90.0\n')
    sweep = dataclasses.replace(load_sweep(tmp_path / "list.toml"), output_dir=tmp_path / "out")
    sweep.output_dir.mkdir()
    outs = [str(sweep.output_dir / f"{n}.h5") for n in scenario_names(sweep.keys, sweep.scenarios)]
    rows = run_batch(str(sweep.base), list(sweep.scenarios), outs)
    assert "pantographs[0].static_force_N" not in rows[0]  # (as a worker returns it)
    write_summary(sweep, rows)
    with open(sweep.output_dir / "summary.csv") as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0])[:2] == ["train.speed_km_h", "pantographs[0].static_force_N"]
    assert [float(r["pantographs[0].static_force_N"]) for r in table] == [70.0, 90.0]  # (dsa380)
    # figures to 12 digits (the target read 140.71300000000002: a trial)
    assert all(v == repr(float(f"{float(v):.12g}")) for r in table for k, v in r.items()
               if k.startswith("p0_"))
    assert (sweep.output_dir / "summary.png").exists()


def test_a_sweep_from_a_dict_is_the_file_s(tmp_path, monkeypatch):
    """A study built in a script had to be written to a sweep file first (a researcher's
    trial): ``load_sweep`` takes the tables as a dict, with the file's checks."""
    from taichi_ocl.config import ConfigError
    from taichi_ocl.sweep import load_sweep

    monkeypatch.chdir(tmp_path)
    table = {"base": "en50318_250.toml", "parameters": {"train.speed_km_h": [200.0, 250.0]}}
    (tmp_path / "study.toml").write_text('base = "en50318_250.toml"\n[parameters]\n'
                                         '"train.speed_km_h" = [200.0, 250.0]\n')
    assert load_sweep(table, name="study") == load_sweep(tmp_path / "study.toml")
    with pytest.raises(ConfigError, match=r"^study: unknown key 'paramters' \(did you mean "
                       r"'parameters'\?\)"):
        load_sweep({"base": "en50318_250.toml", "paramters": {}}, name="study")


def test_a_sweep_over_line_and_pantograph_files_reads_each_file(tmp_path, sweep_file):
    """A scenario that names another line or pantograph file runs that file's data (it ran the
    base case's line in every scenario, under the other file's name: a designer's trial); a
    file beside the sweep file is found there, a bundled one by its name."""
    stiff = tmp_path / "sub" / "stiff.toml"
    stiff.parent.mkdir()
    stiff.write_text(LINE.replace("tension_N = 12000.0, linear_density_kg_m = 0.987",
                                  "tension_N = 15000.0, linear_density_kg_m = 0.987"))
    (tmp_path / "sub" / "run.toml").write_text(RUN.replace('"line.toml"', '"../line.toml"'))
    (tmp_path / "sub" / "sweep.toml").write_text(
        'base = "run.toml"\n[parameters]\nline = ["../line.toml", "stiff.toml"]\n'
        '"train.pantographs[0].model" = ["dsa380.toml", "en50318_pantograph.toml"]\n')
    sweep = load_sweep(tmp_path / "sub" / "sweep.toml")
    from taichi_ocl.config import load_case
    from taichi_ocl.sweep import scenario_names
    from taichi_ocl.variants import with_values

    base = load_case(sweep.base)
    cases = [with_values(base, s) for s in sweep.scenarios]
    tensions = [c.line.sections[0].contact_wire.tension_N for c in cases]
    assert tensions == [12000.0, 12000.0, 15000.0, 15000.0]
    names = [c.pantographs[0].name for c in cases]
    assert names[0] == names[2] != names[1] == names[3]
    assert "EN 50318:2002" in names[1]
    assert sweep.scenarios[2]["line"] == str(stiff.resolve())  # (beside the sweep file)
    assert scenario_names(sweep.keys, sweep.scenarios)[2] == "line=stiff_model=dsa380"
    # a line's key changed in the same scenario applies to the file it names
    both = with_values(base, {"line": str(stiff), "line.contact_wire.tension_N": 16000.0})
    assert both.line.sections[0].contact_wire.tension_N == 16000.0
    with pytest.raises(ConfigError, match=r"key 'line' = 'nowhere.toml': no such file"):
        with_values(base, {"line": "nowhere.toml"})


def test_the_grid_table_says_when_a_pantograph_presses_with_other_static_forces():
    """Two pantograph files swept: the table showed their statistics, not that one pressed
    with 70 N and the other with 120 N (a verification engineer's trial)."""
    from taichi_ocl.sweep import format_grid

    rows = [{"scenario": f"model={name}", "p0_mean_N": mean, "p0_static_force_N": force}
            for name, mean, force in (("a", 118.2, 120.0), ("b", 70.2, 70.0))]
    text = format_grid(rows)
    assert text.splitlines()[2].split()[-1] == "120.0"
    assert "pantograph 0 presses with another static force in some scenarios (70-120 N: its " \
        "mean force follows it)" in text
    assert "presses with another" not in format_grid(rows[:1])


def test_the_grid_table_says_when_no_aerodynamic_force_keeps_the_means_off_the_target():
    """A speed sweep's means stayed at the static force beside a target rising from 109 to
    157 N, without a word (the pantograph had no aerodynamic force: a researcher's trial)."""
    from taichi_ocl.sweep import format_grid

    rows = [{"scenario": f"speed_km_h={v}", "p0_mean_N": 118.0, "p0_target_mean_N": target,
             "p0_static_force_N": 120.0, "p0_aerodynamic": False}
            for v, target in ((200, 108.8), (250, 130.6), (300, 157.3))]
    note = "pantograph 0 has no aerodynamic force in any scenario: its mean force stays near " \
        "its static force while EN 50367's target rises with the speed"
    assert note in format_grid(rows)
    assert note not in format_grid([dict(r, p0_aerodynamic=True) for r in rows])
    assert note not in format_grid(rows[:1])  # one speed: nothing rises
    near = [dict(r, p0_mean_N=r["p0_target_mean_N"]) for r in rows]
    assert note not in format_grid(near)  # at the target: nothing to say


def test_a_sweep_says_its_base_file_s_warning_once(tmp_path, caplog):
    """A base file whose name gives another speed than its train's was said eight times by one
    sweep (planning, each worker, the summary each loaded it again: a designer's trial)."""
    from pathlib import Path

    import taichi_ocl
    from taichi_ocl import sweep
    from taichi_ocl.config.notes import load_warnings

    src = Path(taichi_ocl.__file__).parent / "configs" / "en50318_250.toml"
    (tmp_path / "mine.toml").write_text(src.read_text().replace("speed_km_h = 250.0",
                                                                 "speed_km_h = 240.0"))
    (tmp_path / "s.toml").write_text('base = "mine.toml"\n[parameters]\n'
                                     '"run.train.speed_km_h" = [200.0, 220.0]\n')
    caplog.set_level("WARNING")
    sw = load_sweep(tmp_path / "s.toml")
    assert caplog.text.count("says 250 km/h, but the train runs at 240") == 1
    caplog.clear()
    again = sweep._base_case(sw.base)  # (as the workers and the summary load it)
    assert "says 250 km/h" not in caplog.text
    assert any("says 250 km/h" in w for w in load_warnings(again))  # (noted, unsaid)
    caplog.clear()
    taichi_ocl.load_case(sw.base)  # a load of its own says it
    assert caplog.text.count("says 250 km/h, but the train runs at 240") == 1
