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


def run_assembly_trial(spec: TrialSpec) -> dict:
    """Run one assembly with the spec's seed and injected errors; returns the runner's
    result dict (keys of `jigsawbot.experiments.triallog.RESULT_FIELDS`). A spec without a
    clearance leaves the runner's default. The job's progress lines are debugging lines
    here: a sweep's own line and bar say how it goes."""
    kwargs = {"seed": spec.seed, "rot_error_deg": spec.rot_error_deg, "trans_error_mm": spec.trans_error_mm,
              "out_dir": spec.run_dir, "progress_level": logging.DEBUG}
    if spec.clearance_mm is not None:  # None: the runner's own default clearance
        kwargs["clearance_mm"] = spec.clearance_mm
    return dict(_runner()(**kwargs))
