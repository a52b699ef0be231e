"""Success of a sweep's trials split by the moving side's kind as vision saw it (a tab
nested into a blank, or a blank over a tab), with Wilson 95 % intervals, and how often
vision's kind matched the truth.

    python benchmarks/sweep_by_case.py docs/results/no-error-50 [--out FILE]

Reads the folder's trials.csv (one row per trial, the kind in its `extra` column) and
prints one JSON object.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from _report import emit

from jigsawbot.experiments.stats import wilson_interval


def by_case(rows: list[dict]) -> dict:
    cases: dict[str, dict] = {}
    for row in rows:
        if row.get("status") != "ok":
            continue
        extra = json.loads(row["extra"]) if row.get("extra") else {}
        kind = extra.get("moving_side_kind") or "unknown"
        c = cases.setdefault(kind, {"trials": 0, "successes": 0, "kind_correct": 0, "failures": []})
        c["trials"] += 1
        ok = row.get("success") in ("True", "true", True)
        c["successes"] += ok
        c["kind_correct"] += bool(extra.get("vision", {}).get("moving_side_kind_correct"))
        if not ok:
            c["failures"].append({"seed": int(row["seed"]), "rot_error_deg": float(row["rot_error_deg"]), "reason": row.get("failure_reason")})
    for c in cases.values():
        lo, hi = wilson_interval(c["successes"], c["trials"])
        c.update(rate=c["successes"] / c["trials"], ci95=[lo, hi])
    total = sum(c["trials"] for c in cases.values())
    wins = sum(c["successes"] for c in cases.values())
    return {"trials": total, "successes": wins, "rate": wins / total if total else None, "by_moving_side_kind": cases}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    path = args.folder / "trials.csv"
    if not path.is_file():
        print(f"error: {path} does not exist", file=sys.stderr)
        return 2
    with open(path, newline="") as fh:
        report = {"folder": str(args.folder), **by_case(list(csv.DictReader(fh)))}
    return emit(report, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
