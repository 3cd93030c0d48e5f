"""The README's Python example runs as written, and its Layout names every module."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_example_runs(taichi, tmp_path, monkeypatch, capsys):
    blocks = python_blocks()
    assert blocks, "the README has a Python example"
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        exec(compile(code, str(README), "exec"), {"__name__": "readme"})
    out = capsys.readouterr().out
    assert "Case('EN 50318 reference, 230 km/h [train.speed_km_h=230.0, line.n_spans=6" in out
    assert "mean " in out
    assert (tmp_path / "en50318_230.h5").is_file()


def test_readme_layout_names_every_module():
    root = Path(__file__).parent.parent
    text = (root / "README.md").read_text()
    layout = text[text.index("## Layout"):text.index("## Where to read on")]
    modules = [p for p in (root / "taichi_ocl").rglob("*.py") if p.name != "__init__.py"]
    missing = [str(p.relative_to(root)) for p in modules
               if p.name not in layout and f" {p.stem}" not in layout]
    assert not missing, f"README Layout does not name {missing}"


def test_readme_speed_table_is_the_load_benchmarks_last_run(tool):
    """The README's speed figures are those of one bench_load run, the committed one, idle and
    loaded, with the date, commit and machine (``tools/perf_table.py`` writes them)."""
    tool = tool("perf_table")
    assert tool.main(["--check"]) == 0, "run python tools/perf_table.py"
    import json
    res = json.loads(tool.RESULTS.read_text())
    table = tool.render(res)
    for name in ("idle", "idle-1thread", "busy", "pair"):  # idle and loaded, side by side
        s = res["versions"]["this tree"]["situations"][name]
        assert f"{s['median']:.1f}× ({s['worst']:.1f}×)" in table
    assert res["machine"]["cpu"] in table and f"{res['machine']['cores']} cores" in table


def test_speed_table_says_where_a_target_is_missed(tool):
    tool = tool("perf_table")
    res = {"machine": {"cpu": "cpu X", "cores": 2}, "date": "d", "commit": "c", "rounds": 1,
           "versions": {"this tree": {"whole_process_s": [3.0], "whole_process_cold_cache_s":
                                      [12.34], "situations": {
               "idle": {"median": 9.0, "worst": 8.0, "target": 8.5, "meets_target": False},
               "idle-1thread": {"median": 10.0, "worst": 10.0, "target": 8.0,
                                "meets_target": True}}}}}
    table = tool.render(res)
    assert "| idle, default settings | 9.0× (8.0×) | 8.5× | **no** |" in table
    assert "(the lone one-thread speed) | 10.0× (10.0×) | — | — |" in table
    assert "| 3.0–3.0 s | 1.55 s | **no** |" in table and "busy" not in table
    assert "every kernel compiles) | 12.3 s | — | — |" in table
    res["versions"]["this tree"]["situations"]["idle"].update(
        rates_x_real_time=[9.0, 8.0], threads=[{"steps_two_threads": 10},
                                              {"steps_two_threads": 0}])
    assert "Missed: idle, default settings: the slowest run (8.0×) stepped on one thread " \
           "throughout" in tool.render(res)
    text = f"a\n{tool.BEGIN}\nold\n{tool.END}\nb\n"
    assert tool.replace_table(text, table) == f"a\n{table}\nb\n"


def test_speed_table_compares_each_run_with_the_lone_run_of_its_round(tool):
    """Where the file has each run's ratio to its own round's lone one-thread run, that ratio
    decides "met" (the host's speed moves between minutes), and the host's speed is stated."""
    tool = tool("perf_table")
    res = {"machine": {"cpu": "cpu X", "cores": 2}, "date": "d", "commit": "c", "rounds": 2,
           "versions": {"this tree": {"whole_process_s": [3.0], "situations": {
               "idle-1thread": {"median": 6.0, "worst": 4.0, "target": 4.0,
                                "meets_target": True, "target_ratio": 0.8,
                                "worst_over_same_round_lone": 1.0, "host_probe_s": [0.3, 0.6]},
               "pair": {"median": 5.0, "worst": 3.5, "target": 4.0, "meets_target": False,
                        "target_ratio": 0.8, "worst_over_same_round_lone": 0.875,
                        "meets_target_same_round": True, "over_same_round_lone": [1.2, 0.875],
                        "rates_x_real_time": [6.5, 3.5], "host_probe_s": [0.3, 0.6],
                        "threads": [{"steps_two_threads": 0}, {"steps_two_threads": 0}]},
               "busy": {"median": 5.0, "worst": 4.5, "target": 4.0, "meets_target": True,
                        "target_ratio": 0.8, "worst_over_same_round_lone": 0.75,
                        "meets_target_same_round": False, "over_same_round_lone": [0.9, 0.75],
                        "rates_x_real_time": [5.5, 4.5], "host_probe_s": [0.3, 0.6],
                        "threads": [{"steps_two_threads": 0}, {"steps_two_threads": 5}]}}}}}
    table = tool.render(res)
    assert "| two runs started at once (each) | 5.0× (3.5×) | 0.88 | 0.80 | yes |" in table
    assert "| beside one busy process (normal priority) | 5.0× (4.5×) | 0.75 | 0.80 | **no** |" \
        in table
    assert "(the lone one-thread speed) | 6.0× (4.0×) | — | — | — |" in table
    assert "| 3.0–3.0 s | — | 1.55 s | **no** |" in table
    assert "took 0.30–0.60 s (2.0× between" in table
    assert "Missed: beside one busy process (normal priority): the run furthest below it " \
           "(4.5×, 0.75 of its round's lone one-thread run) stepped 5 of its steps" in table
    assert "Missed: two runs" not in table


def test_readme_states_the_en50318_acceptance_ranges_of_both_speeds():
    from taichi_ocl.validation import RANGES

    text = " ".join(README.read_text().split())

    def span(lo, hi, unit):
        return f"{lo:g}–{hi:g} {unit}".replace("-", "−")

    for speed, r in RANGES.items():
        stated = ", ".join([f"mean {span(*r['mean_N'], 'N')}", f"σ {span(*r['std_N'], 'N')}",
                            f"Fm+3σ {span(*r['mean_plus_3std_N'], 'N')}",
                            f"Fm−3σ {span(*r['mean_minus_3std_N'], 'N')}",
                            f"max {span(*r['max_N'], 'N')}", f"min {span(*r['min_N'], 'N')}",
                            f"uplift {span(*r['max_uplift_at_supports_mm'], 'mm')}",
                            "no contact loss"])
        assert stated in text, f"the README's ranges at {speed:g} km/h: {stated}"


def test_the_python_api_s_help_holds_no_notes_to_the_developers():
    """``help(ocl.Results)`` read "it compared unequal: a newcomer's trial" (a newcomer's
    trial): why a behaviour is as it is belongs in comments and private docstrings."""
    import pydoc

    import taichi_ocl as ocl

    for name in ocl.__all__:
        if isinstance(getattr(ocl, name), str):  # (the version)
            continue
        text = pydoc.render_doc(getattr(ocl, name), renderer=pydoc.plaintext)
        assert "newcomer" not in text and "trial" not in text, name
