"""The seed paper's quantitative claims that hold whatever the pantograph (Sec. 3-4)."""

import subprocess
import sys

import pytest

from taichi_ocl import paper


@pytest.mark.slow
def test_fig10_stop_bands_where_the_periodic_droppers_predict(taichi):
    nums = paper.fig10().numbers
    bands = nums["predicted_stop_bands_Hz"]
    # the cell analysis finds gaps near the Bragg frequencies of the 5 m dropper spacing
    assert any(a <= 13.0 <= b for a, b in bands) and any(a <= 26.0 <= b for a, b in bands)
    assert nums["5m"]["droppers_between"] == 1
    assert nums["5m"]["median_psd_ratio_stop_to_pass"] < 0.2
    assert nums["20m"]["median_psd_ratio_stop_to_pass"] < nums["5m"]["median_psd_ratio_stop_to_pass"]


@pytest.mark.slow
def test_fig11_lower_sag_ratio_larger_uplift(taichi):
    nums = paper.fig11().numbers
    assert nums["1:20000"]["max_uplift_mm"] > 1.1 * nums["1:2000"]["max_uplift_mm"]


def test_fig14_more_uplift_less_stiffness_variation():
    nums = paper.fig14().numbers
    v = [nums[k]["variation"] for k in ("50N", "100N", "170N")]
    assert v[0] > v[1] > v[2]
    # mid-span stiffness barely depends on the force; near the supports slack droppers soften it
    assert nums["170N"]["min_N_m"] == pytest.approx(nums["50N"]["min_N_m"], rel=0.02)


@pytest.mark.slow
def test_fig16_compressive_then_tensile_strain_at_the_dropper(taichi):
    nums = paper.fig16().numbers["dropper_next_to_bracket"]
    assert nums["min_before_passage"] < -2e-5  # compressive while the pantograph approaches
    assert nums["max_at_passage"] > 1e-4  # a tensile peak under the dropper


@pytest.mark.slow
def test_fig8_dropper_slackens_and_gets_an_impulse(taichi):
    nums = paper.fig8().numbers
    assert nums["slack_intervals_s"] and nums["min_force_N"] == 0.0
    first = nums["slack_intervals_s"][0]
    assert abs(first[0] - nums["passage_time_s"]) < 0.2
    assert nums["peak_after_retension_N"] > 1.2 * nums["static_force_N"]
    # the impulse after the last slack interval, within the figure's window (it was the
    # largest force to the run's end, 1 s after the passage: a newcomer's trial)
    last = nums["slack_intervals_s"][-1][1]
    assert last < nums["peak_after_retension_time_s"] <= nums["passage_time_s"] + 0.6


def test_reproduce_writes_png_and_json(taichi, tmp_path):
    nums = paper.reproduce("fig14", tmp_path)["fig14"]
    assert (tmp_path / "fig14.png").stat().st_size > 10_000
    assert (tmp_path / "fig14.json").read_text().count("variation") == 3
    assert set(nums) == {"50N", "100N", "170N"}
    with pytest.raises(KeyError, match="unknown study"):
        paper.reproduce("fig99", tmp_path)


def test_every_study_but_table4_has_a_figure():
    assert set(paper.PLOTS) == set(paper.STUDIES) - {"table4"}
    from taichi_ocl.cli import STUDY_NAMES
    assert STUDY_NAMES == tuple(paper.STUDIES)  # the command line's choices, without importing


def test_computing_a_study_does_not_import_matplotlib():
    code = ("import sys; from taichi_ocl import paper; imported = 'matplotlib' in sys.modules; "
            "s = paper.fig14(); print(imported, 'matplotlib.pyplot' in sys.modules, sorted(s.curves))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False False ['stiffness_N_m', 'x_m']"


def test_the_expected_warnings_note_comes_after_a_study_that_warned_and_once_first(tmp_path,
                                                                                  monkeypatch):
    # every study was prefaced with "their warnings are expected", none had any (fig8, fig12:
    # a newcomer's trial)
    import logging

    from taichi_ocl.paper.common import Study

    def quiet():
        return Study({"x": 1.0}, {})

    def loud():
        logging.getLogger("taichi_ocl.driver").warning("a train at the wave speed")
        return Study({"x": 2.0}, {})

    monkeypatch.setattr(paper, "STUDIES", {"quiet": quiet, "loud": loud})
    monkeypatch.setattr(paper, "PLOTS", {})
    # the note is a progress line; a command run earlier in this process (cli.main) stops
    # those propagating and may have quietened them, so they are caught where they go
    lines = []
    catch = logging.Handler(logging.INFO)
    catch.emit = lambda record: lines.append(record.getMessage())
    progress = logging.getLogger("taichi_ocl.progress")
    level = progress.level
    progress.setLevel(logging.INFO)
    progress.addHandler(catch)
    try:
        paper.reproduce("all", tmp_path)
    finally:
        progress.removeHandler(catch)
        progress.setLevel(level)
    notes = [line for line in lines if "beyond a design's limits" in line]
    # one line first for all (the warnings come before each study's note: a newcomer's trial)
    assert lines[0] == ("2 studies; they use the paper's own settings, some on purpose beyond a "
                        "design's limits: the warnings they print are expected (each study "
                        "counts its own)")
    assert len(notes) == 2 and notes[1].startswith("  (loud uses the paper's own settings")
    assert "the 1 warning above is expected" in notes[1]


def test_a_study_shows_and_counts_each_warning_once():
    """A study's runs repeated their warnings (fig4: 10 lines of 3 warnings, and a note of 10,
    a newcomer's trial): each is shown and counted once per study."""
    import logging

    from taichi_ocl.paper import _warnings_counted

    class Keep(logging.Handler):
        def __init__(self):
            super().__init__()
            self.lines = []

        def emit(self, record):
            self.lines.append(record.getMessage())

    keep, root = Keep(), logging.getLogger()
    root.addHandler(keep)
    try:
        with _warnings_counted() as warned:
            for text in ("span 400 m", "undamped", "span 400 m", "span 400 m"):
                logging.getLogger("taichi_ocl.model").warning(text)
            logging.getLogger("other").warning("span 400 m")  # (not ours: passes)
        logging.getLogger("taichi_ocl.model").warning("undamped")  # (after the study: shown)
    finally:
        root.removeHandler(keep)
    assert warned.count == 2
    assert keep.lines == ["span 400 m", "undamped", "span 400 m", "undamped"]


def test_paper_again_says_which_files_it_replaced(taichi, tmp_path, capsys):
    """A second ``paper`` into a folder replaced its PNG and JSON without a word (validate
    said so: a newcomer's trial)."""
    from taichi_ocl import cli

    out = tmp_path / "paper"
    assert cli.main(["paper", "fig14", "-o", str(out)]) == 0
    said = capsys.readouterr().out  # the files it wrote ('PNG and the numbers in JSON' was
    assert "replaced" not in said  # said of a study that writes a JSON alone: a trial)
    assert f"written: {(out / 'fig14.json').resolve()}\nwritten: {(out / 'fig14.png').resolve()}" \
        in said
    assert cli.main(["paper", "fig14", "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert f"replaced in {out}: fig14.json, fig14.png (files of the same names were there)" in said


def test_paper_list_and_paper_alone_show_the_studies(capsys):
    """'paper list' and 'paper' alone were argparse's errors, the list in --help only (a
    researcher's trial)."""
    from taichi_ocl import cli

    assert cli.main(["paper", "list"]) == 0
    said = capsys.readouterr().out
    assert said.startswith("studies:\n") and "  fig14 " in said
    assert cli.main(["paper"]) == 2
    both = capsys.readouterr()
    assert both.out == said and "give one of these (or all), e.g. taichi-ocl paper fig14" in both.err
