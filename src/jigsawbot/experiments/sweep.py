"""Sweeps: a grid of injected vision errors x seeds -> trials, run in local processes (or
on a Ray cluster), one CSV row per trial written as soon as it finishes.

The engine knows nothing about robots: a *trial function* is any picklable top-level
callable `fn(spec: TrialSpec) -> dict` of flat results (see `RESULT_FIELDS` for the keys
the summary understands). `jigsawbot.experiments.trial.run_assembly_trial` runs one real
assembly.

Files in the sweep folder DIR:

- `sweep.json`: the grid, the command that made the sweep and a log of each invocation
  (start, end, trials run, workers) from which trials per hour follow;
- `trials.csv`: one row per finished trial, appended, flushed and fsynced as each trial
  ends, so an interrupted sweep loses nothing and a rerun skips the finished keys. A
  trial that raises, times out or kills its worker process is a row with
  `status=crashed` and the error text; it never stops the sweep;
- `summary.csv` / `summary.json` and the plots, written by `write_summary` at the end.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

from jigsawbot.errors import ConfigError
from jigsawbot.experiments.errors import RunDataError, SweepError, TrialUnavailable

RESULT_FIELDS = (
    "success",  # bool: the assembly met the success criteria
    "failure_reason",  # short code, "" on success
    "position_error_mm",  # piece 2 against its true mated pose
    "rotation_error_deg",
    "tilt_error_deg",
    "piece1_displacement_mm",
    "slipped",  # bool: a piece slipped on the magnets
    "peak_horizontal_force_n",
    "peak_force_n",
    "rotation_error_removed",  # bool, or None when no elbow hit occurred
    "elbow_hit",  # bool or None
    "sim_time_s",
    "wall_time_s",  # the trial's own wall time; the engine's is runner_wall_time_s
)
"""The result keys a trial function returns that the summary, plots and report read.
Any may be missing (the cell is left empty); other keys go to the `extra` JSON column."""

SPEC_FIELDS = ("key", "rot_error_deg", "trans_error_mm", "clearance_mm", "trial", "seed")
RUNNER_FIELDS = ("runner_wall_time_s", "finished_unix", "host", "pid")
CSV_FIELDS = SPEC_FIELDS + ("status", "error") + RESULT_FIELDS + RUNNER_FIELDS + ("extra",)
"""The columns of trials.csv."""

STATUS_OK = "ok"
STATUS_CRASHED = "crashed"

TrialFn = Callable[["TrialSpec"], Mapping]


# --- the grid ---------------------------------------------------------------------------


def _fmt(x: float | None) -> str:
    if x is None:
        return "default"
    x = round(float(x), 9) + 0.0  # +0.0 turns -0.0 into 0.0
    return format(x, ".9g")


def trial_key(rot_error_deg: float, trans_error_mm: float, clearance_mm: float | None, seed: int) -> str:
    """The stable identity of a trial: its grid cell and its seed (the same key in any
    sweep means the same assembly)."""
    return f"rot={_fmt(rot_error_deg)};trans={_fmt(trans_error_mm)};clr={_fmt(clearance_mm)};seed={int(seed)}"


@dataclass(frozen=True)
class TrialSpec:
    """One trial: the errors injected into the vision solution, the puzzle clearance and
    the seed of the cell and puzzle.

    rot_error_deg: rotation error added to the match (eq. 25), degrees; trans_error_mm:
    magnitude of the translation error added, mm (its direction is the trial's to draw
    from the seed); clearance_mm: the puzzle's fit clearance, mm, None for the cell's
    default; trial: index of the seed within the cell; seed: the random seed; run_dir:
    a folder for the run's own files when the sweep keeps them (not part of the key)."""

    rot_error_deg: float
    trans_error_mm: float
    clearance_mm: float | None
    trial: int
    seed: int
    run_dir: str | None = field(default=None, compare=False)

    @property
    def key(self) -> str:
        return trial_key(self.rot_error_deg, self.trans_error_mm, self.clearance_mm, self.seed)


@dataclass(frozen=True)
class Grid:
    """A sweep's grid: every combination of rotation error, translation error and
    clearance, each with `trials` seeds `seed_base, seed_base + 1, ...` (the same seeds
    in every cell, so cells differ only by the injected error)."""

    rot_errors_deg: tuple[float, ...]
    trans_errors_mm: tuple[float, ...] = (0.0,)
    clearances_mm: tuple[float | None, ...] = (None,)
    trials: int = 20
    seed_base: int = 0

    def __post_init__(self):
        for name in ("rot_errors_deg", "trans_errors_mm", "clearances_mm"):
            values = tuple(getattr(self, name))
            object.__setattr__(self, name, values)
            if not values:
                raise ConfigError(f"grid {name} is empty; give at least one value")
            if len(set(values)) != len(values):
                raise ConfigError(f"grid {name} = {values} repeats a value")
        if any(v is not None and v < 0 for v in self.trans_errors_mm + self.clearances_mm):
            raise ConfigError("translation errors and clearances must be >= 0 mm")
        if self.trials < 1:
            raise ConfigError(f"trials must be >= 1, got {self.trials}")

    @property
    def n_trials(self) -> int:
        return len(self.rot_errors_deg) * len(self.trans_errors_mm) * len(self.clearances_mm) * self.trials

    def specs(self) -> list[TrialSpec]:
        """All trials, seed-major: the first seed of every cell, then the second, ... so
        a sweep stopped early has covered the whole grid with fewer seeds."""
        return [
            TrialSpec(rot, trans, clr, i, self.seed_base + i)
            for i in range(self.trials)
            for clr in self.clearances_mm
            for trans in self.trans_errors_mm
            for rot in self.rot_errors_deg
        ]

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: Mapping) -> Grid:
        return cls(
            rot_errors_deg=tuple(d["rot_errors_deg"]),
            trans_errors_mm=tuple(d.get("trans_errors_mm", (0.0,))),
            clearances_mm=tuple(d.get("clearances_mm", (None,))),
            trials=int(d.get("trials", 1)),
            seed_base=int(d.get("seed_base", 0)),
        )


def parse_values(text: str, name: str = "values") -> tuple[float, ...]:
    """Parse a CLI list of values: comma-separated numbers and `start:stop:step` ranges
    (stop included when it lands on the grid, within 1e-9 of a step), e.g. "0:6:0.5",
    "0,1,2.5", "0:2:1,4.6". Values are rounded to 9 decimals, sorted and unique."""
    values: list[float] = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        parts = item.split(":")
        try:
            nums = [float(p) for p in parts]
        except ValueError:
            raise ConfigError(f"{name}: {item!r} is not a number or a start:stop:step range") from None
        if len(nums) == 1:
            values.append(nums[0])
        elif len(nums) == 3:
            start, stop, step = nums
            if step <= 0:
                raise ConfigError(f"{name}: step of {item!r} must be > 0")
            if stop < start:
                raise ConfigError(f"{name}: stop of {item!r} is below its start")
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            values.extend(start + i * step for i in range(count))
        else:
            raise ConfigError(f"{name}: {item!r} should be a number or start:stop:step")
    if not values:
        raise ConfigError(f"{name}: no values in {text!r}")
    return tuple(sorted({round(v, 9) + 0.0 for v in values}))


# --- one trial ---------------------------------------------------------------------------


class TrialTimeout(Exception):
    """A trial ran past the sweep's per-trial time limit."""


@contextmanager
def _time_limit(seconds: float | None):
    # SIGALRM interrupts Python code (MuJoCo steps return to Python often); only in the
    # main thread of a Unix process, which is where pool and Ray workers run tasks.
    if not seconds or threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGALRM"):
        yield
        return

    def _raise(signum, frame):
        raise TrialTimeout(f"trial ran past the {seconds:g} s time limit")

    old = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _error_text(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno} in {tb[-1].name})" if tb else ""
    text = f"{type(exc).__name__}: {exc}{where}"
    return " | ".join(text.splitlines())[:2000]


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        try:
            return value.item()
        except (TypeError, ValueError):
            pass
    return json.dumps(value, default=str, separators=(",", ":"))


def make_row(spec: TrialSpec, status: str, error: str = "", result: Mapping | None = None) -> dict:
    """A trials.csv row for a spec, a status and a trial's result dict."""
    row = {
        "key": spec.key,
        "rot_error_deg": spec.rot_error_deg,
        "trans_error_mm": spec.trans_error_mm,
        "clearance_mm": "" if spec.clearance_mm is None else spec.clearance_mm,
        "trial": spec.trial,
        "seed": spec.seed,
        "status": status,
        "error": error,
    }
    result = dict(result or {})
    for k in RESULT_FIELDS:
        row[k] = _cell(result.pop(k, None))
    extra = {k: v for k, v in result.items() if k not in row}
    row["extra"] = json.dumps(extra, default=str, separators=(",", ":")) if extra else ""
    row.update({"runner_wall_time_s": "", "finished_unix": "", "host": "", "pid": ""})
    return row


def crashed_row(spec: TrialSpec, error: str, runner_wall_time_s: float | None = None, host: str = "", pid="") -> dict:
    row = make_row(spec, STATUS_CRASHED, error)
    row.update(
        runner_wall_time_s="" if runner_wall_time_s is None else runner_wall_time_s,
        finished_unix=time.time(),
        host=host or socket.gethostname(),
        pid=pid,
    )
    return row


def execute_trial(trial_fn: TrialFn, spec: TrialSpec, timeout_s: float | None = None) -> dict:
    """Run one trial where this function is called (a pool or Ray worker) and return its
    trials.csv row. An exception (or a time-out) becomes a crashed row; it never
    propagates."""
    t0 = time.perf_counter()
    try:
        with _time_limit(timeout_s):
            result = trial_fn(spec)
        if not isinstance(result, Mapping):
            raise TypeError(f"trial function returned {type(result).__name__}, expected a dict of results")
        row = make_row(spec, STATUS_OK, "", result)
    except Exception as exc:  # noqa: BLE001 - a failing trial is data, not a stop
        row = make_row(spec, STATUS_CRASHED, _error_text(exc))
    row.update(
        runner_wall_time_s=time.perf_counter() - t0,
        finished_unix=time.time(),
        host=socket.gethostname(),
        pid=os.getpid(),
    )
    return row


# --- trials.csv ---------------------------------------------------------------------------


class TrialLog:
    """DIR/trials.csv: read what is there, append rows durably (flush + fsync each)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.fieldnames = list(CSV_FIELDS)
        if self.path.exists() and self.path.stat().st_size > 0:
            self._repair_tail()
            with self.path.open(newline="") as f:
                header = next(csv.reader(f), None)
            if not header or "key" not in header or "status" not in header:
                raise RunDataError(f"{self.path}: not a trials file (header {header!r}); use another --out folder")
            self.fieldnames = header

    def _repair_tail(self) -> None:
        # A sweep killed while writing leaves a partial last line: drop it (that trial
        # simply runs again) so the next row does not glue onto it.
        with self.path.open("rb+") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - 1))
            if f.read(1) == b"\n":
                return
            f.seek(0)
            data = f.read()
            cut = data.rfind(b"\n") + 1
            f.truncate(cut)

    def read(self) -> list[dict]:
        """All complete rows, in file order (rows with a wrong number of fields skipped)."""
        if not self.path.exists():
            return []
        with self.path.open(newline="") as f:
            reader = csv.DictReader(f)
            return [row for row in reader if None not in row and None not in row.values() and row.get("key")]

    def append(self, row: Mapping) -> None:
        new = not self.path.exists() or self.path.stat().st_size == 0
        with self.path.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.fieldnames, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow({k: row.get(k, "") for k in self.fieldnames})
            f.flush()
            os.fsync(f.fileno())


def latest_rows(rows: Iterable[Mapping]) -> dict[str, Mapping]:
    """The last row of each key (a retried crash replaces the earlier row)."""
    out: dict[str, Mapping] = {}
    for row in rows:
        out[row["key"]] = row
    return out


@contextmanager
def _folder_lock(out_dir: Path):
    import fcntl

    lock_path = out_dir / ".sweep.lock"
    f = lock_path.open("a+")
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepError(f"another sweep is writing to {out_dir}; wait for it or use another --out folder") from None
        yield
    finally:
        f.close()


# --- executors ---------------------------------------------------------------------------


def _worker_init() -> None:
    # Ctrl-C is the parent's to handle: it stops the workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _kill_workers(executor: ProcessPoolExecutor) -> None:
    for proc in list(getattr(executor, "_processes", {}).values()):
        try:
            proc.terminate()
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass


def _exit_codes(executor: ProcessPoolExecutor) -> str:
    codes = [p.exitcode for p in getattr(executor, "_processes", {}).values() if p.exitcode is not None]
    return f", exit code {codes[0]}" if codes else ""


def _run_local(
    pending: Sequence[TrialSpec],
    trial_fn: TrialFn,
    workers: int,
    timeout_s: float | None,
    on_row: Callable[[dict], None],
    start_method: str,
) -> None:
    """Each worker is its own one-process pool, fed one trial at a time: a trial that
    kills its process breaks only its own pool, is recorded as crashed, and the pool is
    replaced; the others run on undisturbed."""
    ctx = multiprocessing.get_context(start_method)
    queue = deque(pending)
    pools: list[ProcessPoolExecutor | None] = [None] * min(workers, len(queue))
    inflight: dict = {}

    def submit(slot: int) -> None:
        if pools[slot] is None:
            pools[slot] = ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=_worker_init)
        spec = queue.popleft()
        inflight[pools[slot].submit(execute_trial, trial_fn, spec, timeout_s)] = (slot, spec)

    try:
        for slot in range(len(pools)):
            submit(slot)
        while inflight:
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            for fut in done:
                slot, spec = inflight.pop(fut)
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    time.sleep(0.05)  # let the pool notice the exit code
                    row = crashed_row(spec, f"worker process died while running this trial{_exit_codes(pools[slot])}")
                    pools[slot].shutdown(wait=False, cancel_futures=True)
                    pools[slot] = None
                except Exception as exc:  # noqa: BLE001 - e.g. a result that does not pickle
                    row = crashed_row(spec, _error_text(exc))
                on_row(row)
                if queue:
                    submit(slot)
    except BaseException:
        for pool in pools:
            if pool is not None:
                _kill_workers(pool)
        raise
    finally:
        for pool in pools:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise TrialUnavailable(
            "--ray needs the ray package, which is not installed; install it with "
            "`pip install 'jigsawbot[ray]'` (or `pip install ray`)"
        ) from None
    return ray


def _run_ray(
    pending: Sequence[TrialSpec],
    trial_fn: TrialFn,
    address: str,
    timeout_s: float | None,
    on_row: Callable[[dict], None],
    ray_init_kwargs: Mapping | None,
) -> None:
    """Run the trials as Ray tasks (one CPU each, never retried: a crash is data). The
    trial function's module must be importable on the cluster's workers (install
    jigsawbot there, or pass a `runtime_env` in `ray_init_kwargs`)."""
    ray = _import_ray()
    started = not ray.is_initialized()
    if started:
        try:
            ray.init(address=address, **dict(ray_init_kwargs or {}))
        except Exception as exc:  # noqa: BLE001 - ray raises several kinds here
            raise SweepError(f"could not connect to the Ray cluster at {address!r}: {exc}") from exc
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(execute_trial)
        fn_ref = ray.put(trial_fn)
        window = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        queue = deque(pending)
        inflight: dict = {}
        try:
            while queue or inflight:
                while queue and len(inflight) < window:
                    spec = queue.popleft()
                    inflight[remote.remote(fn_ref, spec, timeout_s)] = spec
                ready, _ = ray.wait(list(inflight), num_returns=1)
                for ref in ready:
                    spec = inflight.pop(ref)
                    try:
                        row = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - WorkerCrashedError, node lost, ...
                        row = crashed_row(spec, f"ray: {type(exc).__name__}: {' | '.join(str(exc).splitlines())[:1500]}")
                    on_row(row)
        except BaseException:
            for ref in inflight:
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001
                    pass
            raise
    finally:
        if started:
            ray.shutdown()


# --- the sweep -------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepResult:
    """What one `run_sweep` call did."""

    out_dir: Path
    total: int  # trials in the grid
    skipped: int  # already in trials.csv
    ran: int  # finished by this call
    crashed: int  # of those, crashed
    elapsed_s: float
    summary_csv: Path | None

    @property
    def trials_per_hour(self) -> float:
        return 3600.0 * self.ran / self.elapsed_s if self.ran and self.elapsed_s > 0 else math.nan


def _fn_name(fn) -> str:
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"


def _write_json(path: Path, data: Mapping) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    os.replace(tmp, path)


def read_sweep_json(out_dir: Path | str) -> dict:
    """DIR/sweep.json ({} when absent); `RunDataError` when unreadable."""
    path = Path(out_dir) / "sweep.json"
    if not path.exists():
        return {}
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise RunDataError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None


def run_sweep(
    grid: Grid,
    trial_fn: TrialFn,
    out_dir: Path | str,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    *,
    command: str | None = None,
    timeout_s: float | None = None,
    retry_crashed: bool = False,
    keep_runs: bool = False,
    theoretical_limit_deg: float | None = None,
    summarize: bool = True,
    start_method: str = "spawn",
    ray_init_kwargs: Mapping | None = None,
) -> SweepResult:
    """Run every trial of `grid` not yet in DIR/trials.csv and summarise.

    trial_fn: a picklable top-level callable `fn(TrialSpec) -> dict` (keys: `RESULT_FIELDS`,
    others kept in the `extra` column); workers: local worker processes (default: the
    CPU count; 0 runs trials in this process, for debugging: a trial that kills its
    process then kills the sweep); ray_address: run on the Ray cluster at this address
    instead ("local" starts a private local instance); progress: a tqdm bar on stderr;
    command: the command line to record in sweep.json; timeout_s: per-trial time limit
    (a trial past it is recorded as crashed); retry_crashed: run again the trials whose
    last row is crashed; keep_runs: give each trial a run folder DIR/runs/<key> (in
    `TrialSpec.run_dir`); theoretical_limit_deg: the predicted tolerance drawn on the
    plots (default: eq. 27 via `jigsawbot.paper` for a 0.25 in pseudo radius);
    start_method: multiprocessing start method of the local workers.

    Ctrl-C stops the workers; every row written so far stays, and a rerun with the same
    arguments continues where it stopped.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 0:
        raise ConfigError(f"workers must be >= 0, got {workers}")
    with _folder_lock(out_dir):
        log = TrialLog(out_dir / "trials.csv")
        finished = latest_rows(log.read())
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

        meta = read_sweep_json(out_dir)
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
            "interrupted": False,
        }
        meta.setdefault("created_unix", invocation["started_unix"])
        meta.setdefault("command", invocation["command"])  # the command that made the sweep
        meta.update(grid=grid.to_json(), trial_fn=_fn_name(trial_fn), last_command=invocation["command"])
        meta.setdefault("invocations", []).append(invocation)
        _write_json(out_dir / "sweep.json", meta)

        counts = {"ran": 0, "crashed": 0, "success": 0}
        bar = _progress_bar(len(specs), len(specs) - len(pending), progress)

        def on_row(row: dict) -> None:
            log.append(row)
            counts["ran"] += 1
            counts["crashed"] += row["status"] == STATUS_CRASHED
            counts["success"] += row["status"] == STATUS_OK and str(row.get("success")).lower() == "true"
            bar.update(1)
            bar.set_postfix(ok=counts["ran"] - counts["crashed"], crashed=counts["crashed"],
                            success=counts["success"], refresh=False)

        t0 = time.perf_counter()
        try:
            if not pending:
                pass
            elif ray_address:
                _run_ray(pending, trial_fn, ray_address, timeout_s, on_row, ray_init_kwargs)
            elif workers == 0:
                for spec in pending:
                    on_row(execute_trial(trial_fn, spec, timeout_s))
            else:
                _run_local(pending, trial_fn, workers, timeout_s, on_row, start_method)
        except KeyboardInterrupt:
            invocation["interrupted"] = True
            raise
        finally:
            bar.close()
            elapsed = time.perf_counter() - t0
            invocation.update(finished_unix=time.time(), elapsed_s=elapsed, ran=counts["ran"], crashed=counts["crashed"])
            _write_json(out_dir / "sweep.json", meta)

    summary_csv = None
    if summarize:
        from jigsawbot.experiments.summary import write_summary

        summary_csv = write_summary(out_dir, theoretical_limit_deg=theoretical_limit_deg).summary_csv
    return SweepResult(out_dir, len(specs), len(specs) - len(pending), counts["ran"], counts["crashed"], elapsed, summary_csv)


def _progress_bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc="sweep", unit="trial", file=sys.stderr,
                disable=not enabled, dynamic_ncols=True, smoothing=0.1)
