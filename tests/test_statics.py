"""Static equilibrium: balance of weight, pre-sag targets, impossible geometry rejected."""

import numpy as np
import pytest

from taichi_ocl.config import ConfigError
from taichi_ocl.model import build_model
from taichi_ocl.statics import presag_target

from .cases import HONAM_DROPPERS, case, honam_line


def _model(**line_kw):
    return build_model(case({"duration_s": 0.1}, honam_line(4, **line_kw)))


def test_droppers_and_supports_carry_the_total_weight():
    m = _model()
    s = m.static
    g = 9.81
    length = 200.0
    cw = 0.987 * g * length + (0.2 * g) * m.n_droppers + 2.6 * g * 3
    mw = 0.605 * g * length + (0.2 * g) * m.n_droppers
    assert s.contact_reaction.sum() + s.dropper_force.sum() == pytest.approx(cw, rel=1e-9)
    assert s.messenger_reaction.sum() == pytest.approx(mw + s.dropper_force.sum(), rel=1e-9)
    assert s.contact_reaction.sum() + s.messenger_reaction.sum() == pytest.approx(s.weight)
    assert np.all(s.dropper_force > 0)


def test_contact_wire_passes_through_presag_targets():
    m = _model()
    st = m.stations
    x_in = st.x[st.dropper] - st.dropper_span * 50.0
    target = presag_target(x_in, 50.0, 0.0005)
    assert np.allclose(m.static.contact_v[st.dropper], target, atol=1e-12)
    assert target.min() == pytest.approx(-0.0247, abs=1e-4)  # 1:2000 of 50 m is 25 mm mid-span
    assert np.allclose(m.static.contact_v[st.support], 0.0)
    # between the droppers the wire sags under its own weight, below the chord of the targets
    mid = (st.dropper[4] + st.dropper[5]) // 2
    assert m.static.contact_v[mid] < m.static.contact_v[st.dropper[4]]


def test_a_dropper_that_would_push_is_an_error():
    # a pre-sag so deep that the droppers near the supports would have to push the wire down
    with pytest.raises(ConfigError, match="would need to push") as err:
        _model(presag_ratio=0.02)
    # the message tells the largest ratio these droppers hold (the forces are affine in it):
    # that ratio builds, one 1 % above it does not
    import re

    best = float(re.search(r"these droppers hold at most ([0-9.e-]+), a sag of", str(err.value))[1])
    assert 0.0 < best < 0.02
    _model(presag_ratio=best)
    with pytest.raises(ConfigError, match="would need to push"):
        _model(presag_ratio=best * 1.01)  # (shown to 3 digits, rounded down)


def test_droppers_whose_mass_follows_their_length_are_checked_once_settled():
    """The length iteration starts from massless droppers; checked there, a pre-sag the real
    (heavier) droppers hold was refused (found by review). The limit it tells is then about
    (the masses move with the ratio)."""
    def heavy(ratio):
        line = honam_line(4, presag_ratio=ratio)
        line["droppers"] = {k: v for k, v in line["droppers"].items() if k != "mass_kg"}
        line["droppers"]["mass_per_length_kg_m"] = 2.0
        return build_model(case({"duration_s": 0.1}, line))

    heavy(0.0045)  # massless droppers would push at 0.0040
    with pytest.raises(ConfigError, match=r"hold at most about 0\.00[0-9]+, a sag of .* sets it\)"):
        heavy(0.006)


def test_messenger_below_contact_wire_is_an_error():
    with pytest.raises(ConfigError, match="sags .* below the contact wire"):
        _model(system_height_m=0.01)


def test_per_span_dropper_layouts():
    layouts = [[5.0, 25.0, 45.0], [2.5, 12.5, 25.0, 37.5, 47.5], [10.0, 40.0], [25.0]]
    m = _model(span_dropper_positions_m=layouts)
    st = m.stations
    expected = [50.0 * s + x for s, layout in enumerate(layouts) for x in layout]
    assert np.allclose(st.x[st.dropper], expected)
    assert np.array_equal(st.dropper_span, [s for s, lay in enumerate(layouts) for _ in lay])
    x_in = st.x[st.dropper] - st.dropper_span * 50.0
    assert np.allclose(m.static.contact_v[st.dropper], presag_target(x_in, 50.0, 0.0005))
    with pytest.raises(ConfigError, match=r"span_dropper_positions_m' holds 3 lists: expected "
                       r"4, one per span \('line.n_spans' = 4\)"):
        _model(span_dropper_positions_m=layouts[:3])


def test_presag_target_between_supports_or_end_droppers():
    x = np.array([0.0, 4.5, 16.0, 27.5, 39.0, 50.5, 55.0])
    # supports: zero at both supports, ratio x span at mid-span
    supports = presag_target(x, 55.0, 0.001)
    assert supports[0] == supports[-1] == 0.0 and supports[3] == pytest.approx(-0.055, abs=1e-15)
    # end droppers: zero at the first and last dropper (4.5, 50.5 m), the same depth half way
    ends = (np.full(7, 4.5), np.full(7, 50.5))
    between = presag_target(x, 55.0, 0.001, ends)
    assert between[1] == between[5] == 0.0
    assert between[3] == pytest.approx(-0.055, abs=1e-15)
    xi = (x - 4.5) / 46.0
    assert np.allclose(between, -4.0 * 0.055 * xi * (1.0 - xi), rtol=0, atol=1e-15)
    assert between[2] == pytest.approx(-0.055 * (1 - ((16.0 - 27.5) / 23.0) ** 2), abs=1e-15)
    # a span of one dropper: the dropper is its own first and last, no sag
    assert presag_target(np.array([25.0]), 50.0, 0.001, (np.array([25.0]), np.array([25.0]))) == 0.0


def test_presag_between_end_droppers_is_the_target_of_the_statics():
    m = _model(presag_between="end_droppers")
    st = m.stations
    cv = m.static.contact_v[st.dropper].reshape(4, 10)  # 4 spans of 10 droppers (2.5 ... 47.5 m)
    assert np.allclose(cv[:, [0, -1]], 0.0, atol=1e-12)  # zero at the end droppers
    xi = (np.array(HONAM_DROPPERS) - 2.5) / 45.0
    assert np.allclose(cv, -4.0 * 0.0005 * 50.0 * xi * (1.0 - xi), atol=1e-12)
    # the default is the parabola from support to support, bit for bit as before the key
    default, explicit = _model(), _model(presag_between="supports")
    assert np.array_equal(default.static.contact_v, explicit.static.contact_v)
    assert np.array_equal(default.static.dropper_force, explicit.static.dropper_force)
