"""Env steps per second of `jigsawbot/SeamInsertion-v0` against raw `mujoco.mj_step` of the
same physics steps, as a ratio, with resets timed apart. Prints one JSON object.

    python benchmarks/bench_env.py [--seeds 1 2 3] [--ticks 200] [--resets 5] [--out FILE]

Per cell seed: the first reset (which runs calibration, scan, MATCH, pick and raw
positioning) and `--resets` later resets (which restore the snapshot) are timed on their
own. Then one episode of `--ticks` random actions (a fixed generator) is timed step by
step. The same episode is run again untimed, with the cell's full snapshot
(`CellPhysics.snapshot`) taken before every step: it is the same episode bit for bit (the
env is deterministic). The raw figure restores each snapshot and times only
`mujoco.mj_step(model, data, n)` for the n physics steps that tick took, so both sides
run the same physics steps from the same states.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from _report import emit


def _episode(env, seed: int, actions, before_step=None) -> tuple[float, list[int]]:
    """Run `actions` after reset(seed); returns the seconds inside `step` and the physics
    steps each tick took."""
    env.reset(seed=seed)
    physics = env.unwrapped.cell.physics
    wall, steps = 0.0, []
    for a in actions:
        if before_step is not None:
            before_step(physics)
        n0 = physics.steps
        t = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        wall += time.perf_counter() - t
        steps.append(physics.steps - n0)
        if term or trunc:
            break
    return wall, steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--ticks", type=int, default=200)
    ap.add_argument("--resets", type=int, default=5)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()

    import gymnasium
    import mujoco
    import numpy as np

    import jigsawbot.envs  # noqa: F401

    rows = []
    for seed in args.seeds:
        env = gymnasium.make("jigsawbot/SeamInsertion-v0", cell_seeds=[seed], max_ticks=args.ticks)
        t = time.perf_counter()
        env.reset(seed=0)
        first = time.perf_counter() - t
        later = []
        for _ in range(args.resets):
            t = time.perf_counter()
            env.reset(seed=0)
            later.append(time.perf_counter() - t)
        actions = np.random.default_rng(seed).uniform(-1, 1, (args.ticks, 5)).astype(np.float32)
        env_s, steps = _episode(env, 0, actions)
        snaps = []
        _, steps_again = _episode(env, 0, actions, before_step=lambda p: snaps.append(p.snapshot()))
        if steps_again != steps:
            print("bench_env: the replayed episode took other physics steps than the timed one", file=sys.stderr)
            return 1
        physics = env.unwrapped.cell.physics
        m, d = physics.model, physics.data
        raw_s = 0.0
        for snap, n in zip(snaps, steps):
            physics.restore(snap)
            t = time.perf_counter()
            mujoco.mj_step(m, d, n)
            raw_s += time.perf_counter() - t
        env.close()
        ticks = len(steps)
        rows.append({
            "seed": seed, "ticks": ticks, "physics_steps": int(sum(steps)),
            "env_steps_per_s": ticks / env_s, "raw_mj_step_ticks_per_s": ticks / raw_s,
            "env_over_raw": env_s / raw_s,
            "first_reset_s": first, "later_reset_s_median": statistics.median(later),
        })
    report = {
        "benchmark": "bench_env",
        "ticks": args.ticks,
        "rows": rows,
        "env_over_raw_median": statistics.median(r["env_over_raw"] for r in rows),
        "env_steps_per_s_median": statistics.median(r["env_steps_per_s"] for r in rows),
        "later_reset_s_median": statistics.median(r["later_reset_s_median"] for r in rows),
        "first_reset_s_median": statistics.median(r["first_reset_s"] for r in rows),
    }
    return emit(report, args.out)


if __name__ == "__main__":
    sys.exit(main())
