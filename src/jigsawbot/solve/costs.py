"""All-pairs side costs: every side of every piece against every side of every other piece.

Two stages, as the issue asks:

1. A cheap, fully vectorised pre-filter for all S x S side pairs (S = 4 N): each side is
   resampled at `PROFILE_SAMPLES` points by arc length, the other side is reversed (mated
   sides run in opposite directions), and the best rigid fit on those fixed correspondences
   has a closed form (2-D Kabsch: the optimal rotation's cosine and sine come from two
   sums), so the whole S x S matrix of RMS residuals is a handful of matrix products.
2. For each tab or blank side, its `refine_top` (8 to 40, `refine_top_for`) best tab/blank partners by the pre-filter
   (and whose chord lengths agree within `LENGTH_TOLERANCE`) are refitted precisely with
   `jigsawbot.vision.match.fit_reversed_side` (point-to-line ICP, no fixed correspondences,
   so a corner found a little off does not spoil the fit). The refined RMS replaces the
   pre-filter's value; the ICP optimum is never worse than the Kabsch fit it starts from,
   so refined and unrefined scores rank consistently.

Sides are never rescaled: pieces of one photo set share one scale, and a side that would
only fit at another scale is a wrong partner.

Units: the pieces' own (pixel or metric) units; scores are RMS distances in those units.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from jigsawbot.geometry import SideKind
from jigsawbot.vision.corner import PieceFeatures
from jigsawbot.vision.match import cut_line, fit_reversed_side

PROFILE_SAMPLES = 48
"""Arc-length samples per side for the pre-filter (a tab is resolved by about 15 of them)."""

LENGTH_TOLERANCE = 0.12
"""Mated sides have the same chord length; pairs differing by more than this fraction are
not refined (corner placement on real pieces is good to a few per cent)."""

def refine_top_for(n_sides: int) -> int:
    """How many pre-filter candidates of each side get the precise fit: 8, growing with
    the number of sides to 40 at 3600 sides and more. The pre-filter ranks a true partner
    lower as look-alike sides multiply (measured on a generated 30 x 30 puzzle: in its top
    6 for 61 % of the sides, top 24 for 86 %, top 50 for 96 %), while the precise fit
    ranks it first among them for 93 %."""
    return int(np.clip(n_sides // 90, 8, 40))


@dataclass(frozen=True)
class SideCosts:
    """Costs of every ordered side pair. Side `4 * p + k` is side k of piece p.

    score: (S, S) RMS fit error of side j (reversed) onto side i, in the pieces' units;
        inf on the diagonal blocks (a piece's own sides). Symmetric.
    kinds: (S,) the sides' `SideKind`s. compatible: (S, S) True where a tab meets a blank.
    refined: (S, S) True where `score` comes from the precise fit.
    lengths: (S,) chord lengths.
    """

    score: np.ndarray
    kinds: tuple[SideKind, ...]
    compatible: np.ndarray
    refined: np.ndarray
    lengths: np.ndarray

    @property
    def n_pieces(self) -> int:
        return len(self.kinds) // 4

    def mate_cost(self) -> np.ndarray:
        """The score where a tab meets a blank, inf elsewhere: what the solver uses."""
        return np.where(self.compatible, self.score, np.inf)


def _resample(points: np.ndarray, n: int) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def plane_sides(pieces: Sequence[PieceFeatures], clearance: float = 0.0) -> list[np.ndarray]:
    """Every side in the right-handed plane (u, -v); with a fit `clearance` (the gap
    between mated outlines, in the pieces' units) moved out by half of it onto the cut
    line both mates were made from (`jigsawbot.vision.match.cut_line`)."""
    flip = np.array([1.0, -1.0])
    return [cut_line(s.points_px * flip, clearance) for p in pieces for s in p.sides]


def side_profiles(sides: Sequence[np.ndarray], samples: int = PROFILE_SAMPLES) -> np.ndarray:
    """(S, samples, 2): every side resampled by arc length."""
    return np.array([_resample(s, samples) for s in sides])


def kabsch_rms(profiles: np.ndarray) -> np.ndarray:
    """(S, S) RMS residual of the best rigid fit of side j, reversed, onto side i, with
    sample m of one side matched to sample M-1-m of the other. Closed form: with both
    centred, the best rotation gives sum |p|^2 + sum |q|^2 - 2 sqrt(A^2 + B^2), where
    A = sum p.q and B = sum p x q (hand-written because it is this vectorised identity,
    not a loop of cv2/scipy calls, that makes S x S pairs cheap)."""
    centred = profiles - profiles.mean(axis=1, keepdims=True)
    m = centred.shape[1]
    px, py = centred[:, :, 0], centred[:, :, 1]
    qx, qy = px[:, ::-1], py[:, ::-1]  # reversed sides
    a = px @ qx.T + py @ qy.T
    b = px @ qy.T - py @ qx.T
    norms = (centred**2).sum(axis=(1, 2))
    resid = norms[:, None] + norms[None, :] - 2.0 * np.sqrt(a * a + b * b)
    return np.sqrt(np.maximum(resid, 0.0) / m)


FIT_CHUNK = 200
"""Side pairs per task of the precise fits."""

_SIDES: list[np.ndarray] = []


def _init_worker(sides: list[np.ndarray]) -> None:
    global _SIDES
    _SIDES = sides


def _fit_pairs(pairs: list[tuple[int, int]]) -> list[float]:
    return [fit_reversed_side(_SIDES[i], _SIDES[j])[1] for i, j in pairs]


def _precise_fits(sides: list[np.ndarray], pairs: list[tuple[int, int]], workers: int, progress) -> list[float]:
    """`fit_reversed_side` RMS of each pair, on `workers` processes (each receives the
    sides once); the results do not depend on the number of workers."""
    chunk = FIT_CHUNK
    chunks = [pairs[k : k + chunk] for k in range(0, len(pairs), chunk)]
    out: list[float] = []
    if workers <= 1 or len(chunks) < 2:
        _init_worker(sides)
        results = map(_fit_pairs, chunks)
        pool = None
    else:
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(sides,))
        results = pool.map(_fit_pairs, chunks)
    try:
        for part in results:
            out.extend(part)
            if progress is not None:
                progress(len(out), len(pairs))
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
        _init_worker([])
    return out


def side_costs(
    pieces: Sequence[PieceFeatures],
    clearance: float = 0.0,
    refine_top: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
) -> SideCosts:
    """All-pairs side costs of `pieces` (all in one scale). clearance: the fit gap between
    mated outlines in the pieces' units (0 for real pieces photographed apart, which
    touch when mated; the generator's `clearance_m` in its own units for generated ones).
    refine_top: candidates of each side refitted precisely (default `refine_top_for`).
    `progress(done, total)` is called during the precise fits, which run on `workers`
    processes."""
    n = len(pieces)
    kinds = tuple(s.kind for p in pieces for s in p.sides)
    lengths = np.array([s.length_px for p in pieces for s in p.sides])
    sides = plane_sides(pieces, clearance)
    score = kabsch_rms(side_profiles(sides))
    owner = np.repeat(np.arange(n), 4)
    score[owner[:, None] == owner[None, :]] = np.inf
    tab = np.array([k is SideKind.TAB for k in kinds])
    blank = np.array([k is SideKind.BLANK for k in kinds])
    compatible = (tab[:, None] & blank[None, :]) | (blank[:, None] & tab[None, :])
    compatible &= owner[:, None] != owner[None, :]
    close_length = np.abs(lengths[:, None] - lengths[None, :]) <= LENGTH_TOLERANCE * np.maximum(lengths[:, None], lengths[None, :])
    gated = np.where(compatible & close_length, score, np.inf)
    if refine_top is None:
        refine_top = refine_top_for(len(kinds))
    todo: set[tuple[int, int]] = set()
    for i in range(len(kinds)):
        for j in np.argsort(gated[i], kind="stable")[:refine_top]:
            if np.isfinite(gated[i, j]):
                todo.add((min(i, int(j)), max(i, int(j))))
    refined = np.zeros_like(compatible)
    ordered = sorted(todo)
    for (i, j), rms in zip(ordered, _precise_fits(sides, ordered, workers, progress)):
        rms = min(rms, score[i, j])
        score[i, j] = score[j, i] = rms
        refined[i, j] = refined[j, i] = True
    return SideCosts(score=score, kinds=kinds, compatible=compatible, refined=refined, lengths=lengths)
