"""Wall time of `jigsawbot.solve` against the number of pieces, from the JSON results of
`bench_solve.py generated` (any files given; every run in them is a point):

    python benchmarks/plot_solve_scaling.py docs/results/solve/generated-*.json --out docs/results/solve/time-vs-n.png

Prints the points as JSON, with a power-law fit t ~ a N^b of each stage.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    points = []
    for f in args.files:
        data = json.loads(Path(f).read_text())
        for run in data if isinstance(data, list) else [data]:
            if run.get("set") == "generated" and run["variant"] in ("base", "rotation"):
                points.append((run["pieces"], run["wall_s"]["render_shape_corner"], run["wall_s"]["solve"], run["variant"]))
    points.sort()
    n = np.array([p[0] for p in points], float)
    fits = {}
    fig, ax = plt.subplots(figsize=(6, 4))
    for k, label in ((1, "render + SHAPE + CORNER (2 workers)"), (2, "side costs (precise fits on 2 workers) + layout")):
        t = np.array([p[k] for p in points])
        ax.loglog(n, t, "o-", label=label)
        if len(set(n)) > 1:
            b, log_a = np.polyfit(np.log(n), np.log(t), 1)
            fits[label] = {"a": float(np.exp(log_a)), "b": float(b)}
    ax.set_xlabel("pieces N")
    ax.set_ylabel("wall time (s)")
    ax.set_title("jigsawbot.solve on generated puzzles")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(json.dumps({"points": [{"pieces": p[0], "shape_s": p[1], "solve_s": p[2], "variant": p[3]} for p in points], "power_law_fits": fits}, indent=1))


if __name__ == "__main__":
    main()
