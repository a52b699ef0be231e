"""Bad input through the real `jigsawbot` command: every bad input exits non-zero with no
traceback, the last line on stderr says what was wrong, and validation fails before any
simulation is built (a poisoned `mujoco` on the path would show otherwise). The kill and
Ctrl-C cases, which run real sweeps and assemblies, are in the slow set."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src"  # this checkout's code, whatever the installed package points at
SCRIPT = Path(sys.executable).with_name("jigsawbot")
COMMAND = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-c", "from jigsawbot.cli import main; main()"]


@pytest.fixture(scope="module")
def poison(tmp_path_factory) -> Path:
    """A folder holding a `mujoco` package that fails on import: with it first on the
    path, any command that built a simulation would fail with its message instead."""
    d = tmp_path_factory.mktemp("poison")
    (d / "mujoco").mkdir()
    (d / "mujoco" / "__init__.py").write_text("raise ImportError('POISON: the simulator was imported before validation')\n")
    return d


def jigsawbot(*args, cwd: Path, pythonpath: Path | None = None, calls: Path | None = None, timeout: float = 120):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(str(p) for p in (pythonpath, SRC, TESTS) if p)
    if calls is not None:
        env["JIGSAWBOT_TEST_CALLS"] = str(calls)
    return subprocess.run([*COMMAND, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def last_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    return lines[-1] if lines else ""


def assert_refused(res, *fragments: str, code: int | None = 2) -> str:
    assert res.returncode != 0, res.stdout + res.stderr
    if code is not None:
        assert res.returncode == code, res.stderr
    assert "Traceback" not in res.stderr and "POISON" not in res.stderr, res.stderr
    line = last_line(res.stderr)
    assert line.startswith(("error: ", "Error: ")), res.stderr
    for fragment in fragments:
        assert fragment in line, f"{fragment!r} not in the last line {line!r}"
    return line


# --- parse-time values -----------------------------------------------------------------------

PARSE_CASES = [
    (["assemble", "--seed", "-1"], ["'--seed'", "greater than or equal to 0"]),
    (["cell", "--seed", "-1"], ["'--seed'", "greater than or equal to 0"]),
    (["scan", "--seed", "-1"], ["'--seed'", "greater than or equal to 0"]),
    (["assemble", "--rot-error", "nan"], ["'--rot-error'", "nan is not a finite number"]),
    (["assemble", "--trans-error", "inf"], ["'--trans-error'", "inf is not a finite number"]),
    (["assemble", "--clearance-mm", "nan"], ["'--clearance-mm'", "not a finite number"]),
    (["assemble", "--clearance-mm", "-1"], ["'--clearance-mm'", "-1 is out of range, must be >= 0"]),
    (["puzzle", "--piece-size-mm", "1e308"], ["'--piece-size-mm'", "1e+308 is out of range, must be <= 1e+06"]),
    (["match", "a.png", "b.png", "--clearance-px", "nan"], ["'--clearance-px'", "not a finite number"]),
    (["match", "a.png", "b.png", "--clearance-px", "-1000"], ["'--clearance-px'", "-1000 is out of range"]),
    (["tolerance", "--pseudo-radius-in", "nan"], ["'--pseudo-radius-in'", "not a finite number"]),
    (["tolerance", "--pseudo-radius-in", "0"], ["'--pseudo-radius-in'", "must be > 0"]),
    (["sweep", "--rot-errors", "nan", "--trials", "1", "--out", "s"], ["--rot-errors", "'nan' is not a finite number"]),
    (["sweep", "--rot-errors", "0", "--trans-errors", "nan", "--trials", "1", "--out", "s"], ["--trans-errors", "not a finite"]),
    (["sweep", "--rot-errors", "0:1000000:0.001", "--trials", "1", "--out", "s"], ["1000000001 values", "--force"]),
    (["sweep", "--rot-errors", "0:99:1", "--trials", "2000", "--out", "s"], ["200000 trials", "limit of 100000", "--force"]),
    (["sweep", "--rot-errors", "0", "--trials", "1", "--out", "s", "--timeout", "-1"], ["'--timeout'", "must be >= 0"]),
    (["sweep", "--rot-errors", "0", "--trials", "1", "--out", "s", "--timeout", "nan"], ["'--timeout'", "not a finite"]),
    (["sweep", "--rot-errors", "0", "--trials", "1", "--out", "s", "--seed-base", "-3"], ["'--seed-base'"]),
    (["puzzle", "--rows", "100", "--cols", "1000"], ["100000 pieces", "limit of 50000", "--force"]),
    (["puzzle", "--rows", "0"], ["'--rows'"]),
]


@pytest.mark.parametrize("args,fragments", PARSE_CASES, ids=[" ".join(a) for a, _ in PARSE_CASES])
def test_bad_values_are_refused_before_any_work(tmp_path, poison, args, fragments):
    res = jigsawbot(*args, cwd=tmp_path, pythonpath=poison)
    assert_refused(res, *fragments)
    assert not (tmp_path / "s").exists() and not (tmp_path / "out").exists()  # nothing made


def test_timeout_zero_is_documented_as_no_limit(tmp_path):
    res = jigsawbot("sweep", "--help", cwd=tmp_path)
    assert res.returncode == 0
    assert "0 or unset: no limit" in " ".join(res.stdout.split())


# --- output folders, checked before the work ------------------------------------------------

OUT_COMMANDS = [
    ["assemble"],
    ["cell"],
    ["scan"],
    ["puzzle"],
    ["sweep", "--rot-errors", "0", "--trials", "1", "--trial", "_trials:threshold_trial"],
]


@pytest.mark.parametrize("command", [OUT_COMMANDS[0], OUT_COMMANDS[-1]] + [pytest.param(c, marks=pytest.mark.slow) for c in OUT_COMMANDS[1:-1]],
                         ids=lambda c: c[0])
def test_an_output_that_is_a_file_is_refused_first(tmp_path, poison, command):
    (tmp_path / "taken").write_text("a file, not a folder\n")
    res = jigsawbot(*command, "--out", "taken", cwd=tmp_path, pythonpath=poison)
    assert_refused(res, "--out taken: is an existing file, not a folder")
    res = jigsawbot(*command, "--out", "taken/run", cwd=tmp_path, pythonpath=poison)
    assert_refused(res, "--out taken/run: taken is a file, not a folder")


@pytest.fixture
def unwritable(tmp_path) -> Path:
    """A folder path that cannot be created or written: under a chmod 0o500 folder for an
    ordinary user; for root (whom permissions do not stop), under /sys, which refuses new
    entries even to root when mounted read-only, as in containers."""
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        yield locked / "out"
        locked.chmod(0o700)
        return
    probe = Path("/sys/jigsawbot-probe")
    try:
        probe.mkdir()
    except OSError:
        yield Path("/sys/jigsawbot-out")
        return
    probe.rmdir()
    pytest.skip("running as root with a writable /sys: no folder here refuses writes")


@pytest.mark.parametrize("command", OUT_COMMANDS[:2], ids=lambda c: c[0])
def test_an_unwritable_output_is_refused_first(tmp_path, poison, unwritable, command):
    res = jigsawbot(*command, "--out", unwritable, cwd=tmp_path, pythonpath=poison)
    assert_refused(res, f"--out {unwritable}: cannot create the folder")


# --- match: images and the overlay -----------------------------------------------------------


@pytest.fixture(scope="module")
def images(tmp_path_factory) -> Path:
    from jigsawbot.frames import Pose2
    from jigsawbot.geometry import PuzzleConfig, generate_puzzle
    from jigsawbot.vision.synthetic import ImageConditions, camera_for, render_piece

    d = tmp_path_factory.mktemp("images")
    rng = np.random.default_rng(0)
    puzzle = generate_puzzle(PuzzleConfig(rows=1, cols=2, seed=4))
    shape = (256, 256)
    cam, cond = camera_for(shape, 0.5), ImageConditions(polarity="dark", noise_std=0.02, blur_sigma_px=1.0)
    a, _ = render_piece(puzzle.pieces[0], Pose2(0.0, 0.0, 0.3), cam, (0.0, 0.0), shape, cond, rng)
    b, _ = render_piece(puzzle.pieces[1], Pose2(0.001, -0.002, -1.2), cam, (0.0, 0.0), shape, cond, rng)
    cv2.imwrite(str(d / "a.png"), a)
    cv2.imwrite(str(d / "b.png"), b)
    png = (d / "a.png").read_bytes()
    (d / "truncated.png").write_bytes(png[: len(png) // 2])
    damaged = bytearray(png)
    for i in range(200, 400):  # inside the image data; every chunk still whole
        damaged[i] ^= 0x55
    (d / "damaged.png").write_bytes(bytes(damaged))
    ok, jpg = cv2.imencode(".jpg", a)
    (d / "truncated.jpg").write_bytes(jpg.tobytes()[: len(jpg) // 2])
    (d / "folder").mkdir()
    cv2.imwrite(str(d / "noise.png"), rng.integers(0, 256, shape, dtype=np.uint8))  # noise is no piece
    return d


MATCH_CASES = [
    (["folder", "b.png"], ["folder: is a folder, not an image file"]),
    (["truncated.png", "b.png"], ["truncated.png", "truncated or damaged PNG"]),
    (["truncated.jpg", "b.png"], ["truncated.jpg", "truncated JPEG"]),
    (["a.png", "damaged.png"], ["damaged.png", "damaged image data"]),
    (["a.png", "noise.png"], ["noise.png", "no piece"]),
    (["a.png", "b.png", "--overlay", "overlay"], ["--overlay overlay: no file extension", "overlay.png"]),
    (["a.png", "b.png", "--overlay", "overlay.xyz"], ["cannot write '.xyz' images"]),
    (["a.png", "b.png", "--overlay", "folder"], ["--overlay folder: is a folder"]),
]


@pytest.mark.parametrize("args,fragments", MATCH_CASES, ids=[" ".join(a) for a, _ in MATCH_CASES])
def test_match_refuses_bad_files(images, args, fragments):
    res = jigsawbot("match", *args, cwd=images)
    line = assert_refused(res, *fragments)
    # The codec's own complaint is not printed before ours (for a damaged PNG it is inside ours).
    assert [ln for ln in res.stderr.splitlines() if ln.strip()] == [line]


def test_match_overlay_is_written_whole(images, tmp_path):
    res = jigsawbot("match", images / "a.png", images / "b.png", "--overlay", tmp_path / "new" / "overlay.png", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert cv2.imread(str(tmp_path / "new" / "overlay.png")) is not None
    assert [p.name for p in (tmp_path / "new").iterdir()] == ["overlay.png"]  # no temporary left


# --- run and sweep files ---------------------------------------------------------------------


def _run_folder(folder: Path, forces_id: str | None, result_id: str | None) -> Path:
    from jigsawbot.experiments.forces import COLUMNS

    folder.mkdir()
    header = [*COLUMNS, *(["run_id"] if forces_id else [])]
    with (folder / "forces.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for i in range(5):
            row = [0.1 * i, "raw", *([0.5] * (len(COLUMNS) - 2))]
            w.writerow([*row, *([forces_id] if forces_id else [])])
    result = {"success": True, "phases": [{"name": "raw", "start_s": 0.0, "end_s": 0.4}]}
    if result_id:
        result["run_id"] = result_id
    (folder / "result.json").write_text(json.dumps(result))
    return folder


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
def test_forces_refuses_a_folder_that_mixes_two_runs(tmp_path):
    _run_folder(tmp_path / "mixed", "aaaa11112222", "bbbb33334444")
    res = jigsawbot("forces", "mixed", cwd=tmp_path)
    assert_refused(res, "forces.csv is from run aaaa11112222 but result.json from run bbbb33334444", "mixes two runs")
    assert not (tmp_path / "mixed" / "force_history.png").exists()
    _run_folder(tmp_path / "old", "aaaa11112222", None)  # a new forces.csv beside a result.json from before run ids
    assert_refused(jigsawbot("forces", "old", cwd=tmp_path), "result.json from run (no run id)")
    _run_folder(tmp_path / "same", "cccc55556666", "cccc55556666")
    res = jigsawbot("forces", "same", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    from jigsawbot.experiments.outputs import read_png_run_id

    assert read_png_run_id(tmp_path / "same" / "force_history.png") == "cccc55556666"


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
def test_non_utf8_logs_are_named(tmp_path):
    run = _run_folder(tmp_path / "run", None, None)
    (run / "forces.csv").write_bytes((run / "forces.csv").read_bytes() + b"1.0,raw\xff\xfe,0\n")
    assert_refused(jigsawbot("forces", "run", cwd=tmp_path), "run/forces.csv: not UTF-8 text (byte 0xff")
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "trials.csv").write_bytes(b"key,status,rot_error_deg\nrot=0;trans=0;clr=default;seed=0,ok,0\xe9\n")
    assert_refused(jigsawbot("report", "sweep", cwd=tmp_path), "sweep/trials.csv: not UTF-8 text (byte 0xe9")


def _sweep(*extra, cwd: Path, calls: Path, trial: str = "_trials:threshold_trial"):
    return jigsawbot("sweep", "--rot-errors", "0:3:1", "--trials", "2", "--out", "sw", "--workers", "0",
                     "--no-progress", "--trial", trial, *extra, cwd=cwd, calls=calls)


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
def test_sweep_prints_its_size_and_keeps_one_experiment_per_folder(tmp_path):
    calls = tmp_path / "calls"
    calls.mkdir()
    res = _sweep(cwd=tmp_path, calls=calls)
    assert res.returncode == 0, res.stderr
    assert "sweep: 4 rotation x 1 translation errors x 1 clearance(s) x 2 seed(s) = 8 trials; 0 already" in res.stderr
    res = _sweep(cwd=tmp_path, calls=calls, trial="_trials:counting_trial")
    assert_refused(res, "sw/trials.csv holds trials of _trials:threshold_trial, not _trials:counting_trial",
                   "use another --out folder")
    with (tmp_path / "sw" / "trials.csv").open(newline="") as f:
        assert len(list(csv.DictReader(f))) == 8  # nothing appended


@pytest.mark.slow  # several CLI runs or whole assemblies: the fast set keeps under its limit
def test_retry_crashed_counts_each_trial_once(tmp_path):
    calls = tmp_path / "calls"
    calls.mkdir()
    res = _sweep(cwd=tmp_path, calls=calls, trial="_trials:crash_once_trial")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.splitlines()[-1])["crashed"] == 2
    res = _sweep("--retry-crashed", cwd=tmp_path, calls=calls, trial="_trials:crash_once_trial")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.splitlines()[-1])["ran"] == 2
    with (tmp_path / "sw" / "trials.csv").open(newline="") as f:
        assert len(list(csv.DictReader(f))) == 10  # the log keeps both rows of a retried key ...
    meta = json.loads((tmp_path / "sw" / "summary.json").read_text())["meta"]
    assert (meta["trials"], meta["crashed"]) == (8, 0)  # ... the summary counts each key once


# --- atomic outputs, unit level ------------------------------------------------------------


def test_every_write_is_checked_and_stamped(tmp_path):
    from jigsawbot.experiments.errors import OutputError
    from jigsawbot.experiments.outputs import RunWriter, read_csv_run_id, read_png_run_id

    files = RunWriter(tmp_path / "run")
    img = np.zeros((8, 8), np.uint8)
    files.png("a.png", img)
    files.csv("f.csv", ["t", "x"], [[0.0, 1.0], [0.1, 2.0]])
    (tmp_path / "run" / "b.png").mkdir()  # something in the way of a later write
    with pytest.raises(OutputError, match=r"cannot write .*b\.png"):
        files.png("b.png", img)
    result = {"ok": True}
    files.finish("result.json", result)
    assert read_png_run_id(tmp_path / "run" / "a.png") == files.run_id == read_csv_run_id(tmp_path / "run" / "f.csv")
    saved = json.loads((tmp_path / "run" / "result.json").read_text())
    assert saved["run_id"] == files.run_id and saved["files"] == ["a.png", "f.csv", "result.json"]  # not b.png
    assert not [p for p in (tmp_path / "run").iterdir() if p.name.endswith(".tmp")]


def test_an_interrupted_write_leaves_the_old_file(tmp_path, monkeypatch):
    from jigsawbot.experiments import outputs

    target = tmp_path / "result.json"
    target.write_text('{"run_id": "old"}')

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        outputs.atomic_write_bytes(target, b'{"run_id": "new", "truncated')
    assert target.read_text() == '{"run_id": "old"}'
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


# --- the slow set: signals and kills on real runs -------------------------------------------


def _session(sid: int) -> list[int]:
    """Live processes of session `sid` (the sweep started in a new session, with its workers
    and the multiprocessing resource tracker in it)."""
    out = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            fields = (p / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            out.append(int(p.name))
    return out


def _wait_for(cond, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def sigint_default() -> None:
    """For a child that the test interrupts: SIGINT at its default. A test run started in a
    shell's background ignores SIGINT, and a Python started with SIGINT ignored keeps
    ignoring it, so the Ctrl-C cases would pass or fail by how pytest was started."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_sweep(tmp_path: Path, calls: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), str(TESTS)]), JIGSAWBOT_TEST_CALLS=str(calls))
    args = ["sweep", "--rot-errors", "0:9:1", "--trials", "4", "--out", "sw", "--workers", "2", "--no-progress",
            "--trial", "_trials:slow_trial"]
    return subprocess.Popen([*COMMAND, *args], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, preexec_fn=sigint_default)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc to list the sweep's processes")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL, signal.SIGINT], ids=["SIGTERM", "SIGKILL", "SIGINT"])
def test_a_signalled_sweep_leaves_no_process_and_resumes(tmp_path, sig):
    calls = tmp_path / "calls"
    calls.mkdir()
    proc = _start_sweep(tmp_path, calls)
    log = tmp_path / "sw" / "trials.csv"
    try:
        _wait_for(lambda: len(_rows(log)) >= 2, 120, "the sweep's first rows")
        assert len(_session(proc.pid)) >= 3  # the sweep, its workers, the resource tracker
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # as a terminal's Ctrl-C does: the whole group
        else:
            proc.send_signal(sig)  # the sweep process alone: its workers must notice
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 128 + sig, err
        assert "Traceback" not in err
        assert last_line(err).startswith("error: sweep ") and "rerun the same command to resume" in last_line(err), err
        meta = json.loads((tmp_path / "sw" / "sweep.json").read_text())
        assert meta["invocations"][-1]["interrupted"] is True
    # Workers watch their parent; the resource tracker exits once they are gone.
    _wait_for(lambda: not _session(proc.pid), 20, f"the processes of the sweep's session to exit: {_session(proc.pid)}")
    done = _rows(log)
    assert done and len({r["key"] for r in done}) == len(done)
    resumed = jigsawbot("sweep", "--rot-errors", "0:9:1", "--trials", "4", "--out", "sw", "--workers", "2",
                        "--no-progress", "--trial", "_trials:slow_trial", cwd=tmp_path, calls=calls)
    assert resumed.returncode == 0, resumed.stderr
    out = json.loads(resumed.stdout.splitlines()[-1])
    assert out["skipped"] == len(done) and out["ran"] == 40 - len(done)
    assert len(_rows(log)) == 40 and len({r["key"] for r in _rows(log)}) == 40


@pytest.mark.slow
def test_ctrl_c_while_assemble_overwrites_an_earlier_run(tmp_path):
    from jigsawbot.experiments.outputs import read_csv_run_id, read_png_run_id

    out = tmp_path / "run"
    first = jigsawbot("assemble", "--seed", "1", "--out", out, cwd=tmp_path, timeout=600)
    assert first.returncode in (0, 1), first.stderr
    saved = json.loads((out / "result.json").read_text())
    old_id = saved["run_id"]
    assert read_csv_run_id(out / "forces.csv") == old_id
    pngs = [name for name in saved["files"] if name.endswith(".png")]
    assert {"overview.png", "force_history.png", "piece-1.png"} <= set(pngs)
    assert {read_png_run_id(out / name) for name in pngs} == {old_id}  # every file stamped with its run
    assert sorted(p.name for p in out.iterdir()) == saved["files"]  # the files it lists, and no temporary
    forces_mtime = (out / "forces.csv").stat().st_mtime_ns

    proc = subprocess.Popen([*COMMAND, "assemble", "--seed", "1", "--out", str(out)], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=sigint_default)
    try:
        # Ctrl-C just after the new forces.csv lands: the images, plot and result.json are still to come.
        _wait_for(lambda: (out / "forces.csv").stat().st_mtime_ns != forces_mtime, 600, "the new forces.csv")
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert last_line(err).startswith("error: interrupted (Ctrl-C); the assembly did not finish"), err
    new_id = read_csv_run_id(out / "forces.csv")
    assert new_id and new_id != old_id  # the new forces.csv is whole (atomic) ...
    assert json.loads((out / "result.json").read_text())["run_id"] == old_id  # ... result.json is the old run's
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
    res = jigsawbot("forces", out, cwd=tmp_path)
    assert_refused(res, f"forces.csv is from run {new_id} but result.json from run {old_id}")
