"""Re-observation of pieces of known shape (the whole-puzzle job): fit a piece's outline,
as SHAPE saw it once on its own, to the outlines in a new image, where it may be part
of one blob with its assembled neighbours (placed pieces sit about 1.5 px apart, and the
seams seldom show). Only the parts of its outline that are still a boundary in the new
image can match; the rest (seams shared with neighbours) are trimmed away.

Frames: everything in table coordinates (metres), as `PlaneFrame` maps the images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from jigsawbot.frames import Pose2


@dataclass(frozen=True)
class OutlineFit:
    """pose: the rigid motion taking the outline from where it was expected (the
    `start` of `fit_outline`'s model points) to where it is; rms_m: RMS distance of the
    matched outline points; matched: the fraction of the outline's points that found
    the image's boundary within the final trim distance."""

    pose: Pose2
    rms_m: float
    matched: float


def fit_outline(model: np.ndarray, seen: np.ndarray, trims_m=(3e-3, 1.5e-3, 0.6e-3), iterations: int = 12) -> OutlineFit:
    """Trimmed ICP of `model` (a piece's outline where it is expected, (n, 2)) onto the
    boundary points `seen` ((m, 2), all the image's outlines), with the trim distance
    shrinking through `trims_m` so the fit first pulls in from a few millimetres away,
    then keeps only the points that lie on the boundary.

    Hand-written (like MATCH's side fit) because neither OpenCV nor scipy offers a rigid
    2-D ICP with outlier trimming; `Pose2.fit` (Kabsch) and scipy's KD-tree do the work.
    """
    model = np.asarray(model, float)
    tree = cKDTree(np.asarray(seen, float))
    pose = Pose2()
    d = np.full(len(model), np.inf)
    keep = np.zeros(len(model), bool)
    for trim in trims_m:
        for _ in range(iterations):
            moved = pose.apply(model)
            d, idx = tree.query(moved, distance_upper_bound=trim)
            keep = np.isfinite(d)
            if keep.sum() < 0.1 * len(model):
                break
            step = Pose2.fit(moved[keep], tree.data[idx[keep]])
            pose = step.compose(pose)
            if np.hypot(step.x, step.y) < 1e-6 and abs(step.theta) < 1e-6:
                break
    rms = float(np.sqrt(np.mean(d[keep] ** 2))) if keep.any() else float("inf")
    return OutlineFit(pose, rms, float(keep.mean()))


def refine_outline_fit(model: np.ndarray, seen: np.ndarray, fit: OutlineFit, trim_m: float = 0.6e-3, iterations: int = 30,
                       neighbours: int = 7) -> OutlineFit:
    """Point-to-line refinement of a `fit_outline` result: Gauss-Newton on the distances
    of `model`'s points (moved by `fit.pose`) to the tangent lines of the image's boundary
    `seen` at their nearest points (each line from the `neighbours` nearest boundary
    points, by PCA), pairs farther than `trim_m` left out. Returns the refined fit.

    Why: the point-to-point ICP of `fit_outline` stalls along a smooth outline (each
    step's nearest points lag the motion, so the rotation creeps by ever smaller steps),
    and where it stops depends on where it started. On the re-observations of a 3 x 3
    (seed 0, twelve fits against the simulator's truth, diagnostic only) it left the yaw
    up to 0.47 deg off (RMS 0.23 deg), and started from the true pose it stopped up to
    0.29 deg away from where it stopped from the job's belief; refined, the result no
    longer depends on the start and a piece seen on the optical axis is within 0.03 deg.
    Hand-written like MATCH's side fit (`vision.match.fit_reversed_sides`): neither
    OpenCV nor scipy has a rigid point-to-curve ICP."""
    model = np.asarray(model, float)
    seen = np.asarray(seen, float)
    if len(seen) < neighbours or len(model) < 3:
        return fit
    tree = cKDTree(seen)
    _, nn = tree.query(seen, k=neighbours)
    local = seen[nn] - seen[nn].mean(axis=1, keepdims=True)
    _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", local, local))
    normals = vecs[:, :, 0]  # the direction of least spread: across the boundary
    pose = fit.pose
    size = float(np.ptp(model, axis=0).max())
    for _ in range(iterations):
        moved = pose.apply(model)
        d, idx = tree.query(moved, distance_upper_bound=trim_m)
        keep = np.isfinite(d)
        if keep.sum() < 0.1 * len(model):
            return fit
        p, q, n = moved[keep], seen[idx[keep]], normals[idx[keep]]
        c = p.mean(axis=0)
        perp = np.stack([-(p[:, 1] - c[1]), p[:, 0] - c[0]], axis=1)
        jac = np.stack([n[:, 0], n[:, 1], (perp * n).sum(axis=1)], axis=1)
        delta, *_ = np.linalg.lstsq(jac, ((q - p) * n).sum(axis=1), rcond=None)
        # A small turn about c, then the translation.
        pose = Pose2(float(delta[0]), float(delta[1]), 0.0).compose(Pose2.about(c, float(delta[2]))).compose(pose)
        if np.hypot(delta[0], delta[1]) < 1e-7 * size and abs(delta[2]) < 1e-7:
            break
    d, _ = tree.query(pose.apply(model), distance_upper_bound=trim_m)
    keep = np.isfinite(d)
    rms = float(np.sqrt(np.mean(d[keep] ** 2))) if keep.any() else float("inf")
    return OutlineFit(pose, rms, float(keep.mean()))
