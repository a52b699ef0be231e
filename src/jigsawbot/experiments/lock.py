"""The lock that keeps two sweeps from writing into one sweep folder at once."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

from jigsawbot.experiments.errors import SweepError


@contextmanager
def folder_lock(out_dir: Path):
    """Hold an exclusive `flock` on DIR/.sweep.lock; `SweepError` if another process holds it.
    The kernel drops the lock when the holder dies, so a killed sweep never leaves it stale."""
    import fcntl

    lock_path = Path(out_dir) / ".sweep.lock"
    f = lock_path.open("a+")
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepError(f"another sweep is writing to {out_dir}; wait for it or use another --out folder") from None
        yield
    finally:
        f.close()
