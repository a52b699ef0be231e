"""Benchmark: physics steps per second and render milliseconds per frame of the
two-piece cell. Median over several runs; one JSON object on stdout.

    python benchmarks/bench_cell.py [--runs 5] [--steps 3000] [--puzzle 1x2|3x3]

`--puzzle 3x3` (the default) benchmarks the cell the assembly runs: two neighbours from
inside a 3 x 3 puzzle, whose pieces have tabs and blanks on most sides and so more
convex parts; `1x2` the smallest cell (one tab and one blank).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time

from _report import emit

from jigsawbot.hardware import ArmPose
from jigsawbot.sim import Truth, build_cell


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--puzzle", choices=("1x2", "3x3"), default="3x3")
    args = ap.parse_args()

    t = time.perf_counter()
    if args.puzzle == "3x3":
        from jigsawbot.experiments.run import build_two_piece_cell

        cell = build_two_piece_cell(args.seed)
    else:
        cell = build_cell(seed=args.seed)
    build_s = time.perf_counter() - t
    idle, moving, grasped, cam_ms, overview_ms = [], [], [], [], []
    cell.camera.capture()  # the first frame creates the GL context
    cell.render_overview()
    p2 = Truth(cell).piece2world("piece2")
    for run in range(args.runs):
        print(f"run {run + 1}/{args.runs}", file=sys.stderr)
        t = time.perf_counter()
        cell.step(args.steps)
        idle.append(args.steps / (time.perf_counter() - t))
        here = cell.robot.measured()
        cell.robot.command(ArmPose(here.x + (0.05 if run % 2 == 0 else -0.05), here.y, here.z))
        t = time.perf_counter()
        cell.step(args.steps)
        moving.append(args.steps / (time.perf_counter() - t))
        t = time.perf_counter()
        for _ in range(args.frames):
            cell.camera.capture()
        cam_ms.append((time.perf_counter() - t) / args.frames * 1e3)
        t = time.perf_counter()
        for _ in range(args.frames):
            cell.render_overview()
        overview_ms.append((time.perf_counter() - t) / args.frames * 1e3)
    # Grasped and touching: the handle in the gripper, piece 2 pressed on the table.
    cell.gripper.open()
    cell.robot.move_to(ArmPose(p2.x, p2.y, cell.config.gripper.length_m + 0.04))
    cell.robot.move_to(ArmPose(p2.x, p2.y, cell.config.gripper.length_m + 0.006))
    cell.gripper.close(5.0)
    for _ in range(args.runs):
        t = time.perf_counter()
        cell.step(args.steps)
        grasped.append(args.steps / (time.perf_counter() - t))
    cell.close()
    emit(
            {
                "benchmark": "cell",
                "seed": args.seed,
                "puzzle": args.puzzle,
                "runs": args.runs,
                "steps_per_run": args.steps,
                "timestep_s": cell.model.opt.timestep,
                "build_s": build_s,
                "steps_per_s_idle": statistics.median(idle),
                "steps_per_s_arm_moving": statistics.median(moving),
                "steps_per_s_grasped": statistics.median(grasped),
                "render_ms_per_frame_camera_256": statistics.median(cam_ms),
                "render_ms_per_frame_overview_640x480": statistics.median(overview_ms),
                "ngeom": int(cell.model.ngeom),
                "python": platform.python_version(),
                "machine": platform.machine(),
            },
            None,
    )


if __name__ == "__main__":
    main()
