"""Shared by the benchmark scripts: print the report as JSON and, with an output path,
write it there too (atomically: a temporary name in the same folder, then a rename).
Every report carries the versions of Python, MuJoCo, numpy, OpenCV and the commit that
made it (`versions`)."""

from __future__ import annotations

import json
import os
from pathlib import Path


def emit(report: dict, out: Path | None) -> int:
    from jigsawbot.experiments.provenance import versions

    text = json.dumps({**report, "versions": versions()}, indent=1)
    print(text)
    if out:
        tmp = out.with_name(f".{out.name}.tmp")
        tmp.write_text(text + "\n")
        os.replace(tmp, out)
    return 0
