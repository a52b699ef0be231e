"""A colour model of a plain background, learnt from the image border: which pixels are
not background, as a normalised image (background 0, pieces 1) for SHAPE.

Grey levels cannot tell a piece's dark print from black cloth, nor green print from
green felt: the background is modelled in colour instead. Each BGR channel's background
is a smooth quadratic surface over the frame (uneven light, vignetting), fitted first to
the image border and then to every pixel that fits it (pieces drop out as outliers). A
pixel's distance from the background is split along the background's own colour
direction (a shadow, felt fibres, wood grain scale that colour) and across it (a change
of chromaticity), each in the background's own robust spread; a darkening down to
`SHADOW_FLOOR` counts by its share of the brightness, so shadows stay background on
white paper as on felt, unless the darker region is too wide for a shadow beside a piece
(grey print on white: `SHADOW_MAX_THICKNESS`); a lightening counts in a spread of at least
`LIGHT_SPREAD` of the brightness (uneven light, a real photo's light halo round the cut).
The spreads are measured at the full resolution the pixels are judged at; a background
much rougher there than on the shrunk copy (woven cloth, `TEXTURE_RATIO`) is judged on a
copy blurred over its texture, with no shadow allowance. A piece has no holes and no narrow inlets: the cut's own luma
edges (`cut_edges`) seal channels where the print beside the cut has the background's
colour, then a closing and hole filling (`solid`). On a light background, print of the
paper's own colour (white on white) is found by the cardboard's darker rim that rings it
(`enclosed_print`).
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

SHADOW_SCALE = 0.12
"""A shadow darkening the background by this share of its brightness counts as one sigma."""

SHADOW_FLOOR = 0.4
"""A shadow leaves at least this share of the background's brightness; darker is not one."""

SHADOW_CHROMA = 0.5
"""A change of chromaticity in a shadow darkening by a share s weighs 1 / (1 + SHADOW_CHROMA s)."""

SHADOW_MAX_THICKNESS = 0.09
"""A shadow is a band beside a piece (its offset plus its softness): a region darkened like
a shadow whose inscribed disc's radius is over this share of the piece size is print
(grey print on white cloth). On the model's shrunk copy: the generated photos' shadow-like
regions up to 0.05 (regular seeds 1-10), the dev photos' grey print 0.12-0.22."""

TEXTURE_RATIO = 2.5
"""A background whose spread along its colour is over this many times wider at full
resolution than on the shrunk copy is textured (woven cloth: 3.9-6.6 on the dev photos;
the generated scans 0.9-1.6, plain photos 1.0-1.2). There colour cannot tell a shadow from
grey print whatever their shape (thin grey print at a tab's tip was left out), and the
texture's own spread is already wider than a soft shadow: darkening counts in full."""

TEXTURE_BLUR_FRACTION = 0.4
"""...and judged on a copy blurred by this share of the shrink factor (Gaussian sigma, px)."""

LIGHT_SPREAD = 0.02
"""A lightening of the background's own colour is judged in a spread of at least this share
of its brightness (so 12 % brighter is piece): uneven light that the quadratic surface
misses (up to 6.5 % brighter in the dev photos' blanks and corners) and a real photo's
light halo round the cut (8-11 % brighter on the dev photos; taken in part, the closing
grew the outlines by 5 px there) are background."""

CLOSE_FRACTION = 0.015
"""Inlets narrower than twice this share of the piece size are closed (`solid`)..."""

CLOSE_MAX_PX = 5
"""...and than twice this many pixels: a channel is the blur of a seam in print, a few
pixels wide whatever the piece's size, while a larger disc rounds the outline's own
concave turns (on the dev photos' 900 px pieces a 12 px disc cost rank first)."""

EDGE_NEAR_FRACTION = 0.06
"""Cut edges are looked for in the inlets of the colour model's pieces up to this share of
the piece size wide (a closing by it)."""

EDGE_CHAIN_FRACTION = 0.3
"""How far from the colour model's piece a cut-edge chain is followed (share of the size)."""

SPECK_FRACTION = 0.0015
"""Specks of colour noise up to this share of the piece size across are no piece where the
cut edges are sought (`cut_edges`): a 3 x 3 opening on the dev photos' 900 px pieces,
none below 330 px."""

EDGE_OVER_TEXTURE = 1.5
"""Canny's high threshold over the background texture's 99.5th-percentile gradient."""

EDGE_MIN_SOBEL = 40.0
"""...and at least this (Sobel magnitude, 8-bit levels): a step of about 10 levels."""

EDGE_GAP_CLOSINGS = 2.0
"""A long cut-edge chain that stops short of the colour model's piece is kept if it comes
within this many closing radii of it (`solid`'s closing then bridges the gap): Canny breaks
the cut's chain where the rim's valley beside white print turns into the step beside dark
print, 2-4 px from the piece (white scans: the whole white corner of a piece was lost)."""

EDGE_LONG_FRACTION = 0.1
"""...if it is at least this share of the piece size long (Canny pixels)..."""

EDGE_DEPTH_GAPS = 3.0
"""...and reaches at least this many times that gap away from the piece: a cut's chain round
a bite of background-coloured print leaves the piece, where a shadow's or a texture's edge
runs beside it (a photo's shadow edge kept this way made outlines ragged)."""

LIGHT_BACKGROUND = 0.7
"""A background whose luma (0..1) is at least this is light: the cardboard's cut edge (about
0.8 on the generated pieces) is darker than it, a thin dark valley round print of the
background's colour (`enclosed_print`), and the luma step at the cut is the rim's outer
foot rather than the print's edge (`shape._snap_to_cut_edge`'s `foot`)."""

RIM_BLACKHAT_PX = 3
"""The rim is sought as a dark line narrower than a disc of this radius (a black-hat)..."""

RIM_OVER_TEXTURE = 2.0
"""...at least this many times the background's own 99.5th-percentile black-hat (and at least
`RIM_MIN_LEVELS` gray levels), followed down to `RIM_HYSTERESIS` of it along the line."""

RIM_MIN_LEVELS = 4.0
RIM_HYSTERESIS = 0.6

RIM_REACH_FRACTION = 0.6
"""Rim lines are sought this far (share of the piece size) from the colour model's piece:
white print can take half a piece, and the size is then measured on what is left of it."""

ENCLOSE_CLOSE_FRACTION = 0.025
"""Gaps of up to twice this share of the piece size (3-8 px) in the ring of rim lines, cut
edges and piece are closed before what it encloses is filled (`enclosed_print`)..."""

ENCLOSE_THICK = 1.5
"""...and only regions with an inscribed disc over this many closing radii are taken: thinner
ones are what the closing itself adds in concave turns."""

ENCLOSE_MAX_SHADE = 0.05
"""An enclosed pixel darker than the background in its own colour by more than this share of
its brightness is shadow, not print (white print is the paper's brightness, within a few
per cent): a photo's soft shadow beside the cut is ringed by noise edges."""

ENCLOSE_MAX_ROUGHNESS = 1.7
"""...nor rougher than this many times the background (median |luma - its 2 px blur|)..."""

ROUGHNESS_FLOOR = 0.25
"""...or than this (gray levels, 0..255): JPEG flattens a plain synthetic paper to nothing
(0.015), where the generated scans' paper is 0.7 and the dev photos' cloth 0.28-0.42."""

_NOISE_FLOOR = np.array([0.006, 0.015])  # BGR units (0..1): sensor noise; JPEG rings colour out from strong print


def _float_bgr(image: np.ndarray) -> np.ndarray:
    img = image[:, :, :3]
    if img.dtype == np.uint8:
        return img.astype(np.float32) / 255.0
    if img.dtype == np.uint16:
        return img.astype(np.float32) / 65535.0
    return np.clip(img.astype(np.float32), 0, 1)


def _lab(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(_float_bgr(image), cv2.COLOR_BGR2Lab)


def _fit(values: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
    return [_fit_surface(values[:, :, c].astype(np.float64), mask) for c in range(values.shape[2])]


def _surface(coefs, shape) -> np.ndarray:
    return np.stack([_eval_surface(c, shape) for c in coefs], axis=-1).astype(np.float32)


def _components(bgr: np.ndarray, bg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(along, across) of each pixel's colour against the background's there: `along`
    the signed excess along the background's own colour direction (a shadow or a darker
    fibre scales the background colour, so it moves a pixel along that direction only),
    `across` the length of the rest (a change of chromaticity)."""
    norm = np.maximum(np.linalg.norm(bg, axis=-1), 1e-4)
    unit = bg / norm[..., None]
    proj = (bgr * unit).sum(axis=-1)
    across = np.linalg.norm(bgr - proj[..., None] * unit, axis=-1)
    return proj - norm, across, norm


def _distance(along: np.ndarray, across: np.ndarray, norm: np.ndarray, sigma: np.ndarray, shadows: bool | np.ndarray = True) -> np.ndarray:
    """Background distance in robust sigmas. A darkening of the background's own colour
    (negative `along`) down to `SHADOW_FLOOR` of its brightness may be a shadow's: it
    counts by its share of the brightness (`SHADOW_SCALE` a sigma), whatever the noise,
    so that a shadow on white paper weighs no more than one on grey cloth; darker still
    counts in full. shadows: where that allowance holds (True: everywhere); elsewhere a
    darkening counts in full. A lightening counts in a spread of at least `LIGHT_SPREAD`
    of the brightness."""
    dark = np.maximum(-along, 0.0)
    allowed = (1.0 - SHADOW_FLOOR) * norm
    shade = np.minimum(dark, allowed) / norm
    # (and never more than its own sigmas: on black cloth, noise alone darkens by half)
    shadow_sig = np.minimum(shade / SHADOW_SCALE, np.minimum(dark, allowed) / sigma[0])
    shadow_sig = np.where(shadows, shadow_sig, np.minimum(dark, allowed) / sigma[0])
    shade = np.where(shadows, shade, 0.0)
    along_sig = np.where(along >= 0, along / np.maximum(sigma[0], LIGHT_SPREAD * norm), shadow_sig + np.maximum(dark - allowed, 0.0) / sigma[0])
    # In a shadow, JPEG's colour ringing from the print beside it is no weaker, while
    # the colour it rings on is darker: its change of chromaticity weighs less there.
    return np.sqrt(along_sig**2 + (across / (sigma[1] * (1.0 + SHADOW_CHROMA * shade))) ** 2)


def _sigmas(along: np.ndarray, across: np.ndarray, mask: np.ndarray) -> np.ndarray:
    a = along[mask]
    # |across| of a 2-D isotropic Gaussian is Rayleigh: median = 1.1774 sigma.
    return np.maximum(np.array([1.4826 * np.median(np.abs(a - np.median(a))), np.median(across[mask]) / 1.1774]), _NOISE_FLOOR)


def _piece_size_px(mask: np.ndarray) -> float:
    """The typical piece's size (sqrt of area) among a mask's sizable regions."""
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA].astype(float)
    if len(areas) == 0:
        return 0.0
    big = areas[areas >= 0.1 * areas.max()]
    return float(np.sqrt(np.median(big)))


def _distance_to(mask: np.ndarray) -> np.ndarray:
    """Each pixel's Euclidean distance to the nearest pixel of `mask` (0 on it)."""
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def cut_edges(image: np.ndarray, piece: np.ndarray, size_px: float) -> np.ndarray:
    """Strong luma steps (OpenCV's Canny) close to the pieces: the cut edge, where the
    cardboard's edge stands out of the background even where the print beside it has
    the background's colour. The thresholds stand above the background's own texture
    (wood grain, felt fibres): its gradients away from the pieces set them."""
    gray = cv2.GaussianBlur(cv2.cvtColor(np.ascontiguousarray(image[:, :, :3]), cv2.COLOR_BGR2GRAY), (0, 0), 1.0)
    near = max(3, int(round(EDGE_NEAR_FRACTION * size_px)))
    # Distances to the pieces (OpenCV's distance transform) stand in for dilations by
    # large discs, whose cost grows with the disc's area on a full-resolution photo.
    # Specks of colour noise just outside a large piece (a real photo's light halo round
    # the cut) must not reach a halo or texture edge beside it: an opening takes them off
    # first where they are small beside the piece (on small pieces the same opening took
    # off parts of the thin cardboard rim: photo on grey, outline within 1 % 0.84 -> 0.72).
    speck = int(round(SPECK_FRACTION * size_px))
    if speck >= 1:
        piece = cv2.morphologyEx(piece.astype(np.uint8), cv2.MORPH_OPEN, np.ones((2 * speck + 1, 2 * speck + 1), np.uint8)) > 0
    to_piece = _distance_to(piece)
    # Only inlets of the pieces (what a closing adds): beside a straight stretch of the
    # outline, background texture or colour rings must not grow the piece.
    zone = _distance_to(to_piece > near) > near
    zone |= to_piece <= 2.0  # the cut just outside
    far = to_piece > 2 * near
    if far.sum() < 64:
        return np.zeros_like(piece)
    mag = cv2.magnitude(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
    high = max(EDGE_MIN_SOBEL, EDGE_OVER_TEXTURE * float(np.percentile(mag[far], 99.5)))
    edges = cv2.Canny(gray, 0.5 * high, high, L2gradient=True) > 0
    # The cut edge is one chain of edge pixels around a piece: where the print beside a
    # long stretch of it has the background's colour (white print on white paper), the
    # chain is followed out from where it touches the piece, within `EDGE_CHAIN_FRACTION`.
    n, chains = cv2.connectedComponents(edges.astype(np.uint8), connectivity=8)
    touching = np.unique(chains[edges & zone])
    within = to_piece <= max(3, round(EDGE_CHAIN_FRACTION * size_px))
    kept = np.isin(chains, touching[touching > 0]) & within
    # Long chains that stop a few pixels short of the piece and run away from it: the cut's
    # chain round white print, broken by Canny where the print beside the cut turns dark.
    r_close = int(np.clip(round(CLOSE_FRACTION * size_px), 1, CLOSE_MAX_PX))
    gap = EDGE_GAP_CLOSINGS * r_close
    candidates = np.unique(chains[edges & within & (to_piece <= gap)])
    candidates = candidates[(candidates > 0) & ~np.isin(candidates, touching)]
    if len(candidates):
        own = np.where(edges & within, chains, 0)
        length = ndimage.sum(np.ones_like(own), own, candidates)
        depth = ndimage.maximum(to_piece, own, candidates)
        long_ = candidates[(length >= EDGE_LONG_FRACTION * size_px) & (depth >= EDGE_DEPTH_GAPS * gap)]
        kept |= np.isin(chains, long_) & within
    return kept & ~_loops_off(kept, to_piece)


LOOP_MIN_AREA_PX = 9
"""The least area a chain's own loop must enclose to be taken for a thing lying on the
background (`_loops_off`): smaller rings are Canny's own wiggles at a junction."""


def _loops_off(edges: np.ndarray, to_piece: np.ndarray) -> np.ndarray:
    """The edge chains beyond the cut's own band (over 2.5 px from the colour model's piece)
    that close a loop on their own, round no piece: a fibre, a hair or a crumb lying on the
    background, which touches the cut's chain somewhere (the dev photo 92: a fibre's ring at
    a corner, 50 px across on a 950 px piece, was filled into the piece). The cut edge
    leaves the piece and comes back to it; only the piece closes it. Loops that hold piece
    pixels (the cut chain running round a piece whose rim the colour model lost) stay."""
    out = edges & (to_piece > 2.5)
    if not out.any():
        return out
    holes = ndimage.binary_fill_holes(out) & ~out
    n_holes, hole_labels = cv2.connectedComponents(holes.astype(np.uint8), connectivity=4)
    if n_holes <= 1:
        return np.zeros_like(out)
    index = np.arange(1, n_holes)
    area = ndimage.sum(np.ones_like(hole_labels), hole_labels, index)
    holds_piece = ndimage.minimum(to_piece, hole_labels, index) <= 0
    foreign = np.concatenate([[False], (area >= LOOP_MIN_AREA_PX) & ~holds_piece])[hole_labels]
    if not foreign.any():
        return np.zeros_like(out)
    n, chains = cv2.connectedComponents(out.astype(np.uint8), connectivity=8)
    ring = cv2.dilate(foreign.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    looped = np.unique(chains[ring & out])
    return np.isin(chains, looped[looped > 0])


def solid(piece: np.ndarray, edges: np.ndarray | None = None, size_px: float | None = None) -> np.ndarray:
    """A piece has no holes and no narrow inlets: the blurred seam between two patches of
    print can pass through the background's colour and, where it reaches the cut edge,
    opens a channel into the piece that hole filling alone leaves open. The cut's own edge
    pixels (`cut_edges`) are added, a closing by `CLOSE_FRACTION` of the piece size (no
    real inlet of a cut is that narrow: a blank's neck is a fifth of the piece) bridges
    what gaps remain, holes are filled, and an opening takes off the edge lines that
    stuck out."""
    size = _piece_size_px(piece) if size_px is None else size_px
    r = int(np.clip(round(CLOSE_FRACTION * size), 1, CLOSE_MAX_PX))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    pad = r + 1
    grown = piece if edges is None else piece | edges
    padded = cv2.copyMakeBorder(grown.astype(np.uint8), pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    closed = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, kernel)[pad:-pad, pad:-pad] > 0
    filled = ndimage.binary_fill_holes(closed | piece)
    if edges is not None:
        filled = cv2.morphologyEx(filled.astype(np.uint8), cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))) > 0
        filled |= ndimage.binary_fill_holes(piece)
    return filled


def enclosed_print(image: np.ndarray, piece: np.ndarray, filled: np.ndarray, size_px: float, shade: np.ndarray) -> np.ndarray:
    """On a light background: the print of the background's colour (white print on white
    paper) that the cut's rim rings in, which the colour model leaves out of `filled`.

    The cardboard's cut edge is darker than a light background: beside white print it is a
    thin dark line (a valley; OpenCV's black-hat finds it, with hysteresis along the line),
    and beside darker print a step (Canny). Rim lines, cut edges and the piece together ring
    the white print in; gaps of a few pixels (`ENCLOSE_CLOSE_FRACTION`) are closed, and the
    enclosed regions that are thick (`ENCLOSE_THICK`), not shadow-dark (`ENCLOSE_MAX_SHADE`
    by `shade`, the signed share of the background's brightness along its colour), no
    rougher than the background (`ENCLOSE_MAX_ROUGHNESS`) and not on the image border are
    returned, with the rim pixels right round them. Hole filling in
    `solid` already takes white print that the piece itself rings; this takes what only the
    rim closes. (GrabCut, initialised from the colour model, was tried first: its colour
    models cannot tell white print from white paper either, and it took no more of it.)"""
    gray = cv2.GaussianBlur(cv2.cvtColor(np.ascontiguousarray(image[:, :, :3]), cv2.COLOR_BGR2GRAY).astype(np.float32), (0, 0), 0.7)
    if image.dtype == np.uint16:
        gray = gray / 257.0
    elif image.dtype != np.uint8:
        gray = gray * 255.0
    to_piece = _distance_to(piece)
    reach = to_piece <= RIM_REACH_FRACTION * size_px
    far = to_piece > 0.2 * size_px
    none = np.zeros_like(filled)
    if far.sum() < 64:
        return none
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * RIM_BLACKHAT_PX + 1, 2 * RIM_BLACKHAT_PX + 1))
    valley = cv2.morphologyEx(gray, cv2.MORPH_BLACKHAT, disc)
    high = max(RIM_OVER_TEXTURE * float(np.percentile(valley[far], 99.5)), RIM_MIN_LEVELS)
    line = (valley > RIM_HYSTERESIS * high) & reach
    n, labels = cv2.connectedComponents(line.astype(np.uint8), connectivity=8)
    strong = np.unique(labels[line & (valley > high)])
    ring = filled | (np.isin(labels, strong[strong > 0]) & line)
    mag = cv2.magnitude(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
    canny_high = max(EDGE_MIN_SOBEL, EDGE_OVER_TEXTURE * float(np.percentile(mag[far], 99.5)))
    ring |= (cv2.Canny(np.clip(gray + 0.5, 0, 255).astype(np.uint8), 0.5 * canny_high, canny_high, L2gradient=True) > 0) & reach
    r = int(np.clip(round(ENCLOSE_CLOSE_FRACTION * size_px), 3, 8))
    pad = r + 2
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    closed = cv2.morphologyEx(cv2.copyMakeBorder(ring.astype(np.uint8), pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0), cv2.MORPH_CLOSE, kernel)[pad:-pad, pad:-pad] > 0
    inside = ndimage.binary_fill_holes(closed) & ~filled
    print_like = inside & (shade >= -ENCLOSE_MAX_SHADE)
    n, labels = cv2.connectedComponents(print_like.astype(np.uint8), connectivity=8)
    if n <= 1:
        return none
    index = np.arange(1, n)
    thick = np.asarray(ndimage.maximum(cv2.distanceTransform(print_like.astype(np.uint8), cv2.DIST_L2, 3), labels, index)) > ENCLOSE_THICK * r
    # Print is no rougher than the paper: cloth between a crease or a fibre and the piece
    # is (1.8-5.5 times the background's roughness on the dev photos; the generated white
    # print 0.02-0.3 on scans, 1.0-1.6 on the noisier photos).
    rough = np.abs(gray - cv2.GaussianBlur(gray, (0, 0), 2.0))
    deep = cv2.erode(print_like.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    deep_labels = np.where(deep, labels, 0)
    region_rough = np.asarray(ndimage.median(rough, np.where(np.isin(labels, np.unique(deep_labels)), deep_labels, labels), index))
    thick &= region_rough <= ENCLOSE_MAX_ROUGHNESS * max(float(np.median(rough[far])), ROUGHNESS_FLOOR)
    keep = np.concatenate([[False], thick])
    on_border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    keep[on_border] = False
    core = keep[labels]
    if not core.any():
        return none
    # The rim itself (darker: not print-like) right round the region belongs to the piece.
    return core | (inside & (cv2.dilate(core.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0))


def _thick_shadows(piece: np.ndarray, plain: np.ndarray) -> np.ndarray:
    """The regions that only the shadow allowance keeps out of the pieces (darker than the
    background in its own colour, `plain` piece without the allowance), that touch a piece
    and not the image border, and that are too thick for a shadow beside a piece
    (`SHADOW_MAX_THICKNESS`): print in a darker shade of the background's colour. Colour
    cannot tell such print from a shadow; their shape and place can. (A broad shadow
    reaching in from the image border, as on the dev photo 69, stays background.)"""
    shadowlike = plain & ~piece
    if not shadowlike.any():
        return shadowlike
    size = _piece_size_px(piece | shadowlike)
    inscribed = cv2.distanceTransform(shadowlike.astype(np.uint8), cv2.DIST_L2, 3)
    n, labels = cv2.connectedComponents(shadowlike.astype(np.uint8), connectivity=8)
    index = np.arange(1, n)
    thick = ndimage.maximum(inscribed, labels, index) > SHADOW_MAX_THICKNESS * size
    thick &= ndimage.maximum(cv2.dilate(piece.astype(np.uint8), np.ones((3, 3), np.uint8)), labels, index) > 0
    on_border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    thick[on_border[on_border > 0] - 1] = False
    print_like = np.concatenate([[False], thick])[labels]
    if not print_like.any():
        return print_like
    # Only the thick part of such a region is print: within the discs too wide for a
    # shadow that fit in it (an opening). Its thin offshoots may still be shadow-like
    # marks on the background: the dev photo 19's grey smudge on the paper, touching grey
    # print at a corner, was taken into the piece with the print (45 px off `main`'s).
    limit = SHADOW_MAX_THICKNESS * size
    core = cv2.distanceTransform(print_like.astype(np.uint8), cv2.DIST_L2, 3) > limit
    return print_like & (_distance_to(core) <= limit + 1.0)


def colour_normalise(image: np.ndarray, seen: dict | None = None) -> tuple[np.ndarray, str]:
    """(f, polarity) as `shape.normalise` returns them, from a colour (BGR) image: f is 0
    on the background and 1 on pieces, crossing 0.5 at their edges; polarity says whether
    the pieces are on the whole darker or lighter than the background. `seen`, if given,
    gets "textured": whether the background is woven (`TEXTURE_RATIO`), "light": whether it
    is light (`LIGHT_BACKGROUND`), and "colour_piece": the pixels the colour model alone takes
    for piece (before holes, channels and rim-ringed print are filled)."""
    rows, cols = image.shape[:2]
    bgr = _float_bgr(image)
    factor = max(rows, cols) / MODEL_SIDE_PX
    small = bgr if factor <= 1.5 else cv2.resize(bgr, (max(8, round(cols / factor)), max(8, round(rows / factor))), interpolation=cv2.INTER_AREA)
    mask = border_background(small, _border_ring(small.shape[:2]), np.full(3, _NOISE_FLOOR[0]))
    coefs = _fit(small, mask)
    for _ in range(4):
        along, across, norm = _components(small, _surface(coefs, small.shape[:2]))
        sigma = _sigmas(along, across, mask)
        background = _distance(along, across, norm, sigma) < 3.0
        background = cv2.erode(background.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        if background.sum() < 64:
            break
        mask = background
        coefs = _fit(small, mask)
    # Print in a darker shade of the background's colour, judged on the shrunk copy, where
    # a woven background's texture does not break it up.
    along, across, norm = _components(small, _surface(coefs, small.shape[:2]))
    sigma = _sigmas(along, across, mask)
    print_like = _thick_shadows(_distance(along, across, norm, sigma) > PIECE_SIGMAS, _distance(along, across, norm, sigma, shadows=False) > PIECE_SIGMAS)
    if not print_like.any():
        print_like = np.zeros((rows, cols), bool)
    elif small is not bgr:
        print_like = cv2.resize(cv2.dilate(print_like.astype(np.uint8), np.ones((3, 3), np.uint8)), (cols, rows), interpolation=cv2.INTER_NEAREST) > 0
    along, across, norm = _components(bgr, _surface(coefs, (rows, cols)))
    # The spread is measured at the resolution of the pixels it judges: shrinking averages
    # a woven or grained background's texture away (a white fabric's weave spread 4-7 x
    # wider at full resolution on the dev photos), and the shrunk copy's spread then took
    # most of the fabric for piece.
    sigma_small = sigma
    if small is not bgr:
        mask = cv2.resize(mask.astype(np.uint8), (cols, rows), interpolation=cv2.INTER_NEAREST) > 0
    sigma = _sigmas(along, across, mask).astype(np.float32)
    textured = bool(sigma[0] > TEXTURE_RATIO * sigma_small[0])
    if textured:
        # A woven background (`TEXTURE_RATIO`): the colour is judged on a copy blurred
        # over the weave (its period is a few pixels, the cut a sharp step that the
        # outline's refinement finds again), in that copy's own spread, and without the
        # shadow allowance.
        blur = TEXTURE_BLUR_FRACTION * factor
        along, across, norm = _components(cv2.GaussianBlur(bgr, (0, 0), blur), _surface(coefs, (rows, cols)))
        sigma = _sigmas(along, across, mask).astype(np.float32)
        print_like = np.ones((rows, cols), bool)
    if seen is not None:
        seen["textured"] = textured
    d = _distance(along, across, norm, sigma, shadows=~print_like).astype(np.float32)
    piece = d > PIECE_SIGMAS
    if piece.sum() < 16:
        raise NoPieceFound("nothing differs from the background in colour: no piece in view")
    f = d / (2.0 * PIECE_SIGMAS)
    size = _piece_size_px(piece)
    filled = solid(piece, cut_edges(image, piece, size), size)
    light = float(np.median(cv2.cvtColor(_surface(coefs, small.shape[:2]), cv2.COLOR_BGR2GRAY))) >= LIGHT_BACKGROUND
    added = enclosed_print(image, piece, filled, size, along / norm) if light else np.zeros_like(filled)
    filled |= added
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
    if added.any():
        # Enclosed print has the background's colour: its edge is the region's own, blurred
        # as the image is, so that f crosses 0.5 on the rim (the luma snap then finds it).
        near = cv2.dilate(added.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
        f = np.where(near & band, np.maximum(f, cv2.GaussianBlur(filled.astype(np.float32), (0, 0), 0.7)), f)
    if seen is not None:
        seen["light"] = light
        seen["colour_piece"] = piece
    lightness = _lab(image)[:, :, 0]
    bg_l = float(np.median(lightness[~filled])) if (~filled).any() else 50.0
    polarity = "light" if float(np.median(lightness[filled])) > bg_l else "dark"
    return f, polarity


def normalise_any(image, seen: dict | None = None) -> tuple[np.ndarray, str]:
    """(f, polarity) for `shape.extract_shapes`: the colour model for a colour image, the
    gray one (`shape.normalise`) for a gray or flat-looking one."""
    gray = to_gray_float(image)  # validates the input whatever its kind
    if image.ndim == 3 and image.shape[2] >= 3 and float(gray.max() - gray.min()) >= 0.02:
        return colour_normalise(image, seen)
    return normalise(image)
