"""All-pairs side costs: every side of every piece against every side of every other piece.

Two stages:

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

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from jigsawbot.errors import WorkerDied
from jigsawbot.geometry import SideKind
from jigsawbot.vision.corner import PieceFeatures
from jigsawbot.vision.match import cut_line, fit_reversed_side
from jigsawbot.workers import WorkerSet, count, run_each

PROFILE_SAMPLES = 48
"""Arc-length samples per side for the pre-filter (a tab is resolved by about 15 of them)."""

LENGTH_TOLERANCE = 0.12
"""Mated sides have the same chord length; pairs differing by more than this fraction are
not refined (corner placement on real pieces is good to a few per cent)."""

REFINE_MIN = 8
"""The fewest pre-filter candidates of a side that get the precise fit."""


def refine_top_for(n_sides: int) -> int:
    """How many pre-filter candidates of each side get the precise fit: 8, growing with
    the number of sides to 40 at 3600 sides and more. The pre-filter ranks a true partner
    lower as look-alike sides multiply (measured on a generated 30 x 30 puzzle: in its top
    6 for 61 % of the sides, top 24 for 86 %, top 50 for 96 %), while the precise fit
    ranks it first among them for 93 %."""
    return int(np.clip(n_sides // 90, REFINE_MIN, 40))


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

    def subset(self, pieces: Sequence[int]) -> "SideCosts":
        """The costs among `pieces` only (piece k of the result is pieces[k])."""
        s = np.array([4 * p + k for p in pieces for k in range(4)], int)
        grid = np.ix_(s, s)
        return SideCosts(score=self.score[grid], kinds=tuple(self.kinds[i] for i in s), compatible=self.compatible[grid],
                         refined=self.refined[grid], lengths=self.lengths[s])

    def mate_cost(self) -> np.ndarray:
        """The score where a tab meets a blank, inf elsewhere: what the solver uses."""
        return np.where(self.compatible, self.score, np.inf)


def _resample(points: np.ndarray, n: int, start: float = 0.0, stop: float = 1.0) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    t = np.linspace(start * s[-1], stop * s[-1], n)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def plane_sides(pieces: Sequence[PieceFeatures], clearance: float = 0.0, scales: np.ndarray | None = None) -> list[np.ndarray]:
    """Every side in the right-handed plane (u, -v), piece p's scaled by `scales[p]` (its
    image's scale correction, `jigsawbot.solve.scale`; none by default); with a fit
    `clearance` (the gap between mated outlines, in the pieces' units) moved out by half
    of it onto the cut line both mates were made from (`jigsawbot.vision.match.cut_line`)."""
    flip = np.array([1.0, -1.0])
    k = np.ones(len(pieces)) if scales is None else np.asarray(scales, float)
    return [cut_line(s.points_px * (flip * k[i]), clearance) for i, p in enumerate(pieces) for s in p.sides]


def side_profiles(sides: Sequence[np.ndarray], samples: int = PROFILE_SAMPLES, start: float = 0.0, stop: float = 1.0) -> np.ndarray:
    """(S, samples, 2): every side resampled by arc length, over the share [start, stop]
    of its arc (the whole side by default)."""
    return np.array([_resample(s, samples, start, stop) for s in sides])


def kabsch_rms(profiles: np.ndarray, others: np.ndarray | None = None) -> np.ndarray:
    """(S, S) RMS residual of the best rigid fit of side j of `others` (default: the
    same profiles), reversed, onto side i of `profiles`, with sample m of one side
    matched to sample M-1-m of the other. Closed form: with both centred, the best
    rotation gives sum |p|^2 + sum |q|^2 - 2 sqrt(A^2 + B^2), where A = sum p.q and
    B = sum p x q (hand-written because it is this vectorised identity, not a loop of
    cv2/scipy calls, that makes S x S pairs cheap). Symmetric when `others` is None;
    kabsch_rms(P, Q) is kabsch_rms(Q, P) transposed."""
    centred = profiles - profiles.mean(axis=1, keepdims=True)
    other = centred if others is None else others - others.mean(axis=1, keepdims=True)
    m = centred.shape[1]
    px, py = centred[:, :, 0], centred[:, :, 1]
    qx, qy = other[:, ::-1, 0], other[:, ::-1, 1]  # reversed sides
    a = px @ qx.T + py @ qy.T
    b = px @ qy.T - py @ qx.T
    norms = (centred**2).sum(axis=(1, 2))
    onorms = norms if others is None else (other**2).sum(axis=(1, 2))
    resid = norms[:, None] + onorms[None, :] - 2.0 * np.sqrt(a * a + b * b)
    return np.sqrt(np.maximum(resid, 0.0) / m)


END_DROPS = (0.03, 0.06)
"""Shares of arc that the second pre-filter tries leaving off one end of one side."""

END_DROP_SHARE = 2
"""The second pre-filter (`prefilter_rms`) adds refine_top // END_DROP_SHARE candidates of
each side to the precise fits; the scores stay those of the whole sides."""


def prefilter_rms(sides: Sequence[np.ndarray]) -> np.ndarray:
    """(S, S) second pre-filter cost: the lowest `kabsch_rms` over the whole sides and over the
    pairs with one side's first or last `END_DROPS` share of arc left off. Fixed arc-length
    correspondences break when one side carries extra arc at one end (a dinged or
    frayed corner, a fibre on the outline, a corner found a little along the curve):
    every sample after it pairs with the wrong place. Leaving that stretch off one side
    restores them; the precise fit then decides."""
    full = side_profiles(sides)
    best = kabsch_rms(full)
    for drop in END_DROPS:
        for part in (side_profiles(sides, start=drop), side_profiles(sides, stop=1.0 - drop)):
            k = kabsch_rms(part, full)
            np.minimum(best, k, out=best)
            np.minimum(best, k.T, out=best)
    return best


FIT_TRIM = 0.05
"""Share of the worst point pairs that the precise fit leaves out, in each ICP step and in
its score (trimmed ICP, Chetverikov et al. 2002): a dinged corner or a fibre on the
outline near one end of a side then costs little, while a wrong partner's misfit, spread
along the side, still counts."""

FIT_CHUNK = 200
"""Side pairs per task of the precise fits."""

_SIDES: list[np.ndarray] = []
_TRIM = 0.0


def _init_worker(sides: list[np.ndarray], trim: float = 0.0) -> None:
    global _SIDES, _TRIM
    _SIDES, _TRIM = sides, trim


def _fit_pairs(pairs: list[tuple[int, int]]) -> list[float]:
    return [fit_reversed_side(_SIDES[i], _SIDES[j], trim=_TRIM)[1] for i, j in pairs]


def _fit_chunk(item: tuple[int, list[tuple[int, int]]]) -> list[float]:
    return _fit_pairs(item[1])


def _precise_fits(sides: list[np.ndarray], pairs: list[tuple[int, int]], workers: int | WorkerSet, progress, trim: float = 0.0) -> list[float]:
    """`fit_reversed_side` RMS of each pair, on `workers` watched processes
    (`jigsawbot.workers`; each receives the sides once); the results do not depend on
    the number of workers. A worker that dies raises `WorkerDied`."""
    chunk = FIT_CHUNK
    chunks = [pairs[k : k + chunk] for k in range(0, len(pairs), chunk)]
    parts: dict[int, list[float]] = {}
    done = [0]

    def take(k, part: list[float]) -> None:
        parts[k if isinstance(k, int) else k[0]] = part
        done[0] += len(part)
        if progress is not None:
            progress(done[0], len(pairs))

    if count(workers) <= 1 or len(chunks) < 2:
        _init_worker(sides, trim)
        try:
            for k in range(len(chunks)):
                take(k, _fit_pairs(chunks[k]))
        finally:
            _init_worker([])
    else:
        def failed(item, exc: BaseException):
            raise exc

        def died(item, detail: str):
            raise WorkerDied(f"a worker process died during the precise side fits{detail} (killed, or out of memory?)")

        run_each(enumerate(chunks), _fit_chunk, workers, take, failed, died,
                 initializer=_init_worker, initargs=(sides, trim))
    return [x for k in range(len(chunks)) for x in parts[k]]


def side_costs(
    pieces: Sequence[PieceFeatures],
    clearance: float = 0.0,
    refine_top: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    workers: int | WorkerSet = 1,
    scales: np.ndarray | None = None,
    trim: float | None = None,
    end_drops: bool = True,
) -> SideCosts:
    """All-pairs side costs of `pieces` (all in one scale). clearance: the fit gap between
    mated outlines in the pieces' units (0 for real pieces photographed apart, which
    touch when mated; the generator's `clearance_m` in its own units for generated ones).
    refine_top: candidates of each side refitted precisely (default `refine_top_for`).
    `progress(done, total)` is called during the precise fits, which run on `workers`
    processes. scales: per-piece factors applied to each piece's outline first (its
    image's scale correction; every pair is then fitted rigidly, as without them)."""
    n = len(pieces)
    kinds = tuple(s.kind for p in pieces for s in p.sides)
    k = np.ones(n) if scales is None else np.asarray(scales, float)
    lengths = np.array([s.length_px * k[i] for i, p in enumerate(pieces) for s in p.sides])
    sides = plane_sides(pieces, clearance, k)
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
    lists = [(gated, refine_top)]
    if end_drops:  # a few more candidates, by the pre-filter that forgives a damaged end
        lists.append((np.where(np.isfinite(gated), prefilter_rms(sides), np.inf), max(1, refine_top // END_DROP_SHARE)))
    for table, top in lists:
        for i in range(len(kinds)):
            for j in np.argsort(table[i], kind="stable")[:top]:
                if np.isfinite(table[i, j]):
                    todo.add((min(i, int(j)), max(i, int(j))))
    refined = np.zeros_like(compatible)
    ordered = sorted(todo)
    for (i, j), rms in zip(ordered, _precise_fits(sides, ordered, workers, progress, FIT_TRIM if trim is None else trim)):
        rms = min(rms, score[i, j])
        score[i, j] = score[j, i] = rms
        refined[i, j] = refined[j, i] = True
    return SideCosts(score=score, kinds=kinds, compatible=compatible, refined=refined, lengths=lengths)
