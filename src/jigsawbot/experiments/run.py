"""One simulated two-piece assembly, end to end, scored against ground truth.

The controller gets the cell's hardware interfaces and its drawings (tool geometry, the
calibration target's surveyed position, the work area) and nothing else; the ground
truth (`cell.truth`) is read only after each step to score it.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jigsawbot import paper
from jigsawbot.assembly.forces import ForceMonitor
from jigsawbot.assembly.motion import ForceHistory, Motion
from jigsawbot.assembly.perception import Perception, ScanConfig, calibrate_camera, plan_from_views
from jigsawbot.assembly.plan import MatePlan
from jigsawbot.assembly.two_piece import AssemblyConfig, TwoPieceAssembler
from jigsawbot.errors import JigsawbotError, VisionError
from jigsawbot.frames import wrap_angle
from jigsawbot.geometry import PuzzleConfig, SideKind, generate_puzzle
from jigsawbot.hardware import ToolGeometry
from jigsawbot.units import deg, mm
from jigsawbot.vision.match import TableMatch
from jigsawbot.vision.overlay import draw_features


SUCCESS_POSITION_MM = 0.5
SUCCESS_ROTATION_DEG = 0.5
SUCCESS_TILT_DEG = 0.5
SUCCESS_PIECE1_MOVED_MM = 1.0

# The camera mount's drawing: where calibration starts. Calibration replaces it.
NOMINAL_CAMERA = paper.CameraModel(projection=mm(0.5), xscale=1.0, x_offset=-mm(90.0), y_offset=-mm(40.0))


def _progress(msg: str, quiet: bool) -> None:
    if not quiet:
        print(f"[assemble] {msg}", file=sys.stderr, flush=True)


def tool_geometry_of(cell) -> ToolGeometry:
    """The cell's tool drawing: gripper length, handle size, where we grasp."""
    return tool_geometry(cell.config, cell.placements[1].piece.thickness_m)


def tool_geometry(cfg, thickness: float) -> ToolGeometry:
    """The tool drawing of a cell configured by `cfg` (a `jigsawbot.sim.config.CellConfig`)
    holding pieces `thickness` thick; the grasp is a third of the way up the handle."""
    handle_len = cfg.piece.handle_height_m - thickness
    return ToolGeometry(
        gripper_length_m=cfg.gripper.length_m,
        handle_length_m=handle_len,
        handle_radius_m=cfg.piece.handle_radius_m,
        grasp_height_m=min(mm(6.0), handle_len / 3),
        piece_thickness_m=thickness,
        max_opening_m=cfg.gripper.max_opening_m,
    )


def mating_pair(puzzle) -> tuple[int, int]:
    """(stationary, moving) for the two-piece cell: neighbours whose shared side is a
    convexity on the moving piece (Section 4.1.2), chosen to have the most tabs and
    blanks between them, so that MATCH has a real choice among its 16 side pairs."""
    candidates = []
    for a, sa, b, sb in puzzle.neighbours():
        for stationary, moving, side in ((a, b, sb), (b, a, sa)):
            if puzzle.pieces[moving].sides[side].kind == SideKind.TAB:
                shaped = sum(s.kind != SideKind.FLAT for p in (stationary, moving) for s in puzzle.pieces[p].sides)
                candidates.append((-shaped, stationary, moving))
    _, stationary, moving = min(candidates)
    return stationary, moving


def build_two_piece_cell(seed: int, clearance_mm: float = 0.762):
    """The paper's cell: two neighbours from inside a 3 x 3 puzzle (so both pieces have
    several tabs and blanks), placed at random from `seed`."""
    from jigsawbot.sim.cell import build_cell  # the simulator is only needed here

    puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=seed, clearance_m=mm(clearance_mm)))
    return build_cell(puzzle=puzzle, seed=seed, pair=mating_pair(puzzle))


@dataclass
class Perceived:
    """What the vision steps found, with their scores against ground truth (`report`)."""

    plan: MatePlan
    match: TableMatch
    camera: paper.CameraModel
    report: dict
    images: dict


def perceive(cell, motion: Motion, clearance_m: float, quiet: bool = True) -> Perceived:
    """Section 3 on the cell: calibrate the camera on the surveyed target, scan the table
    on compressed images, centre over each piece, tell the moving piece by its handle,
    SHAPE/CORNER/MATCH, and the plan in table coordinates. Truth only scores."""
    report: dict = {}
    _progress("calibrating the camera", quiet)
    motion.phase = "calibrate"
    cal = calibrate_camera(cell.robot, cell.camera, motion, NOMINAL_CAMERA, cell.calibration_target_xy())
    thickness = cell.placements[0].piece.thickness_m
    true_cam = cell.truth.camera_model(plane_z_m=thickness)
    report["calibration"] = {
        "projection_mm": cal.camera.projection * 1e3,
        "xscale": cal.camera.xscale,
        "x_offset_mm": cal.camera.x_offset * 1e3,
        "y_offset_mm": cal.camera.y_offset * 1e3,
        "rms_px": cal.rms_px,
        "projection_error_pct": 100 * (cal.camera.projection / true_cam.projection - 1),
        "xscale_error_pct": 100 * (cal.camera.xscale / true_cam.xscale - 1),
        "offset_error_mm": 1e3 * math.hypot(cal.camera.x_offset - true_cam.x_offset, cal.camera.y_offset - true_cam.y_offset),
    }
    cam = cal.camera
    _progress("scanning the table", quiet)
    motion.phase = "scan"
    perception = Perception(cell.robot, cell.camera, motion, cam, ScanConfig(cell.config.placement_min_m, cell.config.placement_max_m))
    scan = perception.scan()
    report["scan"] = {
        "images": scan.images,
        "pieces_found": len(scan.sightings),
        "sightings_xy_m": [s.xy.tolist() for s in scan.sightings],
        "compressed_speedup": scan.speedup,
    }
    _progress(f"found {len(scan.sightings)} pieces; centring over each", quiet)
    motion.phase = "centre"
    views = perception.centre_over_each(scan.sightings)
    movers = [v for v in views if v.has_handle]
    still = [v for v in views if not v.has_handle]
    if len(movers) != 1 or len(still) != 1:
        raise VisionError(f"expected one piece with a handle and one without, saw {len(movers)} with and {len(still)} without")
    report["pieces"] = [
        {"name": name, "centroid_xy_m": v.centroid_xy.tolist(), "arm_xy_m": list(v.arm_xy), "has_handle": v.has_handle}
        for name, v in (("piece1", still[0]), ("piece2", movers[0]))
    ]
    motion.phase = "match"
    plan, tm = plan_from_views(still[0], movers[0], cam, clearance_m=clearance_m)
    best = tm.result.best
    images = {
        "piece-1.png": still[0].image,
        "piece-2.png": movers[0].image,
        "overlay-1.png": draw_features(still[0].image, tm.a, highlight_side=best.side_a),
        "overlay-2.png": draw_features(movers[0].image, tm.b, highlight_side=best.side_b),
    }
    report["vision"] = _score_vision(cell, plan, tm)
    return Perceived(plan, tm, cam, report, images)


def run_assembly(
    seed: int = 0,
    rot_error_deg: float = 0.0,
    trans_error_mm: float = 0.0,
    clearance_mm: float = 0.762,
    out_dir: Path | str | None = None,
    video: bool = False,
    quiet: bool = True,
    assembly: AssemblyConfig | None = None,
) -> dict:
    """Build the cell for `seed`, run calibration -> scan -> MATCH -> pick -> raw
    positioning -> transition -> fine assembly, score it, and (with `out_dir`) write
    result.json, forces.csv, the images and plots. Returns the result dict."""

    wall0 = time.perf_counter()
    cell = build_two_piece_cell(seed, clearance_mm)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    writer = None
    if video:
        if out is None:
            raise JigsawbotError("a video needs an output folder (out_dir)")
        import imageio.v2 as imageio

        # One frame per 0.2 s of simulated time played at 20 fps: four times real speed,
        # streamed to the file so a long run does not hold its frames in memory.
        writer = imageio.get_writer(out / "assembly.mp4", fps=20, macro_block_size=1)
        cell.add_frame_hook(lambda: writer.append_data(cell.render_overview()), every_s=0.2)
    cfg = assembly or AssemblyConfig()
    tool = tool_geometry_of(cell)
    monitor = ForceMonitor(cell.sensors, cfg.sensors)
    motion = Motion(cell.robot, monitor, cfg.motion)
    motion.tare()  # offset compensation before the first move, so the protective stop means something
    result: dict = {"seed": seed, "rot_error_deg": rot_error_deg, "trans_error_mm": trans_error_mm, "clearance_mm": clearance_mm}
    images: dict[str, np.ndarray] = {}
    log = None
    try:
        seen = perceive(cell, motion, mm(clearance_mm), quiet)
        result.update(seen.report)
        images.update(seen.images)
        plan = seen.plan
        rng = np.random.default_rng([seed, 7])
        direction = rng.uniform(-math.pi, math.pi)
        trans = mm(trans_error_mm) * np.array([math.cos(direction), math.sin(direction)])
        used = plan.with_errors(deg(rot_error_deg), trans)
        result["plan"] = used.to_dict()
        _progress("assembling", quiet)
        log = TwoPieceAssembler(cell.robot, cell.gripper, cell.sensors, tool, cfg, motion=motion).run(used)
    except JigsawbotError as exc:
        result["failure_reason"] = getattr(exc, "reason", type(exc).__name__)
        result["message"] = str(exc)
    result.update(_score_assembly(cell, log, motion))
    result["sim_time_s"] = cell.time_s
    result["wall_time_s"] = time.perf_counter() - wall0
    if writer is not None:
        writer.close()
        result["video"] = str(out / "assembly.mp4")
    if out is not None:
        _write_outputs(out, result, motion.history, images, cell)
    cell.close()
    return result


def _score_vision(cell, plan: MatePlan, tm: TableMatch) -> dict:
    """MATCH against ground truth: the rotation and handle-target errors, and whether the
    chosen sides are the ones that really mate (their centres within 3 mm of the true
    shared side's on each piece)."""
    truth = cell.truth
    p1, p2 = truth.piece2world("piece1"), truth.piece2world("piece2")
    mated = truth.mated_pose()
    true_theta = wrap_angle(mated.theta - p2.theta)
    stationary, moving = (p.piece.id for p in cell.placements)
    shared = cell.puzzle.shared_side(moving, stationary)
    true_p1 = p2.apply(shared.centroid)
    true_p2 = p1.apply(cell.puzzle.pieces[stationary].sides[shared.neighbour[1]].centroid)
    true_pair = bool(
        np.linalg.norm(plan.moving_side_xy - true_p1) < 3e-3 and np.linalg.norm(plan.stationary_side_xy - true_p2) < 3e-3
    )
    return {
        "rotation_deg": math.degrees(plan.rotation_rad),
        "rotation_error_deg": math.degrees(wrap_angle(plan.rotation_rad - true_theta)),
        "target_error_mm": 1e3 * float(np.linalg.norm(plan.handle_target_xy - np.array([mated.x, mated.y]))),
        "handle_error_mm": 1e3 * float(np.linalg.norm(plan.handle_xy - np.array([p2.x, p2.y]))),
        "true_pair_chosen": true_pair,
        "scores": [[None if not np.isfinite(v) else float(v) for v in row] for row in tm.result.scores],
        "best_pair": {"side_a": int(tm.result.best.side_a), "side_b": int(tm.result.best.side_b), "score": float(tm.result.best.score)},
        "theta_deg": math.degrees(tm.theta_rad),
        "handle_target_xy_m": plan.handle_target_xy.tolist(),
    }


def run_scan(seed: int = 0, out_dir: Path | str | None = None, clearance_mm: float = 0.762, quiet: bool = True) -> dict:
    """The vision steps alone in the cell (`jigsawbot scan`): calibrate, scan, centre,
    SHAPE/CORNER/MATCH; writes the views and overlays into `out_dir`."""
    import cv2

    wall0 = time.perf_counter()
    cell = build_two_piece_cell(seed, clearance_mm)
    motion = Motion(cell.robot, ForceMonitor(cell.sensors))
    motion.tare()
    try:
        seen = perceive(cell, motion, mm(clearance_mm), quiet)
    finally:
        cell.close()
    result = {"seed": seed, **seen.report, "sim_time_s": cell.time_s, "wall_time_s": time.perf_counter() - wall0}
    if out_dir is not None:
        # Each file whole (temporary name, then os.replace) and stamped with the run id;
        # scan.json last, listing this run's files.
        from jigsawbot.experiments.outputs import RunWriter

        files = RunWriter(out_dir)
        for name, img in seen.images.items():
            files.png(name, img)
        files.finish("scan.json", result)
    return result


def _score_assembly(cell, log, motion) -> dict:
    truth = cell.truth
    pos_err, rot_err = truth.mating_error()
    tilt = truth.piece_tilt_rad("piece2")
    p1_moved = truth.displacement_from_start_m("piece1")
    out = {
        "position_error_mm": pos_err * 1e3,
        "rotation_error_deg": math.degrees(rot_err),
        "tilt_error_deg": math.degrees(tilt),
        "piece1_displacement_mm": p1_moved * 1e3,
        "slipped": bool(truth.slipped("piece1")),
        "peak_horizontal_force_n": motion.peak_horizontal_force_n,
        "peak_force_n": motion.peak_force_n,
    }
    if log is not None:
        out.update(
            {
                "failure_reason": log.failure_reason,
                "message": log.message,
                "phases": log.to_dict()["phases"],
                "events": log.events,
                "contact_points_m": log.contact_points,
                "elbow_hit": log.elbow_hit,
                "rotation_error_removed": log.rotation_error_removed,
            }
        )
    success = (
        out.get("failure_reason") is None
        and log is not None
        and out["position_error_mm"] <= SUCCESS_POSITION_MM
        and out["rotation_error_deg"] <= SUCCESS_ROTATION_DEG
        and out["tilt_error_deg"] <= SUCCESS_TILT_DEG
        and out["piece1_displacement_mm"] <= SUCCESS_PIECE1_MOVED_MM
    )
    out["success"] = bool(success)
    if not success and out.get("failure_reason") is None:
        worst = [
            name
            for name, value, limit in (
                ("position_error", out["position_error_mm"], SUCCESS_POSITION_MM),
                ("rotation_error", out["rotation_error_deg"], SUCCESS_ROTATION_DEG),
                ("tilt_error", out["tilt_error_deg"], SUCCESS_TILT_DEG),
                ("piece1_moved", out["piece1_displacement_mm"], SUCCESS_PIECE1_MOVED_MM),
            )
            if value > limit
        ]
        out["failure_reason"] = "out_of_tolerance:" + ",".join(worst)
    return out


def _write_outputs(out: Path, result: dict, history: ForceHistory, images: dict, cell) -> None:
    """The run's files, each whole (a temporary name in `out`, then os.replace) and
    stamped with one run id; result.json last, listing the files of this run. A run
    stopped part way leaves no result.json of its own, and `jigsawbot forces` refuses a
    forces.csv whose run id is not result.json's."""
    import cv2

    from jigsawbot.experiments.forces import plot_force_history, phases_from_forces, read_forces, run_log_from_result
    from jigsawbot.experiments.outputs import RunWriter

    files = RunWriter(out)
    forces_csv = files.csv("forces.csv", ForceHistory.COLUMNS, history.rows)
    for name, img in images.items():
        files.png(name, img)
    files.png("overview.png", cv2.cvtColor(cell.render_overview(), cv2.COLOR_RGB2BGR))
    if result.get("video"):
        files.adopt(Path(result["video"]).name)
    try:  # from the data in hand: result.json does not exist yet
        data = read_forces(forces_csv)
        log = run_log_from_result(result)
        if not log.phases:
            log = type(log)(phases_from_forces(data), log.events, log.result)
        title = f"Force history: {out.name}" + (" (success)" if result.get("success") else f" (failed: {result.get('failure_reason') or 'unknown'})")
        plot = plot_force_history(data, log, out / "force_history.png", title=title, run_id=files.run_id)
        result["force_plot"] = str(files.adopt(plot.name))
    except JigsawbotError as exc:  # e.g. a run that stopped before any force was read
        result["force_plot_error"] = str(exc)
    files.finish("result.json", result)
