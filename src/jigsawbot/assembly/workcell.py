"""One work-cell session, which every job composes: the hardware, the motion layer (one
force history and one protective stop for the whole session), the cell's drawing, and,
once calibrated, the camera model with a public way to look at a table point.

The two-piece job (`jigsawbot.assembly.job.TwoPieceJob`) and the whole-puzzle job
(`jigsawbot.assembly.puzzle_job.PuzzleJob`) each hold a `Workcell` and use only its
public methods: neither reaches into the other, nor into the session's internals.
"""

from __future__ import annotations

import dataclasses

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from jigsawbot import paper
from jigsawbot.assembly.config import AssemblyConfig
from jigsawbot.assembly.forces import ForceMonitor
from jigsawbot.assembly.motion import ForceHistory, Motion
from jigsawbot.assembly.perception import (
    CentredView,
    Perception,
    ScanConfig,
    ScanReport,
    calibrate_camera,
)
from jigsawbot.assembly.vocabulary import Phase
from jigsawbot.errors import CommunicationLost, ConfigError, HardwareError
from jigsawbot.hardware import Camera, CellDrawing, ForceSensors, Gripper, Robot
from jigsawbot.vision.calibration import CalibrationResult
from jigsawbot.vision.table import square_features


def _quiet(message: str) -> None:
    pass


@dataclass(frozen=True)
class Located:
    """What `Workcell.locate_pieces` found: the calibration, the scan and one centred view
    of every piece."""

    calibration: CalibrationResult
    scan: ScanReport
    views: list[CentredView]


class Workcell:
    """The session (see the module docstring). `progress(message)` is told what the
    session is doing, in words."""

    def __init__(
        self,
        robot: Robot,
        gripper: Gripper,
        camera: Camera,
        sensors: ForceSensors,
        drawing: CellDrawing,
        assembly: AssemblyConfig = AssemblyConfig(),
        progress: Callable[[str], None] | None = None,
    ):
        self.robot = robot
        self.gripper = gripper
        self.camera = camera
        self.drawing = drawing
        self.progress = progress or _quiet
        self.motion = Motion(robot, ForceMonitor(sensors, assembly.sensors), assembly.motion)
        self.calibration: CalibrationResult | None = None
        """The camera's calibration, once `calibrate` (or `locate_pieces`) has run."""
        self._perception: Perception | None = None

    @property
    def history(self) -> ForceHistory:
        """The force history of the whole session."""
        return self.motion.history

    def nominal_camera(self) -> paper.CameraModel:
        """The camera mount's drawing as eq. (2)-(3)'s parameters (before calibration)."""
        c = self.drawing.camera
        return paper.CameraModel(projection=c.projection_m_per_px, xscale=c.xscale, x_offset=c.x_offset_m, y_offset=c.y_offset_m)

    @property
    def camera_model(self) -> paper.CameraModel:
        """The calibrated camera model."""
        if self.calibration is None:
            raise ConfigError("the camera is not calibrated yet: call Workcell.calibrate() first")
        return self.calibration.camera

    def calibrate(self) -> CalibrationResult:
        """Calibrate the camera on the surveyed target (eq. 2-3)."""
        self.progress("calibrating the camera")
        self.motion.phase = Phase.CALIBRATE
        self.calibration = calibrate_camera(self.robot, self.camera, self.motion, self.nominal_camera(),
                                            self.drawing.calibration_target_xy_m)
        return self.calibration

    def locate_pieces(self, scan_downsample: int = 4, measure_speedup: bool = False) -> Located:
        """Calibrate, scan the staging area on compressed images (`scan_downsample` each
        side), and centre the camera over every piece found."""
        calibration = self.calibrate()
        d = self.drawing
        self.progress("scanning the table")
        self.motion.phase = Phase.SCAN
        scan_config = ScanConfig(d.staging_min_m, d.staging_max_m, downsample=scan_downsample, measure_speedup=measure_speedup)
        self._perception = Perception(self.robot, self.camera, self.motion, calibration.camera, scan_config)
        scan = self._perception.scan()
        self.progress(f"found {len(scan.sightings)} pieces; centring over each")
        self.motion.phase = Phase.CENTRE
        views = self._perception.centre_over_each(scan.sightings)
        return Located(calibration, scan, views)

    def look_at(self, xy) -> tuple[float, float]:
        """Move the camera over table point `xy` (m) and let the arm settle; returns the arm
        x, y the next image is taken from (for eq. 2-3)."""
        if self._perception is None:
            self._perception = Perception(self.robot, self.camera, self.motion, self.camera_model,
                                          ScanConfig(self.drawing.staging_min_m, self.drawing.staging_max_m))
        return self._perception.look_at(xy)

    def stop_after(self, exc: HardwareError, result) -> None:
        """After a hardware error: halt the arm if the link still answers, noting in
        `result.message` if that failed too. (A driver raises only the `HardwareError`
        family; anything else is a bug and is not caught.)"""
        if isinstance(exc, CommunicationLost):
            return
        try:
            self.robot.stop()
        except HardwareError as again:
            result.message += f" (stopping the arm failed too: {again})"

    def back_off(self, rise_m: float, wait_s: float = 1.0) -> str:
        """After an internal error: stop the arm, then raise it by `rise_m` (within its
        limits) where it stands, best effort. Returns what happened, in words."""
        try:
            self.robot.stop()
            now = self.robot.measured()
            upper = self.robot.limits()[1]
            self.robot.command(dataclasses.replace(now, z=min(now.z + rise_m, upper.z)))
            self.robot.wait(wait_s)
            return f"the arm stopped and backed off {rise_m * 1e3:.0f} mm"
        except Exception as again:  # noqa: BLE001 - the run's files matter more than the arm's last move
            return f"backing the arm off failed too ({type(again).__name__}: {again})"

    def look(self, xy) -> tuple[np.ndarray, tuple[float, float]]:
        """`look_at(xy)`, then one image: (image, arm x, y it was taken from)."""
        arm = self.look_at(xy)
        return self.camera.capture(), arm


def perceive_all(cell: Workcell, result, scan_downsample: int = 4, measure_speedup: bool = False) -> None:
    """Locate every piece and run SHAPE/CORNER on each, in one isotropic scale (the first
    steps of a whole puzzle's job, any number of pieces); fills `result`'s calibration,
    scan, views and features."""
    found = cell.locate_pieces(scan_downsample, measure_speedup)
    result.calibration, result.scan, result.views = found.calibration, found.scan, found.views
    result.features = [square_features(v.image, found.calibration.camera) for v in found.views]
