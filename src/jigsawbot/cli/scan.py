"""`jigsawbot scan`: the vision steps of Section 3 in the simulated cell."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from jigsawbot.cli.app import app, job_progress_level
from jigsawbot.cli._checks import interrupt_note


@app.command()
def scan(
    seed: int = typer.Option(0, min=0, help="Seed of the cell (puzzle, placement, sensors), >= 0."),
    out: Path = typer.Option(Path("out/scan"), help="Folder for piece-*.png, overlay-*.png and scan.json (checked before the run)."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as one JSON object."),
) -> None:
    """Calibrate, scan the table on compressed images, centre over each piece, run
    SHAPE/CORNER/MATCH, and score the result against the simulator's truth."""
    from jigsawbot.experiments.outputs import ensure_output_dir

    ensure_output_dir(out)  # before the simulator and the vision are even imported
    from jigsawbot.experiments.run import run_scan

    with interrupt_note(f"the scan did not finish; {out}/scan.json is not from this run"):
        result = run_scan(seed=seed, out_dir=out, progress_level=job_progress_level(as_json))
    if as_json:
        typer.echo(json.dumps(result, default=float))
    else:
        v = result["vision"]
        typer.echo(
            f"{result['scan']['pieces_found']} pieces; best pair {v['best_pair']} "
            f"({'true' if v['true_pair_chosen'] else 'WRONG'} pair), theta {v['theta_deg']:.2f} deg, "
            f"rotation error {v['rotation_error_deg']:.3f} deg, target error {v['target_error_mm']:.3f} mm; files in {out}"
        )
