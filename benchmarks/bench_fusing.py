"""What fusing settled pieces into static geometry would save: MuJoCo steps/s of an R x C
cell with every piece resting, as built (sleeping and parking on) and with all but two
pieces fused in each of three ways, against the two-piece cell in the same run. Prints
JSON. A measurement for choosing the way (issue "A 100-piece puzzle", item 2): nothing
in the cell fuses pieces yet.

    python benchmarks/bench_fusing.py [--grid 10x10] [--steps 500] [--rounds 7] [--out FILE]

The ways, each a recompile of the cell's `MjSpec` (`MjSpec.recompile`, which carries the
state over; its wall time is reported):

- `static_all_geoms`: the piece's free joint removed (a static body), every geom kept;
- `static_visual_only`: a static body with only its visual mesh (what the camera needs;
  nothing can touch it);
- `world_visual_only`: the visual mesh moved into the world body, the piece's body gone;
- `world_visual_empty_body`: the same, with the piece's body kept, empty and static, so
  that the bodies keep their order (see `docs/results/README.md` on why the order matters).

Steps are `mj_step(model, data, 5)` (one control tick; the cell's own per-tick Python
work left out, so that every case runs the same loop), in round-robin blocks, each figure
the median of its blocks.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

from _report import emit

os.environ.setdefault("MUJOCO_GL", "egl")


def build(rows: int, cols: int):
    from jigsawbot.geometry import PuzzleConfig, generate_puzzle
    from jigsawbot.sim import build_cell
    from jigsawbot.sim.config import config_for_grid

    puzzle = generate_puzzle(PuzzleConfig(rows=rows, cols=cols, seed=0))
    n = rows * cols
    cell = build_cell(puzzle=puzzle, config=config_for_grid(rows, cols), seed=0, pieces=list(range(n)), handles=[True] * n)
    cell.step(1500)  # settle: resting pieces fall asleep
    return cell


def fused(cell, way: str, keep: int = 2):
    """(model, data, recompile wall s) of `cell` with pieces `keep`.. fused in `way`."""
    import mujoco

    spec = cell.spec.copy() if hasattr(cell.spec, "copy") else cell.spec
    m, d = cell.physics.model, cell.physics.data
    for k, name in enumerate(cell.physics.piece_names):
        if k < keep:
            continue
        body = spec.body(name)
        xpos = d.xpos[m.body(name).id].tolist()
        xquat = d.xquat[m.body(name).id].tolist()
        body.pos, body.quat = xpos, xquat  # fused where it rests now
        spec.delete(body.joints[0])
        if way == "static_all_geoms":
            continue
        for g in list(body.geoms):
            if not g.name.endswith("/visual"):
                spec.delete(g)
        if way in ("world_visual_only", "world_visual_empty_body"):
            (vis,) = list(body.geoms)
            g = spec.worldbody.add_geom()
            g.name, g.type, g.meshname = f"{name}/fused", vis.type, vis.meshname
            g.pos, g.quat, g.rgba = xpos, xquat, list(vis.rgba)
            g.group, g.contype, g.conaffinity = vis.group, 0, 0
            spec.delete(vis)
            if way == "world_visual_only":
                spec.delete(body)
    t0 = time.perf_counter()
    m2, d2 = spec.recompile(m, d)
    wall = time.perf_counter() - t0
    mujoco.mj_forward(m2, d2)
    return m2, d2, wall


def main() -> int:
    import mujoco

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", default="10x10")
    ap.add_argument("--steps", type=int, default=500, help="steps per block")
    ap.add_argument("--rounds", type=int, default=7, help="blocks per case, round-robin over the cases")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    rows, cols = (int(v) for v in args.grid.lower().split("x"))
    two = build(1, 2)
    cases = {"two_pieces": (two.physics.model, two.physics.data, None)}
    ways = ("static_all_geoms", "static_visual_only", "world_visual_only", "world_visual_empty_body")
    for way in ways:  # each from a fresh cell: a recompile changes the spec in place
        big = build(rows, cols)
        if way == ways[0]:
            cases["as_built"] = (big.physics.model, big.physics.data, None)
            big = build(rows, cols)
        cases[way] = fused(big, way)
    rates: dict[str, list[float]] = {k: [] for k in cases}
    for k, (m, d, _) in cases.items():
        mujoco.mj_step(m, d, 200)  # warm
    for _ in range(args.rounds):
        for k, (m, d, _) in cases.items():
            t0 = time.perf_counter()
            for _ in range(args.steps // 5):
                mujoco.mj_step(m, d, 5)
            rates[k].append((args.steps // 5) * 5 / (time.perf_counter() - t0))
    base = statistics.median(rates["two_pieces"])
    rows_out = []
    for k, (m, d, wall) in cases.items():
        med = statistics.median(rates[k])
        rows_out.append({"case": k, "steps_per_s": med, "ratio_to_two_pieces": med / base, "blocks": rates[k],
                         "ngeom": int(m.ngeom), "nbody": int(m.nbody), "nv": int(m.nv), "recompile_wall_s": wall})
        print(f"{k}: {med:,.0f} steps/s, {med / base:.2f} of two pieces, ngeom {m.ngeom}, nv {m.nv}", file=sys.stderr)
    report = {"grid": args.grid, "pieces_fused": rows * cols - 2, "steps_per_block": args.steps, "rounds": args.rounds,
              "statistic": "median of the blocks", "cpus": os.cpu_count(), "load_average": os.getloadavg(),
              "rows": rows_out}
    return emit(report, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
