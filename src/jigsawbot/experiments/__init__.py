"""Experiments: force histories of single runs (Fig. 7 and 8), sweeps of injected vision
errors over many seeds, their statistics, plots and reports (Section 5 of the paper).

- `forces`: read a run's `forces.csv` and `result.json`, draw the force history.
- `sweep`: a grid of injected errors -> trials run in local processes or on Ray,
  one CSV row per trial as it finishes, resumable. Its parts: `grid` (the grid and its
  trials), `triallog` (the format of trials.csv and sweep.json), `lock` (one sweep per
  folder), `executors` (where trials run). `summary` reads the log: summary and plots.
- `outputs`: atomic, run-id-stamped output files and the output-folder check.
- `stats`: Wilson intervals, medians and percentiles that skip missing values.
- `report`: `report.md` and `report.html` of a sweep, next to the paper's figures.
- `trial`: the trial function that runs one real assembly (`jigsawbot.experiments.run`).
"""

from jigsawbot.experiments.errors import ExperimentError, RunDataError, SweepError, TrialUnavailable
from jigsawbot.experiments.sweep import RESULT_FIELDS, Grid, SweepResult, TrialSpec, parse_values, run_sweep

__all__ = [
    "RESULT_FIELDS",
    "ExperimentError",
    "Grid",
    "RunDataError",
    "SweepError",
    "SweepResult",
    "TrialSpec",
    "TrialUnavailable",
    "parse_values",
    "run_sweep",
]
