"""jigsawbot.solve.confidence: confidences in 0..1 for every piece and side; a notch cut
into a piece lowers its confidence and its notched side's; a doubtful outline (a tab
lost, two pieces traced as one) is left out of the layout unless kept; the calibration's
fitting on its own."""

import numpy as np
import pytest
import shapely
import shapely.affinity

from jigsawbot.errors import VisionError
from jigsawbot.solve import Solution, doubtful_pieces, layout_without, turn_into_layout_deg
from jigsawbot.solve.confidence import DOUBTFUL_BELOW, confidences, fit_model
from jigsawbot.solve.costs import side_costs
from jigsawbot.solve.damage import notched, reshaped, tab_lost
from jigsawbot.solve.outlines import unplaced
from jigsawbot.vision import extract_shape, find_corners

from _puzzle_images import render_puzzle, true_pairs


@pytest.fixture(scope="module")
def pieces():
    data = render_puzzle(2, 3, seed=3)
    features = [find_corners(extract_shape(im)) for im in data.images]
    damaged = list(features)
    damaged[2] = tab_lost(features[2], 3)  # its sides: tab, flat, flat, tab; then three flats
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


def test_a_notch_lowers_the_piece_and_its_side(pieces):
    data, features, _, _ = pieces
    cut = list(features)
    cut[2] = notched(features[2], side=1, depth=0.3, width=0.3)  # into a flat side: now a "blank"
    assert cut[2].sides[1].kind.value == "blank"
    conf = confidences(cut, side_costs(cut, clearance=data.clearance_px))
    assert conf.piece[2] < 0.7 and np.all(np.delete(conf.piece, 2) > 0.9)
    # The notch fits no tab: that side's first candidate is in doubt, the others are not.
    assert conf.side[4 * 2 + 1] < 0.25 and np.all(conf.side[[8, 10, 11]] > 0.9)


def test_a_lost_tab_makes_the_piece_doubtful(pieces):
    _, _, damaged, costs = pieces
    assert [s.kind.value for s in damaged[2].sides].count("flat") == 3
    conf = confidences(damaged, costs)
    assert conf.doubtful == (2,) and conf.piece[2] < DOUBTFUL_BELOW


def test_a_doubtful_piece_is_left_out_and_listed(pieces):
    _, _, damaged, costs = pieces
    conf = confidences(damaged, costs)
    left_out = doubtful_pieces(conf.piece)
    assert left_out == (2,)
    lay = layout_without(costs, 2, 3, left_out)
    sol = Solution(costs, lay, tuple(None for _ in range(6)), confidence=confidences(damaged, costs, lay), left_out=left_out)
    got = unplaced([f"p{k}" for k in range(6)], sol)
    assert [(u["id"], u["code"]) for u in got] == [("p2", "doubtful_outline")] and "--use-doubtful" in got[0]["reason"]
    assert {p for row in lay.grid for p in row if p is not None} == {0, 1, 3, 4, 5}


def test_use_doubtful_keeps_a_doubtful_piece_in(pieces, monkeypatch):
    """The mechanism, apart from where the threshold lies: a notched piece that still fits
    (confidence about 0.5) is made doubtful by a higher threshold."""
    import jigsawbot.solve
    import jigsawbot.solve.confidence

    data, features, _, _ = pieces
    cut = list(features)
    cut[2] = notched(features[2], side=0, depth=0.12, width=0.1)  # into its tab: still tab, flat, flat, tab
    assert [s.kind.value for s in cut[2].sides] == [s.kind.value for s in features[2].sides]
    monkeypatch.setattr(jigsawbot.solve.confidence, "DOUBTFUL_BELOW", 0.9)
    dropped = jigsawbot.solve.solve_layout(cut, 2, 3, clearance=data.clearance_px, image_scales=False, drop_doubtful=True)
    assert dropped.left_out == (2,) and dropped.layout.position(2) is None
    kept = jigsawbot.solve.solve_layout(cut, 2, 3, clearance=data.clearance_px, image_scales=False, drop_doubtful=False)
    assert kept.left_out == () and kept.layout.position(2) is not None and kept.layout.unplaced == ()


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
