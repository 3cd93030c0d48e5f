"""Runs that never lose work: interrupted runs leave valid files; resume is bit for bit."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

from taichi_ocl import cli, with_values
from taichi_ocl.driver import TaichiStepper, simulate
from taichi_ocl.output import InputError, read

from .cases import DSA380, case, honam_line, sectioned_line

RUN = {"name": "resume test", "duration_s": 0.6,
       "train": {"speed_km_h": 160.0, "start_position_m": 30.0},
       "solver": {"steps_per_launch": 100},
       "output": {"points": [{"wire": "contact", "x_m": 50.0}], "droppers": [9, 10],
                  "strain_points_m": [50.0], "checkpoint_interval_s": 0.1}}


def _interrupt_after(monkeypatch, n_calls):
    original = TaichiStepper.advance_lanes
    calls = {"n": 0}

    def flaky(self, n):
        calls["n"] += 1
        if calls["n"] > n_calls:
            raise KeyboardInterrupt
        return original(self, n)

    monkeypatch.setattr(TaichiStepper, "advance_lanes", flaky)
    return original


def _same_files(a, b):
    da, db = read(a), read(b)
    keys = [k for k in da if k not in ("attrs", "group_attrs")]
    assert keys and set(keys) == {k for k in db if k not in ("attrs", "group_attrs")}
    for k in keys:
        assert np.array_equal(da[k], db[k]), k


def _full_and_interrupted(tmp_path, monkeypatch, n_chunks, c=None):
    """An uninterrupted run (full.h5) and one stopped by Ctrl-C after n_chunks (part.h5)."""
    c = case(RUN, honam_line(3), [DSA380]) if c is None else c
    simulate(c, output=tmp_path / "full.h5")
    original = _interrupt_after(monkeypatch, n_chunks)
    with pytest.raises(KeyboardInterrupt) as stopped:
        simulate(c, output=tmp_path / "part.h5")
    monkeypatch.setattr(TaichiStepper, "advance_lanes", original)
    if sys.version_info >= (3, 11):  # what the command line says, in Python too
        part = tmp_path / "part.h5"
        assert stopped.value.__notes__ == [
            f"taichi-ocl: the run so far is kept in {part}; continue it with "
            f"simulate(None, output={str(part)!r}, resume=True)"]


def test_interrupted_run_resumes_bit_for_bit(taichi, tmp_path, monkeypatch):
    _full_and_interrupted(tmp_path, monkeypatch, 3)
    with h5py.File(tmp_path / "part.h5") as f:
        assert not f.attrs["complete"] and f.attrs["message"] == "interrupted by SIGINT"
        assert f["checkpoint"].attrs["step"] == 300
        assert len(f["pantographs/step_contact_force"]) == 301
        first_part = f.attrs["wall_time_s"]
        assert first_part > 0.0 and "wall_time_last_s" not in f.attrs
    from taichi_ocl.model import build_model
    from taichi_ocl.output import Writer
    stored = Writer.stored_case(tmp_path / "part.h5")[0]
    reopened = Writer.reopen(tmp_path / "part.h5", build_model(stored))[0]  # (a kill -9 now)
    assert reopened.f.attrs["message"] == "running (resumed at step 300)"
    reopened.f.close()
    r = simulate(None, output=tmp_path / "part.h5", resume=True)
    assert r.complete and len(r.step_contact_force) == 601
    with h5py.File(tmp_path / "part.h5") as f:
        assert f.attrs["complete"]
        # the wall time of every part (it read the last part's alone: a newcomer's trial)
        assert f.attrs["wall_time_s"] == pytest.approx(first_part + f.attrs["wall_time_last_s"])
        # and how its launches were stepped: every part's (the last part's alone before)
        assert f.attrs["steps_one_thread"] + f.attrs["steps_two_threads"] == 600
        # every resumption, in order (a finished file bore no trace of one: a trial)
        assert list(f.attrs["resumed_at_steps"]) == [300, 300]  # (the reopen, then the resume)
        names = []  # every dataset labelled, the resumed part's and its checkpoint's too
        f.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        assert "checkpoint/v" in names and all("unit" in f[n].attrs for n in names)
        assert f["checkpoint/v"].attrs["unit"] == "m, rad (per DOF)"
        assert f["pantographs/step_contact_force_filtered"].attrs["unit"] == "N"
    _same_files(tmp_path / "full.h5", tmp_path / "part.h5")


def test_the_statistics_of_a_stopped_run_say_how_much_of_the_stretch_they_cover(
        taichi, tmp_path, monkeypatch):
    """A run stopped on the analysed stretch gives statistics of the part it computed: they
    say where that part ends and what share of the stretch it is (they carried no mark of it:
    only the file's ``complete`` told), in the file, the CSV export and the compare table."""
    from taichi_ocl.compare import statistics_table
    from taichi_ocl.export import export_csv
    from taichi_ocl.result_file import read_results

    c = case({**RUN, "analysis": {"stretch_start_m": 35.0, "stretch_end_m": 55.0}},
             honam_line(3), [DSA380])
    _full_and_interrupted(tmp_path, monkeypatch, 3, c)
    full, part = read_results(tmp_path / "full.h5"), read_results(tmp_path / "part.h5")
    whole, some = full.statistics()[0], part.statistics()[0]
    assert (whole.covered_from_m, whole.covered_to_m, whole.covered_percent) == (35.0, 55.0, 100.0)
    x_end = 30.0 + 160.0 / 3.6 * 0.3  # step 300 of 1 ms at 160 km/h from 30 m
    assert some.covered_from_m == 35.0 and some.covered_to_m == pytest.approx(x_end, abs=1e-9)
    assert some.covered_percent == pytest.approx(100.0 * (x_end - 35.0) / 20.0)
    with h5py.File(tmp_path / "full.h5") as f:  # (a stopped run's file keeps none)
        assert f["pantographs/statistics/0"].attrs["covered_percent"] == 100.0
    header, rows = statistics_table([tmp_path / "full.h5", tmp_path / "part.h5"], [full, part])
    covered = [r for r in rows if r[0] == "stretch covered"]
    assert covered == [["stretch covered", "%", "100.0", f"{some.covered_percent:.1f}"]]
    export_csv(tmp_path / "part.h5", tmp_path / "csv")
    text = (tmp_path / "csv" / "part_statistics.csv").read_text().splitlines()
    assert "covered_percent" in text[0].split(",") and "False" in text[1]
    _, rows = statistics_table([tmp_path / "full.h5"], [full])
    assert not [r for r in rows if r[0] == "stretch covered"]  # (whole: no row of 100s)


def test_a_case_given_to_a_resume_must_be_the_file_s_own(taichi, tmp_path, monkeypatch):
    """``resume=True`` continues the configuration the file records: another case given with
    it was ignored without a word (a newcomer's trial: 150 km/h asked, 250 km/h run)."""
    c = case({**RUN, "duration_s": 0.3}, honam_line(3), [DSA380])
    _full_and_interrupted(tmp_path, monkeypatch, 1, c)
    faster = with_values(c, {"train.speed_km_h": 170.0})
    with pytest.raises(InputError, match=r"part.h5: resume=True continues the configuration the "
                       r"file records, and the case given differs \(run.train.speed_km_h: 170.0 "
                       r"given, 160.0 in the file\); expected None as the case"):
        simulate(faster, output=tmp_path / "part.h5", resume=True)
    r = simulate(c, output=tmp_path / "part.h5", resume=True)  # its own: continued
    assert r.complete
    _same_files(tmp_path / "full.h5", tmp_path / "part.h5")


def test_a_resume_on_the_other_backend_is_recorded(taichi, tmp_path, monkeypatch, caplog):
    """``--resume --backend reference`` (past an overflow of the fast solver's active set,
    say) steps the rest on scipy: the file says which backend stepped which steps (it said
    'taichi' throughout, a newcomer's trial), and the results agree with the fast run's."""
    short = {**RUN, "duration_s": 0.35}
    _full_and_interrupted(tmp_path, monkeypatch, 2, case(short, honam_line(3), [DSA380]))
    r = simulate(None, output=tmp_path / "part.h5", resume=True, backend="reference")
    assert r.complete and "stepped so far with the taichi backend; the rest with the reference" \
        in caplog.text
    with h5py.File(tmp_path / "part.h5") as f, h5py.File(tmp_path / "full.h5") as g:
        assert f.attrs["backend"] == "reference" and "backend_history" not in g.attrs
        assert f.attrs["backend_history"] == "taichi to step 200; reference from step 200"
        a, b = f["pantographs/step_contact_force"][()], g["pantographs/step_contact_force"][()]
        assert np.array_equal(a[:201], b[:201]) and np.allclose(a, b, rtol=0, atol=1e-7)


@pytest.mark.parametrize("stitched", [False, pytest.param(True, marks=pytest.mark.slow)],
                         ids=["plain", "a stitch wire in the first section"])
def test_sectioned_run_resumes_bit_for_bit(taichi, tmp_path, monkeypatch, stitched):
    """Stopped while an entering section is stepped up to its front (and the section beside it
    is cut lower): the checkpoint carries the scheduling, so the resumed run steps the same
    rows and gives the uninterrupted results bit for bit; also with the stitch wire's DOFs
    after every station's and the band in another order (``Model.band_order``)."""
    run = {"duration_s": 3.4, "train": {"speed_km_h": 200.0, "start_position_m": 120.0},
           "solver": {"steps_per_launch": 100, "freeze_out_of_service": True},
           "output": {"checkpoint_interval_s": 0.1}}
    line = sectioned_line(3, 6, 3, rise=0.15)
    if stitched:
        sec = dict(line["sections"][0], repeat=1)
        line["sections"] = [dict(sec, stitch_wire={
            "length_m": 12.0, "tension_N": 2000.0, "linear_density_kg_m": 0.3,
            "bending_stiffness_N_m2": 5.0}), dict(sec, repeat=2)]
    c = case(run, line, [DSA380])
    _full_and_interrupted(tmp_path, monkeypatch, 12, c)
    with h5py.File(tmp_path / "part.h5") as f:
        sch = f["checkpoint/schedule"]
        assert list(sch["active"][()]) == [1, 1, 0] and sch["front"][1] > 0  # mid-entry
    r = simulate(None, output=tmp_path / "part.h5", resume=True)
    assert r.complete and 0 in r.extras["frozen_sections"]
    _same_files(tmp_path / "full.h5", tmp_path / "part.h5")
    with h5py.File(tmp_path / "full.h5") as f, h5py.File(tmp_path / "part.h5") as g:
        for key in ("section_steps", "row_steps"):
            assert f["sections"].attrs[key] == g["sections"].attrs[key]


def test_cli_resume(taichi, tmp_path, monkeypatch):
    _full_and_interrupted(tmp_path, monkeypatch, 2)
    assert cli.main(["run", "--resume", str(tmp_path / "part.h5"), "-q"]) == 0
    _same_files(tmp_path / "full.h5", tmp_path / "part.h5")


def test_resume_of_a_complete_run_is_refused(taichi, tmp_path):
    run = dict(RUN, output=dict(RUN["output"], checkpoint_interval_s=0.0))
    simulate(case(run, honam_line(3), [DSA380]), output=tmp_path / "a.h5")
    with pytest.raises(InputError, match="the run is already complete; nothing to resume"):
        simulate(None, output=tmp_path / "a.h5", resume=True)


@pytest.mark.slow
def test_killed_run_leaves_a_valid_file(tmp_path):
    out = tmp_path / "killed.h5"
    script = textwrap.dedent(f"""
        from taichi_ocl.driver import simulate
        from tests.cases import DSA380, case, honam_line
        # (600 s: long enough to be killed mid-run on a fast host; 60 s had ended, its file
        # complete, by the time the kill came)
        run = {{"duration_s": 600.0, "train": {{"speed_km_h": 0.0, "start_position_m": 60.0}},
               "solver": {{"steps_per_launch": 200}}}}
        simulate(case(run, honam_line(3), [DSA380]), output={str(out)!r})
    """)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=root)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None and (
                not out.exists() or out.stat().st_size < 200_000):
            time.sleep(0.5)
        time.sleep(1.0)
        assert proc.poll() is None, "the run ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    with h5py.File(out, "r") as f:
        assert not f.attrs["complete"]
        n = len(f["time"])
        assert n > 10
        assert np.all(np.isfinite(f["pantographs/contact_force"][()]))
        assert len(f["pantographs/step_contact_force"]) >= (n - 1)
