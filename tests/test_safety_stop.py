"""The protective stop, tested by fault injection. No ordinary run reaches it (peaks stay
below 3 N), so the faults are made: a sudden 20 N spike, a NaN stream and a frozen stream
during the guarded lowering of seed 1 (which starts at 37.5 s of simulated time). In
each case the arm stops, backs off, the run reports why, and its files are complete."""

import json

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
