"""SHAPE and the table scan on synthetic images: both polarities, noise, blur, uneven
light, camera-sized and high-resolution frames, and the error cases."""

import numpy as np
import pytest
from shapely import distance, points
from shapely.geometry import Polygon

from jigsawbot.errors import AmbiguousImage, NoPieceFound, VisionError
from jigsawbot.frames import Pose2
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.vision import extract_shape, find_blobs, read_image
from jigsawbot.vision.shape import signed_area_px
from jigsawbot.vision.synthetic import ImageConditions, camera_for, random_pose_under_camera, render, render_piece

PUZZLE = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=7))
CENTRE_PIECE = PUZZLE.pieces[4]
ARM = (0.3, 0.2)

CONDITIONS = {
    "clean-dark": ImageConditions(),
    "clean-light": ImageConditions(polarity="light"),
    "hard-dark": ImageConditions(noise_std=0.03, blur_sigma_px=1.0, light_gradient=0.3),
    "hard-light": ImageConditions(polarity="light", noise_std=0.03, blur_sigma_px=1.0, light_gradient=0.3),
}
FRAMES = {"camera-256": ((256, 256), 0.5, 1.03), "photo-900x1200": ((900, 1200), 0.1, 1.0)}


def _frame(name, cond, seed=0, piece=CENTRE_PIECE):
    shape, mm, xscale = FRAMES[name]
    cam = camera_for(shape, mm, xscale)
    rng = np.random.default_rng(seed)
    pose = random_pose_under_camera(rng, cam, ARM)
    return render_piece(piece, pose, cam, ARM, shape, CONDITIONS[cond], rng)


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("cond", CONDITIONS)
def test_shape_follows_the_true_outline(frame, cond):
    image, view = _frame(frame, cond)
    shape = extract_shape(image)
    truth = Polygon(view.outline_px)
    d = distance(points(shape.contour_px), truth.exterior)
    # Sub-pixel: the boundary is within a tenth of a pixel on average (corners are
    # rounded by blur, hence the looser maximum).
    assert np.mean(d) < 0.15
    assert np.percentile(d, 95) < 0.5
    assert abs(shape.area_px - truth.area) / truth.area < 0.005
    assert np.hypot(*(np.array(shape.centroid_px) - view.centroid_px)) < 0.1
    assert signed_area_px(shape.contour_px) > 0  # counter-clockwise on the screen
    assert shape.polarity == CONDITIONS[cond].polarity


def test_shape_ignores_partial_pieces_and_dust():
    shape_px, mm, xscale = FRAMES["camera-256"]
    cam = camera_for(shape_px, mm, xscale)
    rng = np.random.default_rng(1)
    pose = random_pose_under_camera(rng, cam, ARM)
    # A neighbour cut by the image border and a 3x3 px speck of dust.
    cut = Pose2(pose.x - 0.055, pose.y, 0.3)
    image, view = render_piece(CENTRE_PIECE, pose, cam, ARM, shape_px, ImageConditions(), rng, others=[(PUZZLE.pieces[3], cut)])
    image[20:23, 200:203] = 40
    shape = extract_shape(image)
    assert abs(shape.area_px - Polygon(view.outline_px).area) / Polygon(view.outline_px).area < 0.005


def test_no_piece_and_several_pieces_are_errors():
    rng = np.random.default_rng(2)
    blank = np.full((256, 256), 200, np.uint8)
    with pytest.raises(NoPieceFound):
        extract_shape(blank)
    noisy_blank = np.clip(200 + rng.normal(0, 3, (256, 256)), 0, 255).astype(np.uint8)
    with pytest.raises(NoPieceFound):
        extract_shape(noisy_blank)
    cam = camera_for((256, 256), 0.5)
    only_cut = render(
        [np.array([[-20.0, 60], [60, 60], [60, 140], [-20, 140]])], (256, 256), ImageConditions(), rng
    )
    with pytest.raises(NoPieceFound, match="border"):
        extract_shape(only_cut)
    two = render(
        [np.array([[20.0, 20], [100, 20], [100, 100], [20, 100]]), np.array([[140.0, 140], [220, 140], [220, 220], [140, 220]])],
        (256, 256),
        ImageConditions(),
        rng,
    )
    with pytest.raises(AmbiguousImage):
        extract_shape(two)
    del cam


@pytest.mark.parametrize(
    "bad",
    [np.zeros((0, 0), np.uint8), np.zeros((4, 4), np.uint8), np.zeros((64, 64), np.int64), np.full((64, 64), np.nan), "image", np.zeros((64, 64, 2), np.uint8)],
    ids=["empty", "tiny", "int64", "nan", "not-array", "two-channel"],
)
def test_unusable_input_is_a_vision_error(bad):
    with pytest.raises(VisionError):
        extract_shape(bad)


def test_colour_and_float_images_are_accepted():
    image, view = _frame("camera-256", "clean-dark")
    colour = np.dstack([image, image, image])
    a = extract_shape(colour)
    b = extract_shape(image.astype(np.float32) / 255.0)
    assert abs(a.area_px - b.area_px) < 1.0


def test_read_image_errors(tmp_path):
    with pytest.raises(VisionError, match="no such file"):
        read_image(tmp_path / "missing.png")
    junk = tmp_path / "junk.png"
    junk.write_text("not an image")
    with pytest.raises(VisionError):
        read_image(junk)


def test_table_scan_finds_every_blob_on_a_compressed_image():
    rng = np.random.default_rng(3)
    shape_px = (480, 640)
    cam = camera_for(shape_px, 0.5)
    poses = [Pose2(0.3 + dx, 0.2 + dy, th) for dx, dy, th in [(0.05, 0.03, 0.1), (-0.06, -0.02, 1.0), (0.0, 0.0, 2.0)]]
    views, outlines = [], []
    from jigsawbot.vision.synthetic import piece_view

    for p, pose in zip(PUZZLE.pieces[:3], poses):
        v = piece_view(p, pose, cam, ARM)
        views.append(v)
        outlines.append(v.outline_px)
    # One more piece cut by the border.
    outlines.append(piece_view(PUZZLE.pieces[4], Pose2(0.3 + 0.155, 0.2, 0.0), cam, ARM).outline_px)
    image = render(outlines, shape_px, ImageConditions(noise_std=0.02, light_gradient=0.2), rng)
    blobs = find_blobs(image, downsample=4)
    whole = [b for b in blobs if not b.touches_border]
    assert len(whole) == 3 and len(blobs) == 4
    for v in views:
        nearest = min(whole, key=lambda b: np.hypot(*(np.array(b.centroid_px) - v.centroid_px)))
        # The raw centre of gravity from a 4x compressed image: within a pixel or two.
        assert np.hypot(*(np.array(nearest.centroid_px) - v.centroid_px)) < 2.0
        assert abs(nearest.area_px - Polygon(v.outline_px).area) / Polygon(v.outline_px).area < 0.08
    assert find_blobs(np.full((256, 256), 128, np.uint8)) == []


def test_a_centred_view_takes_the_piece_at_its_centre_of_two_whole_ones():
    """A view centred over one piece with a neighbour whole in a corner (irregular cuts
    lie closer): `centred=True` takes the middle one; without it, or with the two about
    as far from the centre, SHAPE refuses to choose."""
    import cv2

    from jigsawbot.errors import AmbiguousImage
    from jigsawbot.vision.shape import extract_shape

    img = np.full((256, 256), 200, np.uint8)
    cv2.rectangle(img, (98, 98), (158, 158), 40, -1)  # the piece the camera was centred on
    cv2.rectangle(img, (10, 10), (60, 60), 40, -1)  # a neighbour, whole, in a corner
    shape = extract_shape(img, centred=True)
    assert abs(shape.centroid_px[0] - 128) < 1.5 and abs(shape.centroid_px[1] - 128) < 1.5
    with pytest.raises(AmbiguousImage):
        extract_shape(img)
    both = np.full((256, 256), 200, np.uint8)
    cv2.rectangle(both, (40, 100), (95, 155), 40, -1)
    cv2.rectangle(both, (160, 100), (215, 155), 40, -1)
    with pytest.raises(AmbiguousImage):
        extract_shape(both, centred=True)
