"""Solve: features of many pieces -> the puzzle's layout, from shapes only (apictorial,
as in Wolfson et al. 1988; the printed picture is never used).

Entry point (the `jigsawbot solve` command and the cell's N-piece assembly both call it):

    solve_layout(pieces: Sequence[PieceFeatures], rows=None, cols=None, clearance=0.0) -> Solution

`pieces` are CORNER's outputs (`jigsawbot.vision.find_corners`), all in one common frame
and scale (pixels of one photo set, or a metric table frame: `points_px` only has to
share one unit across pieces; nothing is rescaled). `rows`/`cols` give the grid, or are
inferred from the counts of corner, edge and interior pieces. The `Solution` holds the
all-pairs side costs (`costs.SideCosts`), the grid (`layout.Layout`: piece index per slot
and its quarter turns) and each placed piece's turn in degrees.

Modules: `costs` (all-pairs side costs: vectorised pre-filter, ICP refinement),
`layout` (grid inference and the border-first global solver), `confidence` (how sure
it is of each piece's outline and each side's first candidate, calibrated).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from jigsawbot.solve.confidence import DOUBTFUL_BELOW, Confidence, confidences, doubtful_pieces, piece_confidence
from jigsawbot.solve.costs import REFINE_MIN, SideCosts, side_costs
from jigsawbot.solve.layout import Layout, SolveError, infer_grid, layout_without, solve_grid
from jigsawbot.solve.scale import image_scales as estimate_image_scales
from jigsawbot.solve.scale import set_clearance
from jigsawbot.vision.corner import PieceFeatures
from jigsawbot.workers import WorkerSet


def turn_into_layout_deg(features: PieceFeatures, rot: int) -> float:
    """The counter-clockwise turn (degrees, in (-180, 180], screen) that brings a piece, as
    its image shows it, into the layout: its side (-rot) % 4, which faces up in the
    layout, is turned so that its outward normal points up."""
    side = features.sides[(-rot) % 4]
    d = (side.end_px - side.start_px) * np.array([1.0, -1.0])  # right-handed (u, -v)
    normal_deg = float(np.degrees(np.arctan2(-d[0], d[1])))  # outward = right of travel
    turn = (90.0 - normal_deg + 180.0) % 360.0 - 180.0
    return 180.0 if turn == -180.0 else turn


@dataclass(frozen=True)
class Solution:
    """costs: all-pairs side costs. layout: the grid. rotation_deg[p]: piece p's turn into
    the layout (None if unplaced). scales[p]: the factor that brought piece p's image to
    the set's common scale before the costs (None if not estimated). confidence: each
    piece's and side's (`confidence.Confidence`). left_out: the doubtful pieces kept out
    of the layout (`drop_doubtful`)."""

    costs: SideCosts
    layout: Layout
    rotation_deg: tuple[float | None, ...]
    scales: tuple[float, ...] | None = None
    confidence: Confidence | None = None
    left_out: tuple[int, ...] = ()
    clearance: float = 0.0
    """The fit clearance the costs were scored at (given, or estimated: `estimate_clearance`)."""


def solve_layout(
    pieces: Sequence[PieceFeatures],
    rows: int | None = None,
    cols: int | None = None,
    clearance: float = 0.0,
    progress: Callable[[int, int], None] | None = None,
    workers: int | WorkerSet = 1,
    image_scales: bool = True,
    drop_doubtful: bool = False,
    estimate_clearance: bool = False,
) -> Solution:
    """Side costs, then the global layout (see the module docstring). clearance: the fit
    gap between mated outlines, in the pieces' units (`costs.side_costs`); workers:
    processes for the precise fits. image_scales: first bring every piece's image to the
    set's common scale (`scale.image_scales`, from a first cost pass with fewer precise
    fits), then score every pair rigidly. The result does not depend on `workers`.
    Raises `SolveError` for fewer than 2 pieces or more pieces than rows x cols."""
    if len(pieces) < 2:
        raise SolveError(f"a layout needs at least 2 pieces, got {len(pieces)}")
    if rows is not None and cols is not None and len(pieces) > rows * cols:
        raise SolveError(f"{len(pieces)} pieces do not fit a {rows} x {cols} grid ({rows * cols} slots)")
    scales = None
    if image_scales:
        first = side_costs(pieces, clearance=clearance, refine_top=REFINE_MIN, progress=progress, workers=workers)
        gaps: list[float] = []
        scales = estimate_image_scales(pieces, first, clearance, gaps=gaps)
        if estimate_clearance:
            clearance = set_clearance(gaps, pieces, clearance)
    costs = side_costs(pieces, clearance=clearance, progress=progress, workers=workers, scales=scales)
    outline = piece_confidence(pieces, costs)
    left_out = doubtful_pieces(outline) if drop_doubtful else ()
    layout = layout_without(costs, rows, cols, left_out)
    conf = confidences(pieces, costs, layout)
    turns: list[float | None] = [None] * len(pieces)
    for p in range(len(pieces)):
        pos = layout.position(p)
        if pos is not None:
            turns[p] = turn_into_layout_deg(pieces[p], pos[2])
    return Solution(costs=costs, layout=layout, rotation_deg=tuple(turns), scales=None if scales is None else tuple(float(k) for k in scales),
                    confidence=conf, left_out=left_out, clearance=float(clearance))


__all__ = ["Confidence", "Layout", "SideCosts", "Solution", "SolveError", "doubtful_pieces", "infer_grid", "layout_without", "side_costs", "solve_grid", "solve_layout", "turn_into_layout_deg"]
