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
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from jigsawbot import paper
from jigsawbot.assembly.forces import ForceMonitor
from jigsawbot.assembly.motion import ForceHistory, Motion
from jigsawbot.assembly.perception import Perception, ScanConfig, calibrate_camera, plan_from_views
from jigsawbot.assembly.two_piece import AssemblyConfig, TwoPieceAssembler
from jigsawbot.errors import JigsawbotError
from jigsawbot.frames import rot2, wrap_angle
from jigsawbot.geometry import PuzzleConfig, SideKind, generate_puzzle
from jigsawbot.hardware import ToolGeometry
from jigsawbot.units import deg, mm
from jigsawbot.vision.overlay import draw_features


@dataclass(frozen=True)
class RunOptions:
    seed: int = 0
    rot_error_deg: float = 0.0
    trans_error_mm: float = 0.0
    clearance_mm: float = 0.762
    video: bool = False
    assembly: AssemblyConfig = AssemblyConfig()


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
    cfg = cell.config
    thickness = cell.placements[1].piece.thickness_m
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
    from jigsawbot.sim.cell import build_cell  # the simulator is only needed here

    wall0 = time.perf_counter()
    # Two neighbours from inside a 3 x 3 puzzle, so both pieces have several tabs and blanks.
    puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=seed, clearance_m=mm(clearance_mm)))
    cell = build_cell(puzzle=puzzle, seed=seed, pair=mating_pair(puzzle))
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
    result: dict = {"seed": seed, "rot_error_deg": rot_error_deg, "trans_error_mm": trans_error_mm, "clearance_mm": clearance_mm}
    images: dict[str, np.ndarray] = {}
    log = None
    try:
        _progress("calibrating the camera", quiet)
        motion.phase = "calibrate"
        cal = calibrate_camera(cell.robot, cell.camera, motion, NOMINAL_CAMERA, cell.calibration_target_xy())
        true_cam = cell.truth.camera_model(plane_z_m=tool.piece_thickness_m)
        result["calibration"] = {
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
        (x0, y0), (x1, y1) = cell.config.placement_min_m, cell.config.placement_max_m
        perception = Perception(cell.robot, cell.camera, motion, cam, ScanConfig((x0, y0), (x1, y1)))
        scan = perception.scan()
        result["scan"] = {"images": scan.images, "pieces_found": len(scan.sightings), "compressed_speedup": scan.speedup}
        _progress(f"found {len(scan.sightings)} pieces; centring over each", quiet)
        motion.phase = "centre"
        views = [perception.centre_over(s.xy) for s in scan.sightings]
        movers = [v for v in views if v.has_handle]
        still = [v for v in views if not v.has_handle]
        if len(movers) != 1 or len(still) != 1:
            raise JigsawbotError(
                f"expected one piece with a handle and one without, saw {len(movers)} with and {len(still)} without"
            )
        images["piece-1.png"], images["piece-2.png"] = still[0].image, movers[0].image
        motion.phase = "match"
        plan, tm = plan_from_views(still[0], movers[0], cam, clearance_m=mm(clearance_mm))
        best = tm.result.best
        images["overlay-1.png"] = draw_features(still[0].image, tm.a, highlight_side=best.side_a)
        images["overlay-2.png"] = draw_features(movers[0].image, tm.b, highlight_side=best.side_b)
        result["vision"] = _score_vision(cell, plan, tm)
        rng = np.random.default_rng([seed, 7])
        direction = rng.uniform(-math.pi, math.pi)
        trans = mm(trans_error_mm) * np.array([math.cos(direction), math.sin(direction)])
        used = plan.with_errors(deg(rot_error_deg), trans)
        result["plan"] = used.to_dict()
        _progress("assembling", quiet)
        assembler = TwoPieceAssembler(cell.robot, cell.gripper, cell.sensors, tool, cfg)
        assembler.motion = motion  # one force history for the whole run
        assembler.monitor = motion.monitor
        log = assembler.run(used)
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


def _score_vision(cell, plan, tm) -> dict:
    truth = cell.truth
    p1, p2 = truth.piece2world("piece1"), truth.piece2world("piece2")
    mated = truth.mated_pose()
    true_theta = wrap_angle(mated.theta - p2.theta)
    stationary, moving = (p.piece.id for p in cell.placements)
    piece_b = cell.puzzle.pieces[moving]
    # The true handle target: piece 2's centre of gravity at the mated pose.
    target_err = float(np.linalg.norm(plan.handle_target_xy - np.array([mated.x, mated.y])))
    return {
        "rotation_deg": math.degrees(plan.rotation_rad),
        "rotation_error_deg": math.degrees(wrap_angle(plan.rotation_rad - true_theta)),
        "target_error_mm": target_err * 1e3,
        "handle_error_mm": 1e3 * float(np.linalg.norm(plan.handle_xy - np.array([p2.x, p2.y]))),
        "scores": [[None if not np.isfinite(v) else float(v) for v in row] for row in tm.result.scores],
        "best_pair": [int(tm.result.best.side_a), int(tm.result.best.side_b)],
        "piece_b_sides": [s.kind.value for s in piece_b.sides],
    }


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
    import cv2

    with open(out / "forces.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(ForceHistory.COLUMNS)
        w.writerows(history.rows)
    for name, img in images.items():
        cv2.imwrite(str(out / name), img)
    cv2.imwrite(str(out / "overview.png"), cv2.cvtColor(cell.render_overview(), cv2.COLOR_RGB2BGR))
    (out / "result.json").write_text(json.dumps(result, indent=1, default=float))
    from jigsawbot.experiments.forces import draw_run

    try:
        result["force_plot"] = str(draw_run(out))
    except JigsawbotError as exc:  # e.g. a run that stopped before any force was read
        result["force_plot_error"] = str(exc)
    result["files"] = sorted(p.name for p in out.iterdir())
    (out / "result.json").write_text(json.dumps(result, indent=1, default=float))
