"""`solve`, `match`, `assemble`, `forces` and `report` through the real `jigsawbot` command:
no crash, no hang, no orphan, no wrong success and no lost row. Each case checks the exit
status, that no traceback appears, the last line of stderr and, where the case is about
data, the files on disk. Hangs and orphans fail by a bounded wait (a subprocess timeout,
a deadline for the processes of the command's session to end)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from test_bad_inputs import COMMAND, SRC, TESTS, _session, _wait_for, assert_refused, jigsawbot, last_line, poison  # noqa: F401

PHOTOS = TESTS.parent / ".." / "shared" / "data" / "real-pieces-100" / "photos"
needs_photos = pytest.mark.skipif(not PHOTOS.is_dir(), reason="../shared/data/real-pieces-100 not present")
BAD = os.fsdecode(b"bad\xff\xfe.jpeg")  # a file name that is not valid UTF-8


def photos(folder: Path, numbers, names=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for k, n in enumerate(numbers):
        shutil.copyfile(PHOTOS / f"{n}.jpeg", folder / (names[k] if names else f"{n}.jpeg"))
    return folder


def popen(*args, cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), str(TESTS)]))
    return subprocess.Popen([*COMMAND, *map(str, args)], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _cmdline(pid: int) -> str:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace")
    except OSError:
        return ""


def pool_workers(sid: int) -> list[int]:
    """The worker processes of the command started in session `sid`."""
    return [p for p in _session(sid) if p != sid and "spawn_main" in _cmdline(p) and "resource_tracker" not in _cmdline(p)]


def finish(proc: subprocess.Popen, timeout: float = 60) -> str:
    """The stderr of a command that must end by itself within `timeout` s, and whose
    session must then hold no process within 10 s; both bounded."""
    try:
        _, err = proc.communicate(timeout=timeout)
        _wait_for(lambda: not _session(proc.pid), 10, "the command's processes to exit")
    finally:
        for pid in _session(proc.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
    return err


# --- 1: names that are not UTF-8 ------------------------------------------------------------


@needs_photos
def test_a_file_name_that_is_not_utf8_is_read_and_written(tmp_path):
    e = photos(tmp_path / "e", [2, 3], ["ok.jpeg", BAD])
    res = jigsawbot("solve", e, "--json", "--out", tmp_path / "o", cwd=tmp_path, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    data = json.loads(res.stdout)
    assert sorted(p["id"] for p in data["pieces"]) == ["bad\\xff\\xfe", "ok"]
    assert data["rejected"] == []
    out = tmp_path / os.fsdecode(b"out\xff")
    overlay = out / os.fsdecode(b"bad\xff.png")
    res = jigsawbot("match", e / BAD, e / "ok.jpeg", "--overlay", overlay, cwd=tmp_path, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr and "best:" in res.stdout
    assert overlay.read_bytes().startswith(b"\x89PNG")
    assert os.listdir(os.fsencode(out)) == [b"bad\xff.png"]  # and no temporary file beside it


# --- 2, 3: a worker that dies, a parent that is killed --------------------------------------


@needs_photos
def test_a_dead_worker_ends_solve_with_one_line_and_reaps_the_rest(tmp_path):
    d = photos(tmp_path / "d30", range(1, 31))
    proc = popen("solve", d, "--workers", "2", "--out", tmp_path / "o", cwd=tmp_path)
    try:
        workers = _wait_for(lambda: len(pool_workers(proc.pid)) == 2 and pool_workers(proc.pid), 60, "two workers")
        time.sleep(1.0)  # both at work on a photo
        os.kill(workers[0], signal.SIGKILL)  # as the out-of-memory killer does
    finally:
        err = finish(proc)
    assert proc.returncode == 2, err
    assert "Traceback" not in err
    line = last_line(err)
    assert line.startswith("error: the worker process reading ") and ".jpeg died, exit code -9" in line, err
    assert "solution.json is not from this run" in line
    assert not (tmp_path / "o" / "solution.json").exists()


@needs_photos
def test_workers_exit_when_solve_is_killed_outright(tmp_path):
    d = photos(tmp_path / "d30", range(1, 31))
    proc = popen("solve", d, "--workers", "2", "--out", tmp_path / "o", cwd=tmp_path)
    try:
        _wait_for(lambda: len(pool_workers(proc.pid)) == 2, 60, "two workers")
        proc.kill()
        proc.wait(timeout=10)
        # Re-parented workers notice within about a second; the resource tracker follows.
        _wait_for(lambda: not _session(proc.pid), 10, "the workers of the killed solve to exit")
    finally:
        for pid in _session(proc.pid):
            os.kill(pid, signal.SIGKILL)


# --- 4: interrupts --------------------------------------------------------------------------


@pytest.mark.slow
@needs_photos
@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("workers", [1, 2])
def test_an_interrupted_solve_says_so_and_reaps_its_workers(tmp_path, sig, code, workers):
    d = photos(tmp_path / "d30", range(1, 31))
    proc = popen("solve", d, "--workers", workers, "--out", tmp_path / "o", cwd=tmp_path)
    try:
        if workers > 1:
            _wait_for(lambda: len(pool_workers(proc.pid)) == 2, 60, "two workers")
        time.sleep(2.0)
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # a terminal's Ctrl-C: the whole group
        else:
            proc.send_signal(sig)
    finally:
        err = finish(proc)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    how = "terminated (SIGTERM)" if sig == signal.SIGTERM else "interrupted (Ctrl-C)"
    assert last_line(err).startswith(f"error: {how}; solve interrupted;"), err
    assert not (tmp_path / "o" / "solution.json").exists()


# --- 5: grids far larger than the pieces ----------------------------------------------------


@needs_photos
def test_rows_times_cols_is_bounded(tmp_path):
    d2 = photos(tmp_path / "d2", [3, 2])
    t0 = time.monotonic()
    res = jigsawbot("solve", d2, "--rows", "100000", "--cols", "100000", cwd=tmp_path, timeout=60)
    assert_refused(res, "--rows 100000 --cols 100000 is 10000000000 slots", "limit of 50000")
    assert time.monotonic() - t0 < 30
    res = jigsawbot("solve", d2, "--rows", "1000", "--cols", "1000", cwd=tmp_path, timeout=60)
    assert_refused(res, "--rows 1000 --cols 1000 is 1000000 slots", "limit of 50000")
    res = jigsawbot("solve", d2, "--rows", "100", "--cols", "100", cwd=tmp_path, timeout=120)
    assert_refused(res, "100 x 100 = 10000 slots, more than 4 x the 2 pieces found")
    assert res.stdout == ""
    res = jigsawbot("solve", d2, "--rows", "2", "--cols", "4", "--json", cwd=tmp_path, timeout=120)  # 4 x 2 pieces: admitted
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["layout"]["rows"] * json.loads(res.stdout)["layout"]["cols"] == 8


# --- 6: injected errors the cell cannot hold -----------------------------------------------


@pytest.mark.parametrize("args,fragment", [
    (["--trans-error", "1e6"], "--trans-error 1e+06: an injected translation error must be 0 to 80 mm"),
    (["--trans-error", "1e300"], "--trans-error 1e+300"),
    (["--grid", "2x2", "--trans-error", "1e6"], "--trans-error 1e+06"),
    (["--rot-error", "1e300"], "--rot-error 1e+300: an injected rotation error must be within +-180 deg"),
], ids=["1e6", "1e300", "grid-1e6", "rot-1e300"])
def test_injected_errors_off_the_table_are_refused_before_the_run(tmp_path, poison, args, fragment):
    res = jigsawbot("assemble", *args, "--out", "o", cwd=tmp_path, pythonpath=poison, timeout=60)
    assert_refused(res, fragment)
    assert not (tmp_path / "o").exists()


def test_sweep_refuses_injected_errors_off_the_table(tmp_path, poison):
    res = jigsawbot("sweep", "--rot-errors", "0", "--trans-errors", "0,1e6", "--trials", "1", "--out", "s",
                    cwd=tmp_path, pythonpath=poison, timeout=60)
    assert_refused(res, "--trans-errors 1e+06")
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("args", [["--rot-error", "10", "--trans-error", "5"], ["--grid", "2x2", "--rot-error", "-10", "--trans-error", "5"]])
def test_the_swept_errors_are_admitted(tmp_path, poison, args):
    # Admitted: the command goes on to build the cell, which the poisoned simulator stops.
    res = jigsawbot("assemble", *args, "--out", "o", cwd=tmp_path, pythonpath=poison, timeout=60)
    assert res.returncode != 0 and "POISON" in res.stderr


def test_the_translation_bound_keeps_every_cell_on_its_table():
    from jigsawbot.experiments.grid import MAX_TRANS_ERROR_MM
    from jigsawbot.sim.config import CellConfig, config_for_grid

    for config in [CellConfig(), *(config_for_grid(r, c) for r, c in [(1, 2), (2, 2), (3, 3), (4, 4), (5, 5), (10, 10)])]:
        (x0, y0), (x1, y1) = config.work_area()
        margin_mm = 1000 * min(x0, y0, config.table.size_x_m - x1, config.table.size_y_m - y1)
        assert MAX_TRANS_ERROR_MM <= margin_mm + 1e-9
