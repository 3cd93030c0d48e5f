"""The EN 50318 validation report and case variants."""

import dataclasses

import pytest

from taichi_ocl.config import BUNDLED, ConfigError, load_case
from taichi_ocl.validation import RANGES, validate_en50318
from taichi_ocl.variants import with_values


def test_variants_change_any_key_and_revalidate():
    c = load_case(BUNDLED / "en50318_250.toml")
    v = with_values(c, {"line.supports.registration_arm_mass_kg": 1.0,
                        "run.contact.stiffness_N_m": 1e5, "pantographs[0].static_force_N": 110.0})
    assert v.line.sections[0].supports.registration_arm_mass_kg == 1.0
    assert v.run.contact.stiffness_N_m == 1e5 and v.pantographs[0].static_force_N == 110.0
    assert c.line.sections[0].supports.registration_arm_mass_kg == 0.0  # the original is untouched
    with pytest.raises(ConfigError, match="unknown key 'line.suports' \\(did you mean 'line.supports'"):
        with_values(c, {"line.suports.registration_arm_mass_kg": 1.0})
    with pytest.raises(ConfigError, match="expected a number >= 0.0 \\[kg\\]"):
        with_values(c, {"line.supports.registration_arm_mass_kg": -1.0})


@pytest.mark.slow
def test_validation_report(taichi, tmp_path, monkeypatch):
    import taichi_ocl.validation as validation

    def sensitivity(speed, baseline):  # (the variants' runs: two stand-ins, one off a range)
        keys = list(RANGES[speed])
        return [("input A", dict.fromkeys(keys, 0.5), dict.fromkeys(keys, True)),
                ("input B", dict.fromkeys(keys, 9.0), {**dict.fromkeys(keys, True),
                                                       keys[0]: False})]

    monkeypatch.setattr(validation, "sensitivity", sensitivity)
    ok, report = validate_en50318(tmp_path)
    text = report.read_text()
    assert ok and "**Overall (the reference runs): all quantities pass.**" in text
    assert "Of the 4 sensitivity variants, 2 leave a range: input B (at 250 and 300 km/h). " \
        "The tables" in text  # (named where the verdict is: a verification engineer's trial)
    assert "| input B | +9.0 |" in text and "they are not part of the verdict" in text
    base = validation.RANGES[250.0]["mean_N"]  # the quantity off its range, where it goes
    assert "| no: mean Fm (N) 12" in text and f", range {base[0]:g}–{base[1]:g} |" in text
    assert text.count("| pass |") == len(RANGES[250.0]) + len(RANGES[300.0])
    assert "reconstructed" in text and "EN 50367 target" in text
    for name in ("contact_force_250.png", "uplift_300.png"):
        assert (tmp_path / name).stat().st_size > 10_000
        assert f"]({name})" in text


def _short_2018(n_panto: int):
    """The 2018 catenary cut to 8 spans (the central two analysed), 100 m between two
    pantographs: a run of a few seconds."""
    name = "en50318_2018_275_2panto.toml" if n_panto == 2 else "en50318_2018_275.toml"
    over = {"line.n_spans": 8, "output": {"points": [], "droppers": []},
            "analysis": {"stretch_start_m": 165.0, "stretch_end_m": 275.0}}
    if n_panto == 2:
        over["train.start_position_m"] = 100.0
        over["train.pantographs"] = [
            {"model": "en50318_2018_pantograph.toml", "static_force_N": 143.35625},
            {"model": "en50318_2018_pantograph.toml", "static_force_N": 143.35625,
             "offset_m": 100.0}]
    return load_case(BUNDLED / name, overrides=over)


def test_report_2018_of_a_short_run(taichi, tmp_path):
    """The 2018 report's machinery on a short two-pantograph run: every statistic per
    pantograph, the uplift split between the pantographs, the stitched variants as skipped,
    and no pass or fail anywhere."""
    from taichi_ocl import validation_2018 as v18

    ref = next(c for c in v18.CASES if c.run_file == "en50318_2018_275_2panto.toml")
    res = v18.run_case(ref, tmp_path, _short_2018(2))
    assert res.ran and len(res.stats) == 2 and (tmp_path / "en50318_2018_275_2panto.h5").is_file()
    # each support sample counts for the nearer pantograph: the larger share is the line's
    line_max = res.stats[0].max_uplift_at_supports_mm
    assert max(res.uplift_mm) == pytest.approx(line_max, abs=1e-12)
    assert all(0.0 < u <= line_max for u in res.uplift_mm)
    stitched = [v18.CaseResult(c, error=v18.SKIPPED_STITCHED) for c in v18.CASES
                if c.catenary == v18.STITCH]
    assert len(stitched) == 4 and all(c.run_file for c in v18.CASES)
    report = v18.write_report([res, *stitched], {}, tmp_path)
    text = report.read_text()
    assert report.name == "report_2018.md" and "**This is not a validation.**" in text[:400]
    assert text.count(f"**{v18.SKIPPED_STITCHED}**") == 4
    assert "4 cases with stitch wire not run (--no-stitched)" in text
    assert "| pass |" not in text and "FAIL" not in text and "range |" not in text
    # the caveat stands in the summary, which the terminal shows (a pantograph maker read the
    # table's figures against published ones: the prose that says why is in the file alone)
    from taichi_ocl.cli import _report_summary

    assert v18.SUMMARY_CAVEAT in _report_summary(text)
    for p, s in enumerate(res.stats):
        role = "1 of 2, leading" if p == 0 else "2 of 2, trailing"
        row = next(line for line in text.splitlines() if f"| 275 | {role} |" in line)
        assert f"| {s.mean_N:.1f} | {s.std_N:.1f} |" in row
        assert f"| {res.uplift_mm[p]:.1f} | {s.contact_loss_percent:.2f} | {s.target_mean_N:.1f} |" in row
    for name in ("contact_force_en50318_2018_275_2panto.png", "uplift_en50318_2018_275_2panto.png"):
        assert (tmp_path / name).stat().st_size > 10_000 and f"]({name})" in text


def test_validate_cli_knows_both_editions():
    from taichi_ocl.cli import VALIDATE_OUTPUT

    assert set(VALIDATE_OUTPUT) == {"en50318", "en50318-2018"}


@pytest.mark.parametrize("typed", ["en50318_2018", "EN50318-2018", "en 50318-2018"])
def test_validate_suggests_the_reference_meant(typed, capsys):
    """'validate en50318_2018' was told that validate takes no pantograph of the user's (a
    trial): a near name is answered with the one meant."""
    from taichi_ocl.cli import main

    assert main(["validate", typed]) == 2
    err = capsys.readouterr().err
    assert f"validate {typed}: no such reference; did you mean 'taichi-ocl validate " \
        "en50318-2018'? (expected one of en50318, en50318-2018)" in err


@pytest.mark.slow
def test_validation_report_2018(taichi, tmp_path):
    """The four cases without stitch wire really run; the report's numbers are those of the
    result files the runs wrote."""
    from taichi_ocl import validation_2018 as v18
    from taichi_ocl.result_file import read_results

    ok, report = v18.validate_en50318_2018(tmp_path, with_sensitivity=False, stitched=False)
    text = report.read_text()
    assert ok and "not a validation" in text and text.count(v18.SKIPPED_STITCHED) == 4
    assert "**4 of 4 cases ran; 4 cases with stitch wire not run" in text
    for v in (275, 320):
        for suffix, roles in (("", ["single"]), ("_2panto", ["1 of 2, leading",
                                                             "2 of 2, trailing"])):
            stem = f"en50318_2018_{v}{suffix}"
            r = read_results(tmp_path / f"{stem}.h5")
            assert r.complete
            uplift = v18.uplift_by_pantograph(r)
            for p, (s, role) in enumerate(zip(r.statistics(), roles, strict=True)):
                row = next(line for line in text.splitlines() if f"| {v} | {role} |" in line)
                assert (f"| {s.mean_N:.1f} | {s.std_N:.1f} | {s.mean_plus_3std_N:.1f} | "
                        f"{s.mean_minus_3std_N:.1f} | {s.max_N:.1f} | {s.min_N:.1f} | "
                        f"{uplift[p]:.1f} | {s.contact_loss_percent:.2f} |") in row
                assert abs(s.mean_N - s.target_mean_N) < 20.0  # the static force is the target
            for name in (f"contact_force_{stem}.png", f"uplift_{stem}.png"):
                assert (tmp_path / name).stat().st_size > 10_000 and f"]({name})" in text


def test_a_stitched_2018_case_runs_on_the_taichi_backend(taichi, tmp_path):
    """The stitched 2018 run file, cut to 8 spans and 0.3 s, on its own backend (Taichi): the
    stitch droppers carry the droppers nearest every support, the run keeps contact, its
    contact force equals the reference backend's to 1e-9, and its elasticity is evener."""
    import numpy as np

    from taichi_ocl import validation_2018 as v18
    from taichi_ocl.driver import simulate
    from taichi_ocl.elasticity import elasticity
    from taichi_ocl.model import build_model

    ref = next(c for c in v18.CASES if c.run_file == "en50318_2018_stitched_275.toml")
    over = {"line.n_spans": 8, "duration_s": 0.3,  # (the reference's 0.6 s: 28 s of the suite)
            "output": {"points": [], "droppers": []},
            "analysis": {"stretch_start_m": 5.0, "stretch_end_m": 20.0}}
    case = load_case(BUNDLED / ref.run_file, overrides=over)
    assert case.run.solver.backend == "taichi"
    res = v18.run_case(ref, tmp_path, case)
    assert res.ran and res.results.step_contact_force.min() > 0.0
    slow = simulate(load_case(BUNDLED / ref.run_file,
                              overrides={**over, "solver.backend": "reference"}))
    f, g = res.results.step_contact_force, slow.step_contact_force
    assert np.abs(f - g).max() <= 1e-9 * np.abs(g).max()
    m = res.results.model
    assert (m.dropper_mw >= 4 * m.stations.n).sum() == 2 * 7  # one each side of 7 supports
    plain = build_model(load_case(BUNDLED / "en50318_2018_275.toml", overrides=over))
    span = (165.0, 220.0)
    assert elasticity(m, stretch=span).nonuniformity < 0.5 * elasticity(plain, stretch=span).nonuniformity


def test_the_2018_report_sets_each_stitched_case_beside_the_one_without():
    """The stitched cases' figures beside those of the same case without stitch wire (a
    newcomer read more contact loss with the stitch wire as a fault: the report says whose
    design it is), and the stitch wire's assumed data among the inputs varied."""
    from types import SimpleNamespace

    import numpy as np

    from taichi_ocl import validation_2018 as v18

    def result(catenary, speed, std, loss, slack):
        ref = next(r for r in v18.CASES if r.catenary == catenary and r.speed == speed
                   and r.n_pantographs == 1)
        stats = [SimpleNamespace(std_N=std, contact_loss_percent=loss)]
        return v18.CaseResult(ref, stats, [0.0],
                              SimpleNamespace(samples={"slack_count": np.array(slack)}))

    cases = [result(v18.NO_STITCH, 320.0, 30.0, 0.97, [0, 1]),
             result(v18.STITCH, 320.0, 66.0, 5.25, [3, 4]),
             result(v18.STITCH, 275.0, 40.0, 0.5, [1])]  # (no case without stitch wire at 275)
    text = "\n".join(v18._stitch_effect(cases))
    assert "| 320 | the pantograph | 30.0 → 66.0 | 0.97 → 5.25 | 0.50 → 3.50 |" in text
    assert "| 275 |" not in text and v18.SENSITIVITY_POINTER in text
    assert "droppers slack at once on the whole line (mean over the run)" in text
    two = [dataclasses.replace(c, case=next(r for r in v18.CASES if r.catenary == c.case.catenary
                                            and r.speed == c.case.speed and r.n_pantographs == 2),
                               stats=c.stats * 2) for c in cases[:2]]
    rows = [ln for ln in v18._stitch_effect(two) if ln.startswith("| 320 |")]
    assert rows[0].endswith("| 0.50 → 3.50 |") and rows[1].endswith("| (the line's: above) |")
    # without the sensitivity runs it points to where they are, not to rows it left out (a
    # newcomer's trial)
    text = "\n".join(v18._stitch_effect(cases, with_sensitivity=False))
    assert v18.NO_SENSITIVITY_POINTER in text and "the sensitivity rows of its" not in text
    assert v18._stitch_effect([result(v18.STITCH, 275.0, 40.0, 0.5, [1])]) == []
    stitched = next(r for r in v18.CASES if r.catenary == v18.STITCH and r.n_pantographs == 1)
    plain = next(r for r in v18.CASES if r.catenary == v18.NO_STITCH)
    assert v18.sensitivity_inputs(plain) == v18.SENSITIVITY
    assert v18.sensitivity_inputs(stitched) == v18.SENSITIVITY + v18.STITCH_SENSITIVITY
    case = load_case(BUNDLED / stitched.run_file)
    for label, changes in v18.STITCH_SENSITIVITY:  # each a valid variant of the stitched case
        (key, value), = changes.items()
        assert with_values(case, changes, label).line.sections[0].stitch_wire.__dict__[
            key.rsplit(".", 1)[1]] == value


def test_the_2018_report_s_last_line_counts_the_runs_with_an_input_varied(tmp_path):
    """The closing line said '8 of 8 cases ran' of a report that also ran 22 variants (a
    trial): it counts them, and those that stopped."""
    from taichi_ocl import validation_2018 as v18

    results = [v18.CaseResult(ref, error="not run in this test") for ref in v18.CASES]
    sens = {"a.toml": [("pre-sag", {}), ("damping", None)], "b.toml": [("pre-sag", {})]}
    text = v18.write_report(results, sens, tmp_path).read_text()
    assert f"**0 of {len(v18.CASES)} cases ran (see above for why the others stopped), and 2 " \
        "of 3 runs with an input varied (each case's table of what the open assumptions change)" \
        in text
