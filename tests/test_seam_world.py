"""The insertion strategy on the scripted seam world (`tests/_seam_world.py`), no MuJoCo:
the real controller (`SeamInsertion`, `FreePlacement`, the motion layer, the centring)
against fake hardware whose finger forces come from penetration into a ledge, a wall and
a notch. Scored from the fake world's own state, which the controller never sees."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from _seam_world import SeamCamera, SeamGeometry, motion_for, seam_cell

from jigsawbot.assembly.centring import centre_in_clearance
from jigsawbot.assembly.config import AssemblyConfig
from jigsawbot.assembly.context import Context, Grasp, Seam
from jigsawbot.assembly.insertion import FreePlacement, SeamInsertion
from jigsawbot.assembly.job import JobConfig
from jigsawbot.assembly.puzzle_job import PuzzleJob, PuzzleJobConfig, ReobserveFailed, SeenPiece, SlotPlan
from jigsawbot.frames import Pose2, rot2
from jigsawbot.geometry import SideKind
from jigsawbot.hardware import ArmPose
from jigsawbot.hardware.conformance import CHECKS, check_driver
from jigsawbot.paper import image_to_robot
from jigsawbot.units import deg, mm

FAST = AssemblyConfig(centre_in_clearance=False)
"""For the tests of the transition: the final centring (and its alignment passes) is
half of a run's time and is tested on its own below."""


def _phases(log) -> list[str]:
    return [p.name for p in log.phases]


def _phase(log, name: str):
    return next(p for p in log.phases if p.name == name)


def _seen_shifted(plan, d_xy):
    """The plan of a vision that saw the moving piece `d_xy` from where it lies."""
    return dataclasses.replace(plan, handle_xy=plan.handle_xy + d_xy, moving_side_xy=plan.moving_side_xy + d_xy)


def _insert(cell, plan, config=AssemblyConfig(), second_normal_xy=None):
    motion = motion_for(cell, config)
    ins = SeamInsertion(cell.robot, cell.gripper, cell.drawing(), config, motion)
    return ins, ins.run(plan, second_normal_xy)


def test_the_seam_world_keeps_the_hardware_contract():
    cell = seam_cell()
    assert check_driver(cell.robot, cell.gripper, cell.camera, cell.sensors, cell.press_site()) == list(CHECKS)


def test_an_elbow_hit_is_seen_on_the_right_and_its_rotation_removed():
    """The paper's experiment on the fake: vision's rotation 3 degrees off (eq. 25, the
    piece turned clockwise about P1), so the right elbow lands on Piece 1's top during the
    push-in; the controller turns about J until it comes free, and the centring's
    alignment passes take out the rest."""
    cell = seam_cell()
    plan = cell.world.plan().with_errors(rotation_error_rad=-deg(3.0))
    _, log = _insert(cell, plan)
    assert log.failure_reason is None, log.message
    names = _phases(log)
    # raw positioning -> transition -> fine assembly, in the paper's order
    order = ["pick", "approach", "tilt", "lower", "edge1", "edge2", "edges34", "back_to_edge1", "push_in", "rotate",
             "push_in", "tilt_back", "set_down", "centre", "release"]
    assert names == order, names
    assert log.elbow_hit == "right" and log.rotation_error_removed is True
    assert _phase(log, "push_in").outcome == "elbow_hit"
    # the turn about J is counter-clockwise, and less than the error: the elbow comes free
    # as soon as it is back over the seam
    assert deg(1.0) < log.rotation_removed_rad < deg(3.0)
    for event in ("end_of_raw_positioning", "edge1", "edge2", "edge3", "edge4", "edge1_again", "elbow_hit_right"):
        assert event in log.contact_points
    # the world's own score: the yaw error is gone, the piece mated within a tenth of a mm
    uv, yaw = cell.world.mate_error()
    assert abs(math.degrees(yaw)) < 0.3, math.degrees(yaw)
    assert np.all(np.abs(uv) < mm(0.15)), uv * 1e3
    assert cell.world.held is None and cell.world.released_tilt == 0.0
    # the centring stood the piece off the seam by the clearance, and the alignment turned
    # it counter-clockwise by what the rotation about J left (3 deg minus alpha)
    centre = _phase(log, "centre")
    left_deg = 3.0 - math.degrees(log.rotation_removed_rad)
    assert centre.detail["standoff_mm"] == pytest.approx(0.762)
    assert centre.detail["align_deg"] == pytest.approx(left_deg, abs=0.3)


@pytest.mark.slow
def test_the_mirror_error_with_the_half_turned_wrist_lands_the_left_elbow():
    """Vision 3 deg off the other way, and wrist limits that leave only the half-turned
    grasp (s = -1: finger 1 on -X_obj, pitch and tool points change sign): the left elbow
    lands, the turn about J is clockwise; without the final centring the yaw left is what
    that turn did not take out."""
    cell = seam_cell(yaw_limits=(-0.3, 3.6))  # the grasp at -0.4 rad is out of reach
    plan = cell.world.plan().with_errors(rotation_error_rad=deg(3.0))
    ins, log = _insert(cell, plan, FAST)
    assert log.failure_reason is None, log.message
    assert ins.seam.s == -1.0 and ins.seam.grasp.yaw_mate_rad == pytest.approx(plan.beta_rad + math.pi)
    assert log.elbow_hit == "left" and log.rotation_error_removed is True
    assert -deg(3.0) < log.rotation_removed_rad < -deg(1.0)
    _, yaw = cell.world.mate_error()
    assert yaw == pytest.approx(deg(3.0) + log.rotation_removed_rad, abs=deg(0.05))


@pytest.mark.slow
def test_into_an_l_shaped_pocket_the_second_seam_is_the_reference_across():
    """A second placed piece beside the mate at right angles (an L-shaped pocket), and the
    3 deg error: after the elbow hit the yaw is aligned on the first seam while still
    tilted, and the final centring stands the piece off the second neighbour by the
    clearance instead of centring it between the notch's side walls."""
    cell = seam_cell(SeamGeometry(second_neighbour=True))
    plan = cell.world.plan().with_errors(rotation_error_rad=-deg(3.0))
    _, log = _insert(cell, plan, second_normal_xy=tuple(plan.x_obj()))
    assert log.failure_reason is None, log.message
    names = _phases(log)
    assert names.index("push_in") < names.index("align_tilted") < names.index("tilt_back")
    assert log.elbow_hit == "right"
    left_deg = 3.0 - math.degrees(log.rotation_removed_rad)
    assert _phase(log, "align_tilted").detail["turned_deg"] == pytest.approx(left_deg, abs=0.2)
    centre = _phase(log, "centre")
    assert centre.detail["shift_n21_mm"] == pytest.approx(-0.762) and not any(k.startswith("shift_x") for k in centre.detail)
    uv, yaw = cell.world.mate_error()
    assert np.all(np.abs(uv) < mm(0.15)) and abs(math.degrees(yaw)) < 0.2, (uv * 1e3, math.degrees(yaw))


def test_a_piece_offset_across_the_seam_is_realigned_at_edge_1():
    """Vision 1.2 mm off across P1G1 (more than the 0.76 mm clearance): the tilted tab's
    corner rides on Piece 1 beside the notch and edge 1 comes at the seam, far later than
    the overshoot puts it. The realignment tries +0.8 mm (worse: still late), then -0.8 mm,
    which brings the tab over the notch."""
    cell = seam_cell()
    plan = cell.world.plan()
    plan = plan.with_errors(translation_error_xy=tuple(mm(1.2) * plan.x_obj()))
    ins, log = _insert(cell, plan, FAST)
    assert log.failure_reason is None, log.message
    edge1 = _phase(log, "edge1")
    assert edge1.detail["realigned_mm"] == pytest.approx(-0.8)
    # The first slide ran on from where the tab's tip landed to Piece 1's edge (v = 0)
    # before it dropped; the one after the shift dropped into the notch in time.
    landed = ArmPose(*log.contact_points["end_of_raw_positioning"], ins.seam.grasp.yaw_mate_rad, FAST.tilt_rad)
    tip_v = cell.world.held_point(landed, cell.world.tab_tip_local())[1]
    assert tip_v + edge1.detail["late_slide_mm"] * 1e-3 == pytest.approx(0.0, abs=mm(0.4))
    assert edge1.detail["slide_mm"] < FAST.overshoot_m * 1e3 + FAST.late_edge1_m * 1e3
    assert "recover_edge1" not in _phases(log) and not any(e["name"].startswith("retry") for e in log.events)
    uv, yaw = cell.world.mate_error()
    assert abs(uv[0]) < mm(0.2) and abs(yaw) < 1e-9  # centred across by edges 3 and 4


def test_edge_1_not_found_along_the_seam_is_recovered_by_scanning_across():
    """Vision 5 mm short along P1G1 and 2.5 mm off across: the tab lands beside the notch,
    and a slide of at most 6 mm (`max_slide_m`) drops off nothing. The paper's proposal:
    scan across (first +X_obj, which stays on Piece 1, then -X_obj, which finds the
    notch), back onto Piece 1, slide again."""
    cell = seam_cell()
    plan = cell.world.plan()
    plan = plan.with_errors(translation_error_xy=tuple(mm(2.5) * plan.x_obj() + mm(5.0) * plan.y_obj()))
    config = AssemblyConfig(centre_in_clearance=False, max_slide_m=mm(6.0), retry_offsets_m=())
    _, log = _insert(cell, plan, config)
    assert log.failure_reason is None, log.message
    names = _phases(log)
    assert names[names.index("edge1"):names.index("edge2")] == ["edge1", "recover_edge1"]
    assert _phase(log, "edge1").outcome == "not_found"
    recovered = _phase(log, "recover_edge1")
    assert recovered.outcome == "ok" and recovered.detail["side"] == -1.0
    uv, _ = cell.world.mate_error()
    assert abs(uv[0]) < mm(0.2)


def test_edge_1_found_nowhere_is_edge1_not_found_with_the_piece_still_held():
    """The same landing with the recovery's scan too short to reach the notch and no retry:
    `edge1_not_found`, and the arm backs away with the piece still held."""
    cell = seam_cell()
    plan = cell.world.plan()
    plan = plan.with_errors(translation_error_xy=tuple(mm(2.5) * plan.x_obj() + mm(5.0) * plan.y_obj()))
    config = AssemblyConfig(centre_in_clearance=False, max_slide_m=mm(6.0), max_edge_search_m=mm(1.0), retry_offsets_m=())
    ins, log = _insert(cell, plan, config)
    assert log.failure_reason == "edge1_not_found"
    assert "gave up after 1 attempts" in log.message
    assert _phase(log, "recover_edge1").outcome == "failed"
    assert ins.seam is not None and cell.world.held is not None  # still held: the job puts it back
    assert cell.robot.contact_world.tolist() == [0.0, 0.0, 0.0]  # backed away, touching nothing


def test_a_handle_beside_where_vision_saw_it_is_a_missed_grasp():
    cell = seam_cell()
    plan = cell.world.plan()
    # 8 mm off along the grip's y: the fingers come down either side of nothing and close
    off = plan.handle_xy + mm(8.0) * np.array([-math.sin(plan.beta_now_rad), math.cos(plan.beta_now_rad)])
    _, log = _insert(cell, _seen_shifted(plan, off - plan.handle_xy))
    assert log.failure_reason == "grasp_missed"
    assert "closed to 0.5 mm, not on the handle" in log.message
    assert _phases(log) == ["pick"] and _phase(log, "pick").outcome == "failed"
    assert cell.world.held is None and cell.gripper.opening_m() == pytest.approx(cell.world.g.max_opening_m)
    np.testing.assert_allclose(cell.world.piece_xy, plan.handle_xy)  # nothing moved it


def test_a_finger_landing_on_the_handle_is_a_blocked_grasp():
    cell = seam_cell()
    plan = cell.world.plan()
    # 22 mm off along the closing axis: one finger comes down on top of the handle
    x_grip = np.array([math.cos(plan.beta_now_rad), math.sin(plan.beta_now_rad)])
    ins, log = _insert(cell, _seen_shifted(plan, mm(22.0) * x_grip))
    assert log.failure_reason == "grasp_blocked"
    assert _phases(log) == ["pick"]
    assert cell.world.held is None and cell.gripper.opening_m() == pytest.approx(cell.world.g.max_opening_m)
    # it stopped on the handle's top (25 mm above the table), 19 mm short of the grasp height
    lowest_tips = min(row[10] for row in ins.ctx.motion.history.rows) - cell.world.g.gripper_length_m
    handle_top = cell.world.g.thickness_m + cell.world.g.handle_length_m
    assert handle_top - mm(0.5) < lowest_tips < handle_top


def test_a_mate_beyond_the_wrist_yaw_limits_is_refused_before_moving():
    cell = seam_cell(yaw_limits=(-0.2, 0.2))
    plan = cell.world.plan()  # the grasp is at -0.4 rad, the mate at 0.35 rad
    start = cell.robot.commanded()
    _, log = _insert(cell, plan)
    assert log.failure_reason == "yaw_out_of_range"
    assert "[-0.20, 0.20] rad" in log.message
    # nothing but the retreat after a failure: straight up by `retreat_lift_m`
    end = cell.robot.commanded()
    assert (end.x, end.y, end.yaw) == (start.x, start.y, start.yaw)
    assert end.z == pytest.approx(start.z + AssemblyConfig().retreat_lift_m)
    assert cell.world.held is None


def _held_context(cell, config):
    motion = motion_for(cell, config)
    plan = cell.world.plan()
    yaw = cell.world.g.beta_rad
    ctx = Context(cell.robot, cell.gripper, motion, cell.world.g.tool(), cell.world.g.clearance_m, config)
    return ctx, Seam(plan, Grasp(yaw - plan.rotation_rad, yaw, 1.0), ctx.tool)


@pytest.mark.parametrize("align", [True, False])
def test_centre_in_clearance_stands_the_piece_off_the_seam_and_centres_it(align):
    """The piece set down 0.3 mm too close to the seam, 0.2 mm off across it and turned by
    0.8 deg: the centring lifts it to hover, touches the seam, stands off by the
    clearance, centres it between the notch's side walls; with `align_rotation` it also
    turns it parallel to the seam."""
    cell = seam_cell()
    cell.world.hold_at(cell.robot, offset_uv=(mm(0.2), -mm(0.3)), yaw_off_rad=deg(0.8))
    assert not cell.robot.contact_world.any()  # clear of the walls to begin with
    config = AssemblyConfig(align_rotation=align)
    ctx, seam = _held_context(cell, config)
    centre_in_clearance(ctx, seam)
    rec = ctx.log.phases[-1]
    assert rec.name == "centre" and rec.outcome == "ok"
    uv, z, yaw = cell.world.piece_now(cell.robot.measured())
    assert z == pytest.approx(0.0, abs=1e-9)  # back down on the table
    if align:
        assert abs(math.degrees(yaw)) < 0.25, math.degrees(yaw)
        assert rec.detail["align_deg"] == pytest.approx(-0.8, abs=0.25)
        mated = cell.world.g.mated_centre_uv()
        assert np.all(np.abs(uv - mated) < mm(0.15)), (uv - mated) * 1e3
    else:
        assert "align_deg" not in rec.detail and math.degrees(yaw) == pytest.approx(0.8)
        # turned, it is centred by its tab between the notch's side walls, and it stands
        # off the seam by the clearance at the corner nearest to it
        arm = cell.robot.measured()
        assert abs(cell.world.held_point(arm, cell.world.tab_tip_local())[0]) < mm(0.1)
        h = cell.world.g.side_m / 2
        gap = min(cell.world.held_point(arm, (x, -h, 0.0))[1] for x in (-h, h))
        assert gap == pytest.approx(cell.world.g.clearance_m, abs=mm(0.1))
    assert rec.detail["standoff_mm"] == pytest.approx(0.762)


@pytest.mark.parametrize("second", [False, True])
def test_in_a_pocket_each_alignment_pass_once_down_gives_way_for_at_most_pocket_align_s(second):
    """In an L-shaped pocket the centring's alignment passes, once the piece is down, give
    the wrist's yaw at most `pocket_align_s` each (after that the fingers feel the second
    neighbour's reaction, and the creep levers that neighbour round); with one neighbour,
    `align_s`. Within that second the seam's own twist still turns the piece parallel:
    a 0.8 deg turn is taken out."""
    cell = seam_cell(SeamGeometry(second_neighbour=second))
    cell.world.hold_at(cell.robot, offset_uv=(0.0, -mm(0.3)), yaw_off_rad=deg(0.8))
    config = AssemblyConfig()
    ctx, seam = _held_context(cell, config)
    if second:
        seam = dataclasses.replace(seam, second_normal_xy=tuple(seam.plan.x_obj()))
    durations = []
    comply = ctx.motion.yaw_comply_steps

    def recorded(*args, duration_s, **kw):
        durations.append(duration_s)
        return comply(*args, duration_s=duration_s, **kw)

    ctx.motion.yaw_comply_steps = recorded
    centre_in_clearance(ctx, seam)
    rec = ctx.log.phases[-1]
    assert rec.name == "centre" and rec.outcome == "ok"
    assert durations and set(durations) == {config.pocket_align_s if second else config.align_s}
    _, _, yaw = cell.world.piece_now(cell.robot.measured())
    assert abs(math.degrees(yaw)) < 0.25, (second, math.degrees(yaw))
    assert config.pocket_align_s < config.align_s


def test_the_pocket_tilt_back_turns_the_far_end_of_the_second_side_away_from_the_neighbour():
    """`away_from_second_neighbour`: whichever way the seams lie, a small turn of that sign
    about the first seam's middle takes the second side's far corner (a side along Y_obj,
    half a side towards the second neighbour) away from that neighbour."""
    from jigsawbot.assembly.fine import away_from_second_neighbour

    for beta in np.radians([0.0, 37.0, 90.0, 180.0, -120.0]):
        y_obj = np.array([-math.sin(beta), math.cos(beta)])
        for n2 in (np.array([math.cos(beta), math.sin(beta)]), -np.array([math.cos(beta), math.sin(beta)])):
            corner = 0.04 * y_obj + 0.02 * n2
            d = away_from_second_neighbour(y_obj, n2) * math.radians(0.5)
            moved = Pose2(0.0, 0.0, d).apply(corner)
            assert (moved - corner) @ n2 == pytest.approx(-0.04 * math.radians(0.5), rel=0.01)


def test_free_placement_sets_the_piece_down_where_and_as_it_was_asked():
    """`FreePlacement` (the first piece of a puzzle; the put-back after a failure): pick,
    carry at the safe height, turn, lower until the table pushes back, release."""
    cell = seam_cell()
    plan = cell.world.plan()
    goal = np.array([0.12, 0.30])
    plan = dataclasses.replace(plan, handle_target_xy=goal)
    config = AssemblyConfig()
    ins = FreePlacement(cell.robot, cell.gripper, cell.drawing(), config, motion_for(cell, config))
    log = ins.run(plan)
    assert log.failure_reason is None, log.message
    assert _phases(log) == ["pick", "carry", "set_down", "release"]
    np.testing.assert_allclose(cell.world.piece_xy, goal, atol=1e-6)
    assert cell.world.piece_yaw == pytest.approx(ins.seam.grasp.yaw_mate_rad)
    assert _phase(log, "set_down").detail["height_mm"] == pytest.approx(0.0, abs=0.3)


def test_free_placement_onto_another_piece_is_not_seated():
    """Asked to set the piece down where Piece 1 lies: it comes to rest a piece's
    thickness up, which `set_down` reports as `not_seated` instead of letting go."""
    cell = seam_cell()
    plan = cell.world.plan()
    on_s = cell.world.g.to_world([0.0, -mm(25.0)])
    plan = dataclasses.replace(plan, handle_target_xy=on_s)
    config = AssemblyConfig()
    ins = FreePlacement(cell.robot, cell.gripper, cell.drawing(), config, motion_for(cell, config))
    log = ins.run(plan)
    assert log.failure_reason == "not_seated"
    assert "4.0 mm above the table" in log.message
    assert cell.world.held is not None  # not let go on top of Piece 1


def test_the_seam_camera_is_its_own_camera_model():
    """The camera the put-back re-observes with: a piece's outline drawn where eq. (2)-(3)
    with `SeamCamera.CAMERA` maps it (checked on the dark pixels' centroid)."""
    cell = seam_cell()
    cell.robot.setpoint = cell.robot.servo = cell.robot.encoders = ArmPose(0.17, 0.09, 0.15)
    image = cell.camera.capture()
    rows, cols = np.nonzero(image < 120)
    x, y = image_to_robot(SeamCamera.CAMERA, cols.mean(), rows.mean(), 0.17, 0.09)
    outline = cell.world.moving_outline_xy()
    c = shapely.Polygon(outline).centroid
    assert math.hypot(x - c.x, y - c.y) < mm(0.3)


# --- the whole-puzzle job's put-back after a failed insertion -------------------------------


def _dense(outline: np.ndarray, per_side: int = 20) -> np.ndarray:
    return np.concatenate([np.linspace(a, b, per_side, endpoint=False) for a, b in zip(outline, np.roll(outline, -1, axis=0))])


def _puzzle_job_on(cell, look=None, seen_turned_rad: float = 0.0):
    """A `PuzzleJob` on the seam cell with M as its one staged piece, seen where it lies
    but turned by `seen_turned_rad` about its centre (a vision error), and a `look` that
    brings the arm camera over a table point."""
    motion = motion_for(cell)

    def look_over(xy):
        motion.move(ArmPose(float(xy[0]), float(xy[1]), 0.15, 0.0, 0.0, 0.0))
        return cell.camera.capture(), (float(xy[0]), float(xy[1]))

    stub = SimpleNamespace(robot=cell.robot, gripper=cell.gripper, drawing=cell.drawing(), motion=motion,
                           progress=lambda line: None, look=look or look_over)
    job = PuzzleJob(stub, JobConfig(), PuzzleJobConfig(1, 2))
    c = cell.world.piece_xy
    outline = c + (cell.world.moving_outline_xy() - c) @ rot2(seen_turned_rad).T
    sides = tuple(np.array([outline[i], outline[(i + 1) % len(outline)]]) for i in range(4))
    job.staged = [SeenPiece(0, _dense(outline), sides, (SideKind.FLAT,) * 4, c.copy())]
    job.cam = SeamCamera.CAMERA
    return job, motion


def _failed_insertion(cell, job, motion):
    """An insertion that fails with the piece held: vision 15 mm short along P1G1, so the
    tab lands on the table beside Piece 1 (`landed_off_piece`), tilted, and no retry."""
    plan = cell.world.plan()
    plan = plan.with_errors(translation_error_xy=tuple(mm(15.0) * plan.y_obj()))
    config = dataclasses.replace(job.assembly, retry_offsets_m=())
    ins = SeamInsertion(cell.robot, cell.gripper, cell.drawing(), config, motion)
    log = ins.run(plan)
    assert log.failure_reason == "landed_off_piece" and cell.world.held is not None
    assert cell.robot.measured().pitch != 0.0  # still tilted, low over the table
    return ins


def test_a_piece_whose_insertion_failed_is_put_back_and_seen_again_where_it_lies():
    cell = seam_cell()
    staged_xy, staged_yaw = cell.world.piece_xy.copy(), cell.world.piece_yaw
    truth = _dense(cell.world.moving_outline_xy())
    job, motion = _puzzle_job_on(cell, seen_turned_rad=deg(2.0))
    believed = job.staged[0].outline_m.copy()
    assert np.max(np.linalg.norm(believed - truth, axis=1)) > mm(0.8)
    ins = _failed_insertion(cell, job, motion)
    job._put_back(SlotPlan((0, 1), 0, 0, ((0, 0),), Pose2()), ins)
    # set down on its staging place as it was picked, and let go
    assert cell.world.held is None and cell.world.released_tilt == 0.0
    np.testing.assert_allclose(cell.world.piece_xy, staged_xy, atol=mm(0.05))
    assert cell.world.piece_yaw == pytest.approx(staged_yaw, abs=1e-6)
    # ... and re-observed there: the job's belief (2 deg off) now fits where it lies
    np.testing.assert_allclose(job.staged[0].centroid_m, cell.world.piece_xy, atol=mm(0.3))
    assert np.max(np.linalg.norm(job.staged[0].outline_m - truth, axis=1)) < mm(0.3)


def test_a_put_back_piece_not_seen_again_is_a_failed_reobservation():
    cell = seam_cell()
    staged_xy = cell.world.piece_xy.copy()
    blank = np.full((256, 256), 180, np.uint8)
    job, motion = _puzzle_job_on(cell, look=lambda xy: (blank, (float(xy[0]), float(xy[1]))))
    # held over its mate (as a failed insertion leaves it), grasped at the wrist yaw 0.1
    cell.world.hold_at(cell.robot, height_m=mm(10.0))
    ins = SimpleNamespace(seam=SimpleNamespace(grasp=Grasp(0.1, cell.world.g.beta_rad, 1.0)))
    with pytest.raises(ReobserveFailed, match="not found on its staging place"):
        job._put_back(SlotPlan((0, 1), 0, 0, ((0, 0),), Pose2()), ins)
    # set down and let go on its staging place, at the grasp's yaw, before looking
    assert cell.world.held is None
    np.testing.assert_allclose(cell.world.piece_xy, staged_xy, atol=mm(0.05))
    assert cell.world.piece_yaw == pytest.approx(0.1)
