"""Compare the same experiments run on several installs (e.g. MuJoCo releases), each in its
own folder, and print (and with --out write) the comparison as JSON.

    python benchmarks/compare_versions.py DIR --versions 4.0.1=401 4.1.0=410 4.2.0=dev \
        --out docs/results/mujoco-versions/comparison.json

Each version's folder DIR/<name>/ may hold: `no-error-50/trials.csv` and `rot3/trials.csv`
(`jigsawbot sweep`; or kept alone as `no-error-50-trials.csv`, `rot3-trials.csv`), `3x3-zero-error.jsonl` and `3x3-rot2-trans1.jsonl`
(`benchmarks/sweep_puzzle.py`), `overhead*.json` (`bench_overhead.py`), `resting*.json`
(`bench_resting.py`); and DIR/timing.csv rows `round,version,job,seed,user_s,sys_s,wall_s`
(`/usr/bin/time` of whole `jigsawbot assemble` runs, the versions alternated). What is
missing is left out.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path

from _report import emit


def _first(*paths: Path) -> Path:
    """The first of `paths` that exists (a sweep's folder, or its trials.csv kept alone)."""
    return next((p for p in paths if p.exists()), paths[-1])


def _sweep(path: Path) -> dict | None:
    if not path.exists():
        return None
    rows = list(csv.DictReader(path.open(encoding="utf-8")))
    pos = [float(r["position_error_mm"]) for r in rows if r["position_error_mm"]]
    rot = [float(r["rotation_error_deg"]) for r in rows if r["rotation_error_deg"]]
    return {
        "trials": len(rows),
        "successes": sum(r["success"] == "True" for r in rows),
        "failures": [{"seed": int(r["seed"]), "reason": r["failure_reason"]} for r in rows if r["success"] != "True"],
        "position_error_mm": {"median": statistics.median(pos), "max": max(pos)},
        "rotation_error_deg": {"median": statistics.median(rot), "max": max(rot)},
        "sim_time_s_median": statistics.median(float(r["sim_time_s"]) for r in rows if r["sim_time_s"]),
    }


def _puzzles(path: Path) -> dict | None:
    if not path.exists():
        return None
    runs = [json.loads(line) for line in path.open(encoding="utf-8") if line.strip()]
    return {
        "runs": len(runs),
        "fully_assembled": sum(bool(r["success"]) for r in runs),
        "pieces_placed": sum(r["pieces_placed"] for r in runs),
        "pieces_in_tolerance": sum(r["pieces_in_tolerance"] for r in runs),
        "pieces_total": sum(r["pieces_total"] for r in runs),
        "max_position_error_mm": max(r["max_position_error_mm"] for r in runs if r["max_position_error_mm"] is not None),
        "max_rotation_error_deg": max(r["max_rotation_error_deg"] for r in runs if r["max_rotation_error_deg"] is not None),
        "failures": [{"seed": r["seed"], "reason": r["failure_reason"]} for r in runs if not r["success"]],
    }


def _overhead(folder: Path) -> list[dict]:
    out = []
    for path in sorted(folder.glob("overhead*.json")):
        m = json.loads(path.read_text())["median"]
        out.append({"file": path.name, "wall_s": m["wall_s"], "raw_mj_step_s": m["raw_mj_step_s"],
                    "physics_and_controller_to_raw": m["ratio_physics_and_controller_to_raw"],
                    "whole_run_to_raw": m["ratio_whole_run_to_raw"]})
    return out


def _resting(folder: Path) -> list[dict]:
    out = []
    for path in sorted(folder.glob("resting*.json")):
        rows = {r["grid"]: r for r in json.loads(path.read_text())["rows"] if r["sleep"]}
        if "1x2" in rows and "5x5" in rows:
            out.append({"file": path.name, "two_piece_rest_steps_per_s": rows["1x2"]["rest_steps_per_s"],
                        "25_pieces_rest_steps_per_s": rows["5x5"]["rest_steps_per_s"],
                        "25_pieces_rest_ratio": rows["5x5"]["ratio_to_two_pieces"]["rest"],
                        "25_pieces_one_moving_ratio": rows["5x5"]["ratio_to_two_pieces"]["one_moving"]})
    return out


def _timing(path: Path, name: str) -> dict | None:
    if not path.exists():
        return None
    rows = [r for r in csv.DictReader(path.open()) if r["version"] == name and r["user_s"]]
    by_job: dict[str, dict] = {}
    for job in sorted({r["job"] for r in rows}):
        mine = [r for r in rows if r["job"] == job]
        by_job[job] = {"runs": len(mine),
                       "cpu_s_median": statistics.median(float(r["user_s"]) + float(r["sys_s"]) for r in mine),
                       "wall_s_median": statistics.median(float(r["wall_s"]) for r in mine)}
    return by_job or None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--versions", nargs="+", required=True, help="LABEL=SUBFOLDER, e.g. 4.0.1=401")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    report = {"versions_compared": {}}
    for item in args.versions:
        label, name = item.split("=", 1)
        d = args.folder / name
        report["versions_compared"][label] = {
            "no_error_50": _sweep(_first(d / "no-error-50" / "trials.csv", d / "no-error-50-trials.csv")),
            "rot_3deg_20": _sweep(_first(d / "rot3" / "trials.csv", d / "rot3-trials.csv")),
            "puzzle_3x3_zero_error": _puzzles(d / "3x3-zero-error.jsonl"),
            "puzzle_3x3_rot2_trans1": _puzzles(d / "3x3-rot2-trans1.jsonl"),
            "bench_overhead": _overhead(d),
            "bench_resting": _resting(d),
            "timing": _timing(args.folder / "timing.csv", name),
        }
    return emit(report, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
