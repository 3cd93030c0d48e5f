"""Scenarios that share a catenary and a time step run as lanes of one kernel."""

import h5py
import numpy as np
import pytest

from taichi_ocl.driver import simulate, simulate_batch

from .cases import DSA380, EN_PANTOGRAPH, case, honam_line


def _lane_case(speed, force, duration=None, kc=50000.0, loads=(), line=None, **extra):
    run = {**extra, "train": {"speed_km_h": speed, "start_position_m": 30.0,
                     "pantographs": [{"model": "a", "static_force_N": force}]},
           "contact": {"stiffness_N_m": kc}, "end_position_m": 110.0,
           "output": {"all_droppers": True, "points": [{"wire": "contact", "x_m": 75.0}]},
           "loads": list(loads)}
    if duration is not None:
        run["duration_s"] = duration
        del run["end_position_m"]
    return case(run, line or honam_line(3), [DSA380])


@pytest.fixture(scope="module")
def lanes():
    # differ in speed (so in length and sampling), uplift and contact stiffness
    return [_lane_case(160.0, 70.0), _lane_case(250.0, 150.0, kc=80000.0),
            _lane_case(200.0, 110.0, duration=0.6)]


def test_batched_lanes_equal_separate_runs(taichi, lanes, tmp_path):
    outs = [tmp_path / f"lane{i}.h5" for i in range(len(lanes))]
    batched = simulate_batch(lanes, outputs=outs, chunk_steps=250)
    for c, b, out in zip(lanes, batched, outs, strict=True):
        alone = simulate(c, chunk_steps=250)  # a split step when there are two threads
        assert b.complete and b.message == "complete"
        assert b.step_contact_force.shape == alone.step_contact_force.shape
        assert np.array_equal(b.step_contact_force, alone.step_contact_force)
        for name, values in alone.samples.items():
            assert np.array_equal(b.samples[name], values), name
        with h5py.File(out, "r") as f:
            assert f.attrs["complete"]
            assert f["pantographs/step_contact_force"].shape == alone.step_contact_force.shape
            mean = f["pantographs/statistics/0"].attrs["mean_N"]
        assert mean == pytest.approx(alone.statistics()[0].mean_N, rel=1e-12)
    # each lane ran to its own end: different step counts, and the samples differ
    steps = [len(b.step_contact_force) for b in batched]
    assert len(set(steps)) == 3
    assert batched[1].step_contact_force.mean() > batched[0].step_contact_force.mean()


@pytest.mark.slow
def test_a_lane_in_trouble_stops_alone(taichi):
    blow_up = [{"target": "contact", "x_m": 75.0, "amplitude_N": 1e308, "start_s": 0.1}]
    bad = _lane_case(250.0, 150.0, kc=80000.0, loads=blow_up)
    calm = _lane_case(250.0, 150.0, kc=80000.0,
                      loads=[{"target": "contact", "x_m": 75.0, "amplitude_N": 0.0}])
    good, broken = simulate_batch([calm, bad], chunk_steps=100)
    assert good.complete and good.message == "complete"
    assert not broken.complete and "diverged" in broken.message
    assert len(broken.step_contact_force) < len(good.step_contact_force)
    alone = simulate(calm, chunk_steps=100).step_contact_force
    assert np.abs(good.step_contact_force - alone).max() < 1e-12 * np.abs(alone).max()


def test_lanes_must_share_the_catenary_and_time_step(taichi, lanes):
    other_line = _lane_case(160.0, 70.0, line=honam_line(3, presag_ratio=0.001))
    with pytest.raises(ValueError, match="does not share the catenary"):
        simulate_batch([lanes[0], other_line])
    finer = _lane_case(160.0, 70.0, solver={"time_step_s": 0.0005})
    with pytest.raises(ValueError, match="case 1"):
        simulate_batch([lanes[0], finer])


@pytest.mark.slow
def test_lanes_may_use_different_pantograph_models(taichi):
    a = _lane_case(200.0, 120.0)
    b = case({"train": {"speed_km_h": 200.0, "start_position_m": 30.0,
                        "pantographs": [{"model": "a", "static_force_N": 120.0}]},
              "end_position_m": 110.0, "contact": {"stiffness_N_m": 50000.0},
              "output": {"all_droppers": True, "points": [{"wire": "contact", "x_m": 75.0}]}},
             honam_line(3), [EN_PANTOGRAPH])
    ra, rb = simulate_batch([a, b], chunk_steps=300)
    assert np.array_equal(rb.step_contact_force, simulate(b, chunk_steps=300).step_contact_force)
    assert not np.allclose(ra.step_contact_force, rb.step_contact_force)


def test_the_lanes_checkpoints_come_from_one_download_and_equal_separate_runs(
        taichi, lanes, tmp_path, monkeypatch):
    from taichi_ocl.output import Writer
    from taichi_ocl.solvers.fast.states import StateTransfer
    from taichi_ocl.variants import with_values

    cases = [with_values(c, {"output.checkpoint_interval_s": 0.25}) for c in lanes]
    downloads, steps = [], []
    states, checkpoint = StateTransfer.states, Writer.checkpoint
    monkeypatch.setattr(StateTransfer, "states",  # (one download of every lane's state)
                        lambda self, lanes: downloads.append(len(lanes)) or states(self, lanes))
    monkeypatch.setattr(Writer, "checkpoint",
                        lambda self, st: steps.append(st.step) or checkpoint(self, st))
    outs = [tmp_path / f"lane{i}.h5" for i in range(len(cases))]
    simulate_batch(cases, outputs=outs, chunk_steps=250)
    # the lanes checkpoint at the same steps: one download of every lane's state per step
    assert len(steps) > len(set(steps)) and len(downloads) == len(set(steps))
    assert sum(downloads) == len(steps) and max(downloads) == 3
    monkeypatch.undo()
    for c, out in zip(cases, outs, strict=True):
        alone = tmp_path / f"alone_{out.name}"
        simulate(c, output=alone, chunk_steps=250)
        with h5py.File(out, "r") as f, h5py.File(alone, "r") as g:
            assert f["checkpoint"].attrs["step"] == g["checkpoint"].attrs["step"] > 0
            for name in ("v", "vd", "a", "g", "slack", "contact", "damper_down"):
                assert np.array_equal(f["checkpoint"][name][()], g["checkpoint"][name][()]), name
