"""Segmentation of colour scans by a colour model of the background: printed pieces
whose dark print runs out to the cut edge, on black, grey, wood and green felt, come out
whole, with their cut outline (the cardboard edge), not the print's."""

import cv2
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


def _shadowed_square(bg_bgr, rng):
    """A 240 px frame: a red-printed 100 px square piece with a light 1 px cardboard rim on
    a plain background, its shadow (45 % darker, 6 px off, 5 px soft) beside it, blur,
    noise and JPEG 75. Returns (image, truth mask, shadow mask away from the piece)."""
    n = 240
    img = np.ones((n, n, 3), np.float32) * np.asarray(bg_bgr, np.float32)
    piece = np.zeros((n, n), np.float32)
    piece[70:170, 70:170] = 1.0
    shadow = cv2.GaussianBlur(np.roll(piece, (6, 6), axis=(0, 1)), (0, 0), 5.0)
    img *= (1.0 - 0.45 * shadow)[..., None]
    rim = piece - cv2.erode(piece, np.ones((3, 3), np.uint8))
    img = img * (1 - piece[..., None]) + np.float32([0.15, 0.2, 0.75]) * (piece - rim)[..., None] + np.float32([0.7, 0.8, 0.86]) * rim[..., None]
    img = cv2.GaussianBlur(img, (0, 0), 1.0) + rng.normal(0, 0.01, img.shape).astype(np.float32)
    ok, buf = cv2.imencode(".jpg", np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 75])
    truth = piece > 0
    away = ~(cv2.dilate(truth.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0) & (shadow > 0.2)
    return cv2.imdecode(buf, cv2.IMREAD_COLOR), truth, away


@pytest.mark.parametrize("background", [(0.92, 0.92, 0.92), (0.5, 0.5, 0.5), (0.18, 0.42, 0.12), (0.30, 0.50, 0.68)], ids=["white", "grey", "felt", "wood"])
def test_a_shadow_is_background(background):
    """A shadow darkens the background's own colour: it stays background on white, grey,
    green felt and wood (the Lab model took 30-45 % of it for piece on felt and wood),
    and the piece beside it is found to within a pixel all round."""
    img, truth, away = _shadowed_square(background, np.random.default_rng(5))
    f, _ = normalise_any(img)
    found = f > 0.5
    assert away.sum() > 1000
    assert (found & away).sum() <= 0.01 * away.sum()
    assert (truth & ~found).sum() <= 400  # the piece's perimeter: at most its edge pixels


@pytest.mark.slow
@pytest.mark.parametrize(("background", "seed"), [("grey", 51), ("grey", 54), ("felt", 52)])
def test_photo_with_shadow_within_one_percent(background, seed):
    """Phone photos (shadow 3 % of the piece long, JPEG 70, 3 degrees of tilt) of printed
    irregular pieces on grey cloth and green felt: each outline within 1 % of the piece's
    size of the cut (95th percentile), through the folder reader's path (colour model,
    cut edges, luma snap). Before this model: 1.2-1.4 % on grey, 2.6-3.7 % on felt."""
    puzzle = generate_puzzle(PuzzleConfig(rows=1, cols=2, seed=seed, style="irregular"))
    cond = SceneConditions(mode="photo", background=background, piece_px=200, per_image=2, jpeg_quality=70, perspective_deg=3.0)
    im = render_puzzle(puzzle, cond, seed=seed).images[0]
    seg = extract_shapes(im.image, normalised=normalise_any(im.image), snap_to_luma=True)
    assert len(seg.shapes) == 2
    for t in im.pieces:
        hits = [s for s in seg.shapes if shapely.Polygon(t.outline_px).contains(shapely.Point(*s.centroid_px))]
        assert len(hits) == 1
        assert _p95(hits[0].contour_px, t.outline_px) <= 0.01 * t.size_px
