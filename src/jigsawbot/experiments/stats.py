"""Small statistics for experiment results: the Wilson score interval of a success
rate, and medians and percentiles that skip missing values."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from scipy.stats import binomtest


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval (no continuity correction) of a binomial proportion
    with `successes` out of `n` trials, at the given confidence level.

        centre = (p + z^2 / 2n) / (1 + z^2 / n)
        half   = z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n)

    Computed by `scipy.stats.binomtest(k, n).proportion_ci(method="wilson")`. With n = 0
    nothing is known and (nan, nan) is returned."""
    if n < 0 or successes < 0 or successes > n:
        raise ValueError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if n == 0:
        return (math.nan, math.nan)
    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def rate(successes: int, n: int) -> float:
    """successes / n, nan when n = 0."""
    return successes / n if n else math.nan


def _finite(values: Iterable) -> np.ndarray:
    out = []
    for v in values:
        if v is None or v == "":
            continue
        try:
            f = float(v)
        except (TypeError, ValueError):
            continue
        if math.isfinite(f):
            out.append(f)
    return np.asarray(out, dtype=float)


def median(values: Iterable) -> float:
    """The median of the finite numbers in `values` (None, "", nan skipped); nan if none."""
    return percentile(values, 50.0)


def percentile(values: Iterable, q: float) -> float:
    """The q-th percentile (0-100, linear interpolation) of the finite numbers in
    `values`; nan if there are none."""
    arr = _finite(values)
    return float(np.percentile(arr, q)) if arr.size else math.nan


def count_true(values: Iterable) -> tuple[int, int]:
    """(number true, number known) of boolean flags; None and "" are unknown and skipped.
    Strings "true"/"false" (as read back from CSV) are understood."""
    k = n = 0
    for v in values:
        b = as_bool(v)
        if b is None:
            continue
        n += 1
        k += int(b)
    return k, n


def as_bool(value) -> bool | None:
    """A flag from a result or a CSV cell: True/False, 1/0, "true"/"false"; None or ""
    gives None."""
    if value is None:
        return None
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)):
        return None if isinstance(value, float) and math.isnan(value) else bool(value)
    s = str(value).strip().lower()
    if s in ("true", "1", "yes"):
        return True
    if s in ("false", "0", "no"):
        return False
    return None
