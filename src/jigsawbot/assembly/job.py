"""The job: calibrate -> scan -> centre over each piece -> SHAPE/CORNER/MATCH -> for each
piece to place: pick -> carry -> nest by force -> release.

`AssemblyJob` holds the hardware protocols and the cell's drawing (`CellDrawing`) and
nothing else: every decision comes from the camera and the fingers. Two pieces is the
case N = 2: one piece carries a handle and is placed against the one that does not.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from jigsawbot import paper
from jigsawbot.assembly.forces import ForceMonitor
from jigsawbot.assembly.insertion import AssemblyConfig, AssemblyLog, SeamInsertion
from jigsawbot.assembly.motion import Motion
from jigsawbot.assembly.perception import (
    CentredView,
    Perception,
    ScanConfig,
    ScanReport,
    calibrate_camera,
    isotropic_features,
    plan_from_views,
)
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.errors import CommunicationLost, ConfigError, HardwareError, JigsawbotError, VisionError
from jigsawbot.hardware import Camera, CellDrawing, ForceSensors, Gripper, Robot
from jigsawbot.vision.calibration import CalibrationResult
from jigsawbot.vision.match import TableMatch
from jigsawbot.vision.overlay import draw_features


@dataclass(frozen=True)
class InjectedError:
    """A known error added to vision's solution before the robot uses it, as in the
    paper's experiment (eq. 25): a rotation (rad) and a translation of the target (m)."""

    rotation_rad: float = 0.0
    translation_xy_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        values = (self.rotation_rad, *self.translation_xy_m)
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"InjectedError must be finite, got rotation {self.rotation_rad} rad, translation {self.translation_xy_m} m")


@dataclass(frozen=True)
class JobConfig:
    assembly: AssemblyConfig = AssemblyConfig()
    error: InjectedError = InjectedError()
    scan_downsample: int = 4
    """Compression of the scan images (each side): 16x fewer pixels (Section 3.2)."""
    measure_scan_speedup: bool = False
    """Time the scan at full resolution too (`ScanConfig.measure_speedup`)."""


@dataclass
class JobResult:
    """What the job saw and did. Nothing here comes from the simulator's truth."""

    calibration: CalibrationResult | None = None
    scan: ScanReport | None = None
    views: list[CentredView] = field(default_factory=list)
    match: TableMatch | None = None
    plan: MatePlan | None = None
    """Vision's solution, before any injected error."""
    used_plan: MatePlan | None = None
    """The solution the robot used (with the injected error)."""
    features: list = field(default_factory=list)
    """CORNER's features of every centred view in square pixels (`perceive_all`)."""
    moving_side_kind: str | None = None
    """The kind of the moving piece's matched side as vision saw it: "tab" or "blank"."""
    log: AssemblyLog | None = None
    solution: object | None = None
    """The whole puzzle's solved layout (`jigsawbot.solve.Solution`)."""
    puzzle_plan: list = field(default_factory=list)
    """The whole puzzle's slots in placement order (`puzzle_job.SlotPlan`)."""
    pieces: list = field(default_factory=list)
    """What the whole-puzzle job did with each piece (`puzzle_job.PieceRecord`)."""
    failure_reason: str | None = None
    message: str = ""
    images: dict[str, np.ndarray] = field(default_factory=dict)


class AssemblyJob:
    """Runs the whole job on a cell given only its hardware and its drawing."""

    def __init__(
        self,
        robot: Robot,
        gripper: Gripper,
        camera: Camera,
        sensors: ForceSensors,
        drawing: CellDrawing,
        config: JobConfig = JobConfig(),
        progress: Callable[[str], None] | None = None,
    ):
        self.robot = robot
        self.gripper = gripper
        self.camera = camera
        self.drawing = drawing
        self.config = config
        self._progress = progress or (lambda msg: None)
        self.motion = Motion(robot, ForceMonitor(sensors, config.assembly.sensors), config.assembly.motion)

    @property
    def history(self):
        """The force history of the whole job (`ForceHistory`)."""
        return self.motion.history

    def nominal_camera(self) -> paper.CameraModel:
        c = self.drawing.camera
        return paper.CameraModel(projection=c.projection_m_per_px, xscale=c.xscale, x_offset=c.x_offset_m, y_offset=c.y_offset_m)

    def run(self, assemble: bool = True) -> JobResult:
        """Perceive, then (with `assemble`) place the moving piece. Errors a run can meet
        (no piece found, a failed insertion) end up in the result, not raised."""
        result = JobResult()
        self.motion.tare()  # offset compensation before the first move, so the protective stop means something
        try:
            self.perceive(result)
            if assemble:
                self._place(result)
        except HardwareError as exc:
            result.failure_reason, result.message = exc.reason, str(exc)
            self._stop_after(exc, result)
        except JigsawbotError as exc:
            result.failure_reason = getattr(exc, "reason", type(exc).__name__)
            result.message = str(exc)
        return result

    def _stop_after(self, exc: HardwareError, result: JobResult) -> None:
        """After a hardware error: halt the arm if the link still answers (a driver raises
        only the `HardwareError` family; anything else is a bug and is not caught)."""
        if isinstance(exc, CommunicationLost):
            return
        try:
            self.robot.stop()
        except HardwareError as again:
            result.message += f" (stopping the arm failed too: {again})"

    def run_puzzle(self, config, on_placed=None) -> JobResult:
        """The whole puzzle (`jigsawbot.assembly.puzzle_job.PuzzleAssembly`): see every
        piece, solve the layout, nest the pieces one by one. `config`: a
        `PuzzleJobConfig` (the grid)."""
        from jigsawbot.assembly.puzzle_job import PuzzleAssembly

        result = JobResult()
        self.motion.tare()
        try:
            PuzzleAssembly(self, config, on_placed).run(result)
        except HardwareError as exc:
            result.failure_reason, result.message = exc.reason, str(exc)
            self._stop_after(exc, result)
        return result

    # -- seeing --------------------------------------------------------------------------

    def _locate_pieces(self, result: JobResult) -> paper.CameraModel:
        """Calibrate the camera on the surveyed target, scan the staging area on compressed
        images and centre over every piece found; returns the calibrated camera."""
        d = self.drawing
        self._progress("calibrating the camera")
        self.motion.phase = "calibrate"
        result.calibration = calibrate_camera(self.robot, self.camera, self.motion, self.nominal_camera(), d.calibration_target_xy_m)
        cam = result.calibration.camera
        self._progress("scanning the table")
        self.motion.phase = "scan"
        scan = ScanConfig(d.staging_min_m, d.staging_max_m, downsample=self.config.scan_downsample, measure_speedup=self.config.measure_scan_speedup)
        perception = Perception(self.robot, self.camera, self.motion, cam, scan)
        result.scan = perception.scan()
        self._progress(f"found {len(result.scan.sightings)} pieces; centring over each")
        self.motion.phase = "centre"
        result.views = perception.centre_over_each(result.scan.sightings)
        return cam

    def perceive(self, result: JobResult) -> None:
        """Section 3 on the cell: locate the pieces (`_locate_pieces`), tell the moving
        piece by its handle, SHAPE/CORNER/MATCH, and the plan in table coordinates."""
        cam = self._locate_pieces(result)
        movers = [v for v in result.views if v.has_handle]
        still = [v for v in result.views if not v.has_handle]
        if len(movers) != 1 or len(still) != 1:
            raise VisionError(f"expected one piece with a handle and one without, saw {len(movers)} with and {len(still)} without")
        self.motion.phase = "match"
        plan, tm = plan_from_views(still[0], movers[0], cam, clearance_m=self.drawing.clearance_m)
        result.plan, result.match = plan, tm
        best = tm.result.best
        result.moving_side_kind = tm.b.sides[best.side_b].kind.value
        result.images = {
            "piece-1.png": still[0].image,
            "piece-2.png": movers[0].image,
            "overlay-1.png": draw_features(still[0].image, tm.a, highlight_side=best.side_a),
            "overlay-2.png": draw_features(movers[0].image, tm.b, highlight_side=best.side_b),
        }

    def perceive_all(self, result: JobResult) -> None:
        """Locate every piece and run SHAPE/CORNER on each, in one isotropic scale (the
        first steps of a whole puzzle's job, any number of pieces)."""
        cam = self._locate_pieces(result)
        result.features = [isotropic_features(v, cam) for v in result.views]

    # -- placing -------------------------------------------------------------------------

    def _place(self, result: JobResult) -> None:
        err = self.config.error
        used = result.plan.with_errors(err.rotation_rad, np.asarray(err.translation_xy_m, float))
        result.used_plan = used
        self._progress(f"assembling: nesting a {result.moving_side_kind} over its mate")
        insertion = SeamInsertion(self.robot, self.gripper, self.drawing, self.config.assembly, self.motion)
        result.log = insertion.run(used)
        result.failure_reason = result.log.failure_reason
        result.message = result.log.message


def with_injected_error(config: JobConfig, rotation_rad: float, translation_xy_m) -> JobConfig:
    """`config` with the paper's known error (eq. 25) set."""
    return dataclasses.replace(config, error=InjectedError(float(rotation_rad), tuple(float(v) for v in translation_xy_m)))
