"""plot, export and compare of result files; the CLI's smaller points; the sweep summary."""

import csv
import os
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from taichi_ocl import cli
from taichi_ocl.config import BUNDLED, find_run_file
from taichi_ocl.driver import simulate
from taichi_ocl.paper import summary
from taichi_ocl.sweep import QUANTITIES, Sweep, _plots, _y_limits, scenario_names

from .cases import DSA380, FILL_KERNEL_SCRIPT, case, honam_line

LONG_NAME = "DSA380 3-mass model with a name longer than thirty characters"
RUN = {"name": "tools test", "duration_s": 0.4,
       "train": {"speed_km_h": 160.0, "start_position_m": 30.0,
                 "pantographs": [{"model": "a"}, {"model": "b", "offset_m": 20.0}]},
       "output": {"droppers": [7, 3], "points": [{"wire": "contact", "x_m": 40.0},
                                                  {"wire": "messenger", "x_m": 40.0}]}}


@pytest.fixture(scope="module")
def runs(taichi, tmp_path_factory):
    """Two small runs of two pantographs (3 spans of 50 m), their result files."""
    folder = tmp_path_factory.mktemp("runs")
    panto = dict(DSA380, name=LONG_NAME)
    out = []
    for speed in (160.0, 180.0):
        run = dict(RUN, train=dict(RUN["train"], speed_km_h=speed))
        path = folder / f"v{int(speed)}.h5"
        out.append((simulate(case(run, honam_line(3), [panto, DSA380]), output=path), path))
    return out


def test_plot_writes_the_three_figures(runs, capsys):
    _, path = runs[0]
    assert cli.main(["plot", str(path)]) == 0
    for kind in ("contact_force", "uplift", "spectrum"):
        png = path.parent / f"{path.stem}_{kind}.png"
        assert png.stat().st_size > 20_000, png
    out = capsys.readouterr().out
    assert out.count("written: ") == 3 and "replaced" not in out
    assert cli.main(["plot", str(path)]) == 0  # again: the same files, said to be replaced
    out = capsys.readouterr().out
    assert out.count("replaced: ") == 3 and "written" not in out and "folder" not in out
    new = path.parent / "figures" / "new"  # a folder the command makes is said, as run says it
    assert cli.main(["plot", str(path), "-o", str(new)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"created the folder {new} (it did not exist)\n")
    assert out.count(f"written: {new}/") == 3


def test_export_csv_has_the_time_series_and_the_statistics(runs):
    results, path = runs[0]
    out = path.parent / "csv"
    assert cli.main(["export", str(path), "--csv", "-o", str(out)]) == 0
    with open(out / f"{path.stem}_contact_force.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ["time [s]", "p0 position [m]", "p0 contact force [N]",
                           "p0 contact force 0-20 Hz [N]"]
    assert len(rows) - 1 == len(results.step_contact_force)
    assert np.allclose([float(r[2]) for r in rows[1:]], results.step_contact_force[:, 0])
    with h5py.File(path) as f:
        filtered = f["pantographs/step_contact_force_filtered"][:, 1]
    assert np.allclose([float(r[6]) for r in rows[1:]], filtered)
    with open(out / f"{path.stem}_statistics.csv") as fh:
        stats = list(csv.DictReader(fh))
    assert len(stats) == 2 and stats[0]["name"] == LONG_NAME
    # each row says which pantograph of which train, as run's table does
    assert [(r["pantograph"], r["train"], r["role"]) for r in stats] == [
        ("0", "0", "leading"), ("1", "0", "trailing")]
    assert float(stats[1]["mean_N"]) == pytest.approx(results.statistics()[1].mean_N)
    with open(out / f"{path.stem}_samples.csv") as fh:
        header, *samples = list(csv.reader(fh))
    # flags and counts as whole numbers (they were written '0.0')
    flags = [i for i, h in enumerate(header) if h.startswith("droppers/slack[")]
    assert flags and {row[i] for row in samples for i in flags} <= {"0", "1"}
    # each support's column says where it is (by index alone: a newcomer's trial)
    x_support = results.model.stations.x[results.model.support_cw // 4]
    assert f"supports/uplift[0] at {x_support[0]:g} m [m]" in header
    assert f"supports/uplift[1] at {x_support[1]:g} m [m]" in header
    assert "pantographs/levels[1,2] [m]" in header
    # a wire point's wire too (two columns 'at 40 m' were the contact and the messenger
    # wire's, unsaid: a newcomer's trial)
    assert "points/displacement[0] contact wire at 40 m [m]" in header
    assert "points/acceleration[1] messenger wire at 40 m [m/s^2]" in header
    # a dropper's column by its index on the line, as output.droppers names it (it was its
    # place in that list: a newcomer's trial)
    x_dropper = results.dropper_x
    assert f"droppers/force[7] at {x_dropper[0]:g} m [N]" in header
    assert f"droppers/force[3] at {x_dropper[1]:g} m [N]" in header
    # the static state the run started from: the heights at the stations, the droppers'
    # forces and lengths (in the HDF5 file only: a trial)
    m = results.model
    with open(out / f"{path.stem}_static.csv") as fh:
        header, *static = list(csv.reader(fh))
    assert header == ["x [m]", "section", "contact wire height [m]", "messenger wire height [m]"]
    assert len(static) == m.stations.n
    assert [float(row[2]) for row in static] == m.static.contact_v.tolist()
    with open(out / f"{path.stem}_static_droppers.csv") as fh:
        drops = list(csv.DictReader(fh))
    assert len(drops) == m.n_droppers
    assert [float(d["static force [N]"]) for d in drops] == m.static.dropper_force.tolist()
    assert {d["slack gap [m]"] for d in drops} == {"0.0"}
    assert {d["hangs from"] for d in drops} == {"messenger wire"}
    assert not (out / f"{path.stem}_static_stitch.csv").exists()  # (no stitch wire here)


def test_compare_tabulates_the_runs_side_by_side(runs, capsys, tmp_path):
    paths = [str(p) for _, p in runs]
    assert cli.main(["compare", *paths, "-o", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "v160" in text and "v180" in text and "p1 mean" in text
    assert (tmp_path / "compare.png").stat().st_size > 20_000
    with open(tmp_path / "compare.csv") as fh:
        table = list(csv.reader(fh))
    mean = next(r for r in table if r[0] == "p0 mean")
    # in full, as export writes them (it was rounded to 0.1: a newcomer's trial)
    assert float(mean[2]) == runs[0][0].statistics()[0].mean_N
    # what each run is, above its figures (speed, stretch, static forces: a newcomer's trial)
    assert table[1] == ["speed", "km/h", "160", "180"]
    lo, hi = runs[0][0].model.stretch
    assert table[2] == ["analysed stretch", "m", f"{lo:g}-{hi:g}", f"{lo:g}-{hi:g}"]
    assert table[3][:2] == ["p0 static force", "N"]
    rows = {r[0]: r[1:] for r in table}
    assert "p1 static force" in rows
    # each pantograph's dampers and its place in its train (an undamped pantograph, and
    # which of p0 and p1 leads, were unsaid: a trial)
    pc = runs[0][0].model.case.pantographs[0]
    want = "/".join(f"{c:g}" for c in pc.dampings_N_s_m) if any(pc.dampings_N_s_m) else "none"
    assert rows["p0 dampers"][:2] == ["N s/m", want] and rows["p1 dampers"][0] == "N s/m"
    assert rows["p0 in its train"] == ["", "leading", "leading"]
    assert rows["p1 in its train"] == ["", "trailing", "trailing"]


def test_compare_s_figure_keys_the_shading_and_keeps_its_legends_off_the_data(runs, tmp_path,
                                                                             monkeypatch):
    """Runs of one stretch share one grey shade, keyed; runs of different stretches each a
    shade of their colour, keyed by run (overlapping shades had no key); the legends sit above
    the axes (one hid the last supports' uplift: a newcomer's trial)."""
    import matplotlib.pyplot as plt

    from taichi_ocl.compare import compare_runs
    from taichi_ocl.result_file import read_results
    from taichi_ocl.variants import with_values

    figures = []
    monkeypatch.setattr(plt, "close", lambda fig=None: figures.append(fig))
    compare_runs([p for _, p in runs], tmp_path / "same")
    lo, hi = runs[0][0].model.stretch
    labels = [t.get_text() for t in figures[-1].axes[0].get_legend().get_texts()]
    assert labels[0] == f"analysed stretch {lo:g}-{hi:g} m" and len(labels) == 5
    uplift = [t.get_text() for t in figures[-1].axes[-1].get_legend().get_texts()]
    assert uplift[0] == labels[0]  # the uplift's stretch shaded too (it was not: a trial)
    # EN 50367's target at each run's speed, as the table has it (the figure had none: a
    # pantograph maker's trial)
    aims = [s.target_mean_N for s in (runs[0][0].statistics()[0], runs[1][0].statistics()[0])]
    assert [t for t in labels if t.startswith("EN 50367")] == [
        f"EN 50367 target {a:.4g} N ({p.stem})" for a, (_, p) in zip(aims, runs, strict=True)]
    fig = figures[-1]
    fig.canvas.draw()
    for ax in fig.axes:  # (in room above the data: its lowest edge above the highest point)
        box = ax.get_legend().get_window_extent().transformed(ax.transData.inverted())
        top = max(np.nanmax(y) for line in ax.get_lines()
                  if len(y := np.asarray(line.get_ydata(), dtype=float)) and np.isfinite(y).any())
        assert box.y0 > top
    other = tmp_path / "other.h5"  # another stretch, and a run stopped half-way along the line
    results = read_results(runs[1][1])
    duration = 0.5 * results.model.n_steps * results.model.hht.dt
    case = with_values(results.model.case, {"analysis.stretch_start_m": lo + 10.0,
                                            "duration_s": duration})
    short = simulate(case, output=other)
    table, _files = compare_runs([runs[1][1], other, runs[1][1]], tmp_path / "different")
    # what differs beyond the rows that say what a run is: a row of each key (a contact
    # stiffness of 4000 against 50 000 N/m showed nowhere: a newcomer's trial)
    differ = [line.split() for line in table.splitlines() if line.startswith("duration_s")]
    assert differ == [["duration_s", "s", f"{results.model.case.run.duration_s:g}",
                       f"{duration:g}"]], table
    assert table.splitlines()[0].split()[2:] == [runs[1][1].stem, "other"]  # (once each)
    labels = [t.get_text() for t in figures[-1].axes[0].get_legend().get_texts()]
    assert f"{runs[1][1].stem}: analysed stretch {lo:g}-{hi:g} m" in labels
    assert f"other: analysed stretch {lo + 10:g}-{hi:g} m" in labels
    # each run's uplift at the supports its pantographs reached only (the others were drawn at
    # 0 mm): the whole run at 180 km/h reaches the support at 50 m, not the one at 100 m; the
    # short one neither
    marks = {line.get_label().split(" ")[0]: list(line.get_xdata())
             for line in figures[-1].axes[-1].get_lines() if line.get_label()[0] != "_"}
    assert list(runs[1][0].support_x) == [50.0, 100.0] and short.step_position[-1].max() < 50.0
    assert marks == {runs[1][1].stem: [50.0], "other": []}
    monkeypatch.undo()
    for fig in figures:
        plt.close(fig)


def test_an_incomplete_file_says_so_in_plot_export_and_compare(runs, tmp_path, capsys, caplog):
    """An interrupted run's file: every command that reads it warns, marks its figures as
    incomplete and says how to continue; export writes what the file has (no empty file)."""
    import shutil

    _, path = runs[0]
    part = tmp_path / "part.h5"
    shutil.copy(path, part)
    with h5py.File(part, "a") as f:
        f.attrs["complete"], f.attrs["message"] = False, "interrupted by SIGINT"
    caplog.set_level("WARNING")
    assert cli.main(["compare", str(part), str(runs[1][1]), "-o", str(tmp_path / "cmp")]) == 0
    assert "part (incomplete)" in capsys.readouterr().out
    assert "an incomplete run (interrupted by SIGINT" in caplog.text
    assert f"taichi-ocl run --resume {part}" in caplog.text
    assert cli.main(["export", str(part), "--csv", "-o", str(tmp_path / "csv")]) == 0
    with open(tmp_path / "csv" / "part_statistics.csv") as fh:
        stats = list(csv.DictReader(fh))
    assert len(stats) == 2 and stats[0]["complete"] == "False"
    assert stats[0]["message"] == "interrupted by SIGINT"
    from taichi_ocl.plotting import title
    from taichi_ocl.result_file import read_results
    assert title(read_results(part)).endswith("(incomplete: interrupted by SIGINT)")


def test_compare_says_a_run_without_statistics_once(runs, tmp_path, caplog, monkeypatch):
    """A run that stopped before the analysed stretch has no statistics: compare said so twice
    (its table, then its CSV: a newcomer's trial)."""
    from taichi_ocl.driver import Results

    def none(self, *args, **kwargs):
        raise ValueError("the run stopped before the analysed stretch")

    monkeypatch.setattr(Results, "statistics", none)
    caplog.set_level("WARNING")
    assert cli.main(["compare", str(runs[0][1]), str(runs[1][1]), "-o", str(tmp_path)]) == 0
    assert caplog.text.count("no statistics: the run stopped before the analysed stretch") == 2


@pytest.mark.parametrize("when", ["set-up", "first chunk"])
def test_a_run_stopped_before_its_first_step_is_refused_by_plot_and_export(
        runs, tmp_path, capsys, caplog, monkeypatch, when):
    """A run stopped before it stepped (Ctrl-C during its set-up): its file holds no step
    (or, stopped in its first chunk before a step, as a served run whose kernels compiled
    as the stop came, the state at t = 0 alone). ``plot`` and ``export`` say so and how to
    continue it, exit 2 and write nothing (they raised ValueError, then wrote empty figures
    and tables with three warnings each; of the state at t = 0 alone, empty figures with
    exit 0: found by newcomers' trials); ``compare`` leaves it out of the others, said so."""
    import signal

    from taichi_ocl.driver import Interrupted, StopRequest, TaichiStepper

    run = dict(RUN, train=dict(RUN["train"], speed_km_h=160.0))
    early = tmp_path / "early.h5"
    c = case(run, honam_line(3), [DSA380, DSA380])
    if when == "set-up":
        with pytest.raises(Interrupted):
            simulate(c, output=early, stop=StopRequest(signal.SIGINT))
    else:
        def stopped(self, n):
            raise KeyboardInterrupt

        with monkeypatch.context() as m:
            m.setattr(TaichiStepper, "advance_lanes", stopped)
            with pytest.raises(KeyboardInterrupt):
                simulate(c, output=early)
    with h5py.File(early) as f:
        assert len(f["pantographs/step_contact_force"]) == (0 if when == "set-up" else 1)
    capsys.readouterr()
    assert cli.main(["plot", str(early), "-o", str(tmp_path / "fig")]) == 2
    assert cli.main(["export", str(early), "--csv", "-o", str(tmp_path / "csv")]) == 2
    err = capsys.readouterr().err
    for what in ("plot", "export"):
        assert f"{early}: no time step computed yet, nothing to {what}" in err
    assert err.count(f"continue the run with: taichi-ocl run --resume {early}") == 2
    assert not (tmp_path / "fig").exists() and not (tmp_path / "csv").exists()
    caplog.set_level("WARNING")
    assert cli.main(["compare", str(early), str(runs[0][1]), "-o", str(tmp_path / "cmp")]) == 0
    assert f"left out {early}: no time step computed yet" in caplog.text
    assert "early" not in capsys.readouterr().out
    assert (tmp_path / "cmp" / "compare.png").exists()


def test_export_writes_no_statistics_file_where_the_run_has_none(runs, tmp_path, monkeypatch,
                                                                   caplog):
    from taichi_ocl import export, plotting

    _, path = runs[0]
    stale = tmp_path / f"{path.stem}_statistics.csv"
    stale.write_text("an older export's figures\n")
    monkeypatch.setattr(plotting, "statistics_or_none", lambda r: None)
    caplog.set_level("WARNING")
    written = export.export_csv(path, tmp_path)
    assert stale not in written and not stale.exists()
    assert "not written: no statistics" in caplog.text


def test_statistics_table_keeps_long_names_and_shows_the_uplift_once(runs):
    text = cli.format_statistics(runs[0][0])
    assert LONG_NAME in text
    assert "uplift" not in text.splitlines()[1]  # not a per-pantograph column
    assert text.count("Largest uplift of the contact wire") == 1


def test_bare_command_lists_the_commands(capsys):
    assert cli.main([]) == 2
    out = capsys.readouterr().out
    assert "run a case (default: EN 50318 reference at 250 km/h)" in out and "sweep" in out


def test_version_bundled_names_and_quiet(tmp_path, capsys, monkeypatch):
    with pytest.raises(SystemExit) as stop:
        cli.main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.startswith("taichi-ocl 0.1.0")
    assert find_run_file("honam_dsa380_160.toml") == BUNDLED / "honam_dsa380_160.toml"
    assert find_run_file("sweep_en50318_speed", "sweep").parent == BUNDLED
    assert cli.main(["run", "-q", str(tmp_path / "absent.toml")]) == 2
    err = capsys.readouterr().err
    assert "nor a bundled run file of that name\n" in err and "did you mean" not in err
    assert "  the bundled run files: en50318_2018_275.toml, " in err and "en50318_250.toml" in err


def test_the_python_api_prints_no_banner_and_the_command_line_shows_it_with_v(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "ENABLE_TAICHI_HEADER_PRINT"}
    code = "import taichi_ocl; from taichi_ocl.result_file import read_results; import taichi"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True)
    assert "[Taichi]" not in out.stdout + out.stderr
    # (a run that fails on its file loads no Taichi: the banner shows where Taichi loads next)
    code = ("import sys; from taichi_ocl.cli import main; "
            f"status = main(['-v', 'run', '-q', {str(tmp_path / 'absent.toml')!r}]); "
            "banner = 'taichi' in sys.modules; import taichi; sys.exit(status + banner)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 2 and "[Taichi] version" in out.stdout + out.stderr


def test_quiet_runtime_prints_no_banner():
    code = "from taichi_ocl import runtime; runtime.init(threads=1)"
    env = dict(os.environ, ENABLE_TAICHI_HEADER_PRINT="0")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True)
    assert "Taichi" not in out.stdout + out.stderr


def test_taichi_s_version_check_thread_is_not_started():
    """Taichi asks its server for a newer version from a thread of every process (daily, until
    a request succeeds); a process ending while that thread was in OpenSSL died of SIGSEGV (a
    fifth of them one day without network: this suite's banner test failed so). It is off
    unless asked for (``TI_SKIP_VERSION_CHECK=OFF``)."""
    code = ("import os; from taichi_ocl import runtime; runtime.init(threads=1); import threading; "
            "print(os.environ['TI_SKIP_VERSION_CHECK'], [t.name for t in threading.enumerate()])")
    env = {k: v for k, v in os.environ.items() if k != "TI_SKIP_VERSION_CHECK"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True)
    said = out.stdout.strip().splitlines()[-1]
    assert said.startswith("ON [") and "check_version" not in said, said
    env["TI_SKIP_VERSION_CHECK"] = "OFF"  # the user's choice stands (the thread may have ended
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=False)  # by then, and the process may crash at its exit)
    assert out.stdout.strip().splitlines()[-1].startswith("OFF [")


def test_the_offline_cache_keeps_a_gigabyte_of_kernels():
    # Taichi's default (100 MiB) overflows with the suite's kernels and then deletes a quarter
    # of them at the end of every process, so they compile again and again
    import taichi as ti

    from taichi_ocl import runtime

    cfg = ti.lang.impl.current_cfg()
    assert cfg.offline_cache and cfg.offline_cache_max_size_of_files == runtime.CACHE_LIMIT_BYTES
    assert runtime.CACHE_LIMIT_BYTES >= 1 << 30


def test_a_function_is_parsed_once_and_right_at_every_call_site(taichi, monkeypatch):
    """runtime._parse_once: an inlined ti.func's tree serves all its call sites (the front end
    parsed it again at each); every site still gets its own template arguments and values."""
    import ast

    import taichi as ti
    from taichi.lang import kernel_impl

    if os.environ.get("TAICHI_OCL_FULL_DEBUG_INFO", "") not in ("", "0"):
        pytest.skip("Taichi's own front end asked for")
    assert kernel_impl._get_tree_and_ctx.__name__ == "tree_and_ctx"

    @ti.func
    def scaled(x, k: ti.template()):
        out = x
        if ti.static(k > 1):
            out = x * k
        return out

    y = ti.field(ti.f64, shape=4)

    @ti.kernel
    def sites(a: ti.f64):
        y[0] = scaled(a, 1)
        y[1] = scaled(a, 3)
        y[2] = scaled(scaled(a, 2), 5)  # a site inside another's arguments
        for i in range(1):
            y[3] = scaled(a + i, 7)

    parse, parses = ast.parse, []
    monkeypatch.setattr(ast, "parse", lambda *a, **k: parses.append(1) or parse(*a, **k))
    sites(2.0)
    assert len(parses) == 2, "the kernel once and the function once (not at each of 5 sites)"
    assert y.to_numpy().tolist() == [2.0, 6.0, 20.0, 14.0]
    sites(-1.0)  # compiled: the same kernel again
    assert y.to_numpy().tolist() == [-1.0, -3.0, -10.0, -7.0]


@pytest.mark.filterwarnings("ignore:.*Calling non-taichi function")
def test_a_reused_tree_serves_recursion_and_methods_of_other_objects(taichi):
    """runtime._parse_once: a function called inside its own transformation gets a tree of its
    own (one tree for both gave 4 instead of 10), and a method's ``caller`` left by a vector at
    one call site does not reach a Python object at the next (found in review)."""
    import taichi as ti

    @ti.func
    def triangle(n: ti.template()):
        r = 0
        if ti.static(n > 0):
            r = n + triangle(n - 1)
        return r

    @ti.func
    def plus(a, b):
        return a + b

    @ti.func
    def triangle2(n: ti.template()):
        r = 0
        if ti.static(n > 0):
            r = plus(n, triangle2(n - 1))
        return r

    class Scale:  # a Python helper passed as a template argument
        def __init__(self, s):
            self.s = s

        def dot(self, v):
            return self.s

    @ti.func
    def project(a: ti.template(), v):
        return a.dot(v)

    y = ti.field(ti.f64, shape=4)

    @ti.kernel
    def sites():
        y[0] = triangle(4)
        y[1] = triangle2(4)
        v = ti.Vector([2.0, 1.0])
        y[2] = project(ti.Vector([1.0, 1.0]), v)
        y[3] = project(Scale(10.0), v)

    sites()
    assert y.to_numpy().tolist() == [10.0, 10.0, 3.0, 10.0]


def test_an_error_in_an_expression_still_names_its_line(taichi):
    """runtime._position_per_statement: the C++ side gets a statement's position for its
    expressions, and a compile error deep in an expression still names its own line."""
    import inspect

    import taichi as ti
    from taichi.lang.ast import ast_transformer_utils
    from taichi.lang.exception import TaichiCompilationError

    if os.environ.get("TAICHI_OCL_FULL_DEBUG_INFO", "") not in ("", "0"):
        pytest.skip("Taichi's own front end asked for")
    assert ast_transformer_utils.Builder.__call__.__name__ == "build"
    y = ti.field(ti.f64, shape=2)

    @ti.kernel
    def bad():
        v = ti.Vector([1.0, 2.0])
        y[0] = (v[0] +
                v[1] * no_such_name)  # noqa: F821 (the error: a name nowhere defined)

    line = inspect.getsourcelines(bad.__wrapped__ if hasattr(bad, "__wrapped__") else bad)[1] + 4
    with pytest.raises(TaichiCompilationError) as err:
        bad()
    assert f"line {line}," in str(err.value) and "in bad" in str(err.value)


CACHE_KEY_SCRIPT = """
from taichi_ocl import runtime
runtime.init(threads=1)
import taichi as ti
x = ti.field(ti.f64, shape=8)
@ti.func
def twice(a):
    return a + a
@ti.kernel
def fill(s: ti.f64):
    for i in x:
        x[i] = twice(s * i) - ti.sqrt(s)
fill(4.0)
print(x.to_numpy().sum())
"""


def test_the_lean_front_end_builds_the_kernels_taichis_own_does(tmp_path):
    """The front-end shortcuts (positions, parsing once, a statement's position for its
    expressions) leave the IR, and so the offline cache's key, as Taichi's own front end makes
    it: a kernel compiled with Taichi's front end is found in the cache by the lean one."""
    script = tmp_path / "fill.py"
    script.write_text(CACHE_KEY_SCRIPT)
    cache = tmp_path / "cache"
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(cache), ENABLE_TAICHI_HEADER_PRINT="0")
    outs = []
    for full in ("1", "0"):
        out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                             env=dict(env, TAICHI_OCL_FULL_DEBUG_INFO=full), check=True,
                             cwd=tmp_path)
        outs.append((out.stdout, sorted(p.name for p in cache.glob("*.tic"))))
    assert outs[0][1], "the kernel went to the cache"
    assert outs[0] == outs[1], "the same result, and no kernel compiled again under a new key"


def test_a_stale_cache_lock_is_removed_and_the_kernels_are_saved(tmp_path):
    # a process killed while it held Taichi's lock file leaves it behind; Taichi then neither
    # reads nor writes its cache in any later process ("Lock ... failed"), so all compiles
    script = tmp_path / "fill.py"
    script.write_text(FILL_KERNEL_SCRIPT)
    cache = tmp_path / "cache"
    cache.mkdir()
    lock = cache / "ticache.lock"
    lock.touch()
    os.utime(lock, (1.0e9, 1.0e9))  # 2001: nobody holds it
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(cache), ENABLE_TAICHI_HEADER_PRINT="0")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env,
                         check=True, cwd=tmp_path)
    assert "removed a stale lock" in out.stderr and "Lock" not in out.stdout + out.stderr
    assert not lock.exists() and list(cache.glob("*.tic")), "the kernel went to the cache"
    lock.touch()  # a lock taken just now is somebody's: kept
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env,
                         check=True, cwd=tmp_path)
    assert lock.exists() and "removed" not in out.stderr


def test_the_cache_index_is_read_in_the_process_s_turn(tmp_path):
    """Taichi reads its cache's index at its first kernel, under a lock file it gives up after
    0.25 s ("Lock ... failed. Please run 'ti cache clean'", and every kernel compiled again: a
    sweep's workers, a newcomer's trial). A taichi-ocl process now reads it in its turn at the
    cache: while another holds the turn and Taichi's lock (as one writing the cache at its end
    does), it waits for both and reads the index whole."""
    import fcntl

    script = tmp_path / "fill.py"
    script.write_text(FILL_KERNEL_SCRIPT.replace("import taichi as ti", "print('ready', flush=True)"
                                                 "\nimport taichi as ti", 1))
    cache = tmp_path / "cache"
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(cache), ENABLE_TAICHI_HEADER_PRINT="0")
    subprocess.run([sys.executable, str(script)], env=env, check=True, cwd=tmp_path,
                   capture_output=True)  # the index exists
    proc = subprocess.Popen([sys.executable, str(script)], env=env, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert proc.stdout.readline() == "ready\n"  # its runtime started; its kernel to come
    with open(cache / "taichi_ocl.lock", "a") as turn:
        fcntl.flock(turn, fcntl.LOCK_EX)  # another process's turn, writing the cache
        (cache / "ticache.lock").touch()
        time.sleep(2.0)  # its first kernel now (Taichi waits 0.25 s for its lock)
        (cache / "ticache.lock").unlink()
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "Lock" not in out, out


def test_paper_summary_is_readable():
    text = summary("fig8", {"min_force_N": 1.23456, "slack_intervals_s": [[0.1, 0.2]] * 9,
                            "case": {"std_N": 12.0}})
    assert text == ("fig8:\n  min_force_N: 1.235\n  slack_intervals_s: 9 values (in the JSON)"
                    "\n  case:\n    std_N: 12")


def test_sweep_files_are_named_after_their_values():
    keys = ("run.train.speed_km_h", "pantographs[0].static_force_N")
    names = scenario_names(keys, ({keys[0]: 200.0, keys[1]: 70.0},
                                  {keys[0]: 250.0, keys[1]: 70.0}))
    assert names == ["speed_km_h=200_static_force_N=70", "speed_km_h=250_static_force_N=70"]
    both = ("pantographs[0].static_force_N", "pantographs[1].static_force_N")
    assert scenario_names(both, ({both[0]: 1.0, both[1]: 2.0},)) == [
        "pantographs0.static_force_N=1_pantographs1.static_force_N=2"]


def test_sweep_summary_plot(tmp_path):
    from taichi_ocl.plotting import pyplot

    rows = []
    for v in (200.0, 250.0, 300.0):
        row = {"run.train.speed_km_h": v}
        row.update({f"p0_{q}": 100.0 + v / 100 for q in (
            "mean_N", "std_N", "mean_plus_3std_N", "mean_minus_3std_N", "max_N", "min_N",
            "contact_loss_percent", "max_uplift_at_supports_mm", "target_mean_N")})
        rows.append(row)
    _plots(Sweep(Path("base.toml"), (), ("run.train.speed_km_h",), tmp_path), rows)
    assert (tmp_path / "summary.png").stat().st_size > 30_000
    fig, ax = pyplot().subplots()
    _y_limits(ax, [117.0, 118.7], "N")  # 1.7 N of change must not fill the panel
    lo, hi = ax.get_ylim()
    assert hi - lo >= 20.0 and lo < 117.0 and hi > 118.7
    _y_limits(ax, [0.0, 0.0], "%")  # no contact loss: its line above the axis (it lay on it)
    lo, hi = ax.get_ylim()
    assert lo < 0.0 < hi
    pyplot().close(fig)


def test_the_sweep_summary_says_the_base_speed_and_stretch_and_names_keys_in_words(tmp_path,
                                                                                   monkeypatch):
    """Its title gave neither speed nor stretch, an axis read 'train pantographs[1] offset', and
    the uplift was drawn for the first pantograph only (every one had the run's largest then):
    a trial."""
    from taichi_ocl import sweep as sweep_mod
    from taichi_ocl.sweep import _base_said, key_label

    base = BUNDLED / "en50318_250.toml"
    forces = ({"pantographs[0].static_force_N": 70.0}, {"pantographs[0].static_force_N": 90.0})
    assert _base_said(Sweep(base, forces, ("pantographs[0].static_force_N",), tmp_path)) == [
        "250 km/h", "stretch 240-360 m"]
    speeds = ({"run.train.speed_km_h": 250.0}, {"run.train.speed_km_h": 300.0})
    assert _base_said(Sweep(base, speeds, ("run.train.speed_km_h",), tmp_path)) == [
        "stretch 240-360 m"]  # (the speeds differ: not said)
    ends = ({"analysis.stretch_end_m": 300.0}, {"analysis.stretch_end_m": 360.0})
    assert _base_said(Sweep(base, ends, ("analysis.stretch_end_m",), tmp_path)) == ["250 km/h"]
    assert key_label("run.train.pantographs[1].offset_m") == "train pantograph 1 offset (m)"
    drawn = []
    monkeypatch.setattr(sweep_mod, "_y_limits", lambda ax, values, unit: drawn.append(
        (unit, [line.get_label() for line in ax.get_lines()])))
    rows = [{"run.train.pantographs[1].offset_m": v,
             **{f"p{p}_{q}": 100.0 + v + p for p in (0, 1) for q in QUANTITIES}}
            for v in (100.0, 150.0)]
    _plots(Sweep(base, (), ("run.train.pantographs[1].offset_m",), tmp_path), rows)
    assert [labels for unit, labels in drawn if unit == "mm"] == [
        ["uplift; pantograph 0", "uplift; pantograph 1"]]


@pytest.mark.parametrize("name,expected", [
    ("en50318_catenary.toml", "this is a line file (a [line] table), not a run file"),
    ("en50318_pantograph.toml", "this is a pantograph file (a [pantograph] table)"),
    ("sweep_en50318_speed.toml", "this is a sweep file (it has 'base'), not a run file"),
])
def test_a_file_of_another_kind_given_to_run_says_what_it_is(capsys, name, expected):
    from taichi_ocl.cli import main

    assert main(["run", name]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.splitlines()) == 1


def test_resume_given_twice_is_refused(capsys):
    from taichi_ocl.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["run", "--resume", "a.h5", "--resume", "b.h5"])
    assert exc.value.code == 2
    assert "--resume given twice (a.h5 and b.h5)" in capsys.readouterr().err


def test_a_reader_that_goes_away_ends_the_command_quietly():
    # `taichi-ocl config-doc | head -1`: the pipe closes while the command writes; no traceback
    env = dict(os.environ, ENABLE_TAICHI_HEADER_PRINT="0")
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from taichi_ocl.cli import main; "
                             "sys.exit(main(['config-doc']))"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env)
    proc.stdout.close()  # the reader is gone before the first line
    err = proc.stderr.read().decode()
    assert proc.wait() == 128 + 13 and "Traceback" not in err and "Exception" not in err, err
    # a broken pipe of something else (a worker's, a socket) is an error, not a quiet exit
    code = ("import os, sys\nfrom taichi_ocl import cli\ndef other(args):\n    r, w = os.pipe()\n"
            "    os.close(r)\n    os.write(w, b'x')\ncli._cmd_config_doc = other\n"
            "sys.exit(cli.main(['config-doc']))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 1 and "BrokenPipeError" in out.stderr


def test_a_result_file_another_process_writes_is_in_use_not_damaged(tmp_path):
    import subprocess
    import sys
    import time

    from taichi_ocl.config import InputError
    from taichi_ocl.output import inspect

    path = tmp_path / "busy.h5"
    holder = subprocess.Popen([sys.executable, "-c", (
        "import h5py, sys, time\n"
        f"f = h5py.File({str(path)!r}, 'w')\n"
        "f.attrs['format'] = 'x'\nf.flush()\nprint('open', flush=True)\ntime.sleep(30)\n")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "open"
        time.sleep(0.2)
        with pytest.raises(InputError, match="in use by another process"):
            inspect(path)
    finally:
        holder.kill()
        holder.wait()


def test_a_missing_run_file_points_to_the_bundled_one_of_that_name(tmp_path, monkeypatch, capsys):
    from taichi_ocl.cli import main

    monkeypatch.chdir(tmp_path)  # outside the checkout: configs/ is not here
    assert main(["run", "configs/en50318_250.toml"]) == 2
    assert "a bundled run file has that name: give just 'en50318_250.toml'" in \
        capsys.readouterr().err
    assert main(["run", "en50318_25.toml"]) == 2
    assert "en50318_25.toml: file not found, nor a bundled run file of that name; did you mean " \
           "'en50318_250.toml'?\n  the bundled run files: " in capsys.readouterr().err


def test_bench_ab_copies_a_revision_under_another_name(tmp_path, monkeypatch):
    """``benchmarks/bench_ab.py`` imports another revision beside this tree: its package comes
    out of git under another name, every reference to the old name renamed."""
    import re
    import subprocess
    from importlib import import_module

    root = Path(__file__).resolve().parents[1]
    if subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True).returncode:
        pytest.skip("not a git checkout")
    monkeypatch.syspath_prepend(str(root / "benchmarks"))
    bench_ab = import_module("bench_ab")
    name = bench_ab.other_package("HEAD", tmp_path)
    sources = [p.read_text(encoding="utf-8") for p in (tmp_path / name).rglob("*.py")]
    assert name.startswith("taichi_ocl_") and len(sources) > 30
    assert not any(re.search(r"\btaichi_ocl\b", text) for text in sources)
    monkeypatch.syspath_prepend(str(tmp_path))
    banded = import_module(f"{name}.banded")
    assert Path(banded.__file__).is_relative_to(tmp_path) and banded.HB == 5


def test_validate_shows_a_long_report_s_summary_and_names_the_file():
    """The 2018 report (some 220 lines) in the terminal: title, summary sections, closing line;
    a report without a summary section in full."""
    text = ("# Title\n\nProvenance.\n\n## Summary\n\n| a |\n\nnote\n\n## With and without the "
            "stitch wire\n\n| b |\n\n## Without stitch wire, 275 km/h\n\n| c |\n\n**8 of 8 ran.**\n")
    assert cli._report_summary(text) == ("# Title\n\n## Summary\n\n| a |\n\nnote\n\n## With and "
                                         "without the stitch wire\n\n| b |\n\n**8 of 8 ran.**")
    plain = "# Title\n\n## 250 km/h\n\n| x |\n\n**All pass.**\n"
    assert cli._report_summary(plain) == plain.rstrip("\n")


def test_compare_of_a_sweeps_folder_leaves_its_summary_out(runs, tmp_path, capsys, caplog):
    # 'compare sweep_dir/*.h5' stopped at the sweep's own summary.h5 ("an HDF5 file but not a
    # taichi-ocl result"): it is left out; given alone, it is named for what it is
    from taichi_ocl.sweep import write_summary

    rows = [{"run.train.speed_km_h": v, **{f"p0_{q}": 100.0 + v / 100 for q in (
        "mean_N", "std_N", "mean_plus_3std_N", "mean_minus_3std_N", "max_N", "min_N",
        "contact_loss_percent", "max_uplift_at_supports_mm", "target_mean_N")}}
        for v in (160.0, 180.0)]
    sweep = Sweep(Path("base.toml"), (), ("run.train.speed_km_h",), tmp_path)
    write_summary(sweep, rows)
    summary_h5 = tmp_path / "summary.h5"
    paths = [str(p) for _, p in runs] + [str(summary_h5)]
    caplog.set_level("WARNING")
    assert cli.main(["compare", *paths, "-o", str(tmp_path / "cmp")]) == 0
    assert "v160" in capsys.readouterr().out
    # named beside another run (not the folder's *.h5), it is left out with a word: it went
    # missing from the table in silence (a researcher's trial)
    assert "left out" in caplog.text and "a sweep's summary (one row per scenario)" in caplog.text
    caplog.clear()
    for _, p in runs:  # the folder's files all given: a sweep's *.h5, left out quietly
        (tmp_path / p.name).write_bytes(p.read_bytes())
    folder = sorted(str(q) for q in tmp_path.glob("*.h5"))
    assert cli.main(["compare", *folder, "-o", str(tmp_path / "cmp2")]) == 0
    assert "left out" not in caplog.text
    assert cli.main(["plot", str(summary_h5), "-o", str(tmp_path / "p")]) == 2
    assert "a sweep's summary (one row per scenario), not a run's result" in \
        capsys.readouterr().err


def test_run_says_how_far_each_mean_is_from_the_target(runs):
    from taichi_ocl.cli import format_statistics

    results, _ = runs[0]
    off = [100.0 * (s.mean_N - s.target_mean_N) / s.target_mean_N for s in results.statistics()]
    assert f"mean against the target: leading {off[0]:+.1f} %, trailing {off[1]:+.1f} % (a " \
        "reference, not a pass or fail" in format_statistics(results)  # ('0 -7.7 %': a trial)
    # the forces each pantograph ran with, and who set its static force (a placement's replaced
    # a pantograph file's in silence: a pantograph maker's trial)
    f = [p.static_force_N for p in results.model.case.pantographs]
    text = format_statistics(results)
    m = results.model  # (where each runs: a spacing changed by --set was told by the run's
    gap = m.panto_x0[0] - m.panto_x0[1]  # name alone: a verification engineer's trial)
    assert f[0] == f[1] and f"forces: 0, 1 ({gap:g} m behind 0): each static {f[0]:g} N, no " \
        "aerodynamic force" in text  # (said once for pantographs alike)
    spread = [s.std_N / s.mean_N for s in results.statistics()]  # (a designer's trial)
    assert f"σ/Fm: leading {spread[0]:.2f}, trailing {spread[1]:.2f} (EN 50367" in text
    from taichi_ocl.config import load_case
    from taichi_ocl.model import build_model

    two = build_model(load_case("en50318_2018_275_2panto.toml",
                                overrides={"train.pantographs[1].offset_m": 100.0,
                                           "pantographs[1].static_force_N": 100.0}))
    assert cli._forces_text(two).startswith("forces: 0: static 143.36 N (the run file's ")
    assert "; 1 (100 m behind 0): static 100 N (the run file's placement sets it), not EN " \
        "50367's target mean at 275 km/h (143.4 N; --set train.pantographs[1].static_force_N=" \
        "143.4 to run at it)" in cli._forces_text(two)  # (a run at 120 km/h kept 143.4 N: a trial)
    placed = build_model(load_case("en50318_2018_275.toml"))  # (its placement: 143.35625 N)
    assert cli._forces_text(placed) == "forces: 0: static 143.36 N (the run file's placement " \
        "sets it), no aerodynamic force; no damper at all (every damping 0 N s/m: only the " \
        "contact damps its head)"  # (EN 50318:2018's reference pantograph as bundled)


def test_run_summarises_the_recorded_droppers_and_strains(tmp_path, runs):
    """Dropper forces, slack droppers and strains were in the file only: a trial read them
    with h5py to find every dropper of its stretch slack."""
    from taichi_ocl.cli import format_droppers_and_strain

    path = tmp_path / "r.h5"
    with h5py.File(path, "w") as f:
        f["droppers/x"] = [10.0, 50.0, 60.0]
        f["droppers/index"] = [4, 7, 9]
        f["droppers/static_force"] = [70.0, 80.0, 90.0]
        f["droppers/force"] = [[500.0, 81.0, 95.0], [70.0, 0.0, 120.0], [70.0, 79.0, 20.5]]
        f["droppers/slack"] = [[0, 0, 0], [0, 1, 0], [1, 0, 0]]
        f["droppers/slack_count"] = [0, 2, 1]
        f["strain/x"] = [55.0]
        f["strain/upper_surface"] = [[1.2e-4], [-3.4e-5], [0.0]]
    assert format_droppers_and_strain(path, (40.0, 70.0)).splitlines() == [
        "Recorded droppers in the analysed stretch (2), over the whole run: force 0.0 to 120.0 N"
        " (static 80.0-90.0 N); slack at some time: 1 (dropper 7)",
        # (one outside the stretch was left out without a word: a trial)
        "Recorded droppers outside the analysed stretch (1), over the whole run: force 70.0 to "
        "500.0 N (static 70.0 N); slack at some time: 1 (dropper 4)",
        "Droppers slack at once on the whole line: at most 2",
        "Strain of the contact wire's upper surface over the whole run (µm/m, + stretched, from "
        "the static state): -34 to 120 at 55 m"]
    assert format_droppers_and_strain(path, (100.0, 200.0)).startswith(
        "Recorded droppers outside the analysed stretch (3), over the whole run: force 0.0 to "
        "500.0 N (static 70.0-90.0 N); slack at some time: 2 (droppers 4, 7)")
    # read in blocks (a whole 830 MB dataset was read at once: a review)
    from taichi_ocl.cli import _column_extremes

    with h5py.File(path) as f:
        low, high, ever = _column_extremes(f["droppers/force"], f["droppers/slack"], rows=2)
    assert list(low) == [70.0, 0.0, 20.5] and list(high) == [500.0, 81.0, 120.0]
    assert list(ever) == [True, True, False]
    # a real run's file (droppers 7 and 3 recorded, no strain point)
    results, real = runs[0]
    with h5py.File(real) as f:
        force = f["droppers/force"][()]
    said = format_droppers_and_strain(real, results.model.stretch)
    assert f"to {force.max():.1f} N" in said and "Strain" not in said


def test_a_stretch_without_a_support_says_so_instead_of_nan_mm():
    from types import SimpleNamespace

    from taichi_ocl.cli import _uplift_text
    def stats(*mm):
        return [SimpleNamespace(max_uplift_at_supports_mm=v) for v in mm]
    assert _uplift_text(stats(float("nan"))) == "none (no support in the stretch)"
    assert _uplift_text(stats(52.71)) == "52.7 mm"
    assert _uplift_text([]) == "-"
    # several pantographs: the largest, and each one's (every one was given the largest)
    each = "a support's uplift counted for the pantograph nearest to it"
    assert _uplift_text(stats(51.84, 63.1), roles=["leading", "trailing"]) \
        == f"63.1 mm (leading 51.8 mm, trailing 63.1 mm; {each})"
    assert _uplift_text(stats(51.84, float("nan"))) == f"51.8 mm (0 51.8 mm, 1 none; {each})"
    assert _uplift_text(stats(51.84, 63.1), each=False) == "63.1 mm"


def test_a_figure_s_title_says_what_a_scenario_or_set_changed():
    from types import SimpleNamespace

    from taichi_ocl.config import load_case
    from taichi_ocl.plotting import title
    from taichi_ocl.variants import with_values

    base = load_case("en50318_250.toml")
    scenario = with_values(base, {"pantographs[0].static_force_N": 90.0},
                           label="scenario static_force_N=90")

    def named(case):
        return title(SimpleNamespace(model=SimpleNamespace(case=case), complete=True))
    assert named(base) == "EN 50318 reference, 250 km/h"
    assert named(scenario) == "EN 50318 reference, 250 km/h [scenario static_force_N=90]"
    changed = load_case("en50318_250.toml", overrides={"train.speed_km_h": 230.0})
    assert named(changed) == "EN 50318 reference, 230 km/h [train.speed_km_h=230.0]"


def test_a_long_lines_uplift_figure_names_its_largest_bar_instead_of_labelling_every_one():
    # the labels of the 10 km line's 170 bars ran into each other (a newcomer's trial)
    from types import SimpleNamespace

    from taichi_ocl.plotting import LABELLED_BARS, pyplot, uplift_panel

    def figure_of(n_supports):
        sx = 60.0 * np.arange(1, n_supports + 1)
        up = np.full((5, n_supports), 0.05)
        up[2, 1] = 0.09  # the largest of all, outside the analysed stretch
        up[3, n_supports // 2] = 0.07  # the largest inside it
        model = SimpleNamespace(stations=SimpleNamespace(x=sx), support_cw=4 * np.arange(n_supports),
                                stretch=(300.0, 60.0 * n_supports - 300.0),
                                length=60.0 * (n_supports + 1))
        fig, ax = pyplot().subplots()
        uplift_panel(ax, SimpleNamespace(model=model, _uplift=lambda: up))
        texts = [t.get_text() for t in ax.texts]
        pyplot().close(fig)
        return texts

    few = figure_of(LABELLED_BARS)
    assert len(few) == LABELLED_BARS and "90.0" in few
    many = figure_of(170)
    assert many == [f"largest in the analysed stretch: 70.0 mm at {60.0 * 86:g} m"]


def test_kernel_size_counts_instructions_and_the_unroller_s_copies(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "kernel_size", Path(__file__).parent.parent / "tools" / "kernel_size.py")
    ks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ks)
    ir = tmp_path / "k.ll"
    ir.write_text("define void @f() {\n"
                  "entry:\n  %a = add i32 1, 2\n  br label %for_loop_body7\n"
                  "for_loop_body7:                ; preds = %entry\n  ; a comment\n"
                  "  %b = add i32 %a, 1\n  br label %for_loop_body7.1\n"
                  "for_loop_body7.1:\n  %c = add i32 %b, 1\n  br label %true_block3.epil\n"
                  "true_block3.epil:\n  %d = add i32 %c, 1\n  br label %for_loop_body7.us\n"
                  "for_loop_body7.us:\n  ret void\n}\n")
    assert ks.count(ir) == (9, 4)  # instructions; those in blocks the unroller copied (.1, .epil)
    assert "return 0" in ks.stub_module(["_constraints"])  # a stub keeps the part's result type
    assert set(ks.PARTS) >= {"_constraints", "_columns", "_forward_half"}


def test_kernel_size_counts_the_front_end_s_nodes_by_function(taichi):
    """``kernel_size.py --front-end``: a kernel's IR rebuilt with the nodes it visits counted
    by function and each function's inlining; the kernel still runs right afterwards."""
    import importlib.util

    import taichi as ti
    from taichi.lang import kernel_impl

    spec = importlib.util.spec_from_file_location(
        "kernel_size", Path(__file__).parent.parent / "tools" / "kernel_size.py")
    ks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ks)

    @ti.func
    def double(a):
        return a + a

    y = ti.field(ti.f64, shape=2)

    @ti.kernel
    def twice(s: ti.f64):
        y[0] = double(s)
        y[1] = double(double(s))

    with ks.materialised() as (seen, materialize):
        twice(1.5)
    assert kernel_impl.Kernel.materialize is materialize  # Taichi's own again
    nodes, inlined = ks.front_end_tally(materialize, *seen["twice"])
    name = "test_kernel_size_counts_the_front_end_s_nodes_by_function.<locals>."
    assert inlined[name + "double"] == 3 and inlined[name + "twice"] == 1
    assert nodes[name + "double"] > 0 and nodes[name + "double"] % 3 == 0  # one tree, thrice
    assert ks.rebuild(materialize, *seen["twice"]) > 0.0
    twice(2.0)
    assert y.to_numpy().tolist() == [4.0, 8.0]


def test_compare_analyses_finished_runs_over_another_stretch(runs, tmp_path, capsys):
    """``compare RUN.h5 --stretch A B``: a finished run's statistics over another stretch,
    without running it again (a newcomer looked for it: --resume refuses --set); a stretch the
    statistics refuse is refused so."""
    (results, path), _ = runs
    lo, hi = 25.0, 40.0  # (where both its pantographs ran, 30-48 m and 10-30 m, in part)
    assert cli.main(["compare", str(path), "--stretch", str(lo), str(hi), "-o",
                     str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert next(line for line in text.splitlines()
                if line.startswith("analysed stretch")).split()[-1] == f"{lo:g}-{hi:g}"
    again = results.statistics(stretch=(lo, hi))[0].mean_N
    with open(tmp_path / "compare.csv") as fh:
        mean = next(r for r in csv.reader(fh) if r[0] == "p0 mean")
    assert float(mean[2]) == again and again != results.statistics()[0].mean_N
    assert cli.main(["compare", str(path), "--stretch", "9", "3", "-o", str(tmp_path)]) == 2
    assert "--stretch: (9, 3): expected from < to (m)" in capsys.readouterr().err


def test_compare_says_a_stretch_s_warning_once_for_its_runs(caplog):
    """A stretch in km was warned of once a run: the same words twice (a researcher's trial);
    compare analyses its runs over a stretch within ``_said_once``."""
    import logging

    from taichi_ocl import compare

    caplog.set_level("WARNING")
    log = logging.getLogger("taichi_ocl.driver")
    with compare._said_once("taichi_ocl.driver"):
        for _ in range(2):
            log.warning("stretch 0.24-0.36 m is shorter than a tenth of a span")
        log.warning("another")
    log.warning("another")  # (after the block: said again)
    assert caplog.text.count("shorter than a tenth") == 1 and caplog.text.count("another") == 2


def test_the_compare_csv_has_every_key_the_runs_differ_in_in_full():
    """The CSV file shortened its list of differing keys as the terminal does ('and 4 more
    keys that differ') and cut a path to 21 characters; a list of output points showed '-' for
    the run that gave them and '[]' for the others (a newcomer's trial)."""
    from types import SimpleNamespace

    from taichi_ocl import compare
    from taichi_ocl.config import load_case

    def run(over):
        return SimpleNamespace(model=SimpleNamespace(case=load_case("en50318_250.toml", over)))

    long_name = "a name longer than twenty-four letters"
    runs = [run({"output.points": [{"wire": "contact", "x_m": 300.0 + k}
                                   for k in range(compare.MAX_DIFFERENCES)]}),
            run({"output.points": [], "pantographs[0].name": long_name,
                 "output.strain_points_m": [100.0 + k for k in range(12)]})]
    short, full = compare.difference_rows(runs), compare.difference_rows(runs, full=True)
    assert len(short) == compare.MAX_DIFFERENCES + 1 and short[-1][0].startswith("and ")
    assert len(full) > compare.MAX_DIFFERENCES and not full[-1][0].startswith("and ")
    assert all(len(c) <= 24 for r in short for c in r[2:])
    rows = {r[0]: r[2:] for r in full}
    assert rows["output.points"] == ["(below)", "none"]
    # the list's row before its items' (it came after them: '(below)' pointed at nothing),
    # and the keys beyond the terminal's table named in its last row (a pantograph maker's
    # trial read 'and 1 more keys that differ')
    names = [r[0] for r in full]
    first = names.index("output.points")
    assert all(n.startswith("output.points[") for n in names[first + 1:first + 1 + 2 * 12])
    assert short[-1][0] == f"and {len(full) - compare.MAX_DIFFERENCES} more keys that differ " \
        "(named under the table)" and compare.more_keys(runs) == names[compare.MAX_DIFFERENCES:]
    # a key left out (its default) is not '-', which read as 0; the pantographs' names differ
    (row,) = compare.difference_rows([run({}), run({"pantographs[0].roof_damping_down_N_s_m":
                                                   120.0})])
    assert row == ["pantographs[0].roof_damping_down_N_s_m", "N s/m", "(default)", "120"]
    def model(over):
        c = load_case("en50318_250.toml", over)
        return SimpleNamespace(model=SimpleNamespace(case=c, stretch=(240.0, 360.0),
                                                     n_pantographs=len(c.pantographs),
                                                     panto_train=[0] * len(c.pantographs)))

    named = compare.case_rows([model({}), model({"pantographs[0].name": "ACME HS-3"})])
    assert ["pantograph", "", "EN 50318:2002 referen...", "ACME HS-3"] in named
    assert rows["output.points[0].wire"] == ["contact", "-"]
    assert rows["output.points[11].x_m"] == ["311", "-"]
    assert rows["output.strain_points_m"] == ["300, 305", ", ".join(str(100 + k)
                                                                  for k in range(12))]
    (row,) = compare.difference_rows(
        [run({}), run({"output.strain_points_m": [100.0 + k for k in range(12)]})])
    assert row == ["output.strain_points_m", "m", "300, 305", "100, 101, 102, 103, 1..."]


def test_compare_gives_a_pantograph_one_run_has_not_one_row():
    """A one-pantograph run against a two-pantograph run listed pantograph 1's masses,
    stiffnesses, aerodynamic coefficients... as differences (a trial)."""
    from types import SimpleNamespace

    from taichi_ocl import compare
    from taichi_ocl.config import load_case

    def run(name):
        return SimpleNamespace(model=SimpleNamespace(case=load_case(name)))
    two = load_case("en50318_2018_275_2panto.toml")
    rows = {r[0]: r[2:] for r in compare.difference_rows(
        [run("en50318_2018_275.toml"), run("en50318_2018_275_2panto.toml")], full=True)}
    assert rows["pantographs[1]"] == ["-", two.pantographs[1].name]
    assert not [k for k in rows if k.startswith(("pantographs[1].", "train.pantographs[1]."))]
    # a key two of three runs that have the pantograph differ in stays (it vanished: a review)
    moved = SimpleNamespace(model=SimpleNamespace(case=load_case(
        "en50318_2018_275_2panto.toml", {"train.pantographs[1].offset_m": 150.0})))
    rows = {r[0]: r[2:] for r in compare.difference_rows(
        [run("en50318_2018_275.toml"), run("en50318_2018_275_2panto.toml"), moved], full=True)}
    assert rows["train.pantographs[1].offset_m"] == ["-", "200", "150"]
    assert rows["pantographs[1]"] == ["-", two.pantographs[1].name, two.pantographs[1].name]


def test_an_overlap_s_two_supports_at_one_place_stand_side_by_side():
    """The uplift bars of the two sections' supports at an overlap lay over each other, their
    labels too, and the samples' columns did not say whose they were (a newcomer's trial)."""
    from types import SimpleNamespace

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from taichi_ocl.model import build_model, support_sections
    from taichi_ocl.plotting import support_positions, uplift_panel

    from .cases import DSA380, case, sectioned_line

    run = {"duration_s": 0.1, "train": {"speed_km_h": 200.0, "start_position_m": 20.0,
                                        "pantographs": [{"model": "a"}]}}
    m = build_model(case(run, sectioned_line(2, 6, 3), [DSA380]))
    sx, sec = support_positions(SimpleNamespace(model=m)), support_sections(m)
    assert list(sec) == [0] * 5 + [1] * 5 and len(set(sx)) < len(sx)
    up = np.linspace(0.01, 0.05, len(sx))[None, :]
    run["analysis"] = {"stretch_start_m": 20.0, "stretch_end_m": float(np.median(sx))}
    m = build_model(case(run, sectioned_line(2, 6, 3), [DSA380]))  # some supports in, some out
    fig, ax = plt.subplots()
    uplift_panel(ax, SimpleNamespace(model=m, _uplift=lambda: up))
    bars = [p for c in ax.containers for p in c]
    centres = [b.get_x() + 0.5 * b.get_width() for b in bars]
    assert len(bars) == len(sx) and len(set(np.round(centres, 6))) == len(sx)  # none on another
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[1:] == ["largest uplift, section 0", "largest uplift, section 1",
                          "outside the stretch: not in its statistics"]
    # the supports the statistics leave out are pale (a bar at the shaded stretch's edge
    # straddled it, counted or not, unsaid: a trial)
    inside = (sx >= m.stretch[0]) & (sx <= m.stretch[1])
    expected = np.concatenate([inside[sec % 2 == 0], inside[sec % 2 == 1]])
    assert 0 < expected.sum() < len(sx)
    assert [b.get_alpha() is None for b in bars] == list(expected)
    plt.close(fig)


def test_each_test_worker_runs_a_fixed_share_of_the_files():
    """Taichi finds a kernel in its offline cache only in a process that made the same fields
    in the same order: each xdist worker runs a fixed share of the test files in a fixed order
    (the suite took 2:37 to 5:22, alternating runs of one code; a run after one of the same
    code now finds its kernels)."""
    from .conftest import FILE_SECONDS, fixed_shares

    files = [f"tests/{name}" for name in sorted(FILE_SECONDS)] + ["tests/test_new.py"]
    shares = fixed_shares(list(reversed(files)), 2)
    assert shares == fixed_shares(files, 2)  # whatever order they come in
    assert sorted(f for share in shares for f in share) == sorted(files)
    assert all(share == sorted(share) for share in shares)
    load = [sum(FILE_SECONDS.get(f.split("/")[1], 1.0) for f in share) for share in shares]
    assert abs(load[0] - load[1]) <= max(FILE_SECONDS.values())
    assert fixed_shares(files, 1) == [sorted(files)]


def test_run_of_a_result_file_runs_its_configuration_again_and_compares(runs, tmp_path,
                                                                        monkeypatch, capsys):
    """``taichi-ocl run RESULT.h5``: the configuration the file records, run again, its
    histories compared with the file's bit for bit (a user had to write a run file from the
    stored configuration to check a result); with --set, a changed run named for its change."""
    import shutil

    _, path = runs[0]
    original = tmp_path / path.name
    shutil.copy(path, original)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "-q", original.name]) == 0
    out = capsys.readouterr().out
    assert f"running again the configuration recorded in {original.name}" in out
    assert out.splitlines()[-1] == f"the same histories as {original.name}, bit for bit"
    again = tmp_path / f"{original.stem}_rerun.h5"
    with h5py.File(again) as f, h5py.File(original) as g:
        assert np.array_equal(f["pantographs/step_contact_force"][()],
                              g["pantographs/step_contact_force"][()])
        assert f.attrs["backend"] == g.attrs["backend"]
    assert cli.main(["run", "-q", original.name]) == 2  # (its rerun is there: not replaced)
    refused = capsys.readouterr()  # (refused at once, not after "running again ...": a trial)
    assert "--overwrite" in refused.err and "running again" not in refused.out
    # a file whose history is not what its configuration gives is told so, with by how much
    with h5py.File(original, "r+") as f:
        f["pantographs/step_contact_force"][5, 1] += 0.25
    assert cli.main(["run", "-q", original.name, "-o", "changed.h5"]) == 0
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith(f"histories that differ from {original.name}: ")
    assert "step_contact_force: largest difference 0.25 N" in last
    # an interrupted original is compared over what it holds, one without a step not at all
    # ("bit for bit over the -1 steps": a trial)
    for rows, said in ((101, "the same histories as cut.h5, bit for bit (over the 100 steps "
                              "cut.h5 holds: it is incomplete)"),
                       (1, "not compared with cut.h5: it holds no time step (interrupted by "
                           "SIGINT)")):
        shutil.copy(path, tmp_path / "cut.h5")
        with h5py.File(tmp_path / "cut.h5", "r+") as f:
            f.attrs["complete"], f.attrs["message"] = False, "interrupted by SIGINT"
            for name in ("pantographs/step_contact_force", "pantographs/step_time"):
                f[name].resize(rows, axis=0)
        assert cli.main(["run", "-q", "cut.h5", "--overwrite"]) == 0
        assert capsys.readouterr().out.splitlines()[-1].startswith(said)
    # a run that stopped (numerical trouble) is rerun to its stop and compared there (it
    # returned before the comparison: a review)
    assert cli.main(["run", "-q", original.name, "--set", "solver.max_iterations=1", "-o",
                     "stops.h5"]) == 3
    capsys.readouterr()
    assert cli.main(["run", "-q", "stops.h5", "-o", "stops_again.h5"]) == 3
    assert capsys.readouterr().out.splitlines()[-1].startswith(
        "the same histories as stops.h5, bit for bit (over the ")
    # --set: the recorded configuration changed, named as a run file's change is
    assert cli.main(["run", "-q", original.name, "--set", "train.speed_km_h=170"]) == 0
    out = capsys.readouterr().out
    assert "changed for this run: train.speed_km_h = 170" in out and "histories" not in out
    changed = tmp_path / f"{original.stem}_speed_km_h=170.h5"
    assert f"not compared with {original.name}: the configuration was changed " \
        f"(train.speed_km_h=170); 'taichi-ocl compare {original.name} {changed.name}'" in out
    from taichi_ocl.result_file import read_results

    assert read_results(changed).model.case.run.train.speed_km_h == 170.0


def test_the_configuration_records_the_backend_that_ran(runs, tmp_path):
    """A run on another backend than its file's (--backend reference) recorded 'taichi' in its
    configuration, and compare showed no row for it (a trial)."""
    from taichi_ocl import compare
    from taichi_ocl.result_file import read_results

    (fast, path), _ = runs
    short = fast.model.case.to_dict()
    short["run"]["duration_s"] = 0.05
    from taichi_ocl.config import build_case

    c = build_case(short["run"], short["line"], short["pantographs"])
    simulate(c, backend="reference", output=tmp_path / "ref.h5")
    ref = read_results(tmp_path / "ref.h5")
    assert ref.model.case.run.solver.backend == "reference"
    with h5py.File(tmp_path / "ref.h5") as f:
        assert f.attrs["backend"] == "reference"
    rows = {r[0]: r[2:] for r in compare.difference_rows([read_results(path), ref], full=True)}
    assert rows["solver.backend"] == ["taichi", "reference"]


def test_the_montecarlo_figure_names_in_its_legends_only_the_keys_that_differ(tmp_path,
                                                                            monkeypatch):
    """With four swept keys, two of one value, every legend repeated the whole label and
    spilled over the panels (a researcher's trial): the legends name the keys that differ
    between the scenarios, the title the others."""
    from taichi_ocl import sweep as sw
    from taichi_ocl.plotting import pyplot

    keys = ("run.train.speed_km_h", "run.irregularity.rms_m", sw.SEED_KEY)
    rows = [{"scenario": f"v{v}_s{s}", keys[0]: v, keys[1]: 0.002, keys[2]: s,
             **{f"p0_{q}": 100.0 + v / 100 + s for q, _ in sw.MC_QUANTITIES},
             "p0_target_mean_N": 110.0}
            for v in (200.0, 250.0) for s in range(3)]
    figs = []
    plt = pyplot()
    monkeypatch.setattr(plt, "close", lambda fig: figs.append(fig))
    sw._histograms(Sweep(Path("base.toml"), (), keys, tmp_path, samples=3), rows, [0])
    (fig,) = figs
    legends = [t.get_text() for ax in fig.axes if ax.get_legend()
               for t in ax.get_legend().get_texts()]
    assert legends and not any("rms" in text for text in legends)
    assert any(text.startswith("train speed = 250 km/h: mean") for text in legends)
    assert "irregularity rms = 0.002 m" in fig._suptitle.get_text()


def test_the_integer_literals_range_tests_read_numpys_limits_once(taichi):
    """runtime._integer_limits_once: Taichi's range test of an integer literal and its wrap of
    an unsigned one give what numpy's iinfo gives, at and past every limit."""
    import numpy as np
    from taichi.lang import expr

    assert expr._check_in_range.__module__ == "taichi_ocl.runtime"
    for npty in (np.int32, np.int64, np.uint32, np.uint64, np.int8):
        info = np.iinfo(npty)
        for val in (int(info.min) - 1, int(info.min), 0, int(info.max), int(info.max) + 1):
            assert expr._check_in_range(npty, val) == (info.min <= val <= info.max)
    assert expr._clamp_unsigned_to_range(np.int64, 5) == 5
    assert expr._clamp_unsigned_to_range(np.int64, 2**64 - 1) == -1  # (a u64 literal's bits)
    assert expr._clamp_unsigned_to_range(np.int32, 2**31) == -2**31


def test_compare_says_whether_runs_of_one_configuration_have_the_same_histories(runs, tmp_path,
                                                                                capsys):
    """A resumed run beside an uninterrupted one: the statistics to 0.1 N could not tell
    whether the histories were the same (a verification engineer's trial)."""
    import shutil

    _, path = runs[0]
    same, other, part = (tmp_path / f"{n}.h5" for n in ("same", "other", "part"))
    for copy in (same, other, part):
        shutil.copy(path, copy)
    with h5py.File(other, "a") as f:
        f["pantographs/step_contact_force"][5, 0] += 0.5
    with h5py.File(part, "a") as f:
        f.attrs["complete"], f.attrs["message"] = False, "interrupted by SIGINT"
    paths = [str(p) for p in (path, same, other, part, runs[1][1])]
    assert cli.main(["compare", *paths, "-o", str(tmp_path / "cmp")]) == 0
    out = capsys.readouterr().out
    assert f"{same}: the same configuration as {path}; the same histories, bit for bit" in out
    assert f"{other}: the same configuration as {path}; histories that differ: " \
        "step_contact_force: largest difference 0.5 N" in out
    assert f"{part}: the same configuration as {path} over the steps both hold ({part} " \
        "incomplete); the same histories" in out
    assert str(runs[1][1]) + ": the same configuration" not in out  # (another speed)


def test_a_section_row_says_the_part_of_its_stretch_a_pantograph_covered():
    """A trailing pantograph's row gave its section's range, 780-1140 m, where it ran over
    780-940 m only (a trial)."""
    from types import SimpleNamespace

    part = SimpleNamespace(covered_percent=44.4, covered_from_m=780.0, covered_to_m=940.0)
    assert cli._covered(part) == ", over 780-940 m (44 %)"
    assert cli._covered(SimpleNamespace(covered_percent=100.0)) == ""


def test_a_run_says_its_elements_where_the_spans_cannot_hold_the_length_asked():
    """0.45 m asked of 60 m spans ran with 0.417-0.433 m elements, unsaid (a trial); the bundled
    lines' shorter elements at their droppers are not said."""
    from taichi_ocl.config import BUNDLED, load_case
    from taichi_ocl.model import build_model

    short = build_model(load_case(BUNDLED / "en50318_250.toml",
                                  overrides={"solver.element_length_m": 0.45}))
    assert cli._element_note(short) == (
        "elements of 0.417-0.433 m (solver.element_length_m = 0.45 m is the largest: each span "
        "holds whole elements, droppers and supports at their nodes)")
    for name in ("en50318_250.toml", "en50318_2018_275.toml"):
        assert cli._element_note(build_model(load_case(BUNDLED / name))) == ""


def test_compare_names_a_pantograph_one_run_has_not_once():
    """The table named a pantograph that one run lacks twice, as 'p1 pantograph' beside its
    static force and as the difference row 'pantographs[1]' (a trial)."""
    from types import SimpleNamespace

    from taichi_ocl import compare
    from taichi_ocl.config import load_case

    def run(name):
        case = load_case(name)
        return SimpleNamespace(model=SimpleNamespace(case=case, stretch=(495.0, 605.0),
                                                     n_pantographs=len(case.pantographs),
                                                     panto_train=[0] * len(case.pantographs)))
    for full in (False, True):
        rows = [r[0] for r in compare.case_rows(
            [run("en50318_2018_275_2panto.toml"), run("en50318_2018_275.toml")], full)]
        assert rows.count("p1 pantograph") == 1 and "pantographs[1]" not in rows
        assert "p1 static force" in rows
    table = {r[0]: r[2:] for r in compare.case_rows(
        [run("en50318_2018_275_2panto.toml"), run("en50318_2018_275.toml")])}
    # the bundled 2018 pantograph has no damper, and that is said (a trial)
    assert table["p0 dampers"] == ["none", "none"] and table["p1 dampers"] == ["none", "-"]
    assert table["p0 in its train"] == ["leading", "alone"]
    assert table["p1 in its train"] == ["trailing", "-"]


def test_compare_says_where_each_pantograph_s_largest_uplift_was(runs):
    """compare gave each pantograph's largest uplift without the support it was at (a
    designer's trial): a row of its position under it, in the terminal's table and the CSV."""
    from taichi_ocl import compare, read_results

    paths = [p for _, p in runs]
    read = [read_results(p) for p in paths]
    for fmt in (".1f", "r"):
        _, rows = compare.statistics_table(paths, read, fmt)
        by = {r[0]: r for r in rows}
        for p in (0, 1):
            label = f"p{p} max uplift: support at"
            assert [r[0] for r in rows].index(label) == \
                [r[0] for r in rows].index(f"p{p} max uplift at supports") + 1
            peaks = [r.uplift_peak(pantograph=p) for r in read]
            assert by[label][1] == "m"
            assert by[label][2:] == ["-" if k is None else repr(k["x_m"]) if fmt == "r"
                                     else f"{k['x_m']:.0f}" for k in peaks]
            x = read[0].support_x  # (a support's position)
            assert all(any(abs(k["x_m"] - s) < 1e-9 for s in x) for k in peaks if k)
    assert any(c != "-" for r in rows if r[0].endswith("support at") for c in r[2:])
