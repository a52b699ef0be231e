"""Overlays like the paper's Fig. 3 (CORNER output): the contour, the corners, each side
coloured by its kind and labelled with its index, kind and confidence."""

from __future__ import annotations

import cv2
import numpy as np

from jigsawbot.geometry import SideKind
from jigsawbot.vision.corner import PieceFeatures
from jigsawbot.vision.match import MatchResult
from jigsawbot.vision.shape import to_gray_float

KIND_COLOUR_BGR = {
    SideKind.FLAT: (128, 128, 128),  # grey, as in geometry.export's SVG
    SideKind.TAB: (43, 57, 192),  # red
    SideKind.BLANK: (163, 113, 36),  # blue
}
_SHIFT = 4  # sub-pixel drawing: cv2 fixed-point coordinates, 1/16 px


def _fixed(points: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(points) * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)


def draw_features(image, features: PieceFeatures, highlight_side: int | None = None, scale: int | None = None) -> np.ndarray:
    """A BGR uint8 picture of `image` with `features` drawn on it. Small images are
    enlarged (nearest neighbour, `scale` times; default so the long side is >= 512 px)
    so the labels stay legible. `highlight_side` is drawn thicker (the matched side)."""
    gray = to_gray_float(image)
    if scale is None:
        scale = max(1, int(np.ceil(512 / max(gray.shape))))
    base = cv2.resize((gray * 255).astype(np.uint8), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    out = cv2.cvtColor(base, cv2.COLOR_GRAY2BGR)
    # Pixel centre u maps to scale*u + (scale-1)/2 in the enlarged picture.
    to_out = lambda p: np.asarray(p) * scale + (scale - 1) / 2.0  # noqa: E731
    cv2.polylines(out, [_fixed(to_out(features.shape.contour_px))], True, (0, 200, 255), 1, cv2.LINE_AA, _SHIFT)
    for side in features.sides:
        thick = 4 if side.index == highlight_side else 2
        colour = KIND_COLOUR_BGR[side.kind]
        cv2.polylines(out, [_fixed(to_out(side.points_px))], False, colour, thick, cv2.LINE_AA, _SHIFT)
        c = to_out(side.centre_px)
        g = to_out(features.centroid_px)
        # Put the label just inside the piece from the side's centre.
        label_at = c + 0.25 * (g - c)
        text = f"{side.index} {side.kind.value} {side.confidence:.2f}"
        cv2.putText(out, text, (int(label_at[0]) - 30, int(label_at[1])), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    for k, corner in enumerate(features.corners_px):
        p = to_out(corner)
        cv2.circle(out, tuple(int(x) for x in np.round(p)), 5, (0, 180, 0), 2, cv2.LINE_AA)
        cv2.putText(out, f"C{k}", (int(p[0]) + 6, int(p[1]) - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 140, 0), 1, cv2.LINE_AA)
    g = to_out(features.centroid_px)
    cv2.drawMarker(out, (int(g[0]), int(g[1])), (0, 0, 0), cv2.MARKER_CROSS, 10, 1)
    return out


def draw_match(image_a, a: PieceFeatures, image_b, b: PieceFeatures, result: MatchResult) -> np.ndarray:
    """Both pieces side by side (A left, B right) with the best pair highlighted and its
    score and rotation written underneath."""
    pa = draw_features(image_a, a, highlight_side=result.best.side_a)
    pb = draw_features(image_b, b, highlight_side=result.best.side_b)
    h = max(pa.shape[0], pb.shape[0])
    pad = lambda p: cv2.copyMakeBorder(p, 0, h - p.shape[0], 0, 0, cv2.BORDER_CONSTANT, value=(255, 255, 255))  # noqa: E731
    strip = np.full((36, pa.shape[1] + pb.shape[1] + 8, 3), 255, np.uint8)
    score = f"{result.best.score * 1e3:.3f} mm" if result.unit == "m" else f"{result.best.score:.3f} px"
    text = (
        f"best: A side {result.best.side_a} - B side {result.best.side_b}  score {score}"
        f"  theta {np.degrees(result.theta_rad):+.2f} deg"
    )
    cv2.putText(strip, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    gap = np.full((h, 8, 3), 255, np.uint8)
    return np.vstack([np.hstack([pad(pa), gap, pad(pb)]), strip])
