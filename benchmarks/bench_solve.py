"""`jigsawbot.solve` on generated puzzles rendered as images, and on the real dev set.
Prints one JSON object (and writes it with --out).

Generated: a puzzle from `jigsawbot.geometry.generate_puzzle`, every piece rendered into
its own image (`jigsawbot.vision.synthetic.render`, dark piece on a light table), then
SHAPE + CORNER per image (on --workers processes) and `solve_layout`. Scored against the
generator's truth:

  side_rank_first  the share of interior sides (each side of every mating pair) whose
                   true partner has the lowest cost among all sides of other pieces;
  adjacency        the share of true neighbour pairs that the layout puts side by side
                   with the true sides facing (the layout is right up to a whole turn,
                   and this measure does not depend on it);
  wall_s           per stage and in total (seconds, this machine);
  fit_clearance_px the gap between mated outlines that solve estimated from the set (as
                   `jigsawbot solve` does; the generated set passes its true clearance);
  doubtful         pieces whose outline confidence is below DOUBTFUL_BELOW (`jigsawbot.solve.confidence`):
                   left out of the layout, as `jigsawbot solve` does (--use-doubtful: kept,
                   as before that option existed), so they count as misses in adjacency.

Variants (--variant, comma-separated): base (upright pieces, small turns), rotation (any
turn), aspect (cells stretched 1.3:1 .. 1.7:1), bigtabs (
the generator's most curved tabs and shoulders), noise (3 % noise, 1.5 px blur), gradient
(+-10 % brightness across the image), scale (each image's scale jittered by up to 5 %),
warped (the whole puzzle plane bent by a smooth sine displacement field, amplitude 2 %
and wavelength 0.8 of a piece, slopes up to 9 degrees: every side, shoulder and flat becomes curved, and the
mates still fit exactly, since both pieces of a seam are bent alike), warped-strong (the
same at amplitude 4 % and wavelength 0.7: slopes up to 20 degrees, far past real pieces).

    python benchmarks/bench_solve.py generated --rows 10 --cols 10 --variant base,rotation --workers 2
    python benchmarks/bench_solve.py dev --workers 2          # ../shared/data/real-pieces-100
    python benchmarks/bench_solve.py styled --style irregular --seeds 1,2,3 --workers 2 \
        --sheet docs/results/solve/sheet-irregular.png

Styled: puzzles of any cut style (`PuzzleConfig.style`) rendered as colour scans and phone
photos (`jigsawbot.vision.synthetic.render_puzzle`, conditions per seed from `scene_for`,
the recipe of docs/results/solve/held-back.md), written to files and run through what
`jigsawbot solve` runs (`pieces_in_folder`: the image reader, segmentation and CORNER;
then `solve_layout`). Scored against the render's truth:

  found            truth pieces with one detected outline (missed: none; split: several;
                   spurious: detections that are no piece);
  outline_ok       share of pieces whose outline's 95th-percentile distance from the true
                   cut outline (both ways) is <= 1 % of the piece's size (sqrt of its area);
  corners_ok       share of pieces whose four corners each lie within 2 % of the piece's
                   size of a true corner (corners_ok_5pct: within 5 %);
  corners_ok_of_outline_ok  the same among the pieces whose outline is right (CORNER
                   apart from segmentation);
  kinds_ok         share of sides whose flat / tab / blank kind is right;
  side_rank_first, adjacency as above; layout_right: every piece placed and every
                   neighbour pair side by side.

Held-back seeds and styles (docs/results/solve/held-back.md) are refused unless
--held-back is given: they are measured once, at the end.

Dev set truth: `solution.json` gives each piece's grid slot; its orientation marks were not
checked by their source and prove wrong for most pieces, so each piece's quarter turn is
derived instead: the border pieces' turns follow from their flat sides facing out; the
interior pieces (all tab-blank-tab-blank) keep a 180-degree ambiguity that tab/blank
complementarity cannot settle, and it is settled by iterated conditional modes on the
precise fit (`fit_reversed_side`) summed over the piece's four known neighbours.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

DIRS = ((-1, 0), (0, -1), (1, 0), (0, 1))
HELD_BACK_STYLE = "irregular+varied-tabs"
HELD_BACK_SEEDS = set(range(1001, 1011)) | {1100}
VARIANTS = ("base", "rotation", "aspect", "bigtabs", "warped", "warped-strong", "noise", "gradient", "scale")
MM_PER_PX = 0.3
DROP_DOUBTFUL = True
"""As `jigsawbot solve` does: doubtful pieces are left out of the layout (--use-doubtful: kept)."""
FRAME_PX = 336


def _warp(points: np.ndarray, size_m: float, seed: int, strong: bool) -> np.ndarray:
    """A smooth bend of the puzzle plane (the same for every piece of one puzzle)."""
    phase = np.random.default_rng([seed, 7]).uniform(0, 2 * np.pi, 2)
    k, a = (2 * np.pi / (0.7 * size_m), 0.04 * size_m) if strong else (2 * np.pi / (0.8 * size_m), 0.02 * size_m)
    x, y = points[:, 0], points[:, 1]
    return np.stack([x + a * np.sin(k * y + phase[0]), y + a * np.sin(k * x + phase[1])], axis=1)


@functools.lru_cache(maxsize=2)
def _puzzle(config):
    """One generated puzzle per worker process (generating 30 x 30 takes about 0.5 s)."""
    from jigsawbot.geometry import generate_puzzle

    return generate_puzzle(config)


def _render_one(args):
    """Render piece `pid` of the puzzle (config, variant, seed) and run SHAPE + CORNER.
    Returns (pid, features or None, truth side index of detected side 0, error)."""
    import shapely

    from jigsawbot.vision import extract_shape, find_corners
    from jigsawbot.vision.synthetic import ImageConditions, render

    config, variant, seed, pid, stretch = args
    puzzle = _puzzle(config)
    piece = puzzle.pieces[pid]
    rng = np.random.default_rng([seed, pid])
    theta = rng.uniform(-np.pi, np.pi) if variant != "base" else rng.uniform(-0.15, 0.15)
    scale = 1.0 + (rng.uniform(-0.05, 0.05) if variant == "scale" else 0.0)
    # Piece in the puzzle frame, stretched (aspect variant), about its own centre, turned.
    outline = shapely.Polygon(piece.solved_pose.apply(piece.outline_points())).segmentize(2e-4)
    pts = np.asarray(outline.exterior.coords)[:-1]
    corners = piece.solved_pose.apply(piece.corners)
    if variant.startswith("warped"):
        strong = variant == "warped-strong"
        pts, corners = _warp(pts, config.piece_size_m, seed, strong), _warp(corners, config.piece_size_m, seed, strong)
    pts, corners = pts * np.array([stretch, 1.0]), corners * np.array([stretch, 1.0])
    centre = corners.mean(axis=0)
    c, s = np.cos(theta), np.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    mm = MM_PER_PX * 1e-3 / scale
    shift = rng.uniform(-8, 8, 2)

    def to_px(p):
        q = (p - centre) @ rot.T / mm
        return np.stack([FRAME_PX / 2 + shift[0] + q[:, 0], FRAME_PX / 2 + shift[1] - q[:, 1]], axis=1)

    cond = {
        "noise": ImageConditions(noise_std=0.03, blur_sigma_px=1.5),
        "gradient": ImageConditions(noise_std=0.01, light_gradient=0.1),
    }.get(variant, ImageConditions(noise_std=0.01, blur_sigma_px=0.5))
    cond = ImageConditions(cond.polarity, cond.noise_std, cond.blur_sigma_px, cond.light_gradient, supersample=4)
    image = render([to_px(pts)], (FRAME_PX, FRAME_PX), cond, rng)
    try:
        f = find_corners(extract_shape(image))
    except Exception as exc:  # a benchmark counts every failure
        return pid, None, None, f"{type(exc).__name__}: {exc}"
    corners_px = to_px(corners)
    first = int(np.argmin(np.linalg.norm(corners_px - f.sides[0].start_px, axis=1)))
    return pid, f, first, None


def _score(truth_pairs, costs, layout, conf=None) -> dict:
    m = costs.mate_cost()
    first, total = 0, 0
    for a, sa, b, sb in truth_pairs:
        for i, j in ((4 * a + sa, 4 * b + sb), (4 * b + sb, 4 * a + sa)):
            total += 1
            first += bool(np.isfinite(m[i, j]) and (m[i] < m[i, j]).sum() == 0)
    adj = set(layout.adjacent_pairs())
    adj |= {(b, sb, a, sa) for a, sa, b, sb in adj}
    hits = sum((a, sa, b, sb) in adj for a, sa, b, sb in truth_pairs)
    return {
        "doubtful": None if conf is None else len(conf.doubtful),
        "interior_sides": total,
        "side_rank_first": first / max(total, 1),
        "neighbour_pairs": len(truth_pairs),
        "adjacency": hits / max(len(truth_pairs), 1),
        "unplaced": len(layout.unplaced),
    }


def generated(rows: int, cols: int, variant: str, seed: int, workers: int) -> dict:
    from jigsawbot.geometry import PuzzleConfig, generate_puzzle
    from jigsawbot.solve import solve_layout

    big = variant == "bigtabs"
    config = PuzzleConfig(rows=rows, cols=cols, seed=seed, tab_size=0.25 if big else 0.2, jitter=0.06 if big else 0.04)
    stretch = float(np.random.default_rng(seed).uniform(1.3, 1.7)) if variant == "aspect" else 1.0
    puzzle = generate_puzzle(config)
    t0 = time.perf_counter()
    jobs = [(config, variant, seed, p.id, stretch) for p in puzzle.pieces]
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            results = list(pool.map(_render_one, jobs, chunksize=8))
    else:
        results = [_render_one(j) for j in jobs]
    t1 = time.perf_counter()
    ok = [r for r in results if r[1] is not None]
    failures = [{"piece": r[0], "error": r[3]} for r in results if r[1] is None]
    index = {r[0]: k for k, r in enumerate(ok)}
    first = {r[0]: r[2] for r in ok}
    truth = []
    for a, sa, b, sb in puzzle.neighbours():
        if a in index and b in index:
            # Detected side k of a piece is its true side (first + k) % 4.
            truth.append((index[a], (sa - first[a]) % 4, index[b], (sb - first[b]) % 4))
    # The generator's fit clearance, in the images' pixels (known to the cell as well).
    sol = solve_layout([r[1] for r in ok], rows, cols, clearance=config.clearance_m / (MM_PER_PX * 1e-3), workers=workers,
                       drop_doubtful=DROP_DOUBTFUL)
    t2 = time.perf_counter()
    out = {"set": "generated", "rows": rows, "cols": cols, "pieces": rows * cols, "variant": variant, "seed": seed}
    if variant == "aspect":
        out["aspect"] = round(stretch, 3)
    out.update(_score(truth, sol.costs, sol.layout, sol.confidence))
    out.update({"shape_failures": failures, "wall_s": {"render_shape_corner": t1 - t0, "solve": t2 - t1, "total": t2 - t0}})
    return out


def dev(workers: int, root: Path, dump: Path | None = None) -> dict:
    from jigsawbot.solve import solve_layout
    from jigsawbot.vision.folder import image_files, pieces_in_folder
    from jigsawbot.vision.match import fit_reversed_side

    solution = json.loads((root / "solution.json").read_text())
    t0 = time.perf_counter()
    found, rejected = pieces_in_folder(image_files(root / "photos"), workers)
    t1 = time.perf_counter()
    sol = solve_layout([p.features for p in found], workers=workers, drop_doubtful=DROP_DOUBTFUL, estimate_clearance=True)
    t2 = time.perf_counter()
    index = {p.id: k for k, p in enumerate(found)}
    grid = [[index[str(x)] for x in row] for row in solution["rows"]]
    kinds = [[s.kind.value for s in p.features.sides] for p in found]
    flip = np.array([1.0, -1.0])

    def fit(p, sp, q, sq):
        if {kinds[p][sp], kinds[q][sq]} != {"tab", "blank"}:
            return 1e6
        return fit_reversed_side(found[p].features.sides[sp].points_px * flip, found[q].features.sides[sq].points_px * flip)[1]

    rot, ambiguous = _dev_turns(grid, kinds, fit)
    truth = []
    R, C = len(grid), len(grid[0])
    for r in range(R):
        for c in range(C):
            for d in (2, 3):
                rr, cc = r + DIRS[d][0], c + DIRS[d][1]
                if rr < R and cc < C:
                    p, q = grid[r][c], grid[rr][cc]
                    truth.append((p, (d - rot[p]) % 4, q, (d + 2 - rot[q]) % 4))
    out = {"set": "dev", "photos": str(root / "photos"), "pieces": len(found), "rejected": [r.reason for r in rejected]}
    out["layout"] = [sol.layout.rows, sol.layout.cols]
    out["truth_turns_settled_by_fit"] = ambiguous
    out.update(_score(truth, sol.costs, sol.layout, sol.confidence))
    out["wall_s"] = {"shape_corner": t1 - t0, "solve": t2 - t1, "total": t2 - t0}
    out["fit_clearance_px"] = sol.clearance
    if dump is not None:  # no true outlines here: every piece taken as right (the set is solved 100 %)
        _dump(dump, out, [p.features for p in found], sol, truth,
              [{"outline_err": None, "corner_err": None, "true_kinds": k} for k in kinds])
    return out


def _dev_turns(grid, kinds, fit):
    """Each piece's quarter turn in the true layout (see the module docstring)."""
    R, C = len(grid), len(grid[0])
    pos = {grid[r][c]: (r, c) for r in range(R) for c in range(C)}

    def inside(r, c):
        return 0 <= r < R and 0 <= c < C

    dom = {}
    for p, (r, c) in pos.items():
        dom[p] = {
            t for t in range(4)
            if all((not inside(r + DIRS[(k + t) % 4][0], c + DIRS[(k + t) % 4][1])) == (kinds[p][k] == "flat") for k in range(4))
        }

    def compatible(p, tp, q, tq, d):
        return {kinds[p][(d - tp) % 4], kinds[q][(d + 2 - tq) % 4]} == {"tab", "blank"}

    changed = True
    while changed:  # arc consistency on tab/blank complementarity
        changed = False
        for p, (r, c) in pos.items():
            for d, (dr, dc) in enumerate(DIRS):
                if inside(r + dr, c + dc):
                    q = grid[r + dr][c + dc]
                    keep = {tp for tp in dom[p] if any(compatible(p, tp, q, tq, d) for tq in dom[q])}
                    changed |= keep != dom[p]
                    dom[p] = keep
    rot = {p: min(v) if v else 0 for p, v in dom.items()}
    ambiguous = sum(len(v) > 1 for v in dom.values())
    for _ in range(5):  # iterated conditional modes on the fit
        moved = False
        for p, v in sorted(dom.items()):
            if len(v) < 2:
                continue
            r, c = pos[p]

            def cost(tp):
                return sum(
                    fit(p, (d - tp) % 4, grid[r + dr][c + dc], (d + 2 - rot[grid[r + dr][c + dc]]) % 4)
                    for d, (dr, dc) in enumerate(DIRS)
                    if inside(r + dr, c + dc)
                )

            best = min(sorted(v), key=cost)
            moved |= best != rot[p]
            rot[p] = best
        if not moved:
            break
    return rot, ambiguous


def scene_for(seed: int, big: bool = False, style_row: int = 0):
    """The render conditions of a seed (docs/results/solve/held-back.md)."""
    from jigsawbot.vision.synthetic import BACKGROUNDS, SceneConditions

    size = float(np.random.default_rng([seed, 9]).uniform(180, 320))
    if big:
        return SceneConditions(mode="scan", background=BACKGROUNDS[style_row % 5], piece_px=size, per_image=12, jpeg_quality=70)
    i = (seed - 1001) if 1001 <= seed <= 1010 else (seed - 1) % 10
    mode = "scan" if i % 2 == 0 else "photo"
    return SceneConditions(
        mode=mode, background=BACKGROUNDS[i // 2], piece_px=size, per_image=12 if mode == "scan" else 1,
        jpeg_quality=70, perspective_deg=3.0 if mode == "photo" else 0.0,
    )


def _outline_error(found_px: np.ndarray, truth_px: np.ndarray) -> float:
    """95th percentile of the distances between two closed outlines, both ways (pixels)."""
    import shapely

    a, b = shapely.Polygon(found_px), shapely.Polygon(truth_px)
    sa = np.asarray(a.exterior.segmentize(1.0).coords)
    sb = np.asarray(b.exterior.segmentize(1.0).coords)
    d = np.concatenate([shapely.distance(shapely.points(sa), b.exterior), shapely.distance(shapely.points(sb), a.exterior)])
    return float(np.percentile(d, 95))


def _match_truth(found, rendered, file_index):
    """Each detected piece's truth (image index, PieceTruth) or None: the truth outline that
    holds the detected outline's centroid."""
    import shapely

    out = []
    for fp in found:
        im = rendered.images[file_index[fp.file]]
        c = shapely.Point(*fp.features.shape.centroid_px)
        hit = [t for t in im.pieces if shapely.Polygon(t.outline_px).contains(c)]
        out.append(hit[0] if hit else None)
    return out


def styled(style: str, rows: int, cols: int, seed: int, workers: int, style_row: int = 0, keep=None, plain: bool = False, dump: Path | None = None) -> dict:
    import tempfile

    from jigsawbot.geometry import PuzzleConfig, generate_puzzle
    from jigsawbot.solve import solve_layout
    from jigsawbot.vision.folder import image_files, pieces_in_folder
    from jigsawbot.vision.synthetic import render_puzzle

    big = rows * cols > 400
    cond = scene_for(seed, big, style_row)
    if plain:
        cond = dataclasses.replace(cond, printed=False)
    puzzle = generate_puzzle(PuzzleConfig(rows=rows, cols=cols, seed=seed, style=style))
    t_gen = time.perf_counter()
    rendered = render_puzzle(puzzle, cond, seed)
    t_gen = time.perf_counter() - t_gen
    with tempfile.TemporaryDirectory(prefix="bench-styled-") as tmp:
        names = {}
        for k, im in enumerate(rendered.images):
            name = f"{k + 1:04d}{im.suffix}"
            (Path(tmp) / name).write_bytes(im.data)
            names[name] = k
        t0 = time.perf_counter()
        found, rejected = pieces_in_folder(image_files(Path(tmp)), workers)
        t1 = time.perf_counter()
    truth = _match_truth(found, rendered, names)
    per_truth: dict[int, list[int]] = {}
    for k, t in enumerate(truth):
        if t is not None:
            per_truth.setdefault(t.piece_id, []).append(k)
    single = {pid: ks[0] for pid, ks in per_truth.items() if len(ks) == 1}
    outline_err, corner_err, kinds_ok, kinds_total = [], [], 0, 0
    first_of = {}
    for pid, k in single.items():
        t, f = truth[k], found[k].features
        outline_err.append(_outline_error(f.shape.contour_px, t.outline_px) / t.size_px)
        d = np.linalg.norm(t.corners_px[:, None, :] - f.corners_px[None, :, :], axis=2)
        corner_err.append(float(d.min(axis=1).max()) / t.size_px)
        first = int(np.argmin(np.linalg.norm(t.corners_px - f.sides[0].start_px, axis=1)))
        first_of[pid] = first
        for j, side in enumerate(f.sides):
            kinds_total += 1
            kinds_ok += side.kind.value == t.side_kinds[(first + j) % 4]
    index = {pid: n for n, pid in enumerate(sorted(single))}
    feats = [found[single[pid]].features for pid in sorted(single)]
    pairs = []
    for a, sa, b, sb in puzzle.neighbours():
        if a in index and b in index:
            pairs.append((index[a], (sa - first_of[a]) % 4, index[b], (sb - first_of[b]) % 4))
    out = {"set": "styled", "style": style, "rows": rows, "cols": cols, "pieces": rows * cols, "seed": seed}
    out["scene"] = {k: getattr(cond, k) for k in ("mode", "background", "printed", "piece_px", "per_image", "jpeg_quality", "perspective_deg")}
    out["images"] = len(rendered.images)
    out["dark_edge_share"] = float(np.mean([t.dark_edge > 0.05 for im in rendered.images for t in im.pieces]))
    oe, ce = np.array(outline_err), np.array(corner_err)
    n = rows * cols
    out.update({
        "found": len(single), "missed": n - len(per_truth), "split": sum(len(v) > 1 for v in per_truth.values()),
        "spurious": sum(t is None for t in truth), "rejected": len(rejected),
        "outline_ok": float((oe <= 0.01).sum() / n), "outline_p95_rel_median": float(np.median(oe)) if len(oe) else None,
        "corners_ok": float((ce <= 0.02).sum() / n), "corners_ok_5pct": float((ce <= 0.05).sum() / n),
        # CORNER apart from segmentation: among the pieces whose outline is right.
        "corners_ok_of_outline_ok": float(((ce <= 0.02) & (oe <= 0.01)).sum() / max((oe <= 0.01).sum(), 1)),
        "kinds_ok": kinds_ok / max(kinds_total, 1),
    })
    t2 = time.perf_counter()
    if len(feats) >= 2:
        sol = solve_layout(feats, rows, cols, workers=workers, drop_doubtful=DROP_DOUBTFUL, estimate_clearance=True)
        t3 = time.perf_counter()
        if dump is not None:
            _dump(dump, out, feats, sol, pairs, [
                {"outline_err": outline_err[n], "corner_err": corner_err[n],
                 "true_kinds": [truth[single[pid]].side_kinds[(first_of[pid] + j) % 4] for j in range(4)]}
                for n, pid in enumerate(single)], order=[list(single).index(pid) for pid in sorted(single)])
        out.update(_score(pairs, sol.costs, sol.layout, sol.confidence))
        if sol.confidence is not None:
            # Is each outline's confidence honest? Per found piece (in piece-id order): its
            # confidence and whether its outline and corners are right (the targets' measures).
            errs = {pid: (outline_err[n], corner_err[n]) for n, pid in enumerate(single)}
            right = np.array([errs[pid][0] <= 0.01 and errs[pid][1] <= 0.02 for pid in sorted(single)])
            conf = np.asarray(sol.confidence.piece, float)
            sure = conf >= 0.9
            out["outline_confidence"] = {
                "sure": int(sure.sum()), "sure_right": int((sure & right).sum()),
                "doubtful": int((conf < 0.2).sum()), "doubtful_wrong": int(((conf < 0.2) & ~right).sum()),
                "wrong": int((~right).sum()), "wrong_not_doubtful": int(((conf >= 0.2) & ~right).sum()),
                "pieces": [[round(float(c), 4), bool(r), round(float(getattr(f.shape, "rim_only_share", 0.0)), 4)] for c, r, f in zip(conf, right, feats)],
            }
        out["fit_clearance_px"] = sol.clearance
        # Rank-first and adjacency over every true pair, missing pieces counting as misses.
        all_pairs = len(puzzle.neighbours())
        out["side_rank_first_all"] = out["side_rank_first"] * out["interior_sides"] / (2 * all_pairs)
        out["adjacency_all"] = out["adjacency"] * out["neighbour_pairs"] / all_pairs
        out["layout_right"] = bool(out["adjacency_all"] == 1.0)
    else:
        t3 = t2
        out.update({"side_rank_first_all": 0.0, "adjacency_all": 0.0, "layout_right": False})
    out["wall_s"] = {"render": t_gen, "pieces": t1 - t0, "solve": t3 - t2, "total": (t1 - t0) + (t3 - t2)}
    if keep is not None:
        keep.append((rendered, found, truth))
    return out


def _dump(path: Path, meta: dict, feats, sol, pairs, labels, order=None) -> None:
    """Everything the confidence fit needs of one run (`bench_confidence.py`), pickled:
    the pieces' features, the side costs, the true neighbour pairs and per-piece truth."""
    import pickle

    if order is not None:
        labels = [labels[k] for k in order]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(pickle.dumps({"meta": dict(meta), "features": list(feats), "costs": sol.costs,
                                  "scales": sol.scales, "clearance": sol.clearance, "pairs": list(pairs), "labels": labels}))
    tmp.replace(path)


def contact_sheet(rendered, found, truth, path: Path, n: int = 20, tile: int = 200) -> None:
    """Pieces of one rendered puzzle: the true cut outline and corners in green, what
    segmentation and CORNER found in red (a tile without red: the piece was missed)."""
    import cv2

    by_piece = {}
    for fp, t in zip(found, truth):
        if t is not None:
            by_piece.setdefault(t.piece_id, fp)
    tiles = []
    for pid in range(min(n, len(rendered.puzzle.pieces))):
        k, t = rendered.truth(pid)
        img = rendered.images[k].image
        lo = np.maximum(np.floor(t.outline_px.min(axis=0)).astype(int) - 8, 0)
        hi = np.minimum(np.ceil(t.outline_px.max(axis=0)).astype(int) + 8, [img.shape[1], img.shape[0]])
        crop = np.ascontiguousarray(img[lo[1] : hi[1], lo[0] : hi[0]])
        sc = tile / max(crop.shape[:2])
        crop = cv2.resize(crop, (int(crop.shape[1] * sc), int(crop.shape[0] * sc)), interpolation=cv2.INTER_AREA)

        def px(p):
            return np.round((np.asarray(p) - lo) * sc).astype(np.int32)

        cv2.polylines(crop, [px(t.outline_px)], True, (0, 255, 0), 1, cv2.LINE_AA)
        for c in px(t.corners_px):
            cv2.circle(crop, tuple(int(v) for v in c), 4, (0, 255, 0), 1, cv2.LINE_AA)
        fp = by_piece.get(pid)
        if fp is not None:
            cv2.polylines(crop, [px(fp.features.shape.contour_px)], True, (0, 0, 255), 1, cv2.LINE_AA)
            for c in px(fp.features.corners_px):
                cv2.circle(crop, tuple(int(v) for v in c), 3, (0, 0, 255), -1, cv2.LINE_AA)
        canvas = np.full((tile, tile, 3), 40, np.uint8)
        canvas[: crop.shape[0], : crop.shape[1]] = crop
        tiles.append(canvas)
    cols = 5
    while len(tiles) % cols:
        tiles.append(np.full((tile, tile, 3), 40, np.uint8))
    sheet = np.vstack([np.hstack(tiles[r * cols : (r + 1) * cols]) for r in range(len(tiles) // cols)])
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", sheet)
    tmp = path.with_suffix(".tmp.png")
    tmp.write_bytes(buf.tobytes())
    tmp.replace(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("set", choices=["generated", "dev", "styled"])
    ap.add_argument("--style", default="regular", help="styled: cut styles, comma-separated")
    ap.add_argument("--seeds", default="1", help="styled: puzzle seeds, comma-separated")
    ap.add_argument("--held-back", action="store_true", help="styled: allow the held-back seeds and style (measure them once)")
    ap.add_argument("--plain", action="store_true", help="styled: plain pieces instead of the recipe's printed ones (to measure CORNER apart from the print)")
    ap.add_argument("--sheet", default=None, help="styled: contact sheet PNG of the first puzzle ({style} in the name is replaced)")
    ap.add_argument("--rows", type=int, default=10)
    ap.add_argument("--cols", type=int, default=10)
    ap.add_argument("--variant", default="base")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real-pieces-100"))
    ap.add_argument("--out", default=None)
    ap.add_argument("--use-doubtful", action="store_true", help="keep doubtful pieces in the layout (as `jigsawbot solve --use-doubtful`)")
    args = ap.parse_args()
    global DROP_DOUBTFUL
    DROP_DOUBTFUL = not args.use_doubtful
    if args.set == "dev":
        results = [dev(args.workers, Path(args.data))]
    elif args.set == "styled":
        results = []
        seeds = [int(x) for x in args.seeds.split(",")]
        styles = args.style.split(",")
        if not args.held_back and (HELD_BACK_STYLE in styles or HELD_BACK_SEEDS & set(seeds)):
            ap.error("held-back seeds or style asked for (docs/results/solve/held-back.md): add --held-back to measure them, once")
        for row, style in enumerate(styles):
            for k, seed in enumerate(seeds):
                keep = [] if (args.sheet and k == 0) else None
                results.append(styled(style, args.rows, args.cols, seed, args.workers, row, keep, args.plain))
                r = results[-1]
                print(f"{style} seed {seed}: found {r['found']}/{r['pieces']} outline {r['outline_ok']:.3f} corners {r['corners_ok']:.3f} "
                      f"rank-first {r['side_rank_first_all']:.3f} adjacency {r['adjacency_all']:.3f}", file=sys.stderr)
                if keep:
                    contact_sheet(*keep[0], Path(args.sheet.replace("{style}", style.replace("+", "_"))))
    else:
        results = []
        for v in args.variant.split(","):
            if v not in VARIANTS:
                ap.error(f"unknown variant {v!r}; choose from {', '.join(VARIANTS)}")
            results.append(generated(args.rows, args.cols, v, args.seed, args.workers))
            print(f"{v}: adjacency {results[-1]['adjacency']:.4f}", file=sys.stderr)
    text = json.dumps(results if len(results) > 1 else results[0], indent=1, default=float)
    print(text)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
