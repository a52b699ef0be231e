"""Wall time of whole simulated assemblies, one at a time in this process; prints JSON
with the median (and range) of wall and simulated time over the seeds.

    python benchmarks/bench_assembly.py --seeds 0 1 2 3 4
"""

from __future__ import annotations

import argparse
import statistics
import sys

from _report import emit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--rot-error", type=float, default=0.0)
    args = ap.parse_args()
    from jigsawbot.experiments.run import run_assembly

    runs = []
    for seed in args.seeds:
        r = run_assembly(seed=seed, rot_error_deg=args.rot_error)
        runs.append({"seed": seed, "success": r["success"], "wall_time_s": r["wall_time_s"], "sim_time_s": r["sim_time_s"]})
        print(f"seed {seed}: {r['wall_time_s']:.1f} s wall, {r['sim_time_s']:.1f} s simulated", file=sys.stderr)
    walls = [r["wall_time_s"] for r in runs]
    sims = [r["sim_time_s"] for r in runs]
    emit(
        {
            "runs": runs,
            "wall_time_s": {"median": statistics.median(walls), "min": min(walls), "max": max(walls)},
            "sim_time_s": {"median": statistics.median(sims), "min": min(sims), "max": max(sims)},
            "real_time_factor_median": statistics.median(s / w for s, w in zip(sims, walls)),
        },
        None,
    )


if __name__ == "__main__":
    main()
