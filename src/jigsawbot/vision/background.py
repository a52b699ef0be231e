"""A colour model of a plain background, learnt from the image border: which pixels are
not background, as a normalised image (background 0, pieces 1) for SHAPE.

Grey levels cannot tell a piece's dark print from black cloth, nor green print from
green felt: the background is modelled in CIE Lab instead. Each channel's background
colour is a smooth quadratic surface over the frame (uneven light, vignetting), fitted
first to the image border and then to every pixel that fits it (pieces drop out as
outliers); a pixel's distance from the background is its Mahalanobis distance under the
background's own residual spread (felt fibres and wood grain make that spread larger).
Darker-than-background residuals of lightness alone weigh less, since shadows darken the
background without changing its hue. A piece has no holes: anything a piece region
encloses (dark print inside it, ringed by the lighter cardboard edge) is filled in.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from jigsawbot.errors import NoPieceFound
from jigsawbot.vision.shape import _border_ring, border_background, _eval_surface, _fit_surface, normalise, to_gray_float

MODEL_SIDE_PX = 320
"""The background model is fitted on a copy shrunk to this long side."""

PIECE_SIGMAS = 6.0
"""A pixel this many background standard deviations away is piece (f = 0.5 there)."""

SHADOW_WEIGHT = 0.3
"""Weight of a darker-than-background lightness residual (shadows) in the distance."""

_NOISE_FLOOR = np.array([1.5, 1.5, 1.5])  # Lab units: JPEG and sensor noise on a flat cloth


def _lab(image: np.ndarray) -> np.ndarray:
    img = image[:, :, :3]
    if img.dtype == np.uint8:
        img = img.astype(np.float32) / 255.0
    elif img.dtype == np.uint16:
        img = img.astype(np.float32) / 65535.0
    return cv2.cvtColor(np.clip(img.astype(np.float32), 0, 1), cv2.COLOR_BGR2Lab)


def _fit(lab: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
    return [_fit_surface(lab[:, :, c].astype(np.float64), mask) for c in range(3)]


def _residual(lab: np.ndarray, coefs) -> np.ndarray:
    return np.stack([lab[:, :, c] - _eval_surface(coefs[c], lab.shape[:2]) for c in range(3)], axis=-1)


def _distance(resid: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    r = resid / sigma
    r[..., 0] = np.where(r[..., 0] < 0, SHADOW_WEIGHT * r[..., 0], r[..., 0])
    return np.sqrt((r * r).sum(axis=-1))


def colour_normalise(image: np.ndarray) -> tuple[np.ndarray, str]:
    """(f, polarity) as `shape.normalise` returns them, from a colour (BGR) image: f is 0
    on the background and 1 on pieces, crossing 0.5 at their edges; polarity says whether
    the pieces are on the whole darker or lighter than the background."""
    rows, cols = image.shape[:2]
    lab = _lab(image)
    factor = max(rows, cols) / MODEL_SIDE_PX
    small = lab if factor <= 1.5 else cv2.resize(lab, (max(8, round(cols / factor)), max(8, round(rows / factor))), interpolation=cv2.INTER_AREA)
    mask = border_background(small, _border_ring(small.shape[:2]), _NOISE_FLOOR)
    coefs = _fit(small, mask)
    for _ in range(4):
        resid = _residual(small, coefs)
        sigma = np.maximum(1.4826 * np.median(np.abs(resid[mask]), axis=0), _NOISE_FLOOR)
        background = _distance(resid.copy(), sigma) < 3.0
        background = cv2.erode(background.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        if background.sum() < 64:
            break
        mask = background
        coefs = _fit(small, mask)
    resid = _residual(small, coefs)
    sigma = np.maximum(1.4826 * np.median(np.abs(resid[mask]), axis=0), _NOISE_FLOOR)
    d = _distance(_residual(lab, coefs), sigma.astype(np.float32))
    f = d / (2.0 * PIECE_SIGMAS)
    piece = f > 0.5
    if piece.sum() < 16:
        raise NoPieceFound("nothing differs from the background in colour: no piece in view")
    # No holes in a piece: fill what each region encloses (ringed dark print).
    filled = ndimage.binary_fill_holes(piece)
    # Near an edge, scale the distance by the piece's own (the largest close by), so f
    # crosses 0.5 where a pixel is half piece, half background, whatever the piece's
    # contrast: a fixed scale would put the edge where a far-off colour is only a tenth
    # mixed in, outside the cut.
    band_px = 3
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band_px + 1, 2 * band_px + 1))
    filled8 = filled.astype(np.uint8)
    band = (cv2.dilate(filled8, kernel) > 0) & ~(cv2.erode(filled8, kernel) > 0)
    local = np.maximum(cv2.dilate(d, kernel), 2.0 * PIECE_SIGMAS)
    f = np.where(band, d / local, np.where(filled, 1.0, np.minimum(f, 1.0))).astype(np.float64)
    # Only the edge's own blur needs the ratio: deeper inside, a bright patch of print
    # beside a dark one must not make the dark one look like background.
    f[cv2.erode(filled8, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))) > 0] = 1.0
    lightness = lab[:, :, 0]
    bg_l = float(np.median(lightness[~filled])) if (~filled).any() else 50.0
    polarity = "light" if float(np.median(lightness[filled])) > bg_l else "dark"
    return f, polarity


def normalise_any(image) -> tuple[np.ndarray, str]:
    """(f, polarity) for `shape.extract_shapes`: the colour model for a colour image, the
    gray one (`shape.normalise`) for a gray or flat-looking one."""
    gray = to_gray_float(image)  # validates the input whatever its kind
    if image.ndim == 3 and image.shape[2] >= 3 and float(gray.max() - gray.min()) >= 0.02:
        return colour_normalise(image)
    return normalise(image)
