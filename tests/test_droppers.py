"""The slack law: a dropper pushed up goes slack, carries exactly zero, and re-tensions."""

import numpy as np

from taichi_ocl.driver import simulate
from taichi_ocl.droppers import dropper_force, is_slack

from .cases import case, honam_line


def test_dropper_law():
    assert dropper_force(50.0, 1e5, 5.0, 1e-4, 0.0) == 60.0
    assert dropper_force(50.0, 1e5, 5.0, -1e-3, 0.0) == 0.0  # would push: slack
    assert is_slack(50.0, 1e5, 5.0, -1e-3, 0.0) and not is_slack(50.0, 1e5, 5.0, 0.0, 0.0)
    assert dropper_force(50.0, 1e5, 5.0, 0.0, -20.0) == 0.0  # damping counts too


def test_dropper_pushed_up_goes_slack_and_retensions(taichi):
    x_drop, index = 72.5, 14  # dropper 5 of the second span
    run = {"duration_s": 0.6,
           "loads": [{"target": "contact", "x_m": x_drop, "amplitude_N": 400.0,
                      "kind": "half_sine", "start_s": 0.05, "duration_s": 0.1}],
           "output": {"every_step": True, "droppers": [index],
                      "points": [{"wire": "contact", "x_m": x_drop},
                                 {"wire": "messenger", "x_m": x_drop}]}}
    r = simulate(case(run, honam_line(3)))
    t = r.samples["time"]
    force = r.samples["dropper_force"][:, 0]
    slack = r.samples["dropper_slack"][:, 0] > 0
    f0 = r.model.dropper_f0[index]
    assert np.all(force[t < 0.05] > 0.9 * f0)
    assert slack.any() and t[slack].min() < 0.1
    assert np.all(force[slack] == 0.0)  # exactly zero while slack
    first_slack = t[slack].min()
    retensioned = (~slack) & (t > first_slack) & (force > 0.0)
    assert retensioned.any()
    # the state agrees with Eq. 11 evaluated on the recorded wire motion
    vc, vm = r.samples["point_displacement"].T
    dc, dm = r.samples["point_velocity"].T
    linear = f0 + 1e5 * (vm - vc) + 5.0 * (dm - dc)
    assert np.all(linear[slack] < 0.0)
    assert np.allclose(force[~slack], linear[~slack], rtol=1e-9, atol=1e-9)
