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

import numpy as np
import pytest

from test_bad_inputs import COMMAND, SRC, TESTS, _session, _wait_for, assert_refused, jigsawbot, last_line, poison, sigint_default  # noqa: F401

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
                            text=True, start_new_session=True, preexec_fn=sigint_default)


def _cmdline(pid: int) -> str:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace")
    except OSError:
        return ""


def pool_workers(sid: int) -> list[int]:
    """The worker processes of the command started in session `sid`."""
    return [p for p in _session(sid) if p != sid and "spawn_main" in _cmdline(p) and "resource_tracker" not in _cmdline(p)]


def catches_sigterm(pid: int) -> bool:
    try:
        status = (Path("/proc") / str(pid) / "status").read_text()
    except OSError:
        return False
    caught = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), 16)
    return bool(caught >> (signal.SIGTERM - 1) & 1)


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
        _wait_for(lambda: catches_sigterm(proc.pid), 60, "the command's own signal handling")  # past its imports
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


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
@needs_photos
def test_rows_times_cols_is_bounded(tmp_path):
    d2 = photos(tmp_path / "d2", [3, 2])
    t0 = time.monotonic()
    res = jigsawbot("solve", d2, "--rows", "100000", "--cols", "100000", cwd=tmp_path, timeout=60)
    assert_refused(res, "--rows 100000 --cols 100000 is 10000000000 slots", "limit of 50000")
    assert time.monotonic() - t0 < 30
    res = jigsawbot("solve", d2, "--rows", "1000", "--cols", "1000", cwd=tmp_path, timeout=60)
    assert_refused(res, "--rows 1000 --cols 1000 is 1000000 slots", "limit of 50000")
    res = jigsawbot("solve", d2, "--rows", "100", "--cols", "100", "--workers", "1", cwd=tmp_path, timeout=120)
    assert_refused(res, "100 x 100 = 10000 slots, more than 4 x the 2 pieces found")
    assert res.stdout == ""
    res = jigsawbot("solve", d2, "--rows", "2", "--cols", "4", "--json", "--workers", "1", cwd=tmp_path, timeout=120)  # 4 x 2 pieces: admitted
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


# --- helpers for the data cases ---------------------------------------------------------------


def as_user(*args, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """The command as an ordinary user would meet permissions: for root, with the
    capabilities that override them dropped."""
    prefix = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search", "--"] if os.geteuid() == 0 else []
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), str(TESTS)]))
    return subprocess.run([*prefix, *COMMAND, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def small(n: int, scale: float = 0.4):
    import cv2

    from jigsawbot.vision.imagefile import read_image

    return cv2.resize(read_image(PHOTOS / f"{n}.jpeg"), None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)


def write_png(path: Path, image) -> Path:
    from jigsawbot.vision.imagefile import encode_image

    path.write_bytes(encode_image(image, ".png"))
    return path


def progress_only(stderr: str) -> bool:
    """Every stderr line is one of solve's own (no codec line without a file's name)."""
    return all(line.startswith(("solve:", "pieces:", "precise fits:")) for line in stderr.splitlines() if line.strip())


# --- 7, 22: damaged files are rejected, each with its own reason -------------------------------


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
@needs_photos
def test_damaged_files_are_rejected_with_their_reasons(tmp_path):
    d = photos(tmp_path / "d", [2, 5])
    whole = (PHOTOS / "3.jpeg").read_bytes()
    (d / "t1.jpeg").write_bytes(whole[:105438])
    (d / "t2.jpeg").write_bytes(whole[:105438] + b"\xff\xd9")  # an end marker appended: still damaged
    (d / "zero.png").write_bytes(b"")
    png = write_png(tmp_path / "p.png", small(6, 0.3)).read_bytes()
    (d / "trunc.png").write_bytes(png[: len(png) // 2])
    (d / "locked.png").write_bytes(png)
    (d / "locked.png").chmod(0)
    res = as_user("solve", d, "--json", "--workers", "1", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr and progress_only(res.stderr), res.stderr
    data = json.loads(res.stdout)
    reasons = {r["file"]: r["reason"] for r in data["rejected"]}
    assert set(reasons) == {"t1.jpeg", "t2.jpeg", "zero.png", "trunc.png", "locked.png"}
    assert "a truncated JPEG (no end-of-image marker)" in reasons["t1.jpeg"]
    assert "damaged image data, the decoder said: Corrupt JPEG data" in reasons["t2.jpeg"]
    assert "the file is empty" in reasons["zero.png"]
    assert "a truncated or damaged PNG" in reasons["trunc.png"]
    assert "Permission denied" in reasons["locked.png"]
    assert sorted(p["id"] for p in data["pieces"]) == ["2", "5"]
    res = jigsawbot("match", d / "t2.jpeg", d / "2.jpeg", cwd=tmp_path)
    line = assert_refused(res, "t2.jpeg", "Corrupt JPEG data")
    assert [ln for ln in res.stderr.splitlines() if ln.strip()] == [line]


# --- 10: ids ---------------------------------------------------------------------------------


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
@needs_photos
def test_piece_ids_are_unique(tmp_path):
    import cv2
    import numpy as np

    d = tmp_path / "d"
    d.mkdir()
    write_png(d / "a.png", small(3))
    (d / "a.jpg").write_bytes(cv2.imencode(".jpg", small(2))[1].tobytes())
    a, b = small(5), small(6)
    h = max(a.shape[0], b.shape[0])
    pad = lambda x: cv2.copyMakeBorder(x, 0, h - x.shape[0], 0, 0, cv2.BORDER_REPLICATE)  # noqa: E731
    write_png(d / "m.png", np.hstack([pad(a), pad(b)]))  # two pieces in one image
    write_png(d / "m-1.png", small(4))
    res = jigsawbot("solve", d, "--json", "--workers", "1", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    data = json.loads(res.stdout)
    assert sorted(p["id"] for p in data["pieces"]) == sorted(["a.png", "a.jpg", "m.png-1", "m.png-2", "m-1"])
    placed = [x for row in data["layout"]["grid"] for x in row if x is not None]
    assert len(placed) == len(set(placed)) == 5


# --- 12: the same photo under two names ---------------------------------------------------------


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
@needs_photos
def test_the_same_picture_twice_is_placed_once(tmp_path):
    from jigsawbot.experiments.outputs import write_png
    from jigsawbot.vision.imagefile import read_image

    d = tmp_path / "d"
    d.mkdir()
    write_png(d / "a.png", small(2))
    write_png(d / "b.png", small(5))
    shutil.copyfile(d / "b.png", d / "z-copy.png")  # the same bytes
    write_png(d / "c.png", read_image(d / "a.png"), run_id="another chunk")  # the same pixels, other bytes
    assert (d / "c.png").read_bytes() != (d / "a.png").read_bytes()
    res = jigsawbot("solve", d, "--json", "--workers", "2", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    data = json.loads(res.stdout)
    reasons = {r["file"]: r["reason"] for r in data["rejected"]}
    assert set(reasons) == {"z-copy.png", "c.png"}
    assert reasons["z-copy.png"].startswith("the same picture as b.png, pixel for pixel")
    assert reasons["c.png"].startswith("the same picture as a.png, pixel for pixel")
    assert sorted(p["id"] for p in data["pieces"]) == ["a", "b"]
    assert "warning: c.png: the same picture as a.png" in res.stderr


# --- 11, 16, 24, 25: the output folder -----------------------------------------------------------


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
@needs_photos
def test_the_input_folder_is_refused_as_output(tmp_path):
    e = photos(tmp_path / "e", [3, 2])
    for out in ("e", "./e/", str(e)):
        res = jigsawbot("solve", "e", "--out", out, cwd=tmp_path, timeout=60)
        assert_refused(res, "is the input folder")
    assert sorted(os.listdir(e)) == ["2.jpeg", "3.jpeg"]


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
@needs_photos
def test_solve_files_carry_one_run_id_and_are_checked_first(tmp_path):
    from jigsawbot.experiments.outputs import read_png_run_id

    d2 = photos(tmp_path / "d2", [3, 2])
    out = tmp_path / "o"
    res = jigsawbot("solve", d2, "--out", out, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert f"{min(len(os.sched_getaffinity(0)), 2)} worker(s)" in res.stderr  # the default: the cores, capped by the files
    sol = json.loads((out / "solution.json").read_text())
    run = sol["run_id"]
    assert sol["files"] == ["outlines.json", "pieces.png", "solution.json", "solved.png"]
    assert read_png_run_id(out / "solved.png") == read_png_run_id(out / "pieces.png") == run
    assert sorted(os.listdir(out)) == sol["files"]  # nothing else, no temporary file
    for name in sol["files"]:
        assert (out / name).stat().st_mode & 0o777 == 0o666 & ~_umask()
    # A folder in the way of one of the files: refused before any work, nothing replaced.
    (out / "pieces.png").unlink()
    (out / "pieces.png").mkdir()
    before = {name: (out / name).read_bytes() for name in ("solved.png", "solution.json")}
    res = jigsawbot("solve", d2, "--out", out, cwd=tmp_path, timeout=60)
    assert_refused(res, "pieces.png is in the way (not a file)")
    assert "pieces:" not in res.stderr
    assert {name: (out / name).read_bytes() for name in before} == before


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# --- 17, 23: folders ----------------------------------------------------------------------------


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
@needs_photos
def test_folders_that_cannot_be_used_are_named(tmp_path):
    locked = photos(tmp_path / "locked", [3, 2])
    locked.chmod(0o444)  # listed, not entered
    try:
        res = as_user("solve", locked, cwd=tmp_path)
    finally:
        locked.chmod(0o755)
    assert_refused(res, "locked: permission denied: the folder cannot be listed or entered")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    assert_refused(jigsawbot("solve", "loop", cwd=tmp_path, timeout=60), "loop: a loop of symbolic links")
    (tmp_path / "afile.txt").write_text("x")
    assert_refused(jigsawbot("report", "afile.txt", cwd=tmp_path, timeout=60), "afile.txt: not a folder")


# --- 18: workers --------------------------------------------------------------------------------


@needs_photos
@pytest.mark.slow  # several CLI runs: the fast set keeps under its limit
@pytest.mark.parametrize("asked", ["2147483648", "1000"])
def test_workers_are_capped_at_the_work_and_the_cores(tmp_path, asked):
    d2 = photos(tmp_path / "d2", [3, 2])
    cores = len(os.sched_getaffinity(0))
    proc = popen("solve", d2, "--workers", asked, "--json", cwd=tmp_path)
    most = 0
    while proc.poll() is None:
        most = max(most, len(pool_workers(proc.pid)))
        time.sleep(0.05)
    err = finish(proc)
    assert proc.returncode == 0, err
    assert f"--workers {asked} capped at {min(cores, 2)} ({cores} usable core(s), 2 image file(s))" in err
    assert most <= min(cores, 2)


# --- 19: oversized images -----------------------------------------------------------------------


def _png_declaring(width: int, height: int) -> bytes:
    import struct
    import zlib

    def chunk(kind: bytes, payload: bytes) -> bytes:
        return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 100000)) + chunk(b"IEND", b"")


@pytest.mark.slow
@needs_photos
def test_oversized_images_are_refused_from_their_header(tmp_path):
    d = photos(tmp_path / "d", [3, 2])
    (d / "huge.png").write_bytes(_png_declaring(60000, 60000))
    res = jigsawbot("solve", d, "--json", "--workers", "1", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr and progress_only(res.stderr), res.stderr
    (reason,) = [r["reason"] for r in json.loads(res.stdout)["rejected"] if r["file"] == "huge.png"]
    assert "60000 x 60000 = 3600 megapixels, over the limit of 100 megapixels" in reason and "--max-pixels" in reason
    assert_refused(jigsawbot("match", d / "huge.png", d / "2.jpeg", cwd=tmp_path), "huge.png", "over the limit of 100 megapixels")
    # The limit is the user's: below the photos' own size every file is refused.
    res = jigsawbot("solve", d, "--max-pixels", "1000000", "--workers", "1", cwd=tmp_path)
    assert_refused(res, "holds no readable image (3 file(s) could not be read)")
    assert_refused(jigsawbot("match", d / "3.jpeg", d / "2.jpeg", "--max-pixels", "1000000", cwd=tmp_path),
                   "3.jpeg", "over the limit of 1 megapixels")


# --- 13, 20: forces on a run folder whose result.json is hostile or malformed -------------------


def _puzzle_run(folder: Path, per_piece=None, top_phases=None, time_s: str = "0.5") -> Path:
    import csv

    from jigsawbot.experiments.forces import COLUMNS

    folder.mkdir(parents=True, exist_ok=True)
    with (folder / "forces.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow([*COLUMNS, "run_id"])
        for k, t in enumerate(["0.0", time_s, "1.0"]):
            w.writerow([t, "raw", *([0.1 * k] * (len(COLUMNS) - 2)), "r1"])
    piece = {"id": "1", "slot": [0, 1], "strategy": "one_neighbour", "phases": [{"name": "raw", "start_s": 0.0, "end_s": 1.0}]}
    result = {"run_id": "r1", "per_piece": [piece] if per_piece is None else per_piece}
    if top_phases is not None:
        result["phases"] = top_phases
    (folder / "result.json").write_text(json.dumps(result))
    return folder


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
def test_forces_never_writes_outside_the_run_folder(tmp_path):
    evil = {"id": "../../../escaped", "slot": [0, 0], "phases": [{"name": "raw", "start_s": 0.0, "end_s": 1.0}]}
    run = _puzzle_run(tmp_path / "a" / "b" / "c" / "run", per_piece=[evil])
    res = jigsawbot("forces", run, "--piece", "0,0", cwd=tmp_path, timeout=60)
    assert res.returncode == 0, res.stderr
    written = [p for p in tmp_path.rglob("*.png")]
    assert [p.parent for p in written] == [run] and "/" not in written[0].name
    assert res.stdout.strip() == str(written[0])


@pytest.mark.parametrize("per_piece,top_phases,time_s,fragment", [
    (5, None, "0.5", "per_piece = 5; expected a list of pieces"),
    ([1, 2], None, "0.5", "per_piece[0] = 1; expected an object"),
    ([{"id": "1", "slot": [0, 1], "phases": 5}], None, "0.5", "per_piece[0].phases = 5; expected a list"),
    ([{"id": "1", "slot": 7, "phases": []}], None, "0.5", "per_piece[0].slot = 7; expected [row, col]"),
    (None, 7, "0.5", "phases = 7; expected a list"),
    (None, None, "inf", "line 3: column time_s = 'inf' is not a finite number"),
], ids=["per_piece=5", "per_piece=[1,2]", "phases=5", "slot=7", "top-phases=7", "time_s=inf"])
def test_forces_names_the_wrong_field(tmp_path, per_piece, top_phases, time_s, fragment):
    run = _puzzle_run(tmp_path / "run", per_piece=per_piece, top_phases=top_phases, time_s=time_s)
    res = jigsawbot("forces", run, "--piece", "0,1", cwd=tmp_path, timeout=60)
    assert_refused(res, fragment)
    assert not list(tmp_path.rglob("*.png"))


# --- 14, 15, 21, 23: report reads and never repairs ---------------------------------------------


@pytest.fixture(scope="module")
def _sweep_template(tmp_path_factory) -> Path:
    """One small sweep folder made by the command, once for this module's tests."""
    where = tmp_path_factory.mktemp("sweep-template")
    res = jigsawbot("sweep", "--rot-errors", "0:3:1", "--trials", "2", "--out", "sw", "--workers", "0", "--no-progress",
                    "--trial", "_trials:threshold_trial", cwd=where, timeout=120)
    assert res.returncode == 0, res.stderr
    return where / "sw"


@pytest.fixture
def sweep_dir(tmp_path, _sweep_template) -> Path:
    """A fresh copy of the template sweep folder, for a test to damage."""
    return Path(shutil.copytree(_sweep_template, tmp_path / "sw"))


def _summary_n(sweep: Path) -> int:
    return sum(c["n"] for c in json.loads((sweep / "summary.json").read_text())["cells"])


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
def test_report_never_changes_trials_csv(sweep_dir):
    log = sweep_dir / "trials.csv"
    data = log.read_bytes()
    assert data.endswith(b"\n")
    log.write_bytes(data.rstrip(b"\r\n"))  # the last row whole, its line end lost
    res = jigsawbot("report", sweep_dir, cwd=sweep_dir.parent, timeout=120)
    assert res.returncode == 0, res.stderr
    assert log.read_bytes() == data.rstrip(b"\r\n")
    assert _summary_n(sweep_dir) == 8  # every row counted
    log.write_bytes(data + b"0.5,raw\xff\xfe")
    assert_refused(jigsawbot("report", sweep_dir, cwd=sweep_dir.parent, timeout=60), "trials.csv: not UTF-8 text (byte 0xff")
    assert log.read_bytes() == data + b"0.5,raw\xff\xfe"


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
def test_sweep_repairs_only_a_half_written_line(sweep_dir):
    import csv

    log = sweep_dir / "trials.csv"
    data = log.read_bytes()
    args = ("sweep", "--rot-errors", "0:4:1", "--trials", "2", "--out", "sw", "--workers", "0", "--no-progress",
            "--trial", "_trials:threshold_trial")
    log.write_bytes(data.rstrip(b"\r\n"))  # a whole last row: kept, and the sweep goes on after it
    res = jigsawbot(*args, cwd=sweep_dir.parent, timeout=120)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.splitlines()[-1])["skipped"] == 8
    with log.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 10 and len({r["key"] for r in rows}) == 10
    whole = log.read_bytes()
    log.write_bytes(whole + whole.splitlines(keepends=True)[-1][:40])  # a provably half-written row
    res = jigsawbot(*args, cwd=sweep_dir.parent, timeout=120)
    assert res.returncode == 0, res.stderr
    assert log.read_bytes() == whole


@pytest.mark.parametrize("value", ["nan", pytest.param("inf", marks=pytest.mark.slow)])
def test_report_refuses_non_finite_errors(sweep_dir, value):
    log = sweep_dir / "trials.csv"
    lines = log.read_text().splitlines(keepends=True)
    header = lines[0].rstrip("\r\n").split(",")
    cells = lines[3].split(",")
    cells[header.index("rot_error_deg")] = value
    lines[3] = ",".join(cells)
    log.write_text("".join(lines))
    before = (sweep_dir / "summary.csv").read_bytes()
    res = jigsawbot("report", sweep_dir, cwd=sweep_dir.parent, timeout=60)
    assert_refused(res, f"trials.csv, line 4: column rot_error_deg = '{value}' is not a finite number")
    assert (sweep_dir / "summary.csv").read_bytes() == before


@pytest.mark.parametrize("content,fragment", [
    pytest.param(b"[1]", "sweep.json: expected a JSON object (as `jigsawbot sweep` writes), got list", marks=pytest.mark.slow),
    pytest.param(b'{"grid": 5}', "sweep.json: field grid = 5 has the wrong type", marks=pytest.mark.slow),
    (b'{"command": "x\xff"}', "sweep.json: not UTF-8 text (byte 0xff at offset 14); a sweep.json written by `jigsawbot sweep` is UTF-8 JSON"),
], ids=["list", "grid=5", "not-utf8"])
def test_report_names_what_is_wrong_with_sweep_json(sweep_dir, content, fragment):
    (sweep_dir / "sweep.json").write_bytes(content)
    assert_refused(jigsawbot("report", sweep_dir, cwd=sweep_dir.parent, timeout=60), fragment)


def test_the_header_gives_the_size_of_every_format_read():
    import cv2
    import numpy as np

    from jigsawbot.vision.imagefile import declared_size

    image = np.zeros((123, 457, 3), np.uint8)
    for ext in (".png", ".jpg", ".bmp", ".tif"):
        assert declared_size(cv2.imencode(ext, image)[1].tobytes()) == (457, 123), ext
    assert declared_size(_png_declaring(60000, 60000)) == (60000, 60000)


@pytest.mark.slow
@needs_photos
def test_a_solve_killed_while_writing_leaves_whole_files_told_apart_by_their_ids(tmp_path):
    import cv2

    from jigsawbot.experiments.outputs import read_png_run_id

    d2 = photos(tmp_path / "d2", [3, 2])
    out = tmp_path / "o"
    assert jigsawbot("solve", d2, "--out", out, "--workers", "1", cwd=tmp_path).returncode == 0
    old = json.loads((out / "solution.json").read_text())["run_id"]
    proc = popen("solve", d2, "--out", out, "--workers", "1", cwd=tmp_path)
    try:
        _wait_for(lambda: read_png_run_id(out / "solved.png") != old, 120, "the new solved.png")
        proc.kill()  # as soon as the first new file is in place
        proc.wait(timeout=10)
    finally:
        finish(proc)
    ids = {name: read_png_run_id(out / name) for name in ("solved.png", "pieces.png")}
    ids["solution.json"] = json.loads((out / "solution.json").read_text())["run_id"]
    assert ids["solved.png"] != old
    for name in ("solved.png", "pieces.png"):
        assert cv2.imdecode(np.frombuffer((out / name).read_bytes(), np.uint8), cv2.IMREAD_UNCHANGED) is not None  # whole
    if ids["solution.json"] == old:  # killed before the end: the new picture is told apart by its id
        assert ids["solved.png"] != ids["solution.json"]
    else:  # the run got to its end first: one run throughout
        assert len(set(ids.values())) == 1


# --- a signal while the command is still loading -------------------------------------------------

SLOW_TYPER = """
import importlib, os, sys, time
time.sleep(float(os.environ.get("SLOW_IMPORT_S", "3")))  # a slow disk, a cold cache
here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != here]
del sys.modules["typer"]
sys.modules["typer"] = importlib.import_module("typer")  # the real one, bound by the import
"""


@pytest.mark.parametrize("sig,status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
def test_a_signal_while_the_command_loads_gives_one_line(tmp_path, sig, status):
    shim = tmp_path / "shim"
    (shim / "typer").mkdir(parents=True)
    (shim / "typer" / "__init__.py").write_text(SLOW_TYPER)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(shim), str(SRC), str(TESTS)]), SLOW_IMPORT_S="3")
    proc = subprocess.Popen([*COMMAND, "tolerance"], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=sigint_default)
    try:
        time.sleep(1.5)  # the interpreter is up; the commands' imports are still sleeping in the shim
        assert proc.poll() is None
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == status, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and ("interrupted" in lines[0] or "terminated" in lines[0]), err
