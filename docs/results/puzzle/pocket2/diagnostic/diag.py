"""Diagnostic (experiment side only): every piece's true pose every 50 ms, with the job's
phase and current slot, and the final fit's reference yaw of each piece. Usage:
diag.py GRID SEED OUT.json [rot trans]"""
import json
import math
import sys

import numpy as np

import jigsawbot.assembly.job as jobmod
import jigsawbot.assembly.puzzle_job as pjmod
import jigsawbot.experiments.puzzle_run as pr

grid, seed, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
rot = float(sys.argv[4]) if len(sys.argv) > 4 else 0.0
trans = float(sys.argv[5]) if len(sys.argv) > 5 else 0.0
rows, cols = pr.parse_grid(grid)

G = {"job": None, "pj": None, "samples": [], "cell": None}

_aj_init = jobmod.AssemblyJob.__init__


def aj_init(self, *a, **k):
    _aj_init(self, *a, **k)
    G["job"] = self


jobmod.AssemblyJob.__init__ = aj_init
_pj_init = pjmod.PuzzleJob.__init__


def pj_init(self, *a, **k):
    _pj_init(self, *a, **k)
    G["pj"] = self


pjmod.PuzzleJob.__init__ = pj_init
from jigsawbot.frames import Pose2
G["beliefs"] = []
G["slot_piece"] = {}
_po = pjmod.PuzzleJob._place_one
def truth_err(self, piece, seen):
    import shapely
    from jigsawbot.vision.track import fit_outline
    cell = G["cell"]
    if "staged0" not in G:
        G["staged0"] = [s.centroid_m.copy() for s in self.staged]
    c = G["staged0"][piece]
    name = min(cell.start_poses, key=lambda n: (cell.start_poses[n].x - c[0]) ** 2 + (cell.start_poses[n].y - c[1]) ** 2)
    pl = cell.placements[list(cell.piece_names).index(name)]
    poly = pl.piece.outline_in(cell.physics.piece2world(name))
    pts = np.asarray(shapely.segmentize(poly, 0.1e-3).exterior.coords)
    f = fit_outline(seen.outline_m, pts, trims_m=(1e-3, 0.3e-3))
    return f.pose.theta, f.rms_m
def place_one(self, sp, k, total):
    G["slot_piece"][sp.slot] = sp.piece
    if not G.get("staged_err_done"):
        G["staged_err_done"] = True
        G["staged_err"] = [truth_err(self, i, s) for i, s in enumerate(self.staged)]
    rec = _po(self, sp, k, total)
    if sp.slot in self.placed:
        b = Pose2.fit(self.staged[sp.piece].outline_m, self.placed[sp.slot].outline_m)
        G["beliefs"].append((self.cell.robot.time_s(), "placed", list(sp.slot), list(sp.slot), b.theta, b.x, b.y, truth_err(self, sp.piece, self.placed[sp.slot])))
    return rec
pjmod.PuzzleJob._place_one = place_one
_ro = pjmod.PuzzleJob._reobserve
_look = None
def reobserve(self, neighbours, rec, slot, set_back=True):
    cell = self.cell
    orig = cell.look
    def look(xy):
        im, arm = orig(xy)
        G.setdefault("looks", []).append((list(slot), [list(n) for n in neighbours], np.asarray(im).tolist() if False else None, list(arm), list(map(float, xy))))
        G.setdefault("images", []).append(np.asarray(im))
        return im, arm
    cell.look = look
    n_before = len(G.get("images", []))
    before = {k: v.outline_m.copy() for k, v in self.placed.items()}
    try:
        _ro(self, neighbours, rec, slot, set_back)
    finally:
        cell.look = orig
    if set_back and len(G.get("images", [])) > n_before:
        import shapely
        from jigsawbot.vision.shape import trace_regions
        from jigsawbot.vision.match import PlaneFrame
        seens = []
        for ii in range(n_before, len(G["images"])):
            im = G["images"][ii]; arm = G["looks"][ii][3]
            outl = trace_regions(im, self.placed[neighbours[0]].polarity)
            seens.append(PlaneFrame(self.cam, tuple(arm)).to_plane(np.concatenate(outl)))
        seen = seens[0]
        truth = {}
        for k in before:
            piece = G["slot_piece"][k]
            c = G["staged0"][piece]
            sc = G["cell"]
            name = min(sc.start_poses, key=lambda n: (sc.start_poses[n].x - c[0]) ** 2 + (sc.start_poses[n].y - c[1]) ** 2)
            pl = sc.placements[list(sc.piece_names).index(name)]
            poly = pl.piece.outline_in(sc.physics.piece2world(name))
            truth[k] = np.asarray(shapely.segmentize(poly, 0.1e-3).exterior.coords)
        G.setdefault("dumps", []).append(dict(slot=slot, neighbours=list(neighbours), seen=seen, seens=seens, arm=arm, before=before,
            after={k: v.outline_m.copy() for k, v in self.placed.items()}, truth=truth, rots=dict(self.rots)))
        G["cam"] = self.cam
    for nb in neighbours:
        b = Pose2.fit(self.staged[G["slot_piece"][nb]].outline_m, self.placed[nb].outline_m)
        G["beliefs"].append((self.cell.robot.time_s(), "reobs", list(slot), list(nb), b.theta, b.x, b.y, truth_err(self, G["slot_piece"][nb], self.placed[nb])))
pjmod.PuzzleJob._reobserve = reobserve

_build = pr.build_puzzle_cell


def build(*a, **k):
    cell = _build(*a, **k)
    G["cell"] = cell
    names = list(cell.piece_names)

    def hook():
        ph = None
        slot = None
        j = G["job"]
        if j is not None:
            try:
                ph = str(j.motion.phase)
            except Exception:
                pass
        pj = G["pj"]
        if pj is not None and getattr(pj, "_current", None) is not None:
            slot = list(pj._current.slot)
        poses = {}
        for n in names:
            p = cell.physics.piece2world(n)
            poses[n] = (p.x, p.y, p.theta)
        ph_ = cell.physics
        wy = float(ph_.data.qpos[ph_.arm_qpos[3]])
        ty = None
        if j is not None:
            try:
                ty = float(j.motion.target.yaw)
            except Exception:
                pass
        poses["_arm"] = (float(ph_.data.qpos[ph_.arm_qpos[0]]), float(ph_.data.qpos[ph_.arm_qpos[1]]), wy, ty, ph_.finger_forces_list())
        G["samples"].append((cell.time_s, ph, slot, poses))

    cell.add_frame_hook(hook, every_s=0.05)
    return cell


pr.build_puzzle_cell = build
_score = pr.score_puzzle


def score(cell, truth, done, names_by_view, watcher):
    res = _score(cell, truth, done, names_by_view, watcher)
    puzzle = cell.puzzle
    ids = {k: truth.placement(n).piece.id for k, n in names_by_view.items()}
    placed = [r for r in done.pieces if r.success]
    solved = {r.piece: puzzle.pieces[ids[r.piece]].solved_pose for r in placed}
    now = {r.piece: truth.piece2world(names_by_view[r.piece]) for r in placed}
    fit = pr.rigid_fit(solved, now)
    G["ref"] = {names_by_view[k]: [fit.compose(solved[k]).x, fit.compose(solved[k]).y, fit.compose(solved[k]).theta] for k in solved}
    G["slot_of"] = {names_by_view[r.piece]: list(r.slot) for r in done.pieces}
    return res


pr.score_puzzle = score

import atexit
res = pr.run_puzzle(rows, cols, seed=seed, rot_error_deg=rot, trans_error_mm=trans, out_dir=out + ".d")
json.dump({"staged_err": G.get("staged_err"), "slot_piece": {f"{k[0]},{k[1]}": v for k, v in G["slot_piece"].items()}, "beliefs": G["beliefs"], "ref": G["ref"], "slot_of": G["slot_of"], "samples": G["samples"],
           "per_piece": [{k: p.get(k) for k in ("name", "slot", "strategy", "rotation_error_deg", "position_error_mm", "success", "failure_reason",
                                                  "neighbour_turn_deg", "yaw_to_plan_deg", "block_turn_deg", "phases")} for p in res["per_piece"]],
           "summary": {k: res.get(k) for k in ("success", "pieces_in_tolerance", "pieces_total", "max_rotation_error_deg", "slips")}},
          open(out, "w"))
print(json.dumps({k: res.get(k) for k in ("success", "pieces_in_tolerance", "pieces_total", "max_rotation_error_deg", "max_position_error_mm", "slips")}))

np.savez_compressed(out + ".images.npz", *G.get("images", []))
json.dump(G.get("looks", []), open(out + ".looks.json", "w"))

import pickle
pickle.dump({"dumps": G.get("dumps", []), "cam": G.get("cam")}, open(out + ".dumps.pkl", "wb"))
