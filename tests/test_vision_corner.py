"""CORNER on synthetic images: corners where the generator put them, sides in
counter-clockwise order, kinds right, tab shoulders and blank mouths not taken for corners."""

import numpy as np
import pytest

from jigsawbot.frames import Pose2
from jigsawbot.geometry import PuzzleConfig, SideKind, generate_puzzle
from jigsawbot.vision import extract_shape, find_corners
from jigsawbot.vision.synthetic import ImageConditions, camera_for, random_pose_under_camera, render, render_piece, true_side_index

ARM = (0.3, 0.2)
CASES = [
    ("camera-dark", (256, 256), 0.5, 1.03, ImageConditions()),
    ("camera-hard", (256, 256), 0.5, 1.03, ImageConditions(noise_std=0.03, blur_sigma_px=1.0, light_gradient=0.3)),
    ("photo-light-hard", (900, 1200), 0.1, 1.0, ImageConditions(polarity="light", noise_std=0.03, blur_sigma_px=2.0, light_gradient=0.3)),
]


@pytest.mark.parametrize("name,shape,mm,xscale,cond", CASES, ids=[c[0] for c in CASES])
def test_corners_and_kinds_on_many_pieces(name, shape, mm, xscale, cond):
    rng = np.random.default_rng(11)
    cam = camera_for(shape, mm, xscale)
    errors = []
    count = 6 if shape[0] > 256 else 16
    for seed in range(count):
        puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=seed))
        piece = puzzle.pieces[int(rng.integers(9))]
        pose = random_pose_under_camera(rng, cam, ARM)
        image, view = render_piece(piece, pose, cam, ARM, shape, cond, rng)
        features = find_corners(extract_shape(image))
        d = np.linalg.norm(features.corners_px[:, None] - view.corners_px[None], axis=2)
        errors.extend(d.min(axis=1))
        first = true_side_index(view, features.sides[0].start_px)
        for k, side in enumerate(features.sides):
            truth = piece.sides[(first + k) % 4]  # same cyclic order: counter-clockwise
            assert side.kind == truth.kind, (seed, k, side.kind, truth.kind, side.bulge)
            assert side.confidence > 0.3
            assert np.allclose(side.start_px, features.corners_px[k]) and np.allclose(side.end_px, features.corners_px[(k + 1) % 4])
            assert side.arc_length_px >= side.length_px
    errors = np.array(errors) / (1.0 if shape[0] == 256 else (0.5 / mm))  # in camera-equivalent pixels
    assert np.median(errors) < 0.6 and errors.max() < 2.0


def test_sides_run_counter_clockwise_and_centre_is_the_length_weighted_mean():
    rng = np.random.default_rng(5)
    puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=2))
    cam = camera_for((256, 256), 0.5)
    image, view = render_piece(puzzle.pieces[4], Pose2(0.3, 0.2, 0.4), cam, ARM, (256, 256), ImageConditions(), rng)
    f = find_corners(extract_shape(image))
    c = f.corners_px
    # Screen-counter-clockwise corners: positive screen-oriented area (v grows down).
    area = -0.5 * np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1])
    assert area > 0
    for s in f.sides:
        seg = np.hypot(*np.diff(s.points_px, axis=0).T)
        mids = 0.5 * (s.points_px[1:] + s.points_px[:-1])
        assert np.allclose(s.centre_px, (mids * seg[:, None]).sum(0) / seg.sum())


def test_a_plain_rectangle_has_four_flat_sides():
    rng = np.random.default_rng(0)
    rect = np.array([[60.0, 80.0], [60.0, 180.0], [190.0, 180.0], [190.0, 80.0]])  # screen-ccw
    image = render([rect], (256, 256), ImageConditions(noise_std=0.02), rng)
    f = find_corners(extract_shape(image))
    assert all(s.kind == SideKind.FLAT for s in f.sides)
    d = np.linalg.norm(f.corners_px[:, None] - rect[None], axis=2).min(axis=1)
    assert d.max() < 0.5


@pytest.mark.parametrize("style", ["irregular", "irregular+varied-tabs+wavy"])
def test_corners_of_skewed_pieces_lie_on_the_outline(style):
    """Irregular cuts (corner angles 55-125 degrees, sides up to 2:1, off-centre tabs,
    wavy sides): CORNER's corners within 2 % of the piece size of the true ones, on the
    outline, and the side kinds right."""
    from shapely.geometry import Polygon
    import shapely

    from jigsawbot.vision.synthetic import SceneConditions, render_puzzle

    puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=21, style=style))
    rendered = render_puzzle(puzzle, SceneConditions(printed=False, piece_px=150), seed=21)
    for im in rendered.images:
        t = im.pieces[0]
        f = find_corners(extract_shape(im.image))
        d = np.linalg.norm(t.corners_px[:, None] - f.corners_px[None], axis=2)
        assert d.min(axis=1).max() < 0.02 * t.size_px, (t.piece_id, d.min(axis=1) / t.size_px)
        outline = Polygon(f.shape.contour_px).exterior
        assert np.all(shapely.distance(shapely.points(f.corners_px), outline) <= max(0.015 * t.size_px, 3.0) + 1e-9)
        first = int(np.argmin(np.linalg.norm(t.corners_px - f.sides[0].start_px, axis=1)))
        assert [s.kind.value for s in f.sides] == [t.side_kinds[(first + k) % 4] for k in range(4)]
