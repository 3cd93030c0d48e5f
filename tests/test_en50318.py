"""EN 50318:2002 reference case (reconstructed data): the acceptance ranges of NOTES.md Sec. 2."""

import pytest

from taichi_ocl.config import BUNDLED, load_case
from taichi_ocl.simulate import simulate

RANGES = {  # NOTES.md Sec. 2, 0-20 Hz
    250.0: {"mean_N": (110, 120), "std_N": (26, 31), "mean_plus_3std_N": (190, 210),
            "mean_minus_3std_N": (20, 40), "max_N": (175, 210), "min_N": (50, 75),
            "max_uplift_at_supports_mm": (48, 55), "contact_loss_percent": (0, 0)},
    300.0: {"mean_N": (110, 120), "std_N": (32, 40), "mean_plus_3std_N": (210, 230),
            "mean_minus_3std_N": (-5, 20), "max_N": (190, 225), "min_N": (30, 55),
            "max_uplift_at_supports_mm": (55, 65), "contact_loss_percent": (0, 0)},
}


@pytest.mark.slow
@pytest.mark.parametrize("speed,name", [(250.0, "en50318_250.toml"), (300.0, "en50318_300.toml")])
def test_en50318_acceptance_ranges(taichi, speed, name):
    case = load_case(BUNDLED / name)
    assert case.run.train.speed_km_h == speed
    stats = simulate(case).statistics()[0].as_dict()
    failed = {k: (round(stats[k], 2), r) for k, r in RANGES[speed].items()
              if not r[0] <= stats[k] <= r[1]}
    assert not failed, f"outside the EN 50318 ranges: {failed}"
