"""Segmentation for real-world inputs: noise is no piece, a tight crop touching the
border is a whole piece, several pieces in one image come in reading order with cut
fragments left out, and the real photographs of the dev set (when present)."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from shapely.geometry import Polygon

from jigsawbot.errors import NoPieceFound
from jigsawbot.frames import Pose2
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.vision import extract_shape, find_corners
from jigsawbot.vision.shape import extract_shapes
from jigsawbot.vision.synthetic import ImageConditions, camera_for, piece_view, render, render_piece

DEV = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real-pieces-100"
PUZZLE = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=2))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_uniform_noise_is_no_piece(seed):
    noise = np.random.default_rng(seed).integers(0, 256, (256, 256), dtype=np.uint8)
    with pytest.raises(NoPieceFound, match="no piece in view"):
        extract_shape(noise)
    assert extract_shapes(noise).shapes == ()


def test_blurred_noise_blobs_are_no_piece():
    noise = np.random.default_rng(3).normal(0.5, 0.25, (256, 256))
    blobs = cv2.GaussianBlur(noise, (0, 0), 3.0)
    image = np.clip(128 + (blobs - 0.5) * 2000, 0, 255).astype(np.uint8)
    with pytest.raises(NoPieceFound):
        extract_shape(image)


def test_tight_crop_touching_the_border_is_a_whole_piece():
    rng = np.random.default_rng(4)
    cam = camera_for((320, 320), 0.3)
    pose = Pose2(0.3 - cam.x_offset, 0.2 - cam.y_offset, 0.5)
    image, view = render_piece(PUZZLE.pieces[4], pose, cam, (0.3, 0.2), (320, 320), ImageConditions(noise_std=0.01), rng)
    u0, v0 = np.floor(view.outline_px.min(axis=0)).astype(int)
    u1, v1 = np.ceil(view.outline_px.max(axis=0)).astype(int)
    crop = image[v0 : v1 + 1, u0 : u1 + 1]
    shape = extract_shape(crop)
    truth = Polygon(view.outline_px - [u0, v0]).area
    assert abs(shape.area_px - truth) / truth < 0.01
    assert [s.kind for s in find_corners(shape).sides]  # CORNER works on it


def test_several_pieces_in_reading_order_and_fragments_ignored():
    rng = np.random.default_rng(5)
    cam = camera_for((600, 800), 0.25)
    views = []
    # Two rows of pieces, the lower row a little higher on the right, plus one piece cut
    # by the right-hand border.
    for k, (u, v) in enumerate([(150, 150), (400, 140), (640, 160), (160, 430), (420, 420)]):
        x, y = _world_at(cam, u, v)
        views.append(piece_view(PUZZLE.pieces[k], Pose2(x, y, 0.3 * k), cam, (0.0, 0.0)))
    x, y = _world_at(cam, 790, 430)
    cut = piece_view(PUZZLE.pieces[8], Pose2(x, y, 0.0), cam, (0.0, 0.0))
    image = render([v.outline_px for v in views] + [cut.outline_px], (600, 800), ImageConditions(noise_std=0.01), rng)
    seg = extract_shapes(image)
    assert seg.fragments == 1
    centres = np.array([s.centroid_px for s in seg.shapes])
    expected = np.array([v.centroid_px for v in views])
    assert len(centres) == 5 and np.allclose(centres, expected, atol=1.0)


def _world_at(cam, u, v):
    from jigsawbot.paper import image_to_robot

    return tuple(float(x) for x in image_to_robot(cam, u, v, 0.0, 0.0))


def test_colour_photo_with_shadow_and_jpeg_noise():
    rng = np.random.default_rng(6)
    cam = camera_for((480, 480), 0.2)
    pose = Pose2(*_world_at(cam, 240, 240), 0.7)
    view = piece_view(PUZZLE.pieces[4], pose, cam, (0.0, 0.0))
    gray = render([view.outline_px], (480, 480), ImageConditions(polarity="dark", light_gradient=0.1), rng)
    # A soft shadow below and right of the piece, a tinted table, JPEG compression.
    shadow = render([view.outline_px + 6.0], (480, 480), ImageConditions(polarity="dark", blur_sigma_px=5.0), rng)
    table = np.float64(gray) * (0.75 + 0.25 * np.float64(shadow) / 255.0 * (gray > 150) + (gray <= 150))
    colour = np.dstack([table * 0.9, table * 0.95, table]).clip(0, 255).astype(np.uint8)
    ok, jpeg = cv2.imencode(".jpg", colour, [cv2.IMWRITE_JPEG_QUALITY, 70])
    shape = extract_shape(cv2.imdecode(jpeg, cv2.IMREAD_COLOR))
    truth = Polygon(view.outline_px).area
    assert abs(shape.area_px - truth) / truth < 0.02


@pytest.mark.skipif(not (DEV / "photos").is_dir(), reason="dev set ../shared/data/real-pieces-100 not present")
def test_real_photos_segment_with_the_right_flat_sides():
    rows = json.loads((DEV / "solution.json").read_text())["rows"]
    where = {p: (r, c) for r, row in enumerate(rows) for c, p in enumerate(row)}
    for photo in [3, 2, 40, 34, 6, 11, 48, 52, 77, 95]:  # corners, edges, interior pieces
        image = cv2.imread(str(DEV / "photos" / f"{photo}.jpeg"))
        features = find_corners(extract_shape(image))
        r, c = where[photo]
        expected = (r in (0, len(rows) - 1)) + (c in (0, len(rows[0]) - 1))
        kinds = [s.kind.value for s in features.sides]
        assert kinds.count("flat") == expected, (photo, kinds)
        assert kinds.count("tab") + kinds.count("blank") == 4 - expected


def test_folder_images_in_natural_order(tmp_path):
    from jigsawbot.vision.folder import image_files

    for name in ["10.png", "2.JPG", "1.tif", "b.bmp", "a.txt", "piece-3.jpeg"]:
        (tmp_path / name).write_bytes(b"")
    assert [p.name for p in image_files(tmp_path)] == ["1.tif", "2.JPG", "10.png", "b.bmp", "piece-3.jpeg"]


@pytest.mark.parametrize("style", ["regular", "irregular"])
def test_a_region_of_two_pieces_is_oversized_and_no_piece_is(style):
    """The folder-level size test (issue 20 item 9): no piece of a generated 5x5 puzzle is
    taken for touching pieces, even where an irregular cut makes one twice the median;
    two neighbours taken as one are, on the regular grid (on an irregular cut the spread of
    sizes hides them: the shape test has to see those)."""
    from jigsawbot.vision.folder import oversized

    for seed in (1, 2, 3):
        puzzle = generate_puzzle(PuzzleConfig(rows=5, cols=5, seed=seed, style=style))
        areas = [p.area_m2 for p in puzzle.pieces]
        assert oversized(areas) == [None] * 25
        assert oversized(areas[:11]) == [None] * 11  # too few pieces for a verdict
        a, _, b, _ = puzzle.neighbours()[0]
        merged = [x for k, x in enumerate(areas) if k not in (a, b)] + [areas[a] + areas[b]]
        why = oversized(merged)
        assert why[:-1] == [None] * 23
        if style == "regular":
            assert why[-1] is not None and why[-1].startswith("not one piece") and "not split" in why[-1]

