"""Vision's answers in table coordinates (metres and radians, the robot's frame), which
the controller moves by:

* `SeenPiece`: a piece as the camera saw it (outline, four sides and their kinds, centre
  of gravity, handle), made from CORNER's features by `seen_on_table`; `square_features`: SHAPE
  and CORNER on a view resampled to square pixels (`jigsawbot.vision.pixels`).
* `MatePlan`: where the moving piece is, how it mates, where its handle must go, and the
  object frame of Fig. 4, with the paper's injected errors (eq. 25).
* `mate_plan`: the one builder of a `MatePlan`, used by both jobs: the two-piece job
  through `plan_on_table` (MATCH on two centred views), the whole-puzzle job through
  `plan_for_move` (a seen piece, the motion that mates it, the seam's side).

A side's centre is `jigsawbot.vision.corner.side_centre` (the paper's P of eq. 4-5).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np
import shapely

from jigsawbot.errors import AmbiguousImage, VisionError
from jigsawbot.frames import Pose2, rot2, wrap_angle
from jigsawbot.geometry import SideKind
from jigsawbot.geometry.handle import handle_point
from jigsawbot.paper import CameraModel, rotation_error
from jigsawbot.vision.corner import PieceFeatures, find_corners, side_centre
from jigsawbot.vision.match import PAPER_CLEARANCE_M, PlaneFrame, TableMatch, match_on_table
from jigsawbot.vision.pixels import to_camera_px, to_square_image
from jigsawbot.vision.shape import extract_shape, normalise


# --- a piece as seen -----------------------------------------------------------------


def square_features(image: np.ndarray, cam: CameraModel) -> PieceFeatures:
    """SHAPE and CORNER on a centred view resampled to square pixels (rows scaled by
    1 / XSCALE, `pixels.to_square_image`), so that every piece seen by the one camera
    shares one isotropic scale of `cam.projection` metres a pixel: what the global solver
    compares across pieces. The image is a top view (turned, not mirrored), so the shapes
    are the pieces' own."""
    square = to_square_image(image, cam.xscale)
    try:
        return find_corners(extract_shape(square, centred=True))
    except AmbiguousImage:
        # A handle's light top joined to a blank by a thread of background (on a piece
        # whose blank reaches near its handle) makes the blank seem to run into the
        # piece's middle, and CORNER's one-piece test refuses it. Close such threads
        # and take the handle's disc as piece, then look again; if it is still refused,
        # it is (as the test says) more than one piece.
        return find_corners(extract_shape(close_handle_threads(square), centred=True))


HANDLE_THREAD_PX = 2
"""`close_handle_threads`: the radius (pixels) of the closing that joins a handle's disc
to the piece across a thread of background: threads up to about 4 px (2 mm on the arm
camera) wide. A blank's mouth is wider (a tab's neck plus the clearance, over 2.7 mm)."""


def close_handle_threads(image: np.ndarray) -> np.ndarray:
    """`image` with the piece mask closed by a disc of `HANDLE_THREAD_PX` and its holes
    filled, the added pixels painted at the piece's level: a handle's top that touched
    the outline through a thread of background becomes part of the piece. Written here
    (an OpenCV closing and a flood fill) because SHAPE, shared with the photo sets, must
    keep what it sees."""
    f, _ = normalise(image)
    mask = (cv2.GaussianBlur(f, (0, 0), 1.0) > 0.5).astype(np.uint8)
    k = 2 * HANDLE_THREAD_PX + 1
    closed = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    # Holes: background not reachable from the image border.
    padded = np.pad((1 - closed).astype(np.uint8), 1, constant_values=1)
    cv2.floodFill(padded, None, (0, 0), 2)
    holes = padded[1:-1, 1:-1] == 1
    add = ((closed > 0) | holes) & (mask == 0)
    out = np.array(image, copy=True)
    level = np.median(out[mask > 0], axis=0)
    out[add] = level.astype(out.dtype)
    return out


@dataclass(frozen=True)
class SeenPiece:
    """A piece as the camera saw it, in table coordinates (m): its closed outline, its
    four sides (counter-clockwise, as CORNER numbered them) with their kinds, and its
    centre of gravity (where its handle stands)."""

    index: int
    outline_m: np.ndarray
    sides_m: tuple[np.ndarray, ...]
    kinds: tuple[SideKind, ...]
    centroid_m: np.ndarray
    polarity: str = "dark"
    """How the piece shows against the table ("dark" or "light"), as SHAPE saw it."""
    handle_at_m: np.ndarray | None = None
    """Where its handle stands, if not at the centre of gravity (`geometry.handle`)."""

    @property
    def handle_m(self) -> np.ndarray:
        """Where the gripper grasps it: its handle (G1)."""
        return self.centroid_m if self.handle_at_m is None else self.handle_at_m

    def moved(self, pose: Pose2) -> "SeenPiece":
        """The same piece moved rigidly by `pose`."""
        return SeenPiece(
            self.index, pose.apply(self.outline_m), tuple(pose.apply(s) for s in self.sides_m), self.kinds,
            pose.apply(self.centroid_m[None])[0], self.polarity,
            None if self.handle_at_m is None else pose.apply(self.handle_at_m[None])[0],
        )

    def side_centre(self, k: int) -> np.ndarray:
        """The arc-length centre of side k (`vision.corner.side_centre`)."""
        return side_centre(self.sides_m[k])

    def side_normal(self, k: int) -> np.ndarray:
        """Unit outward normal of side k's chord (right of travel, counter-clockwise)."""
        d = self.sides_m[k][-1] - self.sides_m[k][0]
        d = d / max(np.linalg.norm(d), 1e-12)
        return np.array([d[1], -d[0]])


def seen_on_table(index: int, features: PieceFeatures, camera_rows: int, arm_xy, cam: CameraModel,
                  handle_radius_m: float | None = None) -> SeenPiece:
    """`features` (CORNER on a view resampled to square pixels, `square_features`) mapped
    to table coordinates: back to the camera's pixels with the stretch the resample
    realised (`pixels.to_camera_px`), then eq. (2)-(3) with the arm at `arm_xy`, where the
    view of `camera_rows` rows was taken. With `handle_radius_m` (the drawing's), its
    handle where the cell's rule puts it on the outline seen (`geometry.handle`), when
    that is not the centre of gravity."""
    stretch = camera_rows / features.shape.image_shape[0]
    frame = PlaneFrame(cam, arm_xy)

    def table(points_px):
        return frame.to_plane(to_camera_px(points_px, stretch))

    outline = table(features.shape.contour_px)
    centroid = table(features.centroid_px)[0]
    handle = None
    if handle_radius_m is not None:
        at = handle_point(outline, handle_radius_m)
        # The rule's centre of gravity is the outline polygon's, the same point as
        # SHAPE's centroid up to the pixel mapping: keep SHAPE's where the rule keeps it.
        if float(np.linalg.norm(at - shapely.Polygon(outline).centroid.coords[0])) > 1e-9:
            handle = at
    return SeenPiece(
        index,
        outline,
        tuple(table(s.points_px) for s in features.sides),
        tuple(s.kind for s in features.sides),
        centroid,
        features.shape.polarity,
        handle,
    )


# --- the mate ------------------------------------------------------------------------


@dataclass(frozen=True)
class MatePlan:
    """Where the pieces are and how they mate, in table coordinates (m, rad).

    handle_xy: G1, the moving piece's centre of gravity, where its handle stands.
    moving_side_xy: P1, the centre of the moving piece's matching side (its convexity).
    stationary_side_xy: P2, the centre of the stationary piece's matching side.
    rotation_rad: theta of MATCH: turning the moving piece by this (counter-clockwise
        seen from above) about its handle makes its side mate with the stationary one.
    handle_target_xy: G3, where the handle must go for the pieces to mate (eq. 4-7).
    tab_depth_m: how far the convexity reaches beyond P1, away from G1.
    moving_area_m2: the moving piece's area (for eq. 1).
    moving_edge_distance_m: the paper's l of eq. (1), from G1 to the nearest outline point.
    frame_xy: the point Y_obj aims at from P1 before the move, when it is not G1: the
        centre of gravity of a piece whose handle had to stand off it (`geometry.handle`),
        so that the object frame stays across the seam as it is with the handle at the
        centre. G1 then lies off the Y_obj axis through P1 by `lateral_m` along X_obj,
        which a tilt about X_obj leaves as it is; a is G1's offset along Y_obj.
    """

    handle_xy: np.ndarray
    moving_side_xy: np.ndarray
    stationary_side_xy: np.ndarray
    rotation_rad: float
    handle_target_xy: np.ndarray
    tab_depth_m: float
    moving_area_m2: float
    moving_edge_distance_m: float
    frame_xy: np.ndarray | None = None

    @property
    def a_m(self) -> float:
        """The paper's a: distance from P1 to G1 (along Y_obj, with `frame_xy`)."""
        if self.frame_xy is None:
            return float(np.linalg.norm(self.handle_xy - self.moving_side_xy))
        b = self.beta_now_rad
        return float((self.handle_xy - self.moving_side_xy) @ np.array([-math.sin(b), math.cos(b)]))

    @property
    def lateral_m(self) -> float:
        """G1's offset off the Y_obj axis through P1, along X_obj (0 without `frame_xy`)."""
        if self.frame_xy is None:
            return 0.0
        b = self.beta_now_rad
        return float((self.handle_xy - self.moving_side_xy) @ np.array([math.cos(b), math.sin(b)]))

    @property
    def beta_now_rad(self) -> float:
        """The object frame's angle on the table before the move (Y_obj from P1 to G1, or
        to `frame_xy`; Y_obj = (-sin beta, cos beta))."""
        y = (self.handle_xy if self.frame_xy is None else self.frame_xy) - self.moving_side_xy
        return math.atan2(-y[0], y[1])

    @property
    def beta_rad(self) -> float:
        """The paper's beta after the rotation: the object frame at the mated pose."""
        return wrap_angle(self.beta_now_rad + self.rotation_rad)

    def y_obj(self) -> np.ndarray:
        b = self.beta_rad
        return np.array([-math.sin(b), math.cos(b)])

    def x_obj(self) -> np.ndarray:
        b = self.beta_rad
        return np.array([math.cos(b), math.sin(b)])

    def mated_side_xy(self) -> np.ndarray:
        """Where P1 lands when the handle is at G3 after the rotation."""
        return self.handle_target_xy - rot2(self.rotation_rad) @ (self.handle_xy - self.moving_side_xy)

    def with_errors(self, rotation_error_rad: float = 0.0, translation_error_xy=(0.0, 0.0)) -> "MatePlan":
        """The same solution with known errors added, as in the paper's experiment.

        The rotation error is eq. (25): theta' = theta + theta_err, with G3 recomputed
        as eq. (4)-(5) would from theta' (the piece turned about P1, P1 kept on P2). The
        translation error is added to G3.
        """
        theta_v = self.rotation_rad + rotation_error_rad
        assert math.isclose(rotation_error(theta_v, self.rotation_rad), rotation_error_rad, abs_tol=1e-12)
        p1_mated = self.mated_side_xy()
        g3 = p1_mated + rot2(theta_v) @ (self.handle_xy - self.moving_side_xy) + np.asarray(translation_error_xy, float)
        return dataclasses.replace(self, rotation_rad=theta_v, handle_target_xy=g3)

    def to_dict(self) -> dict:
        return {
            "handle_xy_m": self.handle_xy.tolist(),
            "moving_side_xy_m": self.moving_side_xy.tolist(),
            "stationary_side_xy_m": self.stationary_side_xy.tolist(),
            "rotation_deg": math.degrees(self.rotation_rad),
            "handle_target_xy_m": self.handle_target_xy.tolist(),
            "beta_deg": math.degrees(self.beta_rad),
            "a_mm": self.a_m * 1e3,
            "tab_depth_mm": self.tab_depth_m * 1e3,
            "moving_area_mm2": self.moving_area_m2 * 1e6,
            "moving_edge_distance_mm": self.moving_edge_distance_m * 1e3,
            **({} if self.frame_xy is None else {"frame_xy_m": self.frame_xy.tolist(), "lateral_mm": self.lateral_m * 1e3}),
        }


def mate_plan(
    *,
    outline_m: np.ndarray,
    side_m: np.ndarray,
    handle_xy,
    moving_side_xy,
    stationary_side_xy,
    rotation_rad: float,
    handle_target_xy,
    frame_xy=None,
) -> MatePlan:
    """The one builder of a `MatePlan`, from the moving piece as seen on the table: its
    outline, its seam's side (polyline) and that side's centre P1, its handle G1 (its
    centre of gravity), the stationary side's centre P2, and the mating motion (rotation
    theta and the handle's target G3); `frame_xy` (the centre of gravity) for a handle
    off it. The tab depth (how far the side reaches beyond P1, away from G1 along Y_obj)
    is at least 0; the area and the nearest outline point to G1 are eq. (1)'s."""
    g1 = np.asarray(handle_xy, float)
    p1 = np.asarray(moving_side_xy, float)
    aim = g1 if frame_xy is None else np.asarray(frame_xy, float)
    u = (aim - p1) / max(np.linalg.norm(aim - p1), 1e-12)
    tab_depth = float(np.max((p1 - np.asarray(side_m, float)) @ u))
    outline = shapely.Polygon(outline_m)
    return MatePlan(
        handle_xy=g1,
        moving_side_xy=p1,
        stationary_side_xy=np.asarray(stationary_side_xy, float),
        rotation_rad=float(rotation_rad),
        handle_target_xy=np.asarray(handle_target_xy, float),
        tab_depth_m=max(0.0, tab_depth),
        moving_area_m2=float(outline.area),
        moving_edge_distance_m=float(outline.exterior.distance(shapely.Point(*g1))),
        frame_xy=None if frame_xy is None else aim,
    )


FRAME_SKEW_MAX_RAD: float | None = math.radians(10.0)
"""The whole-puzzle job's object frame: Y_obj from P1 towards the centre of gravity (the
paper's P1 -> G1), unless that runs more than this off the seam chord's inward normal,
as on skewed irregular pieces (median 5.5 deg, 10 % over 13.8 deg on the 3 x 3s of seeds
0-9; the regular cut's at most 9.3 deg): then along that normal, so that the slides
towards the seam and the searches for the concavity's walls run across and along the
seam. None: always P1 -> centre of gravity."""


def plan_for_move(moving: SeenPiece, pose: Pose2, side: int, stationary_side_xy) -> MatePlan:
    """The `MatePlan` for moving `moving` by `pose` (where it lies -> where it goes), its
    seam along its side `side` against a stationary side centred at `stationary_side_xy`
    (for a free placement, any side and its own landing point)."""
    g1 = moving.handle_m
    p1 = moving.side_centre(side)
    aim = moving.centroid_m
    inward = -moving.side_normal(side)
    to_aim = aim - p1
    skew = math.atan2(float(inward[0] * to_aim[1] - inward[1] * to_aim[0]), float(inward @ to_aim))
    if FRAME_SKEW_MAX_RAD is not None and abs(skew) > FRAME_SKEW_MAX_RAD:
        aim = p1 + inward * float(np.linalg.norm(to_aim))
    return mate_plan(
        outline_m=moving.outline_m,
        side_m=moving.sides_m[side],
        handle_xy=g1,
        moving_side_xy=p1,
        stationary_side_xy=stationary_side_xy,
        rotation_rad=pose.theta,
        handle_target_xy=pose.apply(g1[None])[0],
        frame_xy=None if np.array_equal(aim, g1) else aim,
    )


def plan_on_table(
    image_a: np.ndarray,
    arm_a_xy,
    image_b: np.ndarray,
    arm_b_xy,
    cam: CameraModel,
    clearance_m: float = PAPER_CLEARANCE_M,
) -> tuple[MatePlan, TableMatch]:
    """MATCH on two centred views (`match_on_table`: stationary piece A, moving piece B,
    each with the arm's x, y when it was taken), then the `MatePlan` in table coordinates.
    The side centres are CORNER's (`SideFeature.centre_px`, taken along the curve in the
    camera's pixels) mapped by eq. (2)-(3). Raises `VisionError` if the best match does not
    pair a tab with a blank."""
    tm = match_on_table(image_a, arm_a_xy, image_b, arm_b_xy, cam, clearance_m=clearance_m)
    best = tm.result.best
    side_a = tm.a.sides[best.side_a]
    side_b = tm.b.sides[best.side_b]
    if {side_a.kind, side_b.kind} != {SideKind.TAB, SideKind.BLANK}:
        raise VisionError(
            f"the best match pairs the moving piece's {side_b.kind.value} with the stationary piece's "
            f"{side_a.kind.value}; a seam needs a tab and a blank"
        )
    frame_a = PlaneFrame(cam, arm_a_xy)
    frame_b = PlaneFrame(cam, arm_b_xy)
    plan = mate_plan(
        outline_m=frame_b.to_plane(tm.b.shape.contour_px),
        side_m=frame_b.to_plane(side_b.points_px),
        handle_xy=tm.g1_m,
        moving_side_xy=frame_b.to_plane(np.asarray(side_b.centre_px)[None])[0],
        stationary_side_xy=frame_a.to_plane(np.asarray(side_a.centre_px)[None])[0],
        rotation_rad=tm.theta_rad,
        handle_target_xy=tm.handle_target_m,
    )
    return plan, tm
