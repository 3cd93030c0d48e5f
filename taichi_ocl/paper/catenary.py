"""The catenary's response: slack droppers (Fig. 8), sag (Fig. 11), several pantographs
(Fig. 12, 13), static uplift (Fig. 14), strain (Fig. 16)."""

from __future__ import annotations

import logging

import numpy as np

from ..analysis import lowpass
from ..config import build_case
from ..variants import with_values
from .common import HONAM_SPAN, MID_SPAN_START, Study, _intervals, _simulate, _strip, honam_case

log = logging.getLogger(__name__)


FIG8_WINDOW_S = 0.6  #: Fig. 8 shows the force this long before and after the passage (s)


def fig8() -> Study:
    """Force on the dropper next to a support during a passage at 160 km/h (Honam, DSA380)."""
    index = int(MID_SPAN_START / HONAM_SPAN) * 10  # first dropper of the studied span, 2.5 m
    case = with_values(honam_case(160.0), {"run.output": {"every_step": True,
                                                          "droppers": [index]}})
    r = _simulate(case)
    t, f = r.samples["time"], r.samples["dropper_force"][:, 0]
    slack = r.samples["dropper_slack"][:, 0] > 0
    x_drop = MID_SPAN_START + 2.5
    t_pass = (x_drop - r.model.start_position) / r.model.speed
    spans = _intervals(slack, t)
    # the impulse when tension returns: after the last slack interval, within the figure's
    # window (it was the largest force from the first interval's end to the run's end, 1 s
    # after the passage, off the figure: a newcomer's trial)
    back = spans[-1][1] if spans else t_pass
    after = (t > back) & (t <= t_pass + FIG8_WINDOW_S)
    nums = {"dropper_x_m": x_drop, "static_force_N": float(r.model.static.dropper_force[index]),
            "passage_time_s": t_pass, "slack_intervals_s": spans,
            "min_force_N": float(f.min()), "peak_after_retension_N": float(f[after].max())
            if np.any(after) else float("nan"),
            "peak_after_retension_time_s": float(t[after][np.argmax(f[after])])
            if np.any(after) else float("nan")}
    return Study(nums, {"time": t, "force": f})


def fig11() -> Study:
    """CW displacement at a registration arm at 160 km/h for sag-to-span 1:2000 and 1:20 000."""
    nums, hist = {}, {}
    for ratio, tag in ((0.0005, "1:2000"), (0.00005, "1:20000")):
        r = _simulate(honam_case(160.0, **{"line.presag_ratio": ratio}))
        sx = r.model.stations.x[r.model.support_cw // 4]
        col = int(np.argmin(np.abs(sx - MID_SPAN_START)))
        up = r.samples["support_uplift"][:, col]
        nums[tag] = {"support_x_m": float(sx[col]), "max_uplift_mm": float(up.max() * 1e3)}
        hist[tag] = (r.samples["time"], up)
    return Study(nums, {"uplift_history": hist})


def fig14() -> Study:
    """Static stiffness along a span for uplift 50, 100, 170 N, droppers slackening (the
    solver of ``taichi-ocl elasticity``)."""
    from ..elasticity import StaticUplift
    from ..model import build_model

    base = honam_case(160.0)
    case = build_case({"duration_s": 0.1}, _strip(base.line), source=base.source)
    solver = StaticUplift(build_model(case))
    xs = MID_SPAN_START + np.arange(0.0, HONAM_SPAN + 0.01, 0.5)
    nums, curves = {}, {}
    for force in (50.0, 100.0, 170.0):
        k = np.array([force / solver.solve(x, force)[0] for x in xs])
        curves[force] = k
        nums[f"{force:g}N"] = {"min_N_m": float(k.min()), "max_N_m": float(k.max()),
                               "mean_N_m": float(k.mean()),
                               "variation": float((k.max() - k.min()) / (k.max() + k.min()))}
    return Study(nums, {"x_m": xs, "stiffness_N_m": curves})


def fig16() -> Study:
    """Upper-surface CW strain at mid-dropper and at the dropper next to the bracket, 198 km/h."""
    points = {"mid_dropper": MID_SPAN_START + 25.0, "dropper_next_to_bracket": MID_SPAN_START + 2.5}
    case = honam_case(198.0, 100.0, **{"run.output": {
        "every_step": True, "strain_points_m": list(points.values())}})
    r = _simulate(case)
    pos = r.samples["position"][:, 0]
    nums, hist = {}, {}
    for i, (name, x) in enumerate(points.items()):
        eps = r.samples["strain"][:, i]
        before = (pos > x - 5.0) & (pos < x - 0.5)
        at = np.abs(pos - x) < 0.5
        nums[name] = {"x_m": x, "min_before_passage": float(eps[before].min()),
                      "max_at_passage": float(eps[at].max())}
        hist[name] = (pos - x, eps)
    return Study(nums, {"strain_by_distance": hist})


def fig12(spacing_m: float = 40.0) -> Study:
    """Six pantographs at 91 km/h passing a registration arm: CW upper-surface strain.

    The seed's Korean Metro line and its pantograph spacing are not published: the Honam
    line and a 40 m spacing (pantographs on every other 20 m car) stand in.
    """
    x_arm = MID_SPAN_START
    from ..config import to_dict

    pantos = [{"model": "dsa380.toml", "offset_m": spacing_m * i} for i in range(6)]
    dsa = to_dict(honam_case(91.0).pantographs[0])
    case = honam_case(91.0, **{"run.train.pantographs": pantos, "pantographs": [dsa] * 6,
                               "run.train.start_position_m": x_arm - 45.0,
                               "run.end_position_m": x_arm + 10.0 + 5 * spacing_m,
                               "run.output": {"every_step": True, "strain_points_m": [x_arm]}})
    r = _simulate(case)
    t, eps = r.samples["time"], r.samples["strain"][:, 0]
    m = r.model
    passages = [(x_arm - (m.start_position - p.offset_m)) / m.speed for p in m.pantographs]
    peaks = [float(eps[np.abs(t - tp) < 0.1].max()) for tp in passages]
    nums = {"passage_times_s": passages, "peak_strain_at_passages": peaks,
            "strain_between_passages_abs_max": float(np.abs(eps[np.all(
                [np.abs(t - tp) > 0.3 for tp in passages], axis=0)]).max()),
            "spacing_m": spacing_m}
    return Study(nums, {"time": t, "strain": eps})


def fig13() -> Study:
    """Contact force for uplift 100 and 170 N at 198 and 278 km/h (section 200-300 m)."""
    nums, hist = {}, {}
    for speed in (198.0, 278.0):
        for force in (100.0, 170.0):
            r = _simulate(honam_case(speed, force))
            s = r.statistics()[0]
            nums[f"{speed:g}kmh_{force:g}N"] = {"std_N": s.std_N, "max_N": s.max_N,
                                                "min_N": s.min_N,
                                                "contact_loss_percent": s.contact_loss_percent,
                                                "std_over_mean": s.std_N / s.mean_N}
            m = r.model
            hist[(speed, force)] = (m.start_position + m.speed * r.step_time,
                                    lowpass(r.step_contact_force[:, 0], 1.0 / m.hht.dt, 20.0))
    return Study(nums, {"contact_force_by_position": hist})
