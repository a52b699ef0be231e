"""Runs with and without fusing (`jigsawbot assemble --fuse`, `jigsawbot.sim.fusing`),
compared seed by seed: outcome, pushes, slips, wall time, physics steps per wall second,
and whether the two runs are the same to the last bit (forces.csv, every column but the
run id, and result.json, every field but the run id, the wall time, the versions and the
fusing counts). Prints JSON. Each DIR is an `assemble` output folder; the runs are made
beforehand, one at a time:

    jigsawbot assemble --grid 5x5 --seed 0 --out runs/5x5-s0-plain
    jigsawbot assemble --grid 5x5 --seed 0 --out runs/5x5-s0-fuse --fuse
    python benchmarks/compare_fuse_runs.py --pairs runs/5x5-s0-plain runs/5x5-s0-fuse [...] [--out FILE]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from _report import emit

_NOT_COMPARED = {"run_id", "wall_time_s", "versions", "fusing", "files", "video"}


def _forces(folder: Path) -> list[list[str]]:
    with open(folder / "forces.csv", newline="") as f:
        rows = list(csv.reader(f))
    col = rows[0].index("run_id")
    return [r[:col] + r[col + 1:] for r in rows]


def _figures(r: dict, timestep_s: float) -> dict:
    steps = r["sim_time_s"] / timestep_s
    return {
        "success": r["success"], "pieces_in_tolerance": r["pieces_in_tolerance"], "pieces_placed": r["pieces_placed"],
        "pieces_total": r["pieces_total"], "slips": r["slips"],
        "max_neighbour_displacement_mm": r["max_neighbour_displacement_mm"],
        "max_push_mm_by_piece": [p.get("max_push_mm") for p in r["per_piece"]],
        "max_position_error_mm": r["max_position_error_mm"], "sim_time_s": r["sim_time_s"], "wall_time_s": r["wall_time_s"],
        "wall_s_per_piece": r["wall_time_s"] / r["pieces_total"], "steps_per_wall_s": steps / r["wall_time_s"],
        "fusing": r.get("fusing"),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", nargs="+", type=Path, required=True, help="DIR_WITHOUT DIR_WITH, repeated")
    ap.add_argument("--timestep", type=float, default=None, help="physics time step, s (default: the cell's)")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    if len(args.pairs) % 2:
        print("--pairs needs an even number of folders (without, with)", file=sys.stderr)
        return 2
    timestep = args.timestep
    if timestep is None:
        from jigsawbot.sim.config import CellConfig

        timestep = CellConfig().timestep_s
    rows = []
    for plain, fused in zip(args.pairs[::2], args.pairs[1::2]):
        a, b = (json.loads((d / "result.json").read_text()) for d in (plain, fused))
        if (a["grid"], a["seed"]) != (b["grid"], b["seed"]) or not b.get("fusing"):
            print(f"{plain} and {fused} are not the same case without and with --fuse", file=sys.stderr)
            return 2
        differing = sorted(k for k in set(a) | set(b) if k not in _NOT_COMPARED and a.get(k) != b.get(k))
        same_forces = _forces(plain) == _forces(fused)
        fa, fb = _figures(a, timestep), _figures(b, timestep)
        rows.append({
            "grid": a["grid"], "seed": a["seed"], "without": fa, "with": fb,
            "same_to_the_last_bit": same_forces and not differing,
            "forces_csv_identical": same_forces, "result_fields_differing": differing,
            "wall_ratio_with_over_without": fb["wall_time_s"] / fa["wall_time_s"],
            "commands": [f"jigsawbot assemble --grid {a['grid']} --seed {a['seed']} --out {plain}",
                         f"jigsawbot assemble --grid {b['grid']} --seed {b['seed']} --out {fused} --fuse"],
            "versions_of_the_runs": [a.get("versions"), b.get("versions")],
        })
        print(f"{a['grid']} seed {a['seed']}: same to the last bit {rows[-1]['same_to_the_last_bit']}, "
              f"{fa['pieces_in_tolerance']}/{fa['pieces_total']} vs {fb['pieces_in_tolerance']}/{fb['pieces_total']}, "
              f"wall {fa['wall_time_s']:.0f} s vs {fb['wall_time_s']:.0f} s", file=sys.stderr)
    return emit({"timestep_s": timestep, "runs": rows}, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
