"""The `--ray` path of the sweep engine on a local Ray instance (ray.init starts one):
the same rows as the local workers, crashes recorded, resume across backends."""

import csv
import os
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'jigsawbot[ray]'); the --ray path is untested here")

import _trials  # noqa: E402
from jigsawbot.experiments.summary import write_summary  # noqa: E402
from jigsawbot.experiments.sweep import Grid, run_sweep  # noqa: E402

TESTS = str(Path(__file__).resolve().parent)


def test_sweep_on_local_ray(tmp_path, monkeypatch):
    # The Ray workers import the trial function's module by name: put tests/ on their path.
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [TESTS, os.environ.get("PYTHONPATH")])))
    out = tmp_path / "sweep"
    grid = Grid((0.0, 1.0, 2.0, 3.0, 5.0), trials=3)
    init = {"num_cpus": 2, "include_dashboard": False, "log_to_driver": False}
    result = run_sweep(grid, _trials.exiting_trial, out, ray_address="local", progress=False, ray_init_kwargs=init,
                       experiment="doubles")
    write_summary(out)
    assert not ray.is_initialized()  # the instance the sweep started is shut down
    assert result.ran == grid.n_trials == 15
    with (out / "trials.csv").open(newline="") as f:
        rows = {(float(r["rot_error_deg"]), int(r["seed"])): r for r in csv.DictReader(f)}
    assert len(rows) == 15
    assert rows[(1.0, 1)]["status"] == "crashed" and rows[(1.0, 1)]["error"].startswith("ray: ")
    assert all(rows[(2.0, s)]["status"] == "crashed" and "RuntimeError" in rows[(2.0, s)]["error"] for s in range(3))
    assert rows[(0.0, 0)]["status"] == "ok" and rows[(0.0, 0)]["success"] == "True"
    assert (out / "success_vs_rotation.png").exists()
    # Resuming locally skips what Ray finished.
    again = run_sweep(Grid((0.0, 1.0, 2.0, 3.0, 5.0), trials=4), _trials.threshold_trial, out, workers=1, progress=False,
                      experiment="doubles")
    assert (again.skipped, again.ran) == (15, 5)
