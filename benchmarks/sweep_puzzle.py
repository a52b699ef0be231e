"""Whole-puzzle assemblies over many seeds, one process per run,
resumable: every finished run is appended to `<out>.jsonl` at once, and a rerun skips
the seeds already there. Prints (and with --out writes) the summary as JSON.

    python benchmarks/sweep_puzzle.py --grid 3x3 --seeds 0-9 [--rot-error 2 --trans-error 1] \
        [--workers 2] --out docs/results/puzzle/3x3-zero.json

Per run the summary keeps the result's headline fields and the per-piece table; across
runs: assemblies fully right, pieces placed, per insertion by neighbour count (1 or 2)
the success rate, retries and peak horizontal force, the worst push of a placed piece,
and wall time (median, max) and wall time per piece.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import statistics
import sys
import time
from pathlib import Path

from _report import emit

os.environ.setdefault("MUJOCO_GL", "egl")

KEEP = (
    "grid", "seed", "rot_error_deg", "trans_error_mm", "success", "failure_reason", "pieces_total", "pieces_placed",
    "pieces_in_tolerance", "layout_correct", "max_position_error_mm", "max_rotation_error_deg", "max_tilt_error_deg",
    "max_neighbour_displacement_mm", "max_seam_error_mm", "slips", "peak_horizontal_force_n", "wall_time_s", "sim_time_s",
    "by_neighbour_count",
)
PIECE_KEEP = ("id", "slot", "neighbours_at_insertion", "strategy", "success", "failure_reason", "retries", "position_error_mm",
              "rotation_error_deg", "peak_horizontal_force_n", "max_push_mm", "slipped", "elbow_hit")


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def _one(args) -> dict:
    rows, cols, seed, rot, trans = args
    from jigsawbot.experiments.puzzle_run import run_puzzle

    r = run_puzzle(rows, cols, seed, rot, trans)
    row = {k: r.get(k) for k in KEEP}
    row["per_piece"] = [{k: p.get(k) for k in PIECE_KEEP} for p in r["per_piece"]]
    return row


def summarise(runs: list[dict]) -> dict:
    walls = [r["wall_time_s"] for r in runs]
    pieces = [p for r in runs for p in r["per_piece"]]
    from jigsawbot.experiments.puzzle_run import insertions_by_neighbour_count

    by = insertions_by_neighbour_count(pieces)
    return {
        "runs": len(runs),
        "fully_assembled": sum(bool(r["success"]) for r in runs),
        "layouts_correct": sum(bool(r["layout_correct"]) for r in runs),
        "pieces_in_tolerance": [sum(r["pieces_in_tolerance"] for r in runs), sum(r["pieces_total"] for r in runs)],
        "max_neighbour_displacement_mm": max((r["max_neighbour_displacement_mm"] for r in runs), default=None),
        "max_position_error_mm": max((r["max_position_error_mm"] or 0.0 for r in runs), default=None),
        "max_rotation_error_deg": max((r["max_rotation_error_deg"] or 0.0 for r in runs), default=None),
        "slips": sum(r["slips"] for r in runs),
        "by_neighbour_count": by,
        "median_wall_time_s": statistics.median(walls) if walls else None,
        "max_wall_time_s": max(walls, default=None),
        "median_wall_time_per_piece_s": statistics.median(r["wall_time_s"] / r["pieces_total"] for r in runs) if runs else None,
        "failures": [{"seed": r["seed"], "failure_reason": r["failure_reason"]} for r in runs if not r["success"]],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", default="3x3")
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--rot-error", type=float, default=0.0, help="degrees, applied to every placement")
    ap.add_argument("--trans-error", type=float, default=0.0, help="mm, applied to every placement")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    rows, cols = (int(v) for v in args.grid.lower().split("x"))
    seeds = _seeds(args.seeds)
    log = args.out.with_suffix(".jsonl") if args.out else None
    done: dict[int, dict] = {}
    if log and log.exists():
        for line in log.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                if r["rot_error_deg"] == args.rot_error and r["trans_error_mm"] == args.trans_error:
                    done[r["seed"]] = r
    todo = [(rows, cols, s, args.rot_error, args.trans_error) for s in seeds if s not in done]
    t0 = time.perf_counter()
    if todo:
        with mp.get_context("spawn").Pool(max(1, args.workers)) as pool:
            for r in pool.imap_unordered(_one, todo):
                done[r["seed"]] = r
                if log:
                    with log.open("a") as fh:
                        fh.write(json.dumps(r) + "\n")
                print(f"{args.grid} seed {r['seed']}: {'ok' if r['success'] else 'FAILED ' + str(r['failure_reason'])}, "
                      f"{r['pieces_in_tolerance']}/{r['pieces_total']} pieces, push {r['max_neighbour_displacement_mm']:.2f} mm, "
                      f"{r['wall_time_s']:.0f} s ({len(done)}/{len(seeds)})", file=sys.stderr, flush=True)
    runs = [done[s] for s in seeds]
    report = {"grid": args.grid, "seeds": seeds, "rot_error_deg": args.rot_error, "trans_error_mm": args.trans_error,
              "workers": args.workers, "sweep_wall_s": time.perf_counter() - t0, **summarise(runs), "per_run": runs}
    return emit(report, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
