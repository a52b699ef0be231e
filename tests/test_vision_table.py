"""Vision's answers in table coordinates: undoing XSCALE in one convention
(`vision.pixels`), and the one `MatePlan` builder (`vision.table.mate_plan`) by both of
its routes, two centred views (`plan_on_table`) and a seen piece moved (`plan_for_move`)."""

import math

import numpy as np
import pytest

from jigsawbot.frames import Pose2
from jigsawbot.geometry import SideKind
from jigsawbot.paper import image_to_robot
from jigsawbot.vision.pixels import field_of_view_m, pixel_area_m2, square_rows, to_camera_px, to_square_image, to_square_px
from jigsawbot.vision.synthetic import ImageConditions, camera_for, random_pair_scene
from jigsawbot.vision.table import SeenPiece, mate_plan, plan_for_move, plan_on_table, seen_on_table, square_features

CAM = camera_for((256, 256), 0.5, xscale=1.03, offset_m=(0.012, -0.008))


@pytest.mark.parametrize("rows, xscale", [(256, 1.03), (240, 0.97), (101, 1.2)])
def test_square_image_and_points_share_one_convention(rows, xscale):
    """A ramp image whose value is the camera row v: bilinear resampling keeps it linear,
    so the value at each square row is the camera row `to_camera_px` maps it to."""
    ramp = np.repeat(np.arange(rows, dtype=np.float32)[:, None], 7, axis=1)
    square = to_square_image(ramp, xscale)
    assert square.shape == (square_rows(rows, xscale), 7)
    stretch = rows / square.shape[0]
    j = np.arange(2, square.shape[0] - 2)  # away from the border's clamping
    v = to_camera_px(np.stack([np.zeros_like(j), j], axis=1), stretch)[:, 1]
    assert np.allclose(square[j, 3], v, atol=1e-3)
    # ... and the two directions are each other's inverse; u is left alone.
    pts = np.array([[3.25, 0.0], [100.0, 17.5], [-0.5, -0.5]])
    back = to_camera_px(to_square_px(pts, stretch), stretch)
    assert np.allclose(back, pts, atol=1e-12)
    assert np.array_equal(to_square_px(pts, stretch)[:, 0], pts[:, 0])
    assert to_square_px([[0.0, -0.5]], stretch)[0, 1] == -0.5  # the top edge stays put


def test_square_pixels_are_square_on_the_table():
    """Eq. (2)-(3): a step of one square pixel along u and along v covers the same table
    length, `projection`; the pixel's size and the field of view follow the same scale."""
    stretch = CAM.xscale
    p = to_camera_px(np.array([[100.0, 100.0], [101.0, 100.0], [100.0, 101.0]]), stretch)
    x, y = image_to_robot(CAM, p[:, 0], p[:, 1], 0.3, 0.2)
    du, dv = math.hypot(x[1] - x[0], y[1] - y[0]), math.hypot(x[2] - x[0], y[2] - y[0])
    assert du == pytest.approx(CAM.projection, rel=1e-12) and dv == pytest.approx(CAM.projection, rel=1e-12)
    assert pixel_area_m2(CAM) == pytest.approx(CAM.projection * CAM.projection / CAM.xscale, rel=1e-15)
    fx, fy = field_of_view_m(CAM, (256, 240))
    x, y = image_to_robot(CAM, np.array([0.0, 256.0]), np.array([0.0, 240.0]), 0.3, 0.2)
    assert (fx, fy) == (pytest.approx(abs(x[1] - x[0]), rel=1e-12), pytest.approx(abs(y[1] - y[0]), rel=1e-12))


def _square_piece(half: float = 0.01, n: int = 20) -> SeenPiece:
    corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half]]) + np.array([0.3, 0.2])
    sides = tuple(np.linspace(corners[k], corners[(k + 1) % 4], n) for k in range(4))
    outline = np.vstack([s[:-1] for s in sides])
    return SeenPiece(0, outline, sides, (SideKind.FLAT,) * 4, np.array([0.3, 0.2]))


def test_plan_for_move_of_a_square():
    piece = _square_piece()
    pose = Pose2(0.05, -0.02, math.radians(30))
    plan = plan_for_move(piece, pose, 0, [0.1, 0.1])
    assert np.allclose(plan.handle_xy, [0.3, 0.2])
    assert np.allclose(plan.moving_side_xy, [0.3, 0.19])  # side 0's centre
    assert np.allclose(plan.handle_target_xy, pose.apply(np.array([[0.3, 0.2]]))[0])
    assert plan.rotation_rad == pose.theta
    assert plan.tab_depth_m == 0.0  # a flat side reaches nowhere beyond its centre
    assert plan.moving_area_m2 == pytest.approx(4e-4) and plan.moving_edge_distance_m == pytest.approx(0.01)
    assert np.array_equal(plan.stationary_side_xy, [0.1, 0.1])


def test_mate_plan_tab_depth_is_how_far_the_side_reaches_beyond_its_centre():
    piece = _square_piece()
    side = piece.sides_m[0].copy()
    side[10, 1] -= 0.004  # a 4 mm bump outwards, away from the centre of gravity
    plan = mate_plan(outline_m=piece.outline_m, side_m=side, handle_xy=piece.centroid_m, moving_side_xy=[0.3, 0.19],
                     stationary_side_xy=[0.0, 0.0], rotation_rad=0.0, handle_target_xy=piece.centroid_m)
    assert plan.tab_depth_m == pytest.approx(0.004)


def test_both_routes_to_a_mate_plan_agree():
    """The two-piece route (MATCH on two centred views) and the puzzle route (the moving
    piece seen in square pixels, moved by MATCH's motion) give the same plan."""
    rng = np.random.default_rng(21)
    scene = random_pair_scene(rng, CAM, (256, 256), ImageConditions())
    plan, tm = plan_on_table(scene.image_a, scene.arm_a, scene.image_b, scene.arm_b, CAM)
    assert np.array_equal(plan.handle_target_xy, tm.handle_target_m) and plan.rotation_rad == tm.theta_rad
    assert plan.tab_depth_m > 1e-3
    assert np.linalg.norm(plan.handle_target_xy - scene.target_true_m) < 0.5e-3

    seen = seen_on_table(1, square_features(scene.image_b, CAM), scene.image_b.shape[0], scene.arm_b, CAM)
    assert np.linalg.norm(seen.centroid_m - plan.handle_xy) < 0.02e-3  # 5-6 um on seeds 3, 5, 21
    side = int(np.argmin([np.linalg.norm(seen.side_centre(k) - plan.moving_side_xy) for k in range(4)]))
    assert np.linalg.norm(seen.side_centre(side) - plan.moving_side_xy) < 0.05e-3  # 14-18 um
    again = plan_for_move(seen, tm.b2mated, side, plan.stationary_side_xy)
    assert np.linalg.norm(again.handle_target_xy - plan.handle_target_xy) < 0.02e-3
    assert again.tab_depth_m == pytest.approx(plan.tab_depth_m, abs=0.05e-3)  # 9-20 um
    assert again.moving_area_m2 == pytest.approx(plan.moving_area_m2, rel=0.002)

