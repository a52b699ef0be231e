"""The whole puzzle (the paper's future work): every piece of an R x C puzzle lies
scattered on the staging area, each with its handle; the robot finds and sees them all,
solves the layout from their shapes alone (`jigsawbot.solve`), and nests them one by one
into the assembly area, each by force into the one or two neighbours placed before it.

Steps (`PuzzleJob.run`, on a `jigsawbot.assembly.workcell.Workcell`):

1. See: calibrate, scan, centre over each piece, SHAPE/CORNER in one isotropic scale
   (`workcell.perceive_all`); every piece's outline and sides in table coordinates
   (`jigsawbot.vision.table.SeenPiece`).
2. Solve the layout (`solve_layout`) and plan the assembly (`plan_assembly`): the slots
   row by row from a corner, so each new piece meets one placed neighbour (the first row
   and column) or an L-shaped pocket of two; every planned pose chained from the
   neighbours' side fits, the whole set turned a quarter turn at a time and shifted to
   fit the assembly area.
3. For each slot: re-observe the placed neighbours by fitting their known outlines to a
   fresh image (`jigsawbot.vision.track`: the assembled block is one blob), fit the
   moving piece's sides onto the neighbours' sides *as they are* (MATCH's side fit, both
   seams at once in a pocket), and nest it with `SeamInsertion` (the paper's raw
   positioning, transition and fine assembly along the first seam; in a pocket the
   final centring stands off the second seam too). The first piece is set down free.
4. Recover: a failed insertion puts the piece back on its staging place, re-observes it
   and tries again, up to `PuzzleJobConfig.attempts`; then the piece is set aside (left
   on the staging area) and reported, and the job goes on.

Every decision comes from the camera and the fingers: nothing here knows the truth.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import shapely
from scipy.spatial import cKDTree

from jigsawbot.assembly.grasp import release
from jigsawbot.assembly.insertion import AssemblyLog, FreePlacement, SeamInsertion
from jigsawbot.assembly.perception import CentredView, ScanReport
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.assembly.vocabulary import FailureReason, Phase, Strategy
from jigsawbot.assembly.workcell import Workcell, perceive_all
from jigsawbot.errors import ConfigError, HardwareError, JigsawbotError, VisionError
from jigsawbot.frames import Pose2, rot2
from jigsawbot.vision.calibration import CalibrationResult
from jigsawbot.vision.match import PlaneFrame, cut_line, fit_reversed_sides
from jigsawbot.vision.shape import trace_regions
from jigsawbot.vision.table import SeenPiece, plan_for_move, seen_on_table
from jigsawbot.vision.track import fit_outline, refine_outline_fit

if TYPE_CHECKING:
    from jigsawbot.solve import Solution

UP, LEFT, DOWN, RIGHT = 0, 1, 2, 3
"""Directions in the layout (`jigsawbot.solve.layout`): a piece's side k faces direction
(k + rot) % 4."""


@dataclass(frozen=True)
class SlotPlan:
    """One slot of the plan: the piece (index into the job's views) that goes into
    `slot` (row, col), its neighbours already placed when it comes, and its planned
    motion from where it lies to where it goes (`pose`, table frame)."""

    slot: tuple[int, int]
    piece: int
    rot: int
    neighbours: tuple[tuple[int, int], ...]
    pose: Pose2


def facing(rot: int, direction: int) -> int:
    """The side of a piece with quarter turns `rot` that faces `direction` in the layout."""
    return (direction - rot) % 4


STEP = {UP: (-1, 0), LEFT: (0, -1), DOWN: (1, 0), RIGHT: (0, 1)}
"""Row/column step to the neighbour in each direction."""


def placed_neighbours(slot, placed) -> list[tuple[int, tuple[int, int]]]:
    """(direction, slot) of every neighbour of `slot` in `placed`, up and left first:
    the placement order's own neighbours, then those a deferred piece may find."""
    r, c = slot
    return [(d, (r + STEP[d][0], c + STEP[d][1])) for d in (UP, LEFT, DOWN, RIGHT) if (r + STEP[d][0], c + STEP[d][1]) in placed]


def _seam_pairs(moving: SeenPiece, rot: int, slot, placed: dict, rots: dict, clearance_m: float, only=None):
    """(neighbour's side, moving piece's side) cut lines for each placed neighbour of
    `slot` (or those in `only`), and which directions they lie in."""
    pairs, dirs = [], []
    for d, nb in placed_neighbours(slot, placed):
        if only is not None and nb not in only:
            continue
        a = placed[nb].sides_m[facing(rots[nb], (d + 2) % 4)]
        b = moving.sides_m[facing(rot, d)]
        pairs.append((cut_line(a, clearance_m), cut_line(b, clearance_m)))
        dirs.append(d)
    return pairs, dirs


def _free_move_plan(piece: SeenPiece, pose: Pose2) -> MatePlan:
    """The `MatePlan` of a free move (`FreePlacement`: no seam) of `piece` by `pose`: its
    side 0 and that side's own landing point only orient the grasp."""
    return plan_for_move(piece, pose, 0, pose.apply(piece.side_centre(0)[None])[0])


def plan_assembly(
    pieces: list[SeenPiece], layout, rotation_deg, clearance_m: float, area_min, area_max
) -> list[SlotPlan]:
    """The slots in placement order (row by row from slot (0, 0)) with every piece's
    planned pose: the first turned into the layout about its centre, each next one fitted
    onto its planned neighbours' sides (MATCH's side fit), the whole set then turned a
    quarter turn at a time and shifted so that it sits in the middle of the assembly
    area. Raises `ConfigError` if the solved puzzle does not fit the area."""
    rots = {(r, c): layout.rot[r][c] for r in range(layout.rows) for c in range(layout.cols) if layout.grid[r][c] is not None}
    slots = sorted(rots)
    if not slots:
        raise VisionError("the layout places no piece")
    poses: dict[tuple[int, int], Pose2] = {}
    planned: dict[tuple[int, int], SeenPiece] = {}
    pitch = float(np.median([np.linalg.norm(s[-1] - s[0]) for p in pieces for s in p.sides_m]))
    for slot in slots:
        p = pieces[layout.grid[slot[0]][slot[1]]]
        pairs, _ = _seam_pairs(p, rots[slot], slot, planned, rots, clearance_m)
        if pairs:
            pose, _ = fit_reversed_sides(pairs)
        else:
            # The first piece (or one cut off from the rest by empty slots): turned into
            # the layout about its centre, its centre one pitch per slot from the first's.
            turn = Pose2(0.0, 0.0, math.radians(rotation_deg[p.index]))
            at = turn.apply(p.centroid_m[None])[0]
            goal = p.centroid_m
            if poses:
                first = slots[0]
                ref = planned[first].centroid_m
                down = planned[first].side_normal(facing(rots[first], DOWN))
                right = planned[first].side_normal(facing(rots[first], RIGHT))
                goal = ref + pitch * ((slot[0] - first[0]) * down + (slot[1] - first[1]) * right)
            pose = Pose2(*(goal - at), turn.theta)
        poses[slot] = pose
        planned[slot] = p.moved(pose)
    # Fit the whole into the assembly area: a quarter turn at a time about its centre,
    # the first turn that fits (none preferred), centred in the area.
    outline = shapely.MultiPolygon([shapely.Polygon(planned[s].outline_m) for s in slots]).convex_hull
    (x0, y0), (x1, y1) = area_min, area_max
    centre_area = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    c = np.array(outline.centroid.coords[0])
    for k in (0, 1, 3, 2):
        turn = Pose2(0.0, 0.0, k * math.pi / 2)
        shift = centre_area - turn.apply(c[None])[0]
        whole = Pose2(float(shift[0]), float(shift[1]), turn.theta)
        box = shapely.Polygon(whole.apply(np.asarray(outline.exterior.coords))).bounds
        if box[0] >= x0 and box[1] >= y0 and box[2] <= x1 and box[3] <= y1:
            break
    else:
        w, h = outline.bounds[2] - outline.bounds[0], outline.bounds[3] - outline.bounds[1]
        raise ConfigError(
            f"the solved puzzle measures {w * 1e3:.0f} x {h * 1e3:.0f} mm, more than the assembly area "
            f"{(x1 - x0) * 1e3:.0f} x {(y1 - y0) * 1e3:.0f} mm in either orientation"
        )
    out = []
    placed_before: set[tuple[int, int]] = set()
    for slot in slots:
        r, c_ = slot
        nbs = tuple(nb for nb in ((r - 1, c_), (r, c_ - 1)) if nb in placed_before)
        out.append(SlotPlan(slot, layout.grid[r][c_], rots[slot], nbs, whole.compose(poses[slot])))
        placed_before.add(slot)
    return out


LONG_ROW = 5
"""Rows or columns of this many pieces or more get the drift control in position
(`PuzzleJobConfig.hold_xy_to_plan`); choice: between the 3 x 3 where it costs and the
6 x 6 where it pays (4 x 4 and 5 x 5 not measured either way)."""


@dataclass(frozen=True)
class PuzzleJobConfig:
    rows: int
    cols: int
    attempts: int = 2
    """Insertions tried per piece (each after re-observing) before it is set aside."""
    fit_rms_max_m: float = 0.4e-3
    """A re-observation whose outline fit is worse than this did not find the piece."""
    fit_matched_min: float = 0.5
    """... or that finds less than this fraction of the side facing the new piece on the
    image's boundary (the block's other seams need not show)."""
    side_match_factor: float = 1.5
    """Choice: a point of that side counts as found within this many `fit_rms_max_m` of
    the image's outline."""
    handle_clearance_m: float = 0.008
    """Choice: how far a held piece's lowest point stays above the other pieces' handles
    on free moves (every piece here carries one)."""
    hold_yaw_to_plan: bool = True
    """Drift control: turn each nested piece towards the yaw the plan gives it, as the
    whole block now lies (`PuzzleJob._yaw_trim`), instead of leaving it parallel to the
    neighbour it was nested against (which passes every neighbour's turn on down a row)."""
    put_back_moved: bool = True
    """A neighbour found moved beyond the clearance (its centre, or its seam's ends by a
    turn) from where the job left it is lifted and set down there again before the next
    piece goes in (`PuzzleJob._set_back`), instead of being followed."""
    yaw_trim_max_rad: float = math.radians(0.5)
    """Choice: the largest such turn. At 20 mm from the piece's centre it moves the seam
    by 0.17 mm, a fifth of the paper's clearance."""
    block_fit_turns: bool | None = None
    """Drift control: whether the block as it now lies (`PuzzleJob._block_fit`) takes the
    turn of a rigid fit of all the placed outlines (True), or the median of the pieces'
    own turns (False; see there). None: True below `LONG_ROW` pieces a row and column,
    False from there, with `hold_xy_to_plan`."""
    hold_xy_to_plan: bool | None = None
    """Drift control: shift each nested piece's stand-offs (and, on one seam, its centre
    between the concavity's walls) towards where the plan puts it in the block as the
    block now lies (`PuzzleJob._xy_trim`), instead of one clearance off its neighbours
    as they are, which passes each seam's few hundredths of a millimetre on down a row.
    None: on from `LONG_ROW` rows or columns. Choice, measured: it pays where rows are
    long enough for the offsets to add up (6 x 6 without error 150 -> 174 of 180 pieces
    in tolerance over five seeds; 10 x 10 67 -> 70 and 83 of 100), and costs on a 3 x 3
    with error injected at every placement (3 deg + 1.5 mm: 9 / 10 whole without it,
    4-6 / 10 with it; `docs/puzzle.md`, "Holding the block to the plan")."""
    xy_trim_max_m: float = 0.2e-3
    """Choice: the largest such shift, a quarter of the paper's clearance: the seam's gap
    stays at least 0.56 mm."""

    def __post_init__(self):
        if self.rows < 1 or self.cols < 1 or self.rows * self.cols < 2:
            raise ConfigError(f"a puzzle needs at least 2 pieces, got a {self.rows} x {self.cols} grid")
        if self.attempts < 1:
            raise ConfigError(f"PuzzleJobConfig.attempts must be at least 1, got {self.attempts}")
        long_rows = max(self.rows, self.cols) >= LONG_ROW
        if self.hold_xy_to_plan is None:
            object.__setattr__(self, "hold_xy_to_plan", long_rows)
        if self.block_fit_turns is None:
            object.__setattr__(self, "block_fit_turns", not long_rows)


@dataclass
class PieceRecord:
    """What the job did with one piece (all from its own sensing)."""

    piece: int
    slot: tuple[int, int]
    neighbours: tuple[tuple[int, int], ...]
    strategy: Strategy
    success: bool = False
    failure_reason: str | None = None
    message: str = ""
    retries: int = 0
    start_s: float = 0.0
    end_s: float = 0.0
    peak_horizontal_force_n: float = 0.0
    neighbour_shift_mm: dict = field(default_factory=dict)
    """How far each neighbour was found from where the job believed it, mm."""
    neighbour_turn_deg: dict = field(default_factory=dict)
    """... and how far it was found turned, degrees."""
    plan: dict | None = None
    block_turn_deg: float | None = None
    """Drift control: the placed block's rigid turn against the plan, as re-observed."""
    yaw_to_plan_deg: float | None = None
    """... and how far the plan's yaw for this piece was from the pose fitted onto its
    neighbours as they are (the trim asked of the centring, before the limit)."""
    xy_to_plan_mm: list | None = None
    """... and how far (table x, y) the plan's position for it was from that pose, once
    turned by the yaw trim (the shift asked of the centring, before the limit)."""
    logs: list[AssemblyLog] = field(default_factory=list)
    clearance_mm: float = 0.0
    set_back: list[dict] = field(default_factory=list)
    """Neighbours found moved beyond the clearance and set back before this piece went in."""

    def to_dict(self) -> dict:
        return {
            "view": self.piece,
            "slot": list(self.slot),
            "neighbours_at_insertion": [list(s) for s in self.neighbours],
            "strategy": self.strategy,
            "job_success": self.success,
            "failure_reason": self.failure_reason,
            "message": self.message,
            "retries": self.retries,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "peak_horizontal_force_n": self.peak_horizontal_force_n,
            "neighbour_shift_mm": {f"{r},{c}": v for (r, c), v in self.neighbour_shift_mm.items()},
            "neighbour_turn_deg": {f"{r},{c}": v for (r, c), v in self.neighbour_turn_deg.items()},
            "neighbours_moved_beyond_clearance": sorted(f"{r},{c}" for (r, c), v in self.neighbour_shift_mm.items() if v > self.clearance_mm),
            "plan": self.plan,
            "block_turn_deg": self.block_turn_deg,
            "yaw_to_plan_deg": self.yaw_to_plan_deg,
            "xy_to_plan_mm": self.xy_to_plan_mm,
            "neighbours_set_back": self.set_back,
            "elbow_hit": next((lg.elbow_hit for lg in self.logs if lg.elbow_hit), None),
            "phases": [ph for lg in self.logs for ph in lg.to_dict()["phases"]],
            "events": [ev for lg in self.logs for ev in lg.events],
        }


class ReobserveFailed(VisionError):
    """A piece of known shape was not found where the job left it."""

    reason = FailureReason.REOBSERVE_FAILED


@dataclass
class PuzzleResult:
    """What the whole-puzzle job saw and did. Nothing here comes from the simulator's truth."""

    calibration: CalibrationResult | None = None
    scan: ScanReport | None = None
    views: list[CentredView] = field(default_factory=list)
    features: list = field(default_factory=list)
    """CORNER's features of every centred view in square pixels."""
    solution: Solution | None = None
    """The solved layout (`jigsawbot.solve.solve_layout`)."""
    puzzle_plan: list[SlotPlan] = field(default_factory=list)
    """The slots in placement order."""
    pieces: list[PieceRecord] = field(default_factory=list)
    """What the job did with each piece."""
    failure_reason: str | None = None
    message: str = ""


class PuzzleJob:
    """The whole-puzzle job on a `Workcell` (see the module docstring). `job_config` gives
    the assembly's configuration, the injected error and the scan's compression;
    `on_placed(view index, its staging centre)` is called when the job believes a piece
    is in place (the experiment uses it to start watching that piece); `on_record(record,
    pieces planned)` when it is done with a piece, placed or not (a progress bar)."""

    def __init__(self, cell: Workcell, job_config, config: PuzzleJobConfig, on_placed: Callable[[int, np.ndarray], None] | None = None,
                 on_record: Callable[[PieceRecord, int], None] | None = None):
        self.cell = cell
        self.job_config = job_config
        self.config = config
        self._on_placed = on_placed or (lambda k, xy: None)
        self._on_record = on_record or (lambda rec, total: None)
        self._progress = cell.progress
        drawing = cell.drawing
        if drawing.assembly_min_m is None or drawing.assembly_max_m is None:
            raise ConfigError("the cell's drawing has no assembly area: a whole puzzle needs one (config_for_grid)")
        # Every piece here carries a handle, placed ones too: free moves with a piece
        # held must clear the handles' tops, not only the pieces (the two-piece job's
        # stationary piece has none).
        clear = drawing.tool.handle_length_m + config.handle_clearance_m
        self.assembly = job_config.assembly
        """The insertions' configuration: the job's, with the safe height over the handles."""
        if self.assembly.safe_height_m < clear:
            self.assembly = dataclasses.replace(self.assembly, safe_height_m=clear)

    def run(self) -> PuzzleResult:
        """See, solve, plan, place every piece (see the module docstring). A hardware error
        ends the job with its reason (and a stop); anything else a run can meet ends up in
        the result or in a piece's record, not raised."""
        result = PuzzleResult()
        self._current: PieceRecord | None = None
        self.cell.motion.tare()
        try:
            self._run(result)
        except HardwareError as exc:
            result.failure_reason, result.message = exc.reason, str(exc)
            self.cell.stop_after(exc, result)
        except Exception as exc:  # noqa: BLE001 - a bug must not lose the run: see `_internal_error`
            self._internal_error(exc, result)
        return result

    def _internal_error(self, exc: Exception, result: PuzzleResult) -> None:
        """Any other exception is a bug (in jigsawbot, a driver or a library), but a long
        run must not end in a traceback in front of an empty folder: the piece being
        placed is recorded as failed, the arm stops and backs off, and the result says
        `internal_error`, where it was raised, and the pieces placed so far."""
        import logging
        import traceback

        frame = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" (at {frame.filename.rsplit('/', 1)[-1]}:{frame.lineno}, in {frame.name})" if frame else ""
        logging.getLogger("jigsawbot.assembly").debug("internal error", exc_info=exc)
        result.failure_reason = FailureReason.INTERNAL_ERROR
        result.message = f"{type(exc).__name__}: {exc}{where}"
        rec = self._current
        if rec is not None and all(r is not rec for r in result.pieces):
            rec.success, rec.failure_reason, rec.message = False, FailureReason.INTERNAL_ERROR, result.message
            result.pieces.append(rec)
        tried = {r.piece for r in result.pieces}
        for sp in result.puzzle_plan:
            if sp.piece not in tried:
                result.pieces.append(PieceRecord(sp.piece, sp.slot, (), Strategy.NONE, False, FailureReason.NOT_ATTEMPTED,
                                                 "the run stopped before this piece"))
        result.message += "; " + self.cell.back_off(self.assembly.safe_height_m)

    def _run(self, result: PuzzleResult) -> None:
        """Fill `result`: views, features, the solution, the plan and one `PieceRecord` per
        piece. Errors before the first placement end up in `result.failure_reason`; a
        piece that fails is set aside and the job goes on."""
        job, cfg = self.cell, self.config
        try:
            perceive_all(job, result, self.job_config.scan_downsample, self.job_config.measure_scan_speedup)
            cam = result.calibration.camera
            self.cam = cam
            n = len(result.features)
            if n > cfg.rows * cfg.cols:
                raise VisionError(f"the scan found {n} pieces, more than a {cfg.rows} x {cfg.cols} puzzle has")
            from jigsawbot.solve import solve_layout

            self._progress(f"solving the layout of {n} pieces from their shapes")
            job.motion.phase = Phase.SOLVE
            # One calibrated camera at one height sees every piece at one scale, so the
            # photo sets' per-image scale consensus is not needed (nor wanted) here.
            solution = solve_layout(result.features, cfg.rows, cfg.cols, clearance=job.drawing.clearance_m / cam.projection,
                                    image_scales=False)
            result.solution = solution
            self.staged = [seen_on_table(k, f, v.image.shape[0], v.arm_xy, cam, handle_radius_m=job.drawing.tool.handle_radius_m) for k, (f, v) in enumerate(zip(result.features, result.views))]
            d = job.drawing
            result.puzzle_plan = plan_assembly(self.staged, solution.layout, solution.rotation_deg, d.clearance_m, d.assembly_min_m, d.assembly_max_m)
        except JigsawbotError as exc:
            result.failure_reason = getattr(exc, "reason", type(exc).__name__)
            result.message = str(exc)
            return
        self.placed: dict[tuple[int, int], SeenPiece] = {}
        self._first_seen: dict[tuple[int, int], SeenPiece] = {}
        """Each placed piece as first re-observed after its placement: what a later move is measured from."""
        self.rots = {sp.slot: sp.rot for sp in result.puzzle_plan}
        self.planned = {sp.slot: self.staged[sp.piece].moved(sp.pose) for sp in result.puzzle_plan}
        total = len(result.puzzle_plan)
        queue = list(result.puzzle_plan)
        deferred: list[SlotPlan] = []
        k = 0
        while queue:
            sp = queue.pop(0)
            if k > 0 and not placed_neighbours(sp.slot, self.placed) and sp not in deferred:
                # Its neighbours in the plan were set aside: wait until another neighbour
                # is in, rather than set it down free where the plan (not the block) says.
                self._progress(f"slot {sp.slot[0]},{sp.slot[1]}: no placed neighbour yet, deferred")
                deferred.append(sp)
                queue.append(sp)
                continue
            if k > 0 and not placed_neighbours(sp.slot, self.placed):
                rec = PieceRecord(sp.piece, sp.slot, (), Strategy.NONE, False, FailureReason.NO_PLACED_NEIGHBOUR,
                                  "every neighbour of its slot was set aside, so nothing to nest it against")
            else:
                rec = self._place_one(sp, k, total)
            k += 1
            result.pieces.append(rec)
            self._on_record(rec, total)
        for p in solution.layout.unplaced:
            result.pieces.append(PieceRecord(p, (-1, -1), (), Strategy.NONE, False, FailureReason.NOT_IN_LAYOUT, "the solver left it out of the layout"))

    # -- one piece -------------------------------------------------------------------------

    def _place_one(self, sp: SlotPlan, k: int, total: int) -> PieceRecord:
        job, cfg = self.cell, self.config
        around = placed_neighbours(sp.slot, self.placed)
        neighbours = tuple(nb for _, nb in around)
        dirs = [d for d, _ in around]
        pocket = len(dirs) > 1 and any(d != (dirs[0] + 2) % 4 for d in dirs[1:])
        rec = PieceRecord(sp.piece, sp.slot, neighbours, Strategy.FREE if not dirs else Strategy.L_POCKET if pocket else Strategy.ONE_NEIGHBOUR,
                          clearance_mm=job.drawing.clearance_m * 1e3)
        self._current = rec
        rec.start_s = job.robot.time_s()
        peaks = job.motion.open_peaks()
        say = lambda phase: self._progress(f"piece {k + 1} of {total} (slot {sp.slot[0]},{sp.slot[1]}): {phase}")
        for attempt in range(cfg.attempts):
            rec.retries = attempt
            ins = None
            try:
                say("re-observing its neighbours" if neighbours else "placing the first piece")
                plan, pose, n2, trim, shift = self._plan_for(sp, neighbours, rec)
                plan = self._with_error(plan, k)
                rec.plan = plan.to_dict()
                say(f"nesting ({rec.strategy.replace('_', ' ')})")
                kind = FreePlacement if not neighbours else SeamInsertion
                ins = kind(job.robot, job.gripper, job.drawing, self.assembly, job.motion)
                log = ins.run(plan, n2, trim, shift)
                rec.logs.append(log)
                if log.failure_reason is None:
                    rec.success, rec.failure_reason, rec.message = True, None, ""
                    left = self.staged[sp.piece].moved(pose)
                    # The centring turned it on by the trim, about its handle, and
                    # shifted its stand-offs by the shift.
                    self.placed[sp.slot] = left.moved(Pose2.about(left.handle_m, trim)).moved(Pose2(shift[0], shift[1], 0.0))
                    self._on_placed(sp.piece, self.staged[sp.piece].centroid_m)
                    break
                rec.failure_reason, rec.message = log.failure_reason, log.message
            except HardwareError:
                raise  # not this piece's failure: the job stops (`PuzzleJob.run`)
            except JigsawbotError as exc:
                rec.failure_reason = getattr(exc, "reason", type(exc).__name__)
                rec.message = str(exc)
            try:
                # Lift, carry the piece back to its staging place, look at it again.
                say(f"failed ({rec.failure_reason}): putting it back" if ins is not None and ins.seam is not None else f"failed ({rec.failure_reason})")
                self._put_back(sp, ins)
            except HardwareError:
                raise
            except JigsawbotError as exc:
                rec.failure_reason = getattr(exc, "reason", type(exc).__name__)
                rec.message = f"{rec.message}; then putting it back failed: {exc}"
                break
        if not rec.success:
            say(f"set aside after {cfg.attempts} attempt(s): {rec.failure_reason}")
        rec.end_s = job.robot.time_s()
        rec.peak_horizontal_force_n = job.motion.close_peaks(peaks).horizontal_force_n
        return rec

    def _with_error(self, plan: MatePlan, k: int) -> MatePlan:
        """The job's injected error (the paper's eq. 25), the same size for every
        placement and in a direction drawn per piece."""
        err = self.job_config.error
        if err.rotation_rad == 0.0 and err.translation_xy_m == (0.0, 0.0):
            return plan
        size = math.hypot(*err.translation_xy_m)
        a = math.atan2(err.translation_xy_m[1], err.translation_xy_m[0]) + 2.399963 * k  # golden-angle spread per piece
        sign = 1.0 if k % 2 == 0 else -1.0
        return plan.with_errors(sign * err.rotation_rad, (size * math.cos(a), size * math.sin(a)))

    def _plan_for(self, sp: SlotPlan, neighbours, rec: PieceRecord):
        """Re-observe the neighbours, then fit the moving piece's sides onto theirs as
        they are. Returns (plan, staging -> mated pose, second seam's normal or None, the
        yaw trim and the shift (table x, y, m) of the drift control)."""
        moving = self.staged[sp.piece]
        if not neighbours:
            return _free_move_plan(moving, sp.pose), sp.pose, None, 0.0, (0.0, 0.0)
        self._reobserve(neighbours, rec, sp.slot)
        pairs, dirs = _seam_pairs(moving, sp.rot, sp.slot, self.placed, self.rots, self.cell.drawing.clearance_m)
        pose, _ = fit_reversed_sides(pairs)
        # The first seam is the one the paper's moves nest along: the neighbour above
        # when there is one, else the one to the left (a deferred piece: any).
        primary = dirs[0]
        r, c = sp.slot
        stationary_slot = (r + STEP[primary][0], c + STEP[primary][1])
        p2 = self.placed[stationary_slot].side_centre(facing(self.rots[stationary_slot], (primary + 2) % 4))
        plan = plan_for_move(moving, pose, facing(sp.rot, primary), p2)
        # A second seam at right angles makes an L-shaped pocket; one opposite the first
        # (a deferred piece between two) is left to the fit of the target.
        second = [d for d in dirs[1:] if d != (primary + 2) % 4][:1]
        n2 = rot2(pose.theta) @ moving.side_normal(facing(sp.rot, second[0])) if second else None
        fitted = moving.moved(pose)
        block = self._block_fit()  # once a slot: both trims aim at the plan in this block
        trim = self._yaw_trim(sp.slot, fitted, block, rec)
        shift = self._xy_trim(sp.slot, fitted.moved(Pose2.about(fitted.handle_m, trim)), block, rec)
        return plan, pose, n2, trim, shift

    def _block_fit(self, turn: bool | None = None) -> Pose2:
        """The placed block's motion from the plan to where the job now believes its
        pieces are (each re-observed one where it was last seen): a least-squares fit over
        every placed piece's outline, so no one piece's push or turn sets it. Unless
        `PuzzleJobConfig.block_fit_turns` (or `turn`), the block's turn is the median of
        the placed pieces' own turns against the plan (each outline fitted onto its
        planned one), not the fit's: a row whose pieces each sit a little aside of the
        last looks, to a rigid fit of all the outlines, like a turned block, and the
        drift control would follow it; the pieces' own yaws do not show it, and a first
        piece set down turned still turns the block with it."""
        slots = sorted(self.placed)
        src = np.concatenate([self.planned[s].outline_m[::4] for s in slots])
        dst = np.concatenate([self.placed[s].outline_m[::4] for s in slots])
        if self.config.block_fit_turns if turn is None else turn:
            return Pose2.fit(src, dst)
        theta = float(np.median([Pose2.fit(self.planned[s].outline_m[::4], self.placed[s].outline_m[::4]).theta for s in slots]))
        d = dst.mean(axis=0) - rot2(theta) @ src.mean(axis=0)
        return Pose2(float(d[0]), float(d[1]), theta)

    def _yaw_trim(self, slot, fitted: SeenPiece, block: Pose2, rec: PieceRecord) -> float:
        """Drift control: how far to turn the piece, once it is aligned on its seam, so
        that it takes the yaw the plan gives its slot in the block as the block now lies
        (`block`, from `_block_fit`), rather than its neighbour's yaw, turns and all. Both poses are of
        the one piece, so the turn is the fit of one outline onto the other. Limited to
        `PuzzleJobConfig.yaw_trim_max_rad`, which the clearance takes up."""
        if not self.config.hold_yaw_to_plan:
            return 0.0
        want = block.apply(self.planned[slot].outline_m)
        turn = Pose2.fit(fitted.outline_m, want).theta
        # Recorded: the turn a fit free to turn would give (the drift it is kept from following).
        rigid = block if self.config.block_fit_turns else self._block_fit(turn=True)
        rec.block_turn_deg, rec.yaw_to_plan_deg = math.degrees(rigid.theta), math.degrees(turn)
        lim = self.config.yaw_trim_max_rad
        return float(np.clip(turn, -lim, lim))

    def _xy_trim(self, slot, fitted: SeenPiece, block: Pose2, rec: PieceRecord) -> tuple[float, float]:
        """Drift control: how far (table x, y, m) to shift the piece's stand-offs from its
        neighbours so that it lies where the plan puts its slot in the block as the block
        now lies (`block`, from `_block_fit`): the plan's centre less the centre of `fitted` (the piece
        fitted onto its neighbours as they are, turned by the yaw trim). The centring
        applies its components along each seam's normal (and across a single seam); the
        shift is limited to `PuzzleJobConfig.xy_trim_max_m` in length, inside the
        clearance, so the force-found seams still set the piece's place."""
        if not self.config.hold_xy_to_plan:
            return (0.0, 0.0)
        want = block.apply(self.planned[slot].outline_m).mean(axis=0)
        d = want - fitted.outline_m.mean(axis=0)
        rec.xy_to_plan_mm = [float(v) * 1e3 for v in d]
        n = float(np.linalg.norm(d))
        lim = self.config.xy_trim_max_m
        if n > lim:
            d = d * (lim / n)
        return (float(d[0]), float(d[1]))

    def _reobserve(self, neighbours, rec: PieceRecord, slot, set_back: bool = True) -> None:
        """One image centred on each neighbour; its known outline fitted into it
        (`fit_outline`, then `refine_outline_fit`) from where the job believes it is. Most of a placed
        piece's outline may be seams inside the block, so the fit is judged on the side
        that faces `slot`, which must be boundary. A neighbour found away from where it
        was believed is noted, and the new piece follows it as it is; one moved beyond
        the clearance is first set back (`_set_back`) and looked at again."""
        cfg = self.config
        far = []
        for nb in neighbours:
            believed = self.placed[nb]
            # One image a neighbour, its centre on the optical axis, as the staging view
            # that its outline comes from had it: seen off the axis, a piece's walls
            # (as tall as it is thick) show on the sides that face the axis, and the
            # outline fitted to that silhouette turns (`docs/puzzle.md`, "Re-observing
            # the neighbours").
            image, arm = self.cell.look(believed.centroid_m)
            outlines = trace_regions(image, believed.polarity)
            if not outlines:
                raise ReobserveFailed(f"re-observation: nothing in view where the piece in slot {nb} should be")
            seen = PlaneFrame(self.cam, arm).to_plane(np.concatenate(outlines))
            tree = cKDTree(seen)
            fit = fit_outline(believed.outline_m, seen)
            fit = refine_outline_fit(believed.outline_m, seen, fit)
            now = believed.moved(fit.pose)
            d = nb[0] - slot[0], nb[1] - slot[1]
            towards_slot = next(k for k, step in STEP.items() if step == (-d[0], -d[1]))
            dist, _ = tree.query(now.sides_m[facing(self.rots[nb], towards_slot)])
            side_matched = float(np.mean(dist < cfg.fit_rms_max_m * cfg.side_match_factor))
            if fit.rms_m > cfg.fit_rms_max_m or side_matched < cfg.fit_matched_min:
                raise ReobserveFailed(
                    f"re-observation: the piece in slot {nb} was not found (fit {fit.rms_m * 1e3:.2f} mm RMS; "
                    f"{side_matched:.0%} of its side towards slot {tuple(slot)} on the image's boundary)"
                )
            rec.neighbour_shift_mm[nb] = float(np.linalg.norm(now.centroid_m - believed.centroid_m)) * 1e3
            rec.neighbour_turn_deg[nb] = math.degrees(fit.pose.theta)
            # How far the piece's outline moved at worst: its centre, or a seam's end by
            # the turn (half a side from the centre). Against where it was first seen
            # after its placement; at that first sighting, against where the job meant to
            # leave it, less the error the job injected into that placement on purpose
            # (eq. 25), which is not a move.
            reach_m = 0.5 * float(np.median([np.linalg.norm(sd[-1] - sd[0]) for sd in believed.sides_m]))
            ref = self._first_seen.get(nb)
            allow_m = self.cell.drawing.clearance_m
            if ref is None:
                ref, err = believed, self.job_config.error
                allow_m += math.hypot(*err.translation_xy_m) + abs(err.rotation_rad) * reach_m
                self._first_seen[nb] = now
            turn = Pose2.fit(ref.outline_m, now.outline_m).theta
            worst_m = max(float(np.linalg.norm(now.centroid_m - ref.centroid_m)), abs(turn) * reach_m)
            worst_mm = worst_m * 1e3
            if worst_m > allow_m:
                if set_back and cfg.put_back_moved:
                    far.append((nb, ref, now, worst_mm))
                else:
                    self._progress(f"the piece in slot {nb[0]},{nb[1]} was found {worst_mm:.2f} mm from where it was left "
                                   "(more than the clearance); the new piece follows it as it is")
            self.placed[nb] = now
        for nb, believed, now, worst_mm in far:
            self._set_back(nb, now, believed, worst_mm, rec)
        if far:
            self._reobserve(neighbours, rec, slot, set_back=False)

    def _set_back(self, nb, now: SeenPiece, believed: SeenPiece, worst_mm: float, rec: PieceRecord) -> None:
        """A placed piece that an insertion pushed or turned beyond the clearance: lift it
        by its handle and set it down where it was first seen after its placement, or
        where the job left it (`believed`; a guarded lowering, which refuses to land on a
        neighbour), before the next piece is nested against it."""
        job = self.cell
        self._progress(f"the piece in slot {nb[0]},{nb[1]} was found moved {worst_mm:.2f} mm (more than the clearance): "
                       "setting it back where it was left")
        plan = _free_move_plan(now, Pose2.fit(now.outline_m, believed.outline_m))
        put = FreePlacement(job.robot, job.gripper, job.drawing, self.assembly, job.motion)
        log = put.run(plan)
        rec.logs.append(log)
        rec.set_back.append({"slot": list(nb), "moved_mm": worst_mm, "outcome": log.failure_reason or "ok", "message": log.message})
        if log.failure_reason is not None:
            if self._still_held(put):
                # Still held: the set-down met another piece where it was to go (the
                # insertions since took some of that room; 3 x 3 at 3 deg + 1.5 mm, seed 2,
                # slot (1, 0)). Down again where it was found, which it left free, and the
                # new piece follows it as it is; held, the next pick would have carried it off.
                try:
                    put.set_down(now.handle_m, put.seam.grasp.yaw_grasp_rad)
                finally:
                    release(put.ctx)
                self._progress(f"the piece in slot {nb[0]},{nb[1]} could not be set back ({log.failure_reason}): "
                               "set down again where it was found; the new piece follows it as it is")
                self._first_seen[nb] = now
                return
            raise ReobserveFailed(f"setting back the piece in slot {nb} failed: {log.message}")
        self.placed[nb] = self._first_seen[nb] = believed

    def _still_held(self, ins) -> bool:
        """Whether a failed insertion or placement `ins` (or None) left its piece in the
        fingers: it was picked, and they are still closed on a handle."""
        job = self.cell
        return (ins is not None and ins.seam is not None
                and job.gripper.opening_m() < 2 * job.drawing.tool.handle_radius_m + self.assembly.grasp_opening_above_m)

    def _put_back(self, sp: SlotPlan, ins) -> None:
        """After a failed insertion: set the held piece down on its staging place again
        (it is still held as it was picked), then re-observe it there."""
        job = self.cell
        moving = self.staged[sp.piece]
        if self._still_held(ins):
            put = FreePlacement(job.robot, job.gripper, job.drawing, self.assembly, job.motion)
            try:
                put.set_down(moving.handle_m, ins.seam.grasp.yaw_grasp_rad)
            finally:
                release(put.ctx)
        # Re-observe it where it lies now.
        image, arm = job.look(moving.centroid_m)
        seen = PlaneFrame(self.cam, arm).to_plane(np.concatenate(trace_regions(image, moving.polarity) or [np.zeros((0, 2))]))
        if len(seen) == 0:
            raise ReobserveFailed("the piece put back was not found on its staging place")
        fit = fit_outline(moving.outline_m, seen)
        if fit.rms_m > self.config.fit_rms_max_m or fit.matched < self.config.fit_matched_min:
            raise ReobserveFailed("the piece put back was not found on its staging place")
        self.staged[sp.piece] = moving.moved(fit.pose)
