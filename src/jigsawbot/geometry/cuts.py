"""Cut styles past the regular grid: an irregular grid, varied tabs, wavy sides, and any
combination of them (`irregular+varied-tabs+wavy`).

Every style keeps the topological grid: rows x cols pieces, four sides each, side k of
piece (r, c) mating with the facing side of its grid neighbour. What changes is where the
grid nodes lie and what each cut between two nodes looks like.

* irregular: column widths and row heights vary by up to `size_spread` of the piece size
  (some pieces come out elongated), then every grid node is moved by up to `node_jitter`
  of the piece size along each axis (nodes on the board's border only along the border,
  the board's own corners stay). Pieces come out skewed, of different sizes, with corner
  angles well off 90 degrees. Draws that give a corner angle outside 55-125 degrees or a
  side outside 0.5-1.7 piece sizes or sides differing by more than 2.2:1 are drawn again, node by node, so that a tab still
  fits on every side.
* varied-tabs: each tab's size (0.75-1.25 of the default), neck width, position along
  the side (up to `tab_offset` of the side from its middle, less on short sides so the
  tab stays on the side) and shape (round, oval, bulb) are drawn per cut.
* wavy: every side, the board's border included, is bent by a smooth bow and S-wave of
  up to `wave` of the piece size (flat edges come out bowed, as on many real puzzles).

A cut is jigsaw.js's three cubic Béziers with the tab's control points generalised: the
tab size in metres rather than a fraction of the side, a centre position, a neck factor
and a head width and height factor (all 1 give jigsaw.js's curve exactly). A draw whose
pieces would self-intersect, or whose material gets thinner than allowed, is redrawn
with a calmer tab (closer to the middle, rounder), deterministically from the seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import Point, Polygon

from jigsawbot.errors import ConfigError, GeometryError

STYLE_PARTS = ("irregular", "varied-tabs", "wavy")
"""The cut style's parts; a style is `regular` or parts joined with `+`."""

TAB_SHAPES = ("round", "oval", "bulb")

MIN_CORNER_DEG, MAX_CORNER_DEG = 55.0, 125.0
MIN_SIDE, MAX_SIDE = 0.5, 1.7  # side length bounds, piece sizes
MAX_SIDE_RATIO = 2.2  # longest to shortest side of one piece
MIN_WALL = 0.05
"""Thinnest material of a piece (a neck, a corner between two tabs) before the clearance,
as a fraction of the piece size: a piece shrunk by this much must stay in one part.
2 mm at 40 mm: the default clearance (0.76 mm) takes half its width off either side of a
neck, and what is left (1.2 mm) must still show in the arm camera's 0.5 mm pixels. At
0.03 a bulb tab's neck kept 0.44 mm: SHAPE cut the tab off (varied-tabs 3 x 3, seeds 6
and 9: a piece lost its tab and the solver left it out of the layout). Changing it from
0.03 redrew only varied-tabs 3 x 3s of seeds 6, 7 and 9 of the tuning seeds 0-9 and the
5 x 5 of seed 1 (irregular and wavy: none)."""


def parse_style(style: str) -> frozenset[str]:
    """The parts of a style name (empty for `regular`); raises ConfigError for a bad name."""
    if style == "regular":
        return frozenset()
    parts = style.split("+")
    bad = [p for p in parts if p not in STYLE_PARTS]
    if bad or len(set(parts)) != len(parts) or not parts:
        raise ConfigError(
            f"unknown cut style {style!r}: use 'regular' or parts of {', '.join(STYLE_PARTS)} joined by '+' "
            "(e.g. 'irregular+varied-tabs+wavy'), each at most once"
        )
    return frozenset(parts)


@dataclass(frozen=True)
class TabParams:
    """One cut's tab in the cut's own frame (x along the chord from its start node, y to
    its left, metres). flip puts the tab on the right instead. See `_cut_points`."""

    flip: bool
    a: float  # jigsaw.js jitters, fractions of the chord length
    c: float
    d: float
    e: float
    size_m: float  # jigsaw.js's t times the side length
    centre: float  # tab centre along the chord, fraction of the chord from its middle
    neck: float = 1.0
    head_w: float = 1.0
    head_h: float = 1.0
    shape: str = "round"
    wave: tuple[float, float] = (0.0, 0.0)  # bow and S-wave amplitudes, metres


def bezier(p0, p1, p2, p3, n: int, include_start: bool) -> np.ndarray:
    """n + 1 (or n, without the start) samples of a cubic Bézier, uniform in t."""
    ts = np.linspace(0.0, 1.0, n + 1)
    if not include_start:
        ts = ts[1:]
    ts = ts[:, None]
    return ((1 - ts) ** 3) * p0 + 3 * ((1 - ts) ** 2) * ts * p1 + 3 * (1 - ts) * ts**2 * p2 + ts**3 * p3


def _wave(x_frac: np.ndarray, wave: tuple[float, float]) -> np.ndarray:
    """Offset (metres) of a wavy side at fractions x of its chord: zero at both ends."""
    return wave[0] * np.sin(np.pi * x_frac) + wave[1] * np.sin(2 * np.pi * x_frac)


def _cut_points(start: np.ndarray, end: np.ndarray, tab: TabParams, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The polyline of one interior cut from `start` to `end` and the centre of its tab's
    head (to tell which piece the tab belongs to)."""
    chord = end - start
    length = float(np.linalg.norm(chord))
    along = chord / length
    left = np.array([-along[1], along[0]])
    sign = -1.0 if tab.flip else 1.0
    t = tab.size_m
    m = (0.5 + tab.centre) * length
    a, c, d, e = (v * length for v in (tab.a, tab.c, tab.d, tab.e))
    ctrl = np.array(
        [
            (0.0, 0.0),
            (0.2 * length, a),
            (m + d, -t + c),
            (m - tab.neck * t, t + c),
            (m - 2 * tab.head_w * t - d, 3 * tab.head_h * t + c),
            (m + 2 * tab.head_w * t - d, 3 * tab.head_h * t + c),
            (m + tab.neck * t, t + c),
            (m + d, -t + c),
            (0.8 * length, e),
            (length, 0.0),
        ]
    )
    local = np.vstack(
        [
            bezier(ctrl[0], ctrl[1], ctrl[2], ctrl[3], n, True),
            bezier(ctrl[3], ctrl[4], ctrl[5], ctrl[6], n, False),
            bezier(ctrl[6], ctrl[7], ctrl[8], ctrl[9], n, False),
        ]
    )
    head = np.array([m - d, 2.2 * tab.head_h * t + c])
    local[:, 1] += _wave(local[:, 0] / length, tab.wave)
    head[1] += _wave(np.array([head[0] / length]), tab.wave)[0]

    def place(p):
        return start + np.outer(p[..., 0], along).reshape(-1, 2) + np.outer(sign * p[..., 1], left).reshape(-1, 2)

    return place(local), place(head[None])[0]


def _border_points(start: np.ndarray, end: np.ndarray, wave: tuple[float, float], n: int) -> np.ndarray:
    if wave == (0.0, 0.0):
        return np.array([start, end], dtype=float)
    x = np.linspace(0.0, 1.0, 3 * n + 1)
    chord = end - start
    left = np.array([-chord[1], chord[0]]) / np.linalg.norm(chord)
    return start + np.outer(x, chord) + np.outer(_wave(x, wave), left)


# --- grid nodes ------------------------------------------------------------------------


def _corner_angles_deg(quad: np.ndarray) -> np.ndarray:
    """Interior angles (degrees) of a quadrilateral (4, 2), counter-clockwise."""
    prev = np.roll(quad, 1, axis=0) - quad
    nxt = np.roll(quad, -1, axis=0) - quad
    cos = (prev * nxt).sum(1) / (np.linalg.norm(prev, axis=1) * np.linalg.norm(nxt, axis=1))
    cross = nxt[:, 0] * prev[:, 1] - nxt[:, 1] * prev[:, 0]
    ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return np.where(cross < 0, 360.0 - ang, ang)  # reflex if the quad is not convex


def cell_quad(nodes: np.ndarray, r: int, c: int) -> np.ndarray:
    """The four grid nodes of cell (r, c), counter-clockwise from bottom-left."""
    return np.array([nodes[r, c], nodes[r, c + 1], nodes[r + 1, c + 1], nodes[r + 1, c]])


def _bad_cells(nodes: np.ndarray, s: float) -> list[tuple[int, int]]:
    rows, cols = nodes.shape[0] - 1, nodes.shape[1] - 1
    bad = []
    for r in range(rows):
        for c in range(cols):
            q = cell_quad(nodes, r, c)
            ang = _corner_angles_deg(q)
            sides = np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1) / s
            if ang.min() < MIN_CORNER_DEG or ang.max() > MAX_CORNER_DEG or sides.min() < MIN_SIDE or sides.max() > MAX_SIDE or sides.max() > MAX_SIDE_RATIO * sides.min():
                bad.append((r, c))
    return bad


def grid_nodes(rows: int, cols: int, s: float, irregular: bool, node_jitter: float, size_spread: float, rng) -> np.ndarray:
    """(rows+1, cols+1, 2) grid node positions, metres (see the module docstring)."""
    if not irregular:
        cc, rr = np.meshgrid(np.arange(cols + 1), np.arange(rows + 1))
        return np.stack([cc * s, rr * s], axis=-1).astype(float)

    def spans(n):
        w = 1.0 + size_spread * rng.uniform(-1.0, 1.0, n)
        return np.concatenate([[0.0], np.cumsum(w / w.sum() * n * s)])

    xs, ys = spans(cols), spans(rows)
    base = np.stack(np.meshgrid(xs, ys), axis=-1)

    def draw(r, c):
        dx, dy = rng.uniform(-node_jitter, node_jitter, 2) * s
        if c in (0, cols):
            dx = 0.0
        if r in (0, rows):
            dy = 0.0
        return base[r, c] + (dx, dy)

    nodes = base.copy()
    for r in range(rows + 1):
        for c in range(cols + 1):
            nodes[r, c] = draw(r, c)
    for attempt in range(200):
        bad = _bad_cells(nodes, s)
        if not bad:
            return nodes
        # Redraw the nodes of the offending cells (calmer after many tries).
        calm = 1.0 if attempt < 100 else 0.5
        for r, c in bad:
            for rr, cc in ((r, c), (r, c + 1), (r + 1, c + 1), (r + 1, c)):
                nodes[rr, cc] = base[rr, cc] + calm * (draw(rr, cc) - base[rr, cc])
    raise GeometryError(f"no irregular grid within {MIN_CORNER_DEG:.0f}-{MAX_CORNER_DEG:.0f} degree corners found; lower node_jitter ({node_jitter}) or size_spread ({size_spread})")


# --- tabs ------------------------------------------------------------------------------


def draw_tab(rng, length: float, s: float, line, config, varied: bool, wavy: bool, calm: float = 1.0) -> TabParams:
    """One cut's tab. `line` is the jigsaw.js cut-line state (its jitters run on along a
    cut line); `calm` in (0, 1] pulls a redrawn tab towards a plain centred one."""
    flip, a, b, c, d, e = line.next()
    t = 0.5 * config.tab_size * min(length, s) * (0.7 + 0.3 * calm)
    neck = head_w = head_h = 1.0
    shape = "round"
    centre = b
    if varied:
        t *= 1.0 + calm * rng.uniform(-0.25, 0.25)
        shape = TAB_SHAPES[int(rng.integers(len(TAB_SHAPES)))] if calm == 1.0 else "round"
        if shape == "oval":
            if rng.random() < 0.5:
                head_w, head_h = rng.uniform(1.1, 1.3), rng.uniform(0.75, 0.9)
            else:
                head_w, head_h = rng.uniform(0.8, 0.9), rng.uniform(1.1, 1.2)
        elif shape == "bulb":
            neck, head_w, head_h = rng.uniform(0.55, 0.7), rng.uniform(1.05, 1.2), rng.uniform(1.0, 1.15)
        neck *= rng.uniform(0.85, 1.15)
        # Keep the head (about 2 * head_w * t either side of the centre) on the side.
        room = max(0.0, 0.5 - (2.2 * head_w * t) / length - 0.08)
        centre = float(np.clip(calm * config.tab_offset * rng.uniform(-1.0, 1.0), -room, room))
    wave = (0.0, 0.0)
    if wavy:
        wave = tuple(float(v) for v in config.wave * s * rng.uniform(-1.0, 1.0, 2) * calm)
    return TabParams(flip, a, c, d, e, t, centre, neck, head_w, head_h, shape, wave)


def border_wave(rng, s: float, config, wavy: bool) -> tuple[float, float]:
    if not wavy:
        return (0.0, 0.0)
    return tuple(float(v) for v in 0.6 * config.wave * s * rng.uniform(-1.0, 1.0, 2))


def piece_is_sound(raw_ring: np.ndarray, s: float) -> bool:
    """A piece outline that does not cross itself and has no material thinner than
    `MIN_WALL` of the piece size."""
    poly = Polygon(raw_ring)
    if not poly.is_valid:
        return False
    thin = poly.buffer(-0.5 * MIN_WALL * s, join_style="mitre", mitre_limit=4.0)
    return thin.geom_type == "Polygon" and not thin.is_empty and thin.area > 0.5 * poly.area


def tab_belongs_to(raw_ring: np.ndarray, head: np.ndarray) -> bool:
    """Whether the piece `raw_ring` owns the tab whose head is centred on `head` (a tab
    side); otherwise the head fills the piece's blank, which lies outside it."""
    return Polygon(raw_ring).contains(Point(head))


