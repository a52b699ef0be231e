"""The scripted expert through `jigsawbot/SeamInsertion-v0` against `jigsawbot assemble`,
on the same cell seeds and injected errors, in one run. Writes one JSON report.

    python benchmarks/eval_expert.py [--seeds 0..19] [--rot-errors 0 3] [--out FILE]

Per (seed, rotation error), the same injection as `assemble` and the sweeps
(`jigsawbot.experiments.run.job_config`: no translation error here):

- **assemble**: `run_assembly`, the whole job. Its seam phase is everything after raw
  positioning's contact (`end_of_raw_positioning`): a run that gets there and succeeds
  is a seam-phase success, one that fails before it did not reach the seam.
- **expert**: one episode of the env (`reset(options={"cell_seed": seed, ...})`) with
  `ScriptedExpert`. The episode starts where raw positioning ended (the env's set-up is
  the job's own code up to there); a success is the env's (`info["success"]`, truth
  within `assemble`'s tolerances). Once the expert has ended (nested, or given up) the
  arm holds still: the episode is stopped after `--hold` more ticks, not at the env's
  time limit, and counts as a failure unless the env said success.

The two successes differ in one way: the env ends an episode, unsuccessful, when the
stationary piece slips on the table (the env ends the episode there), while `assemble`'s success
looks only at how far that piece moved (1 mm). The summary also gives assemble's
successes without a slip.

Finished rows go to `FILE.rows.jsonl` as they come, so an interrupted run goes on
where it stopped; the report is written (atomically) at the end.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from _report import emit


def _assemble(seed: int, rot: float) -> dict:
    from jigsawbot.experiments.run import run_assembly

    t = time.perf_counter()
    r = run_assembly(seed=seed, rot_error_deg=rot, progress_level=10)
    events = {e["name"]: e["time_s"] for e in r.get("events") or []}
    reached = "end_of_raw_positioning" in events
    return {
        "success": bool(r["success"]), "reached_seam": reached, "failure_reason": r.get("failure_reason"),
        "seam_sim_s": (r["sim_time_s"] - events["end_of_raw_positioning"]) if reached else None,
        "retries": sum(1 for e in r.get("events") or [] if e["name"].startswith("retry_")),
        "slipped": bool(r["slipped"]), "position_error_mm": r["position_error_mm"], "rotation_error_deg": r["rotation_error_deg"],
        "wall_s": time.perf_counter() - t,
    }


def _expert(env, seed: int, rot: float, hold: int) -> dict:
    from jigsawbot.envs.expert import ScriptedExpert

    t = time.perf_counter()
    obs, _ = env.reset(seed=0, options={"cell_seed": seed, "rot_error_deg": rot, "trans_error_mm": 0.0})
    reached = env.unwrapped.episode_failure is None
    expert = ScriptedExpert.for_env(env)
    expert.reset(obs)
    ticks, held, info, ended = 0, 0, {}, "env"
    while True:
        obs, _, term, trunc, info = env.step(expert.act(obs))
        ticks += 1
        if term or trunc:
            ended = "terminated" if term else "truncated"
            break
        if expert.finished:
            held += 1
            if held >= hold:
                ended = "expert_ended"
                break
    phases = [str(p.name) for p in expert.ctx.log.phases]
    return {
        "success": bool(info.get("success", False)), "reached_seam": reached, "ticks": ticks, "ended": ended,
        "expert_failure": expert.failure, "last_phase": phases[-1] if phases else None,
        "retries": sum(1 for e in expert.ctx.log.events if e["name"].startswith("retry_")),
        "catch_up_ticks": expert.catch_up_ticks, "wall_s": time.perf_counter() - t,
    }


def _summary(rows: list[dict], rot: float) -> dict:
    at = [r for r in rows if r["rot_error_deg"] == rot]
    out = {"runs": len(at)}
    for who in ("assemble", "expert"):
        ok = sum(r[who]["success"] for r in at)
        seam = sum(r[who]["reached_seam"] for r in at)
        out[who] = {"successes": ok, "reached_seam": seam, "success_rate": ok / len(at) if at else math.nan,
                    "seam_phase_success_rate": ok / seam if seam else math.nan}
    # The env also ends an episode, unsuccessful, when the stationary piece slips on the
    # table; assemble's success does not look at slips (only at how far the piece moved).
    out["assemble"]["successes_without_a_slip"] = sum(r["assemble"]["success"] and not r["assemble"]["slipped"] for r in at)
    out["difference_in_runs"] = out["expert"]["successes"] - out["assemble"]["successes"]
    out["disagreeing_seeds"] = [r["seed"] for r in at if r["assemble"]["success"] != r["expert"]["success"]]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(20)))
    ap.add_argument("--rot-errors", type=float, nargs="+", default=[0.0, 3.0])
    ap.add_argument("--max-ticks", type=int, default=40_000, help="the env's time limit (200 s: above any seam with its retries)")
    ap.add_argument("--hold", type=int, default=200, help="ticks held still after the expert ended, before stopping the episode")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()

    import gymnasium

    import jigsawbot.envs  # noqa: F401
    rows_path = args.out.with_suffix(".rows.jsonl") if args.out else None
    done = {}
    if rows_path and rows_path.exists():
        for line in rows_path.read_text().splitlines():
            row = json.loads(line)
            done[(row["seed"], row["rot_error_deg"])] = row
    env = gymnasium.make("jigsawbot/SeamInsertion-v0", cell_seeds=args.seeds, max_ticks=args.max_ticks)
    wall0 = time.perf_counter()
    rows = []
    try:
        for rot in args.rot_errors:
            for seed in args.seeds:
                key = (seed, rot)
                if key in done:
                    rows.append(done[key])
                    continue
                row = {"seed": seed, "rot_error_deg": rot, "assemble": _assemble(seed, rot), "expert": _expert(env, seed, rot, args.hold)}
                rows.append(row)
                print(f"seed {seed} rot {rot}: assemble {row['assemble']['success']} expert {row['expert']['success']} "
                      f"({row['expert']['ended']}, {row['expert']['ticks']} ticks)", file=sys.stderr, flush=True)
                if rows_path:
                    with rows_path.open("a") as f:
                        f.write(json.dumps(row) + "\n")
                        f.flush()
                        os.fsync(f.fileno())
    finally:
        env.close()
    report = {
        "command": "python " + " ".join(sys.argv),  # as invoked, relative to where it ran
        "what": "seam-phase success of `assemble` and of the scripted expert through jigsawbot/SeamInsertion-v0, same seeds and injected errors",
        "seeds": args.seeds, "rot_errors_deg": args.rot_errors, "trans_error_mm": 0.0,
        "max_ticks": args.max_ticks, "hold_ticks": args.hold,
        "summary": {f"rot_{rot:g}deg": _summary(rows, rot) for rot in args.rot_errors},
        "rows": rows,
        "wall_s_this_invocation": time.perf_counter() - wall0,
    }
    return emit(report, args.out)


if __name__ == "__main__":
    sys.exit(main())
