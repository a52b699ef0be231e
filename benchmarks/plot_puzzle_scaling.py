"""Wall time and simulated time per piece of whole-puzzle runs against the number of
pieces, from any results given: `jigsawbot assemble --grid ... --json` outputs or
`result.json` files, `benchmarks/sweep_puzzle.py` JSON (`per_run`), files with a `runs`
list, JSON lines, or a sweep's `trials.csv` (its `extra` column):

    python benchmarks/plot_puzzle_scaling.py docs/results/puzzle/*.json docs/results/puzzle/sweep-3x3-zero/trials.csv \\
        --zero-error-only --out docs/results/puzzle/time-per-piece.png

Prints, as JSON, the median per grid of the wall time per piece (the whole run's wall time
over its pieces), the simulated time per piece, and each grid's wall time per piece over
the 3 x 3's. Wall times are only comparable between runs made on the same machine under
the same load; the simulated time is the machine-independent part.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _rows(path: Path) -> list[dict]:
    """Every run in `path` as a dict with grid, wall_time_s, sim_time_s and the errors."""
    if path.suffix == ".csv":
        out = []
        with path.open(newline="") as f:
            for r in csv.DictReader(f):
                extra = json.loads(r.get("extra") or "{}")
                if "grid" not in extra or not r.get("wall_time_s"):
                    continue
                out.append({"grid": extra["grid"], "wall_time_s": float(r["wall_time_s"]), "sim_time_s": float(r["sim_time_s"]),
                            "rot_error_deg": float(r["rot_error_deg"]), "trans_error_mm": float(r["trans_error_mm"]),
                            "cut": extra.get("cut", "regular"), "source": str(path)})
        return out
    text = path.read_text()
    docs = [json.loads(line) for line in text.splitlines() if line.strip()] if path.suffix == ".jsonl" else [json.loads(text)]
    out = []
    for doc in docs:
        runs = next((doc[k] for k in ("per_run", "runs") if isinstance(doc.get(k), list)), [doc])
        for run in runs:
            if isinstance(run, dict) and "grid" in run and run.get("wall_time_s") is not None:
                out.append({**run, "source": str(path)})
    return out


def _pieces(grid: str) -> int:
    r, c = (int(v) for v in grid.lower().split("x"))
    return r * c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="PNG to write")
    ap.add_argument("--zero-error-only", action="store_true", help="only runs without injected error")
    args = ap.parse_args()
    runs = [r for f in args.files for r in _rows(f)]
    if args.zero_error_only:
        runs = [r for r in runs if not r.get("rot_error_deg") and not r.get("trans_error_mm")]
    if not runs:
        raise SystemExit("no whole-puzzle runs with a wall time in the files given")
    by_grid: dict[str, list[dict]] = {}
    for r in runs:
        by_grid.setdefault(r["grid"], []).append(r)
    grids = sorted(by_grid, key=_pieces)
    summary = {}
    for g in grids:
        n = _pieces(g)
        wall = [r["wall_time_s"] / n for r in by_grid[g]]
        sim = [r["sim_time_s"] / n for r in by_grid[g]]
        summary[g] = {"pieces": n, "runs": len(wall), "wall_s_per_piece_median": statistics.median(wall),
                      "sim_s_per_piece_median": statistics.median(sim), "sources": sorted({r["source"] for r in by_grid[g]})}
    if "3x3" in summary:
        base = summary["3x3"]["wall_s_per_piece_median"]
        for g in grids:
            summary[g]["wall_per_piece_over_3x3"] = summary[g]["wall_s_per_piece_median"] / base
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for key, label, marker in (("wall_time_s", "wall time per piece", "o"), ("sim_time_s", "simulated time per piece", "s")):
        xs = [_pieces(r["grid"]) for r in runs]
        ys = [r[key] / _pieces(r["grid"]) for r in runs]
        ax.scatter(xs, ys, marker=marker, alpha=0.5, label=label)
        med = [summary[g][f"{'wall' if key == 'wall_time_s' else 'sim'}_s_per_piece_median"] for g in grids]
        ax.plot([_pieces(g) for g in grids], med, marker=marker)
    ax.set_xscale("log")
    ax.minorticks_off()  # the grids' own ticks only
    ax.set_xticks([_pieces(g) for g in grids], grids)
    ax.set_xlabel("puzzle (pieces, log scale)")
    ax.set_ylabel("seconds per piece")
    ax.set_title("whole-puzzle runs: time per piece against N")
    ax.legend()
    fig.tight_layout()
    tmp = args.out.with_name(f".{args.out.name}.tmp.png")
    fig.savefig(tmp, dpi=120)
    tmp.replace(args.out)
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
