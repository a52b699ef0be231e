"""The controller tick's own cost: microseconds per call of each part of one control tick
(`Motion._tick` and what `Motion._stream` adds), with the arm holding still in free space
over the two-piece cell, against `mujoco.mj_step(model, data, 5)` (one tick of physics)
timed in the same run. Prints JSON.

    python benchmarks/bench_tick.py [--seed 1] [--calls 3000] [--out FILE]

Each figure is the best of five blocks of `--calls` calls (the least disturbed by other
processes). `tick_python_us` is `Motion._tick` minus `mj_step` of one tick, the Python a
tick costs the controller and the cell: the median over 9 pairs of short blocks, each
pair timed back to back so both halves meet the same machine speed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from _report import emit

os.environ.setdefault("MUJOCO_GL", "egl")


def per_call_us(fn, calls: int, blocks: int = 5) -> float:
    best = float("inf")
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--calls", type=int, default=3000)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()

    import mujoco

    from jigsawbot.assembly.forces import ForceMonitor
    from jigsawbot.assembly.motion import Motion
    from jigsawbot.experiments.run import build_two_piece_cell

    cell = build_two_piece_cell(args.seed)
    physics, robot, sensors = cell.physics, cell.robot, cell.sensors
    monitor = ForceMonitor(sensors)
    motion = Motion(robot, monitor)
    motion.tare()
    start = motion.target
    force = motion._tick()
    measured = robot.measured()
    tick = motion.config.control_period_s
    n = args.calls
    # The same script times older checkouts (PYTHONPATH=<checkout>/src), whose monitor and
    # force had only the array forms.
    compensated = getattr(monitor, "last_compensated_list", None)
    fingers = (lambda: compensated) if compensated is not None else (lambda: monitor.last_compensated)
    in_world = getattr(force, "in_world_xyz", force.in_world)
    parts = {
        "mj_step_5": per_call_us(lambda: mujoco.mj_step(physics.model, physics.data, 5), n),
        "robot_wait_one_tick": per_call_us(lambda: robot.wait(tick), n),
        "sensors_read": per_call_us(sensors.read, n),
        "monitor_sample": per_call_us(monitor.sample, n),
        "robot_measured": per_call_us(robot.measured, n),
        "history_append": per_call_us(lambda: motion.history.append(1.0, "x", fingers(), measured), n),
        "protective_stop_watch": per_call_us(lambda: motion._watch(force, start), n),
        "command": per_call_us(lambda: motion.command(start), n),
        "force_in_world": per_call_us(lambda: in_world(measured), n),
        "motion_tick": per_call_us(motion._tick, n),
    }
    # The tick's Python by difference, taken within each of 9 short block pairs (a tick's
    # worth of physics, then a whole tick) so that both halves meet the same machine speed.
    diffs = []
    for _ in range(9):
        physics_us = per_call_us(lambda: mujoco.mj_step(physics.model, physics.data, 5), n // 5, blocks=1)
        diffs.append(per_call_us(motion._tick, n // 5, blocks=1) - physics_us)
    cell.close()
    report = {
        "seed": args.seed,
        "calls_per_block": n,
        "statistic": "best of 5 blocks, microseconds per call",
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "us_per_call": parts,
        "tick_python_us": sorted(diffs)[len(diffs) // 2],
        "tick_python_us_blocks": diffs,
        "tick_to_mj_step_ratio": parts["motion_tick"] / parts["mj_step_5"],
    }
    print(f"tick {parts['motion_tick']:.1f} us, mj_step(5) {parts['mj_step_5']:.1f} us, "
          f"Python {report['tick_python_us']:.1f} us a tick", file=sys.stderr)
    return emit(report, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
