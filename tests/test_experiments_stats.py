"""Statistics helpers of the experiments: Wilson intervals against hand-computed values,
medians that skip missing values, and the CLI's value lists."""

import math

import pytest

from jigsawbot.errors import ConfigError
from jigsawbot.experiments import stats
from jigsawbot.experiments.sweep import Grid, parse_values, trial_key

Z95 = 1.959963984540054


def _wilson_by_hand(k, n, z=Z95):
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


@pytest.mark.parametrize(
    "k, n, low, high",
    [
        (7, 50, 0.069508, 0.261862),  # the scipy docs' example, Wilson
        (0, 10, 0.0, 0.277533),  # z^2 / (n + z^2) = 3.8415 / 13.8415
        (10, 10, 0.722467, 1.0),
        (5, 10, 0.236593, 0.763407),
        (1, 1, 0.206549, 1.0),
    ],
)
def test_wilson_interval_hand_values(k, n, low, high):
    got = stats.wilson_interval(k, n)
    assert got == pytest.approx((low, high), abs=1e-6)
    assert got == pytest.approx(_wilson_by_hand(k, n), abs=1e-9)


def test_wilson_interval_confidence_and_edges():
    lo90, hi90 = stats.wilson_interval(20, 40, confidence=0.90)
    lo95, hi95 = stats.wilson_interval(20, 40)
    assert lo95 < lo90 < 0.5 < hi90 < hi95
    assert all(math.isnan(v) for v in stats.wilson_interval(0, 0))
    with pytest.raises(ValueError):
        stats.wilson_interval(3, 2)


def test_median_percentile_skip_missing():
    values = [3.0, None, "", "1.0", float("nan"), "x", 2]
    assert stats.median(values) == 2.0
    assert stats.percentile(values, 100) == 3.0
    assert math.isnan(stats.median([None, ""]))
    assert stats.count_true([True, "False", "true", None, "", 0]) == (2, 4)


def test_parse_values_ranges_and_lists():
    assert parse_values("0:6:0.5") == tuple(0.5 * i for i in range(13))
    assert parse_values("0:1:0.3") == (0.0, 0.3, 0.6, 0.9)  # stop not on the grid
    assert parse_values("0:0.3:0.1") == (0.0, 0.1, 0.2, 0.3)  # float steps land on the stop
    assert parse_values("4.6, 0:2:1,3") == (0.0, 1.0, 2.0, 3.0, 4.6)
    for bad in ("", "a", "0:1", "1:0:1", "0:1:0"):
        with pytest.raises(ConfigError):
            parse_values(bad)


def test_grid_specs_and_keys():
    grid = Grid(rot_errors_deg=(0.0, 1.5), trans_errors_mm=(0.0, 1.0), trials=3, seed_base=10)
    specs = grid.specs()
    assert len(specs) == grid.n_trials == 12
    assert len({s.key for s in specs}) == 12
    assert [s.seed for s in specs[:4]] == [10, 10, 10, 10]  # seed-major: every cell first
    assert specs[1].key == "rot=1.5;trans=0;clr=default;seed=10"
    assert trial_key(0.1 + 0.2, -0.0, 0.762, 3) == "rot=0.3;trans=0;clr=0.762;seed=3"
    with pytest.raises(ConfigError):
        Grid(rot_errors_deg=(), trials=1)
    with pytest.raises(ConfigError):
        Grid(rot_errors_deg=(1.0,), trials=0)
