"""Where a piece's handle stands: the cell's rule, shared by the world that glues the
handle on and the controller that grasps it.

The handle stands at the piece's centre of gravity when its disc fits there with
`HANDLE_MARGIN_M` to spare from the outline. On a regular 40 mm cut it always does (the
centre is at least 8.2 mm from the outline, seeds 0-9, 3 x 3). On an irregular cut a deep
blank can reach under the centre (1.4 mm from it on the 3 x 3 of seed 0): a handle there
would overhang the blank, and its light top, seen from above, would join the blank's
background and make SHAPE see the blank run into the piece's middle. Then the handle
stands at the point nearest the centre of gravity where the disc fits, or, on a piece
too small for that, at the point farthest inside it (`shapely.ops.polylabel`).

The rule is a property of the cell's build (as where an operator glues the handle), and
the controller applies it to the outline it sees with the handle radius of its drawing
(`CellDrawing.tool`); it never reads where the simulator put the handle.
"""

from __future__ import annotations

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import Point, Polygon

HANDLE_MARGIN_M = 0.002
"""Material kept round the handle's disc: the seen disc (its top, 25 mm up, looks about
9 % larger from the arm camera) and the image's blur stay clear of the outline."""


def handle_point(outline_m: np.ndarray, handle_radius_m: float, margin_m: float = HANDLE_MARGIN_M) -> np.ndarray:
    """The handle's (x, y) for a piece of closed outline `outline_m` ((n, 2), metres, in any
    frame): its centroid if a disc of `handle_radius_m + margin_m` about it lies inside the
    outline, else the nearest point to the centroid where such a disc does, else the
    pole of inaccessibility."""
    poly = Polygon(np.asarray(outline_m, float))
    if not poly.is_valid:  # a traced outline that touches itself: its largest part
        fixed = poly.buffer(0.0)
        poly = max(getattr(fixed, "geoms", [fixed]), key=lambda g: g.area)
    centre = poly.centroid
    reach = float(handle_radius_m) + float(margin_m)
    if poly.contains(centre) and poly.exterior.distance(centre) >= reach:
        return np.array([centre.x, centre.y])
    # A hair more than the reach, so the point chosen lies strictly inside the fitting
    # region (its boundary is only approximated by the buffer's arcs).
    fits = poly.buffer(-reach * 1.001, quad_segs=32)
    if fits.is_empty:
        best = shapely.ops.polylabel(poly, tolerance=1e-5)
        return np.array([best.x, best.y])
    near = shapely.ops.nearest_points(fits, Point(centre.x, centre.y))[0]
    return np.array([near.x, near.y])
