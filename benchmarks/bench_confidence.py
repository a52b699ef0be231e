"""Calibrating `solve`'s confidences, and their reliability, on tuning data with full truth.

    python benchmarks/bench_confidence.py collect --set fit  --data /tmp/conf_data --workers 2
    python benchmarks/bench_confidence.py collect --set plot --data /tmp/conf_data --workers 2
    python benchmarks/bench_confidence.py recost --set fit --data /tmp/conf_data   # runs collected before 'clearance'
    python benchmarks/bench_confidence.py fit  --data /tmp/conf_data      # writes src/jigsawbot/solve/calibration.json
    python benchmarks/bench_confidence.py plot --data /tmp/conf_data \\
        --out docs/results/solve/confidence.json --figure docs/results/solve/reliability.png

collect: runs `bench_solve.py`'s generated scans and photos (`styled`) and the dev set,
keeping of each run what the confidences need (the pieces' features, all side costs, the
true neighbour pairs, each piece's outline and corner errors and true side kinds), one
pickle a run in --data (resumable: a run already there is skipped). Two disjoint sets of
tuning seeds (every seed below 1000; the held-back style `irregular+varied-tabs` and
seeds 1001-1010, 1100 are never run, docs/results/solve/held-back.md):

  fit   the dev set; seeds 1-2 plain (all five styles); seeds 1-6 printed (`regular`),
        1-4 (`irregular+varied-tabs+wavy`) and 1-2 (the other three styles); 5 x 5;
  plot  seeds 11-12 plain (all five); 11-13 printed (`regular`,
        `irregular+varied-tabs+wavy`).

Each plain run also gives a damaged copy (`damaged`): three pieces' outlines notched or
bitten (labelled by the same measures against their undamaged outlines), the costs
computed again.

fit: fits the calibration (`jigsawbot.solve.confidence.fit_calibration`) on the `fit` set.
plot: applies it to the `plot` set and prints (and writes) JSON: per confidence bin the
sides, the measured rank-first rate, the mean confidence; the same for the pieces'
outline confidence against the outline-and-corners-right rate; with a figure.

Truth of a side: its first candidate (lowest tab/blank cost among all sides of other
pieces) is its true partner. A side with no true partner in the set (a border side read
as a tab, a partner not found) counts as wrong. Truth of a piece: its outline within 1 %
of its size and its corners within 2 % (`bench_solve.py`'s measures); the dev set has no
true outlines and its pieces are taken as right (it is solved 100 %).
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

ROOT = Path(__file__).resolve().parents[1]
ALL_STYLES = ("regular", "irregular", "varied-tabs", "wavy", "irregular+varied-tabs+wavy")
MAIN_STYLES = ("regular", "irregular+varied-tabs+wavy")


def runs(which: str) -> list[tuple[str, str, int, bool]]:
    """(key, style, seed, plain) of a set's runs; key 'dev' for the dev set."""
    fitting = which == "fit"
    base = 0 if fitting else 10
    out = [("dev", "dev", 0, False)] if fitting else []
    for style in ALL_STYLES:
        for seed in (base + 1, base + 2):
            out.append((f"{style.replace('+', '_')}-{seed}-plain", style, seed, True))
    for style in ALL_STYLES:
        many = style in MAIN_STYLES
        for seed in range(base + 1, base + ((7 if fitting and style == "regular" else 5 if fitting else 4) if many else (3 if fitting else 1))):
            out.append((f"{style.replace('+', '_')}-{seed}-printed", style, seed, False))
    for _, style, seed, _ in out:
        assert style != "irregular+varied-tabs" and seed < 1000  # never a held-back set
    return out


def collect(which: str, data: Path, workers: int, dev_root: Path) -> None:
    import bench_solve

    for key, style, seed, plain in runs(which):
        path = data / which / f"{key}.pkl"
        if path.exists():
            continue
        t0 = time.perf_counter()
        if style == "dev":
            bench_solve.dev(workers, dev_root, dump=path)
        else:
            bench_solve.styled(style, 5, 5, seed, workers, ALL_STYLES.index(style), None, plain, dump=path)
        print(f"{which} {key}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)


DEV_WEIGHT = 5.0
"""Weight of each dev-set example in the fit: the one set of real photographs (100 pieces,
against some 900 generated ones), where outlines carry dings and kinks that generated
ones do not."""

DAMAGED = 4
"""Pieces of each plain run whose outline gets a notch or a bite (`damaged`)."""


def damaged(run: dict, seed: int) -> dict | None:
    """A plain run (every outline right) with `DAMAGED` pieces' outlines notched or bitten
    (`jigsawbot.solve.damage`) and labelled wrong, its side costs computed again: the
    doubtful outlines that segmentation makes of printed pieces, and of plain ones
    touching a dark mark, on pieces whose other outlines are right. Each damaged piece is
    labelled by the benchmark's measures against its undamaged outline and corners."""
    from jigsawbot.errors import JigsawbotError
    from jigsawbot.solve.costs import side_costs
    from jigsawbot.solve.damage import notched

    import bench_solve

    rng = np.random.default_rng([seed, 31])
    feats = list(run["features"])
    labels = [dict(lab) for lab in run["labels"]]
    pairs = [tuple(p) for p in run["pairs"]]
    done = 0
    for p in rng.permutation(len(feats)):
        if done == DAMAGED:
            break
        try:
            new = notched(feats[p], side=int(rng.integers(4)), depth=float(rng.uniform(0.08, 0.3)),
                          width=float(rng.uniform(0.08, 0.3)), where=float(rng.uniform(0.3, 0.7)), round_bite=bool(rng.integers(2)))
        except JigsawbotError:
            continue
        # CORNER may number the damaged piece's sides from another corner: renumber the truth.
        shift = int(np.argmin(np.linalg.norm(feats[p].corners_px - new.corners_px[0], axis=1)))
        pairs = [(a, (sa - shift) % 4 if a == p else sa, b, (sb - shift) % 4 if b == p else sb) for a, sa, b, sb in pairs]
        labels[p]["true_kinds"] = [labels[p]["true_kinds"][(k + shift) % 4] for k in range(4)]
        # Measured as the benchmark measures (the original outline and corners stand for the
        # truth: they were within 1 % and 2 %): a small notch can leave it right.
        size = float(np.sqrt(feats[p].shape.area_px))
        labels[p]["outline_err"] = bench_solve._outline_error(new.shape.contour_px, feats[p].shape.contour_px) / size
        d = np.linalg.norm(feats[p].corners_px[:, None, :] - new.corners_px[None, :, :], axis=2)
        labels[p]["corner_err"] = float(d.min(axis=1).max()) / size
        feats[p] = new
        done += 1
    if not done:
        return None
    costs = side_costs(feats, clearance=run.get("clearance", 0.0), scales=None if run["scales"] is None else np.asarray(run["scales"]))
    return {"meta": dict(run["meta"], damaged=done), "features": feats, "costs": costs, "scales": run["scales"], "clearance": run.get("clearance", 0.0),
            "pairs": pairs, "labels": labels}


def recost(which: str, data: Path, workers: int) -> None:
    """Score the pairs of the runs collected before the clearance was estimated again, as
    `solve` does now (`solve_layout(..., estimate_clearance=True)`), from their features."""
    from jigsawbot.solve import solve_layout

    for key, *_ in runs(which):
        path = data / which / f"{key}.pkl"
        if not path.exists():
            continue
        run = pickle.loads(path.read_bytes())
        if "clearance" in run:
            continue
        t0 = time.perf_counter()
        meta = run["meta"]
        sol = solve_layout(run["features"], meta.get("rows"), meta.get("cols"), workers=workers, estimate_clearance=True)
        run.update(costs=sol.costs, scales=sol.scales, clearance=sol.clearance)
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(pickle.dumps(run))
        tmp.replace(path)
        (data / which / f"{key}-damaged.pkl").unlink(missing_ok=True)
        print(f"recost {which} {key}: clearance {sol.clearance:.2f}, {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)


def load(which: str, data: Path, damage: bool = True) -> list[dict]:
    """The runs of a set collected so far, and (`damage`) a damaged copy of each plain one."""
    out = []
    for key, style, seed, plain in runs(which):
        path = data / which / f"{key}.pkl"
        if not path.exists():
            continue
        run = pickle.loads(path.read_bytes())
        run["key"] = key
        if key == "dev":
            run["weight"] = DEV_WEIGHT
        out.append(run)
        if damage and plain:
            cached = data / which / f"{key}-damaged.pkl"
            if cached.exists():
                bad = pickle.loads(cached.read_bytes())
            else:
                bad = damaged(run, seed)
                cached.write_bytes(pickle.dumps(bad))
            if bad is not None:
                bad["key"] = f"{key}-damaged"
                out.append(bad)
    return out


CALIBRATION_PY = ROOT / "src" / "jigsawbot" / "solve" / "calibration_data.py"


def fit(data: Path) -> None:
    from jigsawbot.experiments.provenance import versions
    from jigsawbot.solve.confidence import fit_calibration

    train = load("fit", data)
    cal = fit_calibration(train)
    head = (
        '"""The calibration of `jigsawbot.solve.confidence` (generated: do not edit).\n\n'
        f"Written by `python benchmarks/bench_confidence.py fit` from {len(train)} runs of its `fit`\n"
        "set (tuning seeds only; see that script), with the package versions below.\n"
        '"""\n\n'
    )
    import pprint

    body = "".join(f"{name} = {pprint.pformat(value, width=110, compact=True)}\n\n" for name, value in (
        ("VERSIONS", versions()), ("RUNS", [r["key"] for r in train]), ("CALIBRATION", cal.to_dict())))
    tmp = CALIBRATION_PY.with_suffix(".tmp")
    tmp.write_text(head + body)
    tmp.replace(CALIBRATION_PY)
    print(f"wrote {CALIBRATION_PY.relative_to(ROOT)} from {len(train)} runs", file=sys.stderr)


BINS = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 1.0 + 1e-9])


def _wilson_low(k: float, n: int, z: float = 1.96) -> float:
    if n == 0:
        return 0.0
    p = k / n
    return float((p + z * z / (2 * n) - z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))) / (1 + z * z / n))


def reliability(conf: np.ndarray, right: np.ndarray) -> dict:
    """Per bin of BINS: count, measured rate, mean confidence; and the share at >= 0.9."""
    rows = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        sel = (conf >= lo) & (conf < hi)
        n = int(sel.sum())
        rows.append({"bin": [round(float(lo), 2), round(float(min(hi, 1.0)), 2)], "n": n,
                     "rate": float(right[sel].mean()) if n else None, "mean_confidence": float(conf[sel].mean()) if n else None})
    hi = conf >= 0.9
    k, n = float(right[hi].sum()), int(hi.sum())
    return {"bins": rows, "total": int(len(conf)), "rate": float(right.mean()) if len(conf) else None,
            "at_least_0.9": {"n": n, "share_of_all": n / max(len(conf), 1), "rate": k / n if n else None,
                             "wilson_95_low": _wilson_low(k, n)},
            "brier": float(np.mean((conf - right) ** 2)) if len(conf) else None}


def plot(data: Path, out: str | None, figure: str | None) -> None:
    from jigsawbot.experiments.provenance import versions
    from jigsawbot.solve import layout_without
    from jigsawbot.solve.confidence import DOUBTFUL_BELOW, default_calibration, piece_features, piece_right, run_sides
    from jigsawbot.solve.confidence import _outline_probability as piece_confidence_of

    cal = default_calibration()
    runs_ = load("plot", data)
    side_c, side_r, piece_c, piece_r, per_run = [], [], [], [], []
    for run in runs_:
        x = piece_features(run["features"], run["costs"])
        pc = piece_confidence_of(cal.outline, x)
        ok = piece_right(run["labels"])
        xs, first, right = run_sides(run, cal.outline, x)
        mate = first >= 0
        sc = cal.side.probability(xs)[mate]
        side_c.append(sc)
        side_r.append(right[mate])
        piece_c.append(pc)
        piece_r.append(ok)
        # What leaving the doubtful pieces out does to the layout (true pairs side by side).
        meta = run["meta"]
        adj = {}
        for name, drop in (("use_doubtful", ()), ("default", tuple(int(p) for p in np.flatnonzero(pc < DOUBTFUL_BELOW)))):
            lay = layout_without(run["costs"], meta.get("rows"), meta.get("cols"), drop if len(pc) - len(drop) >= 2 else ())
            pairs = set(lay.adjacent_pairs())
            pairs |= {(b, sb, a, sa) for a, sa, b, sb in pairs}
            adj[name] = sum(t in pairs for t in map(tuple, run["pairs"])) / max(len(run["pairs"]), 1)
        per_run.append({"run": run["key"], "pieces": len(pc), "outline_right": int(ok.sum()),
                        "doubtful": int((pc < DOUBTFUL_BELOW).sum()), "doubtful_and_wrong": int(((pc < DOUBTFUL_BELOW) & (ok < 1)).sum()),
                        "sides": int(mate.sum()), "sides_rank_first": int(right[mate].sum()),
                        "sides_at_least_0.9": int((sc >= 0.9).sum()),
                        "adjacency_found_pieces": {k: round(v, 4) for k, v in adj.items()}})
    side_c, side_r = np.concatenate(side_c), np.concatenate(side_r)
    piece_c, piece_r = np.concatenate(piece_c), np.concatenate(piece_r)
    doubtful = piece_c < DOUBTFUL_BELOW
    result = {
        "set": "plot", "runs": len(runs_), "calibration_fitted_on": "fit set (bench_confidence.runs('fit'))",
        "sides": reliability(side_c, side_r), "pieces": reliability(piece_c, piece_r),
        "doubtful": {"flagged": int(doubtful.sum()), "flagged_and_wrong": int((doubtful & (piece_r < 1)).sum()),
                     "wrong": int((piece_r < 1).sum()), "wrong_and_flagged": int((doubtful & (piece_r < 1)).sum())},
        "per_run": per_run, "versions": versions(),
    }
    text = json.dumps(result, indent=1)
    print(text)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text + "\n")
    if figure:
        draw(result, Path(figure))


def draw(result: dict, path: Path) -> None:
    """Reliability diagrams (measured rate per confidence bin) over the counts per bin."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 6.4), gridspec_kw={"height_ratios": [3, 1.2]}, sharex=True)
    for col, key, what in ((0, "sides", "tab/blank sides: first candidate is the true partner"),
                           (1, "pieces", "pieces: outline <= 1 % and corners <= 2 % of the size")):
        r, ax, cnt = result[key], axes[0][col], axes[1][col]
        for b in r["bins"]:
            lo, hi = b["bin"]
            if b["n"]:
                ax.bar(lo, b["rate"], width=hi - lo, align="edge", color="#4a90d9", edgecolor="k", alpha=0.85)
                cnt.bar(lo, b["n"], width=hi - lo, align="edge", color="#999999", edgecolor="k")
        ax.plot([0, 1], [0, 1], "k--", lw=1, label="perfect calibration")
        hi9 = r["at_least_0.9"]
        rate = f"{hi9['rate']:.4f} (95 % low {hi9['wilson_95_low']:.4f})" if hi9["rate"] is not None else "-"
        ax.set_title(f"{what}\nconfidence >= 0.9: {hi9['n']} of {r['total']}, rate {rate}", fontsize=9)
        ax.set_ylabel("measured rate")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.05)
        ax.legend(loc="upper left", fontsize=8)
        cnt.set_yscale("log")
        cnt.set_ylabel("count")
        cnt.set_xlabel("confidence (bins: 0.1 wide, then 0.9-0.95, 0.95-0.99, 0.99-1)")
    fig.suptitle(f"solve's confidences on the plot set ({result['runs']} runs: seeds 11-12 plain, 11-13 printed, damaged copies), "
                 "calibrated on the fit set (seeds 1-6, the dev set)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("step", choices=["collect", "recost", "fit", "plot"])
    ap.add_argument("--set", default="fit", choices=["fit", "plot"])
    ap.add_argument("--data", default="/tmp/conf_data")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dev", default=str(ROOT / ".." / "shared" / "data" / "real-pieces-100"))
    ap.add_argument("--out", default=None)
    ap.add_argument("--figure", default=None)
    args = ap.parse_args()
    if args.step == "collect":
        collect(args.set, Path(args.data), args.workers, Path(args.dev))
        return
    if args.step == "recost":
        recost(args.set, Path(args.data), args.workers)
        return
    if args.step == "fit":
        fit(Path(args.data))
        return
    plot(Path(args.data), args.out, args.figure)


if __name__ == "__main__":
    main()
