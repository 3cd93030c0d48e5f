"""Faults a hostile user can provoke through the command line, and interruptions.

Every fault ends with exit status 2 and one message naming the path, the value and what was
expected, without a traceback and before any long work; nothing is overwritten unless asked;
an interrupted run is resumed to the uninterrupted file, bit for bit. (Faults of the
configuration values themselves are catalogued in test_config.py.)
"""

import errno
import os
import random
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from taichi_ocl import cli
from taichi_ocl.config import InputError, load_case
from taichi_ocl.driver import TaichiStepper, simulate
from taichi_ocl.output import Writer

from .cases import FILL_KERNEL_SCRIPT
from .test_resume import _interrupt_after, _same_files

LINE = 'line = "honam.toml"\n'
PANTO = 'pantographs = [{ model = "dsa380.toml" }]\n'
RUN = (f'name = "faults"\n{LINE}duration_s = 0.3\n[train]\nspeed_km_h = 160.0\n'
       f'start_position_m = 30.0\n{PANTO}[solver]\nsteps_per_launch = 100\n'
       '[output]\ncheckpoint_interval_s = 0.1\n[analysis]\nstretch_start_m = 30.0\n'
       'stretch_end_m = 40.0\nstart_transient_expected = true\n')
SWEEP = 'base = "run.toml"\noutput_dir = "out"\n'
GRID = '[parameters]\n"run.train.speed_km_h" = [150.0, 160.0]\n'


def _cli(capsys, argv):
    """Exit status and stderr of the command line run in this process."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    return code, capsys.readouterr().err


def _one_message(err: str) -> str:
    """The single 'taichi-ocl:' / argparse message on stderr; no traceback."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines()
             if ln.startswith(("taichi-ocl:", "taichi-ocl run:", "taichi-ocl sweep:",
                               "taichi-ocl export:"))]
    assert len(lines) == 1, err
    return lines[0]


def _hdf5_foreign(path):
    with h5py.File(path, "w") as f:
        f["data"] = [1.0, 2.0]


def _truncated(path):
    full = path.parent / "whole.h5"
    _hdf5_foreign(full)
    data = full.read_bytes()
    path.write_bytes(data[: len(data) // 2])


# (what to prepare in tmp_path, argv with {d} for tmp_path, texts expected in the message)
FAULTS = [
    ({"run.toml": RUN}, ["run", "{d}/run.toml", "-o", "{d}/run.toml"],
     ["{d}/run.toml: the output would overwrite the input file", "expected another output path"]),
    ({"run.toml": RUN, "out.h5/": None}, ["run", "{d}/run.toml", "-o", "{d}/out.h5"],
     ["{d}/out.h5: the output path is a directory; expected a file name in it (-o "
      "{d}/out.h5/run.h5)"]),
    ({"run.toml": RUN}, ["run", "{d}/run.toml", "-o", "{d}/batch/"],  # (a folder meant, to be
     ["{d}/batch: the output path names a folder (it ends in /); expected a file name in it "
      "(-o {d}/batch/run.h5)"]),  # (made)
    ({"run.toml": RUN, "file": "x"}, ["run", "{d}/run.toml", "-o", "{d}/file/out.h5"],
     ["the output's folder {d}/file is a file; expected a directory"]),
    ({"run.toml": RUN}, ["run", "{d}/run.toml", "-o", "/sys/taichi-ocl-test/out.h5"],
     ["no file can be created in /sys (permission denied); expected a writable directory"]),
    *[({"afile": "x"}, [*argv, "-o", "{d}/afile"],
       ["{d}/afile: -o names the folder the files are written in, and this is a file; expected "
        "a folder"]) for argv in (["plot", "{d}/r.h5"], ["export", "{d}/r.h5"],
                                   ["compare", "{d}/r.h5"], ["elasticity", "honam.toml"],
                                   ["validate", "en50318"], ["paper", "fig4"],
                                   ["sweep", "sweep_en50318_example.toml"],
                                   ["measured", "{d}/m.csv"])],
    ({}, ["plot", "{d}/r.h5", "-o", "{d}/force.png"],
     ["{d}/force.png: -o names the folder the files are written in, not a file; expected a "
      "folder name (e.g. -o {d}/force)"]),
    ({}, ["elasticity", "honam.toml", "-o", "/sys/taichi-ocl-test/figs"],
     ["no file can be created in /sys (permission denied); expected a writable directory (-o)"]),
    ({"run.toml": RUN, "old.h5": "notes"}, ["run", "{d}/run.toml", "-o", "{d}/old.h5"],
     ["{d}/old.h5: is an existing file; not overwritten without --overwrite"]),
    ({"run.toml": RUN}, ["run", "{d}/run.toml", "-o", "{d}/honam.toml"],
     ["{d}/honam.toml: a result is an HDF5 file; expected a name ending in .h5 (-o honam.h5)"]),
    ({"run.toml": RUN}, ["run", "{d}/run.toml", "-o", "{d}/out.csv"],
     ["{d}/out.csv: a result is an HDF5 file; expected a name ending in .h5 (-o out.h5)"]),
    ({}, ["run", "--resume", "{d}/absent.h5"], ["{d}/absent.h5: file not found"]),
    ({"run.toml": RUN}, ["run", "--resume", "{d}/run.toml"],
     ["{d}/run.toml: a run file (TOML); expected the result file (.h5) a run of it wrote"]),
    ({}, ["run", "--resume", "hs_10km_300.toml"],
     ["hs_10km_300.toml: a run file (TOML); expected the result file (.h5)"]),
    ({}, ["validate", "en50318", "my.toml"],  # (a bare argparse error: a pantograph maker's)
     ["validate my.toml: expected one of en50318, en50318-2018 and no file: validate checks the "
      "simulation method"]),
    ({}, ["run", "-q", "--set", "pantograph.static_force_N=100"],  # (it said the run file was
     ["override 'pantograph.static_force_N': a pantograph's keys are given by its placement, "  # a
      "'pantographs[0].static_force_N'"]),  # pantograph file: a pantograph maker's trial)
    ({"run.toml": RUN.replace('model = "dsa380.toml"', 'model = "other.toml"'),
      "other.toml": RUN}, ["run", "-q", "{d}/run.toml"],  # (a run file named as a pantograph's
     ["key 'train.pantographs[0].model' = 'other.toml': ", "this is a run file, not a "  # model
      "pantograph file"]),  # was called a line file, and who named it unsaid: a maker's trial)
    ({}, ["run", "--resume", "en50318_catenary.toml"],  # (a line file was called a run file)
     ["en50318_catenary.toml: a line file (TOML); expected a result file (.h5), which "
      "'taichi-ocl run RUN.toml -o OUT.h5' writes"]),
    ({"dir.h5/": None}, ["run", "--resume", "{d}/dir.h5"], ["{d}/dir.h5: is a directory"]),
    ({"empty.h5": ""}, ["run", "--resume", "{d}/empty.h5"], ["{d}/empty.h5: the file is empty"]),
    ({"text.h5": "hello"}, ["run", "--resume", "{d}/text.h5"],
     ["{d}/text.h5: not an HDF5 file; expected a taichi-ocl result file"]),
    ({"cut.h5": _truncated}, ["run", "--resume", "{d}/cut.h5"],
     ["{d}/cut.h5: cannot be read as HDF5", "truncated or damaged"]),
    ({"other.h5": _hdf5_foreign}, ["run", "--resume", "{d}/other.h5"],
     ["{d}/other.h5: an HDF5 file but not a taichi-ocl result (attribute 'format' = None"]),
    ({"run.toml": RUN}, ["run", "{d}/run.toml", "--resume", "{d}/x.h5"],
     ["--resume continues OUT.h5 with the configuration stored in it; expected no run file"]),
    ({"run.toml": RUN, "sw.toml": SWEEP + '[[scenarios]]\n"run.train.speed_km_h" = 1.0\n' + GRID},
     ["sweep", "{d}/sw.toml"], ["mode = 'grid' with [[scenarios]] tables, which that mode would "
                                "ignore; expected mode = 'list'"]),
    ({"run.toml": RUN, "sw.toml": SWEEP.replace('"out"', '"{d}/out"') + GRID, "out": "x"},
     ["sweep", "{d}/sw.toml"], ["key 'output_dir' = '{d}/out' is a file; expected a directory"]),
    ({"run.toml": RUN, "sw.toml": SWEEP + GRID}, ["sweep", "{d}/sw.toml", "--lanes", "0"],
     ["argument --lanes: '0': expected a whole number >= 1"]),
    ({"run.toml": RUN, "sw.toml": SWEEP + GRID}, ["sweep", "{d}/sw.toml", "--workers", "0"],
     ["argument --workers: '0': expected a whole number >= 1"]),
    ({"run.toml": RUN}, ["sweep", "{d}/run.toml"],
     ["{d}/run.toml: this is a run file, not a sweep file: run it with 'taichi-ocl run"]),
    ({"r.h5": _hdf5_foreign}, ["run", "{d}/r.h5"],  # (a result file is run again)
     ["{d}/r.h5: an HDF5 file but not a taichi-ocl result", "run takes a run file (TOML), or a "
      "result file whose configuration it runs again"]),
    ({}, ["elasticity", "honm.toml"],
     ["honm.toml: file not found, nor a bundled line or run file of that name; did you mean "
      "'honam.toml'?"]),
    ({"b.toml": RUN.replace("speed_km_h = 160.0", "speed_km_h = true")}, ["run", "{d}/b.toml"],
     ["key 'train.speed_km_h' = true: expected a number"]),
    ({}, ["elasticity", "dsa380.toml"],
     ["expected a single [line] table, found ['pantograph']: this is a pantograph file, not a "
      "line file"]),
    ({}, ["export", "{d}/r.h5", "--json"],  # the command's own usage, not the top level's
     ["taichi-ocl export: error: unrecognized arguments: --json"]),
]


def _prepare(tmp_path, files):
    for name, content in files.items():
        path = tmp_path / name.rstrip("/")
        if name.endswith("/"):
            path.mkdir()
        elif callable(content):
            content(path)
        else:
            path.write_text(content.replace("{d}", str(tmp_path)))


@pytest.mark.parametrize("files,argv,expected", FAULTS,
                         ids=[" ".join(a).replace("{d}/", "") for _, a, _ in FAULTS])
def test_fault_gives_one_message_and_exit_status_2(tmp_path, capsys, monkeypatch, files, argv,
                                                   expected):
    monkeypatch.chdir(tmp_path)
    _prepare(tmp_path, files)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    code, err = _cli(capsys, [a.replace("{d}", str(tmp_path)) for a in argv])
    assert code == 2, err
    message = _one_message(err)
    for text in expected:
        assert text.replace("{d}", str(tmp_path)) in message
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


def test_commands_that_write_a_folder_say_that_they_create_it(tmp_path, capsys, monkeypatch):
    """paper, validate and sweep, like run, say so on one line when their -o folder does not
    exist yet (a mistyped path shows); the work itself is stubbed here."""
    from taichi_ocl import paper, sweep, validation

    monkeypatch.setattr(paper, "reproduce", lambda figure, out: {})
    monkeypatch.setattr(validation, "validate_en50318", lambda out, with_sensitivity: (
        True, _written(Path(out) / "report.md", "# report\n")))
    monkeypatch.setattr(sweep, "run_sweep", lambda *a, **k: [])
    for argv in (["paper", "fig4"], ["validate", "en50318"],
                 ["sweep", "sweep_en50318_example.toml"]):
        new = tmp_path / argv[0] / "new"
        code, err = _cli(capsys, [*argv, "-o", str(new)])
        assert code == 0, err
        assert f"taichi-ocl: creating the folder {new} for the output (it did not exist)" in err
        assert cli._output_folder(tmp_path) is False and cli._output_folder(new / "x") is True


def _written(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_output_in_a_read_only_directory(tmp_path, capsys):
    """A directory without write permission, or (as root, who writes anyway) /sys, where
    nobody may create a file."""
    (tmp_path / "run.toml").write_text(RUN)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    if os.geteuid() == 0 or os.access(ro, os.W_OK):
        ro = Path("/sys")
    code, err = _cli(capsys, ["run", str(tmp_path / "run.toml"), "-o", str(ro / "o.h5")])
    assert code == 2 and f"no file can be created in {ro} (permission denied)" in _one_message(err)


@pytest.fixture(scope="module")
def finished(taichi, tmp_path_factory):
    """A run file and its finished result."""
    d = tmp_path_factory.mktemp("finished")
    (d / "run.toml").write_text(RUN)
    assert cli.main(["run", str(d / "run.toml"), "-o", str(d / "done.h5"), "-q"]) == 0
    return d


def test_an_output_folder_that_does_not_exist_is_created_and_said_so(taichi, tmp_path, capsys):
    (tmp_path / "run.toml").write_text(RUN)
    out = tmp_path / "new" / "sub" / "x.h5"
    code, err = _cli(capsys, ["run", str(tmp_path / "run.toml"), "-o", str(out), "-q"])
    assert code == 0 and out.exists()
    assert f"taichi-ocl: creating the folder {out.parent} for the output (it did not exist)" in err


def test_a_finished_result_is_not_overwritten_unless_asked(finished, tmp_path, capsys):
    done = tmp_path / "done.h5"
    done.write_bytes((finished / "done.h5").read_bytes())
    code, err = _cli(capsys, ["run", str(finished / "run.toml"), "-o", str(done), "-q"])
    assert code == 2
    assert f"{done}: is a finished result; not overwritten without --overwrite" in _one_message(err)
    assert done.read_bytes() == (finished / "done.h5").read_bytes()
    code, err = _cli(capsys, ["run", str(finished / "run.toml"), "-o", str(done), "-q",
                              "--overwrite"])
    assert code == 0 and not (tmp_path / "done.partial.h5").exists()
    _same_files(done, finished / "done.h5")


@pytest.mark.parametrize("interval", [0.1, 0.2], ids=["after a checkpoint", "before the first"])
def test_overwrite_keeps_the_finished_file_until_the_new_run_is_complete(
        finished, tmp_path, capsys, caplog, monkeypatch, interval):
    done = tmp_path / "done.h5"
    done.write_bytes((finished / "done.h5").read_bytes())
    run = tmp_path / "run.toml"
    run.write_text(RUN.replace("checkpoint_interval_s = 0.1", f"checkpoint_interval_s = {interval}"))
    _interrupt_after(monkeypatch, 1)
    code, err = _cli(capsys, ["run", str(run), "-o", str(done), "-q", "--overwrite"])
    assert code == 130
    partial = tmp_path / "done.partial.h5"
    assert f"continue it with: taichi-ocl run --resume {partial}" in _one_message(err)
    assert done.read_bytes() == (finished / "done.h5").read_bytes()
    monkeypatch.undo()
    capsys.readouterr()
    assert cli.main(["run", "--resume", str(partial), "-q"]) == 0
    assert not partial.exists()  # moved into place once complete
    # and said so (it said "written: done.partial.h5", a file no longer there: a newcomer's trial)
    said = capsys.readouterr().out
    assert f"written: {done} (the finished result it replaces" in said
    # where it went on from (it said nothing of it: a newcomer's trial), once (from step 0 the
    # run's warning alone: a line of its own said it twice, a trial)
    assert re.match(rf"resuming {re.escape(str(partial))} from (its checkpoint at step \d+ of "
                    r"\d+ \(t = \d\.\d\d s\)|step 0 \(no checkpoint yet\))\n", said), said
    assert "no checkpoint yet (the run stopped" not in caplog.text  # (said twice: a trial)
    _same_files(done, finished / "done.h5")


def test_resume_of_a_complete_file_leaves_it_untouched(finished, capsys):
    done = finished / "done.h5"
    before = done.read_bytes(), done.stat().st_mtime_ns
    code, out = cli.main(["run", "--resume", str(done), "-q"]), capsys.readouterr().out
    assert code == 0 and "the run is already complete; nothing to resume" in out
    assert (done.read_bytes(), done.stat().st_mtime_ns) == before
    with h5py.File(done) as f:
        assert f.attrs["complete"] and "pantographs/statistics/0" in f


def test_an_unfinished_result_points_to_resume(finished, tmp_path, capsys, monkeypatch):
    _interrupt_after(monkeypatch, 1)
    _cli(capsys, ["run", str(finished / "run.toml"), "-o", str(tmp_path / "part.h5"), "-q"])
    monkeypatch.undo()
    code, err = _cli(capsys, ["run", str(finished / "run.toml"), "-o", str(tmp_path / "part.h5")])
    assert code == 2 and (f"is an unfinished result (continue it with: taichi-ocl run --resume "
                          f"{tmp_path / 'part.h5'})") in _one_message(err)


@pytest.mark.parametrize("interval,chunks", [(0.0, 1), (0.2, 1)],
                         ids=["written without checkpoints", "before the first checkpoint"])
def test_resume_without_a_checkpoint_restarts_from_step_0(finished, tmp_path, capsys,
                                                          monkeypatch, interval, chunks):
    run = tmp_path / "run.toml"
    run.write_text(RUN.replace("checkpoint_interval_s = 0.1", f"checkpoint_interval_s = {interval}"))
    simulate(load_case(run), output=tmp_path / "full.h5")
    _interrupt_after(monkeypatch, chunks)
    code, _ = _cli(capsys, ["run", str(run), "-o", str(tmp_path / "part.h5"), "-q"])
    monkeypatch.undo()
    with h5py.File(tmp_path / "part.h5") as f:
        assert code == 130 and "checkpoint" not in f and len(f["time"]) > 1
        assert f.attrs["message"] == "interrupted by SIGINT"
    assert cli.main(["run", "--resume", str(tmp_path / "part.h5"), "-q"]) == 0
    assert capsys.readouterr().out.startswith(f"resuming {tmp_path / 'part.h5'} from step 0 "
                                              "(no checkpoint yet)\n")
    _same_files(tmp_path / "full.h5", tmp_path / "part.h5")


def test_checkpoints_follow_the_asked_interval(finished, tmp_path, monkeypatch):
    """0.15 s = 150 steps with 100-step launches: chunks end at the checkpoint times (they
    came at the end of a launch, 200 and 300)."""
    steps = []
    original = Writer.checkpoint

    def record(self, state):
        steps.append(state.step)
        original(self, state)

    monkeypatch.setattr(Writer, "checkpoint", record)
    run = tmp_path / "run.toml"
    run.write_text(RUN.replace("checkpoint_interval_s = 0.1", "checkpoint_interval_s = 0.15"))
    simulate(load_case(run), output=tmp_path / "a.h5")
    assert steps == [150, 300]


def test_a_full_disk_stops_the_run_with_one_message(finished, tmp_path, capsys, monkeypatch):
    original, calls = Writer.append, []

    def full(self, rows, forces):
        calls.append(len(forces))
        if len(calls) > 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        original(self, rows, forces)

    monkeypatch.setattr(Writer, "append", full)
    code, err = _cli(capsys, ["run", str(finished / "run.toml"), "-o", str(tmp_path / "o.h5")])
    assert code == 3
    message = _one_message(err)
    assert f"could not write {tmp_path / 'o.h5'}: No space left on device" in message
    with h5py.File(tmp_path / "o.h5") as f:
        assert not f.attrs["complete"] and len(f["pantographs/step_contact_force"]) == 101


def test_sigterm_stops_at_the_end_of_the_chunk_and_exits_143(finished, tmp_path, capsys,
                                                             monkeypatch):
    """The handler of this process: the chunk running when SIGTERM comes is finished, written
    and checkpointed, the file is marked, one line is printed; the resumed run is the
    uninterrupted one."""
    original, calls = TaichiStepper.advance_lanes, []

    def advance(self, n):
        calls.append(n)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGTERM)
        return original(self, n)

    monkeypatch.setattr(TaichiStepper, "advance_lanes", advance)
    out = tmp_path / "part.h5"
    code, err = _cli(capsys, ["run", str(finished / "run.toml"), "-o", str(out), "-q"])
    assert code == 128 + signal.SIGTERM
    assert f"interrupted by SIGTERM; {out} holds the run up to step 200 of " in _one_message(err)
    assert "a resume goes on from its checkpoint at step 200 (t = " in err
    with h5py.File(out) as f:
        assert f.attrs["message"] == "interrupted by SIGTERM" and not f.attrs["complete"]
        assert len(f["pantographs/step_time"]) == 201 and f["checkpoint"].attrs["step"] == 200
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler is removed
    monkeypatch.undo()
    assert cli.main(["run", "--resume", str(out), "-q"]) == 0
    _same_files(finished / "done.h5", out)

def test_a_stop_before_the_first_step_leaves_no_checkpoint_and_the_resume_is_bit_for_bit(
        finished, tmp_path, monkeypatch):
    """A stop request that comes while the kernels load (a sweep's Ctrl-C reaches a worker
    there): no step is computed, so no checkpoint of step 0, whose resume would write the
    initial sample twice; the resume runs from step 0 and gives the uninterrupted file."""
    from taichi_ocl.driver import Interrupted, StopRequest

    stop, built = StopRequest(), TaichiStepper.__init__

    def init(self, *args):
        built(self, *args)
        stop.signum = signal.SIGINT  # the request arrives as the set-up ends

    monkeypatch.setattr(TaichiStepper, "__init__", init)
    out = tmp_path / "part.h5"
    with pytest.raises(Interrupted):
        simulate(load_case(finished / "run.toml"), output=out, stop=stop)
    monkeypatch.undo()
    with h5py.File(out) as f:
        assert "checkpoint" not in f and f.attrs["message"] == "interrupted by SIGINT"
        assert len(f["pantographs/step_time"]) == 1  # the initial sample only
    with h5py.File(out, "r+") as f:  # as the code of 8328d77 wrote it: a checkpoint of step 0,
        f.create_group("checkpoint").attrs["step"] = 0  # which a resume takes for none
    assert cli.main(["run", "--resume", str(out), "-q"]) == 0
    with h5py.File(out) as f:
        assert len(f["pantographs/step_time"]) == len(np.unique(f["pantographs/step_time"][()]))
    _same_files(finished / "done.h5", out)


def test_a_signal_checkpoints_where_it_stops_the_run_between_checkpoint_times(
        finished, tmp_path, capsys, monkeypatch):
    """SIGTERM (or Ctrl-C) in a chunk with no checkpoint due at its end: the run stops there
    with a checkpoint of that step anyway, so the resume loses nothing already computed."""
    run = tmp_path / "run.toml"
    run.write_text(RUN.replace("checkpoint_interval_s = 0.1", "checkpoint_interval_s = 10.0"))
    original, calls = TaichiStepper.advance_lanes, []

    def advance(self, n):
        calls.append(n)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGTERM)
        return original(self, n)

    monkeypatch.setattr(TaichiStepper, "advance_lanes", advance)
    out = tmp_path / "part.h5"
    code, err = _cli(capsys, ["run", str(run), "-o", str(out), "-q"])
    assert code == 128 + signal.SIGTERM
    assert "a resume goes on from its checkpoint at step 200 (t = " in err
    with h5py.File(out) as f:
        assert f["checkpoint"].attrs["step"] == 200 and len(f["pantographs/step_time"]) == 201
    monkeypatch.undo()
    calls.clear()
    monkeypatch.setattr(TaichiStepper, "advance_lanes", lambda self, n: calls.append(n)
                        or original(self, n))
    assert cli.main(["run", "--resume", str(out), "-q"]) == 0
    assert calls == [100]  # the steps from 200 on only
    _same_files(finished / "done.h5", out)



def test_a_result_that_will_not_fit_on_the_disk_is_warned_before_the_run(tmp_path, monkeypatch):
    from taichi_ocl import preflight

    (tmp_path / "run.toml").write_text(RUN)
    case = load_case(tmp_path / "run.toml")
    assert preflight.disk_warning(case, tmp_path / "o.h5") == ""
    monkeypatch.setattr(preflight.shutil, "disk_usage", lambda _: SimpleNamespace(free=0))
    assert preflight.disk_warning(case, tmp_path / "new/o.h5").startswith(
        f"{tmp_path / 'new/o.h5'}: the result file will need about ")


# ----------------------------------------------------------------------------- real signals

# the run, slowed down by a pause before every chunk so that a signal lands inside it; every
# chunk start is announced on stderr ('step N')
SLOW_CLI = textwrap.dedent("""
    import sys, time
    from taichi_ocl import cli, driver
    advance = driver.TaichiStepper.advance_lanes
    def slow(self, n):
        print("step", self.lane_step(0), file=sys.stderr, flush=True)
        time.sleep(0.03)
        return advance(self, n)
    driver.TaichiStepper.advance_lanes = slow
    sys.exit(cli.main(sys.argv[1:]))
""")

TWO_SECTIONS = ('[line]\noverlap_spans = 3\noverlap_rise_m = 0.15\n[[line.sections]]\n'
                'catenary = "honam.toml"\nn_spans = 6\nrepeat = 2\n')
LINES = {  # a run through the overlap handover of the two-section line
    "one section": (RUN.replace("duration_s = 0.3", "duration_s = 0.6")
                    .replace("steps_per_launch = 100", "steps_per_launch = 20"), None),
    "two sections": (RUN.replace(LINE, 'line = "two.toml"\n')
                     .replace("duration_s = 0.3", "duration_s = 1.2")
                     .replace("speed_km_h = 160.0", "speed_km_h = 200.0")
                     .replace("start_position_m = 30.0", "start_position_m = 180.0")
                     .replace("= 30.0\nstretch_end_m = 40.0", "= 190.0\nstretch_end_m = 240.0")
                     .replace("steps_per_launch = 100", "steps_per_launch = 40"), TWO_SECTIONS),
}


@pytest.fixture(scope="module", params=sorted(LINES))
def uninterrupted(request, taichi, tmp_path_factory):
    d = tmp_path_factory.mktemp(request.param.replace(" ", "_"))
    run, line = LINES[request.param]
    (d / "run.toml").write_text(run)
    if line:
        (d / "two.toml").write_text(line)
    simulate(load_case(d / "run.toml"), output=d / "full.h5")
    with h5py.File(d / "full.h5") as f:
        n_steps = len(f["pantographs/step_time"]) - 1
    return d, n_steps


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL],
                         ids=["SIGTERM", "SIGINT", "kill -9"])
def test_signal_at_a_random_step_then_resume_is_bit_for_bit(uninterrupted, tmp_path, signum):
    d, n_steps = uninterrupted
    out = tmp_path / "part.h5"
    at = random.Random().randrange(1, n_steps // 2)  # a chunk start before half the run
    proc = subprocess.Popen([sys.executable, "-c", SLOW_CLI, "run", str(d / "run.toml"), "-o",
                             str(out), "-q"], stderr=subprocess.PIPE, text=True)
    err = []
    try:
        for line in proc.stderr:
            err.append(line)
            if line.startswith("step ") and int(line.split()[1]) >= at:
                proc.send_signal(signum)
                break
        err.append(proc.communicate(timeout=120)[1])
    finally:
        if proc.poll() is None:
            proc.kill()
    err = "".join(err)
    assert "Traceback" not in err, err
    with h5py.File(out) as f:
        assert not f.attrs["complete"], f"signal at step {at} came after the end"
        stopped = len(f["pantographs/step_time"]) - 1
        message = f.attrs["message"]
    if signum == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL and message == "running"
    else:
        name = signal.Signals(signum).name
        assert proc.returncode == 128 + signum, err
        assert f"taichi-ocl: interrupted by {name}; {out} holds the run" in _one_message(err)
        assert message == f"interrupted by {name}" and at <= stopped < n_steps
    assert cli.main(["run", "--resume", str(out), "-q"]) == 0
    _same_files(d / "full.h5", out)


# the run's set-up made long (the kernels' compile of a first run takes 5-30 s, in Taichi's
# compiled code, where Python's signal handlers wait for it to return)
SLOW_SETUP_CLI = textwrap.dedent("""
    import sys, time
    from taichi_ocl import cli, driver
    setup = driver.TaichiStepper.__init__
    def slow(self, *args):
        print("setting up", file=sys.stderr, flush=True)
        time.sleep(60)
        setup(self, *args)
    driver.TaichiStepper.__init__ = slow
    sys.exit(cli.main(sys.argv[1:]))
""")


def test_ctrl_c_while_the_kernels_compile_stops_at_once_then_resume_runs_it(taichi, tmp_path,
                                                                           capsys):
    """Ctrl-C during a run's set-up ends the process at once (it waited for the compile, up to
    30 s, found by a newcomer's trial); nothing was stepped: ``plot``, ``export`` and
    ``compare`` say so and how to continue (they wrote empty figures and tables, with three
    warnings each), and ``--resume`` runs the case."""
    import time

    (tmp_path / "run.toml").write_text(RUN)
    out = tmp_path / "part.h5"
    proc = subprocess.Popen([sys.executable, "-c", SLOW_SETUP_CLI, "run",
                             str(tmp_path / "run.toml"), "-o", str(out), "-q"],
                            stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stderr:
            if line.startswith("setting up"):
                proc.send_signal(signal.SIGINT)
                break
        t0 = time.perf_counter()
        proc.wait(timeout=20)
        assert time.perf_counter() - t0 < 10
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGINT  # the shell reports 130
    with h5py.File(out) as f:
        assert not f.attrs["complete"] and "checkpoint" not in f
        # it said 'running' ever after (a newcomer's trial)
        assert f.attrs["message"] == ("stopped while its kernels compiled or loaded, before "
                                      "its first step (nothing computed)")
    capsys.readouterr()
    for argv in (["plot", str(out), "-o", str(tmp_path / "figs")],
                 ["export", str(out), "-o", str(tmp_path / "csv")], ["compare", str(out)]):
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert f"no time step computed yet, nothing to {argv[0]}" in err
        assert f"continue the run with: taichi-ocl run --resume {out}" in err
    assert not (tmp_path / "figs").exists() and not (tmp_path / "csv").exists()
    assert cli.main(["run", "--resume", str(out), "-q"]) == 0
    with h5py.File(out) as f:
        assert f.attrs["complete"]


def test_the_set_up_takes_signals_at_once_only_under_the_command_lines_handlers():
    from taichi_ocl.driver import Interrupted, _prompt_stop, stop_on_signals

    with stop_on_signals() as stop:
        ours = signal.getsignal(signal.SIGINT)
        with _prompt_stop(stop):
            assert signal.getsignal(signal.SIGINT) is signal.SIG_DFL
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
        assert signal.getsignal(signal.SIGINT) is ours
        stop.signum = signal.SIGTERM  # asked before the set-up: no set-up
        with pytest.raises(Interrupted), _prompt_stop(stop):
            pytest.fail("set up after a stop request")
    before = signal.getsignal(signal.SIGINT)
    with _prompt_stop(None):  # Python, notebooks: their handlers stay
        assert signal.getsignal(signal.SIGINT) is before


def test_a_ctrl_c_while_taichi_loads_interrupts_once_it_has_loaded(tmp_path):
    """A SIGINT during ``import taichi`` (here: as its compiled core is looked up) is held until
    the import is done, then raises KeyboardInterrupt (Taichi's core failed to load otherwise:
    'Share object taichi_python import failed', exit 1); without our import it is lost or
    breaks the import, which is why ``_taichi`` exists."""
    script = tmp_path / "early.py"
    script.write_text(textwrap.dedent("""\
        import importlib.abc, signal, sys

        class Hook(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path, target=None):
                if name == "taichi._lib.core.taichi_python":
                    signal.raise_signal(signal.SIGINT)
                    print("signalled", flush=True)
                return None

        sys.meta_path.insert(0, Hook())
        try:
            from taichi_ocl._taichi import ti
        except KeyboardInterrupt:
            print("interrupted after", sys.modules["taichi"].kernel.__name__)
            sys.exit(5)
        print("not interrupted")
        """))
    env = dict(os.environ, ENABLE_TAICHI_HEADER_PRINT="0")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env,
                         cwd=tmp_path)
    assert out.returncode == 5, out.stdout + out.stderr
    assert out.stdout.splitlines() == ["signalled", "interrupted after kernel"], out.stdout
    assert "import failed" not in out.stdout + out.stderr


def test_a_ctrl_c_while_a_taichi_function_is_decorated_is_not_swallowed(monkeypatch):
    """Taichi's ``_inside_class`` (run by every ``@ti.func`` / ``@ti.kernel``) caught
    everything, a KeyboardInterrupt too: a Ctrl-C while our modules load was lost and the run
    went on. Ours lets it through and still answers what Taichi's did."""
    import inspect

    from taichi.lang import kernel_impl

    from taichi_ocl._taichi import _inside_class, interrupts_deferred, ti

    assert kernel_impl._inside_class is _inside_class

    class Holder:
        found = _inside_class(2)  # the frame running 'class Holder:'

    assert Holder.found and not _inside_class(1)  # this function's frame: no class

    def interrupted(_frame):
        raise KeyboardInterrupt

    monkeypatch.setattr(inspect, "getframeinfo", interrupted)
    with pytest.raises(KeyboardInterrupt):
        ti.func(lambda: None)
    with pytest.raises(KeyboardInterrupt):  # a deferred SIGINT acts at the block's end
        with interrupts_deferred():
            signal.raise_signal(signal.SIGINT)
            noted = True
    assert noted


def test_verbose_after_the_command(tmp_path, capsys, monkeypatch):
    """``-v`` is taken before the command and after it (``taichi-ocl run -v``), and turns on
    the debug log without the libraries' own chatter."""
    import logging

    monkeypatch.chdir(tmp_path)
    for argv, level in ((["config-doc"], logging.WARNING), (["-v", "config-doc"], logging.DEBUG),
                        (["config-doc", "-v"], logging.DEBUG)):
        asked: list[int] = []
        monkeypatch.setattr(logging, "basicConfig", lambda asked=asked, **kw: asked.append(kw["level"]))
        code, err = _cli(capsys, argv)
        assert code == 0, err
        assert asked == [level], argv
    assert logging.getLogger("h5py").getEffectiveLevel() == logging.INFO


def test_the_command_ends_the_quick_way_and_loses_nothing(tmp_path):
    """``cli._leave``: the exit handlers run (Taichi's compiled kernel is in the offline
    cache), the output and an HDF5 file left open are flushed and the status kept, without the
    interpreter's teardown."""
    script = tmp_path / "leave.py"
    script.write_text(FILL_KERNEL_SCRIPT + 'print("x" * 100_000)  # more than a pipe holds\n'
                      "import h5py\nleft = h5py.File('left.h5', 'w')\nleft['x'] = [1.0, 2.0]\n"
                      "import sys\nfrom taichi_ocl import cli\ncli._leave(int(sys.argv[1]))\n")
    for status in (0, 3):
        cache = tmp_path / f"cache{status}"
        env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(cache), ENABLE_TAICHI_HEADER_PRINT="0")
        out = subprocess.run([sys.executable, str(script), str(status)], capture_output=True,
                             text=True, env=env, cwd=tmp_path)
        assert out.returncode == status and out.stdout == "x" * 100_000 + "\n", out.stderr
        assert list(cache.glob("*.tic")), "the kernel went to the cache"
        with h5py.File(tmp_path / "left.h5") as f:  # an HDF5 file left open: flushed
            assert f["x"][()].tolist() == [1.0, 2.0]
    run = subprocess.run([sys.executable, "-m", "taichi_ocl.cli", "config-doc"], capture_output=True,
                         text=True, cwd=tmp_path)
    from taichi_ocl.config_doc import text

    assert run.returncode == 0 and run.stdout == text() + "\n"


def test_the_command_ignores_ctrl_c_once_its_work_is_done(monkeypatch):
    """``taichi-ocl`` (``cli.console``): after a command returned 0, a Ctrl-C while the process
    ends (Taichi writing its offline cache) no longer turns the exit status into 130; after a
    failed command the handler is left alone."""
    previous = signal.getsignal(signal.SIGINT)
    try:
        for status, handler in ((2, previous), (0, signal.SIG_IGN)):
            monkeypatch.setattr(cli, "main", lambda status=status: status)
            monkeypatch.setattr(cli, "_leave", sys.exit)  # (the real one ends this process)
            with pytest.raises(SystemExit) as exit_:
                cli.console()
            assert exit_.value.code == status
            assert signal.getsignal(signal.SIGINT) == handler
    finally:
        signal.signal(signal.SIGINT, previous)


def test_the_progress_bar_s_clock_starts_with_the_first_step(finished, tmp_path, monkeypatch):
    """The rate and the time left count stepping only, not the kernels' compile or load (a
    newcomer saw "2000/10125 [00:11<00:47]" for a run that ended a second later)."""
    import time

    import taichi_ocl.driver as driver

    bars, built, make = [], TaichiStepper.__init__, driver._progress

    def slow(self, *args):
        built(self, *args)
        time.sleep(2.0)  # a long compile

    def keep(*args, **kwargs):
        bars.append(make(*args, **kwargs, terminal=True))  # (tqdm's: pytest's stderr is none)
        return bars[-1]

    monkeypatch.setattr(TaichiStepper, "__init__", slow)
    monkeypatch.setattr(driver, "_progress", keep)
    simulate(load_case(finished / "run.toml"), output=tmp_path / "o.h5", progress=True)
    assert bars[0].n == bars[0].total and bars[0].format_dict["elapsed"] < 1.5


def test_a_log_gets_lines_not_a_redrawn_bar(finished, tmp_path, monkeypatch, capsys):
    """Standard error no terminal (a batch job's log, a pipe): the first words, a line every
    LINE_EVERY_S of stepping with the steps done and the time left, no carriage return (tqdm
    wrote every redraw into the log); the last line tells where a stopped run ended."""
    import io

    import taichi_ocl.driver as driver
    from taichi_ocl.driver import STARTING, LineProgress

    now = [0.0]
    out = io.StringIO()
    bar = LineProgress(1000, STARTING, stream=out, clock=lambda: now[0])
    now[0] = 30.0  # the kernels compile: not counted in the rates
    bar.restart_clock()
    bar.set_description("simulating")
    for _ in range(6):  # 100 steps every 4 s: a line once 10 s have passed since the last
        now[0] += 4.0
        bar.update(100)
    bar.close()  # stopped: where
    bar.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue() and lines[0] == f"{STARTING} ..."
    assert lines[1:] == ["simulating ...",
                         "simulating: 300 of 1000 steps (30 %), 12.0 s, about 28 s left",
                         "simulating: 600 of 1000 steps (60 %), 24.0 s, about 16 s left",
                         "simulating: 600 of 1000 steps (60 %)"]
    short = io.StringIO()  # a short complete run: its summary follows; no last line
    bar = LineProgress(10, STARTING, stream=short)
    bar.update(10)
    bar.close()
    assert short.getvalue() == f"{STARTING} ...\n"

    bars, make = [], driver._progress
    monkeypatch.setattr(driver, "_progress", lambda *a, **k: bars.append(make(*a, **k)) or bars[-1])
    capsys.readouterr()
    simulate(load_case(finished / "run.toml"), output=tmp_path / "o.h5", progress=True)
    assert isinstance(bars[0], LineProgress) and bars[0].n == bars[0].total  # (pytest's stderr)
    # the run and its file first (a log cut short by a kill said which only at its end)
    assert capsys.readouterr().err.splitlines()[:2] == [
        f"faults (to {tmp_path / 'o.h5'}): {STARTING} ...", "simulating ..."]
    assert driver._progress(10, True, terminal=True).__class__.__name__ == "tqdm"


def test_the_reference_backend_s_bar_does_not_speak_of_kernels():
    """The reference backend compiles nothing; its bar said 'compiling or loading kernels
    (a first run compiles: 5-30 s)' (a newcomer's trial)."""
    from taichi_ocl.driver import STARTING, STARTING_REFERENCE, STARTING_STOPPABLE, _progress

    for backend, desc in (("taichi", STARTING), ("reference", STARTING_REFERENCE)):
        bar = _progress(10, True, backend)
        try:
            assert bar.desc == desc
        finally:
            bar.close()
    bar = _progress(10, True, "taichi", prompt_stop=True)  # the command line's: a Ctrl-C then
    try:  # ends the process at once, without a word (a newcomer's trial): said beforehand
        assert bar.desc == STARTING_STOPPABLE and "Ctrl-C ends the run at once" in bar.desc
    finally:
        bar.close()
    assert "kernels" not in STARTING_REFERENCE and _progress(10, False, "reference") is None


def test_a_stop_request_ends_a_reference_chunk_at_the_next_step(tmp_path, monkeypatch):
    """The reference backend's chunks take some 10-20 s; a Ctrl-C waited for the chunk's end
    without a word (a newcomer's trial: 15 s). It now stops at the next step, checkpoints
    there, and the resumed run is the uninterrupted one bit for bit."""
    from taichi_ocl import reference
    from taichi_ocl.driver import Interrupted, StopRequest

    (tmp_path / "run.toml").write_text(RUN.replace("steps_per_launch = 100",
                                                   "steps_per_launch = 1000\nbackend = \"reference\"")
                                       .replace("checkpoint_interval_s = 0.1",
                                                "checkpoint_interval_s = 1.0")
                                       .replace("duration_s = 0.3", "duration_s = 0.2"))
    c = load_case(tmp_path / "run.toml")
    simulate(c, output=tmp_path / "full.h5")
    stop, original = StopRequest(), reference.step

    def step(model, state):
        if state.step == 57:
            stop.signum = signal.SIGINT
        return original(model, state)

    monkeypatch.setattr(reference, "step", step)
    with pytest.raises(Interrupted):
        simulate(c, output=tmp_path / "part.h5", stop=stop)
    monkeypatch.setattr(reference, "step", original)
    with h5py.File(tmp_path / "part.h5") as f:
        assert f["checkpoint"].attrs["step"] == 58 and f.attrs["message"] == "interrupted by SIGINT"
    simulate(None, output=tmp_path / "part.h5", resume=True)
    _same_files(tmp_path / "full.h5", tmp_path / "part.h5")


def test_set_changes_a_key_for_one_run(finished, tmp_path, capsys, caplog):
    """``taichi-ocl run CASE --set KEY=VALUE``: a one-off change without copying the run file
    (a newcomer looked for it); the values read as TOML, else as text; the file records the
    configuration as run; a malformed one, a mistyped key and one with --resume are refused."""
    import json

    out = tmp_path / "set.h5"
    code = cli.main(["run", str(finished / "run.toml"), "-o", str(out), "-q", "--set",
                     "train.speed_km_h=150", "--set", "pantographs[0].static_force_N = 95.5"])
    said = capsys.readouterr().out
    assert code == 0 and ("changed for this run: train.speed_km_h = 150, "
                          "pantographs[0].static_force_N = 95.5") in said
    with h5py.File(out) as f:
        stored = json.loads(f.attrs["configuration"])
    assert stored["run"]["train"]["speed_km_h"] == 150.0
    assert stored["pantographs"][0]["static_force_N"] == 95.5
    assert cli._settings(["analysis.supply=DC3kV", 'run.name="a b"', "x=[1, 2]"]) == {
        "analysis.supply": "DC3kV", "run.name": "a b", "x": [1, 2]}
    assert cli._settings(["a=1", "a=2"]) == {"a": 2}  # the last, and said
    assert "--set a given twice (1, then 2): the last is used" in caplog.text
    for argv, text in ((["--set", "speed"], "--set 'speed': expected KEY=VALUE"),
                       (["--set", "train.sped_km_h=3"], "unknown key 'train.sped_km_h' (did you "
                        "mean 'train.speed_km_h'?)")):
        code, err = _cli(capsys, ["run", str(finished / "run.toml"), "-q", *argv])
        assert code == 2 and text in err, err
    code, err = _cli(capsys, ["run", "--resume", str(out), "--set", "train.speed_km_h=1"])
    assert code == 2 and "expected no run file, no -o and no --set (got --set " in err


def test_set_names_the_default_output_after_the_changes(monkeypatch, tmp_path):
    """Without -o a run with --set is written to a file named after the changes, as a sweep
    names its scenarios (a run at 200 km/h of en50318_250.toml went to en50318_250.h5, and the
    next change was refused as that file: a user's trial); without --set, the run file's stem."""
    from taichi_ocl import output

    assert cli._changed_stem("en50318_250", {}) == "en50318_250"
    assert cli._changed_stem("en50318_250", {"train.speed_km_h": 200,
                                             "pantographs[0].static_force_N": 90.5}) \
        == "en50318_250_speed_km_h=200_pantographs0.static_force_N=90.5"
    # each pantograph and train by its index, a number to 12 digits (they made one name: a
    # verifying trial)
    assert cli._changed_stem("two", {"trains[1].pantographs[0].offset_m": 12.5,
                                     "pantographs[1].static_force_N": 120.0002}) \
        == "two_trains1.pantographs0.offset_m=12.5_pantographs1.static_force_N=120.0002"
    # a line's key with its table, and a rerun's new value in place of the old one
    # ('mass_kg=0.25' said not whose, '..._seed=11_seed=99': a researcher's trial)
    assert cli._changed_stem("en50318_250", {"line.droppers.mass_kg": 0.25}) \
        == "en50318_250_droppers.mass_kg=0.25"
    assert cli._changed_stem("mc_rms_m=0.002_seed=11", {"irregularity.seed": 99}) \
        == "mc_rms_m=0.002_seed=99"
    # a file by its stem, and a file typed on the command line found in the current folder
    # (its path made the name; it was looked for beside the run file: a pantograph maker's)
    assert cli._changed_stem("x", {"train.pantographs[0].model": "/a/b/mypanto.toml"}) \
        == "x_pantographs0.model=mypanto"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.toml").write_text("")
    assert cli._settings(["train.pantographs[0].model=mine.toml"]) == {
        "train.pantographs[0].model": str((tmp_path / "mine.toml").resolve())}
    assert cli._settings(["train.pantographs[0].model=dsa380.toml"]) == {
        "train.pantographs[0].model": "dsa380.toml"}  # (not here: a bundled name, as before)
    seen = {}

    def check(path, inputs, overwrite, stem):
        seen["path"], seen["stem"] = str(path), stem
        raise InputError("stop here")

    monkeypatch.setattr(output, "check_output", check)
    assert cli.main(["run", "-q", "--set", "train.speed_km_h=200"]) == 2
    assert seen == {"path": "en50318_250_speed_km_h=200.h5", "stem": "en50318_250_speed_km_h=200"}


def test_a_script_s_run_with_a_file_stops_itself_on_ctrl_c(monkeypatch, tmp_path):
    """A script's KeyboardInterrupt lost the steps since the last checkpoint (12 001 written,
    checkpointed at 10 000), which the command line keeps: ``simulate`` with an output, in the
    main thread with Python's own Ctrl-C, stops at a chunk's end and checkpoints there, as
    ``stop_on_signals`` does; Python's handler is back afterwards; without a file, or with a
    handler of the script's own, nothing changes (a researcher's trial)."""
    import taichi_ocl as ocl
    from taichi_ocl import driver

    seen = []

    def fake(case, **kw):
        seen.append((kw["stop"], signal.getsignal(signal.SIGINT)))
        raise ocl.Interrupted(signal.SIGINT)

    monkeypatch.setattr(driver, "_simulate", fake)
    with pytest.raises(ocl.Interrupted) as info:
        ocl.simulate("x.toml", output=tmp_path / "a.h5")
    out = tmp_path / "a.h5"  # (how to go on: unsaid, a researcher's trial)
    assert str(info.value) == (f"interrupted by SIGINT; {out} keeps what was computed: "
                               f"simulate(None, output={str(out)!r}, resume=True) continues it")
    assert str(ocl.Interrupted(signal.SIGINT)) == "interrupted by SIGINT"  # (without a file)
    stop, handler = seen[-1]
    assert isinstance(stop, driver.StopRequest) and handler is not signal.default_int_handler
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    for kwargs in ({}, {"output": tmp_path / "a.h5", "stop": driver.StopRequest()}):
        with pytest.raises(ocl.Interrupted):
            ocl.simulate("x.toml", **kwargs)
        assert seen[-1][1] is signal.default_int_handler
    assert seen[-1][0] is not None and seen[-2][0] is None


def test_a_script_s_batch_with_files_stops_itself_on_ctrl_c(monkeypatch, tmp_path):
    """simulate_batch with outputs, as simulate: its lanes get a stop request on Ctrl-C (an
    audit found its Ctrl-C still a plain KeyboardInterrupt)."""
    import taichi_ocl as ocl
    from taichi_ocl import driver

    seen = []

    def fake_run(stepper, lanes, bar, timing, stop):
        seen.append((stop, signal.getsignal(signal.SIGINT)))
        raise ocl.Interrupted(signal.SIGINT)

    monkeypatch.setattr(driver, "TaichiStepper", lambda *a, **k: None)
    monkeypatch.setattr(driver, "_run", fake_run)
    with pytest.raises(ocl.Interrupted):
        ocl.simulate_batch(["en50318_250.toml"], outputs=[tmp_path / "a.h5"])
    stop, handler = seen[-1]
    assert isinstance(stop, driver.StopRequest) and not stop.prompt
    assert handler is not signal.default_int_handler
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with pytest.raises(ocl.Interrupted):
        ocl.simulate_batch(["en50318_250.toml"])
    assert seen[-1][0] is None
