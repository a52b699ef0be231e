"""`jigsawbot cell`: build the two-piece simulated cell, run its physical checks and write
its pictures. Progress lines are logged (stderr; -q hides them); with --json the result is one JSON object alone
on stdout. Exits 1 when a measured value is more than 10 % from its configured value."""

from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path

import typer

from jigsawbot.cli.app import app
from jigsawbot.cli._checks import interrupt_note


log = logging.getLogger(__name__)


@app.command()
def cell(
    seed: int = typer.Option(0, min=0, help="Random seed: puzzle, piece poses, sensor offsets, noise (>= 0)."),
    out: Path = typer.Option(Path("out/cell"), help="Folder for camera.png and overview.png (checked before the cell is built)."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as one JSON object on stdout."),
) -> None:
    """Build the two-piece work cell and check it: slip force, sensor noise, servo
    stiffness, physics speed; write the arm camera's view of piece 1 and an overview."""
    from jigsawbot.experiments.outputs import RunWriter

    writer = RunWriter(out)  # the folder is checked (made, probed) before any work
    with interrupt_note(f"the cell checks did not finish; files in {out} may be from an earlier run"):
        report, results, ok = _run_cell(seed, writer)
    camera_png, overview_png, sps, render_ms = (report[k] for k in ("camera_png", "overview_png", "steps_per_s", "render_ms_per_frame"))
    if json_out:
        typer.echo(json.dumps(report, default=float))
    else:
        for r in results:
            mark = "ok" if r.ok else "FAIL"
            typer.echo(f"{r.name:13s} measured {r.measured:10.4g} {r.unit:4s} configured {r.configured:10.4g}  {mark}")
        typer.echo(f"steps_per_s   {sps:10.0f}   render {render_ms:.1f} ms/frame")
        typer.echo(f"pictures      {camera_png}  {overview_png}")
    if not ok:
        sys.exit(1)


def _run_cell(seed: int, writer):
    from jigsawbot.sim import Truth, build_cell, checks

    t_start = time.perf_counter()
    log.info(f"building the cell (seed {seed})")
    cell_ = build_cell(seed=seed)
    try:
        log.info("pictures: arm camera over piece 1, overview")
        # Each write is checked (an OutputError names the file); only written files are listed.
        camera_png = writer.png("camera.png", checks.camera_over(cell_, "piece1"))
        overview_png = writer.png("overview.png", cell_.render_overview()[:, :, ::-1])
        t = time.perf_counter()
        frames = 10
        for _ in range(frames):
            cell_.camera.capture()
        render_ms = (time.perf_counter() - t) / frames * 1e3
        log.info("sensor noise at rest")
        noise = checks.sensor_noise(cell_)
        log.info("stiffness from a blocked move against the table")
        stiff = checks.stiffness(cell_)
        log.info("slip force: pushing piece 1 sideways at the contact speed")
        slip = checks.slip_force(cell_, "piece1")
        log.info("physics speed")
        sps = checks.steps_per_s(cell_)
        results = [slip, noise, stiff]
        ok = all(r.ok for r in results)
        report = {
            "seed": seed,
            "slip_force_n": slip.measured,
            "slip_force_configured_n": slip.configured,
            "sensor_noise_n": noise.measured,
            "sensor_noise_configured_n": noise.configured,
            "stiffness_n_per_m": stiff.measured,
            "stiffness_configured_n_per_m": stiff.configured,
            "steps_per_s": sps,
            "render_ms_per_frame": render_ms,
            "camera_png": str(camera_png),
            "overview_png": str(overview_png),
            "run_id": writer.run_id,
            "ok": ok,
            "tolerance": checks.TOLERANCE,
            "checks": {r.name: r.as_dict() for r in results},
            "pieces": {
                name: {"x_m": p.x, "y_m": p.y, "yaw_rad": p.theta}
                for name, p in ((n, Truth(cell_).piece2world(n)) for n in ("piece1", "piece2"))
            },
            "sim_time_s": cell_.time_s,
            "wall_time_s": time.perf_counter() - t_start,
        }
    finally:
        cell_.close()
    return report, results, ok
