"""One simulated whole-puzzle assembly (`jigsawbot assemble --grid RxC`), end to end,
scored against ground truth afterwards.

The experiment builds a `config_for_grid` cell with every piece of an R x C puzzle
scattered on the staging area (each with its handle), hands the job the cell's hardware
and drawing, and runs `AssemblyJob.run_puzzle`. While it runs, the experiment (never the
job) watches every piece the job reports placed, through a frame hook on the physics,
for how far later insertions push it. Afterwards it fits the assembled puzzle rigidly to
the true solved layout and scores each piece.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import statistics
import time
from pathlib import Path

import numpy as np

from jigsawbot.assembly.vocabulary import FailureReason
from jigsawbot.experiments.progress import log_above
from jigsawbot.experiments.progress import progress_bar as progress_bar_for
from jigsawbot.experiments.run import (
    DEFAULT_CLEARANCE_MM, SUCCESS_POSITION_MM, SUCCESS_ROTATION_DEG, SUCCESS_TILT_DEG, job_config, job_progress, start_video,
)
from jigsawbot.frames import Pose2, wrap_angle
from jigsawbot.geometry import PuzzleConfig, generate_puzzle
from jigsawbot.units import mm

SUCCESS_NEIGHBOUR_PUSH_MM = 1.0
"""A run succeeds only if no placed piece is ever pushed more than this."""

_PROBE = np.array([[0.0, 0.0], [0.01, 0.0], [0.0, 0.01]])
"""Points of a piece's frame used to fit and compare poses (its centre and 10 mm along x, y)."""


VIDEO_MAX_S = 110.0
"""The longest a whole-puzzle video is meant to run (at 20 fps), seconds."""


def parse_grid(text: str) -> tuple[int, int]:
    """'3x3' -> (3, 3), with a clear error for anything else."""
    from jigsawbot.errors import ConfigError

    try:
        r, c = (int(v) for v in str(text).lower().replace("×", "x").split("x"))
    except ValueError:
        raise ConfigError(f"--grid must look like 3x3 (rows x columns), got {text!r}") from None
    if r < 1 or c < 1 or r * c < 2 or r * c > 100:
        raise ConfigError(f"--grid {text}: a puzzle of 2 to 100 pieces, got {r} x {c}")
    return r, c


def build_puzzle_cell(rows: int, cols: int, seed: int, clearance_mm: float = DEFAULT_CLEARANCE_MM, cut: str = "regular",
                      puzzle=None, fuse: bool = False):
    """Every piece of an R x C puzzle of cut style `cut` (`PuzzleConfig.style`), or of
    the given `puzzle` (a traced one, say: `jigsawbot.geometry.traced`), scattered at
    random (from `seed`) on a `config_for_grid` cell; with `fuse`, the cell fuses resting
    pieces far from the gripper (`jigsawbot.sim.fusing`)."""
    from jigsawbot.sim.cell import build_cell
    from jigsawbot.sim.config import config_for_grid

    if puzzle is None:
        puzzle = generate_puzzle(PuzzleConfig(rows=rows, cols=cols, seed=seed, clearance_m=mm(clearance_mm), style=cut))
    rows, cols = puzzle.config.rows, puzzle.config.cols
    n = rows * cols
    size = puzzle.config.piece_size_m
    if puzzle.source:  # traced pieces: their rows and columns need not be piece_size_m apart
        solved = np.vstack([p.solved_pose.apply(p.outline_points()) for p in puzzle.pieces])
        span = solved.max(axis=0) - solved.min(axis=0)
        size = max(size, float(span[0]) / cols, float(span[1]) / rows)
    config = config_for_grid(rows, cols, piece_size_m=size)
    if fuse:
        from jigsawbot.sim.config import FusingConfig

        config = dataclasses.replace(config, fusing=FusingConfig())
    return build_cell(puzzle=puzzle, config=config, seed=seed, pieces=list(range(n)), handles=[True] * n)


class _Watcher:
    """Scoring only: how far each placed piece moves, at any time, from where it lay
    when the job reported it placed (sampled every `every_s` of simulated time)."""

    def __init__(self, truth, every_s: float = 0.05):
        self.truth = truth
        self.ref: dict[str, Pose2] = {}
        self.worst_m: dict[str, float] = {}
        self.every_s = every_s

    def placed(self, name: str) -> None:
        self.ref[name] = self.truth.piece2world(name)
        self.worst_m.setdefault(name, 0.0)

    def __call__(self) -> None:
        for name, ref in self.ref.items():
            now = self.truth.piece2world(name)
            d = math.hypot(now.x - ref.x, now.y - ref.y)
            if d > self.worst_m[name]:
                self.worst_m[name] = d


def run_puzzle(
    rows: int,
    cols: int,
    seed: int = 0,
    rot_error_deg: float = 0.0,
    trans_error_mm: float = 0.0,
    clearance_mm: float = DEFAULT_CLEARANCE_MM,
    out_dir: Path | str | None = None,
    video: bool = False,
    progress_level: int = logging.INFO,
    progress_bar: bool = False,
    cut: str = "regular",
    puzzle=None,
    world_hook=None,
    fuse: bool = False,
) -> dict:
    """Build the cell, run the whole-puzzle job, score it, and (with `out_dir`) write
    result.json, forces.csv, overview.png, force_history.png and, with `video`,
    assembly.mp4. Returns the result dict. The job's progress lines are logged on
    `jigsawbot.assembly` at `progress_level`. `puzzle`: assemble this one (its rows and
    columns) instead of generating one of style `cut`. `progress_bar` shows a bar on stderr of the
    pieces done (in place by the job's own account, failed), its ETA and the last failure.
    `world_hook(cell, truth, record, names_by_view)` is called each time the job is done
    with a piece: the world's side, for a test or a demonstration that disturbs the cell
    (knocks a placed piece, say); the job never sees it. `fuse`: see `build_puzzle_cell`."""
    from jigsawbot.assembly.job import AssemblyJob
    from jigsawbot.assembly.puzzle_job import PuzzleJobConfig
    from jigsawbot.sim.truth import Truth

    wall0 = time.perf_counter()
    config = job_config(seed, rot_error_deg, trans_error_mm, None)
    cell = build_puzzle_cell(rows, cols, seed, clearance_mm, cut, puzzle, fuse=fuse)
    if puzzle is not None:
        cut = puzzle.config.style
    out = Path(out_dir) if out_dir is not None else None
    writer = None
    if video:
        # Ten times real speed, faster for big puzzles so that the video stays under two
        # minutes: about 40 s of simulated time a piece, plus calibration and the scan.
        expected_s = 60.0 + 40.0 * len(cell.piece_names)
        writer = start_video(cell, out, every_s=max(0.5, expected_s / (VIDEO_MAX_S * 20.0)))
    truth = Truth(cell)  # scoring only: the job never sees it
    watcher = _Watcher(truth)
    cell.add_frame_hook(watcher, every_s=watcher.every_s)
    start = {n: np.array([p.x, p.y]) for n, p in cell.start_poses.items()}

    def name_at(xy) -> str:
        return min(start, key=lambda n: float(np.linalg.norm(start[n] - np.asarray(xy))))

    job = AssemblyJob(cell.robot, cell.gripper, cell.camera, cell.sensors, cell.drawing(), config,
                      progress=job_progress(progress_level))
    names_by_view: dict[int, str] = {}
    # The job's callback only notes what it was told, in plain numbers: the watcher (which
    # reads truth) takes the note on the cell's side, before the next physics step, so it
    # sees the piece where it lay when the job reported it.
    notes: list[tuple[int, tuple[float, ...]]] = []

    def on_placed(view: int, staging_xy) -> None:
        notes.append((int(view), tuple(np.asarray(staging_xy, dtype=float).tolist())))

    def take_notes() -> None:
        while notes:
            view, xy = notes.pop(0)
            names_by_view.setdefault(view, name_at(xy))
            watcher.placed(names_by_view[view])

    cell.physics.add_before_step(take_notes)
    bars: list = []  # the bar starts with the first piece, so that its rate and ETA leave out the scan and the solve
    tally = {"placed": 0, "failed": 0}

    def on_record(rec, total: int) -> None:
        if not bars:
            bars.append(progress_bar_for(total, progress_bar, desc="assemble", unit="piece"))
        bar = bars[0]
        tally["placed" if rec.success else "failed"] += 1
        if not rec.success:
            tally["last failure"] = f"slot {rec.slot[0]},{rec.slot[1]}: {rec.failure_reason}"
        bar.set_postfix(tally, refresh=False)
        bar.update(1)
        if world_hook is not None:
            done_with.append(rec)  # the world's hook runs on the cell's side, before the next step

    done_with: list = []

    def run_world_hook() -> None:
        take_notes()
        while done_with:
            world_hook(cell, truth, done_with.pop(0), names_by_view)

    if world_hook is not None:
        cell.physics.add_before_step(run_world_hook)

    pcfg = PuzzleJobConfig(rows, cols)
    try:
        with log_above(progress_bar):
            done = job.run_puzzle(pcfg, on_placed, on_record)
    finally:
        for bar in bars:
            bar.close()
    take_notes()
    for k, v in enumerate(done.views):
        names_by_view.setdefault(k, name_at(v.centroid_xy))
    result: dict = {
        "grid": f"{rows}x{cols}", "cut": cut, "seed": seed, "rot_error_deg": rot_error_deg, "trans_error_mm": trans_error_mm,
        "clearance_mm": clearance_mm,
    }
    if cell.puzzle.source:  # a traced puzzle: which photographed piece each one is
        result["traced_from"] = {str(v): k for k, v in cell.puzzle.source.items()}
    result.update(score_puzzle(cell, truth, done, names_by_view, watcher))
    # Which drift control ran (its defaults depend on the grid: `PuzzleJobConfig`).
    result["drift_control"] = {"block_fit_turns": pcfg.block_fit_turns, "hold_xy_to_plan": pcfg.hold_xy_to_plan,
                               "xy_trim_max_mm": pcfg.xy_trim_max_m * 1e3}
    result["peak_horizontal_force_n"] = job.motion.peak_horizontal_force_n
    result["sim_time_s"] = cell.time_s
    result["wall_time_s"] = time.perf_counter() - wall0
    if cell.fuser is not None:
        f = cell.fuser
        result["fusing"] = {"active": f.active, "swaps": f.swaps, "pieces_fused": f.fused_total, "recompile_wall_s": f.recompile_wall_s,
                            "fused_at_end": len(cell.physics.fused)}
    if writer is not None:
        writer.close()
        result["video"] = str(out / "assembly.mp4")
    if out is not None:
        _write_outputs(out, result, job.history, cell)
    cell.close()
    return result


def _errors(fit: Pose2, solved: dict, now: dict) -> dict:
    out = {}
    for k in solved:
        want = fit.compose(solved[k])
        out[k] = (math.hypot(now[k].x - want.x, now[k].y - want.y), abs(wrap_angle(now[k].theta - want.theta)))
    return out


def rigid_fit(solved: dict, now: dict) -> Pose2:
    """The rigid motion taking the solved puzzle's frame onto the table that best fits
    the pieces' poses (`solved`, `now`: piece -> Pose2), robustly: each piece's own
    pose proposes one, the proposal that puts the most pieces within the success
    tolerance wins, and a least-squares fit (Kabsch on probe points) over those pieces
    gives the answer. One piece set down wrong thus cannot skew the others' errors."""
    def inliers(fit):
        e = _errors(fit, solved, now)
        return [k for k, (p, r) in e.items() if p * 1e3 <= SUCCESS_POSITION_MM and math.degrees(r) <= SUCCESS_ROTATION_DEG]

    best, best_in = None, []
    for k in solved:
        proposal = now[k].compose(solved[k].inverse())
        inl = inliers(proposal)
        if best is None or len(inl) > len(best_in):
            best, best_in = proposal, inl
    keep = best_in or list(solved)
    for _ in range(3):  # refit on the consensus, which may grow or shrink once it is least squares
        src = np.concatenate([solved[k].apply(_PROBE) for k in keep])
        dst = np.concatenate([now[k].apply(_PROBE) for k in keep])
        best = Pose2.fit(src, dst)
        keep = inliers(best) or keep
    return best


def block_scale(fit: Pose2, solved: dict, now: dict) -> float:
    """The scale of the pieces' poses `now` (piece -> Pose2) against the `solved` layout,
    once `fit` (from `rigid_fit`) is taken off: the least-squares similarity of their
    centres, 1 when the pitch is right, below 1 for a compressed block."""
    back = [fit.inverse().compose(now[k]) for k in solved]
    a = np.array([[solved[k].x, solved[k].y] for k in solved])
    b = np.array([[p.x, p.y] for p in back])
    a0, b0 = a - a.mean(axis=0), b - b.mean(axis=0)
    return float((a0 * b0).sum() / (a0 * a0).sum())


def score_puzzle(cell, truth, done, names_by_view: dict[int, str], watcher: _Watcher) -> dict:
    """The finished puzzle against the truth: the rigid fit of every placed piece to the
    true solved layout, each piece's errors, the seams, the neighbours' pushes, the
    slips, and whether the solver's layout was the true one."""
    puzzle = cell.puzzle
    ids = {k: truth.placement(n).piece.id for k, n in names_by_view.items()}
    n_total = len(cell.piece_names)
    out: dict = {"pieces_total": n_total, "pieces_found": len(done.views), "failure_reason": done.failure_reason, "message": done.message}
    if done.calibration is not None:
        out["calibration_rms_px"] = done.calibration.rms_px
    # The layout: right when the pairs it puts side by side are exactly the true ones.
    layout_correct = False
    if done.solution is not None:
        lay = done.solution.layout
        true_pairs = {frozenset((a, b)) for a, _, b, _ in puzzle.neighbours()}
        laid = {frozenset((ids[p], ids[q])) for p, _, q, _ in lay.adjacent_pairs()}
        layout_correct = laid == true_pairs and not lay.unplaced
        out["layout"] = {
            "grid": [[None if p is None else ids[p] for p in row] for row in lay.grid],
            "true_pairs_adjacent": len(true_pairs & laid),
            "true_pairs": len(true_pairs),
        }
    out["layout_correct"] = bool(layout_correct)
    placed = [r for r in done.pieces if r.success]
    out["pieces_placed"] = len(placed)
    # Rigid fit of the assembled pieces onto the solved puzzle.
    errors: dict[int, tuple[float, float]] = {}
    offsets: dict[int, list[float]] = {}
    if placed:
        solved = {r.piece: puzzle.pieces[ids[r.piece]].solved_pose for r in placed}
        now = {r.piece: truth.piece2world(names_by_view[r.piece]) for r in placed}
        fit = rigid_fit(solved, now)
        errors = _errors(fit, solved, now)
        # Each piece's offset from where the fit wants it, in the solved puzzle's frame
        # (x along its columns, y along its rows), and the block's scale: the least-squares
        # similarity of the placed centres onto the solved ones (1 when the pitch is right).
        back = {k: fit.inverse().compose(now[k]) for k in solved}
        offsets = {k: [1e3 * (back[k].x - solved[k].x), 1e3 * (back[k].y - solved[k].y)] for k in solved}
        if len(solved) >= 2:
            out["block_scale"] = block_scale(fit, solved, now)
    slipped_names = {e.piece for e in truth.slip_events}
    per_piece = []
    for r in done.pieces:
        name = names_by_view.get(r.piece)
        pos, rot = errors.get(r.piece, (None, None))
        tilt = math.degrees(truth.piece_tilt_rad(name)) if name else None
        ok = bool(
            r.success and pos is not None and pos * 1e3 <= SUCCESS_POSITION_MM and math.degrees(rot) <= SUCCESS_ROTATION_DEG
            and tilt is not None and tilt <= SUCCESS_TILT_DEG
        )
        reason = r.failure_reason
        if r.success and not ok:
            worst = [k for k, v, lim in (("position_error", None if pos is None else pos * 1e3, SUCCESS_POSITION_MM),
                                          ("rotation_error", None if rot is None else math.degrees(rot), SUCCESS_ROTATION_DEG),
                                          ("tilt_error", tilt, SUCCESS_TILT_DEG)) if v is None or v > lim]
            reason = "out_of_tolerance:" + ",".join(worst)
        d = r.to_dict()
        d.update({
            "id": ids.get(r.piece),
            "name": name,
            "success": ok,
            "failure_reason": reason,
            "position_error_mm": None if pos is None else pos * 1e3,
            "error_xy_mm": offsets.get(r.piece),
            "rotation_error_deg": None if rot is None else math.degrees(rot),
            "tilt_error_deg": tilt,
            "max_push_mm": 1e3 * watcher.worst_m.get(name, 0.0) if name else None,
            "slipped": name in slipped_names,
        })
        per_piece.append(d)
    out["per_piece"] = per_piece
    done_ok = [p for p in per_piece if p["success"]]
    out["pieces_in_tolerance"] = len(done_ok)
    out["max_position_error_mm"] = max((p["position_error_mm"] for p in per_piece if p["position_error_mm"] is not None), default=None)
    out["max_rotation_error_deg"] = max((p["rotation_error_deg"] for p in per_piece if p["rotation_error_deg"] is not None), default=None)
    out["max_tilt_error_deg"] = max((p["tilt_error_deg"] for p in per_piece if p["tilt_error_deg"] is not None), default=None)
    out["max_neighbour_displacement_mm"] = 1e3 * max(watcher.worst_m.values(), default=0.0)
    # Does error grow across the block? The median position error of the placed pieces
    # by their true row and by their true column.
    by_row: dict[int, list[float]] = {}
    by_col: dict[int, list[float]] = {}
    for p in per_piece:
        if p["id"] is not None and p["position_error_mm"] is not None:
            true = puzzle.pieces[p["id"]]
            by_row.setdefault(true.row, []).append(p["position_error_mm"])
            by_col.setdefault(true.col, []).append(p["position_error_mm"])
    out["median_position_error_mm_by_row"] = [statistics.median(by_row[r]) if r in by_row else None for r in range(puzzle.config.rows)]
    out["median_position_error_mm_by_col"] = [statistics.median(by_col[c]) if c in by_col else None for c in range(puzzle.config.cols)]
    # Seams: each true neighbour pair of placed pieces, how far b sits from where a says.
    seams = []
    placed_ids = {ids[r.piece]: names_by_view[r.piece] for r in placed}
    for a, _, b, _ in puzzle.neighbours():
        if a in placed_ids and b in placed_ids:
            want = truth.piece2world(placed_ids[a]).compose(puzzle.relative_pose(b, a))
            now = truth.piece2world(placed_ids[b])
            seams.append(math.hypot(now.x - want.x, now.y - want.y) * 1e3)
    out["max_seam_error_mm"] = max(seams, default=None)
    out["slips"] = len(truth.slip_events)
    out["by_neighbour_count"] = insertions_by_neighbour_count(per_piece)
    out["success"] = bool(
        done.failure_reason is None and len(done_ok) == out["pieces_total"] and out["max_neighbour_displacement_mm"] <= SUCCESS_NEIGHBOUR_PUSH_MM
    )
    if not out["success"] and out["failure_reason"] is None:
        bad = [p for p in per_piece if not p["success"]]
        if bad:
            out["failure_reason"] = f"{len(bad)} piece(s) not placed in tolerance: " + ", ".join(sorted({str(p['failure_reason']) for p in bad}))
        elif len(done_ok) < out["pieces_total"]:
            out["failure_reason"] = f"only {len(done_ok)} of {out['pieces_total']} pieces placed"
        else:
            out["failure_reason"] = FailureReason.NEIGHBOUR_PUSHED
    return out


def insertions_by_neighbour_count(per_piece) -> dict:
    """The insertions into one neighbour ("1") and into an L-shaped pocket ("2"), from
    `per_piece` rows of one run or of many: how many, how many in tolerance (and the
    rate), the retries, and the peak horizontal force (max and median)."""
    import statistics

    by = {}
    for k in (1, 2):
        group = [p for p in per_piece if len(p["neighbours_at_insertion"]) == k]
        if group:
            ok = sum(bool(p["success"]) for p in group)
            peaks = [p["peak_horizontal_force_n"] for p in group]
            by[str(k)] = {
                "insertions": len(group),
                "success": ok,
                "success_rate": ok / len(group),
                "retries": sum(p["retries"] for p in group),
                "peak_horizontal_force_n": max(peaks),
                "median_peak_horizontal_force_n": statistics.median(peaks),
            }
    return by


def _write_outputs(out: Path, result: dict, history, cell) -> None:
    """result.json (last), forces.csv, overview.png and the whole run's force plot, each
    written whole and stamped with one run id (`RunWriter`)."""
    import cv2

    from jigsawbot.assembly.motion import ForceHistory
    from jigsawbot.experiments.outputs import RunWriter

    files = RunWriter(out)
    files.csv("forces.csv", ForceHistory.COLUMNS, history.rows)
    files.png("overview.png", cv2.cvtColor(cell.render_overview(), cv2.COLOR_RGB2BGR))
    if result.get("video"):
        files.adopt(Path(result["video"]).name)
    files.finish("result.json", result)
