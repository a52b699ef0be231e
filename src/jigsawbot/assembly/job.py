"""The jobs: calibrate -> scan -> centre over each piece -> SHAPE/CORNER/MATCH -> for each
piece to place: pick -> carry -> nest by force -> release.

Each job is composed on one `Workcell` session (the hardware protocols, the motion layer
and the cell's drawing, `CellDrawing`) and nothing else: every decision comes from the
camera and the fingers. `TwoPieceJob` is the paper's experiment (one piece carries a
handle and is placed against the one that does not); `AssemblyJob` makes the session and
runs either job on it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from jigsawbot.assembly.insertion import AssemblyConfig, AssemblyLog, SeamInsertion
from jigsawbot.assembly.perception import CentredView, ScanReport
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.assembly.vocabulary import Phase
from jigsawbot.assembly.workcell import Workcell, perceive_all
from jigsawbot.errors import (
    ConfigError,
    HardwareError,
    JigsawbotError,
    VisionError,
)
from jigsawbot.hardware import Camera, CellDrawing, ForceSensors, Gripper, Robot
from jigsawbot.vision.calibration import CalibrationResult
from jigsawbot.vision.match import TableMatch
from jigsawbot.vision.overlay import draw_features
from jigsawbot.vision.table import plan_on_table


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
class TwoPieceResult:
    """What the two-piece job saw and did. Nothing here comes from the simulator's truth."""

    calibration: CalibrationResult | None = None
    scan: ScanReport | None = None
    views: list[CentredView] = field(default_factory=list)
    match: TableMatch | None = None
    plan: MatePlan | None = None
    """Vision's solution, before any injected error."""
    used_plan: MatePlan | None = None
    """The solution the robot used (with the injected error)."""
    features: list = field(default_factory=list)
    """CORNER's features of every centred view in square pixels (`AssemblyJob.perceive_all`)."""
    moving_side_kind: str | None = None
    """The kind of the moving piece's matched side as vision saw it: "tab" or "blank"."""
    log: AssemblyLog | None = None
    failure_reason: str | None = None
    message: str = ""
    images: dict[str, np.ndarray] = field(default_factory=dict)


JobResult = TwoPieceResult
"""The two-piece job's result, by its older name."""


def _fail(result, exc: JigsawbotError) -> None:
    result.failure_reason = getattr(exc, "reason", type(exc).__name__)
    result.message = str(exc)


class TwoPieceJob:
    """The paper's experiment on a `Workcell`: one piece carries a handle and is nested
    against the one that does not."""

    def __init__(self, cell: Workcell, config: JobConfig = JobConfig()):
        self.cell = cell
        self.config = config

    def run(self, assemble: bool = True) -> TwoPieceResult:
        """Perceive, then (with `assemble`) place the moving piece. Errors a run can meet
        (no piece found, a failed insertion, a hardware error) end up in the result, not raised."""
        result = TwoPieceResult()
        self.cell.motion.tare()  # offset compensation before the first move, so the protective stop means something
        try:
            self.perceive(result)
            if assemble:
                self._place(result)
        except HardwareError as exc:
            _fail(result, exc)
            self.cell.stop_after(exc, result)
        except JigsawbotError as exc:
            _fail(result, exc)
        return result

    def perceive(self, result: TwoPieceResult) -> None:
        """Section 3 on the cell: locate the pieces, tell the moving piece by its handle,
        SHAPE/CORNER/MATCH, and the plan in table coordinates."""
        cell = self.cell
        found = cell.locate_pieces(self.config.scan_downsample, self.config.measure_scan_speedup)
        result.calibration, result.scan, result.views = found.calibration, found.scan, found.views
        cam = found.calibration.camera
        movers = [v for v in result.views if v.has_handle]
        still = [v for v in result.views if not v.has_handle]
        if len(movers) != 1 or len(still) != 1:
            raise VisionError(f"expected one piece with a handle and one without, saw {len(movers)} with and {len(still)} without")
        cell.motion.phase = Phase.MATCH
        plan, tm = plan_on_table(still[0].image, still[0].arm_xy, movers[0].image, movers[0].arm_xy, cam,
                                 clearance_m=cell.drawing.clearance_m)
        result.plan, result.match = plan, tm
        best = tm.result.best
        result.moving_side_kind = tm.b.sides[best.side_b].kind.value
        result.images = {
            "piece-1.png": still[0].image,
            "piece-2.png": movers[0].image,
            "overlay-1.png": draw_features(still[0].image, tm.a, highlight_side=best.side_a),
            "overlay-2.png": draw_features(movers[0].image, tm.b, highlight_side=best.side_b),
        }

    def _place(self, result: TwoPieceResult) -> None:
        cell, err = self.cell, self.config.error
        used = result.plan.with_errors(err.rotation_rad, np.asarray(err.translation_xy_m, float))
        result.used_plan = used
        cell.progress(f"assembling: nesting a {result.moving_side_kind} over its mate")
        insertion = SeamInsertion(cell.robot, cell.gripper, cell.drawing, self.config.assembly, cell.motion)
        result.log = insertion.run(used)
        result.failure_reason = result.log.failure_reason
        result.message = result.log.message


class AssemblyJob:
    """A session on a cell given only its hardware and its drawing, and the jobs composed
    on it: `run` (the two-piece job), `run_puzzle` (the whole puzzle)."""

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
        self.cell = Workcell(robot, gripper, camera, sensors, drawing, config.assembly, progress)
        self.config = config

    @property
    def motion(self):
        return self.cell.motion

    @property
    def drawing(self) -> CellDrawing:
        return self.cell.drawing

    def nominal_camera(self):
        """The camera mount's drawing as eq. (2)-(3)'s parameters (`Workcell.nominal_camera`)."""
        return self.cell.nominal_camera()

    @property
    def history(self):
        """The force history of the whole job (`ForceHistory`)."""
        return self.cell.history

    def run(self, assemble: bool = True) -> TwoPieceResult:
        """The two-piece job (`TwoPieceJob.run`)."""
        return TwoPieceJob(self.cell, self.config).run(assemble)

    def run_puzzle(self, config, on_placed=None, on_record=None):
        """The whole puzzle (`jigsawbot.assembly.puzzle_job.PuzzleJob`): see every piece,
        solve the layout, nest the pieces one by one. `config`: a `PuzzleJobConfig` (the
        grid). Returns a `PuzzleResult`."""
        from jigsawbot.assembly.puzzle_job import PuzzleJob

        return PuzzleJob(self.cell, self.config, config, on_placed, on_record).run()

    def perceive(self, result: TwoPieceResult) -> None:
        TwoPieceJob(self.cell, self.config).perceive(result)

    def perceive_all(self, result) -> None:
        """`jigsawbot.assembly.workcell.perceive_all` on this session."""
        perceive_all(self.cell, result, self.config.scan_downsample, self.config.measure_scan_speedup)


def with_injected_error(config: JobConfig, rotation_rad: float, translation_xy_m) -> JobConfig:
    """`config` with the paper's known error (eq. 25) set."""
    return dataclasses.replace(config, error=InjectedError(float(rotation_rad), tuple(float(v) for v in translation_xy_m)))
