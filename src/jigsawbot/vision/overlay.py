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


def _bgr(image) -> np.ndarray:
    """Any image `to_gray_float` accepts, as BGR uint8 (colour kept if it has colour)."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] >= 3 and img.dtype == np.uint8:
        return np.ascontiguousarray(img[:, :, :3])
    gray = (to_gray_float(img) * 255).astype(np.uint8)
    return cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)


def _from_image(image_map: tuple[float, float, float]) -> np.ndarray:
    """The 3x3 map from full-image pixels to a (scaled, cropped) copy: q = s (p - o)."""
    s, u0, v0 = image_map
    return np.array([[s, 0, -s * u0], [0, s, -s * v0], [0, 0, 1.0]])


DOUBT_BGR = (0, 140, 255)
"""Orange: an outline (and its corners) whose confidence is low."""


def draw_contact_sheet(
    items: list[tuple[str, np.ndarray, tuple[float, float, float], PieceFeatures]],
    tile_px: int = 220,
    confidence: list[float] | None = None,
    doubtful_below: float = 0.2,
) -> np.ndarray:
    """Every piece (label, image, image_map, features) cropped to its outline, with its
    contour, corners and side kinds (index and first letter), on a grid of tiles: for
    finding a bad segmentation at a glance. `image` may be a scaled crop of the image the
    features were measured in: image = s (full-image point - o) for image_map (s, o_u, o_v);
    (1, 0, 0) for the full image. confidence: each piece's outline confidence, written
    after its label; a piece below `doubtful_below` gets an orange outline and corners and
    a "?", explained by a legend line under the sheet."""
    cols = max(1, int(np.ceil(np.sqrt(len(items)))))
    rows = max(1, int(np.ceil(len(items) / cols)))
    legend = 0 if confidence is None else 22
    sheet = np.full((rows * tile_px + legend, max(cols * tile_px, 720 if legend else 0), 3), 255, np.uint8)
    for k, (label, image, image_map, f) in enumerate(items):
        doubt = confidence is not None and confidence[k] < doubtful_below
        img = _bgr(image)
        lo = f.shape.contour_px.min(axis=0)
        hi = f.shape.contour_px.max(axis=0)
        margin = 0.08 * float(np.max(hi - lo))
        lo, hi = lo - margin, hi + margin
        s = (tile_px - 24) / float(np.max(hi - lo))
        m = np.array([[s, 0, -lo[0] * s], [0, s, -lo[1] * s], [0, 0, 1.0]]) @ np.linalg.inv(_from_image(image_map))
        tile = cv2.warpAffine(img, m[:2], (tile_px, tile_px - 24), flags=cv2.INTER_LINEAR, borderValue=(255, 255, 255))
        to = lambda p: np.asarray(p) * s - lo * s  # noqa: E731
        cv2.polylines(tile, [_fixed(to(f.shape.contour_px))], True, DOUBT_BGR if doubt else (0, 200, 255), 1, cv2.LINE_AA, _SHIFT)
        for side in f.sides:
            colour = KIND_COLOUR_BGR[side.kind]
            cv2.polylines(tile, [_fixed(to(side.points_px))], False, colour, 2, cv2.LINE_AA, _SHIFT)
            c, g = to(side.centre_px), to(f.centroid_px)
            at = c + 0.3 * (g - c)
            cv2.putText(tile, f"{side.index}{side.kind.value[0]}", (int(at[0]) - 10, int(at[1]) + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 2, cv2.LINE_AA)
        if doubt:  # over the side colours: the whole outline is in doubt
            cv2.polylines(tile, [_fixed(to(f.shape.contour_px))], True, DOUBT_BGR, 3, cv2.LINE_AA, _SHIFT)
        for corner in f.corners_px:
            at = tuple(int(x) for x in np.round(to(corner)))
            if doubt:
                cv2.circle(tile, at, 6, DOUBT_BGR, 2, cv2.LINE_AA)
            else:
                cv2.circle(tile, at, 4, (0, 180, 0), -1, cv2.LINE_AA)
        if doubt:
            cv2.putText(tile, "?", (tile_px - 26, 30), cv2.FONT_HERSHEY_SIMPLEX, 1.0, DOUBT_BGR, 3, cv2.LINE_AA)
        r, c = divmod(k, cols)
        y, x = r * tile_px, c * tile_px
        sheet[y : y + tile_px - 24, x : x + tile_px] = tile
        text = label[:24] if confidence is None else f"{label[:18]} {confidence[k]:.2f}{' ?' if doubt else ''}"
        cv2.putText(sheet, text, (x + 4, y + tile_px - 7), cv2.FONT_HERSHEY_SIMPLEX, 0.45, DOUBT_BGR if doubt else (0, 0, 0), 1, cv2.LINE_AA)
        cv2.rectangle(sheet, (x, y), (x + tile_px - 1, y + tile_px - 1), (200, 200, 200), 1)
    if legend:
        cv2.putText(sheet, f"number: outline confidence; orange, ?: doubtful (< {doubtful_below:g}), left out unless --use-doubtful",
                    (4, rows * tile_px + 15), cv2.FONT_HERSHEY_SIMPLEX, 0.4, DOUBT_BGR, 1, cv2.LINE_AA)
    return sheet


def draw_layout(
    placements: list[tuple[np.ndarray, tuple[float, float, float], PieceFeatures, int, int, float, int]],
    rows: int,
    cols: int,
    cell_px: int = 120,
) -> np.ndarray:
    """The pieces' own image content drawn in place: each (image, image_map, features,
    row, col, turn_deg, up_side) (image and image_map as for `draw_contact_sheet`) is turned counter-clockwise by turn_deg about the centre of its
    corners and set with that centre at its slot's centre; `up_side` is the side that
    faces up once turned, so the slots take the pieces' own width and height (the
    medians of the sides facing up/down and left/right), scaled so the longer is
    `cell_px`. Everything outside the outlines stays white."""
    widths = [f.sides[(p[-1] + k) % 4].length_px for p in placements for f in [p[2]] for k in (0, 2)]
    heights = [f.sides[(p[-1] + k) % 4].length_px for p in placements for f in [p[2]] for k in (1, 3)]
    cw, ch = (float(np.median(widths)), float(np.median(heights))) if placements else (1.0, 1.0)
    scale = cell_px / max(cw, ch, 1e-9)
    cw, ch = cw * scale, ch * scale
    margin = cell_px // 2
    h, w = int(rows * ch) + 2 * margin, int(cols * cw) + 2 * margin
    canvas = np.full((h, w, 3), 255, np.uint8)
    for image, image_map, f, r, c, turn_deg, _ in placements:
        img = _bgr(image)
        centre = f.corners_px.mean(axis=0)
        # cv2's positive angle turns counter-clockwise on the screen (rows grow down).
        m = np.vstack([cv2.getRotationMatrix2D((float(centre[0]), float(centre[1])), float(turn_deg), scale), [0, 0, 1.0]])
        m[:2, 2] += np.array([margin + (c + 0.5) * cw, margin + (r + 0.5) * ch]) - centre
        to_img = _from_image(image_map)
        m = (m @ np.linalg.inv(to_img))[:2]
        mask = np.zeros(img.shape[:2], np.uint8)
        cv2.fillPoly(mask, [_fixed((to_img[:2, :2] @ f.shape.contour_px.T).T + to_img[:2, 2])], 255, cv2.LINE_8, _SHIFT)
        warped = cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR)
        wmask = cv2.warpAffine(mask, m, (w, h), flags=cv2.INTER_LINEAR) > 127
        canvas[wmask] = warped[wmask]
    return canvas
