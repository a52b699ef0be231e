"""A puzzle made from real pieces: the outlines `jigsawbot solve` traced from photographs
(its `outlines.json`) laid out as it solved them (its `solution.json`), for the cell to
build and the robot to assemble.

Traced outlines of two neighbours never share an exact seam: each comes from its own
photo, with its own dings, blur and sub-pixel error. So each seam is made once:

1. Every piece of the block is placed in one frame by the solver's own side fits
   (`fits` in outlines.json, each the rigid pose that mates two neighbours' traced
   sides), adjusted all at once by least squares (scipy), so that no chain of fits
   drifts across the block, starting from the layout's turns.
2. Each grid node (where up to four pieces meet) is the mean of those pieces' corners.
3. A seam between two neighbours is the mean of their two traced sides, resampled by
   arc length, then bent linearly so that it runs from node to node. A side on the
   puzzle's own border keeps its traced shape (bent onto its nodes); a side on the
   block's edge that is not the puzzle's border is cut straight, node to node, as if
   the block had been cut out of the puzzle.
4. Each piece's outline is its four seams, with half the clearance taken off every
   side (the generator's own `_build_piece`), and the whole is scaled so that the
   median piece's size (the square root of its area) is `piece_size_m`.

The input is plain data (the two JSON objects), so this module needs neither vision
nor the solver.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np
from scipy.optimize import least_squares

from jigsawbot.errors import ConfigError, GeometryError
from jigsawbot.frames import Pose2
from jigsawbot.geometry.jigsaw import Puzzle, PuzzleConfig, SideKind, _build_piece
from jigsawbot.paper import FIT_TOLERANCE_M
from jigsawbot.units import mm

SEAM_SAMPLES = 48
"""Points per seam after averaging (about 1 mm apart on a 40 mm piece's tabbed side)."""

_SIDE_STEP = {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}  # puzzle (row up, col right)


@dataclasses.dataclass(frozen=True)
class Block:
    """Which part of the solved layout to build: first row and column (in the layout,
    row 0 at the top as `solve` prints it) and the number of rows and columns."""

    row0: int
    col0: int
    rows: int
    cols: int


def _resample(points: np.ndarray, n: int) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        raise GeometryError("a traced side has no length")
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])])


def _bend(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """`points` moved by a correction that goes linearly (by arc length) from
    start - points[0] to end - points[-1]: the curve, ending on both nodes."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    t = np.concatenate([[0.0], np.cumsum(seg)])
    t = t / t[-1]
    return points + np.outer(1.0 - t, start - points[0]) + np.outer(t, end - points[-1])


def _plane(points_px) -> np.ndarray:
    """Image pixels (u, v down) -> the right-handed plane (u, -v) that solve's fits use."""
    p = np.asarray(points_px, dtype=float).reshape(-1, 2)
    return np.column_stack([p[:, 0], -p[:, 1]])


def _check_inputs(solution: dict, outlines: dict) -> None:
    for name, obj, version in (("solution.json", solution, 2), ("outlines.json", outlines, 1)):
        if not isinstance(obj, dict):
            raise ConfigError(f"{name} must hold a JSON object")
        if obj.get("schema_version") != version:
            raise ConfigError(f"{name} has schema_version {obj.get('schema_version')!r}; this jigsawbot reads {version} "
                              "(rerun `jigsawbot solve --out` to write it)")
    if solution.get("run_id") != outlines.get("run_id"):
        raise ConfigError(f"solution.json (run {solution.get('run_id')}) and outlines.json (run {outlines.get('run_id')}) "
                          "come from different runs of `jigsawbot solve`")


def puzzle_from_solve(
    solution: dict,
    outlines: dict,
    block: Block | None = None,
    piece_size_m: float = mm(40.0),
    clearance_m: float = FIT_TOLERANCE_M,
    thickness_m: float = mm(4.0),
) -> Puzzle:
    """The `Puzzle` of the solved layout's `block` (default: the whole layout) from a
    `jigsawbot solve` output (see the module docstring). Raises ConfigError for a block
    outside the layout or holding an empty slot, and for inputs of another run or
    schema."""
    _check_inputs(solution, outlines)
    lay = solution["layout"]
    grid, turns = lay["grid"], lay["rotation_deg"]
    n_rows, n_cols = int(lay["rows"]), int(lay["cols"])
    block = block or Block(0, 0, n_rows, n_cols)
    if block.rows < 1 or block.cols < 1 or block.rows * block.cols < 2:
        raise ConfigError(f"--block: at least two pieces, got {block.rows} x {block.cols}")
    if block.row0 < 0 or block.col0 < 0 or block.row0 + block.rows > n_rows or block.col0 + block.cols > n_cols:
        raise ConfigError(f"--block {block.row0} {block.col0} {block.rows} {block.cols} is outside the solved "
                          f"{n_rows} x {n_cols} layout")
    rows, cols = block.rows, block.cols
    by_id = {p["id"]: p for p in outlines["pieces"]}
    # The block's slots in puzzle order: puzzle row 0 at the bottom (the layout's last row).
    slot: dict[tuple[int, int], str] = {}
    turn: dict[str, float] = {}
    for pr in range(rows):
        for pc in range(cols):
            r, c = block.row0 + rows - 1 - pr, block.col0 + pc
            pid = grid[r][c]
            if pid is None:
                raise ConfigError(f"--block: slot ({r}, {c}) of the solved layout is empty; choose a block without holes")
            if pid not in by_id:
                raise ConfigError(f"outlines.json has no piece {pid!r} (slot ({r}, {c}) of solution.json)")
            slot[(pr, pc)] = pid
            turn[pid] = math.radians(float(turns[r][c]))
    where = {pid: rc for rc, pid in slot.items()}
    # Puzzle side j of each piece <- its own side k: the way the side faces once the
    # piece is turned into the layout (its outward normal, right of its chord on a
    # counter-clockwise ring, turned by the layout's rotation).
    side_of: dict[str, dict[int, int]] = {}
    for pid in where:
        facing = {}
        for k, side in enumerate(by_id[pid]["sides"]):
            pts = _plane(side["points_px"])
            chord = pts[-1] - pts[0]
            normal = math.degrees(math.atan2(chord[1], chord[0]) + turn[pid]) - 90.0
            facing[round(((normal + 90.0) % 360.0) / 90.0) % 4] = k  # 0 down, 1 right, 2 up, 3 left
        if len(facing) != 4:
            raise GeometryError(f"piece {pid!r}: its sides do not face four ways once turned as the layout says")
        side_of[pid] = facing

    poses = _place_pieces(where, turn, outlines["fits"])
    sides = {pid: [poses[pid].apply(_plane(s["points_px"])) for s in by_id[pid]["sides"]] for pid in where}
    kinds = {pid: [SideKind(s["kind"]) for s in by_id[pid]["sides"]] for pid in where}

    # Nodes: the mean of the corners that meet there (corner k starts side k).
    node_sum: dict[tuple[int, int], list] = {}
    start_node = {0: (0, 0), 1: (0, 1), 2: (1, 1), 3: (1, 0)}  # puzzle side j starts at node (pr+dr, pc+dc)
    for (pr, pc), pid in slot.items():
        for j in range(4):
            k = side_of[pid][j]
            dr, dc = start_node[j]
            node_sum.setdefault((pr + dr, pc + dc), []).append(sides[pid][k][0])
    nodes = {key: np.mean(v, axis=0) for key, v in node_sum.items()}

    # Seams, each made once (keyed by the piece below / left of it and its side).
    raw: dict[tuple[int, int], list[np.ndarray | None]] = {rc: [None] * 4 for rc in slot}
    for (pr, pc), pid in slot.items():
        for j in range(4):
            if raw[(pr, pc)][j] is not None:
                continue
            k = side_of[pid][j]
            a, b = start_node[j], start_node[(j + 1) % 4]
            n0, n1 = nodes[(pr + a[0], pc + a[1])], nodes[(pr + b[0], pc + b[1])]
            dr, dc = _SIDE_STEP[j]
            other = slot.get((pr + dr, pc + dc))
            if other is not None:
                k2 = side_of[other][(j + 2) % 4]
                mine = _resample(sides[pid][k], SEAM_SAMPLES)
                theirs = _resample(sides[other][k2][::-1], SEAM_SAMPLES)
                seam = _bend(0.5 * (mine + theirs), n0, n1)
                raw[(pr, pc)][j] = seam
                raw[(pr + dr, pc + dc)][(j + 2) % 4] = seam[::-1]
            elif kinds[pid][k] == SideKind.FLAT:
                raw[(pr, pc)][j] = _bend(_resample(sides[pid][k], SEAM_SAMPLES), n0, n1)  # the puzzle's own border
            else:
                raw[(pr, pc)][j] = np.array([n0, n1])  # the block's edge inside the puzzle: cut straight

    # Frame: the block's bottom-left node at the origin, its bottom edge along +x; then
    # the scale that makes the median piece piece_size_m across.
    o, x_end = nodes[(0, 0)], nodes[(0, cols)]
    to_frame = Pose2(0.0, 0.0, -math.atan2(x_end[1] - o[1], x_end[0] - o[0])).compose(Pose2(-o[0], -o[1], 0.0))
    areas = []
    for rc in slot:
        ring = np.vstack([s[:-1] for s in raw[rc]])
        x, y = ring[:, 0], ring[:, 1]
        areas.append(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    k_scale = piece_size_m / math.sqrt(float(np.median(areas)))
    frame = lambda p: to_frame.apply(np.asarray(p, float)) * k_scale  # noqa: E731

    config = PuzzleConfig(rows=rows, cols=cols, piece_size_m=piece_size_m, clearance_m=clearance_m, thickness_m=thickness_m,
                          style="traced")
    pieces = []
    framed_nodes = {key: frame(v[None])[0] for key, v in nodes.items()}
    for pr in range(rows):
        for pc in range(cols):
            pid = slot[(pr, pc)]
            ring_sides = [frame(s) for s in raw[(pr, pc)]]
            side_kinds = []
            for j in range(4):
                dr, dc = _SIDE_STEP[j]
                inside = (pr + dr, pc + dc) in slot
                side_kinds.append(kinds[pid][side_of[pid][j]] if inside else SideKind.FLAT)
            try:
                piece = _build_piece(config, pr, pc, ring_sides, lambda rr, cc: framed_nodes[(rr, cc)], side_kinds)
            except GeometryError as exc:
                raise GeometryError(f"piece {pid!r} (block slot {pr},{pc}): {exc}") from None
            pieces.append(piece)
    return Puzzle(config=config, pieces=tuple(pieces), source={slot[(p.row, p.col)]: p.id for p in pieces})


def _place_pieces(where: dict[str, tuple[int, int]], turn: dict[str, float], fits: list) -> dict[str, Pose2]:
    """Each piece's pose (its (u, -v) plane into the block's frame) from the solver's fits
    between neighbours of the block: a breadth-first start from the first piece with the
    layout's turn, then least squares over every fit at once."""
    pairs = []
    for f in fits:
        a, b = f["a"], f["b"]
        if a in where and b in where:
            t = f["b2a"]
            pairs.append((a, b, Pose2(float(t["x"]), float(t["y"]), math.radians(float(t["theta_deg"])))))
    ids = sorted(where, key=lambda p: where[p])
    first = ids[0]
    poses = {first: Pose2(0.0, 0.0, turn[first])}
    links: dict[str, list] = {p: [] for p in ids}
    for a, b, b2a in pairs:
        links[a].append((b, b2a))
        links[b].append((a, b2a.inverse()))
    todo = deque([first])
    while todo:
        p = todo.popleft()
        for q, q2p in links[p]:
            if q not in poses:
                poses[q] = poses[p].compose(q2p)
                todo.append(q)
    missing = [p for p in ids if p not in poses]
    if missing:
        raise ConfigError(f"outlines.json holds no fit joining piece(s) {missing} to the rest of the block")
    index = {p: i for i, p in enumerate(ids)}

    def residuals(x):
        out = [x[0:3] - [poses[first].x, poses[first].y, poses[first].theta]]  # the gauge: the first piece stays
        for a, b, b2a in pairs:
            pa = Pose2(*x[3 * index[a]: 3 * index[a] + 3])
            pb = Pose2(*x[3 * index[b]: 3 * index[b] + 3])
            want = pa.compose(b2a)
            d = math.atan2(math.sin(pb.theta - want.theta), math.cos(pb.theta - want.theta))
            out.append([pb.x - want.x, pb.y - want.y, 100.0 * d])  # 100 px a radian: ~1.7 px a degree
        return np.concatenate(out)

    x0 = np.concatenate([[poses[p].x, poses[p].y, poses[p].theta] for p in ids])
    x = least_squares(residuals, x0, method="lm" if len(x0) <= 3 * len(pairs) + 3 else "trf").x
    return {p: Pose2(*x[3 * index[p]: 3 * index[p] + 3]) for p in ids}
