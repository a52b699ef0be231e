"""The cell's second look at a piece CORNER refused as more than one: a handle's light top
joined to a blank by a thread of background is closed into the piece
(`vision.table.close_handle_threads`), and the piece's four sides come out as they are."""

import cv2
import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from jigsawbot.errors import AmbiguousImage
from jigsawbot.frames import Pose2
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.geometry.handle import handle_point
from jigsawbot.vision import extract_shape, find_corners
from jigsawbot.vision.synthetic import ImageConditions, camera_for, render_piece, world_to_px
from jigsawbot.vision.table import close_handle_threads

ARM = (0.3, 0.2)


def _piece_with_a_threaded_handle():
    """Irregular seed 0's piece 1 in a 256-px view at 0.5 mm a pixel, with a light disc
    (the handle's top as the camera sees it, 5.6 mm) near its deep blank and a 1-px
    thread of background from the disc to the outline."""
    piece = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=0, style="irregular")).pieces[1]
    cam = camera_for((256, 256), 0.5)
    pose = Pose2(ARM[0], ARM[1], 0.3)
    image, view = render_piece(piece, pose, cam, ARM, (256, 256), ImageConditions(blur_sigma_px=0.7), np.random.default_rng(0))
    poly = Polygon(piece.outline_points())
    # The disc 7 mm from the outline, nearest the centre of gravity (the handle rule).
    at = handle_point(piece.outline_points(), 0.005, 0.002)
    near = np.array(poly.exterior.interpolate(poly.exterior.project(Point(*at))).coords[0])
    c, e = world_to_px(cam, ARM, pose.apply(np.array([at, near])))
    light = int(np.median(image[:8]))
    cv2.circle(image, tuple(int(round(v)) for v in c), 11, light, -1, lineType=cv2.LINE_AA)
    cv2.line(image, tuple(int(round(v)) for v in c), tuple(int(round(v)) for v in e), light, 1)
    return piece, image


def test_a_handle_threaded_to_a_blank_is_refused_then_closed_into_its_piece():
    piece, image = _piece_with_a_threaded_handle()
    with pytest.raises(AmbiguousImage, match="bulges"):
        find_corners(extract_shape(image, centred=True))
    features = find_corners(extract_shape(close_handle_threads(image), centred=True))
    seen = sorted(s.kind.value for s in features.sides)
    assert seen == sorted(s.kind.value for s in piece.sides)
    size = np.sqrt(Polygon(piece.outline_points()).area)
    true_max = max(np.abs((np.asarray(s.points) - s.points[0]) @ np.array([[0, -1], [1, 0]]) @ (np.asarray(s.points[-1]) - s.points[0])).max()
                   / np.linalg.norm(np.asarray(s.points[-1]) - s.points[0]) for s in piece.sides) / size
    seen_max = max(abs(s.bulge) * s.length_px for s in features.sides) / np.sqrt(features.shape.area_px)
    assert abs(seen_max - true_max) < 0.05


def test_closing_leaves_a_piece_without_threads_as_it_was():
    piece = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=1)).pieces[4]
    cam = camera_for((256, 256), 0.5)
    image, _ = render_piece(piece, Pose2(ARM[0], ARM[1], 0.7), cam, ARM, (256, 256), ImageConditions(blur_sigma_px=0.7), np.random.default_rng(1))
    a = extract_shape(image, centred=True)
    b = extract_shape(close_handle_threads(image), centred=True)
    assert abs(a.area_px - b.area_px) < 0.01 * a.area_px
