"""How the cell's convex partition (`jigsawbot.geometry.convex_partition`, the pieces'
collision geometry) copes with every cut style and with traced real pieces: parts per
piece, the thinnest part (twice its area over its longest side: a sliver's width), and
the outline vertices. Prints one JSON object.

    python benchmarks/check_partitions.py [--seeds 0 1 2] [--grid 5] [--pieces SOLVE_OUT] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import emit  # noqa: E402

from jigsawbot.geometry import PuzzleConfig, convex_partition, generate_puzzle  # noqa: E402

STYLES = ("regular", "irregular", "varied-tabs", "wavy", "irregular+varied-tabs+wavy")


def _widths_mm(part) -> float:
    c = np.asarray(part.exterior.coords)
    longest = max(float(np.linalg.norm(c[i + 1] - c[i])) for i in range(len(c) - 1))
    return 2.0 * part.area / longest * 1e3


def measure(pieces) -> dict:
    parts, thinnest, vertices = [], [], []
    for p in pieces:
        cp = convex_partition(p.outline)
        parts.append(len(cp))
        thinnest.append(min(_widths_mm(q) for q in cp))
        vertices.append(len(p.outline_points()))
    return {
        "pieces": len(parts),
        "parts_per_piece": {"median": statistics.median(parts), "max": max(parts)},
        "thinnest_part_mm": {"min": round(min(thinnest), 3), "p05": round(float(np.percentile(thinnest, 5)), 3),
                             "median": round(statistics.median(thinnest), 3)},
        "vertices_per_piece": {"median": statistics.median(vertices), "max": max(vertices)},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--grid", type=int, default=5, help="puzzles of GRID x GRID pieces")
    ap.add_argument("--pieces", type=Path, help="also a `jigsawbot solve --out` folder's traced pieces")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    out: dict = {"styles": {}}
    for style in STYLES:
        pieces = [p for s in a.seeds for p in generate_puzzle(PuzzleConfig(rows=a.grid, cols=a.grid, seed=s, style=style)).pieces]
        out["styles"][style] = measure(pieces)
    if a.pieces is not None:
        from jigsawbot.geometry.traced import puzzle_from_solve

        sol = json.loads((a.pieces / "solution.json").read_text())
        outl = json.loads((a.pieces / "outlines.json").read_text())
        out["traced"] = measure(puzzle_from_solve(sol, outl).pieces)
        out["traced"]["source"] = str(a.pieces)
    emit(out, a.out)


if __name__ == "__main__":
    main()
