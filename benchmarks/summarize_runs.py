"""One line per whole-puzzle run folder (`jigsawbot assemble --grid/--pieces --out DIR`):
the case, the outcome, the worst piece, pushes, slips, time and the versions, from each
folder's result.json. Prints one JSON object.

    python benchmarks/summarize_runs.py RUN_DIR [RUN_DIR ...] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import emit  # noqa: E402

KEYS = ("grid", "cut", "seed", "rot_error_deg", "trans_error_mm", "success", "failure_reason", "pieces_total", "pieces_placed",
        "pieces_in_tolerance", "layout_correct", "max_position_error_mm", "max_rotation_error_deg", "max_tilt_error_deg",
        "max_neighbour_displacement_mm", "max_seam_error_mm", "slips", "sim_time_s", "wall_time_s", "run_id", "versions")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    rows = []
    for run in a.runs:
        r = json.loads((run / "result.json").read_text(encoding="utf-8"))
        row = {"run": run.name, **{k: r.get(k) for k in KEYS}}
        if r.get("traced_from"):
            row["traced_from"] = r["traced_from"]
        row["failed_pieces"] = [{k: p.get(k) for k in ("slot", "strategy", "failure_reason", "position_error_mm", "rotation_error_deg")}
                                for p in r.get("per_piece", []) if not p.get("success")]
        rows.append(row)
    emit({"runs": rows, "whole": sum(bool(r["success"]) for r in rows), "of": len(rows)}, a.out)


if __name__ == "__main__":
    main()
