"""Segmentation of colour scans by a colour model of the background: printed pieces
whose dark print runs out to the cut edge, on black, grey, wood and green felt, come out
whole, with their cut outline (the cardboard edge), not the print's."""

import numpy as np
import pytest
import shapely

from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.vision import extract_shapes
from jigsawbot.vision.background import normalise_any
from jigsawbot.vision.synthetic import SceneConditions, render_puzzle


def _p95(a, b):
    pa, pb = shapely.Polygon(a), shapely.Polygon(b)
    sa, sb = np.asarray(pa.exterior.segmentize(1.0).coords), np.asarray(pb.exterior.segmentize(1.0).coords)
    d = np.concatenate([shapely.distance(shapely.points(sa), pb.exterior), shapely.distance(shapely.points(sb), pa.exterior)])
    return float(np.percentile(d, 95))


@pytest.mark.parametrize(("background", "typical"), [("black", 0.01), ("grey", 0.015), ("wood", 0.01), ("felt", 0.01)])
def test_printed_pieces_on_plain_backgrounds(background, typical):
    """Every piece found once; the typical piece's outline within 1 % of its size (95th
    percentile; 1.5 % on grey). Not yet every piece: JPEG's coarse colour planes bleed
    strong print colours a few pixels out over the background (up to 5 % seen on grey)."""
    puzzle = generate_puzzle(PuzzleConfig(rows=2, cols=3, seed=31, style="irregular"))
    rendered = render_puzzle(puzzle, SceneConditions(background=background, piece_px=150, per_image=6, jpeg_quality=70), seed=31)
    im = rendered.images[0]
    assert sum(t.dark_edge > 0.05 for t in im.pieces) >= 2  # dark print at the edge of some
    seg = extract_shapes(im.image, normalised=normalise_any(im.image))
    assert len(seg.shapes) == 6
    errors = []
    for t in im.pieces:
        hits = [s for s in seg.shapes if shapely.Polygon(t.outline_px).contains(shapely.Point(*s.centroid_px))]
        assert len(hits) == 1
        errors.append(_p95(hits[0].contour_px, t.outline_px) / t.size_px)
    assert np.median(errors) <= typical and max(errors) <= 0.05, errors
