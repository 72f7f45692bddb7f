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
    ("evolution", "store", "synth"),
    ("app", "view", "demo", "benchmarks"),
    ("commands", "cli"),
)
RANK = {package: rank for rank, layer in enumerate(LAYERS) for package in layer}
#: beside the layers: the judge works on any grasp file, so it knows nothing of how grasps are made;
#: the viewer draws scenes and knows nothing of evolution or labelling; the store holds plain records
#: and knows nothing of learning or sampling (evolution turns its batches into training batches)
FORBIDDEN = {
    "sim": {"models", "schedulers", "sampling", "training"},
    "training": {"sim"},
    "view": {"evolution", "store", "app", "sim"},
    "store": {"evolution", "synth", "training", "sampling", "schedulers", "models"},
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
        "if TYPE_CHECKING:\n    from evograsp.evolution.evolve import Evolver\n"
        "def g():\n    from evograsp.hand import model\n    from evograsp.hand import load_hand\n"
        "_EXPORTS = {'X': 'evograsp.sim.protocol'}\n"
    )
    assert module_imports(f) == {
        "evograsp.evolution.evolve",
        "evograsp.hand.model",
        "evograsp.hand",
        "evograsp.sim.protocol",
    }


def test_the_store_imports_nothing_of_learning_or_sampling():
    # the package rule above says so too; this says it file by file, with the names it may not reach
    learning = re.compile(r"evograsp\.(evolution|synth|training|sampling|schedulers|models)(\.|$)")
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


#: the registered hands' names: comparing something with one of them, or with ``DEFAULT_HAND``, tests a hand's name
HAND_NAMES = frozenset({"shadow", "leap", "allegro"})
#: the only place a hand's name may be tested: the hand's own description (its folder)
OWN_DESCRIPTIONS = (SRC / "hand" / "shadow",)
_NAME_TESTS = (ast.Eq, ast.NotEq, ast.Is, ast.IsNot, ast.In, ast.NotIn)


def _names_a_hand(node: ast.AST) -> bool:
    if isinstance(node, ast.Constant):
        return node.value in HAND_NAMES
    if isinstance(node, (ast.Name, ast.Attribute)):
        return getattr(node, "id", getattr(node, "attr", None)) == "DEFAULT_HAND"
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return any(map(_names_a_hand, node.elts))
    if isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", None)) == "get_hand":
        return any(map(_names_a_hand, node.args))  # desc is get_hand("shadow")
    return False


def hand_name_tests(source: str, filename: str = "<string>") -> list[int]:
    """The lines of ``source`` that test a hand's name: an ``==``, ``!=``, ``is``, ``in`` (or their negations)
    with a registered hand's name, ``DEFAULT_HAND`` or ``get_hand`` of a name on either side, or a ``case``
    on a name."""
    lines = set()
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            if any(
                isinstance(op, _NAME_TESTS) and (_names_a_hand(a) or _names_a_hand(b))
                for op, a, b in zip(node.ops, sides, sides[1:])
            ):
                lines.add(node.lineno)
        elif isinstance(node, ast.MatchValue) and _names_a_hand(node.value):
            lines.add(node.lineno)
    return sorted(lines)


def test_the_name_test_finder_finds_what_it_should():
    code = (
        'if hand.name == "shadow": pass\n'  # 1
        "if desc.name != DEFAULT_HAND: pass\n"  # 2
        "x = registry.DEFAULT_HAND is h\n"  # 3
        'y = n in ("leap", "allegro")\n'  # 4
        "match h:\n"
        '    case "allegro": pass\n'  # 6
        'z = get_hand("shadow") if k == "thj0" else DEFAULT_HAND\n'  # a use, not a test: not found
        'w = {"shadow": 1}[name]\n'
        'if desc is not registry.get_hand("leap"): pass\n'  # 9
    )
    assert hand_name_tests(code) == [1, 2, 3, 4, 6, 9]


def test_no_code_tests_a_hand_name_outside_its_own_description():
    # generic code asks the description (fingertips, flexion joints, palm normal, point rules), never the name
    found = []
    for path in sorted(SRC.rglob("*.py")):
        if any(path.is_relative_to(own) for own in OWN_DESCRIPTIONS):
            continue
        text = path.read_text()
        rows = text.splitlines()
        found += [f"{path.relative_to(SRC)}:{n}: {rows[n - 1].strip()}" for n in hand_name_tests(text, str(path))]
    assert not found, "a hand's name tested outside its description:\n" + "\n".join(found)
