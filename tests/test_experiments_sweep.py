"""The sweep engine with test doubles of the assembly (tests/_trials.py): resume without
running a trial twice, crashes and exceptions recorded without stopping the sweep, the
summary, plots, report and the CLI."""

import csv
import json
import logging

import pytest
from typer.testing import CliRunner

import _trials
from jigsawbot.experiments import trial as trial_module
from jigsawbot.experiments.errors import RunDataError, SweepError, TrialUnavailable
from jigsawbot.experiments.report import write_report
from jigsawbot.experiments.summary import measured_tolerance, predicted_tolerance_deg, read_summary, write_summary
from jigsawbot.experiments.sweep import (
    CSV_FIELDS,
    Grid,
    TrialLog,
    TrialSpec,
    execute_trial,
    run_sweep,
)
from jigsawbot.experiments.lock import folder_lock as _folder_lock

EXPERIMENT = "tests/_trials test doubles"  # one experiment name for the doubles a test switches between

ROT = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)


def _rows(out):
    with (out / "trials.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _calls(calls_dir):
    return {p.name: len(p.read_text().splitlines()) for p in calls_dir.iterdir()}


@pytest.fixture
def calls(tmp_path, monkeypatch):
    d = tmp_path / "calls"
    d.mkdir()
    monkeypatch.setenv("JIGSAWBOT_TEST_CALLS", str(d))
    return d


def test_resume_runs_each_trial_once(tmp_path, calls):
    out = tmp_path / "sweep"
    first = run_sweep(Grid(ROT, (0.0, 1.0), trials=2), _trials.counting_trial, out, workers=2, progress=False)
    assert (first.ran, first.skipped) == (24, 0)
    # Extend the grid (more seeds): only the new trials run.
    second = run_sweep(Grid(ROT, (0.0, 1.0), trials=3), _trials.counting_trial, out, workers=2, progress=False)
    assert (second.ran, second.skipped, second.total) == (12, 24, 36)
    third = run_sweep(Grid(ROT, (0.0, 1.0), trials=3), _trials.counting_trial, out, workers=2, progress=False)
    assert third.ran == 0
    rows = _rows(out)
    assert len(rows) == 36 and len({r["key"] for r in rows}) == 36
    assert set(_calls(calls).values()) == {1} and len(_calls(calls)) == 36
    assert list(rows[0]) == list(CSV_FIELDS)
    for r in rows:
        assert r["status"] == "ok" and r["success"] in ("True", "False")
        assert float(r["runner_wall_time_s"]) >= 0 and r["peak_force_n"] and r["pid"]
        assert json.loads(r["extra"])["phases"][0]["name"] == "raw"
    meta = json.loads((out / "sweep.json").read_text())
    assert [i["ran"] for i in meta["invocations"]] == [24, 12, 0]


def test_interrupted_sweep_loses_nothing(tmp_path, calls):
    out = tmp_path / "sweep"
    grid = Grid(ROT, trials=2)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(grid, _trials.interrupting_trial, out, workers=0, progress=False, experiment=EXPERIMENT)
    done = _rows(out)
    assert [r["rot_error_deg"] for r in done] == ["0.0", "1.0", "2.0"]  # rows before the Ctrl-C
    assert json.loads((out / "sweep.json").read_text())["invocations"][0]["interrupted"] is True
    # A sweep killed mid-write leaves a partial line: it is dropped, not glued to.
    with (out / "trials.csv").open("a") as f:
        f.write("rot=9;trans=0;clr=default;seed=0,9.0,0.0,,0,0,o")
    result = run_sweep(grid, _trials.counting_trial, out, workers=2, progress=False, experiment=EXPERIMENT)
    assert result.ran == 12 - 3
    rows = _rows(out)
    assert len(rows) == 12 and len({r["key"] for r in rows}) == 12
    assert set(_calls(calls).values()) == {1}


def test_crashes_are_recorded_and_the_sweep_completes(tmp_path):
    out = tmp_path / "sweep"
    grid = Grid(ROT, trials=3)
    result = run_sweep(grid, _trials.exiting_trial, out, workers=2, progress=False, experiment=EXPERIMENT)
    write_summary(out, plots=False)
    rows = {(float(r["rot_error_deg"]), int(r["seed"])): r for r in _rows(out)}
    assert len(rows) == grid.n_trials == result.ran
    killed = rows[(1.0, 1)]
    assert killed["status"] == "crashed" and "worker process died" in killed["error"] and "13" in killed["error"]
    for seed in range(3):
        raised = rows[(2.0, seed)]
        assert raised["status"] == "crashed" and f"RuntimeError: injected failure at seed {seed}" in raised["error"]
    others = [r for k, r in rows.items() if k != (1.0, 1) and k[0] != 2.0]
    assert all(r["status"] == "ok" for r in others)
    assert result.crashed == 4
    cells = {c["rot_error_deg"]: c for c in read_summary(out)[0]}
    assert cells[2.0]["crashed"] == 3 and cells[2.0]["successes"] == 0 and cells[2.0]["n"] == 3
    assert cells[1.0]["crashed"] == 1 and cells[1.0]["n"] == 3
    assert cells[2.0]["failure_reasons"] == "crashed:3"
    # --retry-crashed runs them again; the new rows replace the old in the summary.
    again = run_sweep(grid, _trials.threshold_trial, out, workers=1, progress=False, retry_crashed=True,
                      experiment=EXPERIMENT)
    assert again.ran == 4 and again.crashed == 0
    assert len(_rows(out)) == grid.n_trials + 4  # the log keeps the crashed rows ...
    write_summary(out, plots=False)
    assert read_summary(out)[1]["trials"] == grid.n_trials  # ... the summary counts each key once
    cells = {c["rot_error_deg"]: c for c in read_summary(out)[0]}
    assert cells[2.0]["crashed"] == 0 and cells[2.0]["n"] == 3


def test_time_limit_and_bad_results_are_crashes(tmp_path):
    spec = TrialSpec(3.0, 0.0, None, 0, 0)
    row = execute_trial(_trials.sleeping_trial, spec, timeout_s=0.3)
    assert row["status"] == "crashed" and "TrialTimeout" in row["error"]
    assert row["runner_wall_time_s"] < 5.0
    row = execute_trial(_trials.not_a_dict_trial, spec)
    assert row["status"] == "crashed" and "expected a dict" in row["error"]


def test_busy_folder_is_refused(tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    with _folder_lock(out):
        with pytest.raises(SweepError, match="another sweep"):
            run_sweep(Grid((0.0,), trials=1), _trials.threshold_trial, out, workers=0, progress=False)


def test_summary_plots_and_report(tmp_path):
    out = tmp_path / "sweep"
    rot = tuple(0.5 * i for i in range(13))
    run_sweep(Grid(rot, (0.0, 1.0), trials=6), _trials.threshold_trial, out, workers=2, progress=False,
              command="jigsawbot sweep --rot-errors 0:6:0.5 --trans-errors 0,1 --trials 6")
    write_summary(out)
    for name in ("summary.csv", "summary.json", "success_vs_rotation.png", "success_map.png", "forces_and_slip.png"):
        assert (out / name).stat().st_size > 1000 or name.endswith(".csv"), name
    with (out / "summary.csv").open(newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 26
    cells, meta = read_summary(out)
    by = {(c["rot_error_deg"], c["trans_error_mm"]): c for c in cells}
    c0 = by[(0.0, 0.0)]
    assert (c0["n"], c0["successes"], c0["rate"]) == (6, 6, 1.0)
    assert c0["wilson_low"] == pytest.approx(0.6097, abs=1e-4) and c0["wilson_high"] == 1.0
    assert by[(6.0, 0.0)]["rate"] == 0.0
    assert by[(3.0, 0.0)]["removal_known"] == 6 and by[(3.0, 0.0)]["removals"] == 3  # even seeds
    assert by[(0.0, 0.0)]["removal_known"] == 0 and by[(0.0, 0.0)]["removal_rate"] is None  # nan -> null
    assert 3.0 < meta["measured_tolerance_deg"] < 5.0
    predicted = predicted_tolerance_deg()  # eq. (26)-(27) from jigsawbot.paper, 0.25 in
    if predicted is None:
        assert meta["theoretical_limit_deg"] is None
    else:
        assert meta["theoretical_limit_deg"] == pytest.approx(predicted) and 3.5 < predicted < 4.5
    assert meta["throughput"]["trials_run"] == 156 and meta["throughput"]["trials_per_hour"] > 0

    md, htm = write_report(out, theoretical_limit_deg=4.0)
    text = md.read_text()
    assert "jigsawbot sweep --rot-errors 0:6:0.5 --trans-errors 0,1 --trials 6" in text
    assert "about 4°" in text and "4.00°" in text and "about 50 %" in text and "about 5 N" in text
    assert "trials per hour" in text and "![success_vs_rotation](success_vs_rotation.png)" in text
    assert "at 4.5°, the nearest grid point" in text  # 4.6° is not on this grid
    page = htm.read_text()
    assert page.startswith("<!DOCTYPE html>") and "<table>" in page and "src='success_map.png'" in page


def test_measured_tolerance_interpolates_the_last_crossing():
    def cell(rot, rate):
        return {"rot_error_deg": rot, "trans_error_mm": 0.0, "clearance_mm": None, "rate": rate}

    assert measured_tolerance([cell(0, 1.0), cell(1, 0.0), cell(2, 1.0), cell(3, 0.75), cell(4, 0.25)]) == pytest.approx(3.5)
    assert measured_tolerance([cell(0, 1.0), cell(1, 0.6)]) is None
    assert measured_tolerance([cell(0, 0.2), cell(1, 0.0)]) == 0


def test_summary_needs_trials(tmp_path):
    with pytest.raises(RunDataError, match="no such file"):
        write_summary(tmp_path)
    (tmp_path / "trials.csv").write_text("a,b\n1,2\n")
    with pytest.raises(RunDataError, match="not a trials file"):
        TrialLog(tmp_path / "trials.csv")


def test_assembly_trial_calls_the_runner(monkeypatch, tmp_path):
    monkeypatch.setattr(trial_module, "RUNNER_MODULE", "_trials")
    spec = TrialSpec(1.5, 0.5, 0.762, 2, 7, run_dir=str(tmp_path))
    out = trial_module.run_assembly_trial(spec)
    assert out == {"success": True, "seed_seen": 7, "clearance_seen": 0.762, "out_dir_seen": str(tmp_path),
                   "progress_level_seen": logging.DEBUG}  # a trial's progress lines: under -v only
    assert trial_module.run_assembly_trial(TrialSpec(1.5, 0.5, None, 2, 7))["clearance_seen"] == 0.762  # runner's default
    monkeypatch.setattr(trial_module, "RUNNER_MODULE", "jigsawbot.experiments._no_such_runner")
    with pytest.raises(TrialUnavailable, match="cannot be imported"):
        trial_module.run_assembly_trial(spec)


def test_cli_sweep_and_report(tmp_path, monkeypatch):
    from jigsawbot.cli import app

    runner = CliRunner()
    out = tmp_path / "sweep"
    args = ["sweep", "--rot-errors", "0:6:1", "--trans-errors", "0,1", "--trials", "2", "--out", str(out),
            "--workers", "2", "--trial", "_trials:threshold_trial", "--no-progress", "--seed-base", "5"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout.strip().splitlines()[-1])["ran"] == 28
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["command"].startswith("jigsawbot sweep --rot-errors 0:6:1 --trans-errors 0,1")
    assert meta["grid"]["seed_base"] == 5
    res = runner.invoke(app, ["report", str(out)])
    assert res.exit_code == 0, res.output
    assert (out / "report.md").exists() and (out / "report.html").exists()
    # The default trial function refuses to start while the runner does not exist.
    monkeypatch.setattr(trial_module, "RUNNER_MODULE", "jigsawbot.experiments._no_such_runner")
    res = runner.invoke(app, ["sweep", "--rot-errors", "0", "--trials", "1", "--out", str(tmp_path / "x")])
    assert isinstance(res.exception, TrialUnavailable)
    assert not (tmp_path / "x" / "trials.csv").exists()


def test_puzzle_trial_maps_the_whole_puzzle_to_the_trial_fields(monkeypatch, tmp_path):
    """`sweep --grid`: each trial a whole puzzle; its worst piece, worst push and slips
    fill the trials.csv fields, the pieces go to `extra` compactly."""
    import pickle

    import jigsawbot.experiments.puzzle_run as puzzle_run

    seen = {}

    def fake_run_puzzle(rows, cols, **kw):
        seen.update(rows=rows, cols=cols, **kw)
        return {"grid": f"{rows}x{cols}", "success": False, "failure_reason": "1 piece(s) not placed in tolerance: edge2_not_found",
                "max_position_error_mm": 0.4, "max_rotation_error_deg": 0.2, "max_tilt_error_deg": 0.1,
                "max_neighbour_displacement_mm": 0.3, "slips": 2, "peak_horizontal_force_n": 1.5, "sim_time_s": 300.0,
                "wall_time_s": 40.0, "pieces_total": 4, "pieces_placed": 3, "pieces_in_tolerance": 3, "layout_correct": True,
                "per_piece": [{"slot": [0, 0], "id": 0, "success": True, "logs": ["big"], "plan": {"x": 1}}]}

    monkeypatch.setattr(puzzle_run, "run_puzzle", fake_run_puzzle)
    fn = pickle.loads(pickle.dumps(trial_module.PuzzleTrial(2, 2, cut="wavy")))  # workers take it
    out = fn(TrialSpec(2.0, 1.0, None, 0, 7, run_dir=str(tmp_path)))
    assert seen == {"rows": 2, "cols": 2, "seed": 7, "rot_error_deg": 2.0, "trans_error_mm": 1.0, "out_dir": str(tmp_path),
                    "progress_level": logging.DEBUG, "cut": "wavy"}
    assert out["success"] is False and out["slipped"] is True and out["position_error_mm"] == 0.4
    assert out["piece1_displacement_mm"] == 0.3 and out["pieces_in_tolerance"] == 3 and out["cut"] == "wavy"
    assert out["per_piece"][0]["slot"] == [0, 0] and "logs" not in out["per_piece"][0]
    assert "grid=2x2, cut=wavy" in fn.name


def test_cli_sweep_grid_options_are_checked_first(tmp_path):
    from jigsawbot.cli import app

    runner = CliRunner()
    for args, message in ((["--grid", "2x2", "--cut", "zigzag"], "--cut: unknown cut style"),
                          (["--cut", "wavy"], "--cut needs --grid"),
                          (["--grid", "1x1"], "a puzzle of 2 to 100 pieces"),
                          (["--grid", "2x2", "--trial", "_trials:threshold_trial"], "not both")):
        res = runner.invoke(app, ["sweep", "--rot-errors", "0", "--trials", "1", "--out", str(tmp_path / "o"), *args])
        assert res.exit_code != 0 and message in str(res.exception) + res.output, args
        assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_puzzle_sweep_runs_resumes_and_reports(tmp_path):
    """`sweep --grid 2x2` through the real command: whole-puzzle rows in trials.csv, a
    rerun resumes (runs nothing), and `report` reads the folder."""
    import subprocess
    import sys

    out = tmp_path / "sw"
    cmd = [sys.executable, "-c", "from jigsawbot.cli import main; main()", "-q", "sweep", "--rot-errors", "0", "--trials", "1",
           "--grid", "2x2", "--out", str(out), "--workers", "1"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout.strip().splitlines()[-1])["ran"] == 1
    rows = list(csv.DictReader((out / "trials.csv").open()))
    extra = json.loads(rows[0]["extra"])
    assert rows[0]["success"] == "True" and extra["grid"] == "2x2" and extra["pieces_in_tolerance"] == 4
    assert json.loads((out / "sweep.json").read_text())["experiment"].endswith("(grid=2x2, cut=regular)")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and json.loads(r.stdout.strip().splitlines()[-1])["ran"] == 0
    r = subprocess.run([sys.executable, "-c", "from jigsawbot.cli import main; main()", "report", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and (out / "report.md").exists()
    report = (out / "report.md").read_text()
    assert "PuzzleTrial(grid=2x2, cut=regular)" in report
    assert "| 2x2 | regular | 0 | 0 | 1 / 1 | 4 / 4 |" in report


def test_the_report_puts_each_seeds_own_tolerance_beside_its_outcomes():
    from jigsawbot.experiments.report import seed_tolerance_table
    from jigsawbot.experiments.triallog import make_row

    def row(rot, seed, success, tol, elbow=None, removed=None, reason=""):
        r = make_row(TrialSpec(rot, 0.0, None, seed, seed), "ok", result={
            "success": success, "failure_reason": reason, "tolerance_deg": tol, "elbow_hit": elbow,
            "rotation_error_removed": removed, "moving_side_kind": "tab"})
        return {k: str(v) for k, v in r.items()}

    rows = [row(0.0, 0, True, 6.1), row(6.0, 0, True, 6.1, "left", True), row(0.0, 1, True, 7.4),
            row(6.0, 1, False, 7.4, "left", False, "not_seated")]
    table = seed_tolerance_table(rows)
    assert table.header == ("seed", "moving side", "own tolerance (°)", "0°", "6°")
    assert table.rows == [("0", "tab", "6.10", "ok", "ok e"), ("1", "tab", "7.40", "ok", "not_seated e!")]
    assert seed_tolerance_table([{**r, "tolerance_deg": ""} for r in rows]) is None  # an older sweep: no table
