"""Diagnostic on the experiment's side (it reads the simulator's truth; the job never sees
it): where the pieces of a whole-puzzle run turn, insertion by insertion.

Runs `jigsawbot.experiments.puzzle_run.run_puzzle` with hooks that log, as JSON lines
into OUT (rewritten atomically after each piece):

- at the start of every phase of every insertion, each placed piece's and the held
  piece's true yaw against the mated yaw to the first piece placed (`phase`, `yaws`);
- around each alignment pass of the centring (`centring._align_rotation_steps`), the held
  piece's true yaw against the mated yaw to its nearest placed neighbour (`align_start`,
  `align_end`), and through the pass, every 10 control ticks, the twist the fingers feel,
  the wrist's yaw turned and that yaw error (`comply_end`'s `series`);
- after each piece, the same as `phase` (`record`).

The wrappers only watch: they hand the controller's own steps through unchanged.

    python benchmarks/trace_align.py --grid 6x6 --seed 1 --out trace.json [--stop-after 7]
        [--rot-error 1 --trans-error 0.5] [--rigid-fit]

`--stop-after N` ends the process (without scoring) once N pieces are done; otherwise the
run is scored as `jigsawbot assemble` scores it and the result goes beside OUT as
OUT-result.json (without provenance). This is how issue 23's cause was found
(`docs/puzzle.md`, "One neighbour").
"""

from __future__ import annotations

import argparse
import json
import math
import os

from jigsawbot.assembly import centring, context as context_mod, fine, motion as motion_mod
from jigsawbot.experiments import puzzle_run
from jigsawbot.frames import wrap_angle
from jigsawbot.sim.truth import Truth


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rot-error", type=float, default=0.0)
    ap.add_argument("--trans-error", type=float, default=0.0)
    ap.add_argument("--stop-after", type=int, default=0, help="end after this many pieces (0: the whole run, scored)")
    ap.add_argument("--rigid-fit", action="store_true", help="force PuzzleJobConfig.block_fit_turns on")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    s = {"cell": None, "truth": None, "log": [], "cur": None, "done": 0, "placed": []}

    def flush() -> None:
        with open(a.out + ".tmp", "w") as f:
            json.dump(s["log"], f, indent=0)
        os.replace(a.out + ".tmp", a.out)

    build0 = puzzle_run.build_puzzle_cell

    def build(*args, **kw):
        cell = build0(*args, **kw)
        s["cell"], s["truth"] = cell, Truth(cell)
        return cell

    puzzle_run.build_puzzle_cell = build

    def pose(n):
        return s["truth"].piece2world(n)

    def held_and_neighbour():
        g = s["truth"].gripper2world()[0]
        held = min(s["truth"].piece_names, key=lambda n: math.hypot(pose(n).x - g[0], pose(n).y - g[1]))
        h = pose(held)
        others = [n for n in s["placed"] if n != held]
        nb = min(others, key=lambda n: math.hypot(pose(n).x - h.x, pose(n).y - h.y)) if others else None
        return held, nb

    def err_deg(moving, stationary):
        return math.degrees(wrap_angle(pose(moving).theta - s["truth"].mated_pose(moving, stationary).theta))

    def yaws() -> dict:
        if not s["placed"]:
            return {}
        held, _ = held_and_neighbour()
        first = s["placed"][0]
        out = {"first_raw": round(math.degrees(pose(first).theta), 3)}
        out.update({n: round(err_deg(n, first), 3) for n in s["placed"] + [held] if n != first})
        return out

    def probe(tag, **extra) -> None:
        held, nb = s["cur"] or held_and_neighbour()
        rec = {"tag": tag, "t": round(s["cell"].time_s, 3), "held": held, "nb": nb, "held_yaw_deg": math.degrees(pose(held).theta)}
        if nb is not None:
            rec["err_to_nb_deg"] = err_deg(held, nb)
            rec["nb_yaw_deg"] = math.degrees(pose(nb).theta)
        rec.update(extra)
        s["log"].append(rec)

    align0 = centring._align_rotation_steps

    def align(ctx, seam, rec):
        s["cur"] = held_and_neighbour()
        probe("align_start", pocket=seam.second_normal_xy is not None, yaw_trim=math.degrees(seam.yaw_trim_rad))
        turned = yield from align0(ctx, seam, rec)
        probe("align_end", turned_deg=None if turned is None else math.degrees(turned))
        return turned

    centring._align_rotation_steps = align
    centre0 = centring.centre_in_clearance_steps

    def centre(ctx, seam):
        s["cur"] = held_and_neighbour()
        r = yield from centre0(ctx, seam)
        probe("centre_end")
        s["cur"] = None
        return r

    centring.centre_in_clearance_steps = fine.centre_in_clearance_steps = centre
    comply0 = motion_mod.Motion.yaw_comply_steps

    def comply(self, pivot_in_gripper, **kw):
        gen, y0, series, i = comply0(self, pivot_in_gripper, **kw), self.target.yaw, [], 0
        while True:
            try:
                y = gen.send(None)
            except StopIteration as stop:
                result = stop.value
                break
            yield y
            i += 1
            if s["cur"] and s["cur"][1] and i % 10 == 1 and self._last_force is not None:
                series.append([round((i - 1) * self.config.control_period_s, 2), round(self._last_force.side_difference_n, 3),
                               round(math.degrees(self.target.yaw - y0), 3), round(err_deg(*s["cur"]), 3)])
        if s["cur"]:
            probe("comply_end", series=series, deadband=kw["deadband_n"], ticks=i)
        return result

    motion_mod.Motion.yaw_comply_steps = comply
    begin0 = context_mod.Context.begin

    def begin(self, name):
        if s["truth"] is not None:
            s["log"].append({"tag": "phase", "phase": str(name), "t": round(s["cell"].time_s, 3), "held": held_and_neighbour()[0], "yaws": yaws()})
        return begin0(self, name)

    context_mod.Context.begin = begin

    def world_hook(cell, truth, rec, names_by_view):
        if s["done"] == 0:  # the first piece, set down free: the one carried furthest
            s["placed"].append(max(truth.piece_names, key=truth.displacement_from_start_m))
        s["done"] += 1
        ends = [r for r in s["log"] if r["tag"] == "centre_end"]
        if rec.success and ends and ends[-1]["held"] not in s["placed"]:
            s["placed"].append(ends[-1]["held"])
        s["log"].append({"tag": "record", "slot": list(rec.slot), "success": rec.success, "t": cell.time_s, "yaws": yaws()})
        flush()
        if a.stop_after and s["done"] >= a.stop_after:
            os._exit(0)

    if a.rigid_fit:
        from jigsawbot.assembly import puzzle_job

        config0 = puzzle_job.PuzzleJobConfig
        puzzle_job.PuzzleJobConfig = lambda r, c: config0(r, c, block_fit_turns=True)
    rows, cols = puzzle_run.parse_grid(a.grid)
    res = puzzle_run.run_puzzle(rows, cols, seed=a.seed, rot_error_deg=a.rot_error, trans_error_mm=a.trans_error, world_hook=world_hook)
    flush()
    with open(a.out.removesuffix(".json") + "-result.json", "w") as f:
        json.dump({k: v for k, v in res.items() if k != "versions"}, f, default=str)
    print(res["pieces_in_tolerance"], "/", res["pieces_total"], "in tolerance")


if __name__ == "__main__":
    main()
