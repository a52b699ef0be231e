"""jigsawbot.solve.scale's clearance: the gap between mated outlines, measured per pair
and taken for the whole set from the median of its mutual-best pairs."""

import numpy as np
import pytest

from jigsawbot.solve.costs import plane_sides
from jigsawbot.solve.scale import MAX_GAP, MIN_GAP_PAIRS, mate_log_scale, set_clearance
from jigsawbot.vision import extract_shape, find_corners

from _puzzle_images import render_puzzle, true_pairs


@pytest.fixture(scope="module")
def puzzle():
    data = render_puzzle(2, 3, seed=4)
    return data, [find_corners(extract_shape(im)) for im in data.images]


def test_a_true_pair_measures_the_generators_clearance(puzzle):
    data, features = puzzle
    sides = plane_sides(features)
    gaps = [mate_log_scale(sides[4 * a + sa], sides[4 * b + sb], with_gap=True)[1] for a, sa, b, sb in true_pairs(data, features)]
    assert len(gaps) == 7
    # Rendered outlines sit a fraction of a pixel off the true edge; the clearance is ~2.5 px.
    assert np.median(gaps) == pytest.approx(data.clearance_px, rel=0.25)
    # Undone, the gap is gone.
    undone = plane_sides(features, clearance=data.clearance_px)
    rest = [mate_log_scale(undone[4 * a + sa], undone[4 * b + sb], with_gap=True)[1] for a, sa, b, sb in true_pairs(data, features)]
    assert abs(np.median(rest)) < 0.25 * data.clearance_px


def test_set_clearance_takes_the_median_within_bounds(puzzle):
    _, features = puzzle
    size = float(np.median([np.sqrt(f.shape.area_px) for f in features]))
    gaps = [3.0] * 6 + [40.0, -40.0, 3.2]  # wrong pairs far off either way
    assert set_clearance(gaps, features, 0.5) == pytest.approx(3.5)
    assert set_clearance(gaps[: MIN_GAP_PAIRS - 1], features, 0.5) == 0.5  # too few pairs: as given
    assert set_clearance([1e3] * 10, features) == pytest.approx(MAX_GAP * size)
