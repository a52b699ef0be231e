"""Jigsaw puzzles with classic tabs and blanks, on a regular or an irregular grid.

The cut lines follow the edge convention of Draradech's widely used `jigsaw.js`
generator (style `regular`): every interior edge between two pieces is three cubic Béziers whose control
points are set by a tab size `t` (default 20 %, t = 0.1 of the edge length) and a jitter
`j` (default 4 %), with a random tab/blank direction per edge and smooth continuation of
the jitter from one edge to the next along a cut line. Outer sides are flat. The other
styles (an irregular grid, varied tabs, wavy sides) are in `jigsawbot.geometry.cuts`; all
keep four sides per piece on the topological grid.

Coordinates: the puzzle frame has x to the right and y up (z up, right-handed), origin
at the bottom-left corner of the board, in metres. A piece's own frame has its origin at
the piece's centre of gravity and axes parallel to the puzzle frame in the solved
puzzle; `Piece.solved_pose` maps piece frame to puzzle frame.

Sides are numbered counter-clockwise from the bottom: 0 bottom (-y), 1 right (+x),
2 top (+y), 3 left (-x).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np
import shapely
from shapely.geometry import Polygon

from jigsawbot.errors import ConfigError, GeometryError
from jigsawbot.frames import Pose2
from jigsawbot.geometry import cuts
from jigsawbot.geometry.cuts import bezier as _bezier
from jigsawbot.geometry.cuts import parse_style
from jigsawbot.paper import FIT_TOLERANCE_M
from jigsawbot.units import mm

# Side index -> (row offset, col offset) of the neighbour it faces, and the neighbour's
# side that faces back.
_NEIGHBOUR_OFFSET = {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}
_OPPOSITE_SIDE = {0: 2, 1: 3, 2: 0, 3: 1}


class SideKind(str, Enum):
    FLAT = "flat"
    TAB = "tab"
    BLANK = "blank"

    def mates_with(self, other: "SideKind") -> bool:
        return {self, other} == {SideKind.TAB, SideKind.BLANK}


TRACED = "traced"
"""The style of a puzzle made from real pieces' traced outlines (`jigsawbot.geometry.traced`),
never generated."""


@dataclass(frozen=True)
class PuzzleConfig:
    """A puzzle to generate. Defaults are the paper profile (Section 2.2)."""

    rows: int = 1
    cols: int = 2
    seed: int = 0
    piece_size_m: float = mm(40.0)
    """Grid cell side. 40 mm gives a piece of about 2.5 sq in (the paper: 2-3 sq in)."""
    thickness_m: float = mm(4.0)
    """Wooden piece thickness (the paper: a few mm)."""
    clearance_m: float = FIT_TOLERANCE_M
    """Gap between neighbouring outlines: the paper's 0.03 in average fit tolerance."""
    tab_size: float = 0.20
    """jigsaw.js tab size (fraction of the edge length; t = tab_size / 2)."""
    jitter: float = 0.04
    """jigsaw.js jitter (fraction of the edge length)."""
    samples_per_curve: int = 6
    """Points per cubic Bézier of a cut. Few points keep the convex partition (and so the
    physics) cheap; 6 per curve keeps the polyline within about 0.1 mm of the curve."""
    style: str = "regular"
    """Cut style: `regular` (jigsaw.js on a square grid), or any of `irregular`,
    `varied-tabs`, `wavy` joined by `+` (`jigsawbot.geometry.cuts`)."""
    node_jitter: float = 0.2
    """irregular: largest move of a grid node along each axis, fraction of piece_size_m."""
    size_spread: float = 0.25
    """irregular: column widths and row heights vary by up to this fraction."""
    tab_offset: float = 0.3
    """varied-tabs: largest tab centre offset from the side's middle, fraction of the side."""
    wave: float = 0.04
    """wavy: largest bow and S-wave amplitude of a side, fraction of piece_size_m."""

    def __post_init__(self):
        if self.rows < 1 or self.cols < 1:
            raise ConfigError(f"rows and cols must be >= 1, got rows={self.rows}, cols={self.cols}")
        if self.rows * self.cols < 2:
            raise ConfigError(f"a puzzle needs at least two pieces, got {self.rows}x{self.cols}")
        if not self.piece_size_m > 0:
            raise ConfigError(f"piece_size_m must be positive, got {self.piece_size_m}")
        if not self.thickness_m > 0:
            raise ConfigError(f"thickness_m must be positive, got {self.thickness_m}")
        if self.clearance_m < 0:
            raise ConfigError(f"clearance_m must be >= 0, got {self.clearance_m}")
        if self.clearance_m >= 0.1 * self.piece_size_m:
            raise ConfigError(
                f"clearance_m={self.clearance_m} is too large for piece_size_m={self.piece_size_m}: "
                "neighbouring pieces could not interlock (keep it below 10 % of the piece size)"
            )
        if not 0.05 <= self.tab_size <= 0.30:
            raise ConfigError(f"tab_size must be within 0.05..0.30 (jigsaw.js range), got {self.tab_size}")
        if not 0.0 <= self.jitter <= 0.13:
            raise ConfigError(f"jitter must be within 0..0.13 (jigsaw.js range), got {self.jitter}")
        if self.samples_per_curve < 2:
            raise ConfigError(f"samples_per_curve must be >= 2, got {self.samples_per_curve}")
        if self.style != TRACED:
            parse_style(self.style)
        for name, hi in (("node_jitter", 0.3), ("size_spread", 0.4), ("tab_offset", 0.35), ("wave", 0.08)):
            if not 0.0 <= getattr(self, name) <= hi:
                raise ConfigError(f"{name} must be within 0..{hi}, got {getattr(self, name)}")

    @property
    def style_parts(self) -> frozenset[str]:
        return frozenset({TRACED}) if self.style == TRACED else parse_style(self.style)


@dataclass(frozen=True)
class Side:
    """One side of a piece, from corner `start` to corner `end` counter-clockwise."""

    index: int
    kind: SideKind
    points: np.ndarray  # (n, 2), piece frame, m; from start corner to end corner
    neighbour: tuple[int, int] | None  # (piece id, side index) it mates with

    @property
    def start(self) -> np.ndarray:
        return self.points[0]

    @property
    def end(self) -> np.ndarray:
        return self.points[-1]

    @property
    def centroid(self) -> np.ndarray:
        """Length-weighted centre of the side's polyline (the paper's side centre P)."""
        seg = np.diff(self.points, axis=0)
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        mids = 0.5 * (self.points[:-1] + self.points[1:])
        return (mids * lengths[:, None]).sum(axis=0) / lengths.sum()


@dataclass(frozen=True)
class Piece:
    """A puzzle piece in its own frame (origin at its centre of gravity)."""

    id: int
    row: int
    col: int
    outline: Polygon  # piece frame, m, counter-clockwise
    corners: np.ndarray  # (4, 2) piece frame: bottom-left, bottom-right, top-right, top-left
    sides: tuple[Side, ...]
    solved_pose: Pose2  # piece frame -> puzzle frame
    thickness_m: float

    @property
    def area_m2(self) -> float:
        return float(self.outline.area)

    def outline_points(self) -> np.ndarray:
        """Outline vertices (n, 2), counter-clockwise, without the closing repeat."""
        return np.asarray(self.outline.exterior.coords)[:-1]

    def outline_in(self, piece2world: Pose2) -> Polygon:
        """The outline placed by `piece2world`."""
        return Polygon(piece2world.apply(self.outline_points()))

    def edge_distance_m(self) -> float:
        """Shortest distance from the centre of gravity to the outline (the paper's l in eq. 1)."""
        return float(self.outline.exterior.distance(shapely.Point(0.0, 0.0)))


@dataclass(frozen=True)
class Puzzle:
    config: PuzzleConfig
    pieces: tuple[Piece, ...] = field(repr=False)
    source: dict | None = field(default=None, repr=False, compare=False)
    """For a traced puzzle: each `solve` piece id -> the piece's id here."""

    def piece(self, row: int, col: int) -> Piece:
        return self.pieces[row * self.config.cols + col]

    @property
    def width_m(self) -> float:
        return self.config.cols * self.config.piece_size_m

    @property
    def height_m(self) -> float:
        return self.config.rows * self.config.piece_size_m

    def neighbours(self) -> list[tuple[int, int, int, int]]:
        """Every mating side pair once: (piece a, side a, piece b, side b)."""
        out = []
        for p in self.pieces:
            for s in p.sides:
                if s.neighbour is not None and (p.id, s.index) < s.neighbour:
                    out.append((p.id, s.index, *s.neighbour))
        return out

    def shared_side(self, piece: int, neighbour: int) -> Side:
        """The side of `piece` that mates with piece `neighbour`."""
        for side in self.pieces[piece].sides:
            if side.neighbour is not None and side.neighbour[0] == neighbour:
                return side
        raise GeometryError(f"pieces {piece} and {neighbour} are not neighbours")

    def relative_pose(self, moving: int, stationary: int) -> Pose2:
        """Pose of piece `moving` in the frame of piece `stationary` when solved."""
        return self.pieces[stationary].solved_pose.inverse().compose(self.pieces[moving].solved_pose)


# --- jigsaw.js cut curves -----------------------------------------------------------------


class _CutLine:
    """The jitter state of one jigsaw.js cut line (its `first()`/`next()` functions)."""

    def __init__(self, rng: np.random.Generator, jitter: float):
        self.rng = rng
        self.j = jitter
        self.flip = False
        self.e = self._uniform()

    def _uniform(self) -> float:
        return float(self.rng.uniform(-self.j, self.j))

    def next(self) -> tuple[bool, float, float, float, float, float]:
        flip_old = self.flip
        self.flip = bool(self.rng.random() < 0.5)
        # Continue the previous edge's end jitter so the cut line stays smooth.
        a = -self.e if self.flip == flip_old else self.e
        b, c, d, self.e = self._uniform(), self._uniform(), self._uniform(), self._uniform()
        return self.flip, a, b, c, d, self.e


def _edge_curve(
    start: np.ndarray, end: np.ndarray, normal: np.ndarray, params, t: float, n: int
) -> np.ndarray:
    """One interior edge: 3 cubic Béziers from `start` to `end`, displaced along `normal`
    (unit, times the edge length) with jigsaw.js's control points."""
    flip, a, b, c, d, e = params
    length = float(np.linalg.norm(end - start))
    along = (end - start) / length
    sign = -1.0 if flip else 1.0

    def pt(lv: float, wv: float) -> np.ndarray:
        return start + along * (lv * length) + normal * (wv * length * sign)

    p = [
        pt(0.0, 0.0),
        pt(0.2, a),
        pt(0.5 + b + d, -t + c),
        pt(0.5 - t + b, t + c),
        pt(0.5 - 2 * t + b - d, 3 * t + c),
        pt(0.5 + 2 * t + b - d, 3 * t + c),
        pt(0.5 + t + b, t + c),
        pt(0.5 + b + d, -t + c),
        pt(0.8, e),
        pt(1.0, 0.0),
    ]
    return np.vstack(
        [
            _bezier(p[0], p[1], p[2], p[3], n, True),
            _bezier(p[3], p[4], p[5], p[6], n, False),
            _bezier(p[6], p[7], p[8], p[9], n, False),
        ]
    )


def generate_puzzle(config: PuzzleConfig) -> Puzzle:
    """Generate the puzzle `config` describes; the same config gives the same puzzle."""
    if config.style == TRACED:
        raise ConfigError("a traced puzzle is made from `jigsawbot solve` output (jigsawbot.geometry.traced), not generated")
    if config.style != "regular":
        return _generate_styled(config)
    rng = np.random.default_rng(config.seed)
    rows, cols, s = config.rows, config.cols, config.piece_size_m
    t = config.tab_size / 2.0
    n = config.samples_per_curve

    def corner(r: int, c: int) -> np.ndarray:
        return np.array([c * s, r * s], dtype=float)

    # Horizontal cuts (between row r-1 and r), left to right: h_edges[r][c].
    h_edges: dict[tuple[int, int], np.ndarray] = {}
    for r in range(1, rows):
        line = _CutLine(rng, config.jitter)
        for c in range(cols):
            h_edges[(r, c)] = _edge_curve(corner(r, c), corner(r, c + 1), np.array([0.0, 1.0]), line.next(), t, n)
    # Vertical cuts (between col c-1 and c), bottom to top: v_edges[r][c].
    v_edges: dict[tuple[int, int], np.ndarray] = {}
    for c in range(1, cols):
        line = _CutLine(rng, config.jitter)
        for r in range(rows):
            v_edges[(r, c)] = _edge_curve(corner(r, c), corner(r + 1, c), np.array([1.0, 0.0]), line.next(), t, n)

    def side_curve(r: int, c: int, side: int) -> np.ndarray:
        """The raw (clearance-free) cut of a cell side, counter-clockwise around the cell."""
        if side == 0:
            curve = h_edges.get((r, c))
            return curve if curve is not None else np.array([corner(r, c), corner(r, c + 1)])
        if side == 1:
            curve = v_edges.get((r, c + 1))
            return curve if curve is not None else np.array([corner(r, c + 1), corner(r + 1, c + 1)])
        if side == 2:
            curve = h_edges.get((r + 1, c))
            return curve[::-1] if curve is not None else np.array([corner(r + 1, c + 1), corner(r + 1, c)])
        curve = v_edges.get((r, c))
        return curve[::-1] if curve is not None else np.array([corner(r + 1, c), corner(r, c)])

    pieces = []
    for r in range(rows):
        for c in range(cols):
            pieces.append(_build_piece(config, r, c, [side_curve(r, c, k) for k in range(4)], corner))
    return Puzzle(config=config, pieces=tuple(pieces))


def _generate_styled(config: PuzzleConfig) -> Puzzle:
    """A puzzle of an irregular / varied-tabs / wavy cut (`jigsawbot.geometry.cuts`)."""
    parts = config.style_parts
    rng = np.random.default_rng([config.seed, 1])
    rows, cols, s, n = config.rows, config.cols, config.piece_size_m, config.samples_per_curve
    nodes = cuts.grid_nodes(rows, cols, s, "irregular" in parts, config.node_jitter, config.size_spread, rng)
    varied, wavy = "varied-tabs" in parts, "wavy" in parts
    # Cuts keyed like the regular generator's: ("h", r, c) runs left to right from node
    # (r, c), ("v", r, c) bottom to top from node (r, c).
    tabs: dict[tuple, cuts.TabParams] = {}
    for r in range(1, rows):
        line = _CutLine(rng, config.jitter)
        for c in range(cols):
            tabs[("h", r, c)] = cuts.draw_tab(rng, float(np.linalg.norm(nodes[r, c + 1] - nodes[r, c])), s, line, config, varied, wavy)
    for c in range(1, cols):
        line = _CutLine(rng, config.jitter)
        for r in range(rows):
            tabs[("v", r, c)] = cuts.draw_tab(rng, float(np.linalg.norm(nodes[r + 1, c] - nodes[r, c])), s, line, config, varied, wavy)
    border = {}
    for r in (0, rows):
        for c in range(cols):
            border[("h", r, c)] = cuts.border_wave(rng, s, config, wavy)
    for c in (0, cols):
        for r in range(rows):
            border[("v", r, c)] = cuts.border_wave(rng, s, config, wavy)

    def ends(key):
        kind, r, c = key
        return nodes[r, c], (nodes[r, c + 1] if kind == "h" else nodes[r + 1, c])

    def cut_length(key):
        a, b = ends(key)
        return float(np.linalg.norm(b - a))

    def cut(key):
        a, b = ends(key)
        if key in tabs:
            return cuts._cut_points(a, b, tabs[key], n)
        return cuts._border_points(a, b, border[key], n), None

    def cell_keys(r, c):
        return [("h", r, c), ("v", r, c + 1), ("h", r + 1, c), ("v", r, c)]

    def ring_of(r, c, curves):
        k = cell_keys(r, c)
        sides = [curves[k[0]][0], curves[k[1]][0], curves[k[2]][0][::-1], curves[k[3]][0][::-1]]
        return sides, np.vstack([side[:-1] for side in sides])

    curves = {key: cut(key) for key in list(tabs) + list(border)}
    for attempt in range(12):
        bad = [(r, c) for r in range(rows) for c in range(cols) if not cuts.piece_is_sound(ring_of(r, c, curves)[1], s)]
        if not bad:
            break
        calm = 0.6 ** (attempt + 1)
        for r, c in bad:
            for key in cell_keys(r, c):
                if key in tabs:
                    # A fresh draw, tab direction included: side kinds are read off the
                    # final cut below.
                    tabs[key] = cuts.draw_tab(rng, cut_length(key), s, _CutLine(rng, config.jitter * calm), config, varied, wavy, calm)
                    curves[key] = cut(key)
    else:
        raise GeometryError(f"no sound {config.style} cut found for seed {config.seed}; lower tab_offset, wave or node_jitter")

    pieces = []
    for r in range(rows):
        for c in range(cols):
            sides, ring = ring_of(r, c, curves)
            kinds = []
            for k, key in enumerate(cell_keys(r, c)):
                head = curves[key][1]
                kinds.append(SideKind.FLAT if head is None else (SideKind.TAB if cuts.tab_belongs_to(ring, head) else SideKind.BLANK))
            pieces.append(_build_piece(config, r, c, sides, lambda rr, cc: nodes[rr, cc], kinds))
    return Puzzle(config=config, pieces=tuple(pieces))


def _build_piece(config: PuzzleConfig, r: int, c: int, raw_sides: list[np.ndarray], corner, kinds=None) -> Piece:
    rows, cols, s = config.rows, config.cols, config.piece_size_m
    ring = np.vstack([side[:-1] for side in raw_sides])
    raw = Polygon(ring)
    if not raw.is_valid:
        raise GeometryError(
            f"piece ({r}, {c}) has a self-intersecting outline; lower jitter ({config.jitter}) or tab_size ({config.tab_size})"
        )
    # Half the clearance off every side: neighbours end up `clearance_m` apart. Mitred
    # joins keep the four corners sharp, so CORNER still finds them.
    shrunk = raw.buffer(-config.clearance_m / 2.0, join_style="mitre", mitre_limit=4.0) if config.clearance_m > 0 else raw
    if shrunk.geom_type != "Polygon" or shrunk.is_empty:
        raise GeometryError(f"piece ({r}, {c}) falls apart when shrunk by the clearance {config.clearance_m}")
    shrunk = shapely.orient_polygons(shrunk)  # counter-clockwise exterior
    pts = np.asarray(shrunk.exterior.coords)[:-1]

    grid_corners = [corner(r, c), corner(r, c + 1), corner(r + 1, c + 1), corner(r + 1, c)]
    corner_idx = [int(np.argmin(np.linalg.norm(pts - g, axis=1))) for g in grid_corners]
    # Start the ring at the bottom-left corner so sides come out 0..3 in order.
    pts = np.roll(pts, -corner_idx[0], axis=0)
    corner_idx = [(i - corner_idx[0]) % len(pts) for i in corner_idx]
    if corner_idx != sorted(corner_idx):
        raise GeometryError(f"piece ({r}, {c}): corners are not in counter-clockwise order")

    centroid = np.array(shrunk.centroid.coords[0])
    local = pts - centroid
    outline = Polygon(local)
    sides = []
    for k in range(4):
        i0 = corner_idx[k]
        i1 = corner_idx[k + 1] if k < 3 else len(pts)
        side_pts = local[i0 : i1 + 1] if k < 3 else np.vstack([local[i0:], local[:1]])
        dr, dc = _NEIGHBOUR_OFFSET[k]
        nr, nc = r + dr, c + dc
        neighbour = (nr * cols + nc, _OPPOSITE_SIDE[k]) if 0 <= nr < rows and 0 <= nc < cols else None
        if kinds is not None:
            kind = kinds[k]
        else:
            kind = _classify_side(side_pts, s, config.tab_size) if neighbour is not None else SideKind.FLAT
        sides.append(Side(index=k, kind=kind, points=side_pts, neighbour=neighbour))
    return Piece(
        id=r * cols + c,
        row=r,
        col=c,
        outline=outline,
        corners=local[corner_idx],
        sides=tuple(sides),
        solved_pose=Pose2(float(centroid[0]), float(centroid[1]), 0.0),
        thickness_m=config.thickness_m,
    )


def _classify_side(points: np.ndarray, edge_length: float, tab_size: float) -> SideKind:
    """Tab if the side bulges out of the piece, blank if it bulges in (counter-clockwise
    side, so outward is to the right of the start->end direction)."""
    d = points[-1] - points[0]
    d = d / np.linalg.norm(d)
    outward = np.array([d[1], -d[0]])
    offsets = (points - points[0]) @ outward
    threshold = 0.5 * tab_size * edge_length  # the tab tip sits at 1.5 * tab_size
    if offsets.max() > threshold:
        return SideKind.TAB
    if offsets.min() < -threshold:
        return SideKind.BLANK
    return SideKind.FLAT
