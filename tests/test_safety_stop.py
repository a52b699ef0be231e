"""The protective stop, tested by fault injection. No ordinary run reaches it (peaks stay
below 3 N), so the faults are made: a sudden 20 N spike, a NaN stream and a frozen stream
during the guarded lowering of seed 1 (which starts at 37.5 s of simulated time), and a
fixed block in the path the piece is carried along. In each case the arm stops, backs
off, the run reports why, and its files are complete."""

import json

import numpy as np
import pytest

from jigsawbot.experiments.faults import SensorFault
from jigsawbot.experiments.run import run_assembly

LOWERING_S = 38.0  # seed 1: pick at 31.6 s, approach 35.5 s, lowering onto Piece 1 from 37.5 s


def _check_stopped(result: dict, out, reasons: set[str]) -> None:
    assert not result["success"]
    assert result["failure_reason"] in reasons, (result["failure_reason"], result.get("message"))
    reason = result["failure_reason"]
    assert "protective stop" in result["message"]
    saved = json.loads((out / "result.json").read_text())
    assert saved["failure_reason"] == reason
    for name in ("forces.csv", "overview.png", "force_history.png"):
        assert (out / name).exists(), name
    rows = (out / "forces.csv").read_text().splitlines()
    last_t = float(rows[-1].split(",")[0])
    assert last_t > LOWERING_S  # the history runs through the stop and the back-off
    # Nothing was pushed: the stationary piece stayed where it lay.
    assert result["piece1_displacement_mm"] < 0.2


def test_a_force_spike_stops_the_arm(tmp_path):
    result = run_assembly(seed=1, out_dir=tmp_path, sensor_fault=SensorFault("spike", LOWERING_S))
    # A 20 N push on the pitch channel is horizontal: the filtered force passes the 3 N
    # magnet envelope a few ticks before it would pass the 15 N total limit.
    _check_stopped(result, tmp_path, {"horizontal_force_limit", "force_limit"})


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["nan", "frozen"])
def test_a_dead_sensor_stream_stops_the_arm(tmp_path, kind):
    result = run_assembly(seed=1, out_dir=tmp_path, sensor_fault=SensorFault(kind, LOWERING_S))
    _check_stopped(result, tmp_path, {"sensor_fault"})


def _block_in_the_carry_path(seed: int) -> tuple[float, float, float, float, float]:
    """Fault injection, set up from the truth: a fixed 8 mm x 8 mm block, 45 mm tall (above
    the carried piece, below the fingers' scan height), on the straight line from the
    moving piece to the stationary one, at least 8 mm clear of both outlines."""
    import shapely

    from jigsawbot.experiments.run import build_two_piece_cell
    from jigsawbot.sim import Truth

    cell = build_two_piece_cell(seed)
    truth = Truth(cell)
    a, b = truth.piece2world(truth.moving), truth.piece2world(truth.stationary)
    outlines = [truth.outline_world(n) for n in cell.piece_names]
    cell.close()
    for s in np.linspace(0.2, 0.8, 61):
        x, y = a.x + s * (b.x - a.x), a.y + s * (b.y - a.y)
        if all(o.distance(shapely.Point(x, y)) > 0.012 for o in outlines):
            return (x, y, 0.004, 0.004, 0.045)
    raise AssertionError("no room for the block between the pieces")


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
def test_an_obstacle_in_the_carry_path_stops_the_arm(tmp_path):
    block = _block_in_the_carry_path(1)
    result = run_assembly(seed=1, out_dir=tmp_path, obstacles=[block])
    assert not result["success"]
    assert result["failure_reason"] in {"horizontal_force_limit", "force_limit"}, (result["failure_reason"], result.get("message"))
    assert "protective stop" in result["message"]
    saved = json.loads((tmp_path / "result.json").read_text())
    assert saved["failure_reason"] == result["failure_reason"]
    for name in ("forces.csv", "overview.png", "force_history.png"):
        assert (tmp_path / name).exists(), name
    assert result["piece1_displacement_mm"] < 0.2  # the stationary piece was never touched


@pytest.mark.slow
def test_a_lost_grasp_stops_the_arm(tmp_path):
    """The fingers let go while the piece is carried (the cell drives them open at 36.0 s,
    during the approach, before the tilt): the watch on the grasp sees the opening leave the
    handle's diameter and the arm stops, as a protective stop, within a few ticks."""
    from jigsawbot.experiments.faults import GraspFault

    result = run_assembly(seed=1, out_dir=tmp_path, grasp_fault=GraspFault(36.0))
    assert not result["success"]
    assert result["failure_reason"] == "grasp_lost", (result["failure_reason"], result.get("message"))
    assert "protective stop" in result["message"] and "off the handle" in result["message"]
    rows = (tmp_path / "forces.csv").read_text().splitlines()[1:]
    times = [float(r.split(",")[0]) for r in rows]
    assert 36.0 < times[-1] < 37.5  # stopped, backed off and retreated before the nominal lowering
    assert json.loads((tmp_path / "result.json").read_text())["failure_reason"] == "grasp_lost"
