"""Rendered puzzles (scans and photos of generated pieces): their truth holds. Masks match
the outlines, corners lie on the outlines, the files decode to the images, every piece is
whole in its frame, the same seed renders the same bytes, and the print's dark patches
reach the cut edge on at least a third of the pieces."""

import cv2
import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.vision.synthetic import BACKGROUNDS, SceneConditions, render_puzzle


@pytest.fixture(scope="module")
def puzzle():
    return generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=5, style="irregular+varied-tabs+wavy"))


@pytest.fixture(scope="module")
def photos(puzzle):
    cond = SceneConditions(mode="photo", background="wood", piece_px=110, jpeg_quality=70, perspective_deg=3.0)
    return render_puzzle(puzzle, cond, seed=3)


def test_masks_match_outlines_and_corners_lie_on_them(photos):
    assert len(photos.images) == 9
    for im in photos.images:
        assert im.labels.shape == im.image.shape[:2]
        for t in im.pieces:
            poly = Polygon(t.outline_px)
            assert poly.is_valid
            mask = im.labels == t.piece_id + 1
            vv, uu = np.nonzero(mask)
            assert np.all(shapely.contains_xy(poly.buffer(0.01), uu, vv))  # every labelled pixel centre inside
            # The pixel count is the area to within the pixels the outline crosses.
            assert abs(mask.sum() - poly.area) < 0.25 * poly.length
            d = shapely.distance(shapely.points(t.corners_px), poly.exterior)
            assert d.max() < 0.05
            assert t.size_px == pytest.approx(np.sqrt(poly.area))
            # Whole in the frame, with room around it.
            assert t.outline_px.min() > 5 and np.all(t.outline_px.max(axis=0) < np.array(im.image.shape[1::-1]) - 5)


def test_files_decode_to_the_images(photos):
    for im in photos.images:
        assert im.suffix == ".jpg"
        decoded = cv2.imdecode(np.frombuffer(im.data, np.uint8), cv2.IMREAD_COLOR)
        assert np.array_equal(decoded, im.image)


def test_same_seed_same_bytes(puzzle):
    cond = SceneConditions(mode="scan", background="felt", piece_px=80, per_image=4)
    a, b = render_puzzle(puzzle, cond, seed=1), render_puzzle(puzzle, cond, seed=1)
    c = render_puzzle(puzzle, cond, seed=2)
    assert [im.data for im in a.images] == [im.data for im in b.images]
    assert a.images[0].data != c.images[0].data
    assert [len(im.pieces) for im in a.images] == [4, 4, 1]  # several pieces a scan
    # Pieces of one scan do not overlap: each labels its own pixels.
    im = a.images[0]
    assert sorted(np.unique(im.labels))[1:] == [t.piece_id + 1 for t in im.pieces]


def test_dark_print_reaches_the_edge_of_a_third_of_the_pieces():
    pz = generate_puzzle(PuzzleConfig(rows=5, cols=5, seed=2, style="irregular"))
    rp = render_puzzle(pz, SceneConditions(piece_px=80), seed=4)
    dark = [t.dark_edge > 0.05 for im in rp.images for t in im.pieces]
    assert np.mean(dark) >= 1 / 3


@pytest.mark.parametrize("background", BACKGROUNDS)
def test_pieces_stand_on_every_background(puzzle, background):
    """Plain pieces differ from every background."""
    rp = render_puzzle(puzzle, SceneConditions(background=background, printed=False, piece_px=80, per_image=9), seed=0)
    im = rp.images[0]
    mask = (im.labels > 0).astype(np.uint8)
    inside = cv2.erode(mask, np.ones((7, 7), np.uint8)) > 0
    outside = cv2.dilate(mask, np.ones((7, 7), np.uint8)) == 0
    img = im.image.astype(float)
    diff = np.linalg.norm(img[inside].mean(axis=0) - img[outside].mean(axis=0))
    assert diff > 10.0


def test_layout_is_the_solved_grid(puzzle, photos):
    lay = photos.layout
    assert len(lay) == 3 and len(lay[0]) == 3
    top_left = puzzle.pieces[lay[0][0]]
    assert (top_left.row, top_left.col) == (2, 0)  # row 0 of the layout is the picture's top
    k, t = photos.truth(lay[1][1])
    assert t.piece_id == lay[1][1] and 0 <= k < len(photos.images)


def test_bad_conditions_are_refused():
    with pytest.raises(ValueError, match="background"):
        SceneConditions(background="carpet")
    with pytest.raises(ValueError, match="jpeg_quality"):
        SceneConditions(jpeg_quality=0)
