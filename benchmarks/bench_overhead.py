"""Overhead of a whole two-piece assembly over its own physics, in one process, as ratios
against a baseline measured in the same run. Prints one JSON object.

    python benchmarks/bench_overhead.py [--seeds 1 2 3] [--warmup-seed 0] [--out FILE] [--profile FILE]

For each seed it runs `jigsawbot.experiments.run.run_assembly` with an output folder and
splits the wall time into model compilation, vision (the image processing the job calls),
rendering (camera and overview frames), file output, and the rest: physics plus the
controller, itself split into the time inside `mujoco.mj_step` and everything else (the
controller, the cell's per-tick work and the job's own logic).

The raw physics figure: every `--snapshot-steps` physics steps of the run the full state
is saved (`mj_getState`, with controls and applied forces, and the magnets' pulls of the
moment), and `mujoco.mj_step(model, data, n)` is timed from each snapshot for the n steps
to the next, on a copy of the model: the same scene, in the same states, with the same
sleep setting (a restored state starts awake; the replays collide every piece, as plain
mj_step does, without the cell's parking of sleeping pieces, and compute the sensors
every step). Two replays are timed (`InterleavedRaw`):

- back to back after the run, on one MjData: warm caches, as if nothing ran between the
  steps. The targets are read against this one, the conservative figure;
- interleaved with the run, each segment replayed as soon as it is done: the run and
  this baseline meet the same machine speed (on this shared virtual machine it drifts by
  tens of per cent within a minute), but each replay starts on cold caches, which makes
  it slower than the back-to-back figure. Reported beside it, as the other bound.

The interleaved replays' own cost is taken out of the run's wall time. The targets
are read against the back-to-back figure:

- physics + controller <= 1.3 x raw,
- the whole run <= 2 x raw.

Before the timed runs one assembly (`--warmup-seed`, default 0) runs untimed, so that the
first timed seed does not pay the modules `run_assembly` imports on its first call in a
process (0.1-0.15 s, which no stage would claim and which fell to "controller and the
rest"); `--warmup-seed -1` skips it.

`--profile FILE` also writes a cProfile summary (top 30 by total time) of one more run.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import platform
import pstats
import statistics
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from _report import emit

os.environ.setdefault("MUJOCO_GL", "egl")


class Timers:
    """Exclusive wall time per stage: a timed call made inside another (the overview
    frame rendered while the files are written, say) counts for its own stage only, so
    the stages never add up to more than the wall time."""

    def __init__(self):
        self.s: dict[str, float] = {}
        self._inner: list[float] = []  # time of timed calls nested in each open one

    def wrap(self, owner, name: str, key: str):
        original = getattr(owner, name)

        def timed(*args, **kwargs):
            self._inner.append(0.0)
            t0 = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - t0
                nested = self._inner.pop()
                self.s[key] = self.s.get(key, 0.0) + elapsed - nested
                if self._inner:
                    self._inner[-1] += elapsed

        setattr(owner, name, timed)
        return original


@contextmanager
def instrumented(timers: Timers, replays: list, snapshot_steps: int):
    """Time the stages by wrapping the functions the run calls (each called a few hundred
    times at most, so the wrappers cost nothing measurable), and measure the raw figure
    alongside (`InterleavedRaw`)."""
    import mujoco

    import jigsawbot.assembly.job as job_mod
    import jigsawbot.assembly.perception as perception_mod
    import jigsawbot.experiments.run as run_mod
    import jigsawbot.sim.cell as cell_mod
    import jigsawbot.sim.physics as physics_mod
    import jigsawbot.vision.table as table_mod

    saved = []
    for owner, name in ((perception_mod, "find_blobs"), (perception_mod, "extract_shape"), (perception_mod, "find_handle"),
                        (table_mod, "match_on_table"), (perception_mod, "calibrate"), (job_mod, "draw_features")):
        saved.append((owner, name, timers.wrap(owner, name, "vision")))
    saved.append((physics_mod.CellPhysics, "render", timers.wrap(physics_mod.CellPhysics, "render", "render")))
    saved.append((run_mod, "_write_outputs", timers.wrap(run_mod, "_write_outputs", "io")))
    saved.append((cell_mod.Cell, "__init__", timers.wrap(cell_mod.Cell, "__init__", "compile")))
    # MuJoCo's own stepping inside the run (the cell calls mujoco.mj_step by attribute), so
    # that physics and the controller can be told apart; restored before the raw replays.
    saved.append((mujoco, "mj_step", timers.wrap(mujoco, "mj_step", "mj_step")))

    original_init = cell_mod.Cell.__init__
    raw_step = saved[-1][2]  # the unwrapped mj_step

    def init_with_replay(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        replay = InterleavedRaw(self.physics, raw_step)
        replays.append(replay)
        self.physics.add_frame_hook(replay.snap, every_s=snapshot_steps * self.physics.timestep_s)

    cell_mod.Cell.__init__ = init_with_replay
    try:
        yield
    finally:
        cell_mod.Cell.__init__ = original_init
        for owner, name, original in saved:
            setattr(owner, name, original)


class InterleavedRaw:
    """The raw figure, measured while the run goes on: every `snapshot_steps` steps the
    full physics state (`mj_getState`, with controls and applied forces) is saved, and
    the segment since the previous snapshot is replayed there and then with plain
    `mujoco.mj_step(model, data, n)` on a copy of the model, from the saved state, with
    the magnets' pulls of that moment. The copy keeps every piece in collision detection
    (plain mj_step has no parking) and computes the sensors every step. Because the
    replays are interleaved with the run at 50 ms of simulated time, a change in this
    (shared, virtual) machine's speed falls on the run and its baseline alike. What the
    replays cost is taken out of the run's wall time."""

    def __init__(self, physics, mj_step):
        import copy

        import mujoco

        self._mujoco = mujoco
        self._mj_step = mj_step
        self.physics = physics
        self.model = copy.copy(physics.model)
        pb = physics.piece_body
        contype, conaffinity = physics._piece_bits  # each piece's contact bits before any parking
        self.model.body_contype[pb] = contype
        self.model.body_conaffinity[pb] = conaffinity
        self.data = mujoco.MjData(self.model)
        self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.size = mujoco.mj_stateSize(self.model, self.spec)
        self.snapshots: list = []  # (state, gravcomp, steps)
        self.raw_s = 0.0  # the interleaved replays
        self.raw_steps = 0
        self.cost_s = 0.0  # the snapshots' and replays' own wall time, inside the run

    def snap(self) -> None:
        t0 = time.perf_counter()
        self._replay_last()
        import numpy as np

        state = np.empty(self.size)
        self._mujoco.mj_getState(self.physics.model, self.physics.data, state, self.spec)
        self.snapshots.append((state, self.physics.model.body_gravcomp.copy(), self.physics.steps))
        self.cost_s += time.perf_counter() - t0

    def finish(self) -> None:
        """Replay the last segment (after the run)."""
        self._replay_last()

    def back_to_back(self) -> tuple[float, int]:
        """The conservative raw figure: every segment replayed again after the run, one
        after another on one MjData (warm caches, as if no controller ran between the
        steps). Returns (seconds, steps)."""
        total, steps = 0.0, 0
        ends = [at for _, _, at in self.snapshots[1:]] + [self.physics.steps]
        for snapshot, end in zip(self.snapshots, ends):
            n = end - snapshot[2]
            total += self._replay(snapshot, n)
            steps += max(n, 0)
        return total, steps

    def _replay_last(self) -> None:
        if self.snapshots:
            n = self.physics.steps - self.snapshots[-1][2]
            self.raw_s += self._replay(self.snapshots[-1], n)
            self.raw_steps += max(n, 0)

    def _replay(self, snapshot, n: int) -> float:
        """Seconds of `mj_step` for `n` steps from `snapshot` (0 for none)."""
        if n <= 0:
            return 0.0
        state, gravcomp, _ = snapshot
        m = self._mujoco
        self.model.body_gravcomp[:] = gravcomp
        m.mj_setState(self.model, self.data, state, self.spec)
        m.mj_forward(self.model, self.data)
        t0 = time.perf_counter()
        self._mj_step(self.model, self.data, n)
        return time.perf_counter() - t0


def one_run(seed: int, snapshot_steps: int) -> dict:
    from jigsawbot.experiments.run import run_assembly

    timers, replays = Timers(), []
    with tempfile.TemporaryDirectory() as tmp, instrumented(timers, replays, snapshot_steps):
        t0 = time.perf_counter()
        result = run_assembly(seed=seed, out_dir=tmp)
        wall_with_replays = time.perf_counter() - t0
    (replay,) = replays
    wall = wall_with_replays - replay.cost_s
    replay.finish()
    raw_s, raw_steps = replay.back_to_back()
    interleaved_s = replay.raw_s
    parts = {k: timers.s.get(k, 0.0) for k in ("compile", "vision", "render", "io")}
    physics_controller = wall - sum(parts.values())
    physics = timers.s.get("mj_step", 0.0)  # outside compile, vision, render and io
    return {
        "seed": seed,
        "success": result["success"],
        "physics_steps": raw_steps,
        "sim_time_s": result["sim_time_s"],
        "wall_s": wall,
        "replay_cost_taken_out_s": replay.cost_s,
        "raw_mj_step_s": raw_s,
        "raw_steps_per_s": raw_steps / raw_s,
        "raw_interleaved_mj_step_s": interleaved_s,
        "ratio_physics_and_controller_to_interleaved_raw": physics_controller / interleaved_s,
        "ratio_whole_run_to_interleaved_raw": wall / interleaved_s,
        "split_s": {"physics_and_controller": physics_controller, **parts},
        "physics_and_controller_split_s": {"mj_step_in_run": physics, "controller_and_rest": physics_controller - physics},
        "ratio_physics_and_controller_to_raw": physics_controller / raw_s,
        "ratio_mj_step_in_run_to_raw": physics / raw_s,
        "ratio_whole_run_to_raw": wall / raw_s,
        "share_of_wall": {k: v / wall for k, v in {"mj_step_in_run": physics, "controller_and_rest": physics_controller - physics,
                                                   **parts}.items()},
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--snapshot-steps", type=int, default=50)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--profile", type=Path, help="write a cProfile summary of one more run (seed of --seeds[0])")
    ap.add_argument("--warmup-seed", type=int, default=0, help="one untimed assembly first (-1: none)")
    args = ap.parse_args()
    warmup_s = None
    if args.warmup_seed >= 0:
        from jigsawbot.experiments.run import run_assembly

        t0 = time.perf_counter()
        run_assembly(seed=args.warmup_seed)
        warmup_s = time.perf_counter() - t0
    runs = []
    for seed in args.seeds:
        r = one_run(seed, args.snapshot_steps)
        runs.append(r)
        print(f"seed {seed}: wall {r['wall_s']:.2f} s, raw physics {r['raw_mj_step_s']:.2f} s, "
              f"physics+controller {r['ratio_physics_and_controller_to_raw']:.2f}x raw, whole {r['ratio_whole_run_to_raw']:.2f}x",
              file=sys.stderr)
    med = lambda k: statistics.median(r[k] for r in runs)  # noqa: E731
    report = {
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "seeds": args.seeds,
        "warmup": {"seed": args.warmup_seed if warmup_s is not None else None, "wall_s": warmup_s},
        "median": {
            "wall_s": med("wall_s"),
            "raw_mj_step_s": med("raw_mj_step_s"),
            "ratio_physics_and_controller_to_raw": med("ratio_physics_and_controller_to_raw"),
            "ratio_mj_step_in_run_to_raw": med("ratio_mj_step_in_run_to_raw"),
            "ratio_whole_run_to_raw": med("ratio_whole_run_to_raw"),
            "ratio_physics_and_controller_to_interleaved_raw": med("ratio_physics_and_controller_to_interleaved_raw"),
            "ratio_whole_run_to_interleaved_raw": med("ratio_whole_run_to_interleaved_raw"),
            "share_of_wall": {k: statistics.median(r["share_of_wall"][k] for r in runs) for k in runs[0]["share_of_wall"]},
        },
        "targets": {"physics_and_controller_to_raw": 1.3, "whole_run_to_raw": 2.0},
        "runs": runs,
    }
    if args.profile:
        from jigsawbot.experiments.run import run_assembly

        prof = cProfile.Profile()
        with tempfile.TemporaryDirectory() as tmp:
            prof.runcall(run_assembly, seed=args.seeds[0], out_dir=tmp)
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(30)
        args.profile.write_text(buf.getvalue())
        report["profile"] = str(args.profile)
    return emit(report, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
