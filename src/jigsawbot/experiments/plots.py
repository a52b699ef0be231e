"""The sweep plots: success rate against rotation error (Wilson intervals, the predicted
tolerance, the paper's points), the success map over rotation x translation error, and
peak forces and slip rate against rotation error. matplotlib, Agg backend, PNG."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

PAPER_POINTS = ((3.0, 1.0, "paper: success at 3°"), (4.6, 0.0, "paper: failure at 4.6°"))
"""Section 5: successful nesting at a 3 degree rotation error, failure at 4.6 degrees."""

HORIZONTAL_FORCE_LIMIT_N = 3.0  # DESIGN.md: horizontal force limit (the paper's Section 2)
PAPER_FORCE_ENVELOPE_N = 5.0  # Section 5: "force envelope during piece nesting is of the order of 5 N"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out) -> None:
    """The figure as PNG, whole or not at all (a temporary name, then a rename)."""
    import io

    from jigsawbot.experiments.outputs import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, dpi=120, format="png")
    atomic_write_bytes(Path(out), buf.getvalue())


def _series(cells: Sequence[Mapping]) -> dict[tuple, list[Mapping]]:
    """Cells grouped by (trans, clearance), each sorted by rotation error."""
    out: dict[tuple, list[Mapping]] = {}
    for c in cells:
        out.setdefault((c["trans_error_mm"], c["clearance_mm"]), []).append(c)
    return {k: sorted(v, key=lambda c: c["rot_error_deg"]) for k, v in sorted(out.items(), key=lambda kv: (kv[0][1] or 0, kv[0][0]))}


def _label(trans: float, clr: float | None, many_clr: bool) -> str:
    s = f"trans. error {trans:g} mm"
    return s + (f", clearance {clr:g} mm" if clr is not None else ", default clearance") if many_clr else s


def _arr(cells, key) -> np.ndarray:
    return np.array([np.nan if c[key] is None else float(c[key]) for c in cells], dtype=float)


def plot_success_vs_rotation(cells: Sequence[Mapping], out: Path, theoretical_limit_deg: float | None = None) -> Path:
    plt = _plt()
    series = _series(cells)
    many_clr = len({k[1] for k in series}) > 1
    fig, ax = plt.subplots(figsize=(7.5, 4.5), constrained_layout=True)
    for i, ((trans, clr), group) in enumerate(series.items()):
        x = _arr(group, "rot_error_deg")
        y = _arr(group, "rate")
        lo, hi = _arr(group, "wilson_low"), _arr(group, "wilson_high")
        ax.errorbar(x + 0.02 * i, y, yerr=[y - lo, hi - y], marker="o", ms=4, capsize=3, lw=1.2,
                    label=_label(trans, clr, many_clr))
    if theoretical_limit_deg is not None and math.isfinite(theoretical_limit_deg):
        ax.axvline(theoretical_limit_deg, color="tab:red", ls="--", lw=1.2,
                   label=f"eq. (26)-(27) limit {theoretical_limit_deg:.2f}°")
    for (x, y, label), marker in zip(PAPER_POINTS, ("*", "X")):
        ax.plot([x], [y], marker=marker, ms=13, color="black", ls="none", label=label, zorder=5)
    ax.set_xlabel("injected rotation error (deg)")
    ax.set_ylabel("success rate (95 % Wilson interval)")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title("Assembly success against vision rotation error")
    _save(fig, out)
    plt.close(fig)
    return out


def plot_success_map(cells: Sequence[Mapping], out: Path) -> Path:
    """Success rate over rotation x translation error (one panel per clearance), each
    cell annotated with successes/n."""
    plt = _plt()
    clearances = sorted({c["clearance_mm"] for c in cells}, key=lambda v: (v is not None, v or 0))
    fig, axes = plt.subplots(len(clearances), 1, figsize=(8, 1.2 + 2.4 * len(clearances) ** 0.8 + 0.25 * len({c["trans_error_mm"] for c in cells})),
                             squeeze=False, constrained_layout=True)
    mesh = None
    for ax, clr in zip(axes[:, 0], clearances):
        sub = [c for c in cells if c["clearance_mm"] == clr]
        rots = sorted({c["rot_error_deg"] for c in sub})
        transs = sorted({c["trans_error_mm"] for c in sub})
        grid = np.full((len(transs), len(rots)), np.nan)
        text = {}
        for c in sub:
            i, j = transs.index(c["trans_error_mm"]), rots.index(c["rot_error_deg"])
            grid[i, j] = c["rate"]
            text[i, j] = f"{c['successes']}/{c['n']}"
        mesh = ax.imshow(grid, origin="lower", aspect="auto", cmap="RdYlGn", vmin=0.0, vmax=1.0, interpolation="nearest")
        for (i, j), s in text.items():
            v = grid[i, j]
            ax.text(j, i, s, ha="center", va="center", fontsize=7, color="black" if not (v < 0.2 or v > 0.85) else "white")
        ax.set_xticks(range(len(rots)), [f"{r:g}" for r in rots], fontsize=8)
        ax.set_yticks(range(len(transs)), [f"{t:g}" for t in transs], fontsize=8)
        ax.set_xlabel("injected rotation error (deg)")
        ax.set_ylabel("translation error (mm)")
        ax.set_title("Success map" + (f", clearance {clr:g} mm" if clr is not None else ""), fontsize=10)
    if mesh is not None:
        fig.colorbar(mesh, ax=axes[:, 0].tolist(), label="success rate", shrink=0.9)
    _save(fig, out)
    plt.close(fig)
    return out


def plot_forces_and_slip(cells: Sequence[Mapping], out: Path) -> Path:
    """Median (and 90th percentile) peak horizontal force, median peak force, slip rate
    and rotation-error-removal rate against rotation error."""
    plt = _plt()
    series = _series(cells)
    many_clr = len({k[1] for k in series}) > 1
    fig, (ax_f, ax_s) = plt.subplots(2, 1, sharex=True, figsize=(7.5, 6.5), constrained_layout=True)
    for i, ((trans, clr), group) in enumerate(series.items()):
        x = _arr(group, "rot_error_deg")
        label = _label(trans, clr, many_clr)
        line, = ax_f.plot(x, _arr(group, "peak_horizontal_force_median_n"), marker="o", ms=4, label=f"horizontal, median ({label})")
        ax_f.fill_between(x, _arr(group, "peak_horizontal_force_median_n"), _arr(group, "peak_horizontal_force_p90_n"),
                          color=line.get_color(), alpha=0.15, lw=0)
        ax_f.plot(x, _arr(group, "peak_force_median_n"), marker="s", ms=4, ls=":", color=line.get_color(), label=f"total, median ({label})")
        y = _arr(group, "slip_rate")
        lo, hi = _arr(group, "slip_wilson_low"), _arr(group, "slip_wilson_high")
        ax_s.errorbar(x + 0.02 * i, y, yerr=[y - lo, hi - y], marker="o", ms=4, capsize=3, color=line.get_color(), label=f"slip ({label})")
        rr = _arr(group, "removal_rate")
        if np.isfinite(rr).any():
            ax_s.plot(x, rr, marker="^", ms=5, ls="--", color=line.get_color(), label=f"rotation error removed ({label})")
    ax_f.axhline(HORIZONTAL_FORCE_LIMIT_N, color="tab:red", ls="--", lw=1, label=f"horizontal limit {HORIZONTAL_FORCE_LIMIT_N:g} N")
    ax_f.axhline(PAPER_FORCE_ENVELOPE_N, color="black", ls="-.", lw=1, label=f"paper's envelope ~{PAPER_FORCE_ENVELOPE_N:g} N")
    ax_f.set_ylabel("peak force (N)\n(band: median to 90th pct.)")
    ax_f.grid(True, alpha=0.3)
    ax_f.legend(fontsize=7)
    ax_s.axhline(0.5, color="black", ls="-.", lw=1, label="paper: removal ~50 %")
    ax_s.set_ylabel("rate")
    ax_s.set_ylim(-0.05, 1.05)
    ax_s.set_xlabel("injected rotation error (deg)")
    ax_s.grid(True, alpha=0.3)
    ax_s.legend(fontsize=7)
    fig.suptitle("Peak forces, slip and rotation-error removal")
    _save(fig, out)
    plt.close(fig)
    return out


def plot_sweep(cells: Sequence[Mapping], out_dir: Path, theoretical_limit_deg: float | None = None) -> dict[str, Path]:
    """All sweep plots into `out_dir`; returns {name: path}."""
    out_dir = Path(out_dir)
    return {
        "success_vs_rotation": plot_success_vs_rotation(cells, out_dir / "success_vs_rotation.png", theoretical_limit_deg),
        "success_map": plot_success_map(cells, out_dir / "success_map.png"),
        "forces_and_slip": plot_forces_and_slip(cells, out_dir / "forces_and_slip.png"),
    }
