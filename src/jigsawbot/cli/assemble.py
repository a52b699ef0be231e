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
    pieces: Path = typer.Option(None, "--pieces", help="Assemble real pieces: a `jigsawbot solve --out` folder (its solution.json and outlines.json); the cell builds the solved layout's pieces from their traced outlines."),
    block: tuple[int, int, int, int] = typer.Option((0, 0, 0, 0), "--block", help="With --pieces: first row, first column, rows, columns of the solved layout to build (default: all of it)."),
    piece_size_mm: float = typer.Option(40.0, "--piece-size-mm", callback=finite(0.0), help="With --pieces: the median piece's size (square root of its area), mm."),
    seed: int = typer.Option(0, min=0, help="Seed of the puzzle, the placement and the sensors, >= 0 (same seed, same run)."),
    rot_error: float = typer.Option(0.0, "--rot-error", callback=finite(), help="Rotation error added to the vision solution, degrees (eq. 25)."),
    trans_error: float = typer.Option(0.0, "--trans-error", callback=finite(0.0), help="Translation error added to the handle target, mm (>= 0; its direction is drawn from the seed)."),
    clearance_mm: float = typer.Option(FIT_TOLERANCE_M * 1e3, callback=finite(0.0), help="Fit clearance between the pieces, mm, >= 0 (paper: 0.03 in)."),
    out: Path = typer.Option(Path("out/assembly"), help="Folder for result.json, forces.csv, images, plots (checked before the run)."),
    video: bool = typer.Option(False, "--video", help="Also write assembly.mp4 from the overview camera."),
    fuse: bool = typer.Option(False, "--fuse", help="With --grid or --pieces: the cell fuses resting pieces far from the gripper into static geometry, so that a large puzzle steps about as fast as a small one (docs/puzzle.md)."),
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
    traced = None
    if pieces is not None:
        if grid is not None or cut != "regular":
            raise ConfigError("give --pieces or --grid/--cut, not both: --pieces builds the solved layout of real pieces")
        traced = _traced_puzzle(pieces, block, piece_size_mm, clearance_mm)
        grid = f"{traced.config.rows}x{traced.config.cols}"
    elif block != (0, 0, 0, 0) or piece_size_mm != 40.0:
        raise ConfigError("--block and --piece-size-mm need --pieces")
    rows_cols = None
    if grid is not None:
        from jigsawbot.experiments.puzzle_run import parse_grid

        rows_cols = parse_grid(grid)
    if fuse and rows_cols is None:
        raise ConfigError("--fuse needs --grid or --pieces: the two-piece cell has nothing to fuse")
    ensure_output_dir(out)  # before the simulator and controller are even imported
    if rows_cols is not None:
        _assemble_puzzle(rows_cols, seed, rot_error, trans_error, clearance_mm, out, video, as_json, cut, traced, fuse)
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


def _traced_puzzle(folder: Path, block, piece_size_mm: float, clearance_mm: float):
    """The puzzle of a `solve` output folder's block, or one clear error."""
    from jigsawbot.errors import GeometryError
    from jigsawbot.experiments.outputs import read_json_object
    from jigsawbot.geometry.traced import Block, puzzle_from_solve

    if not folder.is_dir():
        raise ConfigError(f"--pieces {folder}: not a folder (give the --out folder of `jigsawbot solve`)")
    docs = {}
    for name in ("solution.json", "outlines.json"):
        if not (folder / name).is_file():
            raise ConfigError(f"--pieces {folder}: no {name} (rerun `jigsawbot solve --out {folder}` with this jigsawbot)")
        docs[name] = read_json_object(folder / name)
    if not 5.0 <= piece_size_mm <= 100.0:
        raise ConfigError(f"--piece-size-mm {piece_size_mm:g}: the cell's gripper and camera take pieces of 5 to 100 mm")
    r0, c0, r, c = block
    try:
        return puzzle_from_solve(docs["solution.json"], docs["outlines.json"], None if r == 0 and c == 0 else Block(r0, c0, r, c),
                                 piece_size_m=piece_size_mm * 1e-3, clearance_m=clearance_mm * 1e-3)
    except GeometryError as exc:
        raise ConfigError(f"--pieces {folder}: the traced pieces do not make a puzzle the cell can build: {exc}") from None
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ConfigError(f"--pieces {folder}: solution.json / outlines.json are not as `jigsawbot solve` writes them ({type(exc).__name__}: {exc})") from None


def _assemble_puzzle(rows_cols, seed, rot_error, trans_error, clearance_mm, out: Path, video: bool, as_json: bool, cut: str,
                     traced=None, fuse: bool = False) -> None:
    from jigsawbot.experiments.puzzle_run import run_puzzle

    rows, cols = rows_cols
    with interrupt_note(f"the assembly did not finish; {out}/result.json is not from this run "
                        "(files stamped with another run_id, or none, are from an earlier run)"):
        result = run_puzzle(rows, cols, seed=seed, rot_error_deg=rot_error, trans_error_mm=trans_error,
                            clearance_mm=clearance_mm, out_dir=out, video=video,
                            progress_level=job_progress_level(as_json), progress_bar=show_progress(), cut=cut,
                            puzzle=traced, fuse=fuse)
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
