"""SHAPE (Section 3.3) and the table scan's blob finder (Section 3.2).

Image conventions (DESIGN.md): pixel column `u` to the right, row `v` down, as OpenCV
reads an image; the centre of pixel (row i, column j) is the point (u, v) = (j, i).
Every curve this module returns is an (n, 2) float array of (u, v) pixel coordinates.

Orientation: closed curves run **counter-clockwise as seen on the screen**. The arm
camera's image is a top view of the table turned by 180 degrees (not mirrored, see
`jigsawbot.hardware`), so that is counter-clockwise on the table too. Because rows grow
downwards, a screen-counter-clockwise curve has a *negative* shoelace sum in (u, v);
`signed_area_px` below returns the screen-oriented (positive for counter-clockwise) area.

Both polarities are handled: the image is flattened (a low-order fit of the background
light divides it out) and normalised so that the piece is 1 and the background 0,
whichever was brighter; the background is whatever dominates the image border.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from jigsawbot.errors import AmbiguousImage, NoPieceFound, VisionError

MIN_IMAGE_SIDE_PX = 16
"""Smaller images cannot hold a piece with a measurable outline."""


@dataclass(frozen=True)
class Blob:
    """One connected region of piece-coloured pixels (table scan).

    centroid_px: (u, v) centre of gravity of the region, in full-resolution pixels.
    area_px: area in full-resolution pixels squared.
    bbox_px: (u0, v0, width, height) in full-resolution pixels.
    touches_border: True if the region is cut by the image border (a partial piece).
    """

    centroid_px: tuple[float, float]
    area_px: float
    bbox_px: tuple[int, int, int, int]
    touches_border: bool


@dataclass(frozen=True)
class PieceShape:
    """SHAPE output: the boundary of the one whole piece in an image.

    contour_px: (n, 2) sub-pixel boundary points (u, v), uniformly spaced by arc length
        (`spacing_px` apart), closed (the last point connects to the first, not repeated),
        counter-clockwise on the screen.
    area_px: enclosed area, pixels squared.
    centroid_px: (u, v) area centroid of the enclosed region (the piece's centre of gravity
        in the image), pixels.
    polarity: "dark" (dark piece on a light table) or "light" (light piece on dark cloth).
    image_shape: (rows, cols) of the image it came from.
    rim_only_share: the share of the outline where the colour model of the background saw
        no piece just inside it (`RIM_ONLY_DEPTH_PX`): print of the background's own colour
        (white print on white paper), where the outline rests on the cut's thin rim alone
        (0 when not measured).
    """

    contour_px: np.ndarray
    area_px: float
    centroid_px: tuple[float, float]
    spacing_px: float
    polarity: str
    image_shape: tuple[int, int]
    rim_only_share: float = 0.0

    @property
    def perimeter_px(self) -> float:
        return float(self.spacing_px * len(self.contour_px))


# --- input ------------------------------------------------------------------------------


def to_gray_float(image) -> np.ndarray:
    """Validate an image and return it as float64 grayscale in [0, 1].

    Accepts (rows, cols) or (rows, cols, 1|3|4) arrays (colour as OpenCV's BGR/BGRA) of
    dtype bool, uint8, uint16 or float (float in [0, 1]). Raises `VisionError` otherwise.
    """
    if not isinstance(image, np.ndarray):
        raise VisionError(f"expected a numpy image array, got {type(image).__name__}")
    if image.size == 0 or image.ndim not in (2, 3):
        raise VisionError(f"expected a 2-D gray or 3-D colour image, got shape {image.shape}")
    if image.ndim == 3 and image.shape[2] not in (1, 3, 4):
        raise VisionError(f"expected 1, 3 or 4 colour channels, got shape {image.shape}")
    if min(image.shape[:2]) < MIN_IMAGE_SIDE_PX:
        raise VisionError(f"image {image.shape[1]}x{image.shape[0]} is too small (at least {MIN_IMAGE_SIDE_PX} px a side)")
    if image.dtype == np.bool_:
        img = image.astype(np.float64)
    elif image.dtype == np.uint8:
        img = image.astype(np.float64) / 255.0
    elif image.dtype == np.uint16:
        img = image.astype(np.float64) / 65535.0
    elif image.dtype in (np.float32, np.float64):
        img = image.astype(np.float64)
        if not np.all(np.isfinite(img)):
            raise VisionError("float image contains NaN or infinite values")
    else:
        raise VisionError(f"unsupported image dtype {image.dtype} (use uint8, uint16, float or bool)")
    if img.ndim == 3:
        if img.shape[2] == 1:
            img = img[:, :, 0]
        else:
            img = cv2.cvtColor(img[:, :, :3].astype(np.float32), cv2.COLOR_BGR2GRAY).astype(np.float64)
    return img


# --- normalisation: polarity and uneven light --------------------------------------------


def _border_ring(shape: tuple[int, int]) -> np.ndarray:
    ring = np.zeros(shape, bool)
    w = max(1, min(shape) // 50)
    ring[:w, :] = ring[-w:, :] = ring[:, :w] = ring[:, -w:] = True
    return ring


def _otsu_threshold(values: np.ndarray) -> float:
    """Otsu's threshold of values in [0, 1] (cv2's implementation on 8-bit values)."""
    v8 = np.clip(values * 255.0 + 0.5, 0, 255).astype(np.uint8).reshape(-1, 1)
    t, _ = cv2.threshold(v8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return float(t) / 255.0


def _fit_surface(gray: np.ndarray, mask: np.ndarray, max_samples: int = 6000) -> np.ndarray:
    """Least-squares quadratic surface a + bu + cv + du^2 + euv + fv^2 through the pixels
    of `mask`, in coordinates normalised to the frame (so the same coefficients describe
    the frame at any resolution): a smooth model of uneven light. A quadratic is enough
    for a linear gradient plus lens vignetting and, unlike a large morphological filter,
    costs the same at any piece size. Returns the 6 coefficients."""
    rows, cols = gray.shape
    vv, uu = np.nonzero(mask)
    if len(uu) > max_samples:
        step = len(uu) // max_samples + 1
        vv, uu = vv[::step], uu[::step]
    un, vn = (uu + 0.5) / cols - 0.5, (vv + 0.5) / rows - 0.5
    design = np.stack([np.ones_like(un), un, vn, un * un, un * vn, vn * vn], axis=1)
    # Normal equations (6x6): well conditioned in normalised coordinates, and much
    # cheaper than an SVD-based lstsq on thousands of rows.
    return np.linalg.solve(design.T @ design + 1e-9 * np.eye(6), design.T @ gray[vv, uu])


def _eval_surface(coef: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    rows, cols = shape
    gu = ((np.arange(cols) + 0.5) / cols - 0.5)[None, :]
    gv = ((np.arange(rows) + 0.5) / rows - 0.5)[:, None]
    return coef[0] + coef[1] * gu + coef[2] * gv + coef[3] * gu * gu + coef[4] * gu * gv + coef[5] * gv * gv


def border_background(values: np.ndarray, ring: np.ndarray, floor: np.ndarray, sigmas: float = 4.0) -> np.ndarray:
    """The pixels of the border `ring` that the first model of the background is fitted
    to: those within `sigmas` robust standard deviations (per channel of the (rows, cols,
    channels) `values`, at least `floor`) of the ring's median. A piece cut by the border
    covers part of the ring; fitted to as well, it bends the first light surface towards
    itself there, and the rounds that follow then take the piece for background (a piece
    over a fifth of the border was traced along its own print). The
    whole ring if fewer than half of its pixels pass (a border with no one background)."""
    ring_values = values[ring]
    median = np.median(ring_values, axis=0)
    sigma = np.maximum(1.4826 * np.median(np.abs(ring_values - median), axis=0), floor)
    near = (np.abs(values - median) <= sigmas * sigma).all(axis=-1) & ring
    return near if near.sum() >= 0.5 * ring.sum() else ring


def _robust_surface(gray: np.ndarray, rounds: int = 6) -> np.ndarray:
    """The quadratic light surface of the background (coefficients): first fitted to the
    image border (mostly table), then refitted to every pixel within 3 robust sigmas of
    the surface (iteratively reweighted least squares with 0/1 weights), so pieces, being
    outliers, drop out wherever they are."""
    mask = border_background(gray[..., None], _border_ring(gray.shape), np.array([2e-3]))
    coef = _fit_surface(gray, mask)
    for _ in range(rounds):
        resid = gray - _eval_surface(coef, gray.shape)
        sigma = 1.4826 * float(np.median(np.abs(resid[mask]))) + 2e-3
        new_mask = np.abs(resid) < 3.0 * sigma
        if new_mask.sum() < 64 or np.array_equal(new_mask, mask):
            break
        mask = new_mask
        coef = _fit_surface(gray, mask)
    return coef


_LIGHT_MODEL_SIDE_PX = 256
"""Light and polarity are estimated on a copy shrunk to this long side: light varies
slowly, and it keeps SHAPE's cost nearly independent of the resolution."""


def normalise(image) -> tuple[np.ndarray, str]:
    """Flatten the light and fix the polarity: returns (f, polarity) where f is a float
    image with the background near 0 and pieces near 1, and polarity is "dark" or
    "light" (the pieces' brightness relative to the background).

    Background = the class that dominates the image border (pieces cut by the border
    occupy only part of it). Uneven light is modelled as a multiplicative quadratic
    surface fitted to background pixels (two rounds, so a strong gradient that fools the
    first global Otsu threshold is corrected by the second).
    """
    gray = to_gray_float(image)
    span = float(gray.max() - gray.min())
    if span < 0.02:
        raise NoPieceFound("the image is uniform (no contrast): no piece in view; check exposure and camera position")
    factor = max(gray.shape) / _LIGHT_MODEL_SIDE_PX
    small = gray
    if factor > 1.5:
        small = cv2.resize(gray, (max(8, round(gray.shape[1] / factor)), max(8, round(gray.shape[0] / factor))), interpolation=cv2.INTER_AREA)
    smooth = cv2.GaussianBlur(small, (0, 0), 1.0)
    ring = _border_ring(small.shape)
    # First light model: a robust fit to all pixels (pieces are the outliers), so a
    # strong gradient cannot split the table itself into two Otsu classes.
    ratio = smooth / np.maximum(_eval_surface(_robust_surface(smooth), small.shape), 1e-3)
    top = max(float(ratio.max()), 1e-6)
    threshold = _otsu_threshold(np.clip(ratio / top, 0, 1)) * top
    dark_pieces = float(np.median(ratio[ring])) > threshold
    piece = ratio < threshold if dark_pieces else ratio > threshold
    for _ in range(2):
        background = cv2.erode((~piece).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        if background.sum() < 64:
            background = ~piece
        if background.sum() < 16 or piece.sum() < 16:
            raise NoPieceFound("no piece-coloured region stands out of the background")
        coef = _fit_surface(smooth, background)
        light = _eval_surface(coef, small.shape)
        light = np.maximum(light, 1e-3 * max(float(np.abs(light).max()), 1e-6))
        ratio = small / light  # background ~ 1 everywhere
        inside = cv2.erode(piece.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        if inside.sum() < 16:
            inside = piece
        piece_level = float(np.median(ratio[inside]))
        if abs(piece_level - 1.0) < 0.05:
            raise NoPieceFound("the pieces barely differ from the table (less than 5 % contrast after flattening)")
        f = (ratio - 1.0) / (piece_level - 1.0)
        piece = cv2.GaussianBlur(f, (0, 0), 1.0) > 0.5
    if small is not gray:
        light = _eval_surface(coef, gray.shape)
        light = np.maximum(light, 1e-3 * max(float(np.abs(light).max()), 1e-6))
        f = (gray / light - 1.0) / (piece_level - 1.0)
    return f, ("dark" if dark_pieces else "light")


def _piece_mask(f: np.ndarray) -> np.ndarray:
    """Binary piece mask from a normalised image: threshold at the midpoint, then a small
    opening so isolated noise pixels do not form blobs or bridges."""
    mask = (cv2.GaussianBlur(f, (0, 0), 1.0) > 0.5).astype(np.uint8)
    return cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))


def _components(mask: np.ndarray):
    """Connected components with stats; yields (label, area, bbox, centroid, touches)."""
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    rows, cols = mask.shape
    out = []
    for k in range(1, n):
        x, y, w, h, area = (int(s) for s in stats[k])
        touches = x == 0 or y == 0 or x + w >= cols or y + h >= rows
        out.append((k, area, (x, y, w, h), (float(centroids[k][0]), float(centroids[k][1])), touches))
    return labels, out


# --- table scan --------------------------------------------------------------------------


def find_blobs(image, downsample: int = 4, min_area_px: float = 200.0) -> list[Blob]:
    """Table scan (Section 3.2): every piece-coloured region in a *compressed* image.

    The image is shrunk by `downsample` (area averaging, cv2.INTER_AREA) before the
    analysis, which is the paper's speed-up; centroids, areas and boxes are reported in
    full-resolution pixels. Regions smaller than `min_area_px` (full-resolution px^2)
    are dust and are dropped. Sorted by area, largest first. Returns [] if no region.
    """
    gray = to_gray_float(image)
    if downsample < 1:
        raise VisionError(f"downsample must be >= 1, got {downsample}")
    small = gray
    if downsample > 1:
        size = (max(MIN_IMAGE_SIDE_PX, gray.shape[1] // downsample), max(MIN_IMAGE_SIDE_PX, gray.shape[0] // downsample))
        small = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
    sx, sy = gray.shape[1] / small.shape[1], gray.shape[0] / small.shape[0]
    try:
        f, _ = normalise(small)
    except NoPieceFound:
        return []
    _, comps = _components(_piece_mask(f))
    blobs = []
    for _, area, (x, y, w, h), (cu, cv_), touches in comps:
        full_area = area * sx * sy
        if full_area < min_area_px:
            continue
        # Pixel centres scale about the -0.5 pixel edge, not about 0.
        centroid = ((cu + 0.5) * sx - 0.5, (cv_ + 0.5) * sy - 0.5)
        bbox = (int(x * sx), int(y * sy), int(round(w * sx)), int(round(h * sy)))
        blobs.append(Blob(centroid, float(full_area), bbox, bool(touches)))
    return sorted(blobs, key=lambda b: -b.area_px)


# --- SHAPE ------------------------------------------------------------------------------


def signed_area_px(curve: np.ndarray) -> float:
    """Area enclosed by a closed (u, v) curve, positive when it runs counter-clockwise on
    the screen (rows grow downwards, hence the minus sign on the shoelace sum)."""
    u, v = curve[:, 0], curve[:, 1]
    return float(-0.5 * np.sum(u * np.roll(v, -1) - np.roll(u, -1) * v))


def polygon_centroid(curve: np.ndarray) -> np.ndarray:
    """Area centroid of the region a closed curve encloses (any orientation, any units)."""
    x, y = curve[:, 0], curve[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2.0
    return np.array([((x + xn) * cross).sum() / (6 * a), ((y + yn) * cross).sum() / (6 * a)])


def resample_closed(curve: np.ndarray, spacing: float) -> np.ndarray:
    """Resample a closed polyline at uniform arc-length `spacing` (linear interpolation)."""
    closed = np.vstack([curve, curve[:1]])
    seg = np.hypot(*np.diff(closed, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-9])
    closed = closed[keep]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    n = max(8, int(round(s[-1] / spacing)))
    t = np.arange(n) * (s[-1] / n)
    return np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=1)


def _outward_normals(curve: np.ndarray, smooth_samples: float) -> np.ndarray:
    """Unit outward normals of a screen-counter-clockwise closed (u, v) curve. The tangent is
    taken from a Gaussian-smoothed copy so pixel staircase steps do not tilt it."""
    smooth = ndimage.gaussian_filter1d(curve, smooth_samples, axis=0, mode="wrap")
    tangent = np.roll(smooth, -1, axis=0) - np.roll(smooth, 1, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    # Screen-ccw in (u, v) with v down: the interior is on the screen-left of the direction
    # of travel, so outward is (-t_v, t_u) in (u, v) numbers.
    return np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)


def _refine_along_normals(f: np.ndarray, curve: np.ndarray, reach_px: float = 3.0, step_px: float = 0.125) -> np.ndarray:
    """Move each boundary point to where the normalised image crosses 0.5 along the
    outward normal (the edge of a symmetric blur of a step sits at its midpoint).

    Hand-written because OpenCV has no iso-contour (marching squares) extraction; this is
    its equivalent restricted to a band around the pixel contour, vectorised with
    scipy's `map_coordinates`.
    """
    normals = _outward_normals(curve, 2.0)
    t = np.arange(-reach_px, reach_px + 1e-9, step_px)
    pts = curve[:, None, :] + t[None, :, None] * normals[:, None, :]
    prof = ndimage.map_coordinates(f, [pts[..., 1].ravel(), pts[..., 0].ravel()], order=1, mode="nearest")
    prof = prof.reshape(len(curve), len(t)) - 0.5
    # Crossings from inside (>0) to outside (<=0) going outward.
    cross = (prof[:, :-1] > 0) & (prof[:, 1:] <= 0)
    # The crossing nearest the expected edge, half a pixel outside the boundary pixels.
    dist = np.abs(t[:-1] + 0.5 * step_px - 0.5)
    cost = np.where(cross, dist[None, :], np.inf)
    j = np.argmin(cost, axis=1)
    found = np.isfinite(cost[np.arange(len(curve)), j])
    p0, p1 = prof[np.arange(len(curve)), j], prof[np.arange(len(curve)), j + 1]
    frac = np.where(found, p0 / np.where(p0 - p1 == 0, 1.0, p0 - p1), 0.0)
    offset = np.where(found, t[j] + frac * step_px, 0.5)
    return curve + offset[:, None] * normals


MIN_SOLIDITY = 0.6
"""A piece's area over its convex hull's: measured 0.77-0.87 on real pieces and about
0.8 on generated ones (four tabs); noise specks and clutter fall far below."""

MAX_ROUGHNESS = 6.0
"""A piece's outline is smooth: perimeter^2 / (4 pi area) is 1 for a disc, 2.2-3.0 on real
and generated pieces; ragged noise blobs exceed it many times."""


@dataclass(frozen=True)
class Region:
    """One piece-coloured region of a normalised image, judged as a candidate piece.

    area_px, bbox_px (u0, v0, width, height), centroid_px (u, v): of the region's pixels.
    cut: the image border cuts it (its pixels run along the border for more than a
        tangent contact); a region that only touches the border, as a tight crop does,
        is not cut. reason: why it is not a piece (None if it is one).
    """

    label: int
    area_px: float
    bbox_px: tuple[int, int, int, int]
    centroid_px: tuple[float, float]
    cut: bool
    reason: str | None


def _border_contact_px(mask: np.ndarray) -> int:
    return int(mask[0, :].sum() + mask[-1, :].sum() + mask[1:-1, 0].sum() + mask[1:-1, -1].sum())


def _judge(labels: np.ndarray, comp, min_area_px: float) -> Region:
    """Whether a connected component is a plausible whole piece: size, solidity,
    smoothness of its outline (OpenCV contour, hull and arc length), and border contact."""
    label, area, (x, y, w, h), centroid, touches = comp
    reason = None
    cut = False
    if area < min_area_px:
        reason = f"too small ({area} px^2, a piece has at least {min_area_px:.0f})"
    else:
        crop = (labels[y : y + h, x : x + w] == label).astype(np.uint8)
        if touches:
            # A tangent contact (a tab tip or a corner on the edge of a tight crop) is a
            # few pixels long; a cut runs along the border.
            full = np.zeros(labels.shape, np.uint8)
            full[y : y + h, x : x + w] = crop
            cut = _border_contact_px(full) > max(3.0, 0.04 * np.sqrt(area))
        contours, _ = cv2.findContours(crop, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        outline = max(contours, key=cv2.contourArea)
        hull = max(cv2.contourArea(cv2.convexHull(outline)), 1.0)
        solidity = area / hull
        roughness = cv2.arcLength(outline, True) ** 2 / (4 * np.pi * max(float(area), 1.0))
        if solidity < MIN_SOLIDITY:
            reason = f"not solid enough for a piece (solidity {solidity:.2f} < {MIN_SOLIDITY})"
        elif roughness > MAX_ROUGHNESS:
            reason = f"outline too ragged for a piece (roughness {roughness:.1f} > {MAX_ROUGHNESS})"
    return Region(label, float(area), (x, y, w, h), centroid, bool(cut), reason)


def _regions(f: np.ndarray, min_area_px: float, min_piece_fraction: float) -> tuple[np.ndarray, list[Region]]:
    """Every sizable region of a normalised image, judged (see `Region`)."""
    labels, comps = _components(_piece_mask(f))
    if not comps:
        return labels, []
    largest = max(c[1] for c in comps)
    floor = max(1.0, min_piece_fraction * largest)
    judged = [_judge(labels, c, min_area_px) for c in comps if c[1] >= floor]
    return labels, sorted(judged, key=lambda r: -r.area_px)


_PAD_PX = 4


EDGE_REACH_PX = (2.5, 4.0)
"""How far inwards and outwards along the normal from the normalised image's crossing the
cut edge is sought: further out, since where the print inside is dark and a shadow lies
outside the blurred cardboard edge can be no lighter than the background, and the colour
model then puts the outline at the print's edge, inside the cut."""

EDGE_MIN_SHARE = 0.35
"""A luma edge counts as the cut if it is at least this share of the strongest along the
normal."""

EDGE_MIN_STEP = 0.02
"""...and its gradient at least this (gray level, 0..1, per pixel): weaker is noise."""

FOOT_SHARE = 0.25
"""On a light background (`foot`) the snapped point then moves outwards to where luma comes
within this share of its step of the background's level just outside (4 px out)..."""

FOOT_MIN_STEP = 0.03
"""...or within this (gray level, 0..1), whichever is more..."""

FOOT_MAX_PX = 1.0
"""...by at most this. The cardboard's edge is darker than a light background: blurred,
its step and the print's merge into one gradient peak, which lies on the inner step (the
outlines on white sat 1.1-1.6 px inside the cut, median of every piece, scans and photos);
its outer foot is the cut. Further moves run into a shadow's edge."""


def _snap_to_cut_edge(luma: np.ndarray, curve: np.ndarray, reach_px: tuple[float, float] = EDGE_REACH_PX, step_px: float = 0.125, foot: bool = False) -> np.ndarray:
    """Move each point of a refined outline to the cut edge: the outermost strong step of
    (smoothed) luma along the outward normal within `reach_px` (inwards, outwards). Luma has the image's full
    resolution where JPEG halves the colour planes' and rings strong print colours out
    over the background, and the cut is a sharp step (the cardboard's lighter edge against
    the background) where a shadow is a soft one. Points where no step stands out keep
    their place. Sub-pixel by a parabola through the gradient peak.

    Hand-written for the same reason as `_refine_along_normals`: no OpenCV equivalent."""
    normals = _outward_normals(curve, 2.0)
    t = np.arange(-reach_px[0], reach_px[1] + 1e-9, step_px)
    pts = curve[:, None, :] + t[None, :, None] * normals[:, None, :]
    prof = ndimage.map_coordinates(luma, [pts[..., 1].ravel(), pts[..., 0].ravel()], order=1, mode="nearest").reshape(len(curve), len(t))
    g = np.abs(np.gradient(prof, step_px, axis=1))
    peak = np.zeros_like(g, bool)
    peak[:, 1:-1] = (g[:, 1:-1] >= g[:, :-2]) & (g[:, 1:-1] > g[:, 2:])
    strong = peak & (g >= np.maximum(EDGE_MIN_SHARE * g.max(axis=1, keepdims=True), EDGE_MIN_STEP))
    found = strong.any(axis=1)
    j = np.where(found, len(t) - 1 - np.argmax(strong[:, ::-1], axis=1), 1)
    j = np.clip(j, 1, len(t) - 2)
    rows = np.arange(len(curve))
    g0, g1, g2 = g[rows, j - 1], g[rows, j], g[rows, j + 1]
    den = g0 - 2 * g1 + g2
    frac = np.where(np.abs(den) > 1e-12, 0.5 * (g0 - g2) / np.where(np.abs(den) > 1e-12, den, 1.0), 0.0)
    offset = np.where(found, t[j] + np.clip(frac, -0.5, 0.5) * step_px, 0.0)
    if foot:
        # A light background (`FOOT_MAX_PX`): on to the outer foot of the step.
        outside = np.median(prof[:, t >= t[-1] - 1.0], axis=1)
        near = np.maximum(FOOT_MIN_STEP, FOOT_SHARE * np.abs(prof[rows, j] - outside))
        there = (np.abs(prof - outside[:, None]) < near[:, None]) & (t[None, :] >= t[j][:, None])
        reached = found & there.any(axis=1)
        move = np.clip(t[np.argmax(there, axis=1)] - offset, 0.0, FOOT_MAX_PX)
        offset = np.where(reached, offset + move, offset)
    return curve + offset[:, None] * normals


RIM_ONLY_DEPTH_PX = 3.0
"""How far inside the outline `PieceShape.rim_only_share` looks for the colour model's piece:
past the cardboard's rim (1-2 px here) and the blur of the cut."""


def _rim_only_share(curve: np.ndarray, colour_piece: np.ndarray) -> float:
    inner = curve - RIM_ONLY_DEPTH_PX * _outward_normals(curve, 2.0)
    seen = ndimage.map_coordinates(colour_piece.astype(np.float32), [inner[:, 1], inner[:, 0]], order=0, mode="constant", cval=0.0)
    return float(np.mean(seen < 0.5))


def _trace(f: np.ndarray, labels: np.ndarray, region: Region, spacing_px: float, polarity: str, luma: np.ndarray | None = None, foot: bool = False, colour_piece: np.ndarray | None = None) -> PieceShape:
    """SHAPE's sub-pixel outline of one region. A region touching the border is traced
    on a copy padded with background, so its outline closes along the border. luma: the
    image's smoothed gray levels, if the outline is to be snapped to the cut's luma step
    (`_snap_to_cut_edge`); foot: the background is light (the snap's `foot`); colour_piece:
    the colour model's own piece mask, for `PieceShape.rim_only_share`."""
    mask = (labels == region.label).astype(np.uint8)
    shift = 0
    if region.bbox_px[0] == 0 or region.bbox_px[1] == 0 or region.bbox_px[0] + region.bbox_px[2] >= f.shape[1] or region.bbox_px[1] + region.bbox_px[3] >= f.shape[0]:
        shift = _PAD_PX
        mask = cv2.copyMakeBorder(mask, shift, shift, shift, shift, cv2.BORDER_CONSTANT, value=0)
        f = cv2.copyMakeBorder(f, shift, shift, shift, shift, cv2.BORDER_CONSTANT, value=0.0)
        if luma is not None:
            luma = cv2.copyMakeBorder(luma, shift, shift, shift, shift, cv2.BORDER_REPLICATE)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    pixel_contour = max(contours, key=cv2.contourArea)[:, 0, :].astype(np.float64)
    if signed_area_px(pixel_contour) < 0:
        pixel_contour = pixel_contour[::-1]
    # Resample the staircase to ~1 px before refining so normals are evenly spaced.
    start = resample_closed(pixel_contour, 1.0)
    refined = _refine_along_normals(cv2.GaussianBlur(f, (0, 0), 0.7), start)
    if luma is not None:
        refined = _snap_to_cut_edge(luma, refined, foot=foot)
    # A light smoothing (sigma = 1 sample, about 1 px) averages noise on the crossings
    # without rounding corners measurably.
    refined = ndimage.gaussian_filter1d(refined, 1.0, axis=0, mode="wrap")
    curve = resample_closed(refined, spacing_px) - shift
    if signed_area_px(curve) < 0:  # refinement cannot flip it, but keep the promise
        curve = curve[::-1]
    spacing = float(np.sum(np.hypot(*np.diff(np.vstack([curve, curve[:1]]), axis=0).T)) / len(curve))
    centroid = polygon_centroid(curve)
    rows, cols = f.shape[0] - 2 * shift, f.shape[1] - 2 * shift
    return PieceShape(
        contour_px=curve,
        area_px=abs(signed_area_px(curve)),
        centroid_px=(float(centroid[0]), float(centroid[1])),
        spacing_px=spacing,
        polarity=polarity,
        image_shape=(int(rows), int(cols)),
        rim_only_share=0.0 if colour_piece is None else _rim_only_share(curve, colour_piece),
    )


DEFAULT_MIN_AREA_PX = 400.0
"""The smallest piece SHAPE accepts, pixels squared (20 x 20 px): smaller regions carry
too few boundary pixels for CORNER, and noise specks stay below it."""


def extract_shape(
    image,
    spacing_px: float = 0.5,
    min_piece_fraction: float = 0.1,
    min_area_px: float = DEFAULT_MIN_AREA_PX,
    centred: bool = False,
) -> PieceShape:
    """SHAPE: the boundary of the one whole piece in `image`, sub-pixel.

    image: gray or colour array (see `to_gray_float`), any resolution, either polarity.
    spacing_px: arc-length spacing of the returned curve, pixels.
    min_piece_fraction: regions smaller than this fraction of the largest region are
        dust, not pieces. min_area_px: absolute floor for a piece, pixels squared.
    centred: the camera was centred over the piece wanted (the cell's views): of several
        whole pieces, the one whose centre of gravity is nearest the image centre, if it
        is less than half as far as the next; the others are neighbours in view.

    A piece is a region of plausible size, solidity and outline smoothness (`Region`).
    Regions cut by the image border are partial pieces and are ignored; a piece that
    only touches the border (a tight crop) is kept. Raises `NoPieceFound` if no whole
    piece remains, `AmbiguousImage` if several do, `VisionError` for input that is not
    an image.
    """
    f, polarity = normalise(image)
    labels, regions = _regions(f, min_area_px, min_piece_fraction)
    if not regions:
        raise NoPieceFound("no piece found in the image: nothing stands out of the background")
    plausible = [r for r in regions if r.reason is None]
    if not plausible:
        raise NoPieceFound(
            f"no piece in view: {len(regions)} region(s) stand out, none like a piece (the largest is {regions[0].reason})"
        )
    whole = [r for r in plausible if not r.cut]
    if not whole:
        raise NoPieceFound(
            f"no whole piece in the image: {len(plausible)} piece-sized region(s) all cut by the image border; "
            "centre the camera over a piece"
        )
    whole_largest = max(r.area_px for r in whole)
    rivals = [r for r in whole if r.area_px >= 0.25 * whole_largest]
    if len(rivals) > 1 and centred:
        mid = np.array([(f.shape[1] - 1) / 2.0, (f.shape[0] - 1) / 2.0])
        (d0, nearest), (d1, _) = sorted(((float(np.linalg.norm(np.asarray(r.centroid_px) - mid)), k) for k, r in enumerate(rivals)))[:2]
        if d0 < 0.5 * d1:
            rivals = [rivals[nearest]]
    if len(rivals) > 1:
        raise AmbiguousImage(
            f"{len(rivals)} whole pieces in the image (centroids "
            + ", ".join(f"({r.centroid_px[0]:.0f}, {r.centroid_px[1]:.0f})" for r in rivals)
            + "); SHAPE needs exactly one: crop the image or centre the camera on one piece"
        )
    return _trace(f, labels, rivals[0], spacing_px, polarity)


@dataclass(frozen=True)
class Segmentation:
    """Every whole piece in one image (a scan or a photo of many pieces).

    shapes: the whole pieces' SHAPE outlines in reading order (top to bottom by rows of
        pieces, left to right within a row). fragments: how many piece-sized regions the
        image border cuts (ignored). rejected: why each other sizable region is not a piece.
    """

    shapes: tuple[PieceShape, ...]
    fragments: int
    rejected: tuple[str, ...]


def _reading_order(regions: list[Region]) -> list[Region]:
    """Rows of pieces: a region starts a new row when its top lies below the current
    row's mean centre line."""
    out: list[Region] = []
    rest = sorted(regions, key=lambda r: (r.bbox_px[1], r.bbox_px[0]))
    while rest:
        top = rest[0]
        line = top.bbox_px[1] + top.bbox_px[3]
        row = [r for r in rest if r.bbox_px[1] < line - 0.5 * min(top.bbox_px[3], r.bbox_px[3])]
        row = row or [top]
        out.extend(sorted(row, key=lambda r: r.centroid_px[0]))
        rest = [r for r in rest if r not in row]
    return out


def extract_shapes(
    image,
    spacing_px: float = 0.5,
    min_piece_fraction: float = 0.25,
    min_area_px: float = DEFAULT_MIN_AREA_PX,
    normalised: tuple[np.ndarray, str] | None = None,
    snap_to_luma: bool = False,
    light_background: bool = False,
    colour_piece: np.ndarray | None = None,
) -> Segmentation:
    """SHAPE for every whole piece in `image` (see `Segmentation`); regions below
    `min_piece_fraction` of the largest plausible piece are dust. Raises `NoPieceFound`
    only for an image without contrast. normalised: the image's (f, polarity) if already
    made by another model of the background (`vision.background.normalise_any`), else
    `normalise`'s. light_background: the snap to luma goes on to the outer foot of the
    cut's step (`FOOT_MAX_PX`). colour_piece: the colour model's piece mask (before its
    holes and rim-ringed print are filled), for each shape's `rim_only_share`."""
    f, polarity = normalise(image) if normalised is None else normalised
    labels, regions = _regions(f, min_area_px, 0.0)
    plausible = [r for r in regions if r.reason is None]
    largest = max((r.area_px for r in plausible), default=0.0)
    pieces = [r for r in plausible if r.area_px >= min_piece_fraction * largest]
    rejected = tuple(r.reason for r in regions if r.reason is not None and r.area_px >= max(min_area_px, min_piece_fraction * largest))
    rejected += tuple(
        f"too small beside the largest piece ({r.area_px:.0f} px^2 < {min_piece_fraction:.0%} of {largest:.0f})"
        for r in plausible
        if r.area_px < min_piece_fraction * largest and r.area_px >= 0.1 * largest
    )
    whole = [r for r in pieces if not r.cut]
    luma = cv2.GaussianBlur(to_gray_float(image), (0, 0), 0.7) if snap_to_luma and whole else None
    shapes = tuple(_trace(f, labels, r, spacing_px, polarity, luma, light_background, colour_piece) for r in _reading_order(whole))
    return Segmentation(shapes=shapes, fragments=len(pieces) - len(whole), rejected=rejected)


def _two_levels(image, polarity: str) -> np.ndarray:
    """A normalised image (background 0, pieces 1) from one global Otsu threshold, for
    pieces of known polarity under even light: unlike `normalise` it needs no border
    of background, so a block of pieces may fill most of the view."""
    gray = to_gray_float(image)
    smooth = cv2.GaussianBlur(gray, (0, 0), 1.0)
    t = _otsu_threshold(np.clip(smooth, 0.0, 1.0))
    dark = smooth < t
    if dark.all() or not dark.any():
        raise NoPieceFound("nothing stands out of the background")
    lo, hi = float(np.median(gray[dark])), float(np.median(gray[~dark]))
    if hi - lo < 0.05:
        raise NoPieceFound("the pieces barely differ from the table")
    return (hi - gray) / (hi - lo) if polarity == "dark" else (gray - lo) / (hi - lo)


def trace_regions(image, polarity: str | None = None, spacing_px: float = 0.5, min_area_px: float = DEFAULT_MIN_AREA_PX) -> list[np.ndarray]:
    """The sub-pixel outline of every piece-coloured region of `image`, whatever it
    holds: a block of assembled pieces (one region when the seams do not show), pieces
    cut by the border (those parts of the outline that run along the border are left
    out, since they are the image's edge, not the piece's). For re-observing pieces of
    known shape (`jigsawbot.vision.track`), where SHAPE's one-whole-piece rule does
    not apply. `polarity` ("dark" or "light", as SHAPE saw the pieces before): then a
    global threshold (`_two_levels`) replaces `normalise`'s light model, which needs the
    image border to be mostly background. Returns [] for an image with nothing in it."""
    try:
        if polarity is None:
            f, polarity = normalise(image)
        else:
            f = _two_levels(image, polarity)
    except NoPieceFound:
        return []
    labels, regions = _regions(f, min_area_px, 0.0)
    rows, cols = f.shape
    out = []
    for region in regions:
        curve = _trace(f, labels, region, spacing_px, polarity).contour_px
        inside = (curve[:, 0] > 1.5) & (curve[:, 0] < cols - 2.5) & (curve[:, 1] > 1.5) & (curve[:, 1] < rows - 2.5)
        if inside.any():
            out.append(curve[inside])
    return out
