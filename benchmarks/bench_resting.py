"""Steps per second of the whole cell (robot included, `Cell.step`: MuJoCo plus the cell's
per-tick work) with N pieces lying scattered on the table, at rest and with one piece
carried by the gripper over the others, with MuJoCo's sleeping on and off. Prints JSON.

    python benchmarks/bench_resting.py [--grids 1x2 3x3 4x4 5x5] [--steps 1000] [--rounds 9] [--fuse] [--out FILE]

With `--fuse`, each grid is also measured with the cell's fusing on (`jigsawbot.sim.fusing`,
`FusingConfig` but for `settle_s`, 0.5 s here so that the bench need not wait 20 s of
simulated time): at rest every piece far from the wrist is fused; with one piece carried
30 mm above the others, what the carry comes near is brought back as it passes.

Each cell is `jigsawbot.sim.config.config_for_grid(rows, cols)` with every piece handled
and placed at random (seed 0). The target: with 25 resting pieces, at least 2/3 of
the two-piece cell's steps/s (the ratio is printed as `ratio_to_two_pieces`). All cells
are built first and measured in round-robin blocks, each figure the median of its
blocks, so that other processes' load falls on every cell alike.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

from _report import emit

os.environ.setdefault("MUJOCO_GL", "egl")


def build(rows: int, cols: int, sleep: bool, fuse: bool = False):
    import dataclasses

    from jigsawbot.geometry import PuzzleConfig, generate_puzzle
    from jigsawbot.sim import build_cell
    from jigsawbot.sim.config import config_for_grid

    puzzle = generate_puzzle(PuzzleConfig(rows=rows, cols=cols, seed=0))
    config = dataclasses.replace(config_for_grid(rows, cols), sleep=sleep)
    if fuse:
        from jigsawbot.sim.config import FusingConfig

        config = dataclasses.replace(config, fusing=FusingConfig(settle_s=0.5))
    n = rows * cols
    return build_cell(puzzle=puzzle, config=config, seed=0, pieces=list(range(n)), handles=[True] * n)


def rate(cell, steps: int, command=None) -> float:
    """Steps/s of `steps` cell steps, one control tick (5 steps) at a time, with
    `command(t)` before each tick if given (t runs on across calls)."""
    tick = 5
    t = getattr(cell, "_bench_t", 0.0)
    t0 = time.perf_counter()
    for _ in range(steps // tick):
        if command is not None:
            command(t)
            t += tick * cell.physics.timestep_s
        cell.step(tick)
    cell._bench_t = t
    return (steps // tick) * tick / (time.perf_counter() - t0)


def interleaved(cells: list, steps: int, rounds: int, commands=None) -> list[list[float]]:
    """Round-robin blocks of `steps` over all cells, `rounds` times: a load from other
    processes spreads over every cell instead of landing on one."""
    out = [[] for _ in cells]
    for _ in range(rounds):
        for i, cell in enumerate(cells):
            out[i].append(rate(cell, steps, commands[i] if commands else None))
    return out


def carry_one(cell):
    """Grasp piece 1 by its handle (set up with the simulator's truth: this is a
    benchmark, not a controller) and return a command function that swings it over the
    table at 50 mm/s, 30 mm above the others."""
    import math

    from jigsawbot.hardware import ArmPose
    from jigsawbot.sim import Truth

    p = Truth(cell).piece2world("piece1")
    cfg = cell.config
    grasp_z = cell.placements[0].piece.thickness_m + 0.006 + cfg.gripper.length_m
    cell.gripper.open()
    cell.robot.move_to(ArmPose(p.x, p.y, grasp_z + 0.03))
    cell.robot.move_to(ArmPose(p.x, p.y, grasp_z))
    cell.gripper.close(6.0)
    lift = grasp_z + 0.03
    cell.robot.move_to(ArmPose(p.x, p.y, lift))
    (x0, y0), (x1, y1) = cfg.staging_min_m, cfg.staging_max_m
    cx, cy, r = (x0 + x1) / 2, (y0 + y1) / 2, min(x1 - x0, y1 - y0) / 3

    def command(t: float) -> None:
        w = 0.05 / r  # 50 mm/s round a circle
        cell.robot.command(ArmPose(cx + r * math.cos(w * t), cy + r * math.sin(w * t), lift))

    cell.robot.move_to(ArmPose(cx + r, cy, lift))
    return command


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", nargs="+", default=["1x2", "3x3", "4x4", "5x5"])
    ap.add_argument("--steps", type=int, default=1000, help="steps per block")
    ap.add_argument("--rounds", type=int, default=9, help="blocks per cell, round-robin over the cells")
    ap.add_argument("--fuse", action="store_true", help="also each grid with the cell's fusing on")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    keys = [(g, sleep, False) for g in args.grids for sleep in (True, False)]
    if args.fuse:
        keys += [(g, True, True) for g in args.grids]
    cells = []
    for g, sleep, fuse in keys:
        r, c = (int(v) for v in g.lower().split("x"))
        cell = build(r, c, sleep, fuse)
        cell.step(1500)  # settle: resting pieces fall asleep (and, with fusing, are fused)
        cells.append(cell)
    rest = interleaved(cells, args.steps, args.rounds)
    asleep = [int((cell.data.body_awake[cell.physics.piece_body] == 0).sum()) for cell in cells]
    moving = interleaved(cells, args.steps, args.rounds, [carry_one(cell) for cell in cells])
    rows = []
    for i, ((g, sleep, fuse), cell) in enumerate(zip(keys, cells)):
        r, c = (int(v) for v in g.lower().split("x"))
        row = {"grid": g, "pieces": r * c, "sleep": sleep, "fuse": fuse,
               "rest_steps_per_s": statistics.median(rest[i]), "rest_blocks": rest[i], "pieces_asleep_at_rest": asleep[i],
               "one_moving_steps_per_s": statistics.median(moving[i]), "one_moving_blocks": moving[i],
               "pieces_awake_while_moving": int(cell.data.body_awake[cell.physics.piece_body].sum())}
        if fuse:
            f = cell.fuser
            row.update({"fusing_active": f.active, "fused_at_end": len(cell.physics.fused), "recompiles": f.swaps,
                        "recompile_wall_s": f.recompile_wall_s})
        rows.append(row)
        print(f"{g} sleep={sleep} fuse={fuse}: rest {row['rest_steps_per_s']:,.0f} steps/s ({asleep[i]} asleep), "
              f"one moving {row['one_moving_steps_per_s']:,.0f}", file=sys.stderr)
        cell.close()
    two = {row["sleep"]: row for row in rows if row["pieces"] == 2 and not row["fuse"]}
    for row in rows:
        base = two.get(row["sleep"])
        if base:
            row["ratio_to_two_pieces"] = {"rest": row["rest_steps_per_s"] / base["rest_steps_per_s"],
                                          "one_moving": row["one_moving_steps_per_s"] / base["one_moving_steps_per_s"]}
    report = {"steps_per_block": args.steps, "rounds": args.rounds, "statistic": "median of the blocks",
              "cpus": os.cpu_count(), "load_average": os.getloadavg(), "rows": rows,
              "target": "25 resting pieces >= 2/3 of the two-piece cell (sleep on)"}
    return emit(report, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
