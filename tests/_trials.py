"""Test doubles of the assembly for the sweep tests: cheap but real trial functions
(top-level, so they pickle into worker processes). None of them touches the simulator."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

THRESHOLD_DEG = 4.0


def threshold_trial(spec) -> dict:
    """A stand-in assembly: succeeds below a 4 degree rotation error, with seeded noise
    on the errors and forces, and an elbow hit (removed on even seeds) above 1 degree."""
    rng = np.random.default_rng([spec.seed, int(round(spec.rot_error_deg * 1000)), int(round(spec.trans_error_mm * 1000))])
    jitter = rng.normal(0.0, 0.3)
    success = spec.rot_error_deg + 0.3 * spec.trans_error_mm + jitter < THRESHOLD_DEG
    elbow = spec.rot_error_deg > 1.0
    peak_h = 1.0 + 0.5 * spec.rot_error_deg + abs(rng.normal(0.0, 0.2))
    return {
        "success": bool(success),
        "failure_reason": "" if success else "edge1_not_found",
        "position_error_mm": float(abs(rng.normal(0.1, 0.05))),
        "rotation_error_deg": float(abs(rng.normal(0.1, 0.05))),
        "tilt_error_deg": 0.05,
        "piece1_displacement_mm": 0.1,
        "slipped": bool(peak_h > 3.0),
        "peak_horizontal_force_n": float(peak_h),
        "peak_force_n": float(peak_h * 1.5),
        "rotation_error_removed": (spec.seed % 2 == 0) if elbow else None,
        "elbow_hit": elbow,
        "sim_time_s": 30.0,
        "wall_time_s": 0.001,
        "phases": [{"name": "raw", "start_s": 0.0, "end_s": 1.0, "outcome": "ok"}],
    }


def counting_trial(spec) -> dict:
    """`threshold_trial`, and one file per call in $JIGSAWBOT_TEST_CALLS (to count how
    often each key ran)."""
    calls = Path(os.environ["JIGSAWBOT_TEST_CALLS"])
    name = spec.key.replace(";", "_").replace("=", "")
    with (calls / name).open("a") as f:
        f.write("x\n")
    return threshold_trial(spec)


def raising_trial(spec) -> dict:
    """Raises for rotation errors of 2 degrees; otherwise `threshold_trial`."""
    if spec.rot_error_deg == 2.0:
        raise RuntimeError(f"injected failure at seed {spec.seed}")
    return threshold_trial(spec)


def exiting_trial(spec) -> dict:
    """Kills its own worker process (os._exit) at 1 degree and seed 1; raises at 2 degrees."""
    if spec.rot_error_deg == 1.0 and spec.seed == 1:
        os._exit(13)
    return raising_trial(spec)


def sleeping_trial(spec) -> dict:
    """Sleeps 10 s at 3 degrees (for the time limit); otherwise `threshold_trial`."""
    if spec.rot_error_deg == 3.0:
        import time

        time.sleep(10.0)
    return threshold_trial(spec)


def not_a_dict_trial(spec):
    return [1, 2, 3]


def interrupting_trial(spec) -> dict:
    """Raises KeyboardInterrupt (a Ctrl-C) at 3 degrees, seed 0; otherwise `counting_trial`."""
    if spec.rot_error_deg == 3.0 and spec.seed == 0:
        raise KeyboardInterrupt
    return counting_trial(spec)


def run_assembly(seed, rot_error_deg, trans_error_mm, clearance_mm=0.762, out_dir=None, progress_level=logging.INFO) -> dict:
    """A fake of `jigsawbot.experiments.run.run_assembly`, with its signature."""
    return {"success": rot_error_deg < THRESHOLD_DEG, "seed_seen": seed, "clearance_seen": clearance_mm, "out_dir_seen": out_dir,
            "progress_level_seen": progress_level}


def crash_once_trial(spec) -> dict:
    """Crashes the first time each key at 2 degrees runs (a marker file per key in
    $JIGSAWBOT_TEST_CALLS), succeeds as `threshold_trial` after: a crash that a
    `--retry-crashed` rerun fixes."""
    if spec.rot_error_deg == 2.0:
        marker = Path(os.environ["JIGSAWBOT_TEST_CALLS"]) / spec.key.replace(";", "_").replace("=", "")
        if not marker.exists():
            marker.write_text("crashed once\n")
            raise RuntimeError(f"injected first-run failure at seed {spec.seed}")
    return threshold_trial(spec)


def slow_trial(spec) -> dict:
    """`threshold_trial` after 0.5 s of sleep: a sweep that is still running when a test
    signals it."""
    import time

    time.sleep(0.5)
    return threshold_trial(spec)
