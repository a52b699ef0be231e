"""Progress bars for long runs (a sweep's trials, a whole puzzle's pieces): tqdm on stderr,
with the `jigsawbot` logger's console lines written above the bar while it is shown."""

from __future__ import annotations

import logging
import sys
from contextlib import nullcontext


def log_above(bar_shown: bool):
    """While the bar is shown, the `jigsawbot` logger's console lines are written above it
    (through tqdm) instead of through it."""
    if not bar_shown:
        return nullcontext()
    from tqdm.contrib.logging import logging_redirect_tqdm

    return logging_redirect_tqdm(loggers=[logging.getLogger("jigsawbot")])


def progress_bar(total: int, enabled: bool, desc: str, unit: str, initial: int = 0):
    """A tqdm bar on stderr (disabled, and silent, when `enabled` is False)."""
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr,
                disable=not enabled, dynamic_ncols=True, smoothing=0.1)
