"""The camera mount's drawing only has to bring the calibration target into view: with
the drawing off by 5 mm in each offset and 2 % in scale, the controller's calibration
still recovers the true camera within the limits (1 % in PROJECTION and XSCALE,
0.5 mm in the offsets)."""

import dataclasses
import math

import pytest

from jigsawbot.assembly.job import AssemblyJob
from jigsawbot.assembly.perception import calibrate_camera
from jigsawbot.hardware import CameraMount


def test_the_drawing_does_not_copy_the_true_camera(cell):
    from jigsawbot.sim import Truth

    drawn = cell.drawing().camera
    true = Truth(cell).camera_model(plane_z_m=cell.drawing().piece_thickness_m)
    assert math.hypot(drawn.x_offset_m - true.x_offset, drawn.y_offset_m - true.y_offset) > 2e-3
    assert drawn.xscale != pytest.approx(true.xscale, abs=1e-3)


@pytest.mark.parametrize("dx_mm, dy_mm, scale", [(5, 5, 1.02), (-5, 5, 0.98), (5, -5, 0.98), (-5, -5, 1.02)])
def test_calibration_recovers_the_camera_from_a_perturbed_drawing(cell, dx_mm, dy_mm, scale):
    from jigsawbot.sim import Truth

    drawing = cell.drawing()
    c = drawing.camera
    bad = CameraMount(c.projection_m_per_px * scale, c.xscale * scale, c.x_offset_m + dx_mm * 1e-3, c.y_offset_m + dy_mm * 1e-3)
    drawing = dataclasses.replace(drawing, camera=bad)
    job = AssemblyJob(cell.robot, cell.gripper, cell.camera, cell.sensors, drawing)
    job.motion.tare()
    fit = calibrate_camera(cell.robot, cell.camera, job.motion, job.nominal_camera(), drawing.calibration_target_xy_m).camera
    true = Truth(cell).camera_model(plane_z_m=drawing.piece_thickness_m)
    assert abs(fit.projection / true.projection - 1) < 0.01
    assert abs(fit.xscale / true.xscale - 1) < 0.01
    assert math.hypot(fit.x_offset - true.x_offset, fit.y_offset - true.y_offset) < 0.5e-3


def test_calibration_measures_the_scale_at_the_top_faces_to_a_tenth_of_a_percent(cell):
    """The scale error is what chains along a puzzle: every piece is seen that much too
    large, and a 10 x 10 plan built from seen seams ran 0.1 mm a pitch long while
    calibration was 0.45 % off (the target's dark wall in an off-axis view, and images
    taken before the arm had stopped)."""
    from jigsawbot.sim import Truth

    drawing = cell.drawing()
    job = AssemblyJob(cell.robot, cell.gripper, cell.camera, cell.sensors, drawing)
    job.motion.tare()
    fit = calibrate_camera(cell.robot, cell.camera, job.motion, job.nominal_camera(), drawing.calibration_target_xy_m).camera
    true = Truth(cell).camera_model(plane_z_m=drawing.piece_thickness_m)
    assert abs(fit.projection / true.projection - 1) < 1e-3
    assert abs(fit.xscale / true.xscale - 1) < 1e-3


def test_settle_waits_until_the_arm_is_still(cell):
    from jigsawbot.hardware import ArmPose

    job = AssemblyJob(cell.robot, cell.gripper, cell.camera, cell.sensors, cell.drawing())
    here = job.motion.target
    job.motion.move(ArmPose(here.x + 0.015, here.y, here.z, here.yaw, 0.0, 0.0))
    m = job.motion.settle()
    assert abs(m.x - (here.x + 0.015)) < 0.1e-3  # 0.1 s after the ramp it was still 1.5 mm short
