"""The same seed gives the same run on the pinned versions (requirements.lock): the
two-piece seed 1, run now, reproduces its committed row of docs/results/no-error-50 to
the last digit (every result field but the wall times, compared as trials.csv writes them, and the
`extra` column's values but its timings)."""

import csv
import json
from pathlib import Path

import pytest

from jigsawbot.experiments.grid import TrialSpec
from jigsawbot.experiments.trial import run_assembly_trial
from jigsawbot.experiments.triallog import RESULT_FIELDS, make_row

TRIALS = Path(__file__).resolve().parents[1] / "docs" / "results" / "no-error-50" / "trials.csv"
TIMINGS = {"wall_time_s"}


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
def test_seed_1_reproduces_the_committed_row():
    rows = {r["seed"]: r for r in csv.DictReader(TRIALS.open(encoding="utf-8"))}
    committed = rows["1"]
    spec = TrialSpec(rot_error_deg=0.0, trans_error_mm=0.0, clearance_mm=None, trial=1, seed=1)
    assert committed["key"] == spec.key
    now = make_row(spec, "ok", result=run_assembly_trial(spec))
    for field in RESULT_FIELDS:
        if field not in TIMINGS:
            assert str(now[field]) == committed[field], f"{field}: now {now[field]!r}, committed {committed[field]!r}"
    _same(json.loads(now["extra"]), json.loads(committed["extra"]))
