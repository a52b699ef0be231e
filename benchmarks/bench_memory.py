"""Peak memory of one assembly and of a two-worker sweep, each run as its own command.
Prints JSON.

    python benchmarks/bench_memory.py [--seed 1] [--trials 4] [--out FILE]

The resident set of the command's whole process tree (the sweep's parent and its
workers together) is summed from /proc every 50 ms; the peak of that sum is reported,
with each process's own peak (`ru_maxrss` of the largest one) beside it.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _report import emit


def _tree(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            with open(f"/proc/{p}/task/{p}/children") as fh:
                todo += [int(c) for c in fh.read().split()]
        except OSError:
            pass
    return out


def _rss_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def peak_of(cmd: list[str]) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    peak_sum, peak_procs = 0, 0
    while proc.poll() is None:
        pids = _tree(proc.pid)
        peak_sum = max(peak_sum, sum(_rss_kb(p) for p in pids))
        peak_procs = max(peak_procs, len(pids))
        time.sleep(0.05)
    err = proc.stderr.read()
    if proc.returncode != 0:
        raise SystemExit(f"error: {' '.join(cmd)} exited {proc.returncode}: {err.strip().splitlines()[-1] if err.strip() else ''}")
    largest = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {
        "command": " ".join(cmd),
        "wall_s": round(time.perf_counter() - t0, 2),
        "peak_rss_tree_mb": round(peak_sum / 1024, 1),
        "largest_process_peak_rss_mb": round(max(largest, before) / 1024, 1),
        "processes_seen": peak_procs,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    exe = str(Path(sys.executable).with_name("jigsawbot"))
    with tempfile.TemporaryDirectory() as tmp:
        one = peak_of([exe, "assemble", "--seed", str(args.seed), "--out", f"{tmp}/assembly"])
        sweep = peak_of([exe, "sweep", "--rot-errors", "0", "--trials", str(args.trials), "--out", f"{tmp}/sweep", "--workers", "2"])
    report = {"one_assembly": one, "two_worker_sweep": sweep, "cpus": os.cpu_count()}
    return emit(report, args.out)


if __name__ == "__main__":
    raise SystemExit(main())
