"""The same seed gives the same run on the pinned versions (requirements.lock): the
two-piece seed 1, run now, reproduces its committed row of docs/results/no-error-50 to
the last digit (every result field but the wall times, compared as trials.csv writes them, and the
`extra` column's values but its timings) on a processor like the one that made the row
(its `versions.cpu` in sweep.json: the same model and SIMD extensions). On another
processor MuJoCo's and numpy's SIMD paths change the last digits (measured: 0.0578724 mm
against 0.0578835 mm for seed 1's position error), so there the outcome must be the same
and every number within 1 %, and the exact comparison is skipped, saying why."""

import csv
import json
from pathlib import Path

import pytest

from jigsawbot.experiments.provenance import cpu

from jigsawbot.experiments.grid import TrialSpec
from jigsawbot.experiments.trial import run_assembly_trial
from jigsawbot.experiments.triallog import RESULT_FIELDS, make_row

TRIALS = Path(__file__).resolve().parents[1] / "docs" / "results" / "no-error-50" / "trials.csv"
SWEEP = TRIALS.with_name("sweep.json")
TIMINGS = {"wall_time_s"}


def _close(now, committed, where="extra"):
    """`_same` within 1 % for numbers (and 1e-9 absolute for values near zero)."""
    if isinstance(committed, dict):
        for k, v in committed.items():
            if "wall" not in k and not k.endswith("_unix"):
                _close(now[k], v, f"{where}.{k}")
    elif isinstance(committed, list):
        assert len(now) == len(committed), where
        for i, (a, b) in enumerate(zip(now, committed)):
            _close(a, b, f"{where}[{i}]")
    elif isinstance(committed, float) and not isinstance(now, bool):
        assert now == pytest.approx(committed, rel=1e-2, abs=1e-9), where
    else:
        assert now == committed, where


@pytest.fixture(scope="module")
def seed_1():
    rows = {r["seed"]: r for r in csv.DictReader(TRIALS.open(encoding="utf-8"))}
    committed = rows["1"]
    spec = TrialSpec(rot_error_deg=0.0, trans_error_mm=0.0, clearance_mm=None, trial=1, seed=1)
    assert committed["key"] == spec.key
    return make_row(spec, "ok", result=run_assembly_trial(spec)), committed


def _committed_cpu():
    runs = json.loads(SWEEP.read_text(encoding="utf-8"))["invocations"]
    return runs[-1]["versions"].get("cpu")


def _same(now, committed, where="extra"):
    """Every value the committed row holds is there now, equal; keys added since (a new
    diagnostic) are not compared, and neither are wall-clock timings."""
    if isinstance(committed, dict):
        assert isinstance(now, dict), where
        for k, v in committed.items():
            if "wall" not in k and not k.endswith("_unix"):
                assert k in now, f"{where}.{k} missing now"
                _same(now[k], v, f"{where}.{k}")
    elif isinstance(committed, list):
        assert isinstance(now, list) and len(now) == len(committed), where
        for i, (a, b) in enumerate(zip(now, committed)):
            _same(a, b, f"{where}[{i}]")
    else:
        assert now == committed, f"{where}: now {now!r}, committed {committed!r}"


@pytest.mark.slow
def test_seed_1_has_the_committed_outcome_on_any_processor(seed_1):
    now, committed = seed_1
    for field in ("status", "success", "failure_reason", "elbow_hit", "slipped"):
        assert str(now[field]) == committed[field], field
    for field in ("position_error_mm", "rotation_error_deg", "peak_horizontal_force_n", "sim_time_s"):
        assert float(now[field]) == pytest.approx(float(committed[field]), rel=1e-2), field
    _close(json.loads(now["extra"]), json.loads(committed["extra"]))


@pytest.mark.slow
def test_seed_1_reproduces_the_committed_row(seed_1):
    made_on = _committed_cpu()
    if made_on != cpu():
        pytest.skip(f"the committed row was made on another processor ({made_on}); this one is {cpu()}: "
                    "the last digits differ there (the outcome is checked above)")
    now, committed = seed_1
    for field in RESULT_FIELDS:
        if field not in TIMINGS and field in committed:  # a field added since the row was made is not compared
            assert str(now[field]) == committed[field], f"{field}: now {now[field]!r}, committed {committed[field]!r}"
    _same(json.loads(now["extra"]), json.loads(committed["extra"]))
