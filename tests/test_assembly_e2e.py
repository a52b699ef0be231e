"""Whole assemblies in the simulated cell, with fixed seeds: calibration, scan, MATCH,
pick-up, raw positioning, transition and fine assembly, scored against ground truth.
One runs in the fast set; more seeds and the paper's error experiment are `slow`."""

import json

import pytest

from jigsawbot.experiments.run import (
    SUCCESS_PIECE1_MOVED_MM,
    SUCCESS_POSITION_MM,
    SUCCESS_ROTATION_DEG,
    SUCCESS_TILT_DEG,
    run_assembly,
)


def _check_success(result: dict, no_slip: bool = True) -> None:
    assert result["success"], (result.get("failure_reason"), result.get("message"))
    assert result["position_error_mm"] <= SUCCESS_POSITION_MM
    assert result["rotation_error_deg"] <= SUCCESS_ROTATION_DEG
    assert result["tilt_error_deg"] <= SUCCESS_TILT_DEG
    assert result["piece1_displacement_mm"] <= SUCCESS_PIECE1_MOVED_MM
    if no_slip:
        assert not result["slipped"]


def test_full_assembly_writes_its_report(tmp_path):
    result = run_assembly(seed=1, out_dir=tmp_path)
    _check_success(result)
    # The pair and the handle are drawn from the seed: seed 1 nests a blank over a tab,
    # and vision saw it so (the kind the controller records, scored against truth).
    assert result["moving_side_kind"] == "blank" and result["vision"]["moving_side_kind_correct"]
    centre = next(p for p in result["phases"] if p["name"] == "centre")
    assert centre["detail"]["standoff_mm"] == pytest.approx(0.762)
    assert result["peak_horizontal_force_n"] <= 3.0
    names = [p["name"] for p in result["phases"]]
    for phase in ("pick", "tilt", "lower", "edge1", "edge2", "edges34", "push_in", "tilt_back", "release"):
        assert phase in names
    events = {e["name"] for e in result["events"]}
    assert {"end_of_raw_positioning", "edge1", "edge3", "edge4"} <= events
    # The calibration the controller did itself, scored against the cell's true camera.
    cal = result["calibration"]
    assert abs(cal["projection_error_pct"]) < 1.0 and abs(cal["xscale_error_pct"]) < 1.0
    assert cal["offset_error_mm"] < 0.5
    for name in ("result.json", "forces.csv", "piece-1.png", "piece-2.png", "overview.png"):
        assert (tmp_path / name).exists(), name
    saved = json.loads((tmp_path / "result.json").read_text())
    assert saved["success"] is True
    header = (tmp_path / "forces.csv").read_text().splitlines()[0]
    assert header.startswith("time_s,phase,f0_tip_n")


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
def test_the_clearance_reaches_the_controller():
    """--clearance-mm 0.5 cuts the puzzle with 0.5 mm and the controller stands off the
    seam by 0.5 mm when it centres (the drawing carries the clearance; seed 0 nests a
    tab, seed 1 above a blank: both cases run in the fast set)."""
    result = run_assembly(seed=0, clearance_mm=0.5)
    _check_success(result)
    assert result["moving_side_kind"] == "tab" and result["vision"]["moving_side_kind_correct"]
    centre = next(p for p in result["phases"] if p["name"] == "centre")
    assert centre["detail"]["standoff_mm"] == pytest.approx(0.5)


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
def test_same_seed_same_assembly():
    a = run_assembly(seed=2)
    b = run_assembly(seed=2)
    for key in ("position_error_mm", "rotation_error_deg", "peak_force_n", "sim_time_s"):
        assert a[key] == b[key], key


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 4, 5, 6])
def test_more_seeds(seed):
    _check_success(run_assembly(seed=seed))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_three_degree_vision_error_is_tolerated(seed):
    """The paper's experiment (eq. 25): nesting succeeded at 3 degrees."""
    _check_success(run_assembly(seed=seed, rot_error_deg=3.0))


@pytest.mark.slow
def test_retries_find_the_concavity_after_a_translation_error():
    """4 mm off to the side: the first edge searches come up empty, and the retries' lateral
    search of the approach finds the concavity (the paper's proposed recovery, extended).
    The failed searches slide on Piece 1 and may nudge it past the slip monitor's 0.2 mm,
    so slip is allowed here; the success criterion's 1 mm still holds."""
    result = run_assembly(seed=1, trans_error_mm=4.0)
    _check_success(result, no_slip=False)
    assert any(e["name"].startswith("retry_") for e in result["events"])


def test_assemble_command_rejects_an_impossible_configuration():
    from typer.testing import CliRunner

    from jigsawbot.cli import app

    out = CliRunner().invoke(app, ["assemble", "--clearance-mm", "-1"])
    assert out.exit_code != 0
    assert "Invalid value for '--clearance-mm': -1 is out of range, must be >= 0" in out.output


def test_command_line_prints_one_line_and_exits_non_zero():
    import subprocess
    import sys

    code = "import sys; from jigsawbot.cli import main; sys.argv[0] = 'jigsawbot'; main()"
    out = subprocess.run([sys.executable, "-c", code, "assemble", "--grid", "0x3"], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().startswith("error: --grid 0x3: a puzzle of 2 to 100 pieces")
    assert "Traceback" not in out.stderr
