"""taichi-ocl measured: a measured contact force filtered and analysed as a run's (EN 50317).

Closed forms (a constant plus a sine below the cut-off; a sine above it is filtered out), the
measured path equal to the simulation path on a run's own force, the command line's PNG and
CSV, the synthetic example and its generator, and every bad input: one message, exit status 2,
nothing written.
"""

import csv
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from taichi_ocl import cli
from taichi_ocl.driver import simulate
from taichi_ocl.measured import MIN_SAMPLES, compare_measured, read_measured, uniform
from taichi_ocl.result_file import read_results

from .cases import DSA380, case, honam_line

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "tests" / "data" / "measured_synthetic.csv"
TOOL = ROOT / "tools" / "gen_measured_synthetic.py"
RUN = {"name": "measured test", "duration_s": 0.3,
       "train": {"speed_km_h": 160.0, "start_position_m": 30.0},
       "analysis": {"stretch_start_m": 33.0, "stretch_end_m": 41.0}}
SPEED = 180.0  # km/h: 50 m/s, so 0.25 m is 200 Hz
FIELDS = ("mean_N", "std_N", "mean_plus_3std_N", "mean_minus_3std_N", "max_N", "min_N",
          "contact_loss_percent", "target_mean_N", "samples")


def write_series(path: Path, x, force, comments=("speed_km_h = 180",), **columns) -> Path:
    names = ["position_m", "contact_force_N", *columns]
    lines = [f"# {c}" for c in comments] + [",".join(names)]
    data = np.column_stack([x, force, *columns.values()])
    lines += [",".join(repr(float(v)) for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")
    return path


def sines(x, low=20.0, high=0.0):
    """100 N, a 2 Hz sine of ``low`` N and a 60 Hz sine of ``high`` N at 50 m/s."""
    t = x / (SPEED / 3.6)
    return 100.0 + low * np.sin(2 * np.pi * 2.0 * t) + high * np.sin(2 * np.pi * 60.0 * t)


def test_closed_form_statistics_and_the_cutoff(tmp_path):
    x = np.arange(0.0, 1000.0 + 1e-9, 0.25)
    # 200-800 m: 24 wavelengths of the 25 m (2 Hz) sine, which starts there at 0
    low = compare_measured(write_series(tmp_path / "low.csv", x, sines(x)), stretch=(200, 800),
                           write=False)
    s = low.measured
    assert s.mean_N == pytest.approx(100.0, abs=1e-3)
    assert s.std_N == pytest.approx(20.0 / np.sqrt(2.0), rel=1e-3)
    assert s.max_N == pytest.approx(120.0, abs=1e-2) and s.min_N == pytest.approx(80.0, abs=1e-2)
    assert s.contact_loss_percent == 0.0 and s.samples == 2401
    assert s.target_mean_N == pytest.approx(0.00097 * SPEED**2 + 70.0)
    assert low.sampling_Hz == pytest.approx(200.0) and low.cutoff_Hz == 20.0
    assert low.speed_source == "the '# speed_km_h' comment"
    # a 60 Hz sine of 15 N is removed by the 0-20 Hz filter (4th order, twice: 3^-8)
    both = compare_measured(write_series(tmp_path / "both.csv", x, sines(x, high=15.0)),
                            stretch=(200, 800), write=False).measured
    for key in ("mean_N", "std_N", "max_N", "min_N"):
        assert getattr(both, key) == pytest.approx(getattr(s, key), abs=0.01), key
    # unfiltered, the 60 Hz sine would add 15/sqrt(2) N in quadrature
    assert np.hypot(s.std_N, 15.0 / np.sqrt(2)) - both.std_N > 3.0
    # a lower cut-off takes the 2 Hz sine out too
    flat = compare_measured(tmp_path / "both.csv", stretch=(200, 800), cutoff=0.5, write=False)
    assert flat.measured.std_N < 0.5


def test_unsorted_and_unevenly_spaced_rows_are_sorted_and_resampled(tmp_path):
    rng = np.random.default_rng(1)
    x = np.arange(0.0, 1000.0 + 1e-9, 0.25) + rng.uniform(-0.05, 0.05, 4001)
    order = rng.permutation(len(x))
    path = write_series(tmp_path / "uneven.csv", x[order], sines(x)[order],
                        uplift_mm=np.full(len(x), 40.0)[order])
    series = read_measured(path)
    assert series.reordered and np.all(np.diff(series.position_m) > 0)
    grid = uniform(series)
    assert grid.resampled and np.allclose(np.diff(grid.position_m), grid.spacing_m)
    result = compare_measured(path, stretch=(200, 800), write=False)
    assert result.measured.mean_N == pytest.approx(100.0, abs=0.01)
    assert result.measured.std_N == pytest.approx(20.0 / np.sqrt(2.0), rel=1e-3)
    assert result.max_uplift_mm == (pytest.approx(40.0), None)
    text = result.report()
    assert "rows sorted by position" in text and "resampled linearly onto a uniform grid" in text
    # a gap is bridged by a straight line, and said so
    keep = (x < 500.0) | (x > 502.0)
    write_series(tmp_path / "gap.csv", x[keep], sines(x)[keep])
    (warning,) = compare_measured(tmp_path / "gap.csv", stretch=(200, 400), write=False).warnings
    assert warning.startswith(f"{tmp_path / 'gap.csv'}, lines 2003 and 2004: a gap of 2.3")
    assert warning.endswith("9 times the spacing; the resampled series is a straight line there")


def test_the_speed_comes_from_the_option_then_the_file(tmp_path, caplog):
    x = np.arange(0.0, 100.0 + 1e-9, 0.25)
    t = x / (SPEED / 3.6)
    column = compare_measured(write_series(tmp_path / "a.csv", x, sines(x), comments=(),
                                           speed_km_h=np.full(len(x), SPEED), gps=x), write=False)
    assert column.speed_km_h == SPEED and column.speed_source == "the mean of the speed_km_h column"
    assert "column(s) 'gps' not used" in caplog.text
    timed = compare_measured(write_series(tmp_path / "b.csv", x, sines(x), comments=(), time_s=t),
                             write=False)
    assert timed.speed_km_h == pytest.approx(SPEED) and timed.speed_source == "the time_s column"
    caplog.clear()
    given = compare_measured(tmp_path / "b.csv", speed=200.0, write=False)
    assert given.speed_km_h == 200.0 and given.speed_source == "--speed"
    assert "the time_s column gives 180 km/h, --speed 200 km/h" in caplog.text
    assert given.sampling_Hz == pytest.approx(200.0 / 3.6 / 0.25)


@pytest.fixture(scope="module")
def run_file(taichi, tmp_path_factory):
    """A short run (3 Honam spans, DSA380, 160 km/h, 0.3 s) and its result file."""
    path = tmp_path_factory.mktemp("measured") / "run.h5"
    return simulate(case(RUN, honam_line(3), [DSA380]), output=path), path


def same(a, b) -> bool:
    """Equal statistics, NaN equal to NaN."""
    return all(np.array_equal(x, y, equal_nan=True)
               for x, y in zip(a.as_dict().values(), b.as_dict().values(), strict=True))


def own_force(results, path: Path) -> Path:
    """The run's every-step contact force written as a 'measured' series."""
    m = results.model
    x = m.pantograph_positions(results.step_time)[:, 0]
    return write_series(path, x, results.step_contact_force[:, 0], comments=(
        "the run's own contact force", f"speed_km_h = {float(m.panto_speed[0]) * 3.6!r}"))


def test_a_runs_own_force_gives_the_runs_statistics(run_file, tmp_path):
    results, h5 = run_file
    meas = own_force(results, tmp_path / "own.csv")
    out = compare_measured(meas, against=h5, out_dir=tmp_path / "out")
    stored = read_results(h5).statistics()[0]
    # the stretch clipped to the travel changes nothing (no support in it: NaN uplift)
    assert same(out.simulated, stored) and np.isnan(stored.max_uplift_at_supports_mm)
    assert out.stretch == (33.0, 41.0) and out.cutoff_Hz == 20.0
    assert out.sampling_Hz == pytest.approx(1.0 / results.model.hht.dt, rel=1e-12)
    for key in FIELDS:
        assert getattr(out.measured, key) == pytest.approx(getattr(stored, key), rel=1e-9,
                                                           abs=1e-9), key
    assert [p.name for p in out.paths] == ["own_measured.csv", "own_measured.png"]
    with open(out.paths[0]) as fh:
        rows = {r[0]: r for r in csv.reader(fh)}
    assert rows["quantity"] == ["quantity", "unit", "measured", "simulated",
                                "measured - simulated"]
    assert float(rows["mean"][2]) == pytest.approx(stored.mean_N, abs=1e-4)
    assert float(rows["mean"][4]) == pytest.approx(0.0, abs=1e-4)


def test_a_stretch_beyond_the_run_is_said_to_be_cut_to_it(run_file, tmp_path):
    """--stretch 100 700 against a run ending at 540 m was cut to 540 without a word, and
    the edge warning read 'the series reaches 0 m beyond the stretch' (a researcher's
    trial)."""
    results, h5 = run_file
    meas = own_force(results, tmp_path / "own.csv")
    travel = results.model.pantograph_positions(results.step_time)[[0, -1], 0]
    out = compare_measured(meas, against=h5, stretch=(33.0, 100.0), write=False)
    assert out.stretch == (33.0, float(travel[1]))
    assert f"--stretch 33 100: pantograph 0 of {h5} runs {travel[0]:g}-{travel[1]:g} m, so " \
        f"both statistics are over 33-{travel[1]:g} m" in out.warnings
    assert any(f"the series ends where the stretch 33-{travel[1]:g} m does; the filter's edges"
               in w for w in out.warnings)


def test_a_stretch_in_km_is_refused_saying_so(run_file, tmp_path):
    """--stretch 0.24 0.36 (km) was offered a --shift onto the run's chainage (a researcher's
    trial)."""
    from taichi_ocl.config import InputError

    results, h5 = run_file
    meas = own_force(results, tmp_path / "own.csv")
    with pytest.raises(InputError, match=r"^--stretch 0.24 0.36: 0.12 m, too short for "
                                         r"contact-force statistics: is it in km\? --stretch is "
                                         r"in m \(--stretch 240 360\)$"):
        compare_measured(meas, against=h5, stretch=(0.24, 0.36), write=False)


def test_cli_writes_the_png_and_the_csv(run_file, tmp_path, capsys):
    results, h5 = run_file
    meas = own_force(results, tmp_path / "own.csv")
    assert cli.main(["measured", str(meas), "--against", str(h5), "-o", str(tmp_path / "a")]) == 0
    text = capsys.readouterr().out
    assert "measured - simulated" in text and "written:" in text
    assert (tmp_path / "a" / "own_measured.png").stat().st_size > 30_000
    assert (tmp_path / "a" / "own_measured.csv").is_file()
    # the shipped example, alone: its own statistics and plot, resampled (jittered positions)
    assert cli.main(["measured", str(SHIPPED), "-o", str(tmp_path / "b")]) == 0
    text = capsys.readouterr().out
    assert "resampled linearly" in text and "simulated" not in text
    assert (tmp_path / "b" / "measured_synthetic_measured.png").stat().st_size > 30_000
    with open(tmp_path / "b" / "measured_synthetic_measured.csv") as fh:
        table = list(csv.reader(fh))
    assert table[0] == ["quantity", "unit", "measured"]
    mean = float(next(r for r in table if r[0] == "mean")[2])
    assert 110.0 < mean < 140.0  # EN 50318's 118 N plus the file's 8 N offset, roughly


def test_the_shipped_example_says_it_is_synthetic():
    head = SHIPPED.read_text().splitlines()[:12]
    assert head[0].startswith("# SYNTHETIC DATA: not a measurement")
    assert "# offset_N = 8" in head and "# seed = 50317" in head
    series = read_measured(SHIPPED)
    assert 300 <= len(series.position_m) <= 500 and series.uplift_m is not None


def _tool():
    spec = importlib.util.spec_from_file_location("gen_measured_synthetic", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_generator_is_deterministic_and_its_offset_is_recovered(run_file, tmp_path):
    results, h5 = run_file
    args = ["--from", str(h5), "--start", "31", "--end", "42", "--spacing", "0.05", "--jitter", "0.01",
            "--offset", "8", "--noise", "2", "--seed", "7"]
    tool = _tool()
    assert tool.main([*args, "-o", str(tmp_path / "a.csv")]) == 0
    assert tool.main([*args, "-o", str(tmp_path / "b.csv")]) == 0
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    out = compare_measured(tmp_path / "a.csv", against=h5, write=False)
    assert out.speed_km_h == pytest.approx(160.0)
    assert out.measured.mean_N - out.simulated.mean_N == pytest.approx(8.0, abs=0.5)
    assert out.measured.std_N == pytest.approx(out.simulated.std_N, abs=1.0)
    measured_uplift, simulated_uplift = out.max_uplift_mm  # the contact point's, 0.5 mm noise
    assert measured_uplift == pytest.approx(simulated_uplift, abs=2.0)
    # without a speed in the file, the run's
    text = (tmp_path / "a.csv").read_text().replace("# speed_km_h", "# was_speed_km_h")
    lines = [ln.rsplit(",", 3)[0] + "," + ",".join(ln.rsplit(",", 3)[2:])
             if not ln.startswith("#") else ln for ln in text.splitlines()]  # no time_s
    (tmp_path / "c.csv").write_text("\n".join(lines) + "\n")
    out = compare_measured(tmp_path / "c.csv", against=h5, write=False)
    assert out.speed_source == "the run's speed" and out.speed_km_h == pytest.approx(160.0)


# ---- bad input: one message, exit status 2, nothing written ----------------------------------

GOOD = ["# speed_km_h = 180", "position_m,contact_force_N"] + [
    f"{0.25 * i:g},{100.0 + i % 7:g}" for i in range(40)]


def _with(lines, at: int, text: str) -> list[str]:
    """GOOD with line ``at`` (1-based) replaced."""
    out = list(lines)
    out[at - 1] = text
    return out


BAD = {
    "missing column": (["# speed_km_h = 180", "position_m,load_N", *GOOD[2:]],
                       [], ["bad.csv, line 2", "no column 'contact_force_N'", "'load_N'"]),
    "non-numeric cell": (_with(GOOD, 7, "1.25,abc"), [],
                         ["bad.csv, line 7, column contact_force_N", "'abc' is not a number"]),
    "unnamed units": (["# speed_km_h = 180", "Distance,Force", *GOOD[2:]], [],
                      ["bad.csv, line 2", "no column 'position_m', 'contact_force_N'",
                       "named with its unit: 'Position [m]' or [km], 'Force [N]'"]),
    "a unit not known": (["# speed_km_h = 180", "Position [ft],Force [N]", *GOOD[2:]], [],
                         ["no column 'position_m'", "the unit of 'Position [ft]' is not known "
                          "for position_m (known: m, km, mm)"]),
    "thousands separators": (["# speed_km_h = 180", "position_m;contact_force_N"] + [
        f"{0.25 * i:g};{100 + i % 7},5".replace(".", ",") for i in range(39)] + ["1.000;100,5"],
        [], ["bad.csv, line 42, column position_m: '1.000' has a '.' in a file of decimal "
             "commas; expected no thousands separator"]),
    "two pantographs' columns": (["# speed_km_h = 180", "p0 position [m],p0 contact force [N],"
                                  "p1 position [m],p1 contact force [N]", *GOOD[2:]], [],
                                 ["bad.csv, line 2: columns of pantographs p0, p1; expected one "
                                  "pantograph's series"]),
    "infinity": (_with(GOOD, 9, "1.75,inf"), [], ["line 9, column contact_force_N", "'inf'"]),
    "too few samples": (GOOD[:12], [], ["bad.csv: 10 samples", f"at least {MIN_SAMPLES}"]),
    "duplicate position": (_with(GOOD, 6, "0.5,100"), [],
                           ["bad.csv, lines 5 and 6, column position_m", "0.5 m twice"]),
    "cells per row": (_with(GOOD, 10, "2,100,7"), [], ["bad.csv, line 10: 3 cells", "expected 2"]),
    "no header": (["# speed_km_h = 180"], [], ["bad.csv: no header row", "position_m"]),
    "two uplift columns": (["position_m,contact_force_N,uplift_m,uplift_mm"], [],
                           ["both 'uplift_m' and 'uplift_mm'"]),
    "column twice": (["position_m,contact_force_N,position_m"], [],
                     ["column 'position_m' appears twice"]),
    "speed comment": (_with(GOOD, 1, "# speed_km_h = fast"), [],
                      ["bad.csv, line 1, comment 'speed_km_h'", "'fast'", "km/h"]),
    "no speed": (GOOD[1:], [], ["bad.csv: the speed is not known", "--speed"]),
    "speed option": (GOOD, ["--speed", "-5"], ["--speed -5", "> 0 (km/h)"]),
    "Nyquist": (["position_m,contact_force_N"] + [f"{5 * i},{100 + i % 3}" for i in range(40)],
                ["--speed", "50"], ["every 5 m at 50 km/h is 2.8 Hz", "Nyquist"]),
    "speed in m/s": (["position_m,contact_force_N"] + [f"{0.25 * i},{100 + i % 3}"
                                                        for i in range(80)],
                     ["--speed", "15"], ["every 0.25 m at 15 km/h is 16.7 Hz", "Nyquist",
                                         "a speed in m/s? 15 m/s is 54 km/h"]),
    "stretch off the series": (GOOD, ["--stretch", "5", "20"],
                               ["the series runs 0-9.75 m", "cover the stretch 5-20 m"]),
    "stretch reversed": (GOOD, ["--stretch", "8", "2"], ["--stretch 8 2", "A < B"]),
    "pantograph without a run": (GOOD, ["--pantograph", "1"], ["--pantograph 1", "--against"]),
    "against a text file": (GOOD, ["--against", "{tmp}/run.h5"], ["run.h5: not an HDF5 file"]),
    "against nothing": (GOOD, ["--against", "{tmp}/absent.h5"], ["absent.h5: file not found"]),
}
# a record in km gave 'mean 204 N, std 0' for 60-170 N and exit 0; a ';' file and a title line
# named no cause (a newcomer's trial)
BAD["positions in km"] = (
    ["# speed_km_h = 180", "position_m,contact_force_N"] + [
        f"{0.00025 * i:g},{100.0 + i % 7:g}" for i in range(40)], [],
    ["the series runs 0-0.00975 m", "at least two periods of the 20 Hz cut-off at 180 km/h, 5 m",
     "are the positions in km? 'position_m' is in m"])
# the header as written, a missing header row, and a stretch missed by a series in km (a
# verification engineer's trial: the km hint came after a --shift that would not help)
BAD["the header quoted as written"] = (["Position [m],Load [N]", *GOOD[2:]], [],
                                       ["no column 'contact_force_N' in the header "
                                        "['Position [m]', 'Load [N]']"])
BAD["no header row"] = (GOOD[2:], [], ["bad.csv, line 1: the first line is all numbers (0, 100): "
                                       "the header row is missing"])
BAD["a stretch missed by positions in km"] = (
    ["# speed_km_h = 180", "position_m,contact_force_N"] + [
        f"{0.00025 * i:g},{100.0 + i % 7:g}" for i in range(40)], ["--stretch", "2", "5"],
    ["bad.csv: the series runs 0-0.00975 m, 0.00975 m: too short for a contact-force record: "
     "are the positions in km?"])
BAD["shorter than the filter needs"] = (GOOD[:18], [], [
    "the series runs 0-3.75 m, 3.75 m; expected at least two periods of the 20 Hz cut-off"])
BAD["separated by semicolons, data by commas"] = (
    ["position_m;contact_force_N"] + [f"{0.25 * i:g},{100 + i % 7}" for i in range(40)], [],
    ["bad.csv, line 2: 1 cells", "expected 2, one per column of the header"])
BAD["a title line without #"] = (["Measurement car XY, run 12", *GOOD], [],
                                 ["bad.csv, line 1", "a title line before the header needs a '#'"])
TIMED = ["# speed_km_h = 180", "position_m,time_s,contact_force_N"] + [
    f"{0.25 * i:g},{0.005 * i:g},100" for i in range(40)]
BAD["position decreasing in time"] = (
    _with(TIMED, 10, "1.1,0.035,100"), [],
    ["bad.csv, line 10, column position_m: 1.1 m at time_s 0.035",
     "lies behind line 8's 1.25 m at 0.025 s",
     "position decreases with time"])
BAD["time twice"] = (_with(TIMED, 10, "2.1,0.03,100"), [],
                     ["lines 9 and 10, column time_s: 0.03 s twice"])
BAD["negative speed column"] = (
    ["position_m,contact_force_N,speed_km_h"] + [f"{0.25 * i:g},100,{180 - 10 * i}"
                                                 for i in range(40)],
    [], ["bad.csv, line 20, column speed_km_h: 0;", "> 0 (km/h)"])


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_input_gives_one_message_and_exit_status_2(name, tmp_path, capsys):
    lines, options, expected = BAD[name]
    meas = tmp_path / "bad.csv"
    meas.write_text("\n".join(lines) + "\n")
    (tmp_path / "run.h5").write_text("not a result\n")
    out = tmp_path / "out"
    options = [o.replace("{tmp}", str(tmp_path)) for o in options]
    assert cli.main(["measured", str(meas), "-o", str(out), *options]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    messages = [ln for ln in err.splitlines() if ln.startswith("taichi-ocl:")]
    assert len(messages) == 1, err
    for text in expected:
        assert text in messages[0], (text, messages[0])
    assert not out.exists()


def test_a_test_departments_export_is_read_as_the_plain_format(tmp_path, caplog):
    """';'-separated with decimal commas, columns named with their units (positions in km),
    empty and NaN cells, a speed comment with its unit: read as the plain file (a pantograph
    maker's trial: every such file was refused and had to be converted by hand); the missing
    rows are left out with a warning, the conversions said."""
    import logging

    rng = np.random.default_rng(3)
    x = 100.0 + 0.05 * np.arange(400)
    f = 120.0 + 20.0 * np.sin(x / 3.0) + rng.normal(0.0, 2.0, x.size)
    t = x / (250.0 / 3.6)
    plain = ["# speed_km_h = 250", "position_m,time_s,contact_force_N"] + [
        f"{a:.2f},{b:.5f},{c:.3f}" for a, b, c in zip(x, t, f, strict=True)]
    (tmp_path / "plain.csv").write_text("\n".join(plain) + "\n")
    rows = [f"{b:.5f};{a / 1000:.5f};{c:.3f}".replace(".", ",")
            for a, b, c in zip(x, t, f, strict=True)]
    for i in (50, 51, 200):
        rows[i] = rows[i].rsplit(";", 1)[0] + (";" if i != 200 else ";NaN")
    export = ["# speed_km_h: 250 km/h", "Time [s];Position [km];Force [N]", *rows]
    (tmp_path / "export.csv").write_text("\n".join(export) + "\n")
    with caplog.at_level(logging.WARNING):
        got = read_measured(tmp_path / "export.csv")
    want = read_measured(tmp_path / "plain.csv")
    keep = np.ones(x.size, dtype=bool)
    keep[[50, 51, 200]] = False
    np.testing.assert_allclose(got.position_m, want.position_m[keep], rtol=1e-12)
    np.testing.assert_array_equal(got.contact_force_N, want.contact_force_N[keep])
    np.testing.assert_allclose(got.time_s, want.time_s[keep], rtol=1e-12)
    assert got.metadata["speed_km_h"] == "250"
    assert "3 row(s) without a value (empty or NaN) in column(s) contact_force_N left out " \
        "(lines 53, 54, 203)" in caplog.text
    assert got.read_notes == ("  read as separated by ';', with decimal commas",
                              "  column 'Time [s]' read as time_s",
                              "  column 'Position [km]' read as position_m (times 1000)",
                              "  column 'Force [N]' read as contact_force_N")
    # tabs, names with a unit suffix or after a slash
    tabbed = ["speed_km_h\tposition_mm\tcontact_force_kN", "position / m\tF (kN)"]
    from taichi_ocl.measured import _known_column
    assert [_known_column(n) for n in tabbed[0].split("\t")] == [
        None, ("position_m", 1e-3), ("contact_force_N", 1000.0)]
    assert [_known_column(n) for n in tabbed[1].split("\t")] == [
        ("position_m", 1.0), ("contact_force_N", 1000.0)]
    assert _known_column("Speed [m/s]") == ("speed_km_h", 3.6)
    assert _known_column("Uplift [mm]") == ("uplift_m", 1e-3)
    assert _known_column("Position") is None  # (no unit: not guessed)
    # a decimal comma in the speed comment; the tool's own export of one pantograph
    text = (tmp_path / "export.csv").read_text().replace("# speed_km_h: 250 km/h",
                                                          "# speed_km_h: 250,0 km/h")
    (tmp_path / "comma.csv").write_text(text)
    assert read_measured(tmp_path / "comma.csv").metadata["speed_km_h"] == "250.0"
    exported = ["time [s],p0 position [m],p0 contact force [N],p0 contact force 0-20 Hz [N]"] + [
        f"{float(b)!r},{float(a)!r},{float(c)!r},0" for a, b, c in zip(x, t, f, strict=True)]
    (tmp_path / "exported.csv").write_text("\n".join(exported) + "\n")
    back = read_measured(tmp_path / "exported.csv")
    np.testing.assert_array_equal(back.position_m, x)
    np.testing.assert_array_equal(back.contact_force_N, f)


def test_a_record_in_the_lines_chainage_is_shifted_onto_the_run(run_file, tmp_path, capsys):
    """A record in the line's chainage (35 km on) was refused with advice (--stretch inside
    it) that the run then refused: the messages point to --shift, which moves it onto the
    run's positions (a pantograph maker's trial)."""
    results, h5 = run_file
    meas = own_force(results, tmp_path / "own.csv")
    lines = meas.read_text().splitlines()
    header = next(i for i, ln in enumerate(lines) if ln.startswith("position_m"))
    moved = lines[:header + 1] + [
        f"{float(ln.split(',')[0]) + 35000.0:.6f}," + ln.split(",", 1)[1] for ln in lines[header + 1:]]
    (tmp_path / "chainage.csv").write_text("\n".join(moved) + "\n")
    out = tmp_path / "out"
    assert cli.main(["measured", str(tmp_path / "chainage.csv"), "--against", str(h5),
                     "-o", str(out)]) == 2
    assert "moved onto the run's with --shift D, which adds D m to them" in capsys.readouterr().err
    base = compare_measured(meas, against=h5, write=False)
    shifted = compare_measured(tmp_path / "chainage.csv", against=h5, shift=-35000.0, write=False)
    assert shifted.measured.mean_N == pytest.approx(base.measured.mean_N, rel=1e-9)
    assert shifted.measured.std_N == pytest.approx(base.measured.std_N, rel=1e-6)
    assert "  positions shifted by -35000 m (--shift)" in shifted.notes


def test_bad_options_against_a_run(run_file, tmp_path, capsys):
    results, h5 = run_file
    meas = own_force(results, tmp_path / "own.csv")
    out = tmp_path / "out"
    for options, expected in (
            (["--cutoff", "10"], "--cutoff 10.0: differs from analysis.filter_cutoff_Hz = 20.0"),
            (["--supply", "DC3kV"], "--supply DC3kV: differs from analysis.supply = AC"),
            (["--pantograph", "3"], "--pantograph 3: "),
            (["--stretch", "100", "140"], "pantograph 0 runs 30-43.3333 m, outside the stretch "
                                          "100-140 m")):
        argv = ["measured", str(meas), "--against", str(h5), "-o", str(out), *options]
        assert cli.main(argv) == 2, options
        err = capsys.readouterr().err
        assert expected in err and err.count("taichi-ocl:") == 1, err
    assert not out.exists()


def test_a_force_column_in_kn_is_said(tmp_path, caplog):
    """A measured force in kN (0.1 'N' against a run's 118 N) ran on without a word (a
    newcomer's trial)."""
    import logging

    x = np.arange(0.0, 60.0, 0.25)
    with caplog.at_level(logging.WARNING):
        read_measured(write_series(tmp_path / "n.csv", x, sines(x)))
        assert "is it in kN" not in caplog.text
        read_measured(write_series(tmp_path / "kn.csv", x, sines(x) / 1000.0))
    assert "column contact_force_N has a mean of 0.102 N; pantographs press with 40-250 N (is it " \
        "in kN?)" in caplog.text


def test_a_result_given_as_the_series_points_to_against(tmp_path, capsys):
    """A result file given as the measured series said "not UTF-8 text (byte 0)" (read as a
    byte's value) and nothing of --against (a newcomer's trial)."""
    result = tmp_path / "run.h5"
    result.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))
    assert cli.main(["measured", str(result), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"{result}: not UTF-8 text (at offset 0); expected a measured series (CSV); it is an " \
        "HDF5 file, a result perhaps: give it as --against RUN.h5" in err


def test_a_spreadsheets_utf8_csv_with_its_byte_order_mark_is_read(tmp_path):
    """A spreadsheet's "CSV UTF-8" starts with a byte-order mark: the first column was
    '\\ufeffPosition [m]' and refused (a verification engineer's trial)."""
    lines = ["Position [m];Contact force [N]"] + [f"{0.25 * i:g};{100 + i % 7},5".replace(".", ",")
                                                  for i in range(40)]
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbf" + ("\r\n".join(lines) + "\r\n").encode("utf-8"))
    series = read_measured(path)
    assert series.position_m[1] == 0.25 and series.contact_force_N[0] == 100.5
