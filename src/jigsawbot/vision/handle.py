"""Which piece carries the handle: the handle's top is a light disc inside a dark piece
(or the reverse), a hole in the piece's silhouette that SHAPE's outer boundary ignores."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from jigsawbot.vision.shape import PieceShape, normalise


@dataclass(frozen=True)
class HandleSighting:
    """centre_px: (u, v) centre of the handle's top in the image; radius_px: its
    equivalent radius (from the area)."""

    centre_px: tuple[float, float]
    radius_px: float


def find_handle(image, shape: PieceShape, min_radius_px: float = 3.0) -> HandleSighting | None:
    """The handle top inside `shape`'s outline, or None if the piece has no handle.

    The piece region is filled from SHAPE's boundary and shrunk by two pixels (the edge's
    blur is not a handle); inside it, pixels that look like background form the
    candidate. The largest such region counts if its equivalent radius is at least
    `min_radius_px` and it is compact (a disc, not a scratch along the edge).
    """
    f, _ = normalise(image)
    rows, cols = f.shape
    inside = np.zeros((rows, cols), np.uint8)
    cv2.fillPoly(inside, [np.round(shape.contour_px * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    inside = cv2.erode(inside, np.ones((5, 5), np.uint8))
    # f is ~1 on the piece and ~0 on the background, whatever the polarity.
    holes = ((f < 0.5) & (inside > 0)).astype(np.uint8)
    holes = cv2.morphologyEx(holes, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(holes, connectivity=8)
    if n <= 1:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    area = float(stats[k, cv2.CC_STAT_AREA])
    radius = float(np.sqrt(area / np.pi))
    w, h = stats[k, cv2.CC_STAT_WIDTH], stats[k, cv2.CC_STAT_HEIGHT]
    fill = area / max(1.0, float(w * h))  # a disc fills pi/4 of its box
    if radius < min_radius_px or fill < 0.55:
        return None
    return HandleSighting((float(centroids[k][0]), float(centroids[k][1])), radius)
