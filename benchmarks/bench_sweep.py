"""Sweep throughput: trials per hour with 1 and 2 local workers (median of several runs),
printed as JSON.

    python benchmarks/bench_sweep.py                       # the real assembly
    python benchmarks/bench_sweep.py --trial synthetic --trial-ms 200
    python benchmarks/bench_sweep.py --trial mypkg.mod:fn --trials 8 --repeats 3 --workers 1,2

`--trial` takes MODULE:FUNCTION (a trial function: TrialSpec -> dict), default
`jigsawbot.experiments.trial:run_assembly_trial`; `synthetic` is a CPU-bound stand-in of
`--trial-ms` milliseconds that measures the engine itself (process start-up, pickling,
the fsynced CSV row). Each run is a fresh sweep folder, so worker start-up is counted
as a real sweep pays it."""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

from _report import emit

from jigsawbot.experiments.sweep import Grid, run_sweep


def synthetic_trial(spec) -> dict:
    """Busy-loop for $BENCH_TRIAL_MS milliseconds of CPU, then report a threshold result."""
    budget = float(os.environ.get("BENCH_TRIAL_MS", "100")) / 1000.0
    t0 = time.perf_counter()
    x = 0
    while time.perf_counter() - t0 < budget:
        x += sum(i * i for i in range(1000))
    return {"success": spec.rot_error_deg < 4.0, "wall_time_s": time.perf_counter() - t0, "sim_time_s": 0.0}


def _load(spec: str):
    if spec == "synthetic":
        return synthetic_trial
    from jigsawbot.cli.experiments import load_trial_function

    return load_trial_function(spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trial", default="jigsawbot.experiments.trial:run_assembly_trial", help="MODULE:FUNCTION or 'synthetic'")
    ap.add_argument("--trial-ms", type=float, default=100.0, help="CPU time of one synthetic trial, ms")
    ap.add_argument("--trials", type=int, default=8, help="trials per run")
    ap.add_argument("--repeats", type=int, default=3, help="runs per worker count (the median is reported)")
    ap.add_argument("--workers", default="1,2", help="comma list of worker counts")
    args = ap.parse_args(argv)

    os.environ["BENCH_TRIAL_MS"] = str(args.trial_ms)
    fn = _load(args.trial)
    if args.trial == "jigsawbot.experiments.trial:run_assembly_trial":
        from jigsawbot.experiments.trial import check_available

        check_available()
    # rot errors 0, 1, 2, ... (the paper's range and past it), one seed each, cycling.
    rots = tuple(float(i % 6) for i in range(args.trials))
    grid_rots = tuple(sorted(set(rots)))
    seeds = -(-args.trials // len(grid_rots))
    results = []
    for workers in (int(w) for w in args.workers.split(",")):
        runs = []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
                grid = Grid(grid_rots, trials=seeds)
                t0 = time.perf_counter()
                res = run_sweep(grid, fn, Path(tmp), workers=workers, progress=False)
                elapsed = time.perf_counter() - t0
                from jigsawbot.experiments.sweep import TrialLog

                rows = TrialLog(Path(tmp) / "trials.csv").read()
            walls = [float(r["runner_wall_time_s"]) for r in rows if r["runner_wall_time_s"]]
            runs.append({
                "trials": res.ran,
                "crashed": res.crashed,
                "elapsed_s": round(elapsed, 3),
                "trials_per_hour": round(3600.0 * res.ran / elapsed, 1),
                "median_trial_wall_time_s": round(statistics.median(walls), 4) if walls else None,
            })
            print(f"workers={workers}: {runs[-1]}", file=sys.stderr)
        results.append({
            "workers": workers,
            "trials_per_hour_median": statistics.median(r["trials_per_hour"] for r in runs),
            "elapsed_s_median": statistics.median(r["elapsed_s"] for r in runs),
            "runs": runs,
        })
    by = {r["workers"]: r["trials_per_hour_median"] for r in results}
    all_crashed = all(run["crashed"] == run["trials"] for r in results for run in r["runs"])
    emit({
        "benchmark": "sweep_trials_per_hour",
        "trial_fn": args.trial if args.trial != "synthetic" else f"synthetic ({args.trial_ms:g} ms CPU)",
        "trials_per_run": seeds * len(grid_rots),
        "repeats": args.repeats,
        "results": results,
        "speedup_2_over_1": round(by[2] / by[1], 3) if 1 in by and 2 in by else None,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "warning": "every trial crashed: these are not assembly timings (see trials.csv errors)" if all_crashed else None,
    }, None)
    return 1 if all_crashed else 0


if __name__ == "__main__":
    sys.exit(main())
