"""MATCH (Section 3.3): which sides of two pieces mate, and the rigid motion that mates
them; plus the handle targets of eq. (4)-(7).

Piece A is stationary, piece B moves. For side i of A and side j of B, B's side is
reversed (mated sides run in opposite directions) and fitted onto A's side by a rigid
motion: Kabsch on arc-length correspondences for the start, then point-to-line ICP.
The score is the symmetric RMS distance (lower is better, as in the paper) between the
fitted side and A's side. Only a tab can mate with a blank; every other pair scores inf.

Frames. Matching runs in a right-handed planar frame chosen by a `PlaneFrame`:

* `PlaneFrame()` (pixel mode): the point (u, v) becomes (u, -v), unit pixels. Two images
  are treated as one plane; square pixels are assumed.
* `PlaneFrame(cam, arm_xy)` (table mode): eq. (2)-(3) (`paper.image_to_robot`) with the
  arm at arm_xy, unit metres, table (robot) coordinates. XSCALE is undone, so the fit is
  truly rigid, and the two pieces may be seen from different arm positions.

Sign of theta: counter-clockwise positive in the plane frame. The arm camera's image is
a turned, unmirrored top view, so this is counter-clockwise on the screen and on the
table alike, the convention of eq. (4)-(5).

Clearance. Mated outlines of a real (and generated) puzzle are a fit clearance apart
(the paper: 0.03 in = 0.76 mm). Fitting the two outlines onto each other would pull B
into A by about that much. So each side is first moved outwards by half the clearance
along its normals, which reconstructs the cut line both pieces were made from.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from jigsawbot.errors import VisionError
from jigsawbot.frames import Pose2
from jigsawbot.paper import FIT_TOLERANCE_M, CameraModel, image_to_robot, robot_to_image, rotated_cog_target
from jigsawbot.vision.corner import PieceFeatures, find_corners
from jigsawbot.vision.pixels import to_camera_px, to_square_px
from jigsawbot.vision.shape import PieceShape, extract_shape

PAPER_CLEARANCE_M = FIT_TOLERANCE_M
"""MATCH's default clearance: the paper's fit tolerance (`jigsawbot.paper.FIT_TOLERANCE_M`)."""

_FIT_SAMPLES = 120  # points on the moving side
_TARGET_SAMPLES = 1200  # points on the stationary side (nearest-point spacing ~ L/1200)


@dataclass(frozen=True)
class PlaneFrame:
    """A map from an image's (u, v) pixels to the right-handed plane MATCH works in.

    cam: None for pixel mode ((u, v) -> (u, -v), pixels); a `CameraModel` for table mode
        (eq. 2-3, metres, robot coordinates) with the arm at `arm_xy` (metres) when the
        image was taken.
    """

    cam: CameraModel | None = None
    arm_xy: tuple[float, float] = (0.0, 0.0)

    @property
    def unit(self) -> str:
        return "px" if self.cam is None else "m"

    def to_plane(self, points_px: np.ndarray) -> np.ndarray:
        p = np.asarray(points_px, float).reshape(-1, 2)
        if self.cam is None:
            return p * np.array([1.0, -1.0])
        x, y = image_to_robot(self.cam, p[:, 0], p[:, 1], self.arm_xy[0], self.arm_xy[1])
        return np.stack([x, y], axis=1)

    def to_image(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, float).reshape(-1, 2)
        if self.cam is None:
            return p * np.array([1.0, -1.0])
        u, v = robot_to_image(self.cam, p[:, 0], p[:, 1], self.arm_xy[0], self.arm_xy[1])
        return np.stack([u, v], axis=1)


@dataclass(frozen=True)
class SideMatch:
    """The fitted mate of side `side_b` of B onto side `side_a` of A.

    score: RMS distance of the fitted side to A's side, in the plane's unit.
    b2mated: rigid motion of the plane (B's points where B lies now -> where they go when
        mated), plane units and radians.
    theta_rad: b2mated's rotation, counter-clockwise positive.
    """

    side_a: int
    side_b: int
    score: float
    b2mated: Pose2

    @property
    def theta_rad(self) -> float:
        return self.b2mated.theta


@dataclass(frozen=True)
class MatchResult:
    """MATCH output for pieces A (stationary) and B (moving).

    scores: (4, 4) array, rows sides of A, columns sides of B, plane units, inf where the
        kinds cannot mate. best: the lowest-scoring pair. pairs: every fitted pair.
    g1: B's centre of gravity now, plane coordinates. handle_target: where it goes
        (the moving piece's handle is at its centre of gravity), plane coordinates.
    """

    scores: np.ndarray
    best: SideMatch
    pairs: dict[tuple[int, int], SideMatch]
    unit: str
    frame_a: PlaneFrame
    frame_b: PlaneFrame
    g1: np.ndarray
    handle_target: np.ndarray = field(repr=False)

    @property
    def theta_rad(self) -> float:
        return self.best.theta_rad

    @property
    def translation(self) -> np.ndarray:
        """Displacement of B's centre of gravity, G3 - G1, plane units."""
        return self.handle_target - self.g1


def _resample_open(points: np.ndarray, n: int) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def _outward_normals_open(points: np.ndarray) -> np.ndarray:
    """Outward unit normals of a counter-clockwise piece's side (right of travel)."""
    smooth = ndimage.gaussian_filter1d(points, 2.0, axis=0, mode="nearest")
    tangent = np.gradient(smooth, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-15)
    return np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)


def cut_line(points: np.ndarray, clearance: float) -> np.ndarray:
    """A side (plane frame, counter-clockwise around its piece) moved outwards by half the
    clearance: the cut line it was made from (inwards for a negative clearance: outlines
    traced a little outside the edge). Resampled uniformly by arc length."""
    dense = _resample_open(points, _TARGET_SAMPLES)
    if clearance == 0:
        return dense
    return dense + 0.5 * clearance * _outward_normals_open(dense)


def fit_reversed_side(side_a: np.ndarray, side_b: np.ndarray, iterations: int = 12, trim: float = 0.0) -> tuple[Pose2, float]:
    """Fit B's side, reversed, onto A's side (both plane-frame polylines, each running
    counter-clockwise around its own piece). Returns (b2mated, RMS distance): one pair
    of `fit_reversed_sides`."""
    return fit_reversed_sides([(side_a, side_b)], iterations=iterations, trim=trim)


def fit_reversed_sides(pairs, iterations: int = 12, start: Pose2 | None = None, trim: float = 0.0) -> tuple[Pose2, float]:
    """Fit B's sides, each reversed, onto A's sides all at once, for a piece that mates
    with several neighbours (an L-shaped pocket): `pairs` is a list of (side of a
    stationary piece, side of B), plane-frame polylines running counter-clockwise around
    their own pieces. Returns (b2mated, RMS distance over all pairs).

    Kabsch on equal arc-length samples starts the fit (or `start`); point-to-line ICP
    (Gauss-Newton on the normal distances to A's densely sampled sides) refines it, so
    the result does not hinge on the corner end points. `trim` > 0: trimmed ICP, the
    worst `trim` of the point pairs sit out each step and the RMS (the solver's costs
    for real pieces, whose dinged corners and fibres would dominate it; the cell's
    MATCH uses 0). Hand-written because neither
    OpenCV nor scipy has a rigid point-to-curve ICP (cv2.estimateAffinePartial2D fits a
    scale too and needs known correspondences).
    """
    targets = [_resample_open(a, _TARGET_SAMPLES) for a, _ in pairs]
    movings = [_resample_open(b[::-1], _FIT_SAMPLES) for _, b in pairs]
    if start is None:
        start = Pose2.fit(np.concatenate(movings), np.concatenate([_resample_open(a, _FIT_SAMPLES) for a, _ in pairs]))
    pose = start
    normals, trees = [], []
    for target in targets:
        tangent = np.gradient(target, axis=0)
        tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-15)
        normals.append(np.stack([-tangent[:, 1], tangent[:, 0]], axis=1))
        trees.append(cKDTree(target))
    size = max(np.ptp(t, axis=0).max() for t in targets)
    for _ in range(iterations):
        mk, q, nk = [], [], []
        for moving, target, normal, tree in zip(movings, targets, normals, trees):
            m = pose.apply(moving)
            _, idx = tree.query(m)
            keep = (idx > 0) & (idx < len(target) - 1)  # points past A's ends have no partner
            mk.append(m[keep])
            q.append(target[idx[keep]])
            nk.append(normal[idx[keep]])
        mk, q, nk = np.concatenate(mk), np.concatenate(q), np.concatenate(nk)
        if len(mk) < 10:
            break
        r = ((mk - q) * nk).sum(axis=1)
        if trim > 0:  # trimmed ICP: the worst `trim` of the pairs sit out this step
            inl = np.abs(r) <= np.quantile(np.abs(r), 1.0 - trim)
            mk, q, nk, r = mk[inl], q[inl], nk[inl], r[inl]
        c = mk.mean(axis=0)
        perp = np.stack([-(mk[:, 1] - c[1]), mk[:, 0] - c[0]], axis=1)
        jac = np.stack([nk[:, 0], nk[:, 1], (perp * nk).sum(axis=1)], axis=1)
        delta, *_ = np.linalg.lstsq(jac, -r, rcond=None)
        # Small rotation dtheta about c, then the translation.
        step = Pose2(0.0, 0.0, float(delta[2]))
        about_c = Pose2(*(c - step.apply(c[None])[0] + delta[:2]), float(delta[2]))
        pose = about_c.compose(pose)
        if np.hypot(delta[0], delta[1]) < 1e-6 * size and abs(delta[2]) < 1e-7:
            break
    # Symmetric RMS: B's fitted points to A's side and A's points to B's fitted side, so a
    # gap at either end (one side longer than the other) counts, not only an overhang.
    squares = []
    for (a, b), moving, tree in zip(pairs, movings, trees):
        moved_dense = pose.apply(_resample_open(b[::-1], _TARGET_SAMPLES))
        d_ba, _ = tree.query(pose.apply(moving))
        d_ab, _ = cKDTree(moved_dense).query(_resample_open(a, _FIT_SAMPLES))
        if trim > 0:
            d_ba = np.sort(d_ba)[: max(1, int(round((1.0 - trim) * len(d_ba))))]
            d_ab = np.sort(d_ab)[: max(1, int(round((1.0 - trim) * len(d_ab))))]
        squares.append(0.5 * (np.mean(d_ba * d_ba) + np.mean(d_ab * d_ab)))
    return pose, float(np.sqrt(np.mean(squares)))


def match_features(
    a: PieceFeatures,
    b: PieceFeatures,
    frame_a: PlaneFrame = PlaneFrame(),
    frame_b: PlaneFrame | None = None,
    clearance: float = 0.0,
) -> MatchResult:
    """MATCH: all 16 side pairs of A (stationary) and B (moving).

    frame_a, frame_b: how each image maps into the common plane (frame_b defaults to
    frame_a). clearance: the fit clearance between mated outlines, in the plane's unit
    (pixels in pixel mode, metres in table mode; `PAPER_CLEARANCE_M` for the paper's
    pieces). Raises `VisionError` if no pair of sides can mate (no tab/blank pair).
    """
    frame_b = frame_a if frame_b is None else frame_b
    if frame_a.unit != frame_b.unit:
        raise VisionError("both pieces must be matched in the same kind of plane frame (pixels or table)")
    cuts_a = [cut_line(frame_a.to_plane(s.points_px), clearance) for s in a.sides]
    cuts_b = [cut_line(frame_b.to_plane(s.points_px), clearance) for s in b.sides]
    scores = np.full((4, 4), np.inf)
    pairs: dict[tuple[int, int], SideMatch] = {}
    for i, sa in enumerate(a.sides):
        for j, sb in enumerate(b.sides):
            if not sa.kind.mates_with(sb.kind):
                continue
            pose, rms = fit_reversed_side(cuts_a[i], cuts_b[j])
            scores[i, j] = rms
            pairs[(i, j)] = SideMatch(i, j, rms, pose)
    if not pairs:
        kinds_a = [s.kind.value for s in a.sides]
        kinds_b = [s.kind.value for s in b.sides]
        raise VisionError(f"no side of A can mate with a side of B (A: {kinds_a}, B: {kinds_b}); a tab needs a blank")
    best = min(pairs.values(), key=lambda m: m.score)
    g1 = frame_b.to_plane(b.centroid_px)[0]
    return MatchResult(
        scores=scores,
        best=best,
        pairs=pairs,
        unit=frame_a.unit,
        frame_a=frame_a,
        frame_b=frame_b,
        g1=g1,
        handle_target=best.b2mated.apply(g1[None])[0],
    )


SCALE_WARNING_RATIO = 2.0
"""Mated pieces of one puzzle are about the same size; two images whose pieces differ by
more than this factor in linear size were probably taken at different scales."""


def scale_mismatch(a: PieceShape, b: PieceShape) -> str | None:
    """A warning if the two pieces' linear sizes (square roots of their areas) differ by
    more than `SCALE_WARNING_RATIO`, else None: MATCH never rescales, so such a pair
    cannot fit."""
    ratio = float(np.sqrt(max(a.area_px, b.area_px) / max(min(a.area_px, b.area_px), 1e-12)))
    if ratio <= SCALE_WARNING_RATIO:
        return None
    return (
        f"the two pieces differ {ratio:.1f}x in size (areas {a.area_px:.0f} and {b.area_px:.0f} px^2): "
        "the images seem to have different scales, and MATCH does not rescale"
    )


def match_images(image_a, image_b, clearance_px: float = 0.0) -> tuple[PieceFeatures, PieceFeatures, MatchResult]:
    """SHAPE + CORNER + MATCH on two images (each with one piece), pixel mode: both
    images are taken as the same plane. clearance_px: fit clearance in pixels."""
    a = find_corners(extract_shape(image_a))
    b = find_corners(extract_shape(image_b))
    return a, b, match_features(a, b, PlaneFrame(), clearance=clearance_px)


@dataclass(frozen=True)
class TableMatch:
    """MATCH in table coordinates for two pieces imaged from two arm positions.

    theta_rad: rotation of B, counter-clockwise on the table.
    g1_m: B's centre of gravity now; handle_target_m: where it must go (robot x, y, m).
    b2mated: the whole rigid motion of the table plane, metres and radians.
    """

    a: PieceFeatures
    b: PieceFeatures
    result: MatchResult
    theta_rad: float
    g1_m: np.ndarray
    handle_target_m: np.ndarray
    b2mated: Pose2


def match_on_table(
    image_a,
    arm_a_xy,
    image_b,
    arm_b_xy,
    cam: CameraModel,
    clearance_m: float = PAPER_CLEARANCE_M,
) -> TableMatch:
    """SHAPE + CORNER + MATCH for stationary piece A and moving piece B, each imaged with
    the camera centred over it; arm_a_xy, arm_b_xy: the arm's (x, y) when each image was
    taken, metres. Curves go to robot coordinates by eq. (2)-(3) with `cam`, so the match,
    theta and the handle target (B's centre of gravity after the move) are table
    quantities in metres and radians.

    `cam` must describe the plane of the pieces' *top faces* (what the camera sees), not
    the table: with the cell's camera 0.25 m up and 4 mm pieces the projection differs by
    1.6 %, which scales each outline about its camera centre and pushes the mated target
    about 0.6 mm off. `calibrate` on a piece centroid (or on a target at piece height)
    measures exactly that plane."""
    a = find_corners(extract_shape(image_a))
    b = find_corners(extract_shape(image_b))
    fa = PlaneFrame(cam, (float(arm_a_xy[0]), float(arm_a_xy[1])))
    fb = PlaneFrame(cam, (float(arm_b_xy[0]), float(arm_b_xy[1])))
    res = match_features(a, b, fa, fb, clearance=clearance_m)
    return TableMatch(a, b, res, res.theta_rad, res.g1, res.handle_target, res.best.b2mated)


@dataclass(frozen=True)
class PaperTargets:
    """Eq. (4)-(7) for the moving piece's handle (its centre of gravity).

    g3_px: eq. (4)-(5), where B's centre of gravity lands, image pixels (u, v) of the
        image the match is expressed in. target_m: eq. (6)-(7), that point in robot
        coordinates with the arm at arm_xy, metres.
    """

    g3_px: np.ndarray
    target_m: np.ndarray


def paper_targets(b: PieceFeatures, result: MatchResult, cam: CameraModel, arm_xy) -> PaperTargets:
    """Eq. (4)-(5) then eq. (6)-(7), for a match whose two pieces share one image frame
    taken with the arm at `arm_xy` (the paper's setting; B's features are in that image).

    `paper.rotated_cog_target` is called with G1 = B's centre of gravity, P1 = the centre
    of B's matching side, theta from MATCH, and P2 = where the fit puts P1 (not A's own
    side centre: mated sides are a clearance apart and a tab's centre is not a blank's,
    so A's measured P2 would place B off by up to a millimetre). It is called in
    isotropic pixels with xscale = 1: as printed, eq. (4) divides x terms by XSCALE while
    eq. (3) applies XSCALE to y, and the two cannot both hold, so the distortion is
    undone first (square pixels, `jigsawbot.vision.pixels.to_square_px` with the stretch
    XSCALE) and eq. (4)-(5) is then an exact rigid rotation.
    Eq. (6)-(7) is `paper.image_to_robot` at the arm position.
    """
    if result.unit == "m":
        frame = result.frame_b
        to_px = frame.to_image
        to_plane = frame.to_plane
    else:
        frame = PlaneFrame()
        to_px, to_plane = frame.to_image, frame.to_plane
    p1_px = b.sides[result.best.side_b].centre_px
    p2_px = to_px(result.best.b2mated.apply(to_plane(p1_px)))[0]
    if result.unit == "px":
        iso = lambda p: np.asarray(p, float).reshape(-1, 2)  # noqa: E731  pixel mode: pixels are square
        back = iso
    else:
        iso = lambda p: to_square_px(p, cam.xscale)  # noqa: E731
        back = lambda p: to_camera_px(p, cam.xscale)  # noqa: E731
    g1, p1, p2 = iso(b.centroid_px)[0], iso(p1_px)[0], iso(p2_px)[0]
    g3 = rotated_cog_target(tuple(g1), tuple(p1), tuple(p2), result.theta_rad, xscale=1.0, leftx=0.0)
    g3_px = back(np.array(g3))[0]
    x, y = image_to_robot(cam, g3_px[0], g3_px[1], arm_xy[0], arm_xy[1])
    return PaperTargets(g3_px=g3_px, target_m=np.array([float(x), float(y)]))
