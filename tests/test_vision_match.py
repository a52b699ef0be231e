"""MATCH on synthetic pairs: the true side pair, theta and the handle target, in table
mode (two arm positions, eq. 2-3) and pixel mode (one plane, eq. 4-5), plus the kind gate."""

import math

import numpy as np
import pytest

from jigsawbot.errors import VisionError
from jigsawbot.frames import Pose2, wrap_angle
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.paper import image_to_robot
from jigsawbot.vision import PlaneFrame, extract_shape, find_corners, match_features, match_on_table, paper_targets
from jigsawbot.vision.synthetic import (
    ImageConditions,
    camera_for,
    random_pair_scene,
    render_piece,
    true_side_index,
)

CAM = camera_for((256, 256), 0.5, xscale=1.03, offset_m=(0.012, -0.008))


@pytest.mark.parametrize(
    "cond",
    [ImageConditions(), ImageConditions(polarity="light", noise_std=0.03, blur_sigma_px=0.8, light_gradient=0.3)],
    ids=["clean", "hard-light"],
)
def test_table_match_finds_the_true_pair_theta_and_target(cond):
    rng = np.random.default_rng(21)
    rot_err, target_err = [], []
    for _ in range(12):
        scene = random_pair_scene(rng, CAM, (256, 256), cond)
        m = match_on_table(scene.image_a, scene.arm_a, scene.image_b, scene.arm_b, CAM)
        best = m.result.best
        assert true_side_index(scene.view_a, m.a.sides[best.side_a].start_px) == scene.side_a
        assert true_side_index(scene.view_b, m.b.sides[best.side_b].start_px) == scene.side_b
        rot_err.append(abs(math.degrees(wrap_angle(m.theta_rad - scene.theta_true_rad))))
        target_err.append(1e3 * np.linalg.norm(m.handle_target_m - scene.target_true_m))
        # Gate: every scored pair is tab against blank.
        for (i, j) in m.result.pairs:
            assert m.a.sides[i].kind.mates_with(m.b.sides[j].kind)
    assert np.median(rot_err) < 0.3 and max(rot_err) < 1.0
    assert max(target_err) < 0.5


def test_flat_and_same_kind_pairs_score_inf():
    rng = np.random.default_rng(4)
    scene = random_pair_scene(rng, CAM, (256, 256), ImageConditions())
    m = match_on_table(scene.image_a, scene.arm_a, scene.image_b, scene.arm_b, CAM)
    for i, sa in enumerate(m.a.sides):
        for j, sb in enumerate(m.b.sides):
            assert np.isfinite(m.result.scores[i, j]) == sa.kind.mates_with(sb.kind)


def test_clearance_compensation_removes_the_fit_gap_from_the_target():
    rng = np.random.default_rng(8)
    scene = random_pair_scene(rng, CAM, (256, 256), ImageConditions())
    with_gap = match_on_table(scene.image_a, scene.arm_a, scene.image_b, scene.arm_b, CAM, clearance_m=0.0)
    compensated = match_on_table(scene.image_a, scene.arm_a, scene.image_b, scene.arm_b, CAM)
    err_gap = np.linalg.norm(with_gap.handle_target_m - scene.target_true_m)
    err_comp = np.linalg.norm(compensated.handle_target_m - scene.target_true_m)
    assert err_gap > 0.5e-3  # the uncompensated fit pulls B into A by about the clearance
    assert err_comp < 0.2e-3


def test_pixel_mode_and_eq_4_to_7_in_one_camera_frame():
    """Both pieces seen from one arm position (the paper's setting): eq. (4)-(5) gives G3
    in pixels, eq. (6)-(7) the robot target; both agree with the table-mode fit."""
    rng = np.random.default_rng(3)
    cam = camera_for((256, 256), 0.5, xscale=1.0)
    puzzle = generate_puzzle(PuzzleConfig(rows=2, cols=2, seed=5))
    a_id, side_a, b_id, side_b = puzzle.neighbours()[0]
    arm = (0.3, 0.2)
    pose_a = Pose2(0.3 - 0.003, 0.2 + 0.002, 0.7)
    pose_b = Pose2(0.3 + 0.004, 0.2 - 0.001, -1.9)
    image_a, view_a = render_piece(puzzle.pieces[a_id], pose_a, cam, arm, (256, 256), ImageConditions(), rng)
    image_b, view_b = render_piece(puzzle.pieces[b_id], pose_b, cam, arm, (256, 256), ImageConditions(), rng)
    a = find_corners(extract_shape(image_a))
    b = find_corners(extract_shape(image_b))
    clearance_px = 0.762 / 0.5
    res = match_features(a, b, PlaneFrame(), clearance=clearance_px)
    assert true_side_index(view_a, a.sides[res.best.side_a].start_px) == side_a
    assert true_side_index(view_b, b.sides[res.best.side_b].start_px) == side_b
    mated = pose_a.compose(puzzle.relative_pose(b_id, a_id))
    theta_true = wrap_angle(mated.theta - pose_b.theta)
    # Counter-clockwise on the screen == counter-clockwise on the table for the arm camera.
    assert abs(math.degrees(wrap_angle(res.theta_rad - theta_true))) < 0.5
    targets = paper_targets(b, res, cam, arm)
    g3_px = PlaneFrame().to_image(res.handle_target)[0]
    assert np.allclose(targets.g3_px, g3_px, atol=1e-6)
    assert np.linalg.norm(targets.target_m - np.array([mated.x, mated.y])) < 0.3e-3
    x, y = image_to_robot(cam, g3_px[0], g3_px[1], *arm)
    assert np.allclose(targets.target_m, [x, y])


def test_eq_4_5_with_xscale_matches_the_table_fit():
    rng = np.random.default_rng(9)
    arm = (0.3, 0.2)
    scene = random_pair_scene(rng, CAM, (256, 256), ImageConditions(), arm_a=arm, arm_b=arm)
    m = match_on_table(scene.image_a, arm, scene.image_b, arm, CAM)
    targets = paper_targets(m.b, m.result, CAM, arm)
    assert np.allclose(targets.target_m, m.handle_target_m, atol=1e-7)


def test_no_mating_kinds_is_an_error():
    rng = np.random.default_rng(0)
    puzzle = generate_puzzle(PuzzleConfig(rows=1, cols=2, seed=1))
    cam = camera_for((256, 256), 0.5)
    image, _ = render_piece(puzzle.pieces[0], Pose2(0.3, 0.2, 0.2), cam, (0.3, 0.2), (256, 256), ImageConditions(), rng)
    f = find_corners(extract_shape(image))
    with pytest.raises(VisionError, match="mate"):
        match_features(f, f)  # a piece with one tab cannot mate with itself
