"""DESIGN.md's layers, enforced on the source: rule 1 (the controller and the vision never
see the simulator) and the import table."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "jigsawbot"

BASE = {"units", "frames", "errors", "workers"}
ALLOWED = {
    "units": set(),
    "frames": set(),
    "errors": set(),
    "workers": set(),
    "paper": {"units", "frames"},
    "geometry": BASE | {"paper"},
    "hardware": BASE,
    "vision": BASE | {"paper", "geometry"},
    "solve": BASE | {"geometry", "vision"},
    "assembly": BASE | {"paper", "geometry", "vision", "solve", "hardware"},
    "sim": BASE | {"paper", "geometry", "vision", "solve", "hardware", "assembly"},
    "experiments": None,  # everything
    "envs": None,  # everything (sim and experiments included)
    "cli": None,
}
NO_SIMULATOR = {"units", "frames", "errors", "workers", "paper", "geometry", "hardware", "vision", "solve", "assembly"}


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


# --- import cycles ----------------------------------------------------------------------


def _module_of(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_module(name: str) -> bool:
    rel = Path(*name.split("."))
    return (SRC.parent / rel).with_suffix(".py").exists() or (SRC.parent / rel / "__init__.py").exists()


def _import_graph() -> dict[str, set[str]]:
    """Module -> the jigsawbot modules it imports, counting every import statement in
    the file: top level, inside functions (lazy) and under `if TYPE_CHECKING:`."""
    graph: dict[str, set[str]] = {}
    for path in SRC.rglob("*.py"):
        me = _module_of(path)
        deps = graph.setdefault(me, set())
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    pkg = me.split(".") if path.name == "__init__.py" else me.split(".")[:-1]
                    base = pkg[: len(pkg) - (node.level - 1)]
                    mod = ".".join([*base, *(node.module.split(".") if node.module else [])])
                else:
                    mod = node.module
                targets = [f"{mod}.{a.name}" if _is_module(f"{mod}.{a.name}") else mod for a in node.names]
            for t in targets:
                if t.split(".")[0] == "jigsawbot" and t != me and _is_module(t):
                    deps.add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycles():
    cycles = _cycles(_import_graph())
    assert not cycles, f"import cycles (lazy and TYPE_CHECKING imports count): {cycles}"


# --- reachability: nothing handed to the controller leads to the cell or its truth -------


def _is_mujoco(obj) -> bool:
    """A MuJoCo object (MjData, MjModel, ...) or the capsule its bindings wrap a buffer in."""
    t = type(obj)
    return t.__module__.split(".")[0] == "mujoco" or t.__name__ == "PyCapsule"


def _forbidden():
    """What the controller's objects must not reach: the cell, its physics, MuJoCo's own
    objects and the scorer's truth (MuJoCo arrays are caught by `_reachable` itself)."""
    import mujoco

    from jigsawbot.sim.cell import Cell
    from jigsawbot.sim.physics import CellPhysics
    from jigsawbot.sim.truth import Truth

    return (Cell, CellPhysics, Truth, mujoco.MjData, mujoco.MjModel)


def _reachable(roots, forbidden: tuple[type, ...]) -> list[str]:
    """Paths from `roots` to any instance of `forbidden`, to any MuJoCo object, or to an
    array whose `.base` chain ends in a MuJoCo buffer, following instance attributes,
    slots (of every class in the MRO), container items, object arrays' items, array
    bases, bound methods, closures, defaults, `functools.partial` and weak references."""
    import functools
    import types
    import weakref

    import numpy as np

    found, seen, keep = [], set(), []
    todo = [(r, type(r).__name__) for r in roots]
    while todo:
        obj, path = todo.pop()
        if id(obj) in seen or isinstance(obj, (str, bytes, int, float, complex, bool, type(None), types.ModuleType, type)):
            continue
        seen.add(id(obj))
        keep.append(obj)  # so no id is reused while walking
        if isinstance(obj, forbidden) or _is_mujoco(obj):
            found.append(path)
            continue
        children = []
        if isinstance(obj, np.ndarray):
            base, where = obj.base, path
            while isinstance(base, np.ndarray):
                base, where = base.base, where + ".base"
            if base is not None and _is_mujoco(base):
                found.append(f"{path} (a view into MuJoCo's buffers)")
                continue
            if base is not None:
                children.append((base, where + ".base"))
            if obj.dtype == object:
                children += [(v, f"{path}[{i}]") for i, v in enumerate(obj.ravel().tolist())]
        if isinstance(obj, dict):
            children += [(v, f"{path}[{k!r}]") for k, v in obj.items()] + [(k, f"{path}.key") for k in obj]
        elif isinstance(obj, (list, tuple, set, frozenset)):
            children += [(v, f"{path}[{i}]") for i, v in enumerate(obj)]
        if isinstance(obj, weakref.ref):
            children.append((obj(), f"{path}()"))
        if isinstance(obj, functools.partial):
            children += [(obj.func, f"{path}.func"), (obj.args, f"{path}.args"), (obj.keywords, f"{path}.keywords")]
        if isinstance(obj, types.MethodType):
            children += [(obj.__self__, f"{path}.__self__"), (obj.__func__, f"{path}.__func__")]
        if isinstance(obj, types.FunctionType):
            children += [(c.cell_contents, f"{path}.<closure>") for c in (obj.__closure__ or ()) if c.cell_contents is not None]
            children += [(d, f"{path}.<default>") for d in (obj.__defaults__ or ())]
            children += [(d, f"{path}.<kwdefault>") for d in (obj.__kwdefaults__ or {}).values()]
        for k, v in getattr(obj, "__dict__", {}).items():
            children.append((v, f"{path}.{k}"))
        for klass in type(obj).__mro__:
            slots = klass.__dict__.get("__slots__", ())
            for slot in (slots,) if isinstance(slots, str) else slots:
                if slot not in ("__dict__", "__weakref__") and hasattr(obj, slot):
                    children.append((getattr(obj, slot), f"{path}.{slot}"))
        todo += children
    return found


def test_the_reachability_walk_finds_a_hidden_cell(cell):
    from jigsawbot.sim.cell import Cell

    class Sneaky:
        def __init__(self, c):
            self.reader = lambda: c.time_s  # a closure over the cell

    assert _reachable([Sneaky(cell)], (Cell,)) == ["Sneaky.reader.<closure>"]


def test_the_reachability_walk_finds_hidden_physics_and_hidden_views(cell):
    import functools
    import weakref

    class Sneaky:
        __slots__ = ("calls", "ref", "store")

    s = Sneaky()
    s.calls = functools.partial(print, cell.physics)
    s.ref = weakref.ref(cell.physics.data)
    s.store = {"axes": [cell.physics.data.qpos[0:6]], "copy": cell.physics.data.qpos[0:6].copy()}
    assert sorted(_reachable([s], _forbidden())) == [
        "Sneaky.calls.args[0]", "Sneaky.ref()", "Sneaky.store['axes'][0] (a view into MuJoCo's buffers)"]
    # a view of a view is still one; a copy, or a view of a copy, is not
    nested = cell.physics.data.xpos[1:][:, :2]
    copied = cell.physics.data.xpos.copy()[1:]
    assert _reachable([[nested, copied]], _forbidden()) == ["list[0] (a view into MuJoCo's buffers)"]


def _hand_over(monkeypatch, method: str) -> list:
    """Make `AssemblyJob.<method>` record the job and what it was handed, then stop the
    experiment there: at that point its whole set-up is done (cell, truth, hooks, video,
    callbacks)."""
    from jigsawbot.assembly.job import AssemblyJob

    handed = []

    class Handed(Exception):
        pass

    def record(self, *args, **kwargs):
        handed.extend([self, *args, *kwargs.values()])
        raise Handed

    monkeypatch.setattr(AssemblyJob, method, record)
    return handed, Handed


def test_what_the_two_piece_experiment_hands_the_job_reaches_no_cell_and_no_truth(monkeypatch):
    from jigsawbot.experiments.run import run_assembly

    handed, stop = _hand_over(monkeypatch, "run")
    with pytest.raises(stop):
        run_assembly(seed=1)
    assert handed and _reachable(handed, _forbidden()) == []


def test_what_the_puzzle_experiment_hands_the_job_reaches_no_cell_and_no_truth(monkeypatch):
    from jigsawbot.experiments.puzzle_run import run_puzzle

    handed, stop = _hand_over(monkeypatch, "run_puzzle")
    with pytest.raises(stop):
        run_puzzle(2, 2, seed=1)
    assert len(handed) == 4 and _reachable(handed, _forbidden()) == []


def test_what_the_controller_holds_reaches_no_cell_and_no_truth(cell):
    from jigsawbot.assembly.job import AssemblyJob
    from jigsawbot.sim.truth import Truth

    truth = Truth(cell)  # a scorer's truth exists meanwhile, and must stay out of reach
    job = AssemblyJob(cell.robot, cell.gripper, cell.camera, cell.sensors, cell.drawing())
    roots = [cell.robot, cell.gripper, cell.camera, cell.sensors, cell.drawing(), job]
    assert _reachable(roots, _forbidden()) == []
    assert truth.piece_names == cell.piece_names
