"""The first steps of a whole puzzle's job in the cell, scored against the truth: the
robot calibrates, scans the staging area of a `config_for_grid` cell with every piece of
an R x C puzzle scattered on it, centres over each piece, runs SHAPE/CORNER on each in one
isotropic scale, and the shared solver (`jigsawbot.solve.solve_layout`) lays them out
from their shapes alone. Prints one JSON object.

    python benchmarks/eval_puzzle_vision.py --grid 3x3 --seeds 0 1 2 [--out FILE]

Scored: pieces found, and the true neighbour pairs that the layout puts side by side
(`layout_correct`: all of them, so the layout is the true one up to a turn of the whole
puzzle). The grid is given to the solver (the job knows the puzzle's size).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from _report import emit

os.environ.setdefault("MUJOCO_GL", "egl")


def one(rows: int, cols: int, seed: int) -> dict:
    import numpy as np

    from jigsawbot.assembly.job import AssemblyJob, JobResult
    from jigsawbot.geometry import PuzzleConfig, generate_puzzle
    from jigsawbot.sim import Truth, build_cell
    from jigsawbot.sim.config import config_for_grid
    from jigsawbot.solve import solve_layout

    t0 = time.perf_counter()
    puzzle = generate_puzzle(PuzzleConfig(rows=rows, cols=cols, seed=seed))
    n = rows * cols
    cell = build_cell(puzzle=puzzle, config=config_for_grid(rows, cols), seed=seed, pieces=list(range(n)), handles=[True] * n)
    job = AssemblyJob(cell.robot, cell.gripper, cell.camera, cell.sensors, cell.drawing())
    seen = JobResult()
    job.motion.tare()
    job.perceive_all(seen)
    sim_s = cell.time_s
    t1 = time.perf_counter()
    cam = seen.calibration.camera
    solution = solve_layout(seen.features, rows, cols, clearance=cell.drawing().clearance_m / cam.projection, image_scales=False)  # one camera, one scale
    solve_s = time.perf_counter() - t1
    # Scoring only: which puzzle piece each view is (the truth's nearest centre).
    truth = Truth(cell)
    poses = {cell.placements[k].piece.id: truth.piece2world(name) for k, name in enumerate(cell.piece_names)}
    centres = {pid: np.array([p.x, p.y]) for pid, p in poses.items()}
    ids = [min(centres, key=lambda pid: float(np.linalg.norm(centres[pid] - v.centroid_xy))) for v in seen.views]
    true_pairs = {frozenset((a, b)) for a, _, b, _ in puzzle.neighbours()}
    laid = {frozenset((ids[p], ids[q])) for p, _, q, _ in solution.layout.adjacent_pairs()}
    right = len(true_pairs & laid)
    cell.close()
    return {
        "grid": f"{rows}x{cols}",
        "seed": seed,
        "pieces": n,
        "pieces_found": len(seen.views),
        "distinct_pieces_identified": len(set(ids)),
        "true_pairs": len(true_pairs),
        "true_pairs_adjacent": right,
        "wrong_pairs_adjacent": len(laid - true_pairs),
        "layout_correct": right == len(true_pairs) and not (laid - true_pairs),
        "unplaced": len(solution.layout.unplaced),
        "sim_time_s": sim_s,
        "solve_s": solve_s,
        "wall_s": time.perf_counter() - t0,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", default="3x3")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    rows, cols = (int(v) for v in args.grid.lower().split("x"))
    runs = []
    for seed in args.seeds:
        r = one(rows, cols, seed)
        runs.append(r)
        print(f"{args.grid} seed {seed}: {r['pieces_found']}/{r['pieces']} found, {r['true_pairs_adjacent']}/{r['true_pairs']} pairs, "
              f"layout {'right' if r['layout_correct'] else 'wrong'}, {r['wall_s']:.1f} s", file=sys.stderr)
    report = {
        "grid": args.grid,
        "seeds": args.seeds,
        "layouts_correct": sum(r["layout_correct"] for r in runs),
        "pairs_adjacent": [sum(r["true_pairs_adjacent"] for r in runs), sum(r["true_pairs"] for r in runs)],
        "runs": runs,
    }
    return emit(report, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
