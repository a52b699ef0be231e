"""Where a sweep's trials run: `execute_trial` (one trial, anywhere, never raising), and
the executors that feed it: in this process, in local worker processes, on Ray.

Local workers are `jigsawbot.workers`' watched processes: a worker whose sweep process
has died (SIGKILL, a crash) exits by itself within about a second, so no worker (and,
once they are gone, no multiprocessing resource tracker) outlives its sweep."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from contextlib import contextmanager
from functools import partial
from pathlib import Path

from jigsawbot.experiments.errors import SweepError, TrialUnavailable
from jigsawbot.experiments.grid import TrialSpec
from jigsawbot.experiments.triallog import STATUS_CRASHED, STATUS_OK, crashed_row, make_row
from jigsawbot.workers import run_each

TrialFn = Callable[[TrialSpec], Mapping]
OnRow = Callable[[dict], None]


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


def run_inline(pending: Sequence[TrialSpec], trial_fn: TrialFn, timeout_s: float | None, on_row: OnRow) -> None:
    """Run the trials one after the other in this process (`--workers 0`, for debugging)."""
    for spec in pending:
        on_row(execute_trial(trial_fn, spec, timeout_s))


# --- local worker processes ---------------------------------------------------------------


def run_local(
    pending: Sequence[TrialSpec],
    trial_fn: TrialFn,
    workers: int,
    timeout_s: float | None,
    on_row: OnRow,
    start_method: str = "spawn",
) -> None:
    """Each worker is its own one-process pool, fed one trial at a time
    (`jigsawbot.workers.run_each`): a trial that kills its process breaks only its own
    pool, is recorded as crashed, and the pool is replaced; the others run on
    undisturbed. Any exception here (Ctrl-C, SIGTERM turned into one by the sweep)
    terminates and reaps every worker before it propagates."""
    run_each(
        pending,
        partial(execute_trial, trial_fn, timeout_s=timeout_s),
        workers,
        on_result=lambda spec, row: on_row(row),
        on_error=lambda spec, exc: on_row(crashed_row(spec, _error_text(exc))),  # e.g. a result that does not pickle
        on_died=lambda spec, detail: on_row(crashed_row(spec, f"worker process died while running this trial{detail}")),
        start_method=start_method,
    )


# --- Ray -------------------------------------------------------------------------------------


def _import_ray():
    try:
        import ray
    except ImportError:
        raise TrialUnavailable(
            "--ray needs the ray package, which is not installed; install it with "
            "`pip install 'jigsawbot[ray]'` (or `pip install ray`)"
        ) from None
    return ray


def run_ray(
    pending: Sequence[TrialSpec],
    trial_fn: TrialFn,
    address: str,
    timeout_s: float | None,
    on_row: OnRow,
    ray_init_kwargs: Mapping | None = None,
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
