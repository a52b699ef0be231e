"""CORNER (Section 3.3): the four corners of a piece's boundary and its four sides,
each classified flat / tab / blank.

Input is a `PieceShape` (screen-counter-clockwise (u, v) pixel curve). The geometry here
runs in the right-handed frame (u, -v) so turning angles and normals have their usual
signs; every result is handed back in (u, v) pixels.

Why corners are not simply the sharpest turns: a blank's mouth turns as sharply as a
corner, and a tab's bulb turns a lot in total. So (1) candidates are the local maxima of
the left (convex) turning angle over a chord of about 6 % of the piece size, (2) each
candidate is refined to the intersection of straight lines fitted to its two arms,
which also measures how straight the arms are and the angle between them, and (3) every
ordered quadruple of candidates is scored by how well its corners' arms run along the
quadrilateral's own edges (a side leaves one corner and reaches the next along the chord
between them, a tab or blank in between turning back to it), how straight those arms are
and how large the quadrilateral is. Nothing asks for a rectangle: corner angles of 55-125
degrees, sides differing by 2:1 and skewed pieces score as well as square ones. A tab's
shoulders turn the wrong way (concave) and never become candidates; a blank's mouth or a
tab's bulb has a curved arm that runs across the chord, and lies inside (the mouth) the
quadrilateral of the true corners. A corner is where its arms' lines meet, kept on the
outline (`ON_OUTLINE`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from jigsawbot.errors import AmbiguousImage, VisionError
from jigsawbot.geometry import SideKind
from jigsawbot.vision.shape import PieceShape

ON_OUTLINE = 0.015
ON_OUTLINE_MIN_PX = 3.0
"""A corner where its arms' lines meet, unless that is farther than this fraction of the
piece size (and at least ON_OUTLINE_MIN_PX, about what blur rounds off a sharp corner)
from the outline: then the outline's nearest point."""

KIND_THRESHOLD = 0.08
"""A side whose largest bulge off its corner-to-corner chord exceeds this fraction of the
chord length is a tab (outwards) or a blank (inwards). Generated tabs reach about
0.2-0.25 of the side, real pieces 0.2-0.3, flat sides stay below 0.02."""


MAX_SIDE_BULGE = 0.6
"""The largest offset of a side's outline off its corner-to-corner chord, as a fraction
of the piece's size (the square root of its area), that one piece's side may have: a
tab's height or a blank's depth. Measured: at most 0.27 on the 100 dev photos; at most
0.46 on generated pieces (truth outlines through CORNER, 5x5 seeds 1-6, every tuning cut
style, `irregular+varied-tabs+wavy` the highest, and the big-tab variant 0.44). Two
touching pieces taken as one make CORNER put its corners on one of them and leave the
other inside one "side", which then bulges 0.6-1.1 of the size; a
junction that bulges less is not caught here."""

MAX_ASPECT = 2.4
"""The largest ratio of the quadrilateral's longer pair of opposite sides to its shorter
pair (their means) for one piece. Measured: at most 1.6 on the dev photos, 1.95 on the
generated pieces above; two pieces side by side taken as one make 2.5-2.9."""


@dataclass(frozen=True)
class SideFeature:
    """One side of a piece in an image, from corner `start_px` to corner `end_px`,
    counter-clockwise around the piece (on the screen and, for the arm camera, the table).

    index: 0..3 in counter-clockwise order, side k running from corner k to corner k+1.
    kind: flat / tab / blank. confidence: 0..1, how far the bulge is from the threshold.
    points_px: (n, 2) the boundary samples from start to end corner (both included).
    length_px: chord length corner to corner; arc_length_px: length along the curve.
    centre_px: length-weighted centre of the side's curve (the paper's P in eq. 4-5).
    bulge: signed largest offset off the chord / chord length (+ outwards).
    """

    index: int
    kind: SideKind
    confidence: float
    points_px: np.ndarray
    start_px: np.ndarray
    end_px: np.ndarray
    length_px: float
    arc_length_px: float
    centre_px: np.ndarray
    bulge: float


@dataclass(frozen=True)
class PieceFeatures:
    """CORNER output for one piece.

    shape: the SHAPE result it came from.
    corners_px: (4, 2) corner points, counter-clockwise, sub-pixel (u, v).
    corner_indices: the contour sample nearest each corner.
    sides: the four `SideFeature`s; side k runs from corner k to corner k+1.
    score: the winning quadruple's cost (lower is a cleaner rectangle).
    """

    shape: PieceShape
    corners_px: np.ndarray
    corner_indices: tuple[int, int, int, int]
    sides: tuple[SideFeature, ...]
    score: float

    @property
    def centroid_px(self) -> np.ndarray:
        return np.asarray(self.shape.centroid_px)


def _flip(points: np.ndarray) -> np.ndarray:
    """(u, v) pixels <-> the right-handed (u, -v) frame (its own inverse)."""
    return points * np.array([1.0, -1.0])


def _wrap_take(curve: np.ndarray, start: int, stop: int) -> np.ndarray:
    return curve[np.arange(start, stop) % len(curve)]


def _fit_line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Total-least-squares line through points: (centre, unit direction, RMS distance).
    A 2x2 SVD is what cv2.fitLine(DIST_L2) computes, without the float32 round trip."""
    c = points.mean(axis=0)
    _, s, vt = np.linalg.svd(points - c, full_matrices=False)
    rms = float(s[-1] / np.sqrt(len(points))) if len(s) > 1 else 0.0
    return c, vt[0], rms


def _intersect(c1, d1, c2, d2) -> np.ndarray | None:
    m = np.array([d1, -d2]).T
    if abs(np.linalg.det(m)) < 1e-6:
        return None
    s = np.linalg.solve(m, c2 - c1)
    return c1 + s[0] * d1


@dataclass(frozen=True)
class _Candidate:
    index: int
    point: np.ndarray  # right-handed frame
    turn_deg: float
    arm_angle_deg: float  # angle between the arms' lines (90 for a square corner)
    straightness: float  # arms' RMS line residual / piece size
    arm_in: np.ndarray  # unit direction of the arm arriving at the corner, along travel
    arm_out: np.ndarray  # unit direction of the arm leaving it


def _turning_angles(curve: np.ndarray, k: int) -> np.ndarray:
    """Signed turn (radians, + = left/convex for a counter-clockwise curve) at every
    sample, between the chords to the samples k behind and k ahead."""
    a = curve - np.roll(curve, k, axis=0)
    b = np.roll(curve, -k, axis=0) - curve
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = (a * b).sum(axis=1)
    return np.arctan2(cross, dot)


def _candidates(curve: np.ndarray, size: float, spacing: float, max_candidates: int = 14) -> list[_Candidate]:
    n = len(curve)
    k = max(3, int(round(0.06 * size / spacing)))
    turn = _turning_angles(curve, k)
    window = max(3, k)
    # Local maxima of the turn (non-maximum suppression over +-k samples), circularly.
    peaks = []
    for i in np.argsort(-turn):
        if turn[i] < np.deg2rad(35.0) or len(peaks) >= max_candidates:
            break
        if all(min(abs(i - j), n - abs(i - j)) > window for j in peaks):
            peaks.append(int(i))
    arm = max(4, int(round(0.15 * size / spacing)))
    gap = max(2, int(round(0.04 * size / spacing)))
    out = []
    for i in peaks:
        before = _wrap_take(curve, i - gap - arm, i - gap)
        after = _wrap_take(curve, i + gap + 1, i + gap + 1 + arm)
        c1, d1, r1 = _fit_line(before)
        c2, d2, r2 = _fit_line(after)
        # Orient directions along the travel.
        if np.dot(d1, before[-1] - before[0]) < 0:
            d1 = -d1
        if np.dot(d2, after[-1] - after[0]) < 0:
            d2 = -d2
        point = _intersect(c1, d1, c2, d2)
        near = _wrap_take(curve, i - gap - arm, i + gap + arm + 1)
        # Corners lie on the outline: where the arms' lines meet off it (curved arms,
        # a corner much sharper or blunter than the arms say), take the outline's point
        # nearest to where they meet.
        if point is None or np.linalg.norm(point - curve[i]) > 0.1 * size:
            point = curve[i]
        elif np.min(np.linalg.norm(near - point, axis=1)) > max(ON_OUTLINE * size, ON_OUTLINE_MIN_PX):
            point = near[int(np.argmin(np.linalg.norm(near - point, axis=1)))]
        angle = np.degrees(np.arccos(np.clip(np.dot(d1, d2), -1.0, 1.0)))
        out.append(_Candidate(i, point, float(np.degrees(turn[i])), float(angle), float((r1 + r2) / size), d1, d2))
    return out


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))))


def _quad_cost(cands: tuple[_Candidate, ...], n: int, size: float, max_area: float) -> float:
    pts = np.array([c.point for c in cands])
    cost = 0.0
    edges = np.roll(pts, -1, axis=0) - pts
    lengths = np.linalg.norm(edges, axis=1)
    if lengths.min() < 0.35 * size:
        return np.inf
    for i in range(4):
        ang = _angle_deg(-edges[i - 1], edges[i])  # the quadrilateral's interior angle
        # Cut corners run from 55 to 125 degrees; a mild pull towards 90 settles ties.
        cost += (max(0.0, abs(ang - 90.0) - 35.0) / 5.0) ** 2 + ((ang - 90.0) / 40.0) ** 2
        # A side leaves one corner and reaches the next along the chord between them,
        # whatever the corner angles (a tab or blank in between turns back to it): the
        # corners' arms lie along the quadrilateral's edges. A corner on a tab's bulb or
        # a blank's mouth has an arm across the chord.
        cost += (_angle_deg(cands[i].arm_out, edges[i]) / 10.0) ** 2 + (_angle_deg(cands[i].arm_in, edges[i - 1]) / 10.0) ** 2
        cost += ((cands[i].turn_deg - (180.0 - ang)) / 30.0) ** 2
        # Straight arms are what tells a corner from a tab's bulb or a blank's mouth
        # (true corners measure ~0.001 of the piece size, bulbs and mouths ~0.01).
        cost += (cands[i].straightness / 0.003) ** 2
    # Opposite sides of a cut piece differ, but rarely by half the piece size.
    cost += ((lengths[0] - lengths[2]) / (0.5 * size)) ** 2 + ((lengths[1] - lengths[3]) / (0.5 * size)) ** 2
    # Contour samples between corners: four comparable sides, none tiny.
    idx = np.array([c.index for c in cands])
    arcs = (np.roll(idx, -1) - idx) % n
    if arcs.min() < 0.1 * n:
        return np.inf
    area = 0.5 * abs(np.dot(pts[:, 0], np.roll(pts[:, 1], -1)) - np.dot(pts[:, 1], np.roll(pts[:, 0], -1)))
    # Blank mouths lie inside the true corners' rectangle; a mild preference for the
    # larger quadrilateral (tab bulbs span an even larger one, so it must stay mild).
    cost += 10.0 * (1.0 - area / max_area)
    return float(cost)


def _classify(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> tuple[SideKind, float, float]:
    """Kind, confidence and signed bulge of a side given in the right-handed frame."""
    chord = end - start
    length = float(np.linalg.norm(chord))
    d = chord / length
    outward = np.array([d[1], -d[0]])  # right of travel = outside a ccw piece
    offsets = (points - start) @ outward / length
    out_b, in_b = float(offsets.max()), float(-offsets.min())
    if max(out_b, in_b) <= KIND_THRESHOLD:
        bulge = out_b if out_b >= in_b else -in_b
        return SideKind.FLAT, float(np.clip((KIND_THRESHOLD - max(out_b, in_b)) / KIND_THRESHOLD, 0, 1)), bulge
    if out_b >= in_b:
        return SideKind.TAB, float(np.clip((out_b - KIND_THRESHOLD) / KIND_THRESHOLD, 0, 1)), out_b
    return SideKind.BLANK, float(np.clip((in_b - KIND_THRESHOLD) / KIND_THRESHOLD, 0, 1)), -in_b


def side_centre(points: np.ndarray) -> np.ndarray:
    """The arc-length centre of a side's polyline (the paper's P of eq. 4-5), in its units."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    mids = 0.5 * (points[:-1] + points[1:])
    return (mids * seg[:, None]).sum(axis=0) / max(seg.sum(), 1e-12)


def find_corners(shape: PieceShape) -> PieceFeatures:
    """CORNER: four corners and four classified sides of `shape`.

    Corners are returned counter-clockwise starting from the corner with the smallest
    u + v (nearest the image's top-left), so a piece's side numbering is stable for a
    given image. Raises `VisionError` if no four corners form a plausible rectangle.
    """
    curve = _flip(shape.contour_px)  # right-handed, counter-clockwise
    n = len(curve)
    size = float(np.sqrt(shape.area_px))
    cands = _candidates(curve, size, shape.spacing_px)
    if len(cands) < 4:
        raise VisionError(f"CORNER found only {len(cands)} corner candidates; is this a four-sided puzzle piece?")
    cands.sort(key=lambda c: c.index)

    def area(quad):
        p = np.array([c.point for c in quad])
        return 0.5 * abs(np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(p[:, 1], np.roll(p[:, 0], -1)))

    quads = list(itertools.combinations(cands, 4))  # combinations keep the cyclic order
    max_area = max(area(q) for q in quads)
    costs = [_quad_cost(q, n, size, max_area) for q in quads]
    best = int(np.argmin(costs))
    if not np.isfinite(costs[best]):
        raise VisionError("CORNER found no four corners forming a plausible rectangle; is this a four-sided puzzle piece?")
    quad = list(quads[best])
    # Start at the corner nearest the image's top-left (smallest u + v).
    start = int(np.argmin([_flip(c.point[None])[0].sum() for c in quad]))
    quad = quad[start:] + quad[:start]

    sides = []
    corners_rh = np.array([c.point for c in quad])
    for k in range(4):
        i0, i1 = quad[k].index, quad[(k + 1) % 4].index
        inner = _wrap_take(curve, i0 + 1, i0 + ((i1 - i0) % n))
        # The side runs exactly from corner to corner; the line-fit corners replace the
        # blur-rounded samples next to them.
        trim = max(1, int(round(0.02 * size / shape.spacing_px)))
        inner = inner[trim:-trim] if len(inner) > 2 * trim + 2 else inner
        pts = np.vstack([corners_rh[k], inner, corners_rh[(k + 1) % 4]])
        kind, conf, bulge = _classify(pts, corners_rh[k], corners_rh[(k + 1) % 4])
        pts_px = _flip(pts)
        seg = np.hypot(*np.diff(pts_px, axis=0).T)
        sides.append(
            SideFeature(
                index=k,
                kind=kind,
                confidence=conf,
                points_px=pts_px,
                start_px=pts_px[0],
                end_px=pts_px[-1],
                length_px=float(np.linalg.norm(pts_px[-1] - pts_px[0])),
                arc_length_px=float(seg.sum()),
                centre_px=side_centre(pts_px),
                bulge=bulge,
            )
        )
    if (why := not_one_piece(sides, size)) is not None:
        raise AmbiguousImage(why)
    return PieceFeatures(
        shape=shape,
        corners_px=_flip(corners_rh),
        corner_indices=tuple(c.index for c in quad),
        sides=tuple(sides),
        score=float(costs[best]),
    )


def not_one_piece(sides, size: float) -> str | None:
    """Why four sides found by CORNER cannot be one piece's (None if they can): a side
    that bulges farther off its chord than any tab or blank (`MAX_SIDE_BULGE`), or a
    quadrilateral far longer than wide (`MAX_ASPECT`). Both are what two or more touching
    pieces, segmented as one region, look like."""
    bulges = [abs(s.bulge) * s.length_px / size for s in sides]
    k = int(np.argmax(bulges))
    advice = (
        "two or more pieces touching, taken as one, or a piece partly lost against the background? "
        "Rejected, not split: move the pieces apart (onto a plainer background) and take the picture again"
    )
    if bulges[k] > MAX_SIDE_BULGE:
        return (
            f"not one piece: side {k} bulges {bulges[k]:.2f} of the piece's size off its chord, "
            f"more than any tab or blank ({MAX_SIDE_BULGE}); {advice}"
        )
    pairs = sorted([(sides[0].length_px + sides[2].length_px) / 2, (sides[1].length_px + sides[3].length_px) / 2])
    aspect = pairs[1] / max(pairs[0], 1e-9)
    if aspect > MAX_ASPECT:
        return f"not one piece: its four corners span a {aspect:.1f}:1 quadrilateral, longer than any piece ({MAX_ASPECT}:1); {advice}"
    return None
