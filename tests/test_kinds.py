"""Named codes (``kinds``): one meaning per code in the kernel, the model and the messages."""

import numpy as np

from taichi_ocl.config import LoadConfig
from taichi_ocl.driver import _check
from taichi_ocl.kinds import MAX_ACTIVE, LoadKind, StepError
from taichi_ocl.model import LOAD_KINDS, build_model, load_time_function

from .cases import DSA380, case, honam_line

RUN = {"train": {"speed_km_h": 100.0, "start_position_m": 20.0,
                 "pantographs": [{"model": "a"}]}, "duration_s": 0.2}


def test_load_kinds_are_the_configuration_choices_in_order():
    field = LoadConfig.__dataclass_fields__["kind"]
    assert set(LOAD_KINDS) == set(field.metadata["choices"])
    assert [LOAD_KINDS.index(k.key) for k in LoadKind] == list(range(len(LoadKind)))
    # the numpy law is keyed by the code: a half sine is zero after its duration
    params = np.array([2.0, 0.0, 0.1, 0.2])
    assert load_time_function(LoadKind.HALF_SINE, params, 0.2) == 2.0
    assert load_time_function(LoadKind.HALF_SINE, params, 0.35) == 0.0
    assert load_time_function(LoadKind.STEP, params, 0.05) == 0.0


def test_every_stop_code_has_its_own_message():
    """Too many slack droppers and too many contacting channels were one code with the
    droppers' message; now each names what overflowed and the way out."""
    m = build_model(case(RUN, honam_line(2), [DSA380]))
    rows, forces = np.zeros((1, 3)), np.zeros((1, 1))
    slack = _check(m, (StepError.TOO_MANY_SLACK, 10), rows, forces)
    contacts = _check(m, (StepError.TOO_MANY_CONTACTS, 10), rows, forces)
    assert "slack droppers" in slack and "contacting pantograph channels" in contacts
    assert str(MAX_ACTIVE) in slack and "--backend reference" in contacts and "t = 0.0100 s" in slack
    assert "did not settle" in _check(m, (StepError.NOT_SETTLED, 10), rows, forces)
    assert "not being stepped" in _check(m, (StepError.UNSTEPPED_CONTACT, 10), rows, forces)
    assert _check(m, (StepError.NONE, -1), rows, forces) == ""
