"""The force-history reader and plot (Fig. 7 / 8) on a synthetic run folder, and the
errors for missing or malformed files."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from jigsawbot.assembly.motion import ForceHistory
from jigsawbot.errors import JigsawbotError
from jigsawbot.experiments.errors import RunDataError
from jigsawbot.experiments.forces import draw_run, load_run, phases_from_forces, read_forces, read_run_log

PHASES = (("raw positioning", 0.0, 4.0), ("transition", 4.0, 9.0), ("fine assembly", 9.0, 12.0))


def _write_run(folder, result=True):
    folder.mkdir(parents=True, exist_ok=True)
    t = np.arange(0.0, 12.0, 0.01)
    with (folder / "forces.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(ForceHistory.COLUMNS)
        for ti in t:
            phase = next(name for name, a, b in PHASES if a <= ti < b)
            tip = 2.0 * np.exp(-((ti - 3.8) ** 2)) - 1.5 * np.exp(-((ti - 6.0) ** 2) * 4)
            w.writerow([ti, phase, tip, 0.3 * tip, 0.1, tip * 0.9, -0.3 * tip, -0.1, 0.1, 0.2, 0.05 - 0.001 * ti, 0.0, 0.5, 0.0])
    if result:
        (folder / "result.json").write_text(json.dumps({
            "success": True,
            "phases": [{"name": n, "start_s": a, "end_s": b, "outcome": "ok"} for n, a, b in PHASES],
            "events": [{"name": "end of raw positioning", "time_s": 4.0}, {"name": "edge 1", "time_s": 6.0},
                       {"name": "edge 3", "time_s": 7.5}, {"name": "edge 4", "time_s": 8.5}],
        }))
    return folder


def test_read_and_draw_synthetic_run(tmp_path):
    run = _write_run(tmp_path / "run")
    data, log = load_run(run)
    assert len(data) == 1200 and data.fingers_n.shape == (1200, 2, 3) and data.pose.shape == (1200, 6)
    assert data.fingers_n[0, 1, 2] == -0.1 and data.pose[0, 4] == 0.5
    assert [p.name for p in log.phases] == [p[0] for p in PHASES]
    assert [e.name for e in log.events][1] == "edge 1"
    png = draw_run(run)
    assert png == run / "force_history.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 20_000


def test_phases_inferred_without_result_json(tmp_path):
    run = _write_run(tmp_path / "run", result=False)
    data, log = load_run(run)
    assert [p.name for p in log.phases] == [p[0] for p in PHASES]
    assert log.phases[1].start_s == pytest.approx(4.0) and log.events == ()
    assert [p.name for p in phases_from_forces(data)] == [p.name for p in log.phases]
    out = draw_run(run, tmp_path / "elsewhere" / "f.png")
    assert out.exists()


def test_cli_forces(tmp_path):
    from jigsawbot.cli import app

    run = _write_run(tmp_path / "run")
    res = CliRunner().invoke(app, ["forces", str(run), "--out", str(tmp_path / "fig8.png")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "fig8.png").exists()


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(RunDataError, match="not a folder"):
        load_run(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RunDataError, match="forces.csv: no such file"):
        load_run(tmp_path / "empty")
    bad = tmp_path / "forces.csv"
    bad.write_text("")
    with pytest.raises(RunDataError, match="empty file"):
        read_forces(bad)
    bad.write_text("time_s,phase,f0_tip_n\n0,raw,1\n")
    with pytest.raises(RunDataError, match="missing column.*f0_side_n"):
        read_forces(bad)
    header = ",".join(ForceHistory.COLUMNS)
    bad.write_text(header + "\n" + "0,raw," + ",".join(["1"] * 12) + "\n0.1,raw,oops," + ",".join(["1"] * 11) + "\n")
    with pytest.raises(RunDataError, match="line 3: column f0_tip_n = 'oops'"):
        read_forces(bad)
    bad.write_text(header + "\n")
    with pytest.raises(RunDataError, match="no data rows"):
        read_forces(bad)
    res = tmp_path / "result.json"
    res.write_text("{not json")
    with pytest.raises(RunDataError, match="not valid JSON"):
        read_run_log(res)
    res.write_text(json.dumps({"phases": [{"name": "raw"}]}))
    with pytest.raises(RunDataError, match=r"phases\[0\]"):
        read_run_log(res)
    assert issubclass(RunDataError, JigsawbotError)


def test_force_data_from_rows_is_what_the_csv_reads_back(tmp_path):
    """The run's plot is drawn from the rows in memory (`ForceData.from_rows`); it must be
    the data `jigsawbot forces` later reads from the forces.csv written from them."""
    from jigsawbot.experiments.forces import ForceData
    from jigsawbot.experiments.outputs import RunWriter
    from jigsawbot.hardware import ArmPose

    rng = np.random.default_rng(3)
    history = ForceHistory()
    for i in range(50):
        pose = ArmPose(*rng.normal(size=6).tolist())
        history.append(i * 0.005 + 1e-9 * rng.random(), "phase" if i < 20 else "other", rng.normal(size=(2, 3)) / 3, pose)
    RunWriter(tmp_path).csv("forces.csv", ForceHistory.COLUMNS, history.rows)
    a, b = ForceData.from_rows(history.rows), read_forces(tmp_path / "forces.csv")
    assert a.phase == b.phase
    for name in ("time_s", "fingers_n", "pose"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    with pytest.raises(RunDataError, match="no force reading"):
        ForceData.from_rows([])
