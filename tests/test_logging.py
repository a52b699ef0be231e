"""Progress and diagnostics go through `logging` under `jigsawbot.*`: the library installs
no handler and prints nothing by itself; the command line shows INFO on stderr by default,
`-q` only warnings and errors (no bars), `-v` debugging lines too; a refused command's last
line on stderr is still its one `error: ...` line, and stdout stays the result alone."""

from __future__ import annotations

import json
import logging

import cv2
import numpy as np
import pytest

import _trials
from jigsawbot.experiments.grid import Grid
from jigsawbot.experiments.run import JOB_LOG, job_progress
from jigsawbot.experiments.sweep import run_sweep
from test_vision_cli import _run_main  # the real entry point, its exit code and stderr

SIZE_LINE = "sweep: 3 rotation x 1 translation errors x 1 clearance(s) x 1 seed(s) = 3 trials"


def _jigsawbot_handlers() -> dict[str, list]:
    return {name: list(lg.handlers) for name, lg in logging.root.manager.loggerDict.items()
            if name.split(".")[0] == "jigsawbot" and isinstance(lg, logging.Logger) and lg.handlers}


def _sweep_args(out, *extra) -> list[str]:
    return ["sweep", "--rot-errors", "0:2:1", "--trials", "1", "--out", str(out), "--workers", "0",
            "--trial", "_trials:threshold_trial", *extra]


def test_the_library_prints_nothing_by_itself(tmp_path, capfd, caplog):
    import jigsawbot.cli  # noqa: F401  (every command module imported: none may configure logging)

    assert _jigsawbot_handlers() == {}
    run_sweep(Grid((0.0, 1.0, 2.0), trials=1), _trials.threshold_trial, tmp_path / "a", workers=0)
    job_progress()("scanning the table")
    assert capfd.readouterr() == ("", "")  # not even on the file descriptors
    # ... while the same calls do log, for whoever configures logging:
    caplog.set_level(logging.DEBUG, logger="jigsawbot")
    run_sweep(Grid((0.0, 1.0, 2.0), trials=1), _trials.threshold_trial, tmp_path / "b", workers=0)
    job_progress()("scanning the table")
    job_progress(logging.DEBUG)("a trial's line")
    assert capfd.readouterr() == ("", "")
    said = [(r.name, r.levelno, r.getMessage()) for r in caplog.records]
    assert any(n == "jigsawbot.experiments.sweep" and lv == logging.INFO and m.startswith(SIZE_LINE) for n, lv, m in said), said
    assert sum(n == "jigsawbot.experiments.sweep" and lv == logging.DEBUG and m.startswith("trial rot=") for n, lv, m in said) == 3
    assert (JOB_LOG.name, logging.INFO, "scanning the table") in said
    assert (JOB_LOG.name, logging.DEBUG, "a trial's line") in said


def _main(monkeypatch, capsys, args) -> tuple[int, str, str]:
    from jigsawbot.cli import main

    monkeypatch.setattr("sys.argv", ["jigsawbot", *args])
    with pytest.raises(SystemExit) as done:
        main()
    return (done.value.code, *capsys.readouterr())


def test_quiet_turns_off_the_size_line_and_the_bar(tmp_path, monkeypatch, capsys):
    # (By default both show: tests/test_bad_inputs.py checks the size line.)
    code, out, err = _main(monkeypatch, capsys, ["-q", *_sweep_args(tmp_path / "quiet")])
    assert code == 0 and err == "", err
    assert json.loads(out)["ran"] == 3  # stdout: the result alone
    assert _jigsawbot_handlers() == {}  # the command's handler is gone when it ends


def test_the_cli_formats_by_level(capsys):
    from jigsawbot.cli.app import configure_logging, remove_logging

    configure_logging()
    try:
        JOB_LOG.info("scanning the table")
        logging.getLogger("jigsawbot.cli.vision").warning("the pieces differ in scale")
        logging.getLogger("jigsawbot.cli.solve").debug("hidden at the default level")
    finally:
        remove_logging()
    JOB_LOG.info("not shown: the handler is gone")
    assert capsys.readouterr().err.splitlines() == ["[assemble] scanning the table", "warning: the pieces differ in scale"]


@pytest.mark.parametrize("flag", ["-q", "-v", None])
def test_the_error_is_the_last_line_once(flag, tmp_path, monkeypatch, capsys):
    folder = tmp_path / "one"
    folder.mkdir()
    cv2.imwrite(str(folder / "blank.png"), np.full((120, 120), 190, np.uint8))  # readable, no piece in it
    code, err = _run_main(monkeypatch, capsys, [*([flag] if flag else []), "solve", str(folder), "--workers", "1"])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and "Traceback" not in err, err
    assert lines[-1].startswith("error: found 0 whole piece(s)") and "needs at least 2" in lines[-1], err
    assert sum(ln.startswith("error:") for ln in lines) == 1, err
    if flag == "-q":
        assert len(lines) == 1, err  # the error alone
    else:
        assert lines[0].startswith("solve: 1 image file(s)"), err
    assert any(ln.startswith("debug:") for ln in lines) == (flag == "-v"), err


def test_verbose_and_quiet_together_are_refused(tmp_path, monkeypatch, capsys):
    code, err = _run_main(monkeypatch, capsys, ["-v", "-q", "puzzle", "--out", str(tmp_path / "p")])
    assert code == 2 and err.strip().splitlines()[-1] == "Error: Invalid value for '--quiet': give -v or -q, not both", err
    assert not (tmp_path / "p").exists()


@pytest.mark.slow
def test_scan_shows_the_jobs_lines_except_under_json(tmp_path, monkeypatch, capsys):
    code, out, err = _main(monkeypatch, capsys, ["scan", "--seed", "0", "--out", str(tmp_path / "a")])
    assert code == 0, err
    assert err.splitlines()[:2] == ["[assemble] calibrating the camera", "[assemble] scanning the table"], err
    code, out, err = _main(monkeypatch, capsys, ["scan", "--seed", "0", "--out", str(tmp_path / "b"), "--json"])
    assert err == "" and json.loads(out)["seed"] == 0, err  # as before: --json alone says nothing on stderr
    code, out, err = _main(monkeypatch, capsys, ["-v", "scan", "--seed", "0", "--out", str(tmp_path / "c"), "--json"])
    assert "debug: [jigsawbot.assembly] calibrating the camera" in err.splitlines(), err
    assert json.loads(out)["seed"] == 0

