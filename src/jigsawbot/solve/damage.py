"""Wrongly traced outlines, made on purpose from right ones: what the confidences of
`jigsawbot.solve.confidence` must find doubtful (used by their calibration,
`benchmarks/bench_confidence.py`, and by the tests). A notch or a bite cut into a piece's
outline is what a segmentation that follows dark print into the piece makes; CORNER then
runs on the damaged outline as it would on a traced one."""

from __future__ import annotations

import numpy as np
import shapely

from jigsawbot.vision.corner import PieceFeatures, find_corners
from jigsawbot.vision.shape import PieceShape


def reshaped(shape: PieceShape, polygon) -> PieceShape:
    """`shape` with its outline replaced by `polygon`'s exterior, resampled at the same
    spacing, in the same direction."""
    ring = np.asarray(polygon.exterior.coords)[:-1]
    if shapely.LinearRing(ring).is_ccw != shapely.LinearRing(shape.contour_px).is_ccw:
        ring = ring[::-1]
    closed = np.vstack([ring, ring[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    t = np.arange(0.0, s[-1], shape.spacing_px)
    contour = np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=1)
    c = polygon.centroid
    return PieceShape(contour, float(polygon.area), (c.x, c.y), shape.spacing_px, shape.polarity, shape.image_shape)


def notched(features: PieceFeatures, side: int = 0, depth: float = 0.12, width: float = 0.1, where: float = 0.5,
            round_bite: bool = False) -> PieceFeatures:
    """CORNER on `features`' outline with a notch cut into side `side`, at the share
    `where` of its chord, reaching `depth` of the piece's size into it, `width` wide: a
    square notch, or a round bite (`round_bite`). May raise what `find_corners` raises."""
    s = features.sides[side]
    size = float(np.sqrt(features.shape.area_px))
    a, b = s.start_px, s.end_px
    m = a + where * (b - a)
    d = (b - a) / np.linalg.norm(b - a)
    inward = (features.centroid_px - m) / np.linalg.norm(features.centroid_px - m)
    # From the side's own curve at that place (a tab or blank is not on the chord).
    pts = s.points_px
    m = pts[int(np.argmin(np.linalg.norm(pts - m, axis=1) + 1e9 * (((pts - m) @ d) ** 2 > (0.02 * size) ** 2)))]
    if round_bite:
        cut = shapely.Point(*(m + inward * (0.5 * depth * size - 0.25 * width * size))).buffer(0.5 * max(width, depth) * size)
    else:
        w = 0.5 * width * size
        cut = shapely.Polygon([m - d * w - inward * size, m + d * w - inward * size,
                               m + d * w + inward * depth * size, m - d * w + inward * depth * size])
    polygon = shapely.Polygon(features.shape.contour_px).difference(cut)
    if polygon.geom_type != "Polygon":  # the cut split it: keep the largest part
        polygon = max(polygon.geoms, key=lambda g: g.area)
    return find_corners(reshaped(features.shape, polygon))


def tab_lost(features: PieceFeatures, side: int) -> PieceFeatures:
    """CORNER on `features`' outline with everything beyond side `side`'s chord cut away
    (a tab lost against a background of its colour): the side becomes flat. May raise
    what `find_corners` raises."""
    s = features.sides[side]
    size = float(np.sqrt(features.shape.area_px))
    a, b = s.start_px, s.end_px
    d = (b - a) / np.linalg.norm(b - a)
    inward = features.centroid_px - 0.5 * (a + b)
    inward -= d * (inward @ d)
    inward /= np.linalg.norm(inward)
    far = size * 2.0
    beyond = shapely.Polygon([a - d * far, b + d * far, b + d * far - inward * far, a - d * far - inward * far])
    polygon = shapely.Polygon(features.shape.contour_px).difference(beyond)
    if polygon.geom_type != "Polygon":
        polygon = max(polygon.geoms, key=lambda g: g.area)
    return find_corners(reshaped(features.shape, polygon))
