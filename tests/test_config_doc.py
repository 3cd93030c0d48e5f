"""The configuration reference covers the whole schema, and the committed Markdown is current."""

from pathlib import Path

import numpy as np

from taichi_ocl import config_doc
from taichi_ocl.model import build_model

from .cases import case, honam_line

DOCS = Path(__file__).resolve().parents[1] / "docs" / "configuration.md"


def test_every_schema_field_is_documented():
    documented = {(k.owner, k.key.rsplit(".", 1)[-1]) for fd in config_doc.files()
                  for k in fd.keys}
    missing = {(cls.__name__, name) for cls, name in config_doc.all_fields()} - documented
    assert not missing
    text = config_doc.text()
    for fd in config_doc.files():
        for k in fd.keys:
            assert k.key in text


def test_nested_tables_are_listed_down_to_their_leaves():
    keys = {k.key: k for fd in config_doc.files() for k in fd.keys}
    for key in ("line.messenger_wire.tension_N", "line.messenger_wire.damping.ratio",
                "line.droppers.stiffness_N_m", "line.supports.bracket_stiffness_N_m",
                "train.pantographs[].offset_m", "loads[].amplitude_N", "output.points[].x_m",
                "line.sections[].repeat"):
        assert key in keys, key
    assert keys["line.supports.registration_arm_stiffness_N_m"].default == "required"
    assert keys["solver.hht_alpha"].range == "[-1/3, 0]"
    for key in ("line.droppers.mass_kg", "line.droppers.damping_N_s_m",
                "line.droppers.messenger_wire_clamp_mass_kg",
                "line.supports.registration_arm_mass_kg", "line.contact_wire.damping.ratio"):
        assert keys[key].physics, f"{key}: its zero default changes the physics"


def test_committed_markdown_is_up_to_date():
    assert DOCS.read_text() == config_doc.markdown(), "run python tools/gen_config_doc.py"


def test_messenger_wire_clamp_mass_is_lumped_at_the_dropper_nodes():
    run = {"train": {"speed_km_h": 100.0}, "duration_s": 0.1}
    plain = build_model(case(run, honam_line(3)))
    line = honam_line(3)
    line["droppers"] = dict(line["droppers"], messenger_wire_clamp_mass_kg=0.3)
    clamped = build_model(case(run, line))
    extra = (clamped.mass - plain.mass).toarray()
    n_drop = plain.n_droppers
    assert np.isclose(extra.sum(), 0.3 * n_drop)
    assert np.count_nonzero(extra) == n_drop  # diagonal, one entry per dropper (MW nodes)
    # statics: the messenger-wire supports carry the clamps' weight, the droppers do not
    extra_weight = 0.3 * 9.81 * n_drop
    assert np.isclose(clamped.static.weight - plain.static.weight, extra_weight)
    assert np.isclose(clamped.static.messenger_reaction.sum()
                      - plain.static.messenger_reaction.sum(), extra_weight)
    assert np.allclose(clamped.static.dropper_force, plain.static.dropper_force)
