"""Synthetic camera images of generated pieces, with ground truth, for tests and
evaluation (no simulator involved).

A piece placed on the table by `piece2world` (metres) is projected into the image with
the inverse of eq. (2)-(3) (`jigsawbot.paper.robot_to_image`) for a camera whose arm is
at (arm_x, arm_y): the image is the same 180-degree-turned top view as the cell's arm
camera (image right = world -x, image down = world +y), so numbers measured on these
images transfer to the cell. With `camera_for((256, 256), 0.5)` a frame is 256x256 at
0.5 mm/pixel, like the cell camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from shapely.geometry import Polygon

from jigsawbot.frames import Pose2, wrap_angle
from jigsawbot.geometry import Piece, Puzzle, PuzzleConfig, generate_puzzle
from jigsawbot.paper import CameraModel, image_to_robot, robot_to_image
from jigsawbot.vision.shape import polygon_centroid

_SHIFT_BITS = 4  # cv2.fillPoly fixed-point vertices: 1/16 px on the supersampled canvas


@dataclass(frozen=True)
class ImageConditions:
    """How a synthetic frame looks. Gray levels are fractions of full scale (0..1).

    polarity: "dark" (dark piece on a light table, as in the cell) or "light" (light piece
        on dark cloth, as in many photos).
    noise_std: additive Gaussian noise, fraction of full scale.
    blur_sigma_px: Gaussian blur (optics, focus), pixels.
    light_gradient: relative illumination change from the image centre to its edge
        (a linear gradient in a random direction plus vignetting).
    supersample: anti-aliasing factor (the polygon is filled on a canvas this many times
        finer, then area-averaged down); None picks 8 for frames up to 512 px and fewer
        for larger ones, whose edges need less help.
    """

    polarity: str = "dark"
    noise_std: float = 0.0
    blur_sigma_px: float = 0.0
    light_gradient: float = 0.0
    supersample: int | None = None

    def levels(self) -> tuple[float, float]:
        """(piece, background) gray levels."""
        if self.polarity == "dark":
            return 0.22, 0.80
        if self.polarity == "light":
            return 0.78, 0.18
        raise ValueError(f"polarity must be 'dark' or 'light', got {self.polarity!r}")


@dataclass(frozen=True)
class SyntheticView:
    """Ground truth of one piece in a synthetic image (all pixel values (u, v)).

    outline_px: (n, 2) the outline polygon, screen-counter-clockwise.
    corners_px: (4, 2) the piece's corners in the order of `Piece.corners`.
    centroid_px: the piece's centre of gravity.
    sides_px: the four sides' polylines, in the order of `Piece.sides`.
    piece2world: where the piece lies on the table, metres and radians.
    """

    outline_px: np.ndarray
    corners_px: np.ndarray
    centroid_px: np.ndarray
    sides_px: tuple[np.ndarray, ...]
    piece2world: Pose2


def camera_for(shape: tuple[int, int], mm_per_px: float, xscale: float = 1.0, offset_m=(0.0, 0.0)) -> CameraModel:
    """A camera model for a (rows, cols) frame at `mm_per_px` millimetres per pixel along
    x, centred on the frame."""
    rows, cols = shape
    return CameraModel(
        projection=mm_per_px * 1e-3,
        xscale=xscale,
        x_offset=offset_m[0],
        y_offset=offset_m[1],
        center_x=cols / 2.0,
        center_y=rows / 2.0,
    )


def world_to_px(cam: CameraModel, arm_xy, points_m: np.ndarray) -> np.ndarray:
    """World (table) points (n, 2), metres, to (u, v) pixels with the arm at `arm_xy`."""
    u, v = robot_to_image(cam, points_m[:, 0], points_m[:, 1], arm_xy[0], arm_xy[1])
    return np.stack([u, v], axis=1)


def piece_view(piece: Piece, piece2world: Pose2, cam: CameraModel, arm_xy) -> SyntheticView:
    """Ground truth of `piece` at `piece2world` as seen by the camera with the arm at `arm_xy`."""
    outline = world_to_px(cam, arm_xy, piece2world.apply(piece.outline_points()))
    # The world is right-handed and the image a turned (unmirrored) top view, so a
    # counter-clockwise outline stays screen-counter-clockwise.
    return SyntheticView(
        outline_px=outline,
        corners_px=world_to_px(cam, arm_xy, piece2world.apply(piece.corners)),
        centroid_px=world_to_px(cam, arm_xy, piece2world.apply(np.zeros((1, 2))))[0],
        sides_px=tuple(world_to_px(cam, arm_xy, piece2world.apply(s.points)) for s in piece.sides),
        piece2world=piece2world,
    )


def render(
    outlines_px: list[np.ndarray],
    shape: tuple[int, int],
    conditions: ImageConditions,
    rng: np.random.Generator,
) -> np.ndarray:
    """Render filled polygons (u, v pixel outlines) into a uint8 (rows, cols) frame."""
    rows, cols = shape
    k = conditions.supersample
    if k is None:
        k = 8 if max(shape) <= 512 else (4 if max(shape) <= 1024 else 2)
    canvas = np.zeros((rows * k, cols * k), np.uint8)
    scale = float(1 << _SHIFT_BITS)
    polys = []
    for outline in outlines_px:
        # cv2.fillPoly also fills the fine pixels the edge passes through, which grows the
        # shape by half a fine pixel; shrink it by that much first so coverage is exact.
        shrunk = Polygon(outline).buffer(-0.5 / k, join_style="mitre")
        if shrunk.is_empty or shrunk.geom_type != "Polygon":
            continue
        # Pixel centre u maps to fine-pixel centre k*u + (k-1)/2.
        fine = (np.asarray(shrunk.exterior.coords)[:-1] * k + (k - 1) / 2.0) * scale
        polys.append(np.round(fine).astype(np.int32).reshape(-1, 1, 2))
    if polys:
        cv2.fillPoly(canvas, polys, 255, lineType=cv2.LINE_8, shift=_SHIFT_BITS)
    coverage = cv2.resize(canvas.astype(np.float32) / 255.0, (cols, rows), interpolation=cv2.INTER_AREA)
    piece_level, background_level = conditions.levels()
    img = background_level + (piece_level - background_level) * coverage.astype(np.float64)
    if conditions.blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), conditions.blur_sigma_px)
    if conditions.light_gradient > 0:
        angle = rng.uniform(0, 2 * np.pi)
        vv, uu = np.mgrid[0:rows, 0:cols]
        un, vn = (uu - cols / 2) / (cols / 2), (vv - rows / 2) / (rows / 2)
        g = conditions.light_gradient
        gain = 1.0 + g * (np.cos(angle) * un + np.sin(angle) * vn) - 0.5 * g * (un * un + vn * vn) / 2.0
        img = img * gain
    if conditions.noise_std > 0:
        img = img + rng.normal(0.0, conditions.noise_std, img.shape)
    return np.clip(np.round(img * 255.0), 0, 255).astype(np.uint8)


def render_piece(
    piece: Piece,
    piece2world: Pose2,
    cam: CameraModel,
    arm_xy,
    shape: tuple[int, int],
    conditions: ImageConditions,
    rng: np.random.Generator,
    others: list[tuple[Piece, Pose2]] = (),
) -> tuple[np.ndarray, SyntheticView]:
    """One frame of `piece` (plus any `others`) and the piece's ground truth."""
    view = piece_view(piece, piece2world, cam, arm_xy)
    outlines = [view.outline_px] + [piece_view(p, pose, cam, arm_xy).outline_px for p, pose in others]
    return render(outlines, shape, conditions, rng), view


def random_pose_under_camera(
    rng: np.random.Generator, cam: CameraModel, arm_xy, max_shift_m: float = 0.002
) -> Pose2:
    """A random pose for a piece whose centroid lies within `max_shift_m` of the point the
    camera centre sees (the arm has centred the camera over the piece), any rotation."""
    cx, cy = cam.center_x, cam.center_y
    x0, y0 = image_to_robot(cam, cx, cy, arm_xy[0], arm_xy[1])
    dx, dy = rng.uniform(-max_shift_m, max_shift_m, 2)
    return Pose2(float(x0 + dx), float(y0 + dy), float(rng.uniform(-np.pi, np.pi)))


def centroid_px_of(outline_px: np.ndarray) -> np.ndarray:
    """Area centroid of a pixel outline (for checks)."""
    return polygon_centroid(outline_px)


@dataclass(frozen=True)
class PairScene:
    """Two neighbouring pieces of a generated puzzle at random poses, each imaged with the
    camera centred over it, and the truth of their mate.

    a_id/side_a, b_id/side_b: the mating sides (A stationary, B moving).
    arm_a, arm_b: arm (x, y) for each image, metres. b_mated: B's world pose once mated
    to A where A lies; theta_true_rad: the rotation B needs (counter-clockwise);
    target_true_m: where B's centre of gravity goes, metres.
    """

    puzzle: Puzzle
    a_id: int
    side_a: int
    b_id: int
    side_b: int
    image_a: np.ndarray
    image_b: np.ndarray
    view_a: SyntheticView
    view_b: SyntheticView
    arm_a: tuple[float, float]
    arm_b: tuple[float, float]
    b_mated: Pose2
    theta_true_rad: float
    target_true_m: np.ndarray


def random_pair_scene(
    rng: np.random.Generator,
    cam: CameraModel,
    shape: tuple[int, int],
    conditions: ImageConditions,
    arm_a=(0.30, 0.20),
    arm_b=(0.42, 0.25),
) -> PairScene:
    """A random neighbour pair from a random 2..4 x 2..4 puzzle (interior pieces have up
    to four tab/blank sides, so MATCH really chooses among pairs), rendered by `render_piece`."""
    rows, cols = int(rng.integers(2, 5)), int(rng.integers(2, 5))
    puzzle = generate_puzzle(PuzzleConfig(rows=rows, cols=cols, seed=int(rng.integers(1 << 31))))
    pairs = puzzle.neighbours()
    a_id, side_a, b_id, side_b = pairs[int(rng.integers(len(pairs)))]
    if rng.random() < 0.5:
        a_id, side_a, b_id, side_b = b_id, side_b, a_id, side_a
    pose_a = random_pose_under_camera(rng, cam, arm_a)
    pose_b = random_pose_under_camera(rng, cam, arm_b)
    image_a, view_a = render_piece(puzzle.pieces[a_id], pose_a, cam, arm_a, shape, conditions, rng)
    image_b, view_b = render_piece(puzzle.pieces[b_id], pose_b, cam, arm_b, shape, conditions, rng)
    b_mated = pose_a.compose(puzzle.relative_pose(b_id, a_id))
    return PairScene(
        puzzle, a_id, side_a, b_id, side_b, image_a, image_b, view_a, view_b, tuple(arm_a), tuple(arm_b),
        b_mated, wrap_angle(b_mated.theta - pose_b.theta), np.array([b_mated.x, b_mated.y]),
    )


def true_side_index(view: SyntheticView, start_px: np.ndarray) -> int:
    """The piece's own side index of a detected side, by its start corner (the true
    corner nearest to it; side k starts at corner k)."""
    return int(np.argmin(np.linalg.norm(view.corners_px - np.asarray(start_px), axis=1)))
