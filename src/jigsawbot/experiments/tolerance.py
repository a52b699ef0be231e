"""The theoretical tolerance of Section 5: how large a vision rotation error the
assembly survives, eq. (26)-(27) against the pseudo radius of the concavity, for the
paper's geometry or for a generated puzzle in the simulated cell."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import shapely

from jigsawbot import paper
from jigsawbot.geometry import Puzzle, PuzzleConfig, Side, SideKind, generate_puzzle
from jigsawbot.units import INCH_M


def pseudo_radius_m(side: Side) -> float:
    """The pseudo radius of a concavity: the radius of the largest circle inside the
    region between the blank's curve and its chord (the space the mating convexity
    fills). shapely's maximum inscribed circle does the work."""
    if side.kind != SideKind.BLANK:
        raise ValueError(f"side {side.index} is a {side.kind.value}, not a concavity")
    region = shapely.make_valid(shapely.Polygon(side.points))
    region = max(shapely.get_parts(region), key=lambda g: g.area) if region.geom_type != "Polygon" else region
    return float(shapely.maximum_inscribed_circle(region, tolerance=1e-6).length)


def cell_geometry(puzzle: Puzzle, stationary: int, moving: int, tilt_rad: float, handle_length_m: float, f_m: float) -> tuple[paper.PaperGeometry, float]:
    """Eq. (26)-(27)'s geometry for a piece pair of the simulated cell and the pseudo
    radius of the stationary piece's concavity: a = |P1 G1| from the moving piece's
    shared side, l = a (J at P1, as in the paper), b and f from the tool, theta the
    controller's tilt."""
    piece = puzzle.pieces[moving]
    side = puzzle.shared_side(moving, stationary)
    other = puzzle.pieces[stationary].sides[side.neighbour[1]]
    # The concavity is the stationary piece's for a tab that moves (the paper's case),
    # the moving piece's own when its side is the blank.
    blank = side if side.kind == SideKind.BLANK else other
    a = float(np.linalg.norm(side.centroid))  # the piece frame's origin is G1
    g = replace(paper.PaperGeometry(), a_m=a, l_m=a, b_m=handle_length_m, f_m=f_m, t_m=piece.thickness_m, theta_rad=tilt_rad)
    return g, pseudo_radius_m(blank)


def pair_tolerance_deg(puzzle: Puzzle, stationary: int, moving: int, tilt_rad: float | None = None) -> float | None:
    """Eq. (26)-(27)'s largest rotation error for this pair of the simulated cell, in
    degrees, with the tilt `tilt_rad` (default: the controller's) and the cell's tool
    (`cell_geometry`); None when their seam has no concavity (a flat side)."""
    from jigsawbot.assembly.config import AssemblyConfig
    from jigsawbot.sim.config import CellConfig

    side = puzzle.shared_side(moving, stationary)
    other = puzzle.pieces[stationary].sides[side.neighbour[1]]
    if SideKind.BLANK not in (side.kind, other.kind):
        return None
    pc = puzzle.config
    tool = CellConfig().drawing(pc.thickness_m, pc.clearance_m).tool
    tilt = AssemblyConfig().tilt_rad if tilt_rad is None else tilt_rad
    g, radius = cell_geometry(puzzle, stationary, moving, tilt, tool.handle_length_m, tool.f_m)
    return math.degrees(paper.max_rotation_error(radius, g))


def tab_into_blank_pair(puzzle) -> tuple[int, int]:
    """(stationary, moving) neighbours whose seam is a tab on the moving piece, the case
    eq. (26)-(27) describe, with the most tabs and blanks between them."""
    candidates = []
    for a, sa, b, sb in puzzle.neighbours():
        for stationary, moving, side in ((a, b, sb), (b, a, sa)):
            if puzzle.pieces[moving].sides[side].kind == SideKind.TAB:
                shaped = sum(s.kind != SideKind.FLAT for p in (stationary, moving) for s in puzzle.pieces[p].sides)
                candidates.append((-shaped, stationary, moving))
    _, stationary, moving = min(candidates)
    return stationary, moving


def tolerance_table(pseudo_radius_in: float = 0.25, seeds: range = range(10)) -> dict:
    """The paper's prediction, and the same condition for the simulated cell's pieces
    over `seeds` (median and range), in degrees."""
    from jigsawbot.assembly.config import AssemblyConfig
    from jigsawbot.sim.config import CellConfig

    paper_deg = math.degrees(paper.max_rotation_error(pseudo_radius_in * INCH_M))
    tilt = AssemblyConfig().tilt_rad
    pc = PuzzleConfig()
    tool = CellConfig().drawing(pc.thickness_m, pc.clearance_m).tool
    handle, f = tool.handle_length_m, tool.f_m
    cell = []
    for seed in seeds:
        puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=seed))
        g, radius = cell_geometry(puzzle, *tab_into_blank_pair(puzzle), tilt, handle, f)
        cell.append({"seed": seed, "a_mm": g.a_m * 1e3, "pseudo_radius_mm": radius * 1e3, "max_rotation_error_deg": math.degrees(paper.max_rotation_error(radius, g))})
    values = [c["max_rotation_error_deg"] for c in cell]
    return {
        "paper": {"pseudo_radius_in": pseudo_radius_in, "max_rotation_error_deg": paper_deg, "observed_success_deg": 3.0, "observed_failure_deg": 4.6},
        "cell": {"tilt_deg": math.degrees(tilt), "b_mm": handle * 1e3, "f_mm": f * 1e3, "pieces": cell,
                 "median_deg": float(np.median(values)), "min_deg": float(np.min(values)), "max_deg": float(np.max(values))},
    }
