"""Local worker processes that never outlive their parent and never hang it: used by
`sweep` (its trials), `solve` (SHAPE and CORNER per photo, the precise side fits) and
anything else that spreads work over processes.

- Each worker watches its parent: a worker whose parent has died (SIGKILL, an
  out-of-memory kill, a crash) exits by itself within about `PARENT_POLL_S`, so no worker
  (and, once they are gone, no multiprocessing resource tracker) is left behind.
- Workers ignore Ctrl-C and leave SIGTERM at its default: both are the parent's to
  handle, and the parent terminates and reaps them on its way out.
- `run_each` gives each worker its own one-process pool, fed one item at a time, so a
  worker that dies is known by the item it was running, and its death is reported for
  that item instead of hanging or breaking the others.
- Workers are started with "spawn": a forked child of a process whose OpenCV or BLAS
  threads hold a lock can deadlock on its first call.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

PARENT_POLL_S = 0.5
"""How often a worker checks that its parent is still alive, s."""

WORKER_ORPHANED_EXIT = 3
"""Exit status of a worker that found its parent gone."""


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent_pid:  # re-parented: the parent is gone
            os._exit(WORKER_ORPHANED_EXIT)


def worker_init(parent_pid: int, initializer: Callable | None = None, initargs: tuple = ()) -> None:
    """A worker's first call: signals left to the parent, the parent watched, then the
    caller's own `initializer(*initargs)`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="jigsawbot-parent-watch", daemon=True).start()
    if initializer is not None:
        initializer(*initargs)


def usable_cores() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _processes(executor: ProcessPoolExecutor) -> list:
    return list((getattr(executor, "_processes", None) or {}).values())


def kill_workers(executor: ProcessPoolExecutor) -> None:
    for proc in _processes(executor):
        try:
            proc.terminate()
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass


def join_workers(executor: ProcessPoolExecutor, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    for proc in _processes(executor):
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)


def _exit_code(executor: ProcessPoolExecutor) -> str:
    codes = [p.exitcode for p in _processes(executor) if p.exitcode is not None]
    return f", exit code {codes[0]}" if codes else ""


class WorkerSet:
    """Up to `n` watched one-process pools, kept across several `run_each` calls (the
    stages of one command pay the workers' start-up once), and terminated and reaped by
    `close` (on leaving a `with` block)."""

    def __init__(self, n: int, start_method: str = "spawn"):
        self.n = max(1, int(n))
        self._ctx = multiprocessing.get_context(start_method)
        self._pools: list[ProcessPoolExecutor | None] = [None] * self.n

    def __enter__(self) -> "WorkerSet":
        return self

    def __exit__(self, kind, exc, tb) -> None:
        self.close(kill=exc is not None)

    def pool(self, slot: int) -> ProcessPoolExecutor:
        if self._pools[slot] is None:
            self._pools[slot] = ProcessPoolExecutor(
                max_workers=1, mp_context=self._ctx, initializer=worker_init, initargs=(os.getpid(),)
            )
        return self._pools[slot]

    def died(self, slot: int) -> str:
        """Forget the pool of `slot`, whose worker died; ', exit code N' when known."""
        time.sleep(0.05)  # let the pool notice the exit code
        pool, self._pools[slot] = self._pools[slot], None
        detail = _exit_code(pool)
        pool.shutdown(wait=False, cancel_futures=True)
        return detail

    def close(self, kill: bool = False) -> None:
        pools = [p for p in self._pools if p is not None]
        self._pools = [None] * self.n
        if kill:
            for pool in pools:
                kill_workers(pool)
            for pool in pools:
                join_workers(pool)
        for pool in pools:
            pool.shutdown(wait=True, cancel_futures=True)


def count(workers: "int | WorkerSet") -> int:
    """How many workers `workers` (a number or a `WorkerSet`) stands for."""
    return workers.n if isinstance(workers, WorkerSet) else int(workers)


def _setup(initializer: Callable, initargs: tuple) -> None:
    initializer(*initargs)


def run_each(
    items: Iterable,
    task: Callable,
    workers: "int | WorkerSet",
    on_result: Callable,
    on_error: Callable,
    on_died: Callable,
    *,
    initializer: Callable | None = None,
    initargs: tuple = (),
    start_method: str = "spawn",
) -> None:
    """Run `task(item)` for each item on up to `workers` watched processes (a number, or
    a `WorkerSet` kept by the caller across calls; see the module's text). Each worker
    first runs `initializer(*initargs)`. Called in this process, in completion order:
    `on_result(item, result)`; `on_error(item, exc)` for an exception raised by the task
    (or a result that does not pickle); `on_died(item, detail)` when the worker running
    it died (`detail` names its exit code), after which its pool is replaced. Any
    exception here, including one raised by a callback, Ctrl-C or SIGTERM turned into
    one, terminates and reaps every worker before it propagates."""
    queue = deque(items)
    own = not isinstance(workers, WorkerSet)
    pools = WorkerSet(workers, start_method) if own else workers
    slots = min(pools.n, len(queue))
    ready = [False] * slots
    inflight: dict = {}

    def submit(slot: int) -> None:
        pool = pools.pool(slot)
        if initializer is not None and not ready[slot]:
            pool.submit(_setup, initializer, initargs)  # runs first: one process, tasks in order
        ready[slot] = True
        item = queue.popleft()
        inflight[pool.submit(task, item)] = (slot, item)

    try:
        for slot in range(slots):
            submit(slot)
        while inflight:
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            for fut in done:
                slot, item = inflight.pop(fut)
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    ready[slot] = False
                    on_died(item, pools.died(slot))
                except Exception as exc:  # noqa: BLE001 - the caller decides what a failed item is
                    on_error(item, exc)
                else:
                    on_result(item, result)
                if queue:
                    submit(slot)
    except BaseException:
        pools.close(kill=True)
        raise
    if own:
        pools.close()
