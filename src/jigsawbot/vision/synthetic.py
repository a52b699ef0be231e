"""Synthetic camera images of generated pieces, with ground truth, for tests and
evaluation (no simulator involved).

A piece placed on the table by `piece2world` (metres) is projected into the image with
the inverse of eq. (2)-(3) (`jigsawbot.paper.robot_to_image`) for a camera whose arm is
at (arm_x, arm_y): the image is the same 180-degree-turned top view as the cell's arm
camera (image right = world -x, image down = world +y), so numbers measured on these
images transfer to the cell. With `camera_for((256, 256), 0.5)` a frame is 256x256 at
0.5 mm/pixel, like the cell camera.

`render_puzzle` renders a whole generated puzzle (any cut style) as the colour scans or
phone photos a user brings to `jigsawbot solve`, with the truth of every piece
(`RenderedPuzzle`). The print is procedural (smooth colour fields with sharp dark and
light patches), not a stock picture: scikit-image's sample images are not a dependency.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import shapely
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


# --- puzzles rendered as photos and scans, with full truth -------------------------------
#
# A generated puzzle (any cut style) is laid out piece by piece, turned at random, on a
# plain background, and rendered in colour as a flatbed scan or a phone photo: printed or
# plain pieces with their lighter cardboard cut edge, shadows, uneven light, blur, noise,
# a slight perspective and JPEG. Every image comes with the truth of every piece in it
# (outline, corners, sides and their kinds, a label mask) and the puzzle with its layout.

BACKGROUNDS = ("black", "white", "grey", "felt", "wood")
SCENE_MODES = ("scan", "photo")

# Per mode: blur sigma (px), noise (fraction of full scale), lighting gradient, shadow
# darkening, shadow offset and softness (fractions of the piece size), cardboard edge
# (px), side wall seen past the top face (px).
_MODE_DEFAULTS = {
    "scan": dict(blur=0.6, noise=0.008, gradient=0.04, shadow=0.25, shadow_offset=0.01, shadow_soft=0.01, edge=1.2, wall=0.0),
    "photo": dict(blur=1.1, noise=0.02, gradient=0.25, shadow=0.45, shadow_offset=0.03, shadow_soft=0.03, edge=1.6, wall=0.8),
}


@dataclass(frozen=True)
class SceneConditions:
    """How a rendered puzzle looks.

    mode: "scan" (flatbed: even light, sharp, no perspective) or "photo" (phone: uneven
        light, softer, shadows, perspective up to `perspective_deg`).
    background: one of `BACKGROUNDS`.
    printed: pieces printed with a picture (procedural: smooth colour fields with dark and
        light patches running out to the cut edge), or plain.
    piece_px: the puzzle's nominal piece size (grid cell side) in pixels.
    per_image: pieces in one image (1, or several laid out in a grid, as on a scan).
    jpeg_quality: None for lossless PNG files, else the JPEG quality of each file.
    perspective_deg: largest camera tilt off the table's normal (photo mode).
    dark_print: share of the picture that is near-black.
    blur_px, noise, gradient, shadow, edge_px: None takes the mode's defaults.
    """

    mode: str = "scan"
    background: str = "black"
    printed: bool = True
    piece_px: float = 220.0
    per_image: int = 1
    jpeg_quality: int | None = None
    perspective_deg: float = 0.0
    dark_print: float = 0.25
    blur_px: float | None = None
    noise: float | None = None
    gradient: float | None = None
    shadow: float | None = None
    edge_px: float | None = None

    def __post_init__(self):
        if self.mode not in SCENE_MODES:
            raise ValueError(f"mode must be one of {SCENE_MODES}, got {self.mode!r}")
        if self.background not in BACKGROUNDS:
            raise ValueError(f"background must be one of {BACKGROUNDS}, got {self.background!r}")
        if not 40 <= self.piece_px <= 1000:
            raise ValueError(f"piece_px must be within 40..1000, got {self.piece_px}")
        if self.per_image < 1:
            raise ValueError(f"per_image must be >= 1, got {self.per_image}")
        if self.jpeg_quality is not None and not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be within 1..100, got {self.jpeg_quality}")

    def setting(self, name: str) -> float:
        own = {"blur": self.blur_px, "noise": self.noise, "gradient": self.gradient, "shadow": self.shadow, "edge": self.edge_px}.get(name)
        return float(_MODE_DEFAULTS[self.mode][name] if own is None else own)


@dataclass(frozen=True)
class PieceTruth:
    """One piece in a rendered image, pixels (u, v) of that image.

    outline_px: the cut outline (top face), screen-counter-clockwise; corners_px: its four
    corners, corner k starting side k (`Piece.corners` order); sides_px, side_kinds: the
    four sides and "flat" / "tab" / "blank"; size_px: sqrt of the outline's area;
    dark_edge: share of the outline along which the print is near-black.
    """

    piece_id: int
    outline_px: np.ndarray
    corners_px: np.ndarray
    sides_px: tuple[np.ndarray, ...]
    side_kinds: tuple[str, ...]
    size_px: float
    dark_edge: float


@dataclass(frozen=True)
class RenderedImage:
    """image: BGR uint8 as a reader of `data` gets it; data, suffix: the file's bytes and
    suffix (".jpg" or ".png"); labels: int32 mask, 0 background, piece id + 1 inside a
    piece (pixel centres inside its outline); pieces: their truth."""

    image: np.ndarray
    data: bytes
    suffix: str
    labels: np.ndarray
    pieces: tuple[PieceTruth, ...]


@dataclass(frozen=True)
class RenderedPuzzle:
    """A puzzle and its images. layout[r][c]: the piece id at row r (from the top of the
    picture) and column c of the solved puzzle, each piece upright there (its side 2 up)."""

    puzzle: Puzzle
    conditions: SceneConditions
    images: tuple[RenderedImage, ...]

    @property
    def layout(self) -> list[list[int]]:
        rows, cols = self.puzzle.config.rows, self.puzzle.config.cols
        return [[(rows - 1 - r) * cols + c for c in range(cols)] for r in range(rows)]

    def truth(self, piece_id: int) -> tuple[int, PieceTruth]:
        """(image index, truth) of a piece."""
        for k, im in enumerate(self.images):
            for t in im.pieces:
                if t.piece_id == piece_id:
                    return k, t
        raise KeyError(piece_id)


class _Print:
    """A procedural picture over the whole board: smooth colour fields from random
    Fourier modes, with sharp-edged near-black and near-white patches (thresholded
    fields) that run across the cuts as a printed picture does. Coordinates in piece
    sizes, so the picture's scale follows the pieces."""

    MODES = 8

    def __init__(self, rng: np.random.Generator, dark_fraction: float, plain: bool):
        from scipy.special import ndtri  # the normal quantile, without scipy.stats's import

        self.plain = plain
        self.base = rng.uniform(0.25, 0.85, 3)
        self.palette = rng.uniform(0.05, 0.95, (5, 3))
        freq = rng.uniform(0.15, 3.0, (4, self.MODES)) * np.where(rng.random((4, self.MODES)) < 0.5, 1, -1)
        ang = rng.uniform(0, np.pi, (4, self.MODES))
        self.k = 2 * np.pi * np.stack([np.abs(freq) * np.cos(ang), np.abs(freq) * np.sin(ang)], axis=-1)
        self.phase = rng.uniform(0, 2 * np.pi, (4, self.MODES))
        amp = 1.0 / np.abs(freq)
        self.amp = amp / np.sqrt((amp**2).sum(axis=1, keepdims=True) / 2.0)  # unit variance
        self.dark_thr = float(ndtri(1.0 - dark_fraction)) if dark_fraction > 0 else np.inf
        self.light_thr = float(ndtri(1.0 - 0.12))
        self.dark = rng.uniform(0.02, 0.08, 3)

    def fields(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The four smooth fields at board points (piece sizes): shape x.shape + (4,)."""
        arg = x[..., None, None] * self.k[..., 0] + y[..., None, None] * self.k[..., 1] + self.phase
        return (np.cos(arg) * self.amp).sum(axis=-1)

    def colour_of(self, f: np.ndarray) -> np.ndarray:
        """BGR in 0..1 from `fields` (which are smooth, so they may be interpolated; the
        patches' sharp edges come from the thresholds here)."""
        if self.plain:
            return np.clip(self.base * (1.0 + 0.03 * f[..., :1]), 0, 1)
        hue = (np.tanh(0.8 * f[..., 0]) + 1.0) / 2.0 * (len(self.palette) - 1)
        lo = np.clip(np.floor(hue).astype(int), 0, len(self.palette) - 2)
        w = (hue - lo)[..., None]
        col = self.palette[lo] * (1 - w) + self.palette[lo + 1] * w
        col = col * (0.8 + 0.2 * np.tanh(f[..., 1]))[..., None]
        dark = 0.5 + 0.5 * np.tanh((f[..., 2] - self.dark_thr) / 0.06)  # a logistic, 0.03 wide
        light = 0.5 + 0.5 * np.tanh((f[..., 3] - self.light_thr) / 0.06)
        col = col * (1 - light[..., None]) + 0.93 * light[..., None]
        col = col * (1 - dark[..., None]) + self.dark * dark[..., None]
        return np.clip(col, 0, 1)

    def luminance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        c = self.colour_of(self.fields(x, y))
        return 0.114 * c[..., 0] + 0.587 * c[..., 1] + 0.299 * c[..., 2]


def _smooth_noise(rng, shape, sigma: float) -> np.ndarray:
    """Unit-variance Gaussian noise smoothed over `sigma` pixels (broad ones drawn coarse
    and scaled up: a wide blur of a full frame is slow)."""
    step = max(1, int(sigma / 2))
    small = (shape[0] // step + 2, shape[1] // step + 2) if step > 1 else tuple(shape)
    n = cv2.GaussianBlur(rng.standard_normal(small).astype(np.float32), (0, 0), sigma / step)
    if step > 1:
        n = cv2.resize(n, (small[1] * step, small[0] * step), interpolation=cv2.INTER_LINEAR)[: shape[0], : shape[1]]
    return n / max(float(n.std()), 1e-6)


def _background(kind: str, shape: tuple[int, int], rng: np.random.Generator, piece_px: float) -> np.ndarray:
    """A plain background (BGR float32, 0..1): uniform cloth or paper, green felt with
    fibres, or wood with its grain."""
    rows, cols = shape
    if kind in ("black", "white", "grey"):
        level = {"black": 0.05, "white": 0.92, "grey": 0.5}[kind] + rng.uniform(-0.03, 0.03)
        tint = rng.uniform(-0.015, 0.015, 3)
        img = np.full((rows, cols, 3), level, np.float32) + tint.astype(np.float32)
        return img + 0.01 * _smooth_noise(rng, (rows, cols), 2.0)[..., None]
    if kind == "felt":
        base = np.array([0.18, 0.42, 0.12]) * rng.uniform(0.85, 1.15)
        fibres = 0.05 * _smooth_noise(rng, (rows, cols), 0.8) + 0.04 * _smooth_noise(rng, (rows, cols), 0.05 * piece_px)
        return (base[None, None, :] * (1.0 + fibres[..., None])).astype(np.float32)
    # Wood: rings along a random direction, bent by smooth noise, plus fine streaks.
    base = np.array([0.30, 0.50, 0.68]) * rng.uniform(0.8, 1.1)
    ang = rng.uniform(0, np.pi)
    vv, uu = np.mgrid[0:rows, 0:cols].astype(np.float32)
    across = -np.sin(ang) * uu + np.cos(ang) * vv
    period = rng.uniform(0.06, 0.12) * piece_px
    bend = 0.6 * period * _smooth_noise(rng, (rows, cols), 0.4 * piece_px)
    grain = 0.5 + 0.5 * np.sin(2 * np.pi * (across + bend) / period)
    streak = 0.03 * _smooth_noise(rng, (rows, cols), 1.0)
    shade = 0.85 + 0.2 * grain**3 + streak
    return (base[None, None, :] * shade[..., None]).astype(np.float32)


def _coverage(outline_px: np.ndarray, lo: np.ndarray, shape: tuple[int, int], k: int = 4) -> np.ndarray:
    """Anti-aliased area coverage (0..1, float32) of a polygon over the pixels of the
    window whose top-left pixel is `lo` (u, v) and whose size is `shape` (rows, cols)."""
    rows, cols = shape
    poly = Polygon(outline_px - lo)
    shrunk = poly.buffer(-0.5 / k, join_style="mitre")
    canvas = np.zeros((rows * k, cols * k), np.uint8)
    if not shrunk.is_empty:
        parts = getattr(shrunk, "geoms", [shrunk])
        scale = float(1 << _SHIFT_BITS)
        polys = [np.round((np.asarray(g.exterior.coords)[:-1] * k + (k - 1) / 2.0) * scale).astype(np.int32).reshape(-1, 1, 2) for g in parts]
        cv2.fillPoly(canvas, polys, 255, lineType=cv2.LINE_8, shift=_SHIFT_BITS)
    return cv2.resize(canvas.astype(np.float32) / 255.0, (cols, rows), interpolation=cv2.INTER_AREA)


def _tilt_homography(shape: tuple[int, int], tilt_deg: float, rng: np.random.Generator) -> np.ndarray:
    """The image-to-image homography K R K^-1 of a camera turned by `tilt_deg` about a
    random axis in the image plane (a phone held slightly off the table's normal)."""
    rows, cols = shape
    f = 1.2 * max(rows, cols)  # about a phone's 50-60 degree field of view
    kmat = np.array([[f, 0, cols / 2.0], [0, f, rows / 2.0], [0, 0, 1.0]])
    axis_ang = rng.uniform(0, 2 * np.pi)
    rvec = np.radians(tilt_deg) * np.array([np.cos(axis_ang), np.sin(axis_ang), 0.0])
    rmat, _ = cv2.Rodrigues(rvec)
    h = kmat @ rmat @ np.linalg.inv(kmat)
    return h / h[2, 2]


def _apply_h(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return cv2.perspectiveTransform(np.asarray(pts, np.float64).reshape(-1, 1, 2), h).reshape(-1, 2)


def _render_scene(
    placed: list[tuple[Piece, np.ndarray]],
    shape: tuple[int, int],
    cond: SceneConditions,
    art: _Print,
    size_m: float,
    rng: np.random.Generator,
) -> RenderedImage:
    """One image of pieces placed by 3x3 maps (puzzle frame metres -> image pixels)."""
    rows, cols = shape
    img = _background(cond.background, shape, rng, cond.piece_px)
    tilt = rng.uniform(0.0, cond.perspective_deg) if cond.mode == "photo" and cond.perspective_deg > 0 else 0.0
    hmat = _tilt_homography(shape, tilt, rng) if tilt > 0 else np.eye(3)
    light_dir = rng.uniform(0, 2 * np.pi)
    px_scale = cond.piece_px
    shadow_off = cond.setting("shadow_offset") * px_scale * np.array([np.cos(light_dir), np.sin(light_dir)])
    soft = max(0.5, cond.setting("shadow_soft") * px_scale)
    edge = cond.setting("edge")
    wall = cond.setting("wall") * np.array([np.cos(light_dir + 0.5), np.sin(light_dir + 0.5)])
    labels = np.zeros(shape, np.int32)
    truths = []
    outlines = []
    for piece, m in placed:
        full = hmat @ m
        ring = piece.solved_pose.apply(np.asarray(shapely.Polygon(piece.outline_points()).segmentize(size_m / 150).exterior.coords)[:-1])
        outline = _apply_h(full, ring)
        outlines.append((piece, full, outline))
    # Shadows first, all of them, on the background.
    shadow = np.zeros(shape, np.float32)
    for piece, full, outline in outlines:
        lo = np.floor(outline.min(axis=0) - 4 * soft + np.minimum(shadow_off, 0)).astype(int)
        hi = np.ceil(outline.max(axis=0) + 4 * soft + np.maximum(shadow_off, 0)).astype(int)
        lo, hi = np.maximum(lo, 0), np.minimum(hi, [cols, rows])
        cov = _coverage(outline + shadow_off, lo, (hi[1] - lo[1], hi[0] - lo[0]), k=2)
        cov = cv2.GaussianBlur(cov, (0, 0), soft)
        win = shadow[lo[1] : hi[1], lo[0] : hi[0]]
        np.maximum(win, cov, out=win)
    img *= (1.0 - cond.setting("shadow") * shadow)[..., None]
    cardboard = np.array([0.70, 0.80, 0.86], np.float32) * rng.uniform(0.9, 1.05)
    for piece, full, outline in outlines:
        lo = np.maximum(np.floor(outline.min(axis=0) - 3).astype(int), 0)
        hi = np.minimum(np.ceil(outline.max(axis=0) + 4).astype(int), [cols, rows])
        win_shape = (hi[1] - lo[1], hi[0] - lo[0])
        cov = _coverage(outline, lo, win_shape)
        if np.any(wall):
            side_wall = np.clip(_coverage(outline + wall, lo, win_shape) - cov, 0, 1)
        inner_poly = Polygon(outline).buffer(-edge, join_style="mitre", mitre_limit=4.0)
        inner = _coverage(np.asarray(inner_poly.exterior.coords)[:-1], lo, win_shape) if inner_poly.geom_type == "Polygon" and not inner_poly.is_empty else np.zeros_like(cov)
        inner = np.minimum(inner, cov)
        # The print, read at each pixel's point on the board.
        # The print's smooth fields at every other pixel, interpolated, then coloured.
        vv, uu = np.mgrid[lo[1] : hi[1] + 2 : 2, lo[0] : hi[0] + 2 : 2].astype(np.float64)
        board = _apply_h(np.linalg.inv(full), np.stack([uu.ravel(), vv.ravel()], axis=1)) / size_m
        coarse = art.fields(board[:, 0], board[:, 1]).reshape(uu.shape + (4,)).astype(np.float32)
        fine = cv2.warpAffine(coarse, np.array([[2.0, 0, 0], [0, 2.0, 0]]), (win_shape[1], win_shape[0]), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        colour = art.colour_of(fine).astype(np.float32)
        vv, uu = np.mgrid[lo[1] : hi[1], lo[0] : hi[0]].astype(np.float64)
        win = img[lo[1] : hi[1], lo[0] : hi[0]]
        if np.any(wall):
            win[:] = win * (1 - side_wall[..., None]) + 0.75 * cardboard * side_wall[..., None]
        rim = cov - inner
        win[:] = win * (1 - cov[..., None]) + colour * inner[..., None] + cardboard * rim[..., None]
        # Truth.
        inside = shapely.contains_xy(Polygon(outline), uu, vv)  # pixel centres
        labels[lo[1] : hi[1], lo[0] : hi[0]][inside] = piece.id + 1
        corners = _apply_h(full, piece.solved_pose.apply(piece.corners))
        sides = tuple(_apply_h(full, piece.solved_pose.apply(s.points)) for s in piece.sides)
        edge_pts = Polygon(ring).exterior
        samples = np.array([edge_pts.interpolate(f, normalized=True).coords[0] for f in np.linspace(0, 1, 200, endpoint=False)])
        centre = np.asarray(Polygon(ring).centroid.coords[0])
        inward = samples + 0.02 * size_m * (centre - samples) / np.linalg.norm(centre - samples, axis=1, keepdims=True)
        dark = float((art.luminance(inward[:, 0] / size_m, inward[:, 1] / size_m) < 0.15).mean())
        area = abs(float(Polygon(outline).area))
        truths.append(PieceTruth(piece.id, outline, corners, sides, tuple(s.kind.value for s in piece.sides), float(np.sqrt(area)), dark))
    # Light over the whole frame, then the camera: blur, noise, quantisation, JPEG.
    g = cond.setting("gradient")
    if g > 0:
        ang = rng.uniform(0, 2 * np.pi)
        vv, uu = np.mgrid[0:rows, 0:cols].astype(np.float32)
        un, vn = (uu - cols / 2) / (max(rows, cols) / 2), (vv - rows / 2) / (max(rows, cols) / 2)
        gain = 1.0 + g * 0.5 * (np.cos(ang) * un + np.sin(ang) * vn) - 0.5 * g * (un * un + vn * vn) / 2.0
        img *= gain[..., None]
    if cond.setting("blur") > 0:
        img = cv2.GaussianBlur(img, (0, 0), cond.setting("blur"))
    img = img + rng.normal(0.0, cond.setting("noise"), img.shape).astype(np.float32)
    out = np.clip(np.round(img * 255.0), 0, 255).astype(np.uint8)
    if cond.jpeg_quality is not None:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(cond.jpeg_quality)])
        data, suffix = buf.tobytes(), ".jpg"
        out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    else:
        ok, buf = cv2.imencode(".png", out)
        data, suffix = buf.tobytes(), ".png"
    return RenderedImage(out, data, suffix, labels, tuple(truths))


def _piece_map(piece: Piece, theta: float, centre_px: np.ndarray, px_per_m: float) -> np.ndarray:
    """3x3 map from the puzzle frame (metres) to image pixels: the piece's centre of
    gravity to `centre_px`, turned by `theta` (counter-clockwise on the table), the
    table seen from above (image v = -y)."""
    c, s = np.cos(theta), np.sin(theta)
    cx, cy = piece.solved_pose.x, piece.solved_pose.y
    a = px_per_m * np.array([[c, -s], [-s, -c]])  # rotate, then flip y for the image
    t = centre_px - a @ np.array([cx, cy])
    return np.array([[a[0, 0], a[0, 1], t[0]], [a[1, 0], a[1, 1], t[1]], [0, 0, 1.0]])


def render_puzzle(puzzle: Puzzle, cond: SceneConditions, seed: int) -> RenderedPuzzle:
    """Every piece of `puzzle` rendered as `cond` says, `cond.per_image` to an image (in
    piece order), each at a random turn; the same seed gives the same images."""
    rng = np.random.default_rng([seed, 2])
    size_m = puzzle.config.piece_size_m
    px_per_m = cond.piece_px / size_m
    art = _Print(rng, cond.dark_print, plain=not cond.printed)
    pieces = list(puzzle.pieces)
    images = []
    for k0 in range(0, len(pieces), cond.per_image):
        group = pieces[k0 : k0 + cond.per_image]
        thetas = rng.uniform(-np.pi, np.pi, len(group))
        # Each piece's turned outline decides its cell; cells on a near-square grid.
        extents = []
        for p, th in zip(group, thetas):
            pts = (p.outline_points() @ np.array([[np.cos(th), -np.sin(th)], [-np.sin(th), -np.cos(th)]]).T) * px_per_m
            extents.append((pts.min(axis=0), pts.max(axis=0)))
        cell = max(float(np.max(hi - lo)) for lo, hi in extents) + 0.35 * cond.piece_px
        ncols = min(len(group), int(np.ceil(np.sqrt(len(group) * 1.3))))
        nrows = int(np.ceil(len(group) / ncols))
        shape = (int(np.ceil(nrows * cell + 0.2 * cond.piece_px)), int(np.ceil(ncols * cell + 0.2 * cond.piece_px)))
        placed = []
        for j, (p, th) in enumerate(zip(group, thetas)):
            lo, hi = extents[j]
            slack = cell - (hi - lo) - 0.25 * cond.piece_px
            origin = 0.1 * cond.piece_px + np.array([j % ncols, j // ncols]) * cell + 0.125 * cond.piece_px
            centre = origin - lo + rng.uniform(0, 1, 2) * np.maximum(slack, 0)
            placed.append((p, _piece_map(p, th, centre, px_per_m)))
        images.append(_render_scene(placed, shape, cond, art, size_m, rng))
    return RenderedPuzzle(puzzle, cond, tuple(images))
