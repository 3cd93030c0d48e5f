"""Contact-wire irregularities: the seeded PSD sample has the asked rms and band, a measured
profile is applied as given, dropper deviations move the mesh and the statics, both backends
agree with a deviation, and lanes that differ only in it equal separate runs."""

import numpy as np
import pytest

from taichi_ocl.config import ConfigError, IrregularityConfig, load_case
from taichi_ocl.driver import simulate, simulate_batch
from taichi_ocl.irregularity import draw_profile
from taichi_ocl.model import build_model

from .cases import DSA380, case, honam_line


def _run(irregularity=None, duration=0.5, **extra):
    run = {"duration_s": duration, "train": {"speed_km_h": 200.0, "start_position_m": 40.0,
                                             "pantographs": [{"model": "a"}]},
           "output": {"every_step": True, "all_droppers": True}, **extra}
    if irregularity is not None:
        run["irregularity"] = irregularity
    return run


def test_the_psd_sample_has_the_asked_rms_band_and_slope():
    cfg = IrregularityConfig(rms_m=0.004, wavelength_min_m=5.0, wavelength_max_m=50.0,
                             psd_exponent=2.0, seed=3)
    x = np.arange(0.0, 20_000.0, 0.5)
    dev, slope = draw_profile(cfg, np.random.default_rng(cfg.seed)).at(x)
    assert dev.std() == pytest.approx(0.004, rel=0.05)
    profile = draw_profile(cfg, np.random.default_rng(cfg.seed))
    xs = np.linspace(100.0, 110.0, 41)
    ahead, behind = profile.at(xs + 1e-5)[0], profile.at(xs - 1e-5)[0]
    assert np.allclose(profile.at(xs)[1], (ahead - behind) / 2e-5, rtol=0.0, atol=1e-8)  # d/dx
    spectrum = np.abs(np.fft.rfft(dev)) ** 2
    wavelength = 1.0 / np.fft.rfftfreq(len(x), 0.5)[1:]
    power = spectrum[1:]
    inside = (wavelength >= 5.0) & (wavelength <= 50.0)
    assert power[~inside].sum() < 0.02 * power.sum()  # the band holds the power
    # S(k) ~ k^-2: a decade of wavelength longer holds more power per unit wavenumber
    long_, short = (wavelength > 25.0) & inside, (wavelength < 10.0) & inside
    assert power[long_].mean() > 10.0 * power[short].mean()
    again = draw_profile(cfg, np.random.default_rng(3)).at(x[:100])[0]
    other = draw_profile(cfg, np.random.default_rng(4)).at(x[:100])[0]
    assert np.array_equal(again, dev[:100]) and not np.allclose(other, dev[:100])


def test_a_measured_profile_is_interpolated_and_seen_by_the_contact(tmp_path):
    csv = tmp_path / "heights.csv"
    csv.write_text("# deviation of the contact-wire height, a made-up profile\n"
                   "position_m,deviation_mm\n60.0,0.0\n75.0,8.0\n90.0,-4.0\n100.0,0.0\n")
    plain = build_model(case(_run(), honam_line(3), [DSA380]))
    m = build_model(case(_run({"measured_csv": str(csv)}), honam_line(3), [DSA380]))
    x = m.stations.x
    assert np.allclose(m.deviation, np.interp(x, [60, 75, 90, 100], [0, 8e-3, -4e-3, 0],
                                              left=0.0, right=0.0), atol=1e-15)
    assert m.static_height(80.0) - plain.static_height(80.0) == pytest.approx(
        8e-3 - 12e-3 * 5.0 / 15.0, abs=1e-12)
    assert m.static_height(30.0) == plain.static_height(30.0)
    assert np.array_equal(m.static.contact_v, plain.static.contact_v)  # equilibrium unchanged


def test_a_measured_profile_in_mm_under_a_metre_column_is_warned_of(tmp_path):
    """-15 meant as mm under deviation_m ran without a word (contact loss 75 %, 6.9 m of
    uplift: a newcomer's trial; one that large is now refused, below); deviations of decimetres
    are warned of, a profile of a few mm is not."""
    from taichi_ocl.model import plausibility_warnings

    said = {}
    for name, values in (("mm", "0,-0.4,-0.9,0.3"), ("m", "0,-0.004,-0.015,0.003")):
        csv = tmp_path / f"heights_{name}.csv"
        rows = "".join(f"{x},{y}\n" for x, y in zip((60, 75, 90, 100), values.split(","), strict=True))
        csv.write_text("position_m,deviation_m\n" + rows)
        said[name] = [w for w in plausibility_warnings(build_model(case(
            _run({"measured_csv": str(csv)}), honam_line(3), [DSA380]))) if " rms " in w]
    assert said["m"] == []
    assert said["mm"] == [f"key 'irregularity.measured_csv' = '{tmp_path / 'heights_mm.csv'}': "
                          "its height deviations have an rms of 0.515 m (-0.9 to 0.3 m); "
                          "contact-wire height deviations are a few mm rms (are they in mm? "
                          "name the column deviation_mm)"]


def test_a_profile_short_of_the_stretch_or_ending_off_zero_is_said_and_a_drawn_one_checked(
        tmp_path):
    """A profile over part of the analysed stretch, or ending on the line at 10 mm, steps the
    wire's height where it ends (the largest force 180 -> 236 N, unsaid: a trial); a drawn
    sample that reaches the system height ran (an rms of 3, meant in mm: 94 % contact loss) where
    a measured one is refused."""
    from taichi_ocl.model import plausibility_warnings

    def said(rows):
        csv = tmp_path / "heights.csv"
        csv.write_text("position_m,deviation_m\n" + "".join(f"{x},{y}\n" for x, y in rows))
        m = build_model(case(_run({"measured_csv": str(csv)}), honam_line(3), [DSA380]))
        return m, [w for w in plausibility_warnings(m) if "profile" in w]

    m, warned = said([(0, 0.0), (75, 0.002), (150, 0.0)])  # the whole line, ends at 0
    assert warned == []
    s0, s1 = m.stretch
    m, warned = said([(s0 + 5, 0.01), (s1 - 5, 0.01)])
    assert warned[0].endswith(f"the profile covers {s0 + 5:g}-{s1 - 5:g} m, not the whole "
                              f"analysed stretch {s0:g}-{s1:g} m; outside it the deviation is 0 "
                              "(the wire as drawn)")
    assert warned[1].endswith(f"the profile ends on the line away from 0 (+10 mm at {s0 + 5:g} m, "
                              f"+10 mm at {s1 - 5:g} m): the wire's height steps to the drawing's "
                              "there, a step the pantograph feels (expected a profile that "
                              "starts and ends at 0, or covers the line)")
    with pytest.raises(ConfigError, match=r"key 'irregularity.rms_m' = 3: the drawn height "
                       r"deviation reaches .* m \(at .* m\), the system height 1.2 m, .*"
                       r"\(is it in mm\? rms_m is in m\)"):
        build_model(case(_run({"rms_m": 3.0, "seed": 1}), honam_line(3), [DSA380]))


def test_a_measured_profile_beyond_the_system_height_is_refused(tmp_path):
    """Deviations of 8 m (mm under deviation_m) ran, with 100 % contact loss: a deviation that
    reaches the system height cannot be a wire's (a newcomer's trial)."""
    csv = tmp_path / "heights.csv"
    csv.write_text("position_m,deviation_m\n60,0\n75,8\n90,-4\n")
    with pytest.raises(ConfigError, match=r"a height deviation of 8 m \(at 75 m\) reaches the "
                                          r"system height 1.2 m, where the contact wire would "
                                          r"pass the messenger wire; .*\(are they in mm\?"):
        case(_run({"measured_csv": str(csv)}), honam_line(3), [DSA380])
    # downward, the wire would not pass the messenger wire (it was said so: a researcher's trial)
    csv.write_text("position_m,deviation_m\n60,0\n75,-3\n90,1\n")
    with pytest.raises(ConfigError, match=r"a height deviation of -3 m \(at 75 m\) reaches the "
                                          r"system height 1.2 m, the contact wire at least as far below its "
                                          r"drawn height as the messenger wire is above it; "):
        case(_run({"measured_csv": str(csv)}), honam_line(3), [DSA380])


@pytest.mark.parametrize("text,expected", [
    ("position_m,height\n0,1\n", "expected columns position_m and deviation_m"),
    ("position_m,deviation_m\n0,1\n5,x\n", "row 3: '5,x': expected numbers"),
    ("position_m,deviation_m\n0,1\n", "1 data row(s): expected at least 2"),
    ("position_m,deviation_m\n0,1\n0,2\n", "position 0.0 m appears twice"),
    ("position_m,deviation_m\n0,nan\n1,0\n", "expected finite numbers"),
])
def test_a_bad_measured_profile_is_refused_on_load(tmp_path, text, expected):
    csv = tmp_path / "bad.csv"
    csv.write_text(text)
    (tmp_path / "run.toml").write_text(
        'line = "en50318_catenary.toml"\n[train]\nspeed_km_h = 250.0\n'
        'pantographs = [{ model = "en50318_pantograph.toml" }]\n'
        '[irregularity]\nmeasured_csv = "bad.csv"\n')
    with pytest.raises(ConfigError, match=expected.replace("(", r"\(").replace(")", r"\)")):
        load_case(tmp_path / "run.toml")


def test_a_missing_measured_profile_names_the_key(tmp_path):
    (tmp_path / "run.toml").write_text(
        'line = "en50318_catenary.toml"\n[train]\nspeed_km_h = 250.0\n'
        'pantographs = [{ model = "en50318_pantograph.toml" }]\n'
        '[irregularity]\nmeasured_csv = "none.csv"\n')
    with pytest.raises(ConfigError, match="key 'irregularity.measured_csv' = '.*none.csv': "
                                          "file not found"):
        load_case(tmp_path / "run.toml")


def test_dropper_deviations_move_the_mesh_and_the_statics_seeded():
    irr = {"dropper_position_std_m": 0.05, "dropper_length_std_m": 0.002, "seed": 11}
    plain = build_model(case(_run(), honam_line(3), [DSA380]))
    a = build_model(case(_run(irr), honam_line(3), [DSA380]))
    b = build_model(case(_run(irr), honam_line(3), [DSA380]))
    c = build_model(case(_run(dict(irr, seed=12)), honam_line(3), [DSA380]))
    xa = a.stations.x[a.stations.dropper]
    moved = xa - plain.stations.x[plain.stations.dropper]
    assert 0.02 < moved.std() < 0.08 and np.array_equal(xa, b.stations.x[b.stations.dropper])
    assert not np.array_equal(xa, c.stations.x[c.stations.dropper])
    # statics hold: the supports carry the weight, every free DOF balances
    assert a.static.out_of_balance_N <= 1e-9 * a.static.weight
    # a longer dropper holds the contact wire lower at its clamp: the heights differ from the
    # designed pre-sag by the drawn lengthening, about 2 mm
    from taichi_ocl.statics import presag_target
    x_in = xa % 50.0
    drop = presag_target(x_in, 50.0, 0.0005) - a.static.contact_v[a.stations.dropper]
    assert 0.001 < drop.std() < 0.004


def test_fast_equals_reference_with_a_deviated_wire_through_slack_droppers(taichi):
    irr = {"rms_m": 0.005, "wavelength_min_m": 4.0, "wavelength_max_m": 40.0, "seed": 5,
           "dropper_length_std_m": 0.002}
    c = case(_run(irr, duration=0.4), honam_line(3), [dict(DSA380, static_force_N=150.0)])
    fast = simulate(c, backend="taichi")
    ref = simulate(c, backend="reference")
    assert fast.samples["slack_count"].max() >= 1
    scale = np.abs(ref.step_contact_force).max()
    assert np.abs(fast.step_contact_force - ref.step_contact_force).max() < 1e-9 * scale
    plain = simulate(case(_run(None, duration=0.4), honam_line(3),
                          [dict(DSA380, static_force_N=150.0)]), backend="taichi")
    assert np.abs(fast.step_contact_force - plain.step_contact_force).max() > 1.0


def test_lanes_that_differ_only_in_the_height_deviation_equal_separate_runs(taichi):
    cases = [case(_run({"rms_m": 0.004, "seed": s}, duration=0.3), honam_line(3), [DSA380])
             for s in (1, 2, 3)]
    batched = simulate_batch(cases)
    for c, b in zip(cases, batched, strict=True):
        alone = simulate(c)
        assert np.array_equal(b.step_contact_force, alone.step_contact_force)
    assert not np.array_equal(batched[0].step_contact_force, batched[1].step_contact_force)


SLACK_SAMPLE = {"dropper_length_std_m": 0.02, "seed": 1}  #: leaves 10 of 30 droppers slack


def test_droppers_a_sample_s_lengths_leave_slack_hang_slack_in_the_statics():
    """A sample whose dropper lengths a tension-only dropper cannot follow (it would have to
    push) was refused, so a Monte-Carlo left out its worst samples; such droppers now hang
    slack: tension 0, the contact wire at or above their reach, the others on their targets
    (the complementarity conditions, checked here apart from the solve), the statics in
    balance, and the static state at rest in the dynamics."""
    from taichi_ocl.statics import presag_target
    from taichi_ocl.system import external_force, initial_state, internal_force

    m = build_model(case(_run(SLACK_SAMPLE), honam_line(3), [DSA380]))
    st, static = m.stations, m.static
    slack = static.dropper_gap > 0.0
    assert 3 <= slack.sum() < m.n_droppers
    assert np.all(static.dropper_force[slack] == 0.0) and np.all(static.dropper_force[~slack] > 0)
    x = st.x[st.dropper]
    # (the sample's draw: no height profile, no positions, the lengths of its one section)
    longer = np.random.default_rng(1).normal(0.0, 0.02, m.n_droppers)
    reach = presag_target(x % 50.0, 50.0, 0.0005) - longer
    height = static.contact_v[st.dropper]
    assert np.abs(height[~slack] - reach[~slack]).max() < 1e-9  # taut: on their targets
    assert np.allclose(height[slack] - reach[slack], static.dropper_gap[slack], atol=1e-9)
    assert static.out_of_balance_N <= 1e-9 * static.weight
    # the dynamics: slack at rest, pulling kd (stretch - gap) once stretched by the gap
    assert np.array_equal(m.dropper_f0[slack], -m.dropper_kd[slack] * static.dropper_gap[slack])
    s = initial_state(m)
    assert np.array_equal(s.flags.slack, slack)
    r = external_force(m, 0.0) - internal_force(m, s.v, s.vd, s.flags, 0.0)
    r[m.fixed] = 0.0
    contact = np.zeros(m.n_total, dtype=bool)  # (the pantograph presses on its element)
    contact[m.n_catenary:] = True
    e = m.locate(float(m.panto_x0[0]))[0]
    contact[[*range(4 * e, 4 * e + 8)]] = True
    assert np.abs(r[~contact]).max() < 1e-9
    # the static elasticity starts from the same state: no force, no uplift, the same droppers
    from taichi_ocl.elasticity import StaticUplift
    uplift, _, now = StaticUplift(m).solve(75.0, 0.0)
    assert abs(uplift) < 1e-12 and np.array_equal(now, slack)


def test_fast_equals_reference_from_a_static_state_with_slack_droppers(taichi):
    c = case(_run(SLACK_SAMPLE, duration=0.6), honam_line(3), [DSA380])
    fast, ref = simulate(c, backend="taichi"), simulate(c, backend="reference")
    assert ref.samples["slack_count"].min() >= 10
    scale = np.abs(ref.step_contact_force).max()
    assert np.abs(fast.step_contact_force - ref.step_contact_force).max() < 1e-9 * scale
    assert np.abs(fast.samples["support_uplift"] - ref.samples["support_uplift"]).max() < 1e-12
    # nothing touches the line (a load of 0 on a pantograph held off it): it stays at rest
    from taichi_ocl.variants import with_values

    rest = with_values(c, {"contact.stiffness_N_m": 0.0, "duration_s": 0.2, "loads": [
        {"target": "pantograph", "pantograph": 0, "level": 0, "kind": "step", "amplitude_N": 0.0}]})
    for backend in ("taichi", "reference"):
        r = simulate(rest, backend=backend)
        assert np.abs(r.samples["support_uplift"]).max() < 1e-15
        assert np.all(r.samples["slack_count"] == 10)


PROFILE_SCRIPT = """
import hashlib, numpy as np
from taichi_ocl.config import load_case
from taichi_ocl.irregularity import draw_profile
irr = load_case("en50318_300.toml", {"irregularity.rms_m": 0.003, "irregularity.seed": 3}
                ).run.irregularity
profile = draw_profile(irr, np.random.default_rng(irr.seed))
dev, slope = profile.at(np.linspace(0.0, 1200.0, 4801))
print(hashlib.sha256(dev.tobytes() + slope.tobytes()).hexdigest())
"""


def test_a_sample_is_the_same_whatever_the_math_library_s_threads():
    # a Monte-Carlo sample rerun with 'taichi-ocl run' (BLAS on every core) differed from the
    # sweep's file (one BLAS thread a worker) by 1e-18 m of height, 5e-12 N of contact force
    import os
    import subprocess
    import sys

    digests = set()
    for threads in ("1", "2", "4"):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads,
                   MKL_NUM_THREADS=threads)
        out = subprocess.run([sys.executable, "-c", PROFILE_SCRIPT], env=env, check=True,
                             capture_output=True, text=True).stdout.split()[-1]
        digests.add(out)
    assert len(digests) == 1


RUN_SCRIPT = """
import hashlib, sys
from taichi_ocl import load_case, runtime, simulate
runtime.init(threads=1)
case = load_case("en50318_300.toml", {"irregularity.rms_m": 0.003, "irregularity.seed": 3,
                                      "irregularity.dropper_length_std_m": 0.002,
                                      "duration_s": 0.3, "analysis.stretch_start_m": 5.0,
                                      "analysis.stretch_end_m": 20.0})
r = simulate(case)
print(hashlib.sha256(r.step_contact_force.tobytes() + r.samples["support_uplift"].tobytes()
                     ).hexdigest())
"""


@pytest.mark.slow
def test_a_run_is_the_same_whatever_the_math_library_s_threads():
    """The whole chain (statics, matrices, factors, columns, stepping) of a Monte-Carlo sample
    gives the same bits with one and with two BLAS threads."""
    import os
    import subprocess
    import sys

    digests = set()
    for threads in ("1", "2"):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads,
                   MKL_NUM_THREADS=threads)
        out = subprocess.run([sys.executable, "-c", RUN_SCRIPT], env=env, check=True,
                             capture_output=True, text=True).stdout.split()[-1]
        digests.add(out)
    assert len(digests) == 1


def test_a_measured_profile_changed_in_its_file_is_another_configuration(tmp_path, caplog):
    """A profile corrected in its file kept the same configuration: a sweep reused the result
    of the old one and a rerun from a result's configuration differed without a word (a
    trial). The configuration records the file's SHA-256; a case rebuilt from one that the
    file no longer matches says so; another file given by an override is hashed anew."""
    import json
    import logging

    from taichi_ocl.config import build_case
    from taichi_ocl.variants import with_values

    csv = tmp_path / "heights.csv"
    csv.write_text("position_m,deviation_m\n0,0\n75,0.002\n150,0\n")
    first = case(_run({"measured_csv": str(csv)}), honam_line(3), [DSA380])
    digest = first.run.irregularity.measured_sha256
    assert digest and len(digest) == 64
    stored = json.loads(json.dumps(first.to_dict()))
    csv.write_text("position_m,deviation_m\n0,0\n75,0.004\n150,0\n")  # corrected
    again = case(_run({"measured_csv": str(csv)}), honam_line(3), [DSA380])
    assert again.run.irregularity.measured_sha256 != digest and again.to_dict() != first.to_dict()
    with caplog.at_level(logging.WARNING):
        rebuilt = build_case(stored["run"], stored["line"], stored["pantographs"], stored=True)
    assert rebuilt.run.irregularity.measured_sha256 == digest
    assert f"key 'irregularity.measured_csv' = '{csv}' has changed since this configuration " \
        f"was recorded (its SHA-256 was {digest[:12]}..." in caplog.text
    other = tmp_path / "other.csv"
    other.write_text("position_m,deviation_m\n0,0\n75,0.001\n150,0\n")
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        moved = with_values(again, {"irregularity.measured_csv": str(other)})
    assert "has changed" not in caplog.text
    assert moved.run.irregularity.measured_sha256 not in (None, digest,
                                                          again.run.irregularity.measured_sha256)


def test_a_band_the_mesh_or_the_line_cannot_hold_is_said():
    """0.2 m waves on 0.5 m elements and 5 000 m ones on a 600 m line went unsaid (a trial)."""
    from taichi_ocl.model import plausibility_warnings
    from taichi_ocl.variants import with_values

    base = load_case("en50318_250.toml")

    def said(**band):
        c = with_values(base, {"irregularity.rms_m": 0.003, **{f"irregularity.{k}": v
                                                               for k, v in band.items()}})
        return [w for w in plausibility_warnings(build_model(c)) if "wavelength" in w]

    assert said() == []
    assert said(wavelength_min_m=0.2) == [
        "key 'irregularity.wavelength_min_m' = 0.2: wavelengths below two elements (1 m, "
        "solver.element_length_m = 0.5) are not resolved by the stations; expected a band the "
        "mesh holds (or shorter elements)"]
    (text,) = said(wavelength_max_m=5000.0)
    assert text.startswith("key 'irregularity.wavelength_max_m' = 5000: longer than the line "
                           "(600 m)")


def test_a_height_profile_is_read_with_units_and_decimal_commas(tmp_path):
    """'Position [m],Deviation [mm]', position_km and ';' files with decimal commas were
    refused, where the force CSV of 'measured' takes them (a trial)."""
    from taichi_ocl.irregularity import read_measured

    plain = tmp_path / "plain.csv"
    plain.write_text("position_m,deviation_m\n0,0\n75.5,0.0025\n150,-0.001\n")
    export = tmp_path / "export.csv"
    export.write_text("# a measuring car\nPosition [km];Deviation [mm]\n0;0\n0,0755;2,5\n0,15;-1\n")
    suffixed = tmp_path / "suffixed.csv"
    suffixed.write_text("position_km,deviation_mm\n0,0\n0.0755,2.5\n0.15,-1\n")
    want = read_measured(plain)
    for path in (export, suffixed):
        got = read_measured(path)
        np.testing.assert_allclose(got[0], want[0], rtol=1e-12)
        np.testing.assert_allclose(got[1], want[1], rtol=1e-12)
    bad = tmp_path / "bad.csv"
    bad.write_text("Position [ft],Deviation [mm]\n0,0\n1,1\n")
    with pytest.raises(ConfigError, match=r"expected columns position_m and deviation_m \(or "
                       r"deviation_mm; or named with their units"):
        read_measured(bad)


def test_a_line_the_droppers_cannot_hold_as_drawn_keeps_its_design_refusal():
    """A pre-sag no tension-only dropper holds was run, its droppers 'slack with this sample's
    lengths', once any dropper deviation was on (a position std of 0.1 mm: a review)."""
    from taichi_ocl.variants import with_values

    base = load_case("en50318_300.toml")
    for irr in ({"irregularity.dropper_position_std_m": 0.0001},
                {"irregularity.dropper_position_std_m": 0.0001,
                 "irregularity.dropper_length_std_m": 1e-6}):
        with pytest.raises(ConfigError, match=r"reduce 'presag_ratio' \(= 0.0045; these "
                                              r"droppers hold at most 0.00438"):
            build_model(with_values(base, {"line.presag_ratio": 0.0045, **irr}))


def test_slack_droppers_of_a_stitched_line_with_droppers_by_length(taichi):
    """The 2018 stitched line (EA / L droppers, weighing rho L): samples whose stitch droppers
    hang slack were refused after 50 length solves, the lengths cycling at 2e-12 m on the
    round-off of the taut ones' forces (6 of 40 seeds at 4 mm: a review). Each slack dropper's
    stiffness, mass and law follow its length, the gap included; one hangs from the stitch
    wire; the static state is at rest; fast equals reference through them."""
    from taichi_ocl.statics import dropper_lengths
    from taichi_ocl.system import external_force, initial_state, internal_force
    from taichi_ocl.variants import with_values

    base = load_case("en50318_2018_stitched_275.toml")
    assert build_model(with_values(base, {"irregularity.dropper_length_std_m": 0.004,
                                          "irregularity.seed": 4})).static.dropper_gap is not None
    sample = with_values(base, {"irregularity.dropper_length_std_m": 0.006,
                                "irregularity.seed": 3, "duration_s": 0.6,
                                "analysis.stretch_start_m": 5.0, "analysis.stretch_end_m": 30.0,
                                "analysis.start_transient_expected": True})
    m = build_model(sample)
    gap, static = m.static.dropper_gap, m.static
    slack = gap > 0.0
    assert slack.sum() >= 5 and static.out_of_balance_N <= 1e-9 * static.weight
    length = dropper_lengths(static, m.stations)
    drp = sample.line.sections[0].droppers
    assert np.allclose(m.dropper_kd, drp.axial_stiffness_N / length, rtol=1e-12)
    assert np.array_equal(m.dropper_f0[slack], -m.dropper_kd[slack] * gap[slack])
    on_stitch = m.dropper_mw >= 4 * m.stations.n  # (the stitch wires' DOFs come after)
    assert (slack & on_stitch).any()
    s = initial_state(m)
    r = external_force(m, 0.0) - internal_force(m, s.v, s.vd, s.flags, 0.0)
    r[m.fixed] = 0.0
    e = m.locate(float(m.panto_x0[0]))[0]
    r[m.n_catenary:] = 0.0
    r[4 * e:4 * e + 8] = 0.0  # (the pantograph presses on its element)
    assert np.abs(r[:m.n_catenary]).max() < 1e-9
    fast, ref = simulate(m, backend="taichi"), simulate(m, backend="reference")
    scale = np.abs(ref.step_contact_force).max()
    assert np.abs(fast.step_contact_force - ref.step_contact_force).max() < 1e-9 * scale


def test_samples_leaving_other_droppers_slack_share_one_compiled_solver():
    """Each count of slack droppers compiled the fast path's kernels anew (1-6 s, 25 MB each:
    a review): every sample of a dropper-length Monte-Carlo has a load pair per dropper."""
    from taichi_ocl.solvers.fast.binding import structure_key
    from taichi_ocl.variants import with_values

    base = load_case("en50318_300.toml")
    models = [build_model(with_values(base, {"irregularity.dropper_length_std_m": 0.004,
                                             "irregularity.seed": seed})) for seed in (1, 3)]
    counts = [0 if m.static.dropper_gap is None else int((m.static.dropper_gap > 0).sum())
              for m in models]
    assert counts == [0, 4]
    assert structure_key(models[0], 2000) == structure_key(models[1], 2000)


@pytest.mark.slow
def test_fast_equals_reference_entering_a_section_with_slack_droppers_from_rest(taichi):
    """A section holding droppers slack at rest, entered by the pantograph from rest: the
    fast path's front (rows ahead of the motion not swept) let the loads that hold them and
    their corrections part, 51 N of dropper force off the reference (a review's mutation)."""
    from .cases import sectioned_line

    c = case(_run({"dropper_length_std_m": 0.02, "seed": 9}, duration=3.2,
                  train={"speed_km_h": 160.0, "start_position_m": 40.0,
                         "pantographs": [{"model": "a"}]}),
             sectioned_line(3, 6, 3), [DSA380])
    fast, ref = simulate(c, backend="taichi"), simulate(c, backend="reference")
    assert len(c.line.sections) == 3 and ref.model.static.dropper_gap is not None
    assert np.abs(fast.step_contact_force - ref.step_contact_force).max() < 1e-8
    assert np.abs(fast.samples["dropper_force"] - ref.samples["dropper_force"]).max() < 1e-7


def test_a_profile_by_chainage_is_refused_off_the_line_and_moved_onto_it_by_its_shift(tmp_path):
    """A profile of 12.345-12.945 km on a line of 150 m ran as the drawing under the profile's
    name, with a warning only; the run said nothing of how the file was read (a trial)."""
    from taichi_ocl.irregularity import describe_measured

    csv = tmp_path / "chainage.csv"
    csv.write_text("Chainage [km];Deviation [mm]\n12,345;0\n12,405;6\n12,465;-3\n12,5;0\n")
    with pytest.raises(ConfigError, match=r"key 'irregularity.measured_csv' = '.*chainage.csv': "
                       r"the profile covers 12345-12500 m, the line 0-150 m: it misses the line "
                       r".*irregularity.measured_shift_m = D .*-12345 puts its first row at the "
                       r"line's start"):
        case(_run({"measured_csv": str(csv)}), honam_line(3), [DSA380])
    moved = case(_run({"measured_csv": str(csv), "measured_shift_m": -12345.0}), honam_line(3),
                 [DSA380])
    m = build_model(moved)
    x = m.stations.x
    np.testing.assert_allclose(m.deviation, np.interp(x, [0, 60, 120, 155], [0, 6e-3, -3e-3, 0],
                                                      left=0.0, right=0.0), atol=1e-15)
    said = describe_measured(moved.run.irregularity)
    assert said == ("4 rows at 0-155 m, moved by -12345 m (irregularity.measured_shift_m) "
                    "('Chainage [km]' read in km, 'Deviation [mm]' in mm); deviation rms "
                    "3.35 mm, -3 to +6 mm")
    with pytest.raises(ConfigError, match=r"key 'irregularity.measured_shift_m' = inf: expected "
                       r"a finite number \[m\]"):
        case(_run({"measured_csv": str(csv), "measured_shift_m": float("inf")}),
             honam_line(3), [DSA380])


def test_a_profile_given_as_an_override_is_read_from_the_caller_s_folder(tmp_path, monkeypatch):
    """A profile named in an override of a bundled case was looked for in the package's
    configs folder, where no user's file can be (a researcher's trial): an override's (and a
    --set's) relative file is the caller's folder's; a run file's own is still beside it."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "prof.csv").write_text("position_m,deviation_m\n0,0\n300,0.002\n600,0\n")
    c = load_case("en50318_300.toml", overrides={"irregularity.measured_csv": "prof.csv"})
    assert c.run.irregularity.measured_csv == str(tmp_path / "prof.csv")
    from taichi_ocl.cli import _settings
    assert _settings(["irregularity.measured_csv=prof.csv"]) == {
        "irregularity.measured_csv": str(tmp_path / "prof.csv")}
    with pytest.raises(ConfigError, match="file not found"):  # (a file that is nowhere)
        load_case("en50318_300.toml", overrides={"irregularity.measured_csv": "none.csv"})


def test_a_rerun_s_comparison_does_not_say_a_changed_profile_again(tmp_path, caplog):
    """Rerunning a file whose profile had changed said so three times: as it loaded, then twice
    as the comparison read the two files (a researcher's trial)."""
    from taichi_ocl import cli, simulate

    csv = tmp_path / "p.csv"
    csv.write_text("position_m,deviation_m\n0,0\n75,0.002\n150,0\n")
    out = tmp_path / "p.h5"
    simulate(case(_run({"measured_csv": str(csv)}), honam_line(3), [DSA380]), output=out)
    csv.write_text("position_m,deviation_m\n0,0\n75,0.003\n150,0\n")
    caplog.set_level("WARNING")
    assert cli._rerun_verdict(out, out).startswith(f"the same histories as {out}")
    assert "has changed since" not in caplog.text
