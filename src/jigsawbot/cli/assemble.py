"""`jigsawbot assemble`: one simulated assembly with its report: two pieces (the paper's
experiment), or with `--grid RxC` a whole puzzle."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from jigsawbot.cli.app import app, job_progress_level, show_progress
from jigsawbot.cli._checks import finite, interrupt_note
from jigsawbot.errors import ConfigError
from jigsawbot.paper import FIT_TOLERANCE_M


@app.command()
def assemble(
    grid: str = typer.Option(None, "--grid", help="Assemble a whole R x C puzzle (e.g. 3x3) scattered on the table; without it, the paper's two pieces."),
    cut: str = typer.Option("regular", "--cut", help="With --grid: the cut style, 'regular' or parts of irregular, varied-tabs, wavy joined by '+' (the generator's styles)."),
    seed: int = typer.Option(0, min=0, help="Seed of the puzzle, the placement and the sensors, >= 0 (same seed, same run)."),
    rot_error: float = typer.Option(0.0, "--rot-error", callback=finite(), help="Rotation error added to the vision solution, degrees (eq. 25)."),
    trans_error: float = typer.Option(0.0, "--trans-error", callback=finite(0.0), help="Translation error added to the handle target, mm (>= 0; its direction is drawn from the seed)."),
    clearance_mm: float = typer.Option(FIT_TOLERANCE_M * 1e3, callback=finite(0.0), help="Fit clearance between the pieces, mm, >= 0 (paper: 0.03 in)."),
    out: Path = typer.Option(Path("out/assembly"), help="Folder for result.json, forces.csv, images, plots (checked before the run)."),
    video: bool = typer.Option(False, "--video", help="Also write assembly.mp4 from the overview camera."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as one JSON object."),
) -> None:
    """Scan, MATCH, pick, raw positioning, transition and fine assembly of two pieces;
    with --grid, every piece of a puzzle found, solved from its shape and nested by
    force into its placed neighbours, one by one.

    Every file is written whole under a temporary name and renamed; result.json comes
    last and lists the files of this run, each stamped with its run_id."""
    from jigsawbot.experiments.grid import check_injected_errors
    from jigsawbot.experiments.outputs import ensure_output_dir
    from jigsawbot.geometry import PuzzleConfig

    check_injected_errors(rot_error, trans_error)
    try:
        PuzzleConfig(clearance_m=clearance_mm * 1e-3)  # the puzzle's own checks, before any work
    except ConfigError as exc:
        raise ConfigError(f"--clearance-mm {clearance_mm:g}: {exc}") from None
    try:
        PuzzleConfig(style=cut)
    except ConfigError as exc:
        raise ConfigError(f"--cut: {exc}") from None
    if cut != "regular" and grid is None:
        raise ConfigError("--cut needs --grid: the two-piece cell is the paper's regular cut")
    rows_cols = None
    if grid is not None:
        from jigsawbot.experiments.puzzle_run import parse_grid

        rows_cols = parse_grid(grid)
    ensure_output_dir(out)  # before the simulator and controller are even imported
    if rows_cols is not None:
        _assemble_puzzle(rows_cols, seed, rot_error, trans_error, clearance_mm, out, video, as_json, cut)
    from jigsawbot.experiments.run import run_assembly

    with interrupt_note(f"the assembly did not finish; {out}/result.json is not from this run "
                        "(files stamped with another run_id, or none, are from an earlier run)"):
        result = run_assembly(
            seed=seed, rot_error_deg=rot_error, trans_error_mm=trans_error, clearance_mm=clearance_mm,
            out_dir=out, video=video, progress_level=job_progress_level(as_json),
        )
    if as_json:
        typer.echo(json.dumps(result, default=float))
    else:
        verdict = "SUCCESS" if result["success"] else f"FAILED ({result.get('failure_reason')})"
        typer.echo(
            f"{verdict}: position error {result['position_error_mm']:.2f} mm, rotation error "
            f"{result['rotation_error_deg']:.2f} deg, peak horizontal force {result['peak_horizontal_force_n']:.2f} N, "
            f"wall {result['wall_time_s']:.1f} s; results in {out}"
        )
    raise typer.Exit(0 if result["success"] else 1)


def _assemble_puzzle(rows_cols, seed, rot_error, trans_error, clearance_mm, out: Path, video: bool, as_json: bool, cut: str) -> None:
    from jigsawbot.experiments.puzzle_run import run_puzzle

    rows, cols = rows_cols
    with interrupt_note(f"the assembly did not finish; {out}/result.json is not from this run "
                        "(files stamped with another run_id, or none, are from an earlier run)"):
        result = run_puzzle(rows, cols, seed=seed, rot_error_deg=rot_error, trans_error_mm=trans_error,
                            clearance_mm=clearance_mm, out_dir=out, video=video,
                            progress_level=job_progress_level(as_json), progress_bar=show_progress(), cut=cut)
    internal = result.get("failure_reason") == "internal_error"
    if as_json:
        typer.echo(json.dumps(result, default=float))
    elif internal:
        pass  # said once, on stderr, below
    else:
        verdict = "SUCCESS" if result["success"] else f"FAILED ({result.get('failure_reason')})"
        worst = result.get("max_position_error_mm")
        typer.echo(
            f"{verdict}: {result['pieces_in_tolerance']} of {result['pieces_total']} pieces in place"
            + (f", worst {worst:.2f} mm / {result['max_rotation_error_deg']:.2f} deg" if worst is not None else "")
            + f", layout {'right' if result['layout_correct'] else 'wrong'}, pushes <= {result['max_neighbour_displacement_mm']:.2f} mm, "
            f"wall {result['wall_time_s']:.0f} s; results in {out}"
        )
    if internal:
        # A bug, not the user's input: the run still wrote its files (result.json says
        # where it stopped); the one line says so, last, and the status is not 2.
        typer.echo(f"error: internal error, the assembly stopped: {result.get('message')}; "
                   f"{result.get('pieces_in_tolerance', 0)} of {result.get('pieces_total')} pieces were in place; "
                   f"results so far in {out} (run with -v for the traceback)", err=True)
        raise typer.Exit(70)  # EX_SOFTWARE
    raise typer.Exit(0 if result["success"] else 1)
