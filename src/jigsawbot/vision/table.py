"""Vision's answers in table coordinates (metres and radians, the robot's frame), which
the controller moves by:

* `SeenPiece`: a piece as the camera saw it (outline, four sides and their kinds, centre
  of gravity), made from CORNER's features by `seen_on_table`; `square_features`: SHAPE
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

import numpy as np
import shapely

from jigsawbot.errors import VisionError
from jigsawbot.frames import Pose2, rot2, wrap_angle
from jigsawbot.geometry import SideKind
from jigsawbot.paper import CameraModel, rotation_error
from jigsawbot.vision.corner import PieceFeatures, find_corners, side_centre
from jigsawbot.vision.match import PAPER_CLEARANCE_M, PlaneFrame, TableMatch, match_on_table
from jigsawbot.vision.pixels import to_camera_px, to_square_image
from jigsawbot.vision.shape import extract_shape


# --- a piece as seen -----------------------------------------------------------------


def square_features(image: np.ndarray, cam: CameraModel) -> PieceFeatures:
    """SHAPE and CORNER on a centred view resampled to square pixels (rows scaled by
    1 / XSCALE, `pixels.to_square_image`), so that every piece seen by the one camera
    shares one isotropic scale of `cam.projection` metres a pixel: what the global solver
    compares across pieces. The image is a top view (turned, not mirrored), so the shapes
    are the pieces' own."""
    return find_corners(extract_shape(to_square_image(image, cam.xscale), centred=True))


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

    def moved(self, pose: Pose2) -> "SeenPiece":
        """The same piece moved rigidly by `pose`."""
        return SeenPiece(
            self.index, pose.apply(self.outline_m), tuple(pose.apply(s) for s in self.sides_m), self.kinds,
            pose.apply(self.centroid_m[None])[0], self.polarity,
        )

    def side_centre(self, k: int) -> np.ndarray:
        """The arc-length centre of side k (`vision.corner.side_centre`)."""
        return side_centre(self.sides_m[k])

    def side_normal(self, k: int) -> np.ndarray:
        """Unit outward normal of side k's chord (right of travel, counter-clockwise)."""
        d = self.sides_m[k][-1] - self.sides_m[k][0]
        d = d / max(np.linalg.norm(d), 1e-12)
        return np.array([d[1], -d[0]])


def seen_on_table(index: int, features: PieceFeatures, camera_rows: int, arm_xy, cam: CameraModel) -> SeenPiece:
    """`features` (CORNER on a view resampled to square pixels, `square_features`) mapped
    to table coordinates: back to the camera's pixels with the stretch the resample
    realised (`pixels.to_camera_px`), then eq. (2)-(3) with the arm at `arm_xy`, where the
    view of `camera_rows` rows was taken."""
    stretch = camera_rows / features.shape.image_shape[0]
    frame = PlaneFrame(cam, arm_xy)

    def table(points_px):
        return frame.to_plane(to_camera_px(points_px, stretch))

    return SeenPiece(
        index,
        table(features.shape.contour_px),
        tuple(table(s.points_px) for s in features.sides),
        tuple(s.kind for s in features.sides),
        table(features.centroid_px)[0],
        features.shape.polarity,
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
    """

    handle_xy: np.ndarray
    moving_side_xy: np.ndarray
    stationary_side_xy: np.ndarray
    rotation_rad: float
    handle_target_xy: np.ndarray
    tab_depth_m: float
    moving_area_m2: float
    moving_edge_distance_m: float

    @property
    def a_m(self) -> float:
        """The paper's a: distance from P1 to G1."""
        return float(np.linalg.norm(self.handle_xy - self.moving_side_xy))

    @property
    def beta_now_rad(self) -> float:
        """The object frame's angle on the table before the move (Y_obj from P1 to G1,
        Y_obj = (-sin beta, cos beta))."""
        y = self.handle_xy - self.moving_side_xy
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
) -> MatePlan:
    """The one builder of a `MatePlan`, from the moving piece as seen on the table: its
    outline, its seam's side (polyline) and that side's centre P1, its handle G1 (its
    centre of gravity), the stationary side's centre P2, and the mating motion (rotation
    theta and the handle's target G3). The tab depth (how far the side reaches beyond P1,
    away from G1) is at least 0; the area and the nearest outline point to G1 are eq. (1)'s."""
    g1 = np.asarray(handle_xy, float)
    p1 = np.asarray(moving_side_xy, float)
    u = (g1 - p1) / max(np.linalg.norm(g1 - p1), 1e-12)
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
    )


def plan_for_move(moving: SeenPiece, pose: Pose2, side: int, stationary_side_xy) -> MatePlan:
    """The `MatePlan` for moving `moving` by `pose` (where it lies -> where it goes), its
    seam along its side `side` against a stationary side centred at `stationary_side_xy`
    (for a free placement, any side and its own landing point)."""
    g1 = moving.centroid_m
    return mate_plan(
        outline_m=moving.outline_m,
        side_m=moving.sides_m[side],
        handle_xy=g1,
        moving_side_xy=moving.side_centre(side),
        stationary_side_xy=stationary_side_xy,
        rotation_rad=pose.theta,
        handle_target_xy=pose.apply(g1[None])[0],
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
