"""One simulated two-piece assembly, end to end, scored against ground truth.

The experiment builds the cell, hands the job (`jigsawbot.assembly.job.AssemblyJob`)
the cell's hardware front ends and its drawing, runs it, and only then scores what the
job did with `Truth(cell)`. Which two pieces, and which of them carries the handle, is
drawn from the seed alone, so the moving side is a tab in about half the runs and a
blank in the others.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np

from jigsawbot import paper
from jigsawbot.assembly.config import AssemblyConfig
from jigsawbot.assembly.job import AssemblyJob, JobConfig, JobResult, with_injected_error
from jigsawbot.assembly.motion import ForceHistory
from jigsawbot.errors import JigsawbotError
from jigsawbot.frames import wrap_angle
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.units import deg, mm


SUCCESS_POSITION_MM = 0.5
SUCCESS_ROTATION_DEG = 0.5
SUCCESS_TILT_DEG = 0.5
SUCCESS_PIECE1_MOVED_MM = 1.0
DEFAULT_CLEARANCE_MM = paper.FIT_TOLERANCE_M * 1e3


JOB_LOG = logging.getLogger("jigsawbot.assembly")
"""Where the job's progress lines go: the job takes a plain callable, so the experiment
hands it this logger's (the controller itself never configures logging)."""


def job_progress(level: int = logging.INFO):
    """The job's `progress` callable: each line logged on `JOB_LOG` at `level`."""
    return lambda msg: JOB_LOG.log(level, "%s", msg)


def draw_pair(puzzle, rng: np.random.Generator) -> tuple[int, int]:
    """(stationary, moving): a neighbouring pair of `puzzle` and which of the two carries
    the handle, drawn from `rng` alone (never from the kind of their shared side)."""
    pairs = puzzle.neighbours()
    a, _, b, _ = pairs[int(rng.integers(len(pairs)))]
    return (a, b) if rng.random() < 0.5 else (b, a)


def build_two_piece_cell(seed: int, clearance_mm: float = DEFAULT_CLEARANCE_MM, obstacles=()):
    """The paper's cell: two neighbours from a 3 x 3 puzzle (so the pieces have several
    tabs and blanks), the pair, the handle and the poses all drawn from `seed`.
    `obstacles` (fault injection): fixed blocks, see `CellConfig.obstacles`."""
    from jigsawbot.sim.cell import build_cell  # the simulator is only needed here
    from jigsawbot.sim.config import CellConfig

    puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=seed, clearance_m=mm(clearance_mm)))
    pair = draw_pair(puzzle, np.random.default_rng([seed, 11]))
    return build_cell(puzzle=puzzle, seed=seed, pieces=pair, config=CellConfig(obstacles=tuple(obstacles)))


def start_video(cell, out: Path | None, every_s: float):
    """An `assembly.mp4` writer in `out` fed by the overview camera every `every_s` of
    simulated time at 20 fps, streamed to the file so a long run does not hold its frames
    in memory. Close it when the run ends."""
    if out is None:
        raise JigsawbotError("a video needs an output folder (out_dir)")
    out.mkdir(parents=True, exist_ok=True)
    import imageio.v2 as imageio

    writer = imageio.get_writer(out / "assembly.mp4", fps=20, macro_block_size=1)
    physics = cell.physics
    cell.add_frame_hook(lambda: writer.append_data(physics.render_overview()), every_s=every_s)
    return writer


def job_config(seed: int, rot_error_deg: float, trans_error_mm: float, assembly: AssemblyConfig | None = None) -> JobConfig:
    """The job's configuration with the injected error (refused first if the cell cannot
    hold it): the rotation `rot_error_deg` (eq. 25) and a translation of `trans_error_mm`
    in a direction drawn from `seed`, as `jigsawbot assemble` and the sweeps inject them."""
    from jigsawbot.experiments.grid import check_injected_errors

    check_injected_errors(rot_error_deg, trans_error_mm, "rot_error_deg", "trans_error_mm")
    rng = np.random.default_rng([seed, 7])
    direction = rng.uniform(-math.pi, math.pi)
    trans = mm(trans_error_mm) * np.array([math.cos(direction), math.sin(direction)])
    return with_injected_error(JobConfig(assembly=assembly or AssemblyConfig()), deg(rot_error_deg), trans)


def run_assembly(
    seed: int = 0,
    rot_error_deg: float = 0.0,
    trans_error_mm: float = 0.0,
    clearance_mm: float = DEFAULT_CLEARANCE_MM,
    out_dir: Path | str | None = None,
    video: bool = False,
    progress_level: int = logging.INFO,
    assembly: AssemblyConfig | None = None,
    sensor_fault=None,
    obstacles=(),
    grasp_fault=None,
) -> dict:
    """Build the cell for `seed`, run the job (calibration -> scan -> MATCH -> pick -> raw
    positioning -> transition -> fine assembly), score it, and (with `out_dir`) write
    result.json, forces.csv, the images and plots. Returns the result dict. The job's
    progress lines are logged on `jigsawbot.assembly` at `progress_level`.
    `sensor_fault` (a `jigsawbot.experiments.faults.SensorFault`) breaks the force
    sensors' stream at a chosen time, and `obstacles` put fixed blocks on the table, to
    test the protective stop; `grasp_fault` (a `GraspFault`) opens the fingers while the
    piece is held."""
    from jigsawbot.experiments.faults import FaultySensors
    from jigsawbot.sim.truth import Truth

    wall0 = time.perf_counter()
    config = job_config(seed, rot_error_deg, trans_error_mm, assembly)
    cell = build_two_piece_cell(seed, clearance_mm, obstacles)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    writer = None
    if video:
        # One frame per 0.2 s of simulated time played at 20 fps: four times real speed.
        writer = start_video(cell, out, every_s=0.2)
    if grasp_fault is not None:
        grasp_fault.install(cell)
    sensors = cell.sensors if sensor_fault is None else FaultySensors(cell.sensors, sensor_fault)
    job = AssemblyJob(cell.robot, cell.gripper, cell.camera, sensors, cell.drawing(), config, progress=job_progress(progress_level))
    done = job.run()
    truth = Truth(cell)
    result: dict = {"seed": seed, "rot_error_deg": rot_error_deg, "trans_error_mm": trans_error_mm, "clearance_mm": clearance_mm}
    result.update(score_perception(cell, truth, done))
    if done.used_plan is not None:
        result["plan"] = done.used_plan.to_dict()
    result.update(_score_assembly(truth, done, job.motion))
    result["tolerance_deg"] = seam_tolerance_deg(cell, truth, config.assembly.tilt_rad)
    result["sim_time_s"] = cell.time_s
    result["wall_time_s"] = time.perf_counter() - wall0
    if writer is not None:
        writer.close()
        result["video"] = str(out / "assembly.mp4")
    if out is not None:
        _write_outputs(out, result, job.history, done.images, cell)
    cell.close()
    return result


def seam_tolerance_deg(cell, truth, tilt_rad: float) -> float | None:
    """The run's own eq. (26)-(27) tolerance: the largest rotation error whose contact
    point error stays within the pseudo radius of this pair's concavity
    (`jigsawbot.experiments.tolerance.pair_tolerance_deg`), from the puzzle's drawing:
    scoring, never seen by the controller."""
    from jigsawbot.experiments.tolerance import pair_tolerance_deg

    if truth.moving is None or truth.stationary is None:
        return None
    moving, stationary = truth.placement(truth.moving).piece.id, truth.placement(truth.stationary).piece.id
    return pair_tolerance_deg(cell.puzzle, stationary, moving, tilt_rad)


def score_perception(cell, truth, done: JobResult) -> dict:
    """What the job saw, scored against truth: the calibration, the scan, the pieces and
    MATCH (the fields of `result.json` and `scan.json`)."""
    report: dict = {}
    if done.calibration is not None:
        cal = done.calibration
        true_cam = truth.camera_model(plane_z_m=cell.drawing().piece_thickness_m)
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
    if done.scan is not None:
        scan = done.scan
        report["scan"] = {
            "images": scan.images,
            "pieces_found": len(scan.sightings),
            "sightings_xy_m": [s.xy.tolist() for s in scan.sightings],
            "compressed_speedup": scan.speedup if math.isfinite(scan.speedup) else None,  # measured by `jigsawbot scan`
        }
    if done.views:
        movers = [v for v in done.views if v.has_handle]
        still = [v for v in done.views if not v.has_handle]
        report["pieces"] = [
            {"name": name, "centroid_xy_m": v.centroid_xy.tolist(), "arm_xy_m": list(v.arm_xy), "has_handle": v.has_handle}
            for name, v in (("piece1", still[0] if still else None), ("piece2", movers[0] if movers else None))
            if v is not None
        ]
    if done.plan is not None:
        report["moving_side_kind"] = done.moving_side_kind
        report["vision"] = _score_vision(truth, done)
    return report


def _score_vision(truth, done: JobResult) -> dict:
    """MATCH against ground truth: the rotation and handle-target errors, whether the
    chosen sides are the ones that really mate (their centres within 3 mm of the true
    shared side's on each piece), and whether vision told the moving side's kind right."""
    plan, tm = done.plan, done.match
    p1, p2 = truth.piece2world(truth.stationary), truth.piece2world(truth.moving)
    mated = truth.mated_pose()
    true_theta = wrap_angle(mated.theta - p2.theta)
    moving_side, stationary_side = truth.shared_side()
    true_p1 = p2.apply(moving_side.centroid)
    true_p2 = p1.apply(stationary_side.centroid)
    true_pair = bool(
        np.linalg.norm(plan.moving_side_xy - true_p1) < 3e-3 and np.linalg.norm(plan.stationary_side_xy - true_p2) < 3e-3
    )
    true_kind = moving_side.kind.value
    return {
        "rotation_deg": math.degrees(plan.rotation_rad),
        "rotation_error_deg": math.degrees(wrap_angle(plan.rotation_rad - true_theta)),
        "target_error_mm": 1e3 * float(np.linalg.norm(plan.handle_target_xy - np.array([mated.x, mated.y]))),
        "handle_error_mm": 1e3 * float(np.linalg.norm(plan.handle_xy - np.array([p2.x, p2.y]))),
        "true_pair_chosen": true_pair,
        "true_moving_side_kind": true_kind,
        "moving_side_kind_correct": done.moving_side_kind == true_kind,
        "scores": [[None if not np.isfinite(v) else float(v) for v in row] for row in tm.result.scores],
        "best_pair": {"side_a": int(tm.result.best.side_a), "side_b": int(tm.result.best.side_b), "score": float(tm.result.best.score)},
        "theta_deg": math.degrees(tm.theta_rad),
        "handle_target_xy_m": plan.handle_target_xy.tolist(),
    }


def run_scan(seed: int = 0, out_dir: Path | str | None = None, clearance_mm: float = DEFAULT_CLEARANCE_MM,
             progress_level: int = logging.INFO) -> dict:
    """The vision steps alone in the cell (`jigsawbot scan`): calibrate, scan, centre,
    SHAPE/CORNER/MATCH; writes the views and overlays into `out_dir`. The job's progress
    lines are logged on `jigsawbot.assembly` at `progress_level`."""

    from jigsawbot.sim.truth import Truth

    wall0 = time.perf_counter()
    cell = build_two_piece_cell(seed, clearance_mm)
    try:
        job = AssemblyJob(cell.robot, cell.gripper, cell.camera, cell.sensors, cell.drawing(), JobConfig(measure_scan_speedup=True),
                          progress=job_progress(progress_level))
        done = job.run(assemble=False)
        if done.failure_reason is not None:
            raise JigsawbotError(done.message)
        report = score_perception(cell, Truth(cell), done)
    finally:
        cell.close()
    result = {"seed": seed, **report, "sim_time_s": cell.time_s, "wall_time_s": time.perf_counter() - wall0}
    if out_dir is not None:
        # Each file whole (temporary name, then os.replace) and stamped with the run id;
        # scan.json last, listing this run's files.
        from jigsawbot.experiments.outputs import RunWriter

        files = RunWriter(out_dir)
        for name, img in done.images.items():
            files.png(name, img)
        files.finish("scan.json", result)
    return result


def _score_assembly(truth, done: JobResult, motion) -> dict:
    log = done.log
    pos_err, rot_err = truth.mating_error()
    tilt = truth.piece_tilt_rad(truth.moving)
    p1_moved = truth.displacement_from_start_m(truth.stationary)
    out = {
        "position_error_mm": pos_err * 1e3,
        "rotation_error_deg": math.degrees(rot_err),
        "tilt_error_deg": math.degrees(tilt),
        "piece1_displacement_mm": p1_moved * 1e3,
        "slipped": bool(truth.slipped(truth.stationary)),
        "peak_horizontal_force_n": motion.peak_horizontal_force_n,
        "peak_force_n": motion.peak_force_n,
        "failure_reason": done.failure_reason,
        "message": done.message,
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

    from jigsawbot.experiments.forces import ForceData, plot_force_history, phases_from_forces, run_log_from_result
    from jigsawbot.experiments.outputs import RunWriter

    files = RunWriter(out)
    files.csv("forces.csv", ForceHistory.COLUMNS, history.rows)
    for name, img in images.items():
        files.png(name, img)
    files.png("overview.png", cv2.cvtColor(cell.render_overview(), cv2.COLOR_RGB2BGR))
    if result.get("video"):
        files.adopt(Path(result["video"]).name)
    try:  # from the data in hand: result.json does not exist yet
        data = ForceData.from_rows(history.rows)
        log = run_log_from_result(result)
        if not log.phases:
            log = type(log)(phases_from_forces(data), log.events, log.result)
        title = f"Force history: {out.name}" + (" (success)" if result.get("success") else f" (failed: {result.get('failure_reason') or 'unknown'})")
        plot = plot_force_history(data, log, out / "force_history.png", title=title, run_id=files.run_id)
        result["force_plot"] = str(files.adopt(plot.name))
    except JigsawbotError as exc:  # e.g. a run that stopped before any force was read
        result["force_plot_error"] = str(exc)
    files.finish("result.json", result)
