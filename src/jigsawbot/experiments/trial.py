"""The trial function of `jigsawbot sweep`: one real assembly per `TrialSpec`, run by
`jigsawbot.experiments.run.run_assembly` (the single-assembly runner),
imported when the first trial runs so the sweep engine works without it."""

from __future__ import annotations

import importlib
import logging

from jigsawbot.experiments.errors import TrialUnavailable
from jigsawbot.experiments.grid import TrialSpec

RUNNER_MODULE = "jigsawbot.experiments.run"
RUNNER_FUNCTION = "run_assembly"


def _runner():
    try:
        module = importlib.import_module(RUNNER_MODULE)
    except ModuleNotFoundError as exc:
        if exc.name != RUNNER_MODULE:
            raise  # the runner exists but one of its own imports is missing: show that
        raise TrialUnavailable(
            f"the single-assembly runner {RUNNER_MODULE}.{RUNNER_FUNCTION} cannot be imported; "
            "sweep a test trial function with --trial MODULE:FUNCTION instead"
        ) from None
    fn = getattr(module, RUNNER_FUNCTION, None)
    if not callable(fn):
        raise TrialUnavailable(f"{RUNNER_MODULE} has no function {RUNNER_FUNCTION}(seed, rot_error_deg, trans_error_mm, clearance_mm, out_dir)")
    return fn


def check_available() -> None:
    """Raise `TrialUnavailable` now (before a sweep starts) if the runner is missing."""
    _runner()


def _runner_kwargs(spec: TrialSpec) -> dict:
    """A spec's seed, injected errors and run folder as a runner's arguments, its
    progress lines as debugging lines; a spec without a clearance leaves the runner's
    default."""
    kwargs = {"seed": spec.seed, "rot_error_deg": spec.rot_error_deg, "trans_error_mm": spec.trans_error_mm,
              "out_dir": spec.run_dir, "progress_level": logging.DEBUG}
    if spec.clearance_mm is not None:  # None: the runner's own default clearance
        kwargs["clearance_mm"] = spec.clearance_mm
    return kwargs


def run_assembly_trial(spec: TrialSpec) -> dict:
    """Run one assembly with the spec's seed and injected errors; returns the runner's
    result dict (keys of `jigsawbot.experiments.triallog.RESULT_FIELDS`). A spec without a
    clearance leaves the runner's default. The job's progress lines are debugging lines
    here: a sweep's own line and bar say how it goes."""
    return dict(_runner()(**_runner_kwargs(spec)))


# The compact per-piece record a puzzle trial keeps in trials.csv's `extra` column (the
# whole `per_piece` of result.json stays in the run folder with --keep-runs).
_PIECE_KEYS = ("slot", "id", "strategy", "success", "failure_reason", "position_error_mm", "rotation_error_deg", "max_push_mm", "retries")


class PuzzleTrial:
    """The trial function of `jigsawbot sweep --grid RxC [--cut STYLE]`: one whole-puzzle
    assembly (`jigsawbot.experiments.puzzle_run.run_puzzle`) per `TrialSpec`, with the
    spec's seed and its injected errors at every placement. A plain object, so that the
    sweep's worker processes can take it. The trials.csv fields are the whole puzzle's:
    `success` is the whole puzzle in tolerance, `position_error_mm` / `rotation_error_deg`
    / `tilt_error_deg` the worst piece's, `piece1_displacement_mm` the worst push of a
    placed neighbour, `slipped` any slip."""

    def __init__(self, rows: int, cols: int, cut: str = "regular"):
        self.rows, self.cols, self.cut = int(rows), int(cols), str(cut)

    def __repr__(self) -> str:
        return f"PuzzleTrial(grid={self.rows}x{self.cols}, cut={self.cut})"

    @property
    def name(self) -> str:
        """What the folder's trials measure (sweep.json's `experiment`)."""
        return f"{__name__}:{self!r}"

    def __call__(self, spec: TrialSpec) -> dict:
        from jigsawbot.experiments.puzzle_run import run_puzzle

        r = run_puzzle(self.rows, self.cols, cut=self.cut, **_runner_kwargs(spec))
        out = {
            "success": r["success"], "failure_reason": r.get("failure_reason") or "",
            "position_error_mm": r.get("max_position_error_mm"), "rotation_error_deg": r.get("max_rotation_error_deg"),
            "tilt_error_deg": r.get("max_tilt_error_deg"), "piece1_displacement_mm": r.get("max_neighbour_displacement_mm"),
            "slipped": bool(r.get("slips")), "peak_horizontal_force_n": r.get("peak_horizontal_force_n"),
            "sim_time_s": r.get("sim_time_s"), "wall_time_s": r.get("wall_time_s"),
            "grid": r["grid"], "cut": self.cut, "pieces_total": r["pieces_total"], "pieces_placed": r.get("pieces_placed"),
            "pieces_in_tolerance": r.get("pieces_in_tolerance"), "layout_correct": r.get("layout_correct"),
            "max_seam_error_mm": r.get("max_seam_error_mm"), "slips": r.get("slips"),
            "by_neighbour_count": r.get("by_neighbour_count"),
            "per_piece": [{k: p.get(k) for k in _PIECE_KEYS} for p in r.get("per_piece", [])],
        }
        return out
