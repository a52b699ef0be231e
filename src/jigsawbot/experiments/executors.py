"""Where a sweep's trials run: `execute_trial` (one trial, anywhere, never raising), and
the executors that feed it: in this process, in local worker processes, on Ray.

Local workers watch their parent: a worker whose sweep process has died (SIGKILL, a
crash) exits by itself within about a second, so no worker (and, once they are gone, no
multiprocessing resource tracker) outlives its sweep."""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from pathlib import Path

from jigsawbot.experiments.errors import SweepError, TrialUnavailable
from jigsawbot.experiments.grid import TrialSpec
from jigsawbot.experiments.triallog import STATUS_CRASHED, STATUS_OK, crashed_row, make_row

TrialFn = Callable[[TrialSpec], Mapping]
OnRow = Callable[[dict], None]

PARENT_POLL_S = 0.5
"""How often a local worker checks that its sweep process is still alive, s."""

WORKER_ORPHANED_EXIT = 3
"""Exit status of a local worker that found its sweep process gone."""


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


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent_pid:  # re-parented: the sweep process is gone
            os._exit(WORKER_ORPHANED_EXIT)


def _worker_init(parent_pid: int) -> None:
    # Ctrl-C and SIGTERM are the parent's to handle: it stops the workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="jigsawbot-parent-watch", daemon=True).start()


def _kill_workers(executor: ProcessPoolExecutor) -> None:
    for proc in list((getattr(executor, "_processes", None) or {}).values()):
        try:
            proc.terminate()
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass


def _join_workers(executor: ProcessPoolExecutor, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    for proc in list((getattr(executor, "_processes", None) or {}).values()):
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)


def _exit_codes(executor: ProcessPoolExecutor) -> str:
    codes = [p.exitcode for p in (getattr(executor, "_processes", None) or {}).values() if p.exitcode is not None]
    return f", exit code {codes[0]}" if codes else ""


def run_local(
    pending: Sequence[TrialSpec],
    trial_fn: TrialFn,
    workers: int,
    timeout_s: float | None,
    on_row: OnRow,
    start_method: str = "spawn",
) -> None:
    """Each worker is its own one-process pool, fed one trial at a time: a trial that
    kills its process breaks only its own pool, is recorded as crashed, and the pool is
    replaced; the others run on undisturbed. Any exception here (Ctrl-C, SIGTERM turned
    into one by the sweep) terminates and reaps every worker before it propagates."""
    ctx = multiprocessing.get_context(start_method)
    queue = deque(pending)
    pools: list[ProcessPoolExecutor | None] = [None] * min(workers, len(queue))
    inflight: dict = {}

    def submit(slot: int) -> None:
        if pools[slot] is None:
            pools[slot] = ProcessPoolExecutor(
                max_workers=1, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),)
            )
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
        for pool in pools:
            if pool is not None:
                _join_workers(pool)
        raise
    finally:
        for pool in pools:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)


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
