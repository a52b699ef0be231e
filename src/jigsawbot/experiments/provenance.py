"""What made a result: the versions of the libraries a figure depends on, and the commit.

Every `result.json` (and `scan.json`, `puzzle.json`), every sweep's `summary.json` and
`sweep.json` invocation, and every benchmark JSON carries `versions()` under the key
`versions`, so that a figure can be traced to the installation that produced it. The
figures themselves are only comparable on the same pinned versions (`requirements.lock`):
MuJoCo's minor releases change trajectories in their last digits.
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


@functools.cache
def versions() -> dict:
    """Python, the libraries above and the git commit of the code (None outside a checkout;
    `commit_dirty` is True when tracked files differ from that commit). Computed once per
    process."""
    out: dict = {"python": platform.python_version()}
    out.update({key: _version(dist) for key, dist in _DISTRIBUTIONS.items()})
    commit = _git("rev-parse", "HEAD")
    out["commit"] = commit
    out["commit_dirty"] = None if commit is None else bool(_git("status", "--porcelain", "--untracked-files=no"))
    return out
