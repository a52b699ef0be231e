"""A sweep's report: DIR/report.md and DIR/report.html with the command that made the
sweep, throughput, the paper's figures next to ours, the plots and the summary table.

The report is built once as a list of blocks (heading, paragraph, code, table, image)
and rendered to Markdown and to HTML by the two small writers below, so no Markdown
converter is needed."""

from __future__ import annotations


import datetime as _dt
import html
import json
import math
import statistics
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from jigsawbot.experiments.outputs import atomic_write_bytes
from jigsawbot.experiments.summary import PAPER_PSEUDO_RADIUS_IN, Summary, _base_series, write_summary
from jigsawbot.experiments.triallog import STATUS_CRASHED, TrialLog, latest_rows, read_sweep_json


# --- blocks ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Para:
    text: str


@dataclass(frozen=True)
class Code:
    text: str


@dataclass(frozen=True)
class Table:
    header: Sequence[str]
    rows: Sequence[Sequence[str]]


@dataclass(frozen=True)
class Image:
    path: str
    alt: str


def to_markdown(blocks: Sequence) -> str:
    out = []
    for b in blocks:
        if isinstance(b, Heading):
            out.append("#" * b.level + " " + b.text)
        elif isinstance(b, Para):
            out.append(b.text)
        elif isinstance(b, Code):
            out.append("```\n" + b.text + "\n```")
        elif isinstance(b, Table):
            cell = lambda s: str(s).replace("|", "\\|")  # noqa: E731
            lines = ["| " + " | ".join(cell(h) for h in b.header) + " |", "|" + "---|" * len(b.header)]
            lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in b.rows]
            out.append("\n".join(lines))
        elif isinstance(b, Image):
            out.append(f"![{b.alt}]({b.path})")
    return "\n\n".join(out) + "\n"


_CSS = """body{font-family:system-ui,sans-serif;max-width:70em;margin:2em auto;padding:0 1em;line-height:1.45}
table{border-collapse:collapse;font-size:.85em;margin:1em 0}th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right}
th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}pre{background:#f6f6f6;padding:.8em;overflow-x:auto}
img{max-width:100%;border:1px solid #eee}code{background:#f6f6f6}"""


def _inline_html(text: str) -> str:
    # `code` spans and **bold**, the only inline Markdown the report writes.
    parts = html.escape(text).split("`")
    for i in range(1, len(parts), 2):
        parts[i] = f"<code>{parts[i]}</code>"
    s = "".join(parts)
    bits = s.split("**")
    for i in range(1, len(bits), 2):
        bits[i] = f"<strong>{bits[i]}</strong>"
    return "".join(bits)


def to_html(blocks: Sequence, title: str) -> str:
    out = [f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    for b in blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level}>{_inline_html(b.text)}</h{b.level}>")
        elif isinstance(b, Para):
            out.append(f"<p>{_inline_html(b.text)}</p>")
        elif isinstance(b, Code):
            out.append(f"<pre><code>{html.escape(b.text)}</code></pre>")
        elif isinstance(b, Table):
            head = "".join(f"<th>{_inline_html(str(h))}</th>" for h in b.header)
            body = "".join("<tr>" + "".join(f"<td>{_inline_html(str(c))}</td>" for c in row) + "</tr>" for row in b.rows)
            out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif isinstance(b, Image):
            out.append(f"<p><img src='{html.escape(b.path)}' alt='{html.escape(b.alt)}'></p>")
    out.append("</body></html>\n")
    return "\n".join(out)


# --- content -----------------------------------------------------------------------------


def _f(v, fmt: str = ".2f", unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:{fmt}}{unit}"


def _pct(v) -> str:
    return _f(None if v is None else 100.0 * v, ".0f", " %")


def _rate_text(k: int, n: int, low, high) -> str:
    if not n:
        return "no trials"
    return f"{k}/{n} ({_pct(k / n)}, 95 % CI {_pct(low)}–{_pct(high)})"


def _nearest(series: Sequence[Mapping], rot: float, within: float = 0.26) -> Mapping | None:
    best = min(series, key=lambda c: abs(c["rot_error_deg"] - rot), default=None)
    return best if best is not None and abs(best["rot_error_deg"] - rot) <= within else None


def _at(series, rot: float) -> str:
    c = _nearest(series, rot)
    if c is None:
        return f"not in the grid (no rotation error within 0.25° of {rot:g}°)"
    at = "" if abs(c["rot_error_deg"] - rot) < 1e-9 else f" (at {c['rot_error_deg']:g}°, the nearest grid point)"
    return _rate_text(c["successes"], c["n"], c["wilson_low"], c["wilson_high"]) + at


def _tolerance_text(tol, series) -> str:
    if tol is None:
        return "never below 50 % at the end of the grid"
    if series and tol == series[0]["rot_error_deg"] and series[0]["rate"] < 0.5:
        return f"below 50 % already at {tol:g}°, the smallest rotation error"
    return _f(tol, ".2f", "°") + " (interpolated between grid points)"


def paper_comparison(cells: Sequence[Mapping], meta: Mapping) -> Table:
    """The paper's Section 5 figures next to this sweep's."""
    series = _base_series(list(cells))
    base = ""
    if series:
        clr = series[0]["clearance_mm"]
        base = f" (translation error {series[0]['trans_error_mm']:g} mm, " + (
            "default clearance)" if clr is None else f"clearance {clr:g} mm)")
    removal, slip = meta["removal"], meta["slip"]
    tol = meta.get("measured_tolerance_deg")
    rows = [
        ("Predicted tolerance, eq. (26)-(27), pseudo radius 0.25 in", "about 4°",
         _f(meta.get("theoretical_limit_deg"), ".2f", "°") + f" ({meta.get('theoretical_limit_source', '')})"),
        ("Measured tolerance: success rate below 50 % from here on" + base, "between 3° and 4.6°",
         _tolerance_text(tol, series)),
        ("Nesting at 3° rotation error" + base, "success", _at(series, 3.0)),
        ("Nesting at 4.6° rotation error" + base, "failure", _at(series, 4.6)),
        ("Rotation-error removal after an elbow hit", "about 50 %",
         _rate_text(removal["removals"], removal["known"], *removal["wilson"]) if removal["known"] else "no elbow hit reported"),
        ("Force envelope during nesting", "about 5 N",
         f"median peak {_f(meta.get('peak_force_median_n'), '.2f', ' N')}, largest {_f(meta.get('peak_force_max_n'), '.2f', ' N')}; "
         f"median peak horizontal {_f(meta.get('peak_horizontal_force_median_n'), '.2f', ' N')}"),
        ("Slip", "none while nesting, occasional in fine assembly",
         f"{slip['slips']}/{slip['known']} trials ({_pct(slip['rate'])})" if slip["known"] else "not reported"),
    ]
    return Table(("", "paper (Section 5)", "this sweep"), rows)


def summary_table(cells: Sequence[Mapping]) -> Table:
    header = ("rot. error (°)", "trans. error (mm)", "clearance (mm)", "success", "rate [95 % CI]", "crashed",
              "slip", "peak horiz. F median (N)", "peak F median (N)", "rot. error removed", "failures")
    rows = [
        (
            f"{c['rot_error_deg']:g}", f"{c['trans_error_mm']:g}", "default" if c["clearance_mm"] is None else f"{c['clearance_mm']:g}",
            f"{c['successes']}/{c['n']}", f"{_pct(c['rate'])} [{_pct(c['wilson_low'])}, {_pct(c['wilson_high'])}]", str(c["crashed"]),
            f"{c['slips']}/{c['slip_known']}" if c["slip_known"] else "–",
            _f(c["peak_horizontal_force_median_n"]), _f(c["peak_force_median_n"]),
            f"{c['removals']}/{c['removal_known']}" if c["removal_known"] else "–",
            (c["failure_reasons"] or "").replace(";", ", "),
        )
        for c in cells
    ]
    return Table(header, rows)


def build_report(out_dir: Path, summary: Summary) -> list:
    meta, cells = summary.meta, summary.cells
    sweep = read_sweep_json(out_dir)
    rows = list(latest_rows(TrialLog(out_dir / "trials.csv").read()).values())
    tp = meta["throughput"]
    grid = sweep.get("grid") or {}
    blocks: list = [Heading(f"Sweep report: {out_dir.name}", 1)]
    blocks.append(Para(
        f"Generated {_dt.datetime.now().isoformat(timespec='seconds')} from `trials.csv` "
        f"({meta['trials']} finished trials, {meta['successes']} successes, {meta['crashed']} crashed). "
        f"Trial function: `{sweep.get('experiment') or sweep.get('trial_fn', '?')}`."))
    blocks += [Heading("Command"), Code(sweep.get("command") or "(unknown: no sweep.json)")]
    later = [i["command"] for i in sweep.get("invocations", [])[1:] if i.get("command") != sweep.get("command")]
    if later:
        blocks.append(Para("Later invocations on the same folder:"))
        blocks.append(Code("\n".join(later)))
    if grid:
        clr = ["default" if c is None else f"{c:g}" for c in grid.get("clearances_mm", [None])]
        several = len(sweep.get("invocations", [])) > 1
        blocks.append(Para(
            ("Grid of the last invocation" if several else "Grid") + f": rotation errors {', '.join(f'{v:g}' for v in grid['rot_errors_deg'])} °; "
            f"translation errors {', '.join(f'{v:g}' for v in grid.get('trans_errors_mm', [0]))} mm; "
            f"clearances {', '.join(clr)} mm; {grid.get('trials')} seeds per cell from seed {grid.get('seed_base', 0)}."))
    blocks.append(Heading("Throughput"))
    inv_rows = [
        ("Ray " + str(i["ray_address"]) if i.get("ray_address") else f"{i['workers']} local", str(i["ran"]),
         _f(i["elapsed_s"], ".1f"), _f(i["trials_per_hour"], ".0f"))
        for i in tp["invocations"]
    ]
    blocks.append(Para(
        f"{tp['trials_run']} trials in {_f(tp['elapsed_s'], '.1f')} s of sweep wall time: "
        f"**{_f(tp['trials_per_hour'], '.0f')} trials per hour**; median trial wall time "
        f"{_f(tp['median_trial_wall_time_s'], '.2f')} s, i.e. {_f(tp['trials_per_hour_per_worker'], '.0f')} trials per hour per worker."))
    if inv_rows:
        blocks.append(Table(("workers", "trials", "wall time (s)", "trials per hour"), inv_rows))
    blocks += [Heading("The paper and this sweep"), paper_comparison(cells, meta)]
    blocks.append(Heading("Plots"))
    captions = {
        "success_vs_rotation": "Success rate against injected rotation error, with 95 % Wilson intervals, "
                               f"the eq. (26)-(27) limit for a {PAPER_PSEUDO_RADIUS_IN} in pseudo radius and the paper's two tests.",
        "success_map": "Success over rotation x translation error (successes/trials in each cell).",
        "forces_and_slip": "Peak forces, slip rate and rotation-error-removal rate against rotation error.",
    }
    for name, path in summary.plots.items():
        blocks += [Para(captions.get(name, name)), Image(Path(path).name, name)]
    blocks += [Heading("Summary by grid cell"), summary_table(cells)]
    optional = (
        ("Each seed's own tolerance", seed_tolerance_table(rows),
         "Eq. (26)-(27) for each seed's own pair (`tolerance_deg` in trials.csv: the pseudo radius of that seam's "
         "concavity, a = |P1G1| of the moving side, the controller's tilt and the cell's tool), beside the outcome "
         "at each injected error: ok, or the failure reason; `e` marks an elbow hit whose rotation error was "
         "removed by the rotation about J (eq. 17-20), `e!` one that was not." + _own_tolerance_summary(rows)),
        ("Whole puzzles", _puzzle_table(rows),
         "Each trial a whole puzzle, the errors injected at every placement: whole puzzles in tolerance, "
         "pieces in tolerance, the worst piece, the worst push on a placed neighbour and the slips. (In the "
         "tables above, a puzzle trial's position error is its worst piece's, and its Piece 1 displacement "
         "the worst push.)"),
    )
    for title, table, text in optional:
        if table is not None:
            blocks += [Heading(title), Para(text), table]
    reasons = Counter()
    for c in cells:
        for item in filter(None, (c["failure_reasons"] or "").split(";")):
            k, _, v = item.rpartition(":")
            reasons[k] += int(v)
    if reasons:
        blocks += [Heading("Failure reasons"), Table(("reason", "trials"), [(k, str(v)) for k, v in reasons.most_common()])]
    crashes = Counter(r.get("error", "") for r in rows if r.get("status") == STATUS_CRASHED)
    if crashes:
        blocks.append(Heading("Crashed trials"))
        blocks.append(Para("A crash counts as a failed assembly in the rates above. Distinct errors:"))
        blocks.append(Table(("error", "trials"), [(e[:300], str(n)) for e, n in crashes.most_common(10)]))
    blocks.append(Para("Files: `trials.csv` (one row per trial), `summary.csv`, `summary.json`, `sweep.json`."))
    return blocks


def _own_tolerance_summary(rows) -> str:
    """' Over the seeds: median ... ; beyond its own tolerance, k of n trials succeeded.'"""
    per_seed, beyond, beyond_ok = {}, 0, 0
    for r in rows:
        if r.get("status") == STATUS_CRASHED or r.get("tolerance_deg") in (None, ""):
            continue
        tol = float(r["tolerance_deg"])
        per_seed[r["seed"]] = tol
        if float(r["rot_error_deg"]) > tol:
            beyond += 1
            beyond_ok += str(r.get("success")) == "True"
    if not per_seed:
        return ""
    v = sorted(per_seed.values())
    text = f" Over the {len(v)} seeds: median {statistics.median(v):.2f}°, from {v[0]:.2f}° to {v[-1]:.2f}°."
    if beyond:
        text += f" Injected errors beyond the seed's own tolerance: {beyond_ok} of {beyond} trials succeeded."
    return text


def seed_tolerance_table(rows) -> "Table | None":
    """Per seed: the moving side's kind, its own eq. (26)-(27) tolerance and the outcome
    at each injected error; None when no row holds a tolerance (older sweeps, puzzles)."""
    ok_rows = [r for r in rows if r.get("status") != STATUS_CRASHED and r.get("tolerance_deg") not in (None, "")]
    if not ok_rows:
        return None
    one_trans = len({(r["trans_error_mm"], r.get("clearance_mm", "")) for r in ok_rows}) == 1

    def column(r):
        rot, trans = float(r["rot_error_deg"]), float(r["trans_error_mm"])
        label = f"{rot:g}°" if one_trans else f"{rot:g}° / {trans:g} mm" + (f" / {r['clearance_mm']} mm" if r.get("clearance_mm") else "")
        return (rot, trans, str(r.get("clearance_mm", ""))), label

    columns = dict(sorted({column(r) for r in rows if r.get("status") != STATUS_CRASHED}))
    by_seed: dict[int, dict] = {}
    for r in rows:
        seed = int(float(r["seed"]))
        entry = by_seed.setdefault(seed, {"kind": "", "tol": None, "cells": {}})
        if r.get("tolerance_deg") not in (None, ""):
            entry["tol"] = float(r["tolerance_deg"])
        try:
            entry["kind"] = entry["kind"] or json.loads(r.get("extra") or "{}").get("moving_side_kind", "")
        except ValueError:
            pass
        if r.get("status") == STATUS_CRASHED:
            text = "crashed"
        else:
            text = "ok" if str(r.get("success")) == "True" else (r.get("failure_reason") or "failed")
            if r.get("elbow_hit") not in (None, ""):
                text += " e" if str(r.get("rotation_error_removed")) == "True" else " e!"
        entry["cells"][column(r)[0]] = text
    out = [
        (str(seed), e["kind"] or "?", _f(e["tol"], ".2f"), *(e["cells"].get(k, "") for k in columns))
        for seed, e in sorted(by_seed.items())
    ]
    return Table(("seed", "moving side", "own tolerance (°)", *columns.values()), out)


def _puzzle_table(rows) -> "Table | None":
    """Whole-puzzle trials (`sweep --grid`), by injected error: None for two-piece sweeps."""
    by: dict[tuple, list[dict]] = {}
    for r in rows:
        if r.get("status") == STATUS_CRASHED or not r.get("extra"):
            continue
        try:
            extra = json.loads(r["extra"])
        except ValueError:
            continue
        if "pieces_total" not in extra:
            continue
        by.setdefault((extra.get("grid"), extra.get("cut"), r["rot_error_deg"], r["trans_error_mm"]), []).append({**r, **extra})
    if not by:
        return None
    out = []
    for (grid, cut, rot, trans), group in sorted(by.items(), key=lambda kv: (str(kv[0][0]), str(kv[0][1]), float(kv[0][2]), float(kv[0][3]))):
        whole = sum(str(g["success"]) == "True" for g in group)
        placed = sum(int(g.get("pieces_in_tolerance") or 0) for g in group)
        total = sum(int(g.get("pieces_total") or 0) for g in group)
        worst = max((float(g["position_error_mm"]) for g in group if g.get("position_error_mm") not in (None, "")), default=float("nan"))
        push = max((float(g["piece1_displacement_mm"]) for g in group if g.get("piece1_displacement_mm") not in (None, "")), default=float("nan"))
        slips = sum(int(g.get("slips") or 0) for g in group)
        out.append((str(grid), str(cut), f"{float(rot):g}", f"{float(trans):g}", f"{whole} / {len(group)}", f"{placed} / {total}",
                    _f(worst, ".2f"), _f(push, ".2f"), str(slips)))
    return Table(("grid", "cut", "rotation (°)", "translation (mm)", "whole", "pieces in tolerance", "worst piece (mm)",
                  "worst push (mm)", "slips"), out)


def write_report(out_dir: Path | str, theoretical_limit_deg: float | None = None) -> tuple[Path, Path]:
    """Summarise DIR/trials.csv again (summary and plots) and write DIR/report.md and
    DIR/report.html. Returns their paths."""
    out_dir = Path(out_dir)
    summary = write_summary(out_dir, theoretical_limit_deg=theoretical_limit_deg)
    blocks = build_report(out_dir, summary)
    md, htm = out_dir / "report.md", out_dir / "report.html"
    atomic_write_bytes(md, to_markdown(blocks).encode("utf-8"))
    atomic_write_bytes(htm, to_html(blocks, f"Sweep report: {out_dir.name}").encode("utf-8"))
    return md, htm
