"""jigsawbot.solve.confidence: confidences in 0..1 for every piece and side, a doubtful
outline (a notch cut into a piece, two pieces traced as one) found and left out of the
layout unless kept, and the calibration's fitting on its own."""

import numpy as np
import pytest
import shapely
import shapely.affinity

from jigsawbot.errors import VisionError
from jigsawbot.solve import Solution, doubtful_pieces, layout_without, turn_into_layout_deg
from jigsawbot.solve.confidence import DOUBTFUL_BELOW, confidences, fit_model
from jigsawbot.solve.costs import side_costs
from jigsawbot.solve.damage import notched, reshaped
from jigsawbot.solve.outlines import unplaced
from jigsawbot.vision import extract_shape, find_corners

from _puzzle_images import render_puzzle, true_pairs


@pytest.fixture(scope="module")
def pieces():
    data = render_puzzle(2, 3, seed=3)
    features = [find_corners(extract_shape(im)) for im in data.images]
    damaged = list(features)
    damaged[2] = notched(features[2])
    return data, features, damaged, side_costs(damaged, clearance=data.clearance_px)


def test_confidences_are_in_0_1_and_high_on_clean_pieces(pieces):
    data, features, _, _ = pieces
    costs = side_costs(features, clearance=data.clearance_px)
    conf = confidences(features, costs)
    assert conf.piece.shape == (6,) and conf.side.shape == (24,)
    assert np.all((conf.piece >= 0) & (conf.piece <= 1)) and np.all((conf.side >= 0) & (conf.side <= 1))
    assert conf.doubtful == () and np.all(conf.piece > 0.9)
    # Every tab/blank side here ranks its true partner first; the calibration is sure of most.
    mate = conf.first >= 0
    assert mate.sum() == 14 and np.mean(conf.side[mate] >= 0.9) >= 0.5
    for a, sa, b, sb in true_pairs(data, features):
        assert conf.first[4 * a + sa] == 4 * b + sb


def test_a_notch_cut_into_a_piece_makes_it_doubtful(pieces):
    _, features, damaged, costs = pieces
    conf = confidences(damaged, costs)
    assert conf.doubtful == (2,) and conf.piece[2] < DOUBTFUL_BELOW
    # The notched side, and the side of the neighbour that it no longer fits, are in doubt.
    assert conf.side[4 * 2 + 0] < 0.5


def test_a_doubtful_piece_is_left_out_and_listed_unless_kept(pieces):
    _, _, damaged, costs = pieces
    conf = confidences(damaged, costs)
    left_out = doubtful_pieces(conf.piece)
    assert left_out == (2,)
    ids = [f"p{k}" for k in range(6)]
    for drop, expect in ((True, [{"id": "p2", "code": "doubtful_outline"}]), (False, [])):
        lay = layout_without(costs, 2, 3, left_out if drop else ())
        sol = Solution(costs, lay, tuple(None if lay.position(p) is None else turn_into_layout_deg(damaged[p], lay.position(p)[2]) for p in range(6)),
                       confidence=confidences(damaged, costs, lay), left_out=left_out if drop else ())
        got = unplaced(ids, sol)
        assert [{k: u[k] for k in ("id", "code")} for u in got] == expect
        assert all("--use-doubtful" in u["reason"] for u in got)
        placed = {p for row in lay.grid for p in row if p is not None}
        assert (2 in placed) != drop and len(placed) == (5 if drop else 6)


def test_two_pieces_traced_as_one_are_rejected_or_doubtful(pieces):
    data, features, _, _ = pieces
    # Pieces 0 and 1 are neighbours: put piece 1 against piece 0 where it would mate, a
    # little into it, and trace the union as one outline.
    a, b = features[0], features[1]
    poly_a = shapely.Polygon(a.shape.contour_px)
    shift = a.centroid_px - b.centroid_px + 0.8 * np.sqrt(a.shape.area_px) * np.array([1.0, 0.0])
    poly_b = shapely.affinity.translate(shapely.Polygon(b.shape.contour_px), *shift)
    union = poly_a.union(poly_b)
    assert union.geom_type == "Polygon"
    try:
        joined = find_corners(reshaped(a.shape, union))
    except VisionError:
        return  # rejected as not one piece: also right
    others = [joined] + features[2:]
    conf = confidences(others, side_costs(others, clearance=data.clearance_px))
    assert conf.piece[0] < DOUBTFUL_BELOW


def test_fit_model_is_monotone_and_never_certain():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 2))
    y = (x[:, 0] + 0.3 * rng.normal(size=400) > 0).astype(float)
    model = fit_model(x, y)
    p = model.probability(np.column_stack([np.linspace(-3, 3, 50), np.zeros(50)]))
    assert np.all(np.diff(p) >= 0) and 0.0 < p[0] < 0.1 and 0.9 < p[-1] < 1.0
    same = fit_model(x, np.ones(400))  # one class only: sure, but not certain
    assert np.all(same.probability(x) < 1.0) and np.all(same.probability(x) > 0.99)
