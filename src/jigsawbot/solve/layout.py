"""The global apictorial solver: side costs -> the grid layout (hand-written solver logic).

Conventions. Piece p's sides are numbered counter-clockwise (as CORNER numbers them);
in the layout a piece has a quarter-turn count `rot`: its side k faces direction
(k + rot) % 4, directions counter-clockwise from up: 0 up, 1 left, 2 down, 3 right. A
counter-clockwise quarter turn of the piece adds 1 to `rot`. Grid row r grows downwards,
column c to the right.

Method (after Gallagher 2012's tree-based reassembly, with the border constraints of
Wolfson et al. 1988):

1. Grid size: from `rows`/`cols` if given, else from the counts of corner (two flats),
   edge (one flat) and interior pieces: R + C = (border + 4) / 2 and R x C = N.
2. Candidate mates: every tab/blank side pair, ordered by a confidence weight (its cost
   divided by the second-best cost of either side, so mutual-best pairs with a clear
   margin come first).
3. Greedy merging of placed groups (Kruskal's order), border first, in three passes:
   the mates between border pieces along the border; then the confident mates (weight
   below 1); then any mate, but only onto the largest group, which holds the border by
   then and anchors every placement. A merge is refused unless the merged group is
   consistent: no two pieces in one slot, the group fits the grid, every flat faces out
   along one border line, and the other pairs the merge makes adjacent also mate (tab
   against blank, with a cost among each side's `CLOSE_RANK` best; one in four may be a
   poorer fit when a merge closes four seams or more). That is the loop-closure test of
   each 2 x 2 block a merge completes.
4. The largest group is set into the grid; the empty slots are filled by a beam search
   (the backtracking where a choice is ambiguous): each partial layout grows by the few
   best pieces and turns for its most constrained slot (most placed neighbours; flats
   must match the slot's border), and the best few partial layouts by total cost go on.
   A piece that fits nowhere stays unplaced.
5. Local repair (backtracking over doubtful placements): each placed piece whose mean
   cost is far above the layout's median is taken out, and the freed slots are refilled
   as in 4; the change is kept only if the layout's total cost drops.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from jigsawbot.errors import JigsawbotError
from jigsawbot.geometry import SideKind
from jigsawbot.solve.costs import SideCosts

DIRS = ((-1, 0), (0, -1), (1, 0), (0, 1))
"""Row/column step of directions 0 up, 1 left, 2 down, 3 right (counter-clockwise)."""

CLOSE_RANK = 4
"""A pair a merge makes adjacent must be among the `CLOSE_RANK` best mates of one of its
two sides (rank 0 = best); true neighbours ranked 0-3 on every set measured."""

BEAM_WIDTH = 16
BEAM_BRANCH = 4
BEAM_MAX_FREE = 60
"""Beam search for the pieces left after merging (`_Solver.beam_fill`)."""

EDGE_RANK = 8
"""Merges are tried only along pairs among the `EDGE_RANK` best mates of one of the two
sides (the rest cannot pass the loop-closure test anyway, and there are O(N^2) of them)."""


class SolveError(JigsawbotError):
    """The pieces cannot be laid out as asked (grid too small, too few pieces)."""


@dataclass(frozen=True)
class Layout:
    """A solved grid. grid[r][c]: piece index or None; rot[r][c]: its quarter turns (see
    the module docstring) or None; unplaced: piece indices not in the grid; cost: sum of
    the mate costs of all adjacent placed pairs."""

    rows: int
    cols: int
    grid: tuple[tuple[int | None, ...], ...]
    rot: tuple[tuple[int | None, ...], ...]
    unplaced: tuple[int, ...]
    cost: float

    def renumbered(self, index: list[int], n: int) -> "Layout":
        """This layout of a subset of n pieces, whose piece k is piece index[k] of the whole
        set: the same grid in the whole set's numbering, every other piece unplaced."""
        grid = tuple(tuple(None if p is None else index[p] for p in row) for row in self.grid)
        placed = {p for row in grid for p in row if p is not None}
        return Layout(self.rows, self.cols, grid, self.rot, tuple(p for p in range(n) if p not in placed), self.cost)

    def position(self, piece: int) -> tuple[int, int, int] | None:
        """(row, col, rot) of a piece, or None if unplaced."""
        for r, row in enumerate(self.grid):
            for c, p in enumerate(row):
                if p == piece:
                    return r, c, int(self.rot[r][c])
        return None

    def adjacent_pairs(self) -> list[tuple[int, int, int, int]]:
        """Every placed neighbour pair (p, side of p, q, side of q) once."""
        out = []
        for r in range(self.rows):
            for c in range(self.cols):
                p = self.grid[r][c]
                if p is None:
                    continue
                for d in (2, 3):
                    rr, cc = r + DIRS[d][0], c + DIRS[d][1]
                    if rr < self.rows and cc < self.cols and self.grid[rr][cc] is not None:
                        q = self.grid[rr][cc]
                        out.append((p, (d - self.rot[r][c]) % 4, q, (d + 2 - self.rot[rr][cc]) % 4))
        return out


def _flat_histogram(rows: int, cols: int) -> np.ndarray:
    """How many pieces of a rows x cols grid have 0, 1, 2, 3 and 4 flat sides."""
    r = np.arange(rows)[:, None]
    c = np.arange(cols)[None, :]
    flats = (r == 0).astype(int) + (r == rows - 1) + (c == 0) + (c == cols - 1)
    return np.bincount(flats.ravel(), minlength=5)[:5]


def infer_grid(flat_counts: list[int]) -> tuple[int, int]:
    """(rows, cols), rows <= cols, from each piece's number of flat sides: the grid with
    room for every piece whose counts of interior, edge, corner (and, for one row, end)
    pieces are nearest the observed ones (ties: fewer empty slots, then the squarer)."""
    n = len(flat_counts)
    seen = np.bincount(np.clip(flat_counts, 0, 4), minlength=5)[:5]
    best = None
    for r in range(1, n + 1):
        for c in range(max(r, -(-n // r)), n + 1):
            if r * c > 2 * n:
                break
            key = (int(np.abs(_flat_histogram(r, c) - seen).sum()), r * c - n, c - r)
            if best is None or key < best[0]:
                best = (key, (r, c))
    assert best is not None
    return best[1]


def _turn(pos: tuple[int, int], k: int) -> tuple[int, int]:
    r, c = pos
    for _ in range(k % 4):
        r, c = -c, r  # a counter-clockwise quarter turn: up -> left -> down -> right
    return r, c


class _Solver:
    def __init__(self, costs: SideCosts, rows: int, cols: int, fixed_shape: bool):
        self.n = costs.n_pieces
        self.rows, self.cols, self.fixed = rows, cols, fixed_shape
        self.flat = np.array([k is SideKind.FLAT for k in costs.kinds]).reshape(self.n, 4)
        self.cost = costs.mate_cost()
        finite = np.where(np.isfinite(self.cost), self.cost, np.inf)
        order = np.argsort(finite, axis=1, kind="stable")
        self.rank = np.empty_like(order)
        self.rank[np.arange(len(order))[:, None], order] = np.arange(order.shape[1])[None, :]
        srt = np.sort(finite, axis=1)
        self.best = srt[:, 0]
        self.second = srt[:, 1]
        # pattern[p, rot]: bit d set when piece p turned by rot has a flat facing d.
        self.pattern = np.zeros((self.n, 4), int)
        for rot in range(4):
            for k in range(4):
                self.pattern[:, rot] |= self.flat[:, k].astype(int) << ((k + rot) % 4)

    # --- consistency of a group: {piece: (r, c, rot)} ----------------------------------

    def _fits(self, group: dict[int, tuple[int, int, int]]) -> bool:
        rs = [v[0] for v in group.values()]
        cs = [v[1] for v in group.values()]
        h, w = max(rs) - min(rs) + 1, max(cs) - min(cs) + 1
        shapes = [(self.rows, self.cols)] if self.fixed else {(self.rows, self.cols), (self.cols, self.rows)}
        lines: dict[int, set[int]] = {0: set(), 1: set(), 2: set(), 3: set()}
        for p, (r, c, rot) in group.items():
            for k in range(4):
                if self.flat[p, k]:
                    d = (k + rot) % 4
                    lines[d].add(r if d in (0, 2) else c)
        if any(len(v) > 1 for v in lines.values()):
            return False
        top, left = next(iter(lines[0]), None), next(iter(lines[1]), None)
        bottom, right = next(iter(lines[2]), None), next(iter(lines[3]), None)
        if (top is not None and min(rs) < top) or (bottom is not None and max(rs) > bottom):
            return False
        if (left is not None and min(cs) < left) or (right is not None and max(cs) > right):
            return False
        for rr, cc in shapes:
            if h > rr or w > cc:
                continue
            if top is not None and bottom is not None and bottom - top + 1 != rr:
                continue
            if left is not None and right is not None and right - left + 1 != cc:
                continue
            # A non-flat side must not face out along a known border line.
            ok = True
            for p, (r, c, rot) in group.items():
                for k in range(4):
                    if not self.flat[p, k]:
                        d = (k + rot) % 4
                        line = (top, left, bottom, right)[d]
                        coord = r if d in (0, 2) else c
                        if line is not None and coord == line:
                            ok = False
            if ok:
                return True
        return False

    def _mates(self, p: int, sp: int, q: int, sq: int) -> bool:
        i, j = 4 * p + sp, 4 * q + sq
        if not np.isfinite(self.cost[i, j]):
            return False
        return min(self.rank[i, j], self.rank[j, i]) < CLOSE_RANK

    def _new_pairs(self, cells: dict[tuple[int, int], tuple[int, int]], other: dict[int, tuple[int, int, int]]):
        """Adjacencies between a group given by `cells` ((r, c) -> (piece, rot)) and the
        pieces of `other`; yields (p, side, q, side)."""
        for q, (r, c, rq) in other.items():
            for d, (dr, dc) in enumerate(DIRS):
                hit = cells.get((r + dr, c + dc))
                if hit is not None:
                    p, rp = hit
                    yield q, (d - rq) % 4, p, (d + 2 - rp) % 4

    def merge(self, ga: dict, gb: dict, p: int, sp: int, q: int, sq: int) -> dict | None:
        """Group gb attached to ga so that q's side sq meets p's side sp; None if the
        result is inconsistent."""
        r, c, rp = ga[p]
        d = (sp + rp) % 4
        target = (r + DIRS[d][0], c + DIRS[d][1])
        rq_new = (d + 2 - sq) % 4
        k = (rq_new - gb[q][2]) % 4
        qr, qc = _turn(gb[q][:2], k)
        off = (target[0] - qr, target[1] - qc)
        moved = {}
        for x, (xr, xc, xrot) in gb.items():
            tr, tc = _turn((xr, xc), k)
            moved[x] = (tr + off[0], tc + off[1], (xrot + k) % 4)
        cells = {(v[0], v[1]): (x, v[2]) for x, v in ga.items()}
        for x, v in moved.items():
            if (v[0], v[1]) in cells:
                return None
        good = doubtful = 0
        for a, sa, b, sb in self._new_pairs(cells, moved):
            if not np.isfinite(self.cost[4 * a + sa, 4 * b + sb]):
                return None  # tab against tab, blank against blank, or a flat inside
            if self._mates(a, sa, b, sb):
                good += 1
            else:
                doubtful += 1
        # Loop closure: every pair the merge makes adjacent must mate; where a merge
        # closes many seams at once, one in four may be a poorer fit (a side whose true
        # partner ranked low), since so many good ones confirm it.
        if doubtful and (good < 3 * doubtful or good + doubtful < 4):
            return None
        merged = {**ga, **moved}
        return merged if self._fits(merged) else None

    # --- the passes --------------------------------------------------------------------

    def candidate_edges(self, border_only: bool) -> list[tuple[float, int, int, int, int]]:
        close = np.isfinite(self.cost) & ((self.rank < EDGE_RANK) | (self.rank.T < EDGE_RANK))
        i, j = np.nonzero(close)
        keep = i < j
        i, j = i[keep], j[keep]
        c = self.cost[i, j]
        # Second best of side i other than j (and of j other than i).
        si = np.where(self.best[i] < c, self.best[i], self.second[i])
        sj = np.where(self.best[j] < c, self.best[j], self.second[j])
        w = c / np.maximum(np.minimum(si, sj), 1e-9)
        order = np.lexsort((j, i, w))
        edges = []
        for e in order:
            p, sp, q, sq = i[e] // 4, i[e] % 4, j[e] // 4, j[e] % 4
            if border_only:
                along_p = self.flat[p, (sp + 1) % 4] or self.flat[p, (sp + 3) % 4]
                along_q = self.flat[q, (sq + 1) % 4] or self.flat[q, (sq + 3) % 4]
                if not (along_p and along_q):
                    continue
            edges.append((float(w[e]), int(p), int(sp), int(q), int(sq)))
        return edges

    def grow(self) -> dict[int, tuple[int, int, int]]:
        """Greedy merging in three passes: (1) mates along the border, (2) confident mates
        (weight < 1: each side's best, or better than its runner-up), (3) any mate, but
        only onto the largest group, which by then holds the border and anchors every
        placement (repeated while it grows). Passes 1-2 never saw a wrong merge on the
        sets measured; pass 3's merges are checked against many neighbours at once."""
        group_of = list(range(self.n))
        groups: dict[int, dict] = {p: {p: (0, 0, 0)} for p in range(self.n)}
        border_edges = self.candidate_edges(border_only=True)
        all_edges = self.candidate_edges(border_only=False)

        def run(edges, anchored: bool) -> int:
            merges = 0
            for _, p, sp, q, sq in edges:
                a, b = group_of[p], group_of[q]
                if a == b:
                    continue
                if len(groups[a]) < len(groups[b]):
                    a, b, p, sp, q, sq = b, a, q, sq, p, sp
                if anchored and len(groups[a]) < max(len(g) for g in groups.values()):
                    continue
                merged = self.merge(groups[a], groups[b], p, sp, q, sq)
                if merged is None:
                    continue
                groups[a] = merged
                for x in groups.pop(b):
                    group_of[x] = a
                merges += 1
            return merges

        run(border_edges, anchored=False)
        run([e for e in all_edges if e[0] < 1.0], anchored=False)
        for _ in range(4):
            if not run(all_edges, anchored=True):
                break
        return max(groups.values(), key=lambda g: (len(g), -min(g)))

    def frame(self, group: dict) -> dict[tuple[int, int], tuple[int, int]]:
        """Set a group into the rows x cols grid: the turn and offset that fit it (flats on
        the grid's border), as {(r, c): (piece, rot)}."""
        best = None
        for k in range(4):
            turned = {x: (*_turn(v[:2], k), (v[2] + k) % 4) for x, v in group.items()}
            rs = [v[0] for v in turned.values()]
            cs = [v[1] for v in turned.values()]
            for r0 in range(max(rs) - self.rows + 1, min(rs) + 1):
                for c0 in range(max(cs) - self.cols + 1, min(cs) + 1):
                    cells = {(v[0] - r0, v[1] - c0): (x, v[2]) for x, v in turned.items()}
                    bad = self._border_mismatches(cells)
                    key = (bad, k, r0, c0)
                    if best is None or key < best[0]:
                        best = (key, cells)
        assert best is not None
        return best[1]

    def _slot_ok(self, r: int, c: int, p: int, rot: int) -> bool:
        return bool(self.pattern[p, rot] == self._slot_pattern(r, c))

    def _slot_pattern(self, r: int, c: int) -> int:
        """Bit d set when direction d of slot (r, c) leads out of the grid."""
        bits = 0
        for d, (dr, dc) in enumerate(DIRS):
            if not (0 <= r + dr < self.rows and 0 <= c + dc < self.cols):
                bits |= 1 << d
        return bits

    def _border_mismatches(self, cells) -> int:
        return sum(not self._slot_ok(r, c, p, rot) for (r, c), (p, rot) in cells.items())

    def _slot_cost(self, cells, r: int, c: int, p: int, rot: int) -> tuple[int, float]:
        n, total = 0, 0.0
        for d, (dr, dc) in enumerate(DIRS):
            hit = cells.get((r + dr, c + dc))
            if hit is None:
                continue
            q, rq = hit
            v = self.cost[4 * p + (d - rot) % 4, 4 * q + (d + 2 - rq) % 4]
            n += 1
            total += v
        return n, total

    def _slot_options(self, cells, r: int, c: int, free: np.ndarray, k: int) -> list[tuple[float, float, int, int]]:
        """The k lowest-cost (mean, total, piece, rot) of the free pieces in slot (r, c),
        over its placed neighbours, whose flats match the slot's border; vectorised over
        the free pieces and their four turns. Ties go to the lower piece index, then turn."""
        total = np.zeros((len(free), 4))
        n = 0
        for d, (dr, dc) in enumerate(DIRS):
            hit = cells.get((r + dr, c + dc))
            if hit is None:
                continue
            q, rq = hit
            j = 4 * q + (d + 2 - rq) % 4
            n += 1
            for rot in range(4):
                total[:, rot] += self.cost[4 * free + (d - rot) % 4, j]
        total[self.pattern[free] != self._slot_pattern(r, c)] = np.inf
        flat = total.ravel()
        order = np.argsort(flat, kind="stable")[:k]
        return [(float(flat[e]) / max(n, 1), float(flat[e]), int(free[e // 4]), int(e % 4)) for e in order if np.isfinite(flat[e])]

    def _best_for_slot(self, cells, r: int, c: int, free: np.ndarray) -> tuple[float, int, int] | None:
        options = self._slot_options(cells, r, c, free, 1)
        return (options[0][0], options[0][2], options[0][3]) if options else None

    def _next_slot(self, cells, free: np.ndarray, k: int):
        """The empty slot with most placed neighbours that some free piece fits (first in
        reading order among equals) and its k best options; None if there is none."""
        ranked = []
        for r in range(self.rows):
            for c in range(self.cols):
                if (r, c) not in cells:
                    nb = sum((r + dr, c + dc) in cells for dr, dc in DIRS)
                    if nb or not cells:
                        ranked.append((-nb, r, c))
        for _, r, c in sorted(ranked):
            options = self._slot_options(cells, r, c, free, k)
            if options:
                return r, c, options
        return None

    def beam_fill(self, cells: dict) -> dict:
        """Fill the empty slots by beam search (the backtracking over ambiguous choices):
        `BEAM_WIDTH` partial layouts are kept, each grown by the `BEAM_BRANCH` best pieces
        for its most constrained slot, ranked by their total cost; the layout placing most
        pieces at the lowest cost wins. Past `BEAM_MAX_FREE` free pieces the greedy `fill`
        is used (the beam's cost grows with the number of holes times its width)."""
        placed = {v[0] for v in cells.values()}
        free = np.array([p for p in range(self.n) if p not in placed], int)
        if len(free) > BEAM_MAX_FREE or not cells:
            return self.fill(cells)
        states = [(0.0, dict(cells), free)]
        finished = []
        while states:
            grown = []
            for total, layout, left in states:
                nxt = self._next_slot(layout, left, BEAM_BRANCH) if len(left) else None
                if nxt is None:
                    finished.append((total, layout, left))
                    continue
                r, c, options = nxt
                for _, cost, p, rot in options:
                    child = dict(layout)
                    child[(r, c)] = (p, rot)
                    grown.append((total + cost, child, left[left != p]))
            grown.sort(key=lambda state: state[0])  # stable: ties keep their order
            states = grown[:BEAM_WIDTH]
        return min(finished, key=lambda state: (len(state[2]), state[0]))[1]

    def fill(self, cells: dict) -> dict:
        """Best-first filling: the empty slot with most placed neighbours, then the
        lowest mean cost; a slot no free piece fits stays empty."""
        cells = dict(cells)
        placed = {v[0] for v in cells.values()}
        free = np.array([p for p in range(self.n) if p not in placed], int)
        dead: set[tuple[int, int]] = set()
        while len(free):
            best = None
            for r in range(self.rows):
                for c in range(self.cols):
                    if (r, c) in cells or (r, c) in dead:
                        continue
                    nb = sum((r + dr, c + dc) in cells for dr, dc in DIRS)
                    if nb == 0 and cells:
                        continue
                    if best is not None and nb < -best[0]:
                        continue
                    found = self._best_for_slot(cells, r, c, free)
                    if found is None:
                        dead.add((r, c))
                        continue
                    key = (-nb, found[0], r, c, found[1], found[2])
                    if best is None or key < best:
                        best = key
            if best is None:
                break
            _, _, r, c, p, rot = best
            cells[(r, c)] = (p, rot)
            free = free[free != p]
        return cells

    def total(self, cells) -> float:
        tot = 0.0
        for (r, c), (p, rot) in cells.items():
            for d in (2, 3):
                hit = cells.get((r + DIRS[d][0], c + DIRS[d][1]))
                if hit is not None:
                    tot += self.cost[4 * p + (d - rot) % 4, 4 * hit[0] + (d + 2 - hit[1]) % 4]
        return float(tot)

    def repair(self, cells: dict, rounds: int = 3) -> dict:
        for _ in range(rounds):
            per = {}
            for (r, c), (p, rot) in cells.items():
                n, total = self._slot_cost(cells, r, c, p, rot)
                per[(r, c)] = total / max(n, 1)
            finite = [v for v in per.values() if np.isfinite(v)]
            if not finite:
                break
            limit = 3.0 * float(np.median(finite))
            doubtful = sorted(k for k, v in per.items() if not v <= limit)
            if not doubtful:
                break
            trial = self.beam_fill({k: v for k, v in cells.items() if k not in doubtful})
            if len(trial) >= len(cells) and self.total(trial) < self.total(cells):
                cells = trial
            else:
                break
        return cells


def solve_grid(costs: SideCosts, rows: int | None = None, cols: int | None = None, inferred: bool = False) -> Layout:
    """Lay out the pieces whose side costs are `costs` (see the module docstring).

    rows, cols: the grid if known (both or neither); otherwise inferred from the flat
    sides, and rows and columns may come out swapped (as they may when `inferred` says
    that the rows and cols given were inferred, from a larger set of pieces). Raises
    `SolveError` if there are fewer than 2 pieces or more pieces than slots.
    """
    n = costs.n_pieces
    if n < 2:
        raise SolveError(f"a layout needs at least 2 pieces, got {n}")
    if (rows is None) != (cols is None):
        raise SolveError("give both --rows and --cols, or neither")
    fixed = rows is not None and not inferred
    if rows is None:
        flats = [sum(k is SideKind.FLAT for k in costs.kinds[4 * p : 4 * p + 4]) for p in range(n)]
        rows, cols = infer_grid(flats)
    assert rows is not None and cols is not None
    if rows < 1 or cols < 1:
        raise SolveError(f"rows and cols must be >= 1, got {rows} x {cols}")
    if n > rows * cols:
        raise SolveError(f"{n} pieces do not fit a {rows} x {cols} grid ({rows * cols} slots)")
    solver = _Solver(costs, rows, cols, fixed)
    cells = solver.repair(solver.beam_fill(solver.frame(solver.grow())))
    grid = [[None] * cols for _ in range(rows)]
    rot = [[None] * cols for _ in range(rows)]
    for (r, c), (p, k) in cells.items():
        grid[r][c], rot[r][c] = p, k
    placed = {v[0] for v in cells.values()}
    return Layout(
        rows=rows,
        cols=cols,
        grid=tuple(tuple(row) for row in grid),
        rot=tuple(tuple(row) for row in rot),
        unplaced=tuple(p for p in range(n) if p not in placed),
        cost=solver.total(cells),
    )


def layout_without(costs: SideCosts, rows: int | None, cols: int | None, left_out: Sequence[int] = ()) -> Layout:
    """`solve_grid` of every piece but `left_out` (which stay unplaced), the grid inferred
    from all pieces when not given (rows and cols may then come out swapped)."""
    n = costs.n_pieces
    if not left_out:
        return solve_grid(costs, rows, cols)
    keep = [p for p in range(n) if p not in set(left_out)]
    inferred = rows is None
    if inferred:
        rows, cols = infer_grid([sum(k is SideKind.FLAT for k in costs.kinds[4 * p : 4 * p + 4]) for p in range(n)])
    return solve_grid(costs.subset(keep), rows, cols, inferred=inferred).renumbered(keep, n)
