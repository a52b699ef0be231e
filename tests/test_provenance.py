"""Every result says what made it: the versions of Python, MuJoCo, numpy and OpenCV, and the
commit (a `versions` object in result files, sweep summaries and benchmark JSON)."""

import json
import platform
import subprocess
import sys
from pathlib import Path

import _trials
import cv2
import mujoco
import numpy as np

from jigsawbot.experiments.grid import Grid
from jigsawbot.experiments.provenance import versions
from jigsawbot.experiments.summary import write_summary
from jigsawbot.experiments.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]


def _check(v: dict) -> None:
    assert v["python"] == platform.python_version()
    assert v["mujoco"] == mujoco.__version__
    assert v["numpy"] == np.__version__
    assert v["opencv"].startswith(cv2.__version__)  # the wheel's version carries one more field
    git = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    if git.returncode == 0:
        assert v["commit"] == git.stdout.strip()
        assert isinstance(v["commit_dirty"], bool)


def test_versions_are_the_running_ones():
    _check(versions())


def test_the_processor_is_on_record():
    """The last digits of a run depend on the CPU's SIMD paths: the record says which."""
    c = versions()["cpu"]
    assert c["machine"] == platform.machine()
    if Path("/proc/cpuinfo").exists() and platform.machine() == "x86_64":
        assert c["model"] and "sse4_2" in c["simd"]


def test_run_files_sweeps_and_benchmarks_record_them(tmp_path):
    done = subprocess.run([sys.executable, "-c", "from jigsawbot.cli import main; main()", "puzzle", "--rows", "2", "--cols", "2", "--seed", "1",
                           "--out", str(tmp_path / "p")], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    _check(json.loads((tmp_path / "p" / "puzzle.json").read_text())["versions"])

    out = tmp_path / "sweep"
    run_sweep(Grid((0.0,), trials=2), _trials.threshold_trial, out, workers=0, progress=False)
    _check(write_summary(out, plots=False).meta["versions"])
    _check(json.loads((out / "summary.json").read_text())["meta"]["versions"])
    _check(json.loads((out / "sweep.json").read_text())["invocations"][-1]["versions"])

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from _report import emit
    finally:
        sys.path.pop(0)
    emit({"x": 1}, tmp_path / "b.json")
    report = json.loads((tmp_path / "b.json").read_text())
    assert report["x"] == 1
    _check(report["versions"])
