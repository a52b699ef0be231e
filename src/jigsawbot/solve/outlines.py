"""What `solve` saw, for a program to build on: `outlines.json`, and the parts of
`solution.json` that describe pieces (`corners_px`, confidences, `unplaced` with reasons).

`outlines.json` (schema `OUTLINES_SCHEMA_VERSION`) holds, for every piece found:

- `file`, `scale`: the image it came from and the factor that brought that image to the
  set's common scale (`jigsawbot.solve.scale`; 1.0 when not estimated);
- `outline_px`, `corners_px`: its traced outline and its four corners, in the image's
  pixels (u right, v down), multiplied by `scale` (about the image's origin), so that
  every piece is in one common scale; corner k starts side k, counter-clockwise on the
  screen;
- `confidence`, `doubtful`: how sure `solve` is of the outline and corners
  (`jigsawbot.solve.confidence`), and whether that is too little to use it;
- `sides`: per side its kind, CORNER's confidence in the kind (`confidence`, and by its
  clearer name `kind_confidence`), `match_confidence` (`jigsawbot.solve.confidence`) and
  its samples (`points_px`, same coordinates, from corner k to corner k+1).

and, for every pair of neighbours in the solved layout, `fits`: side `side_b` of piece
`b` fitted (reversed, rigidly) onto side `side_a` of piece `a` on their cut line (each moved out by half of `fit_clearance_px`), as
`b2a`, the pose that maps b's points onto their mated place in a's picture, and the
fit's RMS (pixels). The pose is in the right-handed plane (x = u, y = -v) that the
solver works in: rotate by `theta_deg` counter-clockwise, then translate by (x, y).
This is what a builder of seams needs: the two traced sides of one cut, in one frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from jigsawbot.solve.costs import plane_sides
from jigsawbot.vision.match import fit_reversed_sides

OUTLINES_SCHEMA_VERSION = 1
SOLUTION_SCHEMA_VERSION = 2
"""`solution.json`: 2 added `schema_version`, `corners_px` and `unplaced` as
`[{"id", "reason"}]` (1 listed ids only). Later additions that older readers can ignore:
`pieces[].confidence`, `pieces[].doubtful`, `pieces[].sides[].match_confidence`,
`unplaced[].code`; the same fields in `outlines.json` (schema 1)."""

NOT_IN_LAYOUT = "not in layout: the solver found no slot where its sides fit better than leaving it out"
DOUBTFUL = ("doubtful outline: its outline and corners are right with confidence {:.3f} only (below {}), so it was left "
            "out of the layout; check it in pieces.png (orange), take its picture again, or keep it with --use-doubtful")
"""`unplaced[].reason`, for a person; `unplaced[].code` (`not_in_layout`, `doubtful_outline`) is for a program."""


def _scale(sol, p: int) -> float:
    return 1.0 if sol.scales is None else float(sol.scales[p])


def _px(points: np.ndarray, k: float) -> list[list[float]]:
    return np.round(np.asarray(points, float) * k, 3).tolist()


def corners_px(features, scale: float = 1.0) -> list[list[float]]:
    """A piece's four corners in its image's pixels (times `scale`), corner k starting side k."""
    return _px(features.corners_px, scale)


def unplaced(ids: Sequence[str], sol) -> list[dict]:
    """`solution.json`'s `unplaced`: each piece the layout left out, with why."""
    from jigsawbot.solve.confidence import DOUBTFUL_BELOW

    out = []
    for p in sol.layout.unplaced:
        if p in sol.left_out:
            out.append({"id": ids[p], "reason": DOUBTFUL.format(float(sol.confidence.piece[p]), DOUBTFUL_BELOW), "code": "doubtful_outline"})
        else:
            out.append({"id": ids[p], "reason": NOT_IN_LAYOUT, "code": "not_in_layout"})
    return out


def piece_confidence(sol, p: int) -> dict:
    """A piece's `confidence` and `doubtful` fields (both files)."""
    from jigsawbot.solve.confidence import DOUBTFUL_BELOW

    c = float(sol.confidence.piece[p])
    return {"confidence": round(c, 3), "doubtful": bool(c < DOUBTFUL_BELOW)}


def side_confidence(sol, p: int, k: int) -> float:
    """Side k of piece p's `match_confidence` (both files)."""
    return round(float(sol.confidence.side[4 * p + k]), 3)


def outlines_json(found, sol) -> dict:
    """The `outlines.json` object for the pieces `found` (`FoundPiece`s) and their
    solution `sol` (see the module docstring); the run id is added by the writer."""
    pieces = []
    for p, piece in enumerate(found):
        f, k = piece.features, _scale(sol, p)
        pieces.append({
            "id": piece.id,
            "file": piece.file,
            "scale": round(k, 6),
            "outline_px": _px(f.shape.contour_px, k),
            "corners_px": corners_px(f, k),
            **piece_confidence(sol, p),
            "sides": [{"index": s.index, "kind": s.kind.value, "confidence": round(float(s.confidence), 3),
                       "kind_confidence": round(float(s.confidence), 3), "match_confidence": side_confidence(sol, p, s.index),
                       "points_px": _px(s.points_px, k)} for s in f.sides],
        })
    feats = [piece.features for piece in found]
    scales = None if sol.scales is None else np.asarray(sol.scales, float)
    sides = plane_sides(feats, sol.clearance, scales=scales)  # the solver's own frame: (u, -v), common scale, its clearance
    ids = [piece.id for piece in found]
    fits = []
    for a, side_a, b, side_b in sol.layout.adjacent_pairs():
        pose, rms = fit_reversed_sides([(sides[4 * a + side_a], sides[4 * b + side_b])])
        fits.append({"a": ids[a], "side_a": int(side_a), "b": ids[b], "side_b": int(side_b),
                     "b2a": {"x": round(pose.x, 3), "y": round(pose.y, 3), "theta_deg": round(math.degrees(pose.theta), 4)},
                     "rms_px": round(float(rms), 4)})
    return {"schema_version": OUTLINES_SCHEMA_VERSION, "frame": "image pixels (u right, v down) times scale; fits in (u, -v)",
            "pieces": pieces, "fits": fits}
