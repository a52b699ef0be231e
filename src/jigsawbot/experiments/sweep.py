"""Sweeps: a grid of injected vision errors x seeds -> trials, run in local processes (or
on a Ray cluster), one CSV row per trial written as soon as it finishes. This module is
the orchestration; its parts live beside it:

- `grid`: the grid, its trials (`TrialSpec`) and the CLI syntax of value lists;
- `triallog`: the format of `trials.csv` and `sweep.json`, read by the summary too;
- `lock`: one sweep at a time per folder;
- `executors`: one trial anywhere (`execute_trial`), in this process, in local workers, on Ray.

The engine knows nothing about robots: a *trial function* is any picklable top-level
callable `fn(spec: TrialSpec) -> dict` of flat results (see `RESULT_FIELDS` for the keys
the summary understands). `jigsawbot.experiments.trial.run_assembly_trial` runs one real
assembly.

Files in the sweep folder DIR:

- `sweep.json`: the grid, the trial function, the command that made the sweep and a log
  of each invocation (start, end, trials run, workers) from which trials per hour follow;
- `trials.csv`: one row per finished trial, appended, flushed and fsynced as each trial
  ends, so an interrupted sweep loses nothing and a rerun skips the finished keys. A
  trial that raises, times out or kills its worker process is a row with
  `status=crashed` and the error text; it never stops the sweep;
- `summary.csv` / `summary.json` and the plots, written by
  `jigsawbot.experiments.summary.write_summary` (the CLI calls it after `run_sweep`).
"""

from __future__ import annotations

import logging
import math
import os
import signal
import socket
import threading
import time
from collections.abc import Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from jigsawbot.errors import ConfigError
from jigsawbot.experiments.errors import Interrupted, SweepError
from jigsawbot.experiments.executors import TrialFn, TrialTimeout, execute_trial, run_inline, run_local, run_ray
from jigsawbot.experiments.grid import MAX_TRIALS, Grid, TrialSpec, parse_values, trial_key
from jigsawbot.experiments.lock import folder_lock
from jigsawbot.experiments.progress import log_above, progress_bar
from jigsawbot.experiments.outputs import ensure_output_dir
from jigsawbot.experiments.provenance import versions
from jigsawbot.experiments.triallog import (
    CSV_FIELDS,
    RESULT_FIELDS,
    STATUS_CRASHED,
    STATUS_OK,
    TrialLog,
    latest_rows,
    read_sweep_json,
    write_json,
)

log = logging.getLogger(__name__)

__all__ = [
    "CSV_FIELDS", "MAX_TRIALS", "RESULT_FIELDS", "STATUS_CRASHED", "STATUS_OK", "Grid", "SweepResult",
    "TrialFn", "TrialLog", "TrialSpec", "TrialTimeout", "execute_trial", "latest_rows", "parse_values",
    "read_sweep_json", "run_sweep", "trial_key",
]


@dataclass(frozen=True)
class SweepResult:
    """What one `run_sweep` call did."""

    out_dir: Path
    total: int  # trials in the grid
    skipped: int  # already in trials.csv
    ran: int  # finished by this call
    crashed: int  # of those, crashed
    elapsed_s: float

    @property
    def trials_per_hour(self) -> float:
        return 3600.0 * self.ran / self.elapsed_s if self.ran and self.elapsed_s > 0 else math.nan


def _fn_name(fn) -> str:
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"


@contextmanager
def _sigterm_as_interrupt(out_dir: Path):
    """In the main thread, turn SIGTERM into `Interrupted` for the duration, so a
    terminated sweep stops its workers and records its invocation as a Ctrl-C does."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum, frame):
        raise Interrupted(f"sweep terminated (SIGTERM); the trials finished so far are in {out_dir / 'trials.csv'}; "
                          "rerun the same command to resume", exit_code=128 + signal.SIGTERM)

    old = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def run_sweep(
    grid: Grid,
    trial_fn: TrialFn,
    out_dir: Path | str,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = False,
    *,
    command: str | None = None,
    timeout_s: float | None = None,
    retry_crashed: bool = False,
    keep_runs: bool = False,
    theoretical_limit_deg: float | None = None,
    start_method: str = "spawn",
    ray_init_kwargs: Mapping | None = None,
    experiment: str | None = None,
    max_trials: int | None = MAX_TRIALS,
) -> SweepResult:
    """Run every trial of `grid` not yet in DIR/trials.csv (call
    `jigsawbot.experiments.summary.write_summary(DIR)` afterwards for the summary).

    trial_fn: a picklable top-level callable `fn(TrialSpec) -> dict` (keys: `RESULT_FIELDS`,
    others kept in the `extra` column); workers: local worker processes (default: the
    CPU count; 0 runs trials in this process, for debugging: a trial that kills its
    process then kills the sweep); ray_address: run on the Ray cluster at this address
    instead ("local" starts a private local instance); progress: a tqdm bar on stderr;
    command: the command line to record in sweep.json; timeout_s: per-trial time limit
    (None or 0: no limit; a trial past it is recorded as crashed); retry_crashed: run
    again the trials whose last row is crashed (the summary counts each key once, its
    last row); keep_runs: give each trial a run folder DIR/runs/<key> (in
    `TrialSpec.run_dir`); theoretical_limit_deg: stored in sweep.json for the summary's
    plots; start_method: multiprocessing start method of the local workers;
    experiment: the name of what the trials measure, recorded in sweep.json (default:
    the trial function's `module:name`); a folder whose trials.csv holds another
    experiment's rows is refused; max_trials: refuse larger grids (None: no limit).
    The job's size is logged on `jigsawbot.experiments.sweep` at INFO, each finished
    trial at DEBUG.

    Ctrl-C and SIGTERM stop and reap the workers; every row written so far stays, the
    invocation is marked interrupted, and a rerun with the same arguments continues
    where it stopped. `Interrupted` (a `KeyboardInterrupt`) propagates.
    """
    out_dir = Path(out_dir)
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 0:
        raise ConfigError(f"workers must be >= 0, got {workers}")
    if timeout_s is not None and (not math.isfinite(timeout_s) or timeout_s < 0):
        raise ConfigError(f"timeout must be a finite number of seconds >= 0 (0: no limit), got {timeout_s}")
    grid.check_size(max_trials)
    name = experiment or _fn_name(trial_fn)
    ensure_output_dir(out_dir)
    with folder_lock(out_dir), _sigterm_as_interrupt(out_dir):
        trials_log = TrialLog(out_dir / "trials.csv", writable=True)
        rows = trials_log.read()
        meta = read_sweep_json(out_dir)
        recorded = meta.get("experiment", meta.get("trial_fn"))
        if rows and recorded and recorded != name:
            raise SweepError(
                f"{out_dir / 'trials.csv'} holds trials of {recorded}, not {name}; one trials.csv holds one "
                "experiment: use another --out folder for this one"
            )
        finished = latest_rows(rows)
        if retry_crashed:
            finished = {k: r for k, r in finished.items() if r.get("status") != STATUS_CRASHED}
        specs = grid.specs()
        pending = [s for s in specs if s.key not in finished]
        if keep_runs:
            runs = out_dir / "runs"
            pending = [
                TrialSpec(s.rot_error_deg, s.trans_error_mm, s.clearance_mm, s.trial, s.seed,
                          run_dir=str(runs / s.key.replace(";", "_").replace("=", "")))
                for s in pending
            ]
        where = f"on Ray at {ray_address}" if ray_address else ("in this process" if workers == 0 else f"on {workers} worker(s)")
        log.info("sweep: %s; %d already in %s, %d to run %s",
                 grid.describe(), len(specs) - len(pending), out_dir / "trials.csv", len(pending), where)

        if theoretical_limit_deg is not None:
            meta["theoretical_limit_deg"] = float(theoretical_limit_deg)
            meta["theoretical_limit_source"] = "given"
        invocation = {
            "command": command or f"run_sweep(grid={grid!r}, trial_fn={_fn_name(trial_fn)}, workers={workers})",
            "started_unix": time.time(),
            "finished_unix": None,
            "pending": len(pending),
            "ran": 0,
            "crashed": 0,
            "workers": None if ray_address else workers,
            "ray_address": ray_address,
            "host": socket.gethostname(),
            "cpu_count": os.cpu_count(),
            "versions": versions(),
            "interrupted": False,
        }
        meta.setdefault("created_unix", invocation["started_unix"])
        meta.setdefault("command", invocation["command"])  # the command that made the sweep
        meta.update(grid=grid.to_json(), trial_fn=_fn_name(trial_fn), experiment=name, last_command=invocation["command"])
        meta.setdefault("invocations", []).append(invocation)
        write_json(out_dir / "sweep.json", meta)

        counts = {"ran": 0, "crashed": 0, "success": 0}
        bar = progress_bar(len(specs), progress, "sweep", "trial", initial=len(specs) - len(pending))

        def on_row(row: dict) -> None:
            trials_log.append(row)
            counts["ran"] += 1
            counts["crashed"] += row["status"] == STATUS_CRASHED
            counts["success"] += row["status"] == STATUS_OK and str(row.get("success")).lower() == "true"
            bar.update(1)
            bar.set_postfix(ok=counts["ran"] - counts["crashed"], crashed=counts["crashed"],
                            success=counts["success"], refresh=False)
            log.debug("trial %s %s in %.3f s%s", row["key"], row["status"], row.get("runner_wall_time_s") or 0.0,
                      f": {row['error']}" if row.get("error") else "")

        t0 = time.perf_counter()
        try:
            with log_above(progress):
                if not pending:
                    pass
                elif ray_address:
                    run_ray(pending, trial_fn, ray_address, timeout_s, on_row, ray_init_kwargs)
                elif workers == 0:
                    run_inline(pending, trial_fn, timeout_s, on_row)
                else:
                    run_local(pending, trial_fn, workers, timeout_s, on_row, start_method)
        except KeyboardInterrupt:
            invocation["interrupted"] = True
            raise
        finally:
            bar.close()
            elapsed = time.perf_counter() - t0
            invocation.update(finished_unix=time.time(), elapsed_s=elapsed, ran=counts["ran"], crashed=counts["crashed"])
            write_json(out_dir / "sweep.json", meta)
    return SweepResult(out_dir, len(specs), len(specs) - len(pending), counts["ran"], counts["crashed"], elapsed)
