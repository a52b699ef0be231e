"""Section 5's theoretical tolerance: eq. (26)-(27) against the concavity's pseudo radius."""

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from jigsawbot.cli import app
from jigsawbot.experiments.tolerance import pseudo_radius_m, tolerance_table
from jigsawbot.geometry import Side, SideKind


def test_paper_prediction_is_four_degrees():
    t = tolerance_table(0.25, range(2))
    assert t["paper"]["max_rotation_error_deg"] == pytest.approx(4.0, abs=0.05)


def test_pseudo_radius_of_a_half_disc_blank():
    # A blank that is a half disc of radius 6 mm under its chord: the largest circle
    # inside a half disc has half its radius.
    r = 0.006
    angles = np.linspace(0.0, -math.pi, 200)  # from (r, 0) round below to (-r, 0)
    points = np.c_[r * np.cos(angles), r * np.sin(angles)][::-1]
    side = Side(index=0, kind=SideKind.BLANK, points=points, neighbour=(1, 2))
    assert pseudo_radius_m(side) == pytest.approx(r / 2, rel=0.02)
    with pytest.raises(ValueError):
        pseudo_radius_m(Side(index=0, kind=SideKind.TAB, points=points, neighbour=(1, 2)))


def test_cell_tolerance_is_computed_per_puzzle_and_a_smaller_radius_tolerates_less():
    t = tolerance_table(0.25, range(3))
    cell = t["cell"]
    assert len(cell["pieces"]) == 3
    for p in cell["pieces"]:
        assert 2.0 < p["pseudo_radius_mm"] < 8.0
        assert 0.0 < p["max_rotation_error_deg"] < 30.0
    assert tolerance_table(0.1, range(1))["paper"]["max_rotation_error_deg"] < t["paper"]["max_rotation_error_deg"]


def test_tolerance_command():
    out = CliRunner().invoke(app, ["tolerance", "--seeds", "2"])
    assert out.exit_code == 0, out.output
    assert "3.98 deg" in out.output
    bad = CliRunner().invoke(app, ["tolerance", "--pseudo-radius-in", "0"])
    assert bad.exit_code != 0


def test_each_pair_has_its_own_tolerance_whichever_piece_moves():
    """`pair_tolerance_deg` (trials.csv's `tolerance_deg`) is eq. (26)-(27) for the pair
    the cell draws: for a tab that moves it is `tolerance_table`'s value; with the roles
    swapped the concavity is on the moving piece and the tolerance is still found."""
    from jigsawbot.experiments.tolerance import pair_tolerance_deg, tab_into_blank_pair
    from jigsawbot.geometry import PuzzleConfig, generate_puzzle

    puzzle = generate_puzzle(PuzzleConfig(rows=3, cols=3, seed=0))
    stationary, moving = tab_into_blank_pair(puzzle)
    table = tolerance_table(0.25, range(1))["cell"]["pieces"][0]["max_rotation_error_deg"]
    assert pair_tolerance_deg(puzzle, stationary, moving) == pytest.approx(table)
    swapped = pair_tolerance_deg(puzzle, moving, stationary)
    assert swapped is not None and 3.0 < swapped < 15.0
    # a steeper tilt lengthens eq. (26)-(27)'s lever T + l: less tolerance
    assert pair_tolerance_deg(puzzle, stationary, moving, tilt_rad=math.radians(30)) < table
