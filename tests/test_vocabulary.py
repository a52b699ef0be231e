"""The controller's names are StrEnums whose values are the strings the run files hold:
they write as those strings, compare equal to them, and every reason and strategy in the
committed results reads back as a member."""

import csv
import json
from pathlib import Path

from jigsawbot.assembly.vocabulary import FailureReason, Phase, Strategy

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"


def test_members_write_and_compare_as_their_strings(tmp_path):
    assert json.dumps({"r": FailureReason.EDGE2_NOT_FOUND, "s": Strategy.L_POCKET}) == '{"r": "edge2_not_found", "s": "l_pocket"}'
    assert f"{Phase.BACK_TO_EDGE1}" == "back_to_edge1" and Phase("push_in") is Phase.PUSH_IN
    with open(tmp_path / "f.csv", "w", newline="") as f:
        csv.writer(f).writerow([Phase.TILT_BACK, FailureReason.GRASP_LOST])
    assert (tmp_path / "f.csv").read_text().strip() == "tilt_back,grasp_lost"


def test_the_committed_results_read_back_as_members():
    reasons, strategies = set(), set()
    for path in RESULTS.rglob("*.json*"):
        for line in path.read_text().splitlines() if path.suffix == ".jsonl" else [path.read_text()]:
            stack = [json.loads(line)] if line.strip() else []
            while stack:
                o = stack.pop()
                if isinstance(o, dict):
                    if isinstance(o.get("strategy"), str):
                        strategies.add(o["strategy"])
                    if isinstance(o.get("failure_reason"), str) and ":" not in o["failure_reason"] and " " not in o["failure_reason"]:
                        reasons.add(o["failure_reason"])
                    stack += list(o.values())
                elif isinstance(o, list):
                    stack += o
    for path in RESULTS.rglob("trials.csv"):
        with open(path) as f:
            reasons |= {r["failure_reason"] for r in csv.DictReader(f) if r["failure_reason"] and ":" not in r["failure_reason"]}
    assert strategies and reasons  # the files hold some
    assert {Strategy(s) for s in strategies} and {FailureReason(r) for r in reasons}
    assert "edge2_not_found" in reasons
