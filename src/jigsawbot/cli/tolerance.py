"""`jigsawbot tolerance`: the largest vision rotation error the assembly tolerates."""

from __future__ import annotations

import json

import typer

from jigsawbot.cli.app import app
from jigsawbot.cli._checks import finite, interrupt_note


@app.command()
def tolerance(
    pseudo_radius_in: float = typer.Option(0.25, callback=finite(0.0, strict=True), help="Pseudo radius of the concavity for the paper's geometry, inches (> 0)."),
    seeds: int = typer.Option(10, min=1, help="Generated puzzles (seeds 0..N-1) to evaluate the simulated cell's geometry on."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Eq. (26)-(27) against the pseudo radius (Section 5): the paper's 4 degree figure,
    and the same condition for the cell's own tool, tilt and generated pieces."""
    from jigsawbot.experiments.tolerance import tolerance_table

    with interrupt_note("nothing was printed"):
        t = tolerance_table(pseudo_radius_in, range(seeds))
    if as_json:
        typer.echo(json.dumps(t))
        return
    p, c = t["paper"], t["cell"]
    typer.echo(
        f"paper geometry, pseudo radius {p['pseudo_radius_in']} in: max rotation error {p['max_rotation_error_deg']:.2f} deg "
        f"(the paper observed success at {p['observed_success_deg']} deg, failure at {p['observed_failure_deg']} deg)"
    )
    typer.echo(
        f"simulated cell (tilt {c['tilt_deg']:.0f} deg, b {c['b_mm']:.0f} mm, f {c['f_mm']:.0f} mm), {len(c['pieces'])} puzzles: "
        f"median {c['median_deg']:.2f} deg, range {c['min_deg']:.2f}-{c['max_deg']:.2f} deg"
    )
