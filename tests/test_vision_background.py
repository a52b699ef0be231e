"""Segmentation of colour scans by a colour model of the background: printed pieces
whose dark print runs out to the cut edge, on black, grey, wood and green felt, come out
whole, with their cut outline (the cardboard edge), not the print's."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import shapely

from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.vision import extract_shapes
from jigsawbot.vision.background import normalise_any
from jigsawbot.vision.synthetic import SceneConditions, render_puzzle

DEV = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real-pieces-100"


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
    seen = {}
    seg = extract_shapes(im.image, normalised=normalise_any(im.image, seen))
    assert not seen["textured"]  # felt fibres and wood grain are no weave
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



def _piece_on_cloth(rng, n=900, weave=0.0, grey_px=200, grey_share=0.5, bright_patch=0.0):
    """A 900 px frame (shrunk for the model, as the dev photos are) of a 400 px square piece
    on white cloth with a light gradient and a fine diagonal weave (`weave`: its amplitude,
    a share of the brightness): the piece's left `grey_px` printed in a grey that is the
    cloth's own colour darkened to `grey_share` (as a shadow would darken it), the rest
    yellow, with a light 1 px rim. `bright_patch`: a soft patch of the cloth that much
    brighter than the rest (uneven light). Returns (image, truth mask)."""
    vv, uu = np.mgrid[0:n, 0:n].astype(np.float32)
    cloth = np.float32([0.80, 0.82, 0.83])
    light = 1.0 + 0.06 * (uu / n - 0.5)
    light += bright_patch * np.exp(-(((uu - 0.12 * n) ** 2 + (vv - 0.85 * n) ** 2) / (2 * (0.08 * n) ** 2)))
    img = cloth * light[..., None]
    truth = np.zeros((n, n), bool)
    truth[250:650, 250:650] = True
    inner = np.zeros_like(truth)
    inner[251:649, 251:649] = True
    img[truth] = [0.75, 0.8, 0.84]  # the cardboard rim
    left = inner.copy()
    left[:, 251 + grey_px :] = False
    img[left] = cloth * grey_share
    img[inner & ~left] = [0.15, 0.65, 0.75]
    img = cv2.GaussianBlur(img, (0, 0), 1.0) + rng.normal(0, 0.01, img.shape).astype(np.float32)
    # The weave: threads a few pixels wide, on the cloth only.
    threads = np.sign(np.sin(2 * np.pi * (uu + vv) / 5.0) * np.sin(2 * np.pi * (uu - vv) / 7.0))
    img *= np.where(truth, 1.0, 1.0 + weave * threads)[..., None].astype(np.float32)
    ok, buf = cv2.imencode(".jpg", np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 85])
    return cv2.imdecode(buf, cv2.IMREAD_COLOR), truth


def _mask_errors(f, truth):
    """(pixels taken for piece more than 4 px off it, pixels of its core left out)."""
    found = f > 0.5
    ring = cv2.dilate(truth.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
    core = cv2.erode(truth.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
    return int((found & ~ring).sum()), int((core & ~found).sum())


def _assert_one_whole_piece(img, truth, textured):
    """The model's piece is the true one within 4 px all round, SHAPE finds it whole, and
    the background is seen as woven or not (the folder reader snaps outlines to the luma
    step only on plain ones)."""
    seen = {}
    f, polarity = normalise_any(img, seen)
    assert seen["textured"] is textured
    extra, missing = _mask_errors(f, truth)
    assert extra <= 200 and missing <= 200, (extra, missing)
    seg = extract_shapes(img, normalised=(f, polarity))
    assert len(seg.shapes) == 1 and seg.fragments == 0


def test_grey_print_too_wide_for_a_shadow():
    """Half the piece printed in the cloth's own colour darkened by half, as a shadow would
    darken it: too wide for a shadow, it is print, and the piece comes out whole (before,
    it was left out as shadow; the dev photos 77 and 98 were doubtful for it)."""
    img, truth = _piece_on_cloth(np.random.default_rng(7))
    _assert_one_whole_piece(img, truth, textured=False)


def test_woven_cloth():
    """White cloth with a weave that shrinking averages away: its colour is judged on a
    copy blurred over the weave, in that copy's own spread, and a narrow strip of grey
    print (too narrow to tell from a shadow by its shape) is piece: the piece comes out
    whole and none of the cloth is taken for piece. Before, the shrunk copy's spread took
    most of such cloth for piece (the dev photos 20-54 were rejected as cut by the border)."""
    img, truth = _piece_on_cloth(np.random.default_rng(9), weave=0.1, grey_px=50)
    _assert_one_whole_piece(img, truth, textured=True)


def test_uneven_light_brighter_patch_is_background():
    """A soft patch of cloth 6 % brighter than the rest (light the quadratic surface
    misses) stays background; the dev photos' corners and blanks had such patches."""
    img, truth = _piece_on_cloth(np.random.default_rng(8), grey_px=0, bright_patch=0.06)
    f, _ = normalise_any(img)
    extra, missing = _mask_errors(f, truth)
    assert extra <= 200 and missing <= 200, (extra, missing)


def _ring(mask, centre, radius):
    cv2.circle(mask, centre, radius, 1, 1)


def test_a_chain_that_closes_a_loop_off_the_piece_is_dropped():
    """`_loops_off`: an edge chain beyond the cut's band that encloses background on its
    own (a fibre's ring on the cloth, touching the cut's chain) is not the cut; a chain
    that leaves the piece and comes back to it, and a chain running round the whole piece
    (its rim lost by the colour model), are kept. Before, every chain touching the cut
    was kept and the ring filled into the piece (the dev photo 92)."""
    from jigsawbot.vision.background import _distance_to, _loops_off

    piece = np.zeros((200, 200), bool)
    piece[60:140, 60:140] = True
    to_piece = _distance_to(piece)
    edges = np.zeros((200, 200), np.uint8)
    cv2.rectangle(edges, (59, 59), (140, 140), 1, 1)  # the cut itself, on the piece's edge
    _ring(edges, (160, 160), 14)  # a fibre's ring off the corner (140, 140)
    cv2.line(edges, (141, 150), (150, 150), 1)  # ... joined to the cut's chain
    edges[140:151, 141] = 1
    bridge = np.zeros_like(edges)
    cv2.polylines(bridge, [np.array([[80, 59], [80, 45], [120, 45], [120, 59]], np.int32)], False, 1)  # out and back
    around = np.zeros_like(edges)
    cv2.rectangle(around, (52, 52), (147, 147), 1, 1)  # round the whole piece, 8 px out
    ring = np.zeros_like(edges)
    _ring(ring, (160, 160), 14)
    dropped = _loops_off(edges > 0, to_piece)
    assert dropped[ring > 0].mean() > 0.9
    assert not dropped[60:141, 59].any()  # the cut's own chain stays
    for kept in (bridge, around):
        assert not _loops_off((edges > 0) & ~(ring > 0) | (kept > 0), to_piece).any()


@pytest.mark.slow  # 2-4 s: the colour model on a full-resolution photo
@pytest.mark.skipif(not (DEV / "photos").is_dir(), reason="dev set ../shared/data/real-pieces-100 not present")
def test_dev_photo_92_fibre_at_the_corner_is_background():
    """A faint fibre's ring lying on the cloth against a corner of the dev photo 92 (50 px
    across on a 950 px piece): its Canny chain joins the cut's, and was followed and filled
    into the piece (a bump that made the piece doubtful: rank first 356 / 360). Its
    inside stays background."""
    image = cv2.imread(str(DEV / "photos" / "92.jpeg"))
    f, _ = normalise_any(image)
    assert f[1355:1366, 948:959].max() < 0.5  # inside the ring
    assert f[1000, 600] == 1.0  # the piece


@pytest.mark.slow  # 2-4 s: the colour model on a full-resolution photo
@pytest.mark.skipif(not (DEV / "photos").is_dir(), reason="dev set ../shared/data/real-pieces-100 not present")
def test_dev_photo_19_smudge_beside_grey_print_is_background():
    """A grey smudge on the paper of the dev photo 19, touching the piece's grey print at a
    corner: the print is too thick for a shadow, the smudge is not, and only the thick
    part loses the shadow allowance. Before, the whole region did, and the smudge was
    taken into the piece (45 px off `main`'s outline; the pair 19-42 not ranked first)."""
    image = cv2.imread(str(DEV / "photos" / "19.jpeg"))
    f, _ = normalise_any(image)
    assert (f[1250:1310, 335:375] > 0.5).mean() < 0.1  # the smudge (about half of it before)
    assert f[1000, 700] == 1.0 and f[900, 800] == 1.0  # the piece


def _half_white_square(rim_bgr, rng, n=400, side=120):
    """A square printed piece on white paper (0.92): its left 60 % dark blue, the rest
    white print (0.93, the paper's brightness) running out to the cut, ringed by a 1.5 px
    cardboard rim of `rim_bgr`; blur, noise, JPEG 75. Returns (image, truth mask)."""
    img = np.full((n, n, 3), 0.92, np.float32) + np.float32([0.004, -0.006, 0.002])
    lo, hi = (n - side) // 2, (n + side) // 2
    truth = np.zeros((n, n), np.uint8)
    truth[lo:hi, lo:hi] = 1
    inner = np.zeros((n * 4, n * 4), np.uint8)
    inner[lo * 4 + 6 : hi * 4 - 6, lo * 4 + 6 : hi * 4 - 6] = 255  # 1.5 px in
    inner = cv2.resize(inner.astype(np.float32) / 255.0, (n, n), interpolation=cv2.INTER_AREA)
    rim = truth.astype(np.float32) - inner
    colour = np.empty((n, n, 3), np.float32)
    colour[:, : n // 2 + side // 10] = (0.45, 0.2, 0.1)
    colour[:, n // 2 + side // 10 :] = 0.93
    img = img * (1 - truth[..., None]) + colour * inner[..., None] + np.float32(rim_bgr) * rim[..., None]
    img = cv2.GaussianBlur(img, (0, 0), 0.6) + rng.normal(0, 0.008, img.shape).astype(np.float32)
    ok, buf = cv2.imencode(".jpg", np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 75])
    return cv2.imdecode(buf, cv2.IMREAD_COLOR), truth > 0


def test_white_print_ringed_by_the_rim_is_piece():
    """White print on white paper has the background's colour: only the cardboard's darker
    rim round it tells it from the paper (`enclosed_print`). With the rim the whole square
    is found; with no rim (the rim of the paper's colour) the white part is not invented."""
    img, truth = _half_white_square((0.70, 0.80, 0.86), np.random.default_rng(3))
    seen = {}
    f, _ = normalise_any(img, seen)
    found = f > 0.5
    assert seen["light"]
    assert (truth & ~found).sum() <= 0.06 * truth.sum()  # the rim's outer pixels: the snap finds them
    assert (found & ~truth).sum() <= 0.02 * truth.sum()
    seg = extract_shapes(img, normalised=(f, "dark"), snap_to_luma=True, light_background=True, colour_piece=seen["colour_piece"])
    assert len(seg.shapes) == 1
    lo, hi = 140 - 0.5, 260 - 0.5
    assert _p95(seg.shapes[0].contour_px, np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])) <= 1.5  # 1.25 % of 120 px (the corners)
    # The outline rests on the rim alone along the white part: 45 % of it.
    assert 0.35 <= seg.shapes[0].rim_only_share <= 0.65
    img, truth = _half_white_square((0.92, 0.92, 0.92), np.random.default_rng(3))
    found = normalise_any(img)[0] > 0.5
    assert (truth & ~found).sum() >= 0.3 * truth.sum()
