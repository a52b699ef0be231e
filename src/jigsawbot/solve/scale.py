"""Per-image scale, from the consensus of a whole set of pieces.

The solver's costs never rescale one side to fit another (a side that fits only at
another scale is a wrong partner). But a folder of phone photos does not always share
one scale: the camera's distance changes from photo to photo. On the real dev set the
true partners that a side misses fit at 0.4-1.6 px RMS once one of the two is rescaled by
3-5 %, against 4-6 px as photographed, and their photos' scales differ by that much.

So each image gets one scale factor, shared by all its sides, estimated from the whole
set as a bundle adjustment on a graph:

1. From a first all-pairs cost pass, the mutual-best tab/blank pairs (each side's lowest
   cost is the other; most are true mates, some are not).
2. For each, the scale ratio that mates them best: point-to-line ICP with a fourth
   parameter, the log scale (`mate_log_scale`).
3. Per-image log scales x from x_p - x_q = log ratio_pq over all those pairs, by
   iteratively reweighted least squares (Cauchy weights, so the ratios of wrong pairs,
   which disagree with a piece's other pairs, lose their weight), with a weak pull
   towards 0 that fixes the common scale and keeps a piece with no pair at 1; then
   empirical-Bayes shrinkage of each estimate by its own noise against the spread of all.

A piece's scale is thus set by all of its sides' mates and by their other mates in turn,
never by the one pair being scored; the second cost pass then scores every pair, as
before, rigidly. On a set that does share one scale (the cell's, rendered ones) the
shrunk estimates stay within about 0.15 % of 1.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import lsqr
from scipy.spatial import cKDTree

from jigsawbot.frames import Pose2
from jigsawbot.vision.match import _resample_open

MAX_LOG_SCALE = 0.1
"""Photos of one set differ in scale by a few per cent; a pair's ratio beyond +-10 %
is taken as a wrong pair's and given no weight."""

RATIO_NOISE = 0.01
"""Cauchy scale of the reweighting (log units): about the spread of a true pair's
measured ratio on real photos, corner placement and segmentation included."""

PRIOR_WEIGHT = 0.05
"""Weight of each piece's pull towards scale 1, against 1 for each pair's equation."""


def mate_log_scale(side_a: np.ndarray, side_b: np.ndarray, iterations: int = 20, with_gap: bool = False):
    """The log of the factor by which B's side (reversed) must be scaled to mate A's side
    best (both plane-frame polylines, counter-clockwise around their own pieces):
    Kabsch on equal arc-length samples, then point-to-line Gauss-Newton over a rotation,
    a translation, a log scale about the moving points' centre and a uniform gap along
    the normals. The gap takes up an outline drawn a little too far out or in (a
    segmentation's bias, a clearance not quite undone), which would otherwise pass for a
    scale: it makes a tab look larger and its blank smaller. Hand-written like
    `jigsawbot.vision.match.fit_reversed_side`, whose rigid ICP this extends.
    with_gap: return (log scale, gap), the gap in the sides' units, positive where the two
    outlines lie apart (a clearance not undone), negative where they overlap."""
    target = _resample_open(side_a, 1200)
    moving = _resample_open(side_b[::-1], 120)
    m = Pose2.fit(moving, _resample_open(side_a, 120)).apply(moving)
    tangent = np.gradient(target, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-15)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    tree = cKDTree(target)
    last = len(target) - 1
    log_s = 0.0
    gap = 0.0
    for _ in range(iterations):
        _, idx = tree.query(m)
        keep = (idx > 0) & (idx < last)  # points past A's ends have no partner
        if keep.sum() < 10:
            break
        mk, q, nk = m[keep], target[idx[keep]], normal[idx[keep]]
        c = mk.mean(axis=0)
        r = ((mk - q) * nk).sum(axis=1)
        rel = mk - c
        perp = np.stack([-rel[:, 1], rel[:, 0]], axis=1)
        r = r + gap
        jac = np.stack([nk[:, 0], nk[:, 1], (perp * nk).sum(axis=1), (rel * nk).sum(axis=1), np.ones(len(r))], axis=1)
        delta, *_ = np.linalg.lstsq(jac, -r, rcond=None)
        gap += float(delta[4])
        ds, dth = float(delta[3]), float(delta[2])
        cs, sn = np.cos(dth), np.sin(dth)
        rot = np.array([[cs, -sn], [sn, cs]])
        m = c + np.exp(ds) * (m - c) @ rot.T + delta[:2]
        log_s += ds
        if abs(ds) < 1e-6 and abs(dth) < 1e-7:
            break
    return (log_s, gap) if with_gap else log_s


def consensus_log_scales(
    n_pieces: int,
    pairs: list[tuple[int, int, float]],
    rounds: int = 8,
) -> np.ndarray:
    """(n_pieces,) log scales x (each image's magnification relative to the set) from
    pairs (p, q, log ratio) meaning x_p - x_q = log ratio, with Cauchy-reweighted least
    squares (`RATIO_NOISE`) and a weak prior x = 0 (`PRIOR_WEIGHT`). scipy's sparse
    `lsqr` solves each round."""
    x = np.zeros(n_pieces)
    pairs = [(p, q, r) for p, q, r in pairs if abs(r) <= MAX_LOG_SCALE]
    if not pairs:
        return x
    p_idx = np.array([p for p, _, _ in pairs])
    q_idx = np.array([q for _, q, _ in pairs])
    ratio = np.array([r for _, _, r in pairs])
    k = len(pairs)
    rows = np.concatenate([np.arange(k), np.arange(k), k + np.arange(n_pieces)])
    cols = np.concatenate([p_idx, q_idx, np.arange(n_pieces)])
    weights = np.ones(k)
    for _ in range(rounds):
        w = np.sqrt(weights)
        vals = np.concatenate([w, -w, np.full(n_pieces, np.sqrt(PRIOR_WEIGHT))])
        a = sparse.csr_matrix((vals, (rows, cols)), shape=(k + n_pieces, n_pieces))
        b = np.concatenate([w * ratio, np.zeros(n_pieces)])
        x = lsqr(a, b, atol=1e-12, btol=1e-12)[0]
        resid = x[p_idx] - x[q_idx] - ratio
        weights = 1.0 / (1.0 + (resid / RATIO_NOISE) ** 2)
    # Empirical Bayes shrinkage: each estimate's noise variance (the pairs' residual
    # variance over the weight of its pairs) against the spread of the scales themselves;
    # where the images share one scale the spread is all noise and the factors stay near 1.
    per_piece = np.bincount(p_idx, weights, n_pieces) + np.bincount(q_idx, weights, n_pieces)
    has = per_piece > 0
    dof = max(weights.sum() - has.sum(), 1.0)
    noise = float((weights * resid**2).sum() / dof)
    var_p = noise / np.maximum(per_piece, 1e-9)
    spread = max(float(np.mean(x[has] ** 2) - np.mean(var_p[has])), 0.0)
    x = np.where(has, x * spread / (spread + var_p), 0.0)
    return np.clip(x, -MAX_LOG_SCALE, MAX_LOG_SCALE)


def mutual_best_pairs(mate_cost: np.ndarray) -> list[tuple[int, int]]:
    """Side pairs (i, j), i < j, each the other's lowest finite mate cost."""
    best = np.argmin(mate_cost, axis=1)
    finite = np.isfinite(mate_cost[np.arange(len(best)), best])
    return [(i, int(best[i])) for i in range(len(best)) if finite[i] and best[best[i]] == i and i < best[i]]


def image_scales(pieces, costs, clearance: float = 0.0, scales: np.ndarray | None = None, gaps: list | None = None) -> np.ndarray:
    """(N,) factors that bring each piece's image to the set's common scale, from the
    mutual-best pairs of `costs` (a `SideCosts` of `pieces`, made with the factors
    `scales`, none by default, which the result then replaces). Each pair's ratio is
    measured on the sides as `costs` saw them; the consensus adds to their log scales.
    `gaps`, if a list, receives each pair's gap (`mate_log_scale`), for `set_clearance`."""
    from jigsawbot.solve.costs import plane_sides

    n = len(pieces)
    base = np.ones(n) if scales is None else np.asarray(scales, float)
    sides = plane_sides(pieces, clearance, base)
    pairs = []
    for i, j in mutual_best_pairs(costs.mate_cost()):
        # Scaling B by exp(r) mates it with A: A's image is exp(r) times B's.
        r, gap = mate_log_scale(sides[i], sides[j], with_gap=True)
        pairs.append((i // 4, j // 4, r))
        if gaps is not None:
            gaps.append(gap)
    x = consensus_log_scales(n, pairs)
    return base * np.exp(-x)


MAX_GAP = 0.04
"""The largest gap between mated outlines, as a share of the median piece size, that
`set_clearance` takes as a set's (a generated puzzle's clearance is 1.9 %)."""

MIN_GAP_PAIRS = 8
"""`set_clearance` needs at least this many mutual-best pairs, else it keeps the clearance given."""


def set_clearance(gaps: list[float], pieces, clearance: float = 0.0) -> float:
    """The fit clearance for the whole set: the one given plus the median gap of its
    mutual-best pairs (`image_scales(gaps=...)`), within +-`MAX_GAP` of the median piece
    size. Mated outlines lie apart by a die cut's clearance, by a segmentation that
    traces every outline a little inside (or outside) the edge, or both: the same for
    every pair of one set, and, not undone, it makes a tab fit any blank about as badly as
    its own (a generated regular cut's photos: its true partner ranked first for 81 % of
    the sides at 0, 99 % at the true clearance). Most mutual-best pairs are true mates;
    the median ignores the others."""
    if len(gaps) < MIN_GAP_PAIRS:
        return clearance
    size = float(np.median([np.sqrt(p.shape.area_px) for p in pieces]))
    return clearance + float(np.clip(np.median(gaps), -MAX_GAP * size, MAX_GAP * size))
