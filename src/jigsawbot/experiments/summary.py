"""A sweep's summary: per grid cell the success rate with its Wilson interval, slip rate,
peak forces, rotation-error removal; the theoretical tolerance; throughput. Written as
DIR/summary.csv, DIR/summary.json and the plots."""

from __future__ import annotations

import csv
import json
import math
import os
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from jigsawbot.experiments import stats
from jigsawbot.experiments.errors import RunDataError
from jigsawbot.experiments.provenance import versions
from jigsawbot.experiments.triallog import STATUS_CRASHED, STATUS_OK, TrialLog, latest_rows, read_sweep_json

PAPER_PSEUDO_RADIUS_IN = 0.25
"""The pseudo radius of the paper's tolerance figure (Section 5: 4 degrees for 0.25 in)."""

SUMMARY_FIELDS = (
    "rot_error_deg",
    "trans_error_mm",
    "clearance_mm",
    "n",  # finished trials (ok + crashed; a crash counts as a failed assembly)
    "successes",
    "rate",
    "wilson_low",
    "wilson_high",
    "crashed",
    "slip_known",
    "slips",
    "slip_rate",
    "slip_wilson_low",
    "slip_wilson_high",
    "peak_horizontal_force_median_n",
    "peak_horizontal_force_p90_n",
    "peak_force_median_n",
    "peak_force_max_n",
    "elbow_hits",
    "removal_known",  # trials with an elbow hit that report rotation_error_removed
    "removals",
    "removal_rate",
    "position_error_median_mm",
    "rotation_error_median_deg",
    "sim_time_median_s",
    "wall_time_median_s",
    "failure_reasons",  # "reason:count;..." most frequent first
)


def predicted_tolerance_deg(pseudo_radius_in: float = PAPER_PSEUDO_RADIUS_IN) -> float | None:
    """The largest tolerated vision rotation error (degrees) of eq. (26)-(27) for the
    paper's geometry, from `jigsawbot.paper` (None if it has no such function)."""
    from jigsawbot import paper
    from jigsawbot.units import inch, to_deg

    for name in ("max_rotation_error", "max_tolerated_rotation_error"):
        fn = getattr(paper, name, None)
        if fn is None:
            continue
        try:
            return float(to_deg(fn(inch(pseudo_radius_in))))
        except TypeError:
            continue
    return None


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _clearance(v) -> float | None:
    return None if v in (None, "") else float(v)


def cell_of(row: Mapping) -> tuple[float, float, float | None]:
    return (_num(row["rot_error_deg"]), _num(row["trans_error_mm"]), _clearance(row.get("clearance_mm")))


def summarize(rows: Iterable[Mapping], confidence: float = 0.95) -> list[dict]:
    """One dict per grid cell (rot, trans, clearance), sorted, with the `SUMMARY_FIELDS`.
    `rows` are trials.csv rows (strings) or result rows; only the last row of each key
    counts."""
    cells: dict[tuple, list[Mapping]] = defaultdict(list)
    for row in latest_rows(rows).values():
        cells[cell_of(row)].append(row)
    out = []
    for (rot, trans, clr), group in sorted(cells.items(), key=lambda kv: (kv[0][2] is not None, kv[0][2] or 0, kv[0][1], kv[0][0])):
        ok = [r for r in group if r.get("status") == STATUS_OK]
        n = len(group)
        successes = sum(stats.as_bool(r.get("success")) is True for r in ok)
        low, high = stats.wilson_interval(successes, n, confidence)
        slips, slip_known = stats.count_true(r.get("slipped") for r in ok)
        s_low, s_high = stats.wilson_interval(slips, slip_known, confidence)
        elbow, _ = stats.count_true(r.get("elbow_hit") for r in ok)
        removals, removal_known = stats.count_true(r.get("rotation_error_removed") for r in ok)
        reasons = Counter(
            (r.get("failure_reason") or "unknown") if r.get("status") == STATUS_OK else "crashed"
            for r in group
            if not (r.get("status") == STATUS_OK and stats.as_bool(r.get("success")) is True)
        )
        out.append(
            {
                "rot_error_deg": rot,
                "trans_error_mm": trans,
                "clearance_mm": clr,
                "n": n,
                "successes": successes,
                "rate": stats.rate(successes, n),
                "wilson_low": low,
                "wilson_high": high,
                "crashed": sum(r.get("status") == STATUS_CRASHED for r in group),
                "slip_known": slip_known,
                "slips": slips,
                "slip_rate": stats.rate(slips, slip_known),
                "slip_wilson_low": s_low,
                "slip_wilson_high": s_high,
                "peak_horizontal_force_median_n": stats.median(r.get("peak_horizontal_force_n") for r in ok),
                "peak_horizontal_force_p90_n": stats.percentile((r.get("peak_horizontal_force_n") for r in ok), 90),
                "peak_force_median_n": stats.median(r.get("peak_force_n") for r in ok),
                "peak_force_max_n": stats.percentile((r.get("peak_force_n") for r in ok), 100),
                "elbow_hits": elbow,
                "removal_known": removal_known,
                "removals": removals,
                "removal_rate": stats.rate(removals, removal_known),
                "position_error_median_mm": stats.median(r.get("position_error_mm") for r in ok),
                "rotation_error_median_deg": stats.median(r.get("rotation_error_deg") for r in ok),
                "sim_time_median_s": stats.median(r.get("sim_time_s") for r in ok),
                "wall_time_median_s": stats.median(r.get("wall_time_s") or r.get("runner_wall_time_s") for r in ok),
                "failure_reasons": ";".join(f"{k}:{v}" for k, v in reasons.most_common()),
            }
        )
    return out


def throughput(meta: Mapping, rows: Iterable[Mapping]) -> dict:
    """Trials per hour: of the sweep's invocations (trials finished / wall time, with the
    workers each used) and per worker from the median trial wall time."""
    invocations = [i for i in meta.get("invocations", []) if i.get("ran") and i.get("elapsed_s")]
    ran = sum(i["ran"] for i in invocations)
    elapsed = sum(i["elapsed_s"] for i in invocations)
    med = stats.median(r.get("runner_wall_time_s") for r in rows)
    return {
        "trials_run": ran,
        "elapsed_s": elapsed,
        "trials_per_hour": 3600.0 * ran / elapsed if elapsed > 0 else math.nan,
        "median_trial_wall_time_s": med,
        "trials_per_hour_per_worker": 3600.0 / med if med and med > 0 else math.nan,
        "invocations": [
            {
                "workers": i.get("workers"),
                "ray_address": i.get("ray_address"),
                "ran": i["ran"],
                "elapsed_s": i["elapsed_s"],
                "trials_per_hour": 3600.0 * i["ran"] / i["elapsed_s"],
            }
            for i in invocations
        ],
    }


def measured_tolerance(cells: list[Mapping], level: float = 0.5) -> float | None:
    """The rotation error (degrees) beyond which the success rate stays below `level`:
    from the last grid point with a rate >= level, linearly interpolated to the next
    one, for the cells with the smallest translation error and the first clearance.
    None if the rate is >= level at the largest rotation error; the smallest rotation
    error if it is below level everywhere."""
    series = [c for c in _base_series(cells) if not math.isnan(c["rate"])]
    if not series or series[-1]["rate"] >= level:
        return None
    above = [i for i, c in enumerate(series) if c["rate"] >= level]
    if not above:
        return series[0]["rot_error_deg"]
    a, b = series[above[-1]], series[above[-1] + 1]
    x0, r0, x1, r1 = a["rot_error_deg"], a["rate"], b["rot_error_deg"], b["rate"]
    return x0 + (r0 - level) / (r0 - r1) * (x1 - x0)


def _base_series(cells: list[Mapping]) -> list[Mapping]:
    if not cells:
        return []
    trans0 = min(c["trans_error_mm"] for c in cells)
    clr0 = cells[0]["clearance_mm"]
    return sorted(
        (c for c in cells if c["trans_error_mm"] == trans0 and c["clearance_mm"] == clr0),
        key=lambda c: c["rot_error_deg"],
    )


@dataclass(frozen=True)
class Summary:
    cells: list[dict]
    meta: dict
    summary_csv: Path
    summary_json: Path
    plots: dict[str, Path]


def _csv_cell(v):
    return "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def _json_safe(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_json_safe(x) for x in v]
    return v


def write_summary(out_dir: Path | str, theoretical_limit_deg: float | None = None, plots: bool = True) -> Summary:
    """Read DIR/trials.csv and write DIR/summary.csv, DIR/summary.json and (with `plots`)
    the PNG plots. The theoretical limit is, in order: the argument, the value stored in
    sweep.json, eq. (26)-(27) from `jigsawbot.paper` for the paper's 0.25 in pseudo
    radius."""
    out_dir = Path(out_dir)
    log_path = out_dir / "trials.csv"
    if not out_dir.exists():
        raise RunDataError(f"{out_dir}: no such folder; give a sweep folder (`jigsawbot sweep --out DIR`)")
    if not out_dir.is_dir():
        raise RunDataError(f"{out_dir}: not a folder; give a sweep folder (`jigsawbot sweep --out DIR`), not a file in it")
    if not log_path.exists():
        raise RunDataError(f"{log_path}: no such file; run `jigsawbot sweep --out {out_dir}` first")
    rows = TrialLog(log_path).read()
    if not rows:
        raise RunDataError(f"{log_path}: no finished trials yet")
    meta = read_sweep_json(out_dir)
    cells = summarize(rows)

    source = "given"
    limit = theoretical_limit_deg
    if limit is None and meta.get("theoretical_limit_deg") is not None:
        limit, source = float(meta["theoretical_limit_deg"]), meta.get("theoretical_limit_source", "sweep.json")
    if limit is None:
        limit = predicted_tolerance_deg(PAPER_PSEUDO_RADIUS_IN)
        source = f"eq. (26)-(27), jigsawbot.paper, pseudo radius {PAPER_PSEUDO_RADIUS_IN} in" if limit is not None else "unknown"

    summary_csv = out_dir / "summary.csv"
    tmp = summary_csv.with_name(f".{summary_csv.name}.{os.getpid()}.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=SUMMARY_FIELDS)
        writer.writeheader()
        for c in cells:
            writer.writerow({k: _csv_cell(c[k]) for k in SUMMARY_FIELDS})
    os.replace(tmp, summary_csv)

    removals = sum(c["removals"] for c in cells)
    removal_known = sum(c["removal_known"] for c in cells)
    slips = sum(c["slips"] for c in cells)
    slip_known = sum(c["slip_known"] for c in cells)
    ok_rows = [r for r in latest_rows(rows).values() if r.get("status") == STATUS_OK]
    info = {
        "theoretical_limit_deg": limit,
        "theoretical_limit_source": source,
        "measured_tolerance_deg": measured_tolerance(cells),
        "trials": sum(c["n"] for c in cells),
        "successes": sum(c["successes"] for c in cells),
        "crashed": sum(c["crashed"] for c in cells),
        "removal": {"removals": removals, "known": removal_known, "rate": stats.rate(removals, removal_known),
                    "wilson": stats.wilson_interval(removals, removal_known)},
        "slip": {"slips": slips, "known": slip_known, "rate": stats.rate(slips, slip_known)},
        "peak_force_median_n": stats.median(r.get("peak_force_n") for r in ok_rows),
        "peak_force_max_n": stats.percentile((r.get("peak_force_n") for r in ok_rows), 100),
        "peak_horizontal_force_median_n": stats.median(r.get("peak_horizontal_force_n") for r in ok_rows),
        "throughput": throughput(meta, rows),
        "command": meta.get("command"),
        "grid": meta.get("grid"),
        "versions": versions(),  # of the process that wrote this summary; each invocation in sweep.json has its own
    }
    summary_json = out_dir / "summary.json"
    tmp = summary_json.with_name(f".{summary_json.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(_json_safe({"meta": info, "cells": cells}), indent=2) + "\n")
    os.replace(tmp, summary_json)

    written: dict[str, Path] = {}
    if plots:
        from jigsawbot.experiments import plots as _plots

        written = _plots.plot_sweep(cells, out_dir, theoretical_limit_deg=limit)
    return Summary(cells, info, summary_csv, summary_json, written)


def read_summary(out_dir: Path | str) -> tuple[list[dict], dict]:
    """(cells, meta) from DIR/summary.json."""
    path = Path(out_dir) / "summary.json"
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise RunDataError(f"{path}: no such file; a finished `jigsawbot sweep` writes it") from None
    except json.JSONDecodeError as exc:
        raise RunDataError(f"{path}: not valid JSON ({exc.msg})") from None
    return data["cells"], data["meta"]
