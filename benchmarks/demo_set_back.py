"""A placed piece knocked out of place, and set back by the robot (issue: varied and real
shapes, item 3): a 1 x 3 puzzle whose first piece is knocked by 1.5 mm (twice the fit
clearance) once it is down. The next piece's re-observation finds it moved, the robot
lifts it by its handle and sets it down where it was left, then nests the next piece.

Writes the run's folder (result.json, forces.csv, overview.png) and the force history of
the piece whose insertion did the set-back, and prints a JSON summary:

    MUJOCO_GL=egl python benchmarks/demo_set_back.py --out docs/results/puzzle/set-back

The knock is the world's doing (`Cell.displace_piece`), seen by the job only through its
camera. The score's pushes count the knock itself (the knocked piece's `max_push_mm`).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

from jigsawbot.experiments.provenance import versions
from jigsawbot.experiments.puzzle_run import run_puzzle

KNOCK_M = (1.2e-3, 0.9e-3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="the run's folder")
    ap.add_argument("--seed", type=int, default=4)
    args = ap.parse_args()
    knocked: dict = {}

    def knock(cell, truth, rec, names_by_view) -> None:
        if rec.slot == (0, 0) and rec.success and not knocked:
            name = names_by_view[rec.piece]
            knocked.update(name=name, left=truth.piece2world(name))
            cell.displace_piece(name, *KNOCK_M)

    result = run_puzzle(1, 3, seed=args.seed, out_dir=args.out, world_hook=knock)
    rows = {tuple(p["slot"]): p for p in result["per_piece"]}
    set_back = rows[(0, 1)]["neighbours_set_back"]
    summary = {
        "command": "python " + " ".join(sys.argv),
        "knock_mm": [v * 1e3 for v in KNOCK_M],
        "knock_total_mm": math.hypot(*KNOCK_M) * 1e3,
        "set_back": set_back,
        "pieces_in_tolerance": result["pieces_in_tolerance"],
        "pieces_total": result["pieces_total"],
        "per_piece": {f"{k[0]},{k[1]}": {key: rows[k][key] for key in ("position_error_mm", "rotation_error_deg", "max_push_mm", "success")}
                      for k in sorted(rows)},
        "versions": versions(),
    }
    if set_back:
        subprocess.run([sys.executable, "-c", "from jigsawbot.cli import main; main()", "forces", str(args.out), "--piece", "0,1"], check=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k != "versions"}, indent=2))


if __name__ == "__main__":
    main()
