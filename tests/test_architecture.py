"""The import rules of docs/ARCHITECTURE.md, read from the source with ast: each package imports only
packages of its own layer or below, the judge never imports the generator, the store nothing of
learning, no module reaches itself through its imports, the simulation workers never load torch."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "evograsp"

#: the layers of docs/ARCHITECTURE.md, lowest first: a package may import its own layer and those below
LAYERS: tuple[tuple[str, ...], ...] = (
    (
        "__init__",
        "errors",
        "bounds",
        "paths",
        "pose",
        "lazy",
        "jsonio",
        "resumable",
        "seeds",
        "overrides",
        "triangles",
        "console",
        "plotting",
    ),
    ("hand", "objects", "physics", "data"),
    ("models", "schedulers", "sampling"),
    ("training", "sim"),
    ("hpo", "store", "synth"),
    ("app", "view", "demo", "benchmarks"),
    ("commands", "cli"),
)
RANK = {package: rank for rank, layer in enumerate(LAYERS) for package in layer}
#: beside the layers: the judge works on any grasp file, so it knows nothing of how grasps are made;
#: the viewer draws scenes and knows nothing of evolution or labelling; the store holds plain records
#: and knows nothing of learning or sampling (hpo turns its batches into training batches)
FORBIDDEN = {
    "sim": {"models", "schedulers", "sampling", "training"},
    "training": {"sim"},
    "view": {"hpo", "store", "app", "sim"},
    "store": {"hpo", "synth", "training", "sampling", "schedulers", "models"},
}


def _package(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "evograsp":
        return None
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path) -> set[str]:
    """Every evograsp package ``path`` imports, at module level or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found |= {p for p in map(_package, names) if p is not None}
    return found


def _module_of(path: Path) -> str:
    parts = ("evograsp", *path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_of(path): path for path in SRC.rglob("*.py")}


def _resolve(name: str) -> str | None:
    """The evograsp module file that importing ``name`` runs (its longest prefix that is a module)."""
    parts = name.split(".")
    while parts and ".".join(parts) not in MODULES:
        parts.pop()
    return ".".join(parts) if parts else None


def module_imports(path: Path) -> set[str]:
    """Every evograsp module ``path`` imports: at module level, inside functions, under ``TYPE_CHECKING``,
    ``from package import submodule`` as that submodule, and the modules a package's lazy export table
    (:func:`evograsp.lazy.lazy_exports`) names."""
    tree = ast.parse(path.read_text(), str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {_resolve(alias.name) for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                found.add(sub if sub in MODULES else _resolve(node.module))
        elif isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_EXPORTS" for t in node.targets):
            values = node.value.values if isinstance(node.value, ast.Dict) else []
            found |= {_resolve(v.value) for v in values if isinstance(v, ast.Constant)}
    found.discard(None)
    if path.is_relative_to(SRC):
        found.discard(_module_of(path))
    return found


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The circles of a module graph: each strongly connected set of more than one module, as one path
    round it (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while not group or group[-1] != v:
                group.append(stack.pop())
            if len(group) > 1:
                cycles.append(_path_round(graph, sorted(group)))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def _path_round(graph: dict[str, set[str]], group: list[str]) -> list[str]:
    """A shortest path from the group's first module back to itself, within the group."""
    start, inside = group[0], set(group)
    paths = {start: [start]}
    queue = [start]
    while queue:
        v = queue.pop(0)
        for w in sorted(graph.get(v, set()) & inside):
            if w == start:
                return [*paths[v], start]
            if w not in paths:
                paths[w] = [*paths[v], w]
                queue.append(w)
    return group  # pragma: no cover - a strongly connected group always has a way back


def _sources() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC)
        out.append((rel.parts[0].removesuffix(".py"), path))
    return out


def test_every_package_has_a_layer():
    assert {package for package, _ in _sources()} <= set(RANK), "a new package: give it a layer here and in the doc"


def test_imports_follow_the_layers():
    wrong = []
    for package, path in _sources():
        where = f"{path.relative_to(SRC)} ({package})"
        for imported in sorted(_imports(path) - {package}):
            if RANK[imported] > RANK[package]:
                wrong.append(f"{where} imports {imported}, a higher layer")
            elif imported in FORBIDDEN.get(package, ()):
                wrong.append(f"{where} imports {imported}, which it must not")
    assert not wrong, "\n".join(wrong)


def test_no_module_imports_itself_round_a_circle():
    graph = {module: module_imports(path) for module, path in MODULES.items()}
    assert sum(map(len, graph.values())) > 200, "the graph reads the imports"  # a reader that found none passes
    circles = [" → ".join(c) for c in import_cycles(graph)]
    assert not circles, "import circles:\n" + "\n".join(circles)


def test_the_cycle_finder_finds_a_circle_through_a_function_level_import(tmp_path):
    # the reader and the finder on a graph known to hold one circle (and one that is not)
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set()}
    assert import_cycles(graph) == [["a", "b", "c", "a"]]
    f = tmp_path / "m.py"
    f.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from evograsp.hpo.evolve import Evolver\n"
        "def g():\n    from evograsp.hand import model\n    from evograsp.hand import load_hand\n"
        "_EXPORTS = {'X': 'evograsp.sim.protocol'}\n"
    )
    assert module_imports(f) == {"evograsp.hpo.evolve", "evograsp.hand.model", "evograsp.hand", "evograsp.sim.protocol"}


def test_the_store_imports_nothing_of_learning_or_sampling():
    # the package rule above says so too; this says it file by file, with the names it may not reach
    learning = re.compile(r"evograsp\.(hpo|synth|training|sampling|schedulers|models)(\.|$)")
    wrong = [
        f"{module} imports {imported}"
        for module, path in MODULES.items()
        if module.startswith("evograsp.store")
        for imported in sorted(module_imports(path))
        if learning.match(imported)
    ]
    assert not wrong, "\n".join(wrong)


def test_simulation_workers_never_load_torch():
    # a worker process imports only these: torch would cost each worker seconds and memory
    code = (
        "import sys\n"
        "import evograsp.sim, evograsp.sim.worker, evograsp.sim.parallel, evograsp.sim.protocol\n"
        "print(sorted(m for m in ('torch', 'trimesh', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"


def test_a_test_that_needs_the_real_data_without_its_marker_is_refused():
    from types import SimpleNamespace

    from conftest import unmarked_shared_tests

    def item(nodeid, fixtures, marked):
        return SimpleNamespace(
            nodeid=nodeid, fixturenames=fixtures, get_closest_marker=lambda name: object() if marked else None
        )

    items = [
        item("a", ["tmp_path", "multidex_root", "shared"], marked=False),
        item("b", ["urdf_path", "shared"], marked=True),
        item("c", ["tmp_path"], marked=False),
    ]
    assert unmarked_shared_tests(items) == ["a"]
