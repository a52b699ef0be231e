"""`jigsawbot forces`, `jigsawbot sweep`, `jigsawbot report`: force-history plots of one
run, sweeps of injected vision errors over many seeds, and their reports (Section 5)."""

from __future__ import annotations

import importlib
import json
import os
import shlex
import sys
from pathlib import Path

import typer

from jigsawbot.cli.app import app, show_progress
from jigsawbot.cli._checks import finite, interrupt_note
from jigsawbot.errors import ConfigError

DEFAULT_TRIAL = "jigsawbot.experiments.trial:run_assembly_trial"


def load_trial_function(spec: str):
    """`module:function` -> the function (a top-level callable, so workers can import it)."""
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(f"--trial {spec!r}: expected MODULE:FUNCTION, e.g. {DEFAULT_TRIAL}")
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # as `python -m` does: modules in the current folder
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise ConfigError(f"--trial {spec!r}: cannot import module {exc.name!r}") from None
    fn = getattr(module, attr, None)
    if not callable(fn):
        raise ConfigError(f"--trial {spec!r}: {module_name} has no function {attr}")
    return fn


@app.command()
def forces(
    run_dir: Path = typer.Argument(..., help="A run folder holding forces.csv (and optionally result.json)."),
    out: Path = typer.Option(None, help="PNG to write (default: RUN_DIR/force_history.png)."),
    full: bool = typer.Option(False, help="Plot the whole recording, not only the logged phases."),
    piece: str = typer.Option(None, "--piece", help="Whole-puzzle run only: one piece's insertion, by its id or its slot ROW,COL."),
) -> None:
    """Draw a run's force history (the paper's Fig. 7 and 8).

    Tip, side and pitch force of both fingers against time, phases shaded, characteristic
    points (result.json events) marked."""
    from jigsawbot.experiments.forces import draw_run
    from jigsawbot.experiments.outputs import ensure_output_dir

    if out is not None:
        if out.is_dir():
            raise ConfigError(f"--out {out}: is a folder; give a PNG file name such as {out / 'force_history.png'}")
        ensure_output_dir(out.parent, what="--out folder")
    with interrupt_note("the force plot was not written (an earlier one, if any, is unchanged)"):
        typer.echo(str(draw_run(run_dir, out, full=full, piece=piece)))


@app.command()
def sweep(
    rot_errors: str = typer.Option(..., help="Rotation errors, deg: start:stop:step and/or comma list, e.g. 0:6:0.5."),
    trials: int = typer.Option(..., min=1, help="Seeds per grid cell."),
    out: Path = typer.Option(..., help="Sweep folder (trials.csv, summary, plots); rerun to resume. Checked before the sweep starts."),
    trans_errors: str = typer.Option("0", help="Translation errors, mm (same syntax)."),
    clearances: str = typer.Option(None, help="Puzzle clearances, mm (same syntax); default: the cell's."),
    workers: int = typer.Option(None, min=0, help="Local worker processes (default: CPU count; 0: in this process)."),
    ray: str = typer.Option(None, "--ray", help="Run on the Ray cluster at this address instead (needs jigsawbot[ray]); 'local' starts one here."),
    seed_base: int = typer.Option(0, min=0, help="First seed, >= 0; cell trials use seed_base .. seed_base + trials - 1."),
    timeout: float = typer.Option(None, callback=finite(0.0), help="Per-trial time limit, s (a trial past it is recorded as crashed); 0 or unset: no limit."),
    retry_crashed: bool = typer.Option(False, help="Run again the trials recorded as crashed (the summary counts each trial once, its last row)."),
    keep_runs: bool = typer.Option(False, help="Keep each trial's run folder in OUT/runs/."),
    limit_deg: float = typer.Option(None, callback=finite(0.0), help="Predicted tolerance to draw, deg (default: eq. 26-27 for a 0.25 in pseudo radius)."),
    puzzle_grid: str = typer.Option(None, "--grid", help="Whole-puzzle trials: assemble an R x C puzzle (e.g. 3x3) per trial, the errors injected at every placement."),
    cut: str = typer.Option("regular", "--cut", help="With --grid: the cut style ('regular', or parts of irregular, varied-tabs, wavy joined by '+')."),
    trial: str = typer.Option(DEFAULT_TRIAL, help="Trial function MODULE:FUNCTION taking a TrialSpec, returning a dict; a folder holds the trials of one function only."),
    progress: bool = typer.Option(True, help="Progress bar on stderr (off under -q)."),
    force: bool = typer.Option(False, "--force", help="Allow grids of more than 100000 trials."),
) -> None:
    """Run assemblies over a grid of injected vision errors x seeds.

    One row per trial is appended to OUT/trials.csv as it finishes (rerun to resume);
    then OUT/summary.csv, summary.json and the plots are written. The job's size is
    said first, on stderr; Ctrl-C or SIGTERM stops the workers, keeps every finished row
    and says so in one line."""
    from jigsawbot.experiments import trial as trial_module
    from jigsawbot.experiments.errors import Interrupted, RunInterrupted
    from jigsawbot.experiments.grid import MAX_TRIALS, Grid, parse_values
    from jigsawbot.experiments.outputs import ensure_output_dir
    from jigsawbot.experiments.sweep import run_sweep

    limit = None if force else MAX_TRIALS
    grid = Grid(
        rot_errors_deg=parse_values(rot_errors, "--rot-errors", limit),
        trans_errors_mm=parse_values(trans_errors, "--trans-errors", limit),
        clearances_mm=parse_values(clearances, "--clearances", limit) if clearances else (None,),
        trials=trials,
        seed_base=seed_base,
    )
    grid.check_size(limit)
    puzzle = None
    if puzzle_grid is not None:
        from jigsawbot.experiments.puzzle_run import parse_grid
        from jigsawbot.geometry import PuzzleConfig

        if trial != DEFAULT_TRIAL:
            raise ConfigError("give --grid or --trial, not both: --grid runs whole-puzzle trials")
        try:
            PuzzleConfig(style=cut)
        except ConfigError as exc:
            raise ConfigError(f"--cut: {exc}") from None
        puzzle = trial_module.PuzzleTrial(*parse_grid(puzzle_grid), cut=cut)
    elif cut != "regular":
        raise ConfigError("--cut needs --grid: two-piece trials are the paper's regular cut")
    ensure_output_dir(out)
    fn = puzzle if puzzle is not None else load_trial_function(trial)
    if fn is trial_module.run_assembly_trial:
        trial_module.check_available()  # fail now, not as hundreds of crashed rows
    args = ["jigsawbot", "sweep", "--rot-errors", rot_errors, "--trans-errors", trans_errors]
    args += ["--clearances", clearances] if clearances else []
    args += ["--trials", str(trials), "--seed-base", str(seed_base), "--out", str(out)]
    args += ["--ray", ray] if ray else (["--workers", str(workers)] if workers is not None else [])
    args += ["--timeout", f"{timeout:g}"] if timeout else []
    args += ["--limit-deg", f"{limit_deg:g}"] if limit_deg is not None else []
    args += ["--keep-runs"] if keep_runs else []
    args += ["--trial", trial] if trial != DEFAULT_TRIAL else []
    args += ["--grid", puzzle_grid] + (["--cut", cut] if cut != "regular" else []) if puzzle is not None else []
    args += ["--force"] if force else []
    try:
        result = run_sweep(
            grid, fn, out, workers=workers, ray_address=ray, progress=progress and show_progress(), command=shlex.join(args),
            timeout_s=timeout or None, retry_crashed=retry_crashed, keep_runs=keep_runs,
            theoretical_limit_deg=limit_deg, experiment=puzzle.name if puzzle is not None else trial, max_trials=limit,
        )
    except KeyboardInterrupt as exc:
        how = str(exc) if isinstance(exc, Interrupted) and str(exc) else (
            f"sweep interrupted (Ctrl-C); the trials finished so far are in {out / 'trials.csv'}; "
            "rerun the same command to resume")
        raise RunInterrupted(how, exit_code=getattr(exc, "exit_code", 130)) from None
    from jigsawbot.experiments.summary import write_summary

    with interrupt_note(f"the sweep finished but its summary was not rewritten; `jigsawbot report {out}` writes it"):
        summary = write_summary(out, theoretical_limit_deg=limit_deg) if (out / "trials.csv").exists() else None
    typer.echo(json.dumps({
        "out": str(result.out_dir), "total": result.total, "skipped": result.skipped, "ran": result.ran,
        "crashed": result.crashed, "elapsed_s": round(result.elapsed_s, 3),
        "trials_per_hour": None if result.ran == 0 else round(result.trials_per_hour, 1),
        "summary": None if summary is None else str(summary.summary_csv),
    }))


@app.command()
def report(
    sweep_dir: Path = typer.Argument(..., help="A sweep folder (with trials.csv)."),
    limit_deg: float = typer.Option(None, callback=finite(0.0), help="Predicted tolerance to draw, deg (default: from sweep.json or eq. 26-27)."),
) -> None:
    """Write a sweep's report.md and report.html.

    The command, throughput, the paper's figures next to ours, the plots and the
    summary table; the summary is recomputed from trials.csv first."""
    from jigsawbot.experiments.report import write_report

    with interrupt_note("each summary and report file is either the new one or the earlier one, whole"):
        md, htm = write_report(sweep_dir, theoretical_limit_deg=limit_deg)
    typer.echo(json.dumps({"markdown": str(md), "html": str(htm)}))
