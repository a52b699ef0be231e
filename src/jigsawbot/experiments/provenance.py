"""What made a result: the versions of the libraries a figure depends on, and the commit.

Every `result.json` (and `scan.json`, `puzzle.json`), every sweep's `summary.json` and
`sweep.json` invocation, and every benchmark JSON carries `versions()` under the key
`versions`, so that a figure can be traced to the installation that produced it. The
figures themselves are only comparable on the same pinned versions (`requirements.lock`):
MuJoCo's minor releases change trajectories in their last digits, and so does the CPU:
MuJoCo and numpy pick SIMD code paths at run time, so the same versions on another
processor (measured: an AMD EPYC without AVX-512 against the machine that made the
committed figures) give the same outcomes with different last digits. `versions()`
records the processor as well (`cpu`).
"""

from __future__ import annotations

import functools
import platform
import subprocess
from importlib import metadata
from pathlib import Path

# Distribution names, as pip knows them, of what a run's numbers depend on.
_DISTRIBUTIONS = {
    "mujoco": "mujoco",
    "numpy": "numpy",
    "opencv": "opencv-python-headless",
    "scipy": "scipy",
    "shapely": "shapely",
    "jigsawbot": "jigsawbot",
}


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _git(*args: str) -> str | None:
    """Run git in the source tree of this package; None when it is not a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        done = subprocess.run(["git", "-C", str(here), *args], capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


# The instruction-set extensions numpy and MuJoCo dispatch on (x86); others are left out.
_SIMD_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl")


def cpu() -> dict:
    """The processor a run's last digits depend on: the architecture, the model name and
    the SIMD extensions it has (from /proc/cpuinfo on Linux; `platform` elsewhere)."""
    model, flags = platform.processor() or None, None
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        text = ""
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key in ("model name", "Model") and model in (None, "", platform.machine()):
            model = value.strip()
        elif key in ("flags", "Features") and flags is None:
            have = set(value.split())
            flags = [f for f in _SIMD_FLAGS if f in have]
    return {"machine": platform.machine(), "model": model, "simd": flags}


@functools.cache
def versions() -> dict:
    """Python, the libraries above, the git commit of the code (None outside a checkout;
    `commit_dirty` is True when tracked files differ from that commit) and the processor
    (`cpu()`). Computed once per process."""
    out: dict = {"python": platform.python_version()}
    out.update({key: _version(dist) for key, dist in _DISTRIBUTIONS.items()})
    commit = _git("rev-parse", "HEAD")
    out["commit"] = commit
    out["commit_dirty"] = None if commit is None else bool(_git("status", "--porcelain", "--untracked-files=no"))
    out["cpu"] = cpu()
    return out
