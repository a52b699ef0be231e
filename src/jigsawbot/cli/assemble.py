"""`jigsawbot assemble`: one simulated two-piece assembly with its report."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from jigsawbot.cli.app import app
from jigsawbot.cli._checks import finite, interrupt_note


@app.command()
def assemble(
    seed: int = typer.Option(0, min=0, help="Seed of the puzzle, the placement and the sensors, >= 0 (same seed, same run)."),
    rot_error: float = typer.Option(0.0, "--rot-error", callback=finite(), help="Rotation error added to the vision solution, degrees (eq. 25)."),
    trans_error: float = typer.Option(0.0, "--trans-error", callback=finite(0.0), help="Translation error added to the handle target, mm (>= 0; its direction is drawn from the seed)."),
    clearance_mm: float = typer.Option(0.762, callback=finite(), help="Fit clearance between the pieces, mm (paper: 0.03 in)."),
    out: Path = typer.Option(Path("out/assembly"), help="Folder for result.json, forces.csv, images, plots (checked before the run)."),
    video: bool = typer.Option(False, "--video", help="Also write assembly.mp4 from the overview camera."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as one JSON object."),
) -> None:
    """Scan, MATCH, pick, raw positioning, transition and fine assembly of two pieces.

    Every file is written whole under a temporary name and renamed; result.json comes
    last and lists the files of this run, each stamped with its run_id."""
    from jigsawbot.experiments.outputs import ensure_output_dir
    from jigsawbot.geometry import PuzzleConfig

    PuzzleConfig(clearance_m=clearance_mm * 1e-3)  # the puzzle's own checks (ConfigError), before any work
    ensure_output_dir(out)  # before the simulator and controller are even imported
    from jigsawbot.experiments.run import run_assembly

    with interrupt_note(f"the assembly did not finish; {out}/result.json is not from this run "
                        "(files stamped with another run_id, or none, are from an earlier run)"):
        result = run_assembly(
            seed=seed, rot_error_deg=rot_error, trans_error_mm=trans_error, clearance_mm=clearance_mm,
            out_dir=out, video=video, quiet=as_json,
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
