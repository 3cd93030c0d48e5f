"""Long lines: tension sections, overlaps, several trains, section scheduling, streaming."""

import numpy as np
import pytest

from taichi_ocl.config import ConfigError, build_case
from taichi_ocl.driver import simulate
from taichi_ocl.model import build_model
from taichi_ocl.taichi_solver import make_solver

from .cases import DSA380, EN_PANTOGRAPH, case, honam_line, sectioned_line

SPEED = 200.0  # km/h
OUT = {"every_step": True, "checkpoint_interval_s": 0.0}


def _run(start, end=None, duration=None, pantographs=None, **solver):
    run = {"train": {"speed_km_h": SPEED, "start_position_m": start,
                     "pantographs": pantographs or [{"model": "a", "static_force_N": 120.0}]},
           "output": OUT, "solver": solver}
    if duration is not None:
        run["duration_s"] = duration
    else:
        run["end_position_m"] = end
    return run


# ----------------------------------------------------------------------------- configuration

def test_sections_repeat_override_and_check():
    line = sectioned_line(3, 6, 3)
    line["sections"] = [dict(honam_line(6), repeat=2),
                        dict(honam_line(6), presag_ratio=0.001, n_spans=8)]
    c = case(_run(20.0, duration=0.1), line, [DSA380])
    secs = c.line.sections
    assert len(secs) == 3 and secs[2].n_spans == 8 and secs[2].presag_ratio == 0.001
    assert c.line.section_starts() == (0.0, 150.0, 300.0)
    assert c.line.length_m == 300.0 + 400.0
    assert c.line.n_spans == 6 + 6 + 8 - 2 * 3
    middle = sectioned_line(3, 5, 3)  # a section between two overlaps needs twice the overlap
    with pytest.raises(ConfigError, match=r"sections\[1\].n_spans' = 5: expected at least 2 x "
                                          "overlap_spans = 6 spans for a section between two.* "
                                          r"\(section 1 of the line: \[\[line.sections\]\] "
                                          r"entry 0, repeated\)"):  # (a file of one entry,
        case(_run(20.0, duration=0.1), middle, [DSA380])  # repeat = 3: no sections[1], a trial)
    end = sectioned_line(2, 3, 3)  # the line's ends: an overlap and a span of their own
    with pytest.raises(ConfigError, match=r"sections\[0\].n_spans' = 3: expected at least "
                                          r"overlap_spans \+ 1 = 4 spans for the line's first"):
        case(_run(20.0, duration=0.1), end, [DSA380])
    ends = sectioned_line(3, 6, 3)
    ends["sections"] = [honam_line(4), honam_line(6), honam_line(4)]
    assert case(_run(20.0, duration=0.1), ends, [DSA380]).line.section_starts() == (0.0, 50.0,
                                                                                   200.0)
    odd = sectioned_line(2, 6, 3)
    odd["sections"] = [honam_line(6), dict(honam_line(6), span_pattern_m=[50.0, 45.0],
                                           dropper_pattern_m=[[10.0, 40.0], [10.0, 35.0]])]
    with pytest.raises(ConfigError, match="overlap spans equal to the last 3 spans"):
        case(_run(20.0, duration=0.1), odd, [DSA380])
    typo = dict(sectioned_line(2, 6, 3), overlap_span=2)
    with pytest.raises(ConfigError, match="did you mean 'overlap_spans'"):
        case(_run(20.0, duration=0.1), typo, [DSA380])


def test_sections_from_a_catenary_file_with_overrides(tmp_path):
    (tmp_path / "cat.toml").write_text(
        "[line]\nn_spans = 4\nspan_length_m = 50.0\n"
        "contact_wire = { tension_N = 12000.0, linear_density_kg_m = 0.987, "
        "bending_stiffness_N_m2 = 130.0 }\n"
        "supports = { registration_arm_stiffness_N_m = 213.0, bracket_stiffness_N_m = 2.0e6 }\n")
    (tmp_path / "line.toml").write_text(
        "[line]\noverlap_spans = 2\n[[line.sections]]\ncatenary = \"cat.toml\"\nrepeat = 2\n"
        "[[line.sections]]\ncatenary = \"cat.toml\"\nn_spans = 6\n"
        "contact_wire = { tension_N = 15000.0 }\n"
        "[line.sections.supports]\nregistration_arm_stiffness_N_m = 200.0\n"
        "bracket_stiffness_N_m = 1.0e6\n")
    from taichi_ocl.config import load_line
    line = load_line(tmp_path / "line.toml")
    assert [s.n_spans for s in line.sections] == [4, 4, 6]
    assert line.sections[2].contact_wire.tension_N == 15000.0
    assert line.sections[2].contact_wire.linear_density_kg_m == 0.987  # merged, not replaced
    assert line.section_starts() == (0.0, 100.0, 200.0)
    assert line.sections[2].supports.registration_arm_stiffness_N_m == 200.0
    assert line.sections[0].supports.registration_arm_stiffness_N_m == 213.0


def test_span_patterns():
    line = honam_line(5, span_pattern_m=[50.0, 40.0], dropper_pattern_m=[[5.0, 25.0, 45.0],
                                                                          [10.0, 30.0]])
    c = case(_run(20.0, duration=0.05), line, [DSA380])
    assert c.line.sections[0].span_lengths() == (50.0, 40.0, 50.0, 40.0, 50.0)
    assert c.line.length_m == 230.0
    m = build_model(c)
    assert np.allclose(m.stations.x[m.stations.support], [0, 50, 90, 140, 180, 230])
    assert np.allclose(m.stations.x[m.stations.dropper][:5], [5, 25, 45, 60, 80])
    with pytest.raises(ConfigError, match=r"dropper_pattern_m\[1\]\[1\]' = 45.0: expected a "
                                          r"position strictly inside span 1 \(0, 40.0\)"):
        case(_run(20.0, duration=0.05),
             honam_line(5, span_pattern_m=[50.0, 40.0], dropper_pattern_m=[[5.0], [10.0, 45.0]]),
             [DSA380])


def test_trains_config():
    run = {"trains": [{"speed_km_h": 200.0, "start_position_m": 120.0,
                       "pantographs": [{"model": "a"}, {"model": "a", "offset_m": 20.0}]},
                      {"speed_km_h": 100.0, "start_position_m": 40.0,
                       "pantographs": [{"model": "b"}]}],
           "duration_s": 0.5, "output": OUT}
    c = build_case(run, honam_line(8), [DSA380, DSA380, EN_PANTOGRAPH])
    m = build_model(c)
    assert np.allclose(m.panto_x0, [120.0, 100.0, 40.0])
    assert np.allclose(m.panto_speed * 3.6, [200.0, 200.0, 100.0])
    assert list(m.panto_train) == [0, 0, 1]
    both = dict(run, train={"speed_km_h": 10.0, "pantographs": [{"model": "a"}]})
    with pytest.raises(ConfigError, match="either 'train' or 'trains'"):
        build_case(both, honam_line(8), [DSA380] * 4)
    bad = {**run, "trains": [run["trains"][0], dict(run["trains"][1], start_position_m=900.0)]}
    with pytest.raises(ConfigError, match=r"trains\[1\].pantographs\[0\]' = 900.0: expected a "
                                          r"start position on the line \[0, 400.0\]"):
        build_case(bad, honam_line(8), [DSA380] * 3)


@pytest.mark.slow
def test_two_trains_run_at_their_own_speeds(taichi):
    run = {"trains": [{"speed_km_h": 200.0, "start_position_m": 200.0,
                       "pantographs": [{"model": "a"}]},
                      {"speed_km_h": 90.0, "start_position_m": 40.0,
                       "pantographs": [{"model": "b"}]}],
           "duration_s": 0.6, "output": OUT}
    r = simulate(build_case(run, honam_line(8), [DSA380, EN_PANTOGRAPH]))
    t = r.samples["time"]
    assert np.allclose(r.samples["position"], np.c_[200.0 + t * 200 / 3.6, 40.0 + t * 90 / 3.6])
    assert r.step_contact_force.mean(axis=0).min() > 50.0


# ----------------------------------------------------------------------------- overlap

def test_overlap_geometry():
    c = case(_run(20.0, duration=0.1), sectioned_line(2, 6, 3, rise=0.3), [DSA380])
    m = build_model(c)
    a, b = m.sections
    assert (a.x0, a.x1, b.x0, b.x1) == (0.0, 300.0, 150.0, 450.0)
    assert a.service == (0.0, 225.0) and b.service == (225.0, 450.0)
    # at the anchors of the overlap each wire is raised by the rise, at its middle by nothing
    assert m.static_height(300.0, a) == pytest.approx(0.3, abs=1e-12)
    assert m.static_height(150.0, b) == pytest.approx(0.3, abs=1e-12)
    assert m.static_height(225.0, a) == pytest.approx(m.static_height(225.0, b), abs=2e-4)
    assert m.static_height(100.0) == pytest.approx(0.0, abs=1e-12)  # a support, no rise
    # the leaving wire rises monotonically towards its anchor (at the supports)
    sup = [m.static_height(x, a) for x in (200.0, 250.0, 300.0)]
    assert sup[0] < sup[1] < sup[2]
    assert m.contact_sections(160.0) == [a, b] and m.contact_sections(100.0) == [a]


def test_overlap_statics_balance_with_the_raised_wire_held_by_its_droppers():
    from taichi_ocl.statics import presag_target

    flat = build_model(case(_run(20.0, duration=0.1), sectioned_line(2, 6, 3, rise=0.0),
                            [DSA380]))
    m = build_model(case(_run(20.0, duration=0.1), sectioned_line(2, 6, 3, rise=0.3), [DSA380]))
    s = m.static
    # every wire in equilibrium at every free DOF, the supports carry the whole weight
    assert s.out_of_balance_N <= 1e-9 * s.weight
    assert s.contact_reaction.sum() + s.messenger_reaction.sum() == pytest.approx(s.weight,
                                                                                  rel=1e-12)
    a, b = m.sections
    st = m.stations
    for sec, rising in ((a, lambda x: np.clip((x - 225.0) / 75.0, 0, 1)),
                        (b, lambda x: np.clip((225.0 - x) / 75.0, 0, 1))):
        d = np.arange(*sec.droppers)
        x = st.x[st.dropper[d]]
        raised = 0.3 * rising(x) ** 2 * (2.0 - rising(x))
        target = presag_target((x - sec.x0) % 50.0, 50.0, 0.0005) + raised
        assert np.allclose(s.contact_v[st.dropper[d]], target, atol=1e-12, rtol=0.0)
        # the messenger stays at system height at the brackets: the droppers are shorter
        length = s.messenger_v[st.dropper[d]] - s.contact_v[st.dropper[d]]
        flat_length = flat.static.messenger_v[st.dropper[d]] - flat.static.contact_v[st.dropper[d]]
        high = raised > 0.05
        assert high.any() and np.all(flat_length[high] - length[high] > 0.5 * raised[high])
        sup = st.support[(st.support >= sec.stations[0]) & (st.support < sec.stations[1])]
        assert np.allclose(s.messenger_v[sup], 1.2, atol=1e-12)
    # the droppers near the rise hold the raised wire with other forces than the level one's
    change = np.abs(s.dropper_force - flat.static.dropper_force)
    assert change.max() > 5.0 and change[np.abs(st.x[st.dropper] - 100.0) < 30.0].max() < 1e-9
    # the rise climbs into the anchor (not level there) and starts level at the middle
    eps = 0.5
    assert (m.static_height(300.0, a) - m.static_height(300.0 - eps, a)) / eps > 0.3 / 75.0 * 0.9
    assert m.static_height(225.0, a) == pytest.approx(m.static_height(225.0, b), abs=1e-12)


def test_an_overlap_rise_the_droppers_cannot_hold_is_refused():
    with pytest.raises(ConfigError, match="the raised wire of the overlap cannot be held by "
                                          "tension-only droppers; lower 'overlap_rise_m'"):
        build_model(case(_run(20.0, duration=0.1), sectioned_line(2, 6, 3, rise=2.0),
                         [DSA380]))
    with pytest.raises(ConfigError, match="the contact wire raised for the overlap reaches "
                                          "0.030 m above the messenger wire"):
        build_model(case(_run(20.0, duration=0.1), sectioned_line(2, 6, 3, rise=1.15),
                         [DSA380]))


def test_an_overlap_level_over_its_middle_span_rises_in_the_outer_ones(taichi):
    """``overlap_level_m``: both wires at running height over the overlap's central span, each
    rising to its anchor from the support where the level stretch ends (a 3-span overlap's
    wire out of running was 56 mm up at the inner support, where the pantograph met it: a
    newcomer's trial). Statics balance; the handover carries the force smoothly."""
    from taichi_ocl.statics import presag_target

    line = dict(sectioned_line(2, 6, 3, rise=0.3), overlap_level_m=50.0)
    m = build_model(case(_run(20.0, duration=0.1), line, [DSA380]))
    a, b = m.sections
    s, st = m.static, m.stations
    assert s.out_of_balance_N <= 1e-9 * s.weight
    for x in (200.0, 225.0, 250.0):  # the central span (its supports at 200 and 250 m)
        assert m.static_height(x, a) == pytest.approx(m.static_height(x, b), abs=1e-12)
    assert m.static_height(300.0, a) == pytest.approx(0.3, abs=1e-12)
    for sec, rising in ((a, lambda x: np.clip((x - 250.0) / 50.0, 0, 1)),
                        (b, lambda x: np.clip((200.0 - x) / 50.0, 0, 1))):
        d = np.arange(*sec.droppers)
        x = st.x[st.dropper[d]]
        target = presag_target((x - sec.x0) % 50.0, 50.0, 0.0005) + \
            0.3 * rising(x) ** 2 * (2.0 - rising(x))
        assert np.allclose(s.contact_v[st.dropper[d]], target, atol=1e-12, rtol=0.0)
    with pytest.raises(ConfigError, match=r"'line.overlap_level_m' = 150.0: expected less than "
                                          r"the overlap of sections 0 and 1, 150 m \(3 spans\)"):
        case(_run(20.0, duration=0.1), dict(line, overlap_level_m=150.0), [DSA380])
    # shorter, but leaving a rise too steep for the droppers: the fix names the key (it said
    # "even a level wire (no pre-sag) would need it to push": a newcomer's trial)
    for level in (100.0, 140.0):
        with pytest.raises(ConfigError, match=rf"would need to push .*shorten 'overlap_level_m' "
                                              rf"\(= {level:g} m\) or lengthen the overlap"):
            build_model(case(_run(20.0, duration=0.1), dict(line, overlap_level_m=level),
                             [DSA380]))
    r = simulate(case(_run(150.0, end=300.0), dict(line, overlap_rise_m=0.15), [DSA380]))
    f_ch = r.samples["channel_force"][:, 0]
    x = r.samples["position"][:, 0]
    level = (x > 200.0) & (x < 250.0)  # both wires at one height: they share the force
    share = f_ch[level].mean(axis=0) / f_ch[level].sum(axis=1).mean()
    assert np.all(share > 0.35), share
    assert f_ch[x < 165.0, 1].max() == 0.0 and f_ch[x > 270.0, 0].mean() < 3.0  # before, after
    total = r.step_contact_force[:, 0]
    assert np.abs(np.diff(total)).max() < 40.0  # N per 1 ms step: no jump at the handover


@pytest.mark.parametrize("start", [220.0, 240.0])
def test_a_pantograph_starting_between_two_level_wires_presses_them_with_its_force(taichi,
                                                                                   start):
    """At t = 0 a pantograph presses the static wires with its static force: between an
    overlap's two wires at one height it pressed each with all of it (240 N for 120 N: a
    feature audit). Now they share it, whichever section is in service there."""
    line = dict(sectioned_line(2, 6, 3, rise=0.3), overlap_level_m=50.0)
    run = _run(start, duration=0.02, pantographs=[{"model": "a", "static_force_N": 120.0}])
    for backend in ("taichi", "reference"):
        r = simulate(case(run, line, [DSA380]), backend=backend)
        f = r.samples["channel_force"][0, 0]
        assert r.step_contact_force[0, 0] == pytest.approx(120.0, rel=1e-9), backend
        assert f == pytest.approx([60.0, 60.0], rel=1e-5), backend  # (heights to 1e-9 m)
    # a pantograph where the other wire is raised presses the running one alone, as before
    r = simulate(case(_run(180.0, duration=0.02), line, [DSA380]))
    assert list(r.samples["channel_force"][0, 0]) == [pytest.approx(120.0, rel=1e-9), 0.0]


@pytest.fixture(scope="module")
def through_overlap(taichi, tmp_path_factory):
    """One pantograph through the overlap of two sections (with its output file)."""
    run = dict(_run(150.0, end=300.0), analysis={"stretch_start_m": 200.0})  # (both sections)
    c = case(run, sectioned_line(2, 6, 3, rise=0.15), [DSA380])
    out = tmp_path_factory.mktemp("overlap") / "overlap.h5"
    r = simulate(c, output=out)
    r.extras["file"] = out
    return r


def test_statistics_per_section_in_the_file_and_the_report(through_overlap):
    import h5py

    from taichi_ocl.cli import format_statistics
    r = through_overlap
    per = r.section_statistics()
    assert len(per) == 2 and per[0][0].samples > 0 and per[1][0].samples > 0
    assert abs(per[0][0].samples + per[1][0].samples - r.statistics()[0].samples) <= 1
    with h5py.File(r.extras["file"]) as f:
        assert f["sections/statistics/1/0"].attrs["mean_N"] == pytest.approx(per[1][0].mean_N)
        assert list(f["sections/x_start"][()]) == [0.0, 150.0]
        assert f["pantographs/channel_force"].shape[1:] == (1, 2)
        # each section's droppers, numbered section after section (the key's doc says so)
        ranges = f["sections/dropper_range"][()]
        x = f["static/dropper_x"][()]
    m = r.model
    assert ranges[0][0] == 0 and ranges[0][1] == ranges[1][0] and ranges[1][1] == len(x)
    for sec, (d0, d1) in zip(m.sections, ranges, strict=True):
        assert sec.x0 < x[d0:d1].min() and x[d0:d1].max() < sec.x1
    assert x[ranges[1][0]] < x[ranges[0][1] - 1]  # the overlap: not in order along the line
    text = format_statistics(r)
    lo, hi = max(m.sections[1].service[0], m.stretch[0]), min(m.sections[1].service[1], m.stretch[1])
    assert hi > lo  # each row says where its statistics are from (a newcomer asked)
    assert "Per tension section" in text and f"section 1 ({lo:.0f}-{hi:.0f} m), pantograph 0" in text
    import dataclasses  # a section's part of a few metres is said to be short (10 m of one gave
    # its statistics unremarked: a trial)
    narrow = dataclasses.replace(r, model=dataclasses.replace(m, stretch=(215.0, 300.0)))
    assert "section 0 (215-225 m, short: few samples), pantograph 0" in format_statistics(narrow)
    assert "short: few samples" not in text
    assert list(r.support_section) == [0] * 5 + [1] * 5  # (an overlap's supports: twice)
    assert np.array_equal(r.support_x[5:7], r.support_x[3:5])  # 200 and 250 m
    # and in the exported statistics (they were in the HDF5 file only: a newcomer's trial)
    import csv

    from taichi_ocl.export import export_csv
    (table,) = [p for p in export_csv(r.extras["file"]) if p.name.endswith("_statistics.csv")]
    rows = list(csv.DictReader(table.open()))
    assert [(row["section"], row["pantograph"]) for row in rows] == [("all", "0"), ("0", "0"),
                                                                      ("1", "0")]
    assert float(rows[2]["mean_N"]) == pytest.approx(per[1][0].mean_N, rel=1e-12)


def test_the_force_is_filtered_once_for_every_statistic(through_overlap, monkeypatch):
    """Section and stretch statistics cut one filtered history (filtered once per Results);
    each equals the statistics of its stretch computed from the raw force, filter and all."""
    import dataclasses

    from taichi_ocl import driver
    from taichi_ocl.analysis import contact_statistics

    r = dataclasses.replace(through_overlap)  # a fresh Results: nothing filtered yet
    calls = []
    real = driver.lowpass
    monkeypatch.setattr(driver, "lowpass", lambda *a, **k: calls.append(1) or real(*a, **k))
    per, whole = r.section_statistics(), r.statistics()
    assert len(calls) == r.model.n_pantographs
    assert np.array_equal(r.filtered_contact_force(), r._filtered())
    m, an = r.model, r.model.case.run.analysis
    sec = m.sections[1]
    lo, hi = max(sec.service[0], m.stretch[0]), min(sec.service[1], m.stretch[1])
    sup_x = m.stations.x[m.support_cw // 4]
    mask = np.zeros(len(sup_x), dtype=bool)
    mask[slice(*sec.supports)] = True
    alone = contact_statistics(m.pantograph_positions(r.step_time)[:, 0], r.step_contact_force[:, 0],
                               1.0 / m.hht.dt, (lo, hi), an.filter_cutoff_Hz,
                               np.where(mask, sup_x, np.nan), r._uplift(), m.panto_speed[0] * 3.6,
                               an.supply)
    assert per[1][0] == alone and whole[0].samples > alone.samples


def test_overlap_handover(through_overlap):
    r = through_overlap
    x = r.samples["position"][:, 0]
    f_ch = r.samples["channel_force"][:, 0]  # channel c: section c here
    both = (f_ch[:, 0] > 0) & (f_ch[:, 1] > 0)
    assert both.sum() > 50, "both wires must carry force during the transition"
    x_both = x[both]
    assert 150.0 < x_both.min() < 225.0 < x_both.max() < 300.0  # inside the overlap
    # before the handover only the first wire, after it only the second
    assert np.all(f_ch[x < x_both.min() - 1.0, 1] == 0.0)
    assert np.all(f_ch[x > x_both.max() + 1.0, 0] == 0.0)
    total = r.step_contact_force[:, 0]
    assert np.allclose(r.samples["contact_force"][:, 0], f_ch.sum(axis=1))
    # the total force stays continuous: a wire starts and stops carrying force from ~0 N (no
    # step), so where a channel switches the total changes by little
    switch = np.flatnonzero(np.any((f_ch[1:] > 0) != (f_ch[:-1] > 0), axis=1)) + 1
    assert len(switch) >= 2
    for i in switch:
        on = f_ch[i] > 0
        came = on & ~(f_ch[i - 1] > 0)
        went = ~on & (f_ch[i - 1] > 0)
        # (light touches of the other wire near the inner supports, a few cm apart, begin and
        # end within a step at up to about a tenth of the force)
        small = 0.15 * total.mean()
        assert np.all(f_ch[i][came] < small) and np.all(f_ch[i - 1][went] < small)
        assert abs(total[i] - total[i - 1]) < 0.2 * total.mean()
    assert np.abs(np.diff(total)).max() < 40.0  # N per 1 ms step: a finite rate, never a jump
    # the summary says it (a run said nothing of the handover: a trial)
    from taichi_ocl.cli import format_statistics

    (ov,) = r.overlap_handovers()
    (row,) = ov["pantographs"]
    assert ov["sections"] == (0, 1) and (ov["from_m"], ov["to_m"]) == (150.0, 300.0)
    assert ov["counted"] == (200.0, 300.0)  # (the analysed stretch's part: the start left out)
    inside = (x >= 200.0) & (x <= 300.0)
    both_in = both & inside
    assert (row["both_from_m"], row["both_to_m"]) == (x[both_in].min(), x[both_in].max())
    xi, fi = x[inside], f_ch[inside]
    assert np.all(fi[xi >= row["handover_m"], 1] > fi[xi >= row["handover_m"], 0])
    assert fi[xi < row["handover_m"]][-1, 1] <= fi[xi < row["handover_m"]][-1, 0]
    assert x[both_in].min() <= row["handover_m"] <= x[both_in].max()
    assert row["max_N"] == fi.sum(axis=1).max() and row["loss_percent"] == 0.0
    assert (f"Overlap of sections 0 and 1 (150-300 m, 200-300 m of it in the analysed stretch; "
            f"raw sampled force): on both wires {x[both_in].min():.0f}-{x[both_in].max():.0f} m, "
            f"section 1's wire carrying more from {row['handover_m']:.0f} m on; total force ") \
        in format_statistics(r)
    # the command's run keeps no samples: its summary reads them from the file (the lines
    # were never printed: a trial)
    import dataclasses

    from taichi_ocl import cli

    bare = dataclasses.replace(r, samples={k: v for k, v in r.samples.items() if k not in (
        "position", "channel_force", "channel_section")})
    assert bare.overlap_handovers() == [] and "Overlap of" not in format_statistics(bare)
    assert format_statistics(bare, cli._overlap_samples(r.extras["file"], r.model)) == \
        format_statistics(r)
    # a sample without contact is no wire carrying more (the handover came 23 m late, after a
    # contact lost past the old wire's last touch: a trial)
    lost = {k: np.array(v) for k, v in r.samples.items()
            if k in ("position", "channel_force", "channel_section")}
    late = np.flatnonzero((x > row["handover_m"] + 5.0) & (x < 300.0))[:3]
    lost["channel_force"][late] = 0.0
    (moved,) = r.overlap_handovers(lost)
    assert moved["pantographs"][0]["handover_m"] == row["handover_m"]
    assert moved["pantographs"][0]["loss_percent"] > 0.0


@pytest.mark.parametrize("sections", ["identical", "different", "stitched"])
def test_overlap_matches_reference(taichi, sections):
    """Both backends through the handover (two channels condensed together), with sections
    that share their matrix storage (identical), with two sections of their own, and with
    stitch wires at every intermediate support (the wider band)."""
    stitch = {"stitch_wire": {"length_m": 12.0, "tension_N": 2000.0, "linear_density_kg_m": 0.3,
                              "bending_stiffness_N_m2": 5.0}} if sections == "stitched" else {}
    line = sectioned_line(2, 6, 3, rise=0.15, **stitch)
    if sections == "different":
        sec = dict(line["sections"][0], repeat=1)
        other = dict(sec, contact_wire=dict(sec["contact_wire"], tension_N=15000.0))
        line["sections"] = [sec, other]
    c = case(_run(208.0, duration=0.35, pantographs=[{"model": "a", "static_force_N": 120.0},
                                                     {"model": "a", "offset_m": 8.0}]),
             line, [DSA380, DSA380])
    solver = make_solver(build_model(c), 10)
    assert solver.shared_sections == (0 if sections == "different" else 1)
    assert solver.hb == (7 if sections == "stitched" else 5)
    fast = simulate(c, backend="taichi")
    ref = simulate(c, backend="reference")
    f_ch = ref.samples["channel_force"]
    assert ((f_ch[:, :, 0] > 0) & (f_ch[:, :, 1] > 0)).sum() > 100
    scale = np.abs(ref.step_contact_force).max()
    assert np.abs(fast.step_contact_force - ref.step_contact_force).max() < 1e-9 * scale
    for name in ("channel_force", "support_uplift", "head_height"):
        tol = 1e-9 * np.abs(ref.samples[name]).max()
        assert np.abs(fast.samples[name] - ref.samples[name]).max() <= tol, name
    assert np.array_equal(fast.samples["channel_section"], ref.samples["channel_section"])


def test_short_end_sections_match_reference(taichi):
    """First and last sections of an overlap and one span of their own (4 spans, overlap 3):
    the two overlaps meet at 200 m, where channel 0 hands over from section 0's wire to
    section 2's; both backends agree through it."""
    line = sectioned_line(3, 6, 3, rise=0.15)
    line["sections"] = [honam_line(4), honam_line(6), honam_line(4)]
    c = case(_run(190.0, duration=0.35), line, [DSA380])
    assert c.line.section_starts() == (0.0, 50.0, 200.0) and c.line.length_m == 400.0
    fast = simulate(c, backend="taichi")
    ref = simulate(c, backend="reference")
    on = ref.samples["channel_section"][:, 0]
    assert {0, 1, 2} <= set(np.unique(on[on >= 0]).tolist())  # every section's wire in turn
    scale = np.abs(ref.step_contact_force).max()
    assert np.abs(fast.step_contact_force - ref.step_contact_force).max() < 1e-9 * scale
    for name in ("channel_force", "support_uplift", "head_height"):
        tol = 1e-9 * np.abs(ref.samples[name]).max()
        assert np.abs(fast.samples[name] - ref.samples[name]).max() <= tol, name
    assert np.array_equal(fast.samples["channel_section"], ref.samples["channel_section"])


# ----------------------------------------------------------------------------- scheduling

DAMPED = {"model": "modal", "ratio": 0.3, "frequencies_Hz": [0.5, 20.0]}


def _three_sections(schedule, end=560.0, **kw):
    """Three sections; the pantograph runs from section 0 through section 1 into section 2.
    The wires are strongly damped so that section 0 comes to rest after the pantograph left."""
    line = sectioned_line(3, 6, 3, rise=0.15)
    sec = line["sections"][0]
    for wire in ("contact_wire", "messenger_wire"):
        sec[wire] = dict(sec[wire], damping=DAMPED)
    kw = {"freeze_displacement_m": 5e-4, "freeze_velocity_m_s": 5e-3, **kw}
    return case(_run(40.0, end=end, schedule_sections=schedule, **kw), line, [DSA380])


@pytest.fixture(scope="module")
def scheduled_pair(taichi):
    every = simulate(_three_sections(False))
    sched = simulate(_three_sections(True))
    return every, sched


def test_section_far_ahead_stays_exactly_at_rest(taichi):
    c = _three_sections(False, end=260.0)
    m = build_model(c)
    solver = make_solver(m, 2000)
    solver.advance(2000)  # the pantograph stays on section 0 (40 -> 151 m)
    s = solver.state()
    r0, r1 = m.sections[2].rows
    assert np.abs(s.v[: m.sections[0].rows[1]]).max() > 1e-3  # section 0 moves
    assert np.all(s.v[r0:r1] == 0.0) and np.all(s.vd[r0:r1] == 0.0) and np.all(s.a[r0:r1] == 0.0)
    sched = make_solver(build_model(_three_sections(True, end=260.0)), 2000)
    sched.advance(2000)
    assert list(sched.active_sections()) == [1, 1, 0]  # the pantograph has reached section 1


def test_entering_section_is_stepped_from_when_its_wire_is_within_reach(taichi):
    """The incoming wire of an overlap is 0.4 m up at its anchor: its section stays at rest
    (not stepped) until the wire comes down to within REACH_MARGIN of the head."""
    from taichi_ocl.taichi_solver import REACH_MARGIN

    c = case(_run(100.0, end=290.0), sectioned_line(2, 6, 3, rise=0.4), [DSA380])
    m = build_model(c)
    solver = make_solver(m, 4000)
    speed = SPEED / 3.6
    solver.advance(round(60.0 / speed / m.hht.dt))  # 10 m into the overlap (150 - 300 m)
    assert list(solver.active_sections()) == [1, 0]
    reached = None
    for _ in range(120):  # 0.5 m a chunk, until section 1 is stepped
        solver.advance(9)
        if solver.active_sections()[1]:
            reached = m.panto_x0[0] + speed * solver.step_index * m.hht.dt
            break
    assert reached is not None and 160.0 < reached < 225.0
    # there the incoming wire is just within reach of the head
    head = m.head_base[0] + solver.state().v[m.n_catenary]
    wire = m.static_height(reached, m.sections[1])
    assert head + REACH_MARGIN - 0.02 < wire < head + REACH_MARGIN + 0.02


def test_entering_section_is_stepped_up_to_its_wave_front(taichi):
    """A section entered from rest is stepped only on its rows up to a margin ahead of its
    moving part (rows ahead of it stay exactly at rest) until the front reaches its middle;
    its motion equals stepping every row of every section."""
    from taichi_ocl.taichi_solver import FRONT_TOL

    m = build_model(_three_sections(True, end=300.0))
    every = make_solver(build_model(_three_sections(False, end=300.0)), 200)
    solver = make_solver(m, 200)
    r0, r1 = m.sections[1].rows
    seen, moved = [], 0.0
    while solver.step_index < m.n_steps:
        solver.advance(min(200, m.n_steps - solver.step_index))
        every.advance(min(200, m.n_steps - every.step_index))
        front = solver.fronts()[1]
        s, e = solver.state(), every.state()
        if solver.active_sections()[1] and front > 0:
            seen.append(front)
            v = s.v[r0:r1]
            assert np.all(v[front:] == 0.0) and np.all(s.a[r0 + front:r1] == 0.0)
            assert np.abs(v[front - solver.front_margin + 1:front]).max() <= FRONT_TOL
            moved = max(moved, np.abs(v).max())
        assert np.abs(s.v[:r1] - e.v[:r1]).max() <= 1e-12 * np.abs(e.v[:r1]).max()
        assert np.abs(s.a[:r1] - e.a[:r1]).max() <= 1e-12 * np.abs(e.a[:r1]).max()
    assert len(seen) >= 3 and seen == sorted(seen)  # the front only advances
    assert moved > 1e-3  # the section moves behind its front
    assert solver.fronts()[1] == 0  # then every row is stepped
    assert solver.row_steps() < solver.section_steps() * (r1 - r0)


def test_scheduling_equivalence(scheduled_pair):
    every, sched = scheduled_pair
    frozen = sched.extras["frozen_sections"]
    assert 0 in frozen, "section 0 must come to rest and be frozen"
    # what the pantographs feel is the same: a section is only left alone at rest or decayed
    assert np.abs(sched.step_contact_force - every.step_contact_force).max() < 1e-9 * \
        np.abs(every.step_contact_force).max()
    # a frozen section's histories differ by its residual motion: below the displacement
    # tolerance plus the amplitude the velocity tolerance allows at the lowest frequency
    sol = build_model(_three_sections(True)).case.run.solver
    bound = sol.freeze_displacement_m + sol.freeze_velocity_m_s / (2 * np.pi * 0.5)
    diff = np.abs(sched.samples["support_uplift"] - every.samples["support_uplift"]).max()
    assert 0.0 < diff <= bound


@pytest.mark.slow
def test_scheduling_saves_section_steps(taichi):
    m = build_model(_three_sections(True))
    solver = make_solver(m, m.n_steps)
    solver.advance(m.n_steps)
    assert solver.section_steps() < 0.75 * 3 * m.n_steps
    every = make_solver(build_model(_three_sections(False)), m.n_steps)
    every.advance(m.n_steps)
    assert every.section_steps() == 3 * m.n_steps


def test_freeze_behind_leaves_the_contact_forces_unchanged(taichi, scheduled_pair, tmp_path):
    import h5py

    every, _ = scheduled_pair
    behind = simulate(_three_sections(True, freeze_behind_m=20.0, freeze_displacement_m=0.0,
                                      freeze_velocity_m_s=0.0), output=tmp_path / "b.h5")
    assert 0 in behind.extras["frozen_sections"]
    with h5py.File(tmp_path / "b.h5") as f:
        at = f["sections/frozen_at_s"][()]
        # section 0 ends at 300 m: frozen when the pantograph (from 40 m) is 20 m past it
        assert at[0] == pytest.approx((320.0 - 40.0) / (SPEED / 3.6), abs=2e-3)
        assert at[2] == -1.0
    assert np.abs(behind.step_contact_force - every.step_contact_force).max() < 1e-9 * \
        np.abs(every.step_contact_force).max()


def test_freeze_out_of_service_leaves_the_contact_forces_unchanged(taichi, scheduled_pair):
    """A section is frozen once the pantograph has left its service (the overlap's middle) and
    its rising wire is out of the head's reach, before its anchor; the contact forces are those
    of stepping every section."""
    from taichi_ocl.taichi_solver import REACH_MARGIN

    every, _ = scheduled_pair
    c = _three_sections(True, freeze_out_of_service=True, freeze_displacement_m=0.0,
                        freeze_velocity_m_s=0.0)
    m = build_model(c)
    gone = simulate(c)
    frozen = gone.extras["frozen_sections"]
    assert set(frozen) == {0, 1}  # both sections the pantograph left, not the last one
    sec = m.sections[0]
    x = m.panto_x0[0] + SPEED / 3.6 * frozen[0] * m.hht.dt
    assert sec.service[1] < x < sec.x1
    pos, head = gone.samples["position"][:, 0], gone.samples["head_height"][:, 0]
    i, j = (int(np.argmin(np.abs(pos - y))) for y in (x, x - 2.0))
    assert m.static_height(pos[i], sec) > head[i] + REACH_MARGIN - 1e-3  # out of reach there
    assert m.static_height(pos[j], sec) < head[j] + REACH_MARGIN + 1e-3  # not before
    assert np.abs(gone.step_contact_force - every.step_contact_force).max() < 1e-9 * \
        np.abs(every.step_contact_force).max()


# ----------------------------------------------------------------------------- trains

@pytest.mark.slow
def test_trailing_pantograph_converges_to_single_as_spacing_grows(taichi):
    """The trailing pantograph rides on the leading one's waves; far behind it does not."""
    line = honam_line(16)
    lo, hi = 420.0, 520.0
    single = simulate(case(_run(410.0, duration=2.3), line, [DSA380]))

    def force_on_stretch(r, p):
        x = r.model.panto_x0[p] + r.model.panto_speed[p] * r.step_time
        inside = (x >= lo) & (x <= hi)
        return np.interp(np.linspace(lo, hi, 400), x[inside], r.step_contact_force[inside, p])

    ref = force_on_stretch(single, 0)
    errors = []
    for spacing in (10.0, 60.0, 200.0):
        start = 410.0 + spacing  # the trailing pantograph starts where the single one did
        pantos = [{"model": "a", "static_force_N": 120.0},
                  {"model": "a", "static_force_N": 120.0, "offset_m": spacing}]
        r = simulate(case(_run(start, duration=2.3, pantographs=pantos), line,
                          [DSA380, DSA380]))
        trail = force_on_stretch(r, 1)
        errors.append(np.sqrt(np.mean((trail - ref) ** 2)))
    assert errors[0] > 3.0  # close behind, the trailing force differs from the leading one's
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.25 * errors[0]


# ----------------------------------------------------------------------------- streaming

@pytest.mark.slow
def test_streaming_memory_does_not_grow_with_the_run(taichi, tmp_path):
    import tracemalloc

    import h5py

    def peak(duration):
        c = case(_run(30.0, duration=duration) | {"output": {"all_droppers": True,
                                                             "sample_spacing_m": 0.2},
                                                  "analysis": {"stretch_start_m": 80.0}},
                 sectioned_line(2, 6, 3), [DSA380])
        tracemalloc.start()
        r = simulate(c, output=tmp_path / f"run_{duration}.h5", keep_samples=False,
                     chunk_steps=250)
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        with h5py.File(tmp_path / f"run_{duration}.h5") as f:
            n = f["droppers/force"].shape[0]
            assert f.attrs["complete"] and n == r.model.n_steps // r.model.sample_every + 1
        assert len(r.samples["time"]) == 0 and r.statistics()[0].samples > 0
        return top, n

    short, n_short = peak(1.0)
    long_, n_long = peak(4.0)
    assert n_long > 3.5 * n_short
    # the samples of the long run alone would take (n_long - n_short) rows of ~350 doubles
    assert long_ - short < 0.2 * (n_long - n_short) * 350 * 8


def test_a_stretch_in_the_start_transient_is_warned_of_and_the_default_is_past_it():
    """A stretch given at the start took its first span's transient without a word (228 N
    against 166-181 N further on, the uplift one span on 64.4 against 49-55 mm: a trial); a
    long line's default began one span after the start, at that support (70.8 mm against
    62-65 mm: a trial), and now begins two spans after it."""
    from taichi_ocl.model import range_warnings

    def said(**analysis):
        run = {"duration_s": 2.0, "train": {"speed_km_h": 160.0, "start_position_m": 20.0},
               "analysis": analysis}
        m = build_model(case(run, sectioned_line(3, 6, 3), [DSA380]))
        return m, [w for w in range_warnings(m) if "start transient" in w]

    m, warned = said()
    assert m.stretch[0] == 20.0 + 2 * 50.0 and not warned  # (spans of 50 m)
    m, warned = said(stretch_start_m=70.0)
    assert warned == ["the analysed stretch starts at 70 m, 50 m after pantograph 0's start "
                      "(20 m), within its first span of travel (50 m): its statistics hold the "
                      "start transient (a pantograph set moving at full speed under a wire at "
                      "rest), the largest force and the uplift of the support a span on too "
                      "high; expected 'analysis.stretch_start_m' beyond 70 m (past the first "
                      "span and its support; a long line's default is 2 spans on, 120 m), or "
                      "'train.start_position_m' below 20 m "
                      "('analysis.start_transient_expected' = true where it is meant)"]
    # a stretch from before the start: said so, not 'within its first span' (a trial)
    before = said(stretch_start_m=10.0)[1][0]
    assert "starts at 10 m, before pantograph 0's start (20 m), which sets off inside it" in \
        before and "start_position_m' below" not in before  # (-40 m: off the line)
    assert not said(stretch_start_m=70.0, start_transient_expected=True)[1]
    assert not said(stretch_start_m=71.0)[1]  # (past the support a span on)
    # two trains caught: past every one's first span (the first one's alone was advised)
    run = {"duration_s": 2.0, "analysis": {"stretch_start_m": 80.0},
           "trains": [{"speed_km_h": 160.0, "start_position_m": 40.0,
                       "pantographs": [{"model": "a"}]},
                      {"speed_km_h": 160.0, "start_position_m": 70.0,
                       "pantographs": [{"model": "b"}]}]}
    m = build_model(build_case(run, sectioned_line(3, 6, 3), [DSA380, DSA380]))
    (text,) = [w for w in range_warnings(m) if "start transient" in w]
    assert "expected 'analysis.stretch_start_m' beyond 120 m (past the first span and its " \
        "support of every pantograph caught; a long line's default is 2 spans on, 170 m) (" in text


def test_the_run_in_is_the_span_the_pantograph_starts_in():
    """The default took the first section's first span and the warning the first span of the
    section the pantograph starts in: with span patterns they disagreed (a review)."""
    from types import SimpleNamespace

    from taichi_ocl.preflight import span_at

    def section(spans):
        starts = tuple(sum(spans[:i]) for i in range(len(spans)))
        return SimpleNamespace(span_lengths=lambda: spans, span_starts=lambda: starts)
    line = SimpleNamespace(section_starts=lambda: (0.0, 100.0),
                           sections=[section((40.0, 60.0, 40.0)), section((55.0, 65.0))])
    assert [span_at(line, x) for x in (-5.0, 10.0, 50.0, 99.0, 120.0, 160.0, 999.0)] == [
        40.0, 40.0, 60.0, 60.0, 55.0, 65.0, 65.0]


def test_a_run_too_short_for_a_long_line_s_default_stretch_says_so():
    # it printed 'analysed section 50-0.888889 m' (a newcomer's trial)
    from taichi_ocl.model import range_warnings

    run = {"duration_s": 0.01, "train": {"speed_km_h": 160.0, "start_position_m": 0.0}}
    said = range_warnings(build_model(case(run, sectioned_line(3, 6, 3), [DSA380])))
    assert any(w.startswith("the run ends (the leading pantograph at 0.444444 m) before the "
                            "default analysed stretch of a line of several sections begins (two "
                            "spans after its start, 100 m): no statistics") for w in said), said


def test_a_stitch_wire_in_one_section_leaves_the_next_alone(taichi):
    """A stitch wire numbered within its section moved every later section's stations off their
    DOFs: the contact and the supports of the next section were found at other DOFs (a run
    crashed writing its supports' positions, and a newcomer's elasticity of such a line was
    nonsense). A pantograph beyond the first section's anchor now meets the second section as
    it does on a line without the stitch wire, on both backends."""
    stitch = {"length_m": 12.0, "tension_N": 2000.0, "linear_density_kg_m": 0.3,
              "bending_stiffness_N_m2": 5.0}
    plain = sectioned_line(2, 6, 3, rise=0.15)
    sec = dict(plain["sections"][0], repeat=1)
    stitched = dict(plain, sections=[dict(sec, stitch_wire=stitch), sec])
    plain = dict(plain, sections=[sec, sec])
    run = _run(310.0, duration=0.25)
    m = build_model(case(run, stitched, [DSA380]))
    st = m.stations
    assert m.n_catenary > 4 * st.n  # (its stitch wire's DOFs)
    # every support, dropper and probe at its own station's DOFs, in every section
    assert np.all(m.support_cw % 4 == 0)  # (contact-wire displacements)
    assert np.allclose(st.x[m.support_cw // 4], [sec.x0 + 50.0 * k for sec in m.sections
                                                 for k in range(1, 6)])
    assert np.array_equal(m.dropper_cw, 4 * st.dropper)
    on_stitch = m.dropper_mw >= 4 * st.n
    assert on_stitch[slice(*m.sections[0].droppers)].any() and not on_stitch[
        slice(*m.sections[1].droppers)].any()
    assert np.array_equal(m.dropper_mw[~on_stitch], 4 * st.dropper[~on_stitch] + 2)
    from taichi_ocl.elasticity import elasticity

    alone = build_model(case(run, plain, [DSA380]))
    e, e0 = (elasticity(x, stretch=(310.0, 360.0)) for x in (m, alone))
    assert np.allclose(e.uplift_m, e0.uplift_m, rtol=1e-9, atol=0.0) and e.uplift_m.min() > 0
    want = simulate(case(run, plain, [DSA380]), backend="taichi")
    second = slice(*m.sections[1].supports)
    for backend in ("taichi", "reference"):
        got = simulate(case(run, stitched, [DSA380]), backend=backend)
        scale = np.abs(want.step_contact_force).max()
        assert np.abs(got.step_contact_force - want.step_contact_force).max() < 1e-9 * scale
        up = want.samples["support_uplift"][:, second]
        assert np.abs(got.samples["support_uplift"][:, second] - up).max() <= 1e-9 * \
            np.abs(up).max(), backend


def test_the_largest_uplift_says_at_which_support(through_overlap):
    """The summary gave each section's largest uplift at its supports without saying which
    support it was (a trial): ``uplift_peak`` names it, the summary gives its position."""
    import re

    import numpy as np

    from taichi_ocl.cli import format_statistics
    r = through_overlap
    m = r.model
    peak = r.uplift_peak()
    assert peak["uplift_mm"] == pytest.approx(max(s.max_uplift_at_supports_mm
                                                  for s in r.statistics()), rel=1e-12)
    up = r.samples["support_uplift"]
    inside = (r.support_x >= m.stretch[0]) & (r.support_x <= m.stretch[1])
    k = int(np.argmax(np.where(inside, up.max(axis=0), -np.inf)))  # (one pantograph)
    assert (peak["support"], peak["x_m"], peak["pantograph"]) == (k, r.support_x[k], 0)
    text = format_statistics(r)
    assert f"analysed stretch: {peak['uplift_mm']:.1f} mm at {peak['x_m']:.0f} m" in text
    per_section = next(line for line in text.splitlines() if line.startswith("Largest uplift at "
                                                                            "the supports per"))
    for j, sec in enumerate(m.sections):
        lo, hi = max(sec.service[0], m.stretch[0]), min(sec.service[1], m.stretch[1])
        own = r.uplift_peak((lo, hi), slice(*sec.supports))
        if own is None:
            continue
        assert sec.supports[0] <= own["support"] < sec.supports[1]
        assert lo <= own["x_m"] <= hi
        assert re.search(rf"section {j} {own['uplift_mm']:.1f} mm at {own['x_m']:.0f} m", per_section)
    assert r.uplift_peak((m.stretch[0] + 1.0, m.stretch[0] + 2.0)) is None  # no support in it
