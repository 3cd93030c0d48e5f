"""EN 50318:2002 reference case (reconstructed data): the acceptance ranges
(docs/provenance.md)."""

import pytest

from taichi_ocl.config import BUNDLED, load_case
from taichi_ocl.driver import simulate
from taichi_ocl.validation import RANGES


@pytest.mark.slow
@pytest.mark.parametrize("speed,name", [(250.0, "en50318_250.toml"), (300.0, "en50318_300.toml")])
def test_en50318_acceptance_ranges(taichi, speed, name):
    case = load_case(BUNDLED / name)
    assert case.run.train.speed_km_h == speed
    stats = simulate(case).statistics()[0].as_dict()
    failed = {k: (round(stats[k], 2), r) for k, r in RANGES[speed].items()
              if not r[0] <= stats[k] <= r[1]}
    assert not failed, f"outside the EN 50318 ranges: {failed}"
