"""Static elasticity (``taichi-ocl elasticity``): a closed form, an independent plain
implementation, statics that balance through slack droppers, the known shape along a span."""

import numpy as np
import pytest

from taichi_ocl.cli import main
from taichi_ocl.elasticity import StaticUplift, elasticity, format_summary
from taichi_ocl.model import build_model

from .cases import beam_line, case, honam_line


def _catenary(line):
    return build_model(case({"duration_s": 0.01}, line))


def _beam_series(x, length, tension, ei, force, terms=200_000):
    """Pinned-pinned tensioned beam under a point force at x: its deflection there, the modal
    sum of EI d4w/dx4 - T d2w/dx2 = F delta(x - a)."""
    k = np.arange(1, terms + 1) * np.pi / length
    return float(np.sum(2.0 * force / length * np.sin(k * x) ** 2 / (ei * k**4 + tension * k**2)))


def test_a_tensioned_beam_converges_to_the_closed_form_at_third_order():
    tension, length, ei, force, xs = 12000.0, 50.0, 130.0, 100.0, (5.0, 25.0)
    want = np.array([_beam_series(x, length, tension, ei, force) for x in xs])
    errors = []
    for h in (0.5, 0.25, 0.125):
        m = build_model(case({"duration_s": 0.01, "solver": {"element_length_m": h}},
                             beam_line(length, bending_stiffness_N_m2=ei, tension_N=tension)))
        solver = StaticUplift(m)
        got = np.array([solver.solve(x, force)[0] for x in xs])
        errors.append(np.abs(got / want - 1.0).max())
    assert errors[0] < 2e-3  # the default mesh, within 0.2 %
    assert errors[1] / errors[2] > 2.0**2.5 and errors[0] / errors[1] > 2.0**2.5


def _plain_static_uplift(model, x, force, max_iter=50):
    """The reference: the whole system's tangent (``reference.tangent``) with the slack
    droppers' springs out, a dense dropper matrix, one sparse solve per active-set round."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from taichi_ocl.reference import tangent
    from taichi_ocl.state import Flags
    from taichi_ocl.system import contact_point

    cp = contact_point(model, x, model.service_section(x))
    f_ext = np.zeros(model.n_total)
    f_ext[cp.dofs] = force * cp.shape
    w = np.zeros((model.n_total, model.n_droppers))
    w[model.dropper_mw, np.arange(model.n_droppers)] = 1.0
    w[model.dropper_cw, np.arange(model.n_droppers)] = -1.0
    unit = np.zeros(model.n_total)
    unit[model.fixed] = 1.0
    slack = np.zeros(model.n_droppers, dtype=bool)
    for _ in range(max_iter):
        flags = Flags(slack, np.zeros((0, 2), dtype=bool), np.zeros(0, dtype=bool))
        k = tangent(model, flags, 0.0)[0] + sp.diags(unit)
        u = spla.spsolve(k.tocsc(), f_ext + w[:, slack] @ model.dropper_f0[slack])
        new = model.dropper_f0 + model.dropper_kd * (w.T @ u) < 0.0
        if np.array_equal(new, slack):
            return float(cp.shape @ u[cp.dofs])
        slack = new
    raise RuntimeError(f"static dropper states did not settle at x = {x} m")


def test_equals_the_plain_active_set_solution_through_slack_droppers():
    m = _catenary(honam_line(3))
    solver = StaticUplift(m)
    for x, force in ((52.5, 100.0), (75.0, 100.0), (75.0, 400.0), (97.0, 800.0)):
        up, u, slack = solver.solve(x, force)
        assert up == pytest.approx(_plain_static_uplift(m, x, force), rel=1e-9)
        if force >= 400.0:
            assert slack.any()  # the large forces do slacken droppers


def test_statics_balance_and_dropper_states_are_consistent():
    m = _catenary(honam_line(3))
    solver = StaticUplift(m)
    for x, force in ((75.0, 100.0), (75.0, 600.0)):
        _, u, slack = solver.solve(x, force)
        assert solver.residual(u, slack, x, force) <= 1e-9 * force
        tension = m.dropper_f0 + m.dropper_kd * (u[m.dropper_mw] - u[m.dropper_cw])
        assert (tension[~slack] >= 0.0).all() and (tension[slack] < 0.0).all()


def test_a_simple_catenary_is_stiffest_near_its_supports():
    m = _catenary(honam_line(3))
    res = elasticity(m)  # the central span, 50-100 m
    assert (res.x_m[0], res.x_m[-1]) == (50.0, 100.0)
    s = res.summary()
    assert 60.0 <= s["x_max_m"] <= 90.0  # softest in the middle part of the span
    assert s["x_min_m"] <= 55.0 or s["x_min_m"] >= 95.0  # stiffest at a support's dropper
    assert 0.1 < s["nonuniformity"] < 0.9


def test_the_droppers_and_supports_are_among_the_positions_whatever_the_step():
    """The curve's cusps are at the droppers: its minimum and non-uniformity moved with the step
    (0.182 / 0.190 / 0.224 mm/N at 0.5 / 1 / 7 m: a newcomer's trial); now every dropper and
    support is computed, the grid starts at the stretch's start and keeps its step."""
    m = _catenary(honam_line(3))
    fine, coarse = elasticity(m, step_m=0.5), elasticity(m, step_m=7.0)
    st = m.stations
    marks = st.x[np.r_[st.dropper, st.support]]
    marks = marks[(marks >= 50.0) & (marks <= 100.0)]
    assert np.isin(marks, coarse.x_m).all() and np.isin(marks, fine.x_m).all()
    assert np.isin(50.0 + 7.0 * np.arange(8), coarse.x_m).all()  # 50, 57, ..., 99 (not 7.14)
    assert set(coarse.x_m) == set(50.0 + 7.0 * np.arange(8)) | set(marks) | {100.0}
    f, c = fine.summary(), coarse.summary()
    assert c["min_mm_N"] == f["min_mm_N"] and c["x_min_m"] == f["x_min_m"]
    assert f["x_min_m"] in marks  # the stiffest point is a dropper's or a support's
    odd = _catenary(honam_line(5, span_length_m=55.8))  # supports at 111.6, 167.39999999999998
    lo, hi = (odd.stations.x[odd.stations.support][k] for k in (2, 3))  # m: both ends kept
    got = elasticity(odd, stretch=(lo, hi))
    assert (got.x_m[0], got.x_m[-1]) == (lo, hi) and np.all(np.diff(got.x_m) > 1e-9)
    finer = elasticity(m, step_m=0.25).summary()["mean_mm_N"]  # a mean along the line, not of
    assert abs(f["mean_mm_N"] / finer - 1.0) < 1e-3  # the points (spaced unevenly now)


def test_the_line_s_end_spans_are_left_out_of_the_figures(capsys):
    # --from 0 --to 600 gave 'min 0.0000 mm/N at 0 m, non-uniformity 100 %' (the anchored end:
    # a newcomer's trial); the end spans are computed, plotted, and left out of the figures
    m = _catenary(honam_line(3))
    whole = elasticity(m, stretch=(0.0, 150.0), step_m=1.0)
    central = elasticity(m, step_m=1.0)
    st = m.stations
    marks = st.x[np.r_[st.dropper, st.support]]
    assert np.array_equal(whole.x_m, np.unique(np.r_[np.arange(151.0), marks[marks <= 150.0]]))
    s = whole.summary()
    assert (s["counted_from_m"], s["counted_to_m"]) == (50.0, 100.0)
    assert s["min_mm_N"] == pytest.approx(central.summary()["min_mm_N"])
    assert whole.nonuniformity == pytest.approx(central.nonuniformity)
    text = format_summary(whole)
    assert "counted 50-100 m: the line's end spans" in text
    assert "counted" not in format_summary(central)
    alone = elasticity(m, stretch=(0.0, 50.0), step_m=1.0)  # asked for the end span alone
    assert (alone.summary()["counted_from_m"], alone.summary()["counted_to_m"]) == (0.0, 50.0)


def test_slips_of_unit_in_the_force_and_the_stretch_are_warned_of(caplog):
    """100000 N for 100 gave 118 m of uplift, a stretch in km a few points near the anchor, in
    silence (a newcomer's trial)."""
    import logging

    m = _catenary(honam_line(3))
    with caplog.at_level(logging.WARNING):
        elasticity(m, step_m=1.0)
    assert not caplog.records  # (the central span under 100 N: nothing to say)
    with caplog.at_level(logging.WARNING):
        elasticity(m, force_N=1.0e5, step_m=1.0)
        elasticity(m, stretch=(0.05, 0.1), step_m=0.01)
    texts = [r.getMessage() for r in caplog.records]
    assert texts[0].startswith("elasticity: force = 100000 N: elasticity is quoted under a "
                               "steady force of about 100 N")
    assert "the stretch 0.05-0.1 m is shorter than a tenth of a span (50 m; are its ends in " \
        "km?)" in texts[1]
    assert "lies in an end span of the line" in texts[2] and len(texts) == 3
    caplog.clear()
    with caplog.at_level(logging.WARNING):  # a force in kN (went unsaid: a designer's trial)
        elasticity(m, force_N=0.1, step_m=1.0)
    (said,) = [r.getMessage() for r in caplog.records]
    assert said.startswith("elasticity: force = 0.1 N: elasticity is quoted under a steady "
                           "force of about 100 N, a pantograph's (is it in kN?)")


def test_the_command_writes_csv_and_png_and_refuses_bad_input(tmp_path, capsys):
    line = tmp_path / "cat.toml"
    line.write_text("""[line]
n_spans = 3
span_length_m = 50.0
dropper_positions_m = [5.0, 25.0, 45.0]
[line.contact_wire]
tension_N = 12000.0
linear_density_kg_m = 0.987
bending_stiffness_N_m2 = 130.0
[line.messenger_wire]
tension_N = 12000.0
linear_density_kg_m = 0.605
bending_stiffness_N_m2 = 29.0
[line.droppers]
stiffness_N_m = 1e5
[line.supports]
registration_arm_stiffness_N_m = 213.0
bracket_stiffness_N_m = 2e6
""")
    assert main(["elasticity", str(line), "-o", str(tmp_path), "--step", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "non-uniformity (max - min)/(max + min)" in out
    csv_path = tmp_path / "cat_elasticity.csv"
    assert csv_path.read_text().splitlines()[0] == \
        "position_m,uplift_mm,elasticity_mm_per_N,slack_droppers,force_N"  # a plain header
    rows = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    assert rows.shape == (51, 5) and (rows[:, 4] == 100.0).all()
    assert (tmp_path / "cat_elasticity.png").stat().st_size > 0
    assert "written: " in out
    assert main(["elasticity", str(line), "-o", str(tmp_path), "--step", "1.0"]) == 0
    assert f"replaced: {csv_path}" in capsys.readouterr().out  # as plot and export say it
    new = tmp_path / "new" / "sub"  # a folder it makes is said, as plot, export and run say it
    assert main(["elasticity", str(line), "-o", str(new), "--step", "5.0"]) == 0
    assert f"created the folder {new} (it did not exist)\nwritten: {new}/cat_elasticity.csv" \
        in capsys.readouterr().out
    assert main(["elasticity", str(tmp_path / "nope.toml")]) == 2
    assert "nope.toml: file not found" in capsys.readouterr().err
    assert main(["elasticity", str(line), "--from", "60"]) == 2
    assert "give both --from and --to" in capsys.readouterr().err
    assert main(["elasticity", str(line), "--from", "100", "--to", "60"]) == 2
    assert "stretch = (100.0, 60.0): expected 0 <= from < to <= 150.0 [m]" in \
        capsys.readouterr().err


def test_an_impossible_pre_sag_names_the_file_and_the_dropper_by_span(tmp_path, capsys):
    """The line file's name, not '(line <inline>)', and which dropper of which span (the index
    counts from 0, as the output keys do: a newcomer read 'dropper 1' as the first)."""
    from taichi_ocl.config import BUNDLED

    line = tmp_path / "steep.toml"
    line.write_text((BUNDLED / "en50318_catenary.toml").read_text().replace(
        "presag_ratio = ", "presag_ratio = 0.03 #"))
    assert main(["elasticity", str(line), "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{line}: statics: dropper 0 (the 1st of span 0) at x = " in err
    assert "<inline>" not in err and "would need to push" in err
    run = tmp_path / "run.toml"  # a run file's line: both named
    run.write_text((BUNDLED / "en50318_250.toml").read_text().replace(
        'line = "en50318_catenary.toml"', 'line = "steep.toml"'))
    assert main(["elasticity", str(run), "-o", str(tmp_path)]) == 2
    assert f"{run} (line steep.toml): statics: dropper 0" in capsys.readouterr().err


def test_the_figure_names_the_line_and_the_stretch(tmp_path, monkeypatch):
    """Its title gave the force and the non-uniformity, not which line over which stretch (a
    newcomer's trial)."""
    import matplotlib.pyplot as plt
    import numpy as np

    from taichi_ocl.elasticity import Elasticity, write

    x = np.linspace(240.0, 300.0, 61)
    result = Elasticity(x, 1e-3 * (20.0 + np.sin(x)), 100.0, np.zeros(len(x), dtype=int),
                        np.array([240.0, 300.0]))
    figures = []
    monkeypatch.setattr(plt, "close", figures.append)
    write(result, tmp_path, "cat")
    monkeypatch.undo()
    title = figures[0].axes[0].get_title()
    assert title.startswith("cat\nstatic elasticity under 100 N, 240-300 m, non-uniformity ")
    plt.close(figures[0])


def test_the_summary_names_the_line_s_stitch_wire_and_where_droppers_go_slack():
    """The output said neither that the line has a stitch wire nor which dropper went slack
    where ('droppers slack at most: 1': a trial)."""
    import numpy as np

    from taichi_ocl.config import BUNDLED
    from taichi_ocl.elasticity import Elasticity, describe_line, model_of_line

    stitched = model_of_line(BUNDLED / "en50318_2018_stitched_catenary.toml")
    assert describe_line(stitched).endswith(": 20 spans; a stitch wire at every intermediate "
                                            "support (18 m, 2.8 kN)")
    plain = model_of_line(BUNDLED / "en50318_2018_catenary.toml")
    assert describe_line(plain).endswith(": 20 spans; no stitch wire")
    x = np.arange(0.0, 10.0)
    slack = np.array([0, 1, 1, 0, 0, 2, 0, 2, 2, 1])
    result = Elasticity(x, np.full(10, 1e-3), 100.0, slack, np.array([0.0, 9.0]))
    assert "droppers slack at most: 2, with the force at 5 m, 7-8 m (the CSV's column " \
        "slack_droppers)" in format_summary(result)


def test_two_lines_side_by_side_and_a_line_changed_with_set(tmp_path, capsys):
    """The stitched and the plain 2018 catenaries could be computed one call each only, their
    curves never together, and a tension variant needed a line file of its own; equal extremes
    (both ends of a span) were given at one of their places (a designer's trial)."""
    from taichi_ocl.elasticity import elasticity, model_of_line

    plain, stitched = "en50318_2018_catenary.toml", "en50318_2018_stitched_catenary.toml"
    assert main(["elasticity", plain, stitched, "-o", str(tmp_path), "--step", "2.5"]) == 0
    out = capsys.readouterr().out
    alone = [elasticity(model_of_line(n), 100.0, None, 2.5).nonuniformity for n in (plain,
                                                                                     stitched)]
    assert (f"Non-uniformity: en50318_2018_catenary {100 * alone[0]:.1f} %, "
            f"en50318_2018_stitched_catenary {100 * alone[1]:.1f} %") in out
    assert alone[1] < alone[0]  # (the stitch wire evens it)
    for name in ("en50318_2018_catenary_elasticity.csv", "en50318_2018_stitched_catenary_"
                 "elasticity.csv", "elasticity_compare.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert "min 0.1675 mm/N at 499.5 and 545.5 m" in out  # (both ends of the span)
    # a line key changed for every line given, and the files named for it
    assert main(["elasticity", plain, "--set", "line.contact_wire.tension_N=25000", "-o",
                 str(tmp_path), "--step", "2.5"]) == 0
    out = capsys.readouterr().out
    harder = elasticity(model_of_line(plain, None, {"line.contact_wire.tension_N": 25000.0}),
                        100.0, None, 2.5)
    assert harder.summary()["mean_mm_N"] < elasticity(model_of_line(plain), 100.0, None,
                                                      2.5).summary()["mean_mm_N"]
    assert f"mean {harder.summary()['mean_mm_N']:.4f} mm/N" in out
    assert (tmp_path / "en50318_2018_catenary_contact_wire.tension_N=25000_elasticity.csv").exists()
    assert main(["elasticity", plain, "--set", "train.speed_km_h=300"]) == 2  # (no run here)
    assert "the elasticity is the line's; expected a line key" in capsys.readouterr().err
