"""The work-cell session and the jobs composed on it, without MuJoCo: the whole-puzzle job
keeps its own insertion configuration (it leaves the job's untouched), a piece's peak
force comes from its own window on the session's peaks, and looking at a table point
needs a calibrated camera."""

import pytest

from _fake_cell import fake_cell
from jigsawbot.assembly.job import JobConfig
from jigsawbot.assembly.motion import PeakWindow
from jigsawbot.assembly.puzzle_job import PuzzleJob, PuzzleJobConfig
from jigsawbot.assembly.workcell import Workcell
from jigsawbot.errors import ConfigError
from jigsawbot.sim.config import config_for_grid


def _session():
    drawing = config_for_grid(2, 2).drawing(0.004, 0.000762)
    robot, gripper, camera, sensors = fake_cell()
    return Workcell(robot, gripper, camera, sensors, drawing), drawing


def test_the_puzzle_job_raises_its_own_safe_height_and_leaves_the_jobs_config_alone():
    cell, drawing = _session()
    config = JobConfig()
    job = PuzzleJob(cell, config, PuzzleJobConfig(2, 2))
    clear = drawing.tool.handle_length_m + PuzzleJobConfig(2, 2).handle_clearance_m
    assert config.assembly.safe_height_m < clear  # so the raise is needed
    assert job.assembly.safe_height_m == clear
    assert config == JobConfig()  # untouched


def test_peak_windows_see_only_their_own_span():
    from jigsawbot.assembly.forces import GripperForce
    from jigsawbot.hardware import ArmPose

    cell, _ = _session()
    m = cell.motion
    m.protect = False  # only the bookkeeping here
    pushes = lambda n: GripperForce(0.0, [0.0, 0.0, n, 0.0, 0.0, n])  # pitch channels: horizontal
    outer = m.open_peaks()
    m._watch(pushes(1.0), ArmPose())
    inner = m.open_peaks()
    m._watch(pushes(0.25), ArmPose())
    assert m.close_peaks(inner) is inner and m._windows == [outer]
    m._watch(pushes(0.5), ArmPose())
    m.close_peaks(outer)
    assert 0 < inner.horizontal_force_n < outer.horizontal_force_n == m.peak_horizontal_force_n
    assert isinstance(inner, PeakWindow) and m._windows == []


def test_looking_at_a_point_needs_a_calibrated_camera():
    cell, _ = _session()
    with pytest.raises(ConfigError, match="not calibrated"):
        cell.look_at((0.2, 0.2))
