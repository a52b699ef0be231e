"""How far the whole-puzzle job's plan is from the true layout, before any piece moves
(scoring only: it reads the simulator's truth, the job does not). Runs the job's see,
solve and plan steps on a generated R x C cell, then fits the planned poses rigidly onto
the true solved layout and prints, as JSON, each slot's position and rotation error and
how much larger the pieces' outlines are seen than they are (area difference over the
perimeter, and the square root of the area ratio), and the plan's scale against the truth:

    MUJOCO_GL=egl python benchmarks/check_plan.py --grid 10x10 --seed 81
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import shapely

from jigsawbot.assembly.job import AssemblyJob
from jigsawbot.assembly.puzzle_job import PuzzleJob, PuzzleJobConfig, PuzzleResult
from jigsawbot.experiments.provenance import versions
from jigsawbot.experiments.puzzle_run import _errors, block_scale, build_puzzle_cell, parse_grid, rigid_fit
from jigsawbot.experiments.run import job_config
from jigsawbot.sim.truth import Truth


class _PlanOnly(PuzzleJob):
    """The job's see, solve and plan steps, and no placement."""

    def _place_one(self, sp, k, total):
        raise _Planned


class _Planned(Exception):
    pass


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grid", default="3x3")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rows, cols = parse_grid(args.grid)
    cell = build_puzzle_cell(rows, cols, args.seed)
    truth = Truth(cell)
    job = AssemblyJob(cell.robot, cell.gripper, cell.camera, cell.sensors, cell.drawing(), job_config(args.seed, 0, 0, None))
    pj = _PlanOnly(job.cell, job.config, PuzzleJobConfig(rows, cols))
    res = PuzzleResult()
    try:
        pj._run(res)
    except _Planned:
        pass
    if not res.puzzle_plan:
        raise SystemExit(f"no plan: {res.failure_reason}: {res.message}")
    start = {n: np.array([p.x, p.y]) for n, p in cell.start_poses.items()}
    name = lambda xy: min(start, key=lambda n: float(np.linalg.norm(start[n] - np.asarray(xy))))  # noqa: E731
    solved, planned, dilation, ratio = {}, {}, [], []
    for sp in res.puzzle_plan:
        n = name(res.views[sp.piece].centroid_xy)
        piece = cell.puzzle.pieces[truth.placement(n).piece.id]
        solved[sp.piece] = piece.solved_pose
        planned[sp.piece] = sp.pose.compose(truth.piece2world(n))
        true_poly, seen_poly = shapely.Polygon(piece.outline_points()), shapely.Polygon(pj.staged[sp.piece].outline_m)
        dilation.append((seen_poly.area - true_poly.area) / true_poly.length * 1e3)
        ratio.append(math.sqrt(seen_poly.area / true_poly.area))
    fit = rigid_fit(solved, planned)
    err = _errors(fit, solved, planned)
    scale = block_scale(fit, solved, planned)  # the plan's scale against the truth
    pos = [[None] * cols for _ in range(rows)]
    rot = [[None] * cols for _ in range(rows)]
    for sp in res.puzzle_plan:
        p, r = err[sp.piece]
        pos[sp.slot[0]][sp.slot[1]], rot[sp.slot[0]][sp.slot[1]] = round(p * 1e3, 3), round(math.degrees(r), 3)
    print(json.dumps({
        "grid": args.grid, "seed": args.seed,
        "plan_position_error_mm": pos, "plan_rotation_error_deg": rot,
        "outline_dilation_mm": {"median": float(np.median(dilation)), "min": float(min(dilation)), "max": float(max(dilation))},
        "outline_size_ratio_median": float(np.median(ratio)),
        "plan_scale": scale,
        "versions": versions(),
    }, indent=1))
    cell.close()


if __name__ == "__main__":
    main()
