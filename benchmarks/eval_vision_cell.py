"""Vision in the simulated cell, end to end and without shortcuts: for each seed, the
robot calibrates its camera on the cell's target, scans the table on compressed images,
centres over each piece and runs SHAPE/CORNER/MATCH (`jigsawbot.experiments.run.run_scan`).
Ground truth only scores it. Prints one JSON object:

    python benchmarks/eval_vision_cell.py --n 200 --workers 2 [--out FILE]

The targets: true pair >= 99.5 %, rotation error median <= 0.3 deg and 95th
percentile <= 1 deg, handle target error 95th percentile <= 0.5 mm; calibration within
1 % (projection, XSCALE) and 0.5 mm (offsets).
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from _report import emit


def _one(seed: int) -> dict:
    from jigsawbot.experiments.run import run_scan

    try:
        r = run_scan(seed=seed)
    except Exception as exc:  # a failed scan is a result to count, not a reason to stop
        return {"seed": seed, "error": f"{type(exc).__name__}: {exc}"}
    v, c = r["vision"], r["calibration"]
    return {
        "seed": seed,
        "true_pair": v["true_pair_chosen"],
        "rotation_error_deg": abs(v["rotation_error_deg"]),
        "target_error_mm": v["target_error_mm"],
        "projection_error_pct": abs(c["projection_error_pct"]),
        "xscale_error_pct": abs(c["xscale_error_pct"]),
        "offset_error_mm": c["offset_error_mm"],
        "scan_speedup": r["scan"]["compressed_speedup"],
        "wall_time_s": r["wall_time_s"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed-base", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for k, row in enumerate(pool.map(_one, range(args.seed_base, args.seed_base + args.n)), 1):
            rows.append(row)
            print(f"\r{k}/{args.n}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    ok = [r for r in rows if "error" not in r]

    def stat(key, q):
        return float(np.percentile([r[key] for r in ok], q)) if ok else float("nan")

    out = {
        "pairs": args.n,
        "failed_scans": [r for r in rows if "error" in r],
        "true_pair_rate": sum(r["true_pair"] for r in ok) / args.n,
        "rotation_error_deg": {"median": stat("rotation_error_deg", 50), "p95": stat("rotation_error_deg", 95), "max": stat("rotation_error_deg", 100)},
        "target_error_mm": {"median": stat("target_error_mm", 50), "p95": stat("target_error_mm", 95), "max": stat("target_error_mm", 100)},
        "calibration": {
            "projection_error_pct_max": stat("projection_error_pct", 100),
            "xscale_error_pct_max": stat("xscale_error_pct", 100),
            "offset_error_mm_max": stat("offset_error_mm", 100),
        },
        "scan_speedup_median": stat("scan_speedup", 50),
        "wall_per_pair_s_median": stat("wall_time_s", 50),
        "elapsed_s": time.perf_counter() - t0,
        "workers": args.workers,
    }
    emit(out, Path(args.out) if args.out else None)


if __name__ == "__main__":
    main()
