"""How sure `solve` is: a confidence in 0..1 per side and per piece, calibrated on
generated puzzles with full truth.

- Side (tab or blank): the probability that its first candidate (the lowest tab/blank
  cost among every side of every other piece) is its true partner. From MATCH's costs:
  the margin between its best and second-best candidate, the same margin seen from that
  candidate, how good the best fit is against the set's typical best fit, and the
  outline confidence of both pieces.
- Side (flat): the probability that it is truly a flat (border) side, from CORNER's
  confidence in the kind.
- Piece: the probability that its outline and corners are right (outline within 1 % of
  the piece's size, every corner within 2 %): from CORNER's quadrilateral cost, kinks in
  the outline that no cut makes (a notch, the junction of two touching pieces), its size
  against the set's, and how well its sides fit any other side at all (a wrongly traced
  side fits nothing); a piece with three or four flat sides fits no grid of 2 x 2 or
  more and gets `IMPOSSIBLE`. A piece below `DOUBTFUL_BELOW` is *doubtful*: `solve` leaves it out
  of the layout unless asked to keep it.

Each confidence is a logistic model of those features followed by an isotonic map of its
logit onto the measured rate (both fitted by `fit_calibration`, numpy/scipy only), whose
blocks are shrunk towards one half by one success and one failure, so that a block of
few examples does not claim certainty. The fitted numbers are in `calibration_data`,
written by `benchmarks/bench_confidence.py fit`; the reliability of the fit on other
seeds is in docs/results/solve/confidence.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np
from scipy.optimize import isotonic_regression, minimize

from jigsawbot.geometry import SideKind
from jigsawbot.solve.costs import SideCosts
from jigsawbot.vision.corner import PieceFeatures

DOUBTFUL_BELOW = 0.2
"""A piece whose outline confidence is below this is doubtful (left out of the layout by
default): wrong by 4 to 1 or more. Chosen on the calibration's own runs (the fit set) for
the most true neighbour pairs side by side: leaving out the pieces below 0.2 put 1456 of
1576 side by side, none 1445, below 0.5 1408 (an outline only somewhat doubtful is more
often placed right than not, and leaving it out loses all of its pairs)."""

PIECE_FEATURES = ("corner_cost", "concave_kink", "extra_corner", "size_off", "worst_fit", "mean_fit", "too_many_flats")
"""Left out, because they differ between generated pieces and the dev set's photographs
more than between right and wrong outlines: the outline's roughness (resolution, JPEG),
how unequal opposite sides are, CORNER's least sure side kind (real flat sides bow)."""
SIDE_FEATURES = ("margin", "gap", "partner_margin", "fit", "own_outline", "partner_outline", "layout")

_CLIP = 3.0


def _turns(curve: np.ndarray, k: int) -> np.ndarray:
    """Signed turn (radians, + left) at every sample of a closed right-handed curve,
    between the chords to the samples k behind and k ahead."""
    a = curve - np.roll(curve, k, axis=0)
    b = np.roll(curve, -k, axis=0) - curve
    return np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1))


def _peaks(values: np.ndarray, window: int) -> np.ndarray:
    """Circular local maxima of `values` (non-maximum suppression over +-window), largest first."""
    n = len(values)
    out: list[int] = []
    for i in np.argsort(-values):
        if all(min(abs(i - j), n - abs(i - j)) > window for j in out):
            out.append(int(i))
        if len(out) >= 8:
            break
    return values[np.array(out, int)]


def _best_costs(costs: SideCosts) -> tuple[np.ndarray, np.ndarray]:
    """Per side: its best tab/blank cost (inf if none) and the set's median of those."""
    best = costs.mate_cost().min(axis=1)
    finite = best[np.isfinite(best)]
    med = float(np.median(finite)) if len(finite) else 1.0
    return best, max(med, 1e-12)


def _log_ratio(a, b) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.log(np.asarray(a, float) / np.asarray(b, float))
    return np.clip(np.nan_to_num(r, nan=0.0, posinf=_CLIP, neginf=-_CLIP), -_CLIP, _CLIP)


def piece_features(pieces: Sequence[PieceFeatures], costs: SideCosts) -> np.ndarray:
    """(N, len(PIECE_FEATURES)) the raw outline features of every piece (module docstring)."""
    best, med = _best_costs(costs)
    sizes = np.array([np.sqrt(p.shape.area_px) for p in pieces])
    med_size = float(np.median(sizes))
    rows = []
    for n, f in enumerate(pieces):
        curve = f.shape.contour_px * np.array([1.0, -1.0])
        size, spacing = sizes[n], f.shape.spacing_px
        k = max(2, int(round(0.02 * size / spacing)))
        turn = _turns(curve, k)
        convex = _peaks(turn, 2 * k)
        mate = [4 * n + s for s in range(4) if f.sides[s].kind is not SideKind.FLAT]
        fits = _log_ratio(best[mate], med) if mate else np.zeros(1)
        rows.append([
            np.log10(max(f.score, 1e-2)),
            float(-turn.min()) / (np.pi / 2),
            float(convex[4]) / (np.pi / 2) if len(convex) > 4 else 0.0,
            abs(float(np.log(size / med_size))),
            float(fits.max()),
            float(fits.mean()),
            float(sum(s.kind is SideKind.FLAT for s in f.sides) > 2),
        ])
    return np.array(rows, float).reshape(len(pieces), len(PIECE_FEATURES))


def layout_agreement(layout, first: np.ndarray) -> np.ndarray:
    """Per side: +1 if the layout sets its first candidate against it, -1 if another side,
    0 if nothing (unplaced, on the border, or no layout)."""
    out = np.zeros(len(first))
    if layout is not None:
        for a, sa, b, sb in layout.adjacent_pairs():
            i, j = 4 * a + sa, 4 * b + sb
            out[i] = 1.0 if first[i] == j else -1.0
            out[j] = 1.0 if first[j] == i else -1.0
    return out


def side_features(costs: SideCosts, outline_logit: np.ndarray, layout=None) -> tuple[np.ndarray, np.ndarray]:
    """(S, len(SIDE_FEATURES)) raw match features of every side and (S,) its first
    candidate (-1 where it has none; flats have none). outline_logit: (N,) each piece's
    outline model output before the squashing (`Model.logit`); layout: the solved
    `Layout` (None: not yet solved)."""
    m = costs.mate_cost()
    s = len(m)
    best, med = _best_costs(costs)
    two = np.argpartition(m, 1, axis=1)[:, :2]  # the two lowest of each row (not a full sort: S can be 4000)
    swap = m[np.arange(s)[:, None], two][:, 1] < m[np.arange(s)[:, None], two][:, 0]
    order = np.where(swap[:, None], two[:, ::-1], two)
    first = np.where(np.isfinite(best), order[:, 0], -1)
    rows = np.arange(s)
    c1 = m[rows, order[:, 0]]
    c2 = m[rows, order[:, 1]]
    floor = 1e-3 * med
    j = np.maximum(first, 0)
    # The partner's margin: its best cost to any side but this one, against this pair's.
    b2 = m[rows, order[:, 1]]
    others = np.where(order[j, 0] == rows, b2[j], c1[j])
    own = m[j, rows]
    with np.errstate(invalid="ignore"):
        gap = np.clip(np.nan_to_num((c2 - c1) / med, nan=0.0, posinf=_CLIP), 0.0, _CLIP)
    x = np.stack([
        np.clip(_log_ratio(c2, np.maximum(c1, floor)), 0.0, _CLIP),
        gap,
        _log_ratio(others, np.maximum(own, floor)),
        _log_ratio(c1, med),
        np.repeat(outline_logit, 4),
        np.asarray(outline_logit)[j // 4],
        layout_agreement(layout, first),
    ], axis=1)
    return np.where(first[:, None] >= 0, x, 0.0), first


@dataclass(frozen=True)
class Model:
    """A logistic model of standardised features, then an isotonic map of its logit:
    p = interp(logit, knots, values)."""

    mean: np.ndarray
    std: np.ndarray
    weights: np.ndarray
    bias: float
    knots: np.ndarray
    values: np.ndarray

    def logit(self, x: np.ndarray) -> np.ndarray:
        z = (np.asarray(x, float) - self.mean) / self.std
        return np.clip(z @ self.weights + self.bias, -12.0, 12.0)

    def probability(self, x: np.ndarray) -> np.ndarray:
        return np.interp(self.logit(x), self.knots, self.values)

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: dict) -> "Model":
        return cls(**{k: (np.asarray(v, float) if isinstance(v, list) else float(v)) for k, v in d.items()})


def fit_model(x: np.ndarray, y: np.ndarray, l2: float = 1e-2, weights: np.ndarray | None = None) -> Model:
    """Logistic regression (L2, scipy's L-BFGS) on standardised `x`, then isotonic
    regression of `y` on its logit (scipy), each block shrunk by one success and one
    failure: (k + 1) / (n + 2). `weights`: per example (default 1). Hand-written because
    sklearn is not a dependency."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    wt = np.ones(len(y)) if weights is None else np.asarray(weights, float)
    wt = wt / wt.mean()
    mean, std = x.mean(axis=0), x.std(axis=0)
    std = np.where(std > 1e-9, std, 1.0)
    z = (x - mean) / std

    def loss(w):
        t = z @ w[:-1] + w[-1]
        p = 1.0 / (1.0 + np.exp(-t))
        g = wt * (p - y)
        return (wt * (np.logaddexp(0.0, t) - y * t)).mean() + l2 * (w[:-1] @ w[:-1]), np.append(z.T @ g / len(y) + 2 * l2 * w[:-1], g.mean())

    w = minimize(loss, np.zeros(z.shape[1] + 1), jac=True, method="L-BFGS-B").x
    logit = np.clip(z @ w[:-1] + w[-1], -12.0, 12.0)
    order = np.argsort(logit, kind="stable")
    fitted = isotonic_regression(y[order], weights=wt[order]).x
    knots, values = [], []
    start = 0
    for end in range(1, len(order) + 1):  # one knot per block of equal fitted value
        if end == len(order) or fitted[end] != fitted[start]:
            n = float(wt[order[start:end]].sum())
            k = float((wt * y)[order[start:end]].sum())
            lo, hi = logit[order[start]], logit[order[end - 1]]
            knots.append(0.5 * (lo + hi))
            values.append((k + 1.0) / (n + 2.0))
            start = end
    return Model(mean, std, w[:-1], float(w[-1]), np.array(knots), np.maximum.accumulate(np.array(values)))


@dataclass(frozen=True)
class Calibration:
    outline: Model
    side: Model
    flat: Model

    def to_dict(self) -> dict:
        return {"outline": self.outline.to_dict(), "side": self.side.to_dict(), "flat": self.flat.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> "Calibration":
        return cls(*(Model.from_dict(d[k]) for k in ("outline", "side", "flat")))


@lru_cache(maxsize=1)
def default_calibration() -> Calibration:
    """The calibration shipped with the package (`calibration_data.CALIBRATION`)."""
    from jigsawbot.solve.calibration_data import CALIBRATION

    return Calibration.from_dict(CALIBRATION)


@dataclass(frozen=True)
class Confidence:
    """piece[p]: outline confidence of piece p; side[4p + k]: side k's (module docstring);
    first[4p + k]: that side's first candidate (-1: none); doubtful: pieces below
    `DOUBTFUL_BELOW`."""

    piece: np.ndarray
    side: np.ndarray
    first: np.ndarray
    doubtful: tuple[int, ...]


IMPOSSIBLE = 0.01
"""The outline confidence of a piece that no grid of at least 2 x 2 holds: three or four
flat sides (a rule, not fitted: no right outline of the tuning runs has them)."""


def _outline_probability(model: "Model", x: np.ndarray) -> np.ndarray:
    p = model.probability(x)
    return np.where(x[:, PIECE_FEATURES.index("too_many_flats")] > 0, np.minimum(p, IMPOSSIBLE), p)


def doubtful_pieces(outline_confidence: np.ndarray) -> tuple[int, ...]:
    """The pieces to leave out of the layout: those whose outline confidence is below
    `DOUBTFUL_BELOW`, unless fewer than two pieces would be left."""
    out = tuple(int(p) for p in np.flatnonzero(np.asarray(outline_confidence) < DOUBTFUL_BELOW))
    return () if len(outline_confidence) - len(out) < 2 else out


def piece_confidence(pieces: Sequence[PieceFeatures], costs: SideCosts, calibration: Calibration | None = None) -> np.ndarray:
    """(N,) every piece's outline confidence (module docstring)."""
    cal = default_calibration() if calibration is None else calibration
    return _outline_probability(cal.outline, piece_features(pieces, costs))


def confidences(pieces: Sequence[PieceFeatures], costs: SideCosts, layout=None, calibration: Calibration | None = None) -> Confidence:
    """Every piece's and side's confidence (module docstring) from CORNER's features, the
    all-pairs side costs of the same pieces and the layout solved from them (if any)."""
    cal = default_calibration() if calibration is None else calibration
    px = piece_features(pieces, costs)
    piece = _outline_probability(cal.outline, px)
    sx, first = side_features(costs, cal.outline.logit(px), layout)
    side = cal.side.probability(sx)
    flat = np.array([k is SideKind.FLAT for k in costs.kinds])
    kind_conf = np.array([[s.confidence] for p in pieces for s in p.sides])
    side = np.where(flat, cal.flat.probability(kind_conf), np.where(first >= 0, side, 0.0))
    doubtful = tuple(int(p) for p in np.flatnonzero(piece < DOUBTFUL_BELOW))
    return Confidence(piece=piece, side=np.clip(side, 0.0, 1.0), first=first, doubtful=doubtful)


def fit_calibration(runs: Sequence[dict]) -> Calibration:
    """The calibration from runs with full truth: each a dict of `features` (the pieces'
    `PieceFeatures`), `costs` (their `SideCosts`), `pairs` (true neighbours as (a, side a,
    b, side b) in piece indices) and `labels` (per piece `outline_err`, `corner_err`
    as fractions of its size, None when unknown and taken as right, and `true_kinds`);
    optionally `weight`, of each of its examples (default 1)."""
    px, py, pw = [], [], []
    for run in runs:
        x = piece_features(run["features"], run["costs"])
        px.append(x)
        py.append(piece_right(run["labels"]))
        pw.append(np.full(len(x), float(run.get("weight", 1.0))))
    outline = fit_model(np.concatenate(px), np.concatenate(py), weights=np.concatenate(pw))
    sx, sy, sw, fx, fy = [], [], [], [], []
    for run, x in zip(runs, px):
        x_side, first, right = run_sides(run, outline, x)
        mate = first >= 0
        sx.append(x_side[mate])
        sy.append(right[mate])
        sw.append(np.full(int(mate.sum()), float(run.get("weight", 1.0))))
        for p, f in enumerate(run["features"]):
            for k, s in enumerate(f.sides):
                if s.kind is SideKind.FLAT:
                    fx.append([s.confidence])
                    fy.append(run["labels"][p]["true_kinds"][k] == "flat")
    side = fit_model(np.concatenate(sx), np.concatenate(sy), weights=np.concatenate(sw))
    flat = fit_model(np.array(fx), np.array(fy, float))
    return Calibration(outline, side, flat)


def run_sides(run: dict, outline: Model, x: np.ndarray | None = None, drop_doubtful: bool = True):
    """A run's side features, first candidates and whether those are right, with the
    layout that `solve` makes of it (doubtful pieces left out): (x, first, right)."""
    from jigsawbot.solve.layout import layout_without

    if x is None:
        x = piece_features(run["features"], run["costs"])
    left_out = doubtful_pieces(_outline_probability(outline, x)) if drop_doubtful else ()
    rows, cols = run["meta"].get("rows"), run["meta"].get("cols")
    layout = layout_without(run["costs"], rows, cols, left_out)
    x_side, first = side_features(run["costs"], outline.logit(x), layout)
    return x_side, first, first_right(run["costs"], run["pairs"], first)


def piece_right(labels: Sequence[dict]) -> np.ndarray:
    """Per piece: 1.0 if its outline (<= 1 %) and corners (<= 2 %) are right, or unknown."""
    return np.array([1.0 if lab["outline_err"] is None else float(lab["outline_err"] <= 0.01 and lab["corner_err"] <= 0.02)
                     for lab in labels])


def first_right(costs: SideCosts, pairs, first: np.ndarray) -> np.ndarray:
    """Per side: 1.0 if its first candidate is its true partner."""
    partner = np.full(len(costs.kinds), -1)
    for a, sa, b, sb in pairs:
        partner[4 * a + sa], partner[4 * b + sb] = 4 * b + sb, 4 * a + sa
    return ((first >= 0) & (first == partner)).astype(float)
