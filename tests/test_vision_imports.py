"""DESIGN.md rule 1 for the vision: it never imports MuJoCo, the simulator or the controller."""

import ast
import subprocess
import sys
from pathlib import Path

VISION = Path(__file__).resolve().parents[1] / "src" / "jigsawbot" / "vision"
ALLOWED_THIRD_PARTY = {"cv2", "numpy", "scipy", "shapely"}
ALLOWED_JIGSAWBOT = {"paper", "geometry", "frames", "errors", "units", "workers", "vision"}


def test_vision_sources_import_only_what_the_layer_allows():
    for path in VISION.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            for name in names:
                top, *rest = name.split(".")
                if top == "jigsawbot":
                    assert rest and rest[0] in ALLOWED_JIGSAWBOT, f"{path.name} imports {name}"
                elif top not in sys.stdlib_module_names:
                    assert top in ALLOWED_THIRD_PARTY, f"{path.name} imports {name}"


def test_importing_vision_loads_no_simulator():
    code = (
        "import sys, pkgutil, importlib, jigsawbot.vision\n"
        "for m in pkgutil.walk_packages(jigsawbot.vision.__path__, 'jigsawbot.vision.'):\n"
        "    importlib.import_module(m.name)\n"
        "bad = [m for m in sys.modules if m == 'mujoco' or m.startswith(('mujoco.', 'jigsawbot.sim', 'jigsawbot.assembly'))]\n"
        "print(bad); sys.exit(1 if bad else 0)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
