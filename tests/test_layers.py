"""DESIGN.md's layers, enforced on the source: rule 1 (the controller and the vision never
see the simulator) and the import table."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "jigsawbot"

BASE = {"units", "frames", "errors"}
ALLOWED = {
    "units": set(),
    "frames": set(),
    "errors": set(),
    "paper": {"units", "frames"},
    "geometry": BASE | {"paper"},
    "hardware": BASE,
    "vision": BASE | {"paper", "geometry"},
    "solve": BASE | {"geometry", "vision"},
    "assembly": BASE | {"paper", "geometry", "vision", "solve", "hardware"},
    "sim": BASE | {"paper", "geometry", "vision", "solve", "hardware", "assembly"},
    "experiments": None,  # everything
    "cli": None,
}
NO_SIMULATOR = {"units", "frames", "errors", "paper", "geometry", "hardware", "vision", "solve", "assembly"}


def _layer(path: Path) -> str:
    rel = path.relative_to(SRC)
    return rel.parts[0].removesuffix(".py")


def _imports(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import: resolve against the package
                pkg = list(path.relative_to(SRC).parent.parts)
                base = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
                yield ".".join(["jigsawbot", *base, *(node.module.split(".") if node.module else [])])
            else:
                yield node.module


MODULES = sorted(p for p in SRC.rglob("*.py") if p.name != "__init__.py" or p.parent != SRC)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(SRC)))
def test_module_respects_layers(path):
    layer = _layer(path)
    allowed = ALLOWED.get(layer)
    for name in _imports(path):
        top = name.split(".")[0]
        if layer in NO_SIMULATOR:
            assert top != "mujoco", f"{path.relative_to(SRC)} imports mujoco (DESIGN.md rule 1)"
        if top != "jigsawbot" or allowed is None:
            continue
        parts = name.split(".")
        target = parts[1] if len(parts) > 1 else None
        if target is None or target == layer or target == "__version__":
            continue
        assert target in allowed, f"{path.relative_to(SRC)} ({layer}) imports jigsawbot.{target}, not allowed by DESIGN.md"


def test_controller_and_vision_do_not_load_the_simulator():
    code = (
        "import sys, jigsawbot.assembly, jigsawbot.vision, jigsawbot.solve\n"
        "import pkgutil, importlib\n"
        "for pkg in (jigsawbot.assembly, jigsawbot.vision, jigsawbot.solve):\n"
        "    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
        "        importlib.import_module(m.name)\n"
        "bad = [m for m in sys.modules if m == 'mujoco' or m.startswith('jigsawbot.sim')]\n"
        "print(bad); sys.exit(1 if bad else 0)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
