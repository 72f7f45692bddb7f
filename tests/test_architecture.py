"""The import rules of docs/ARCHITECTURE.md, read from the source with ast: each package imports only
packages of its own layer or below, the judge never imports the generator, the simulation workers
never load torch."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "evograsp"

#: the layers of docs/ARCHITECTURE.md, lowest first: a package may import its own layer and those below
LAYERS: tuple[tuple[str, ...], ...] = (
    ("__init__", "errors", "bounds", "paths", "pose", "lazy", "jsonio", "triangles", "console", "plotting"),
    ("hand", "objects", "physics", "data"),
    ("models", "schedulers", "sampling"),
    ("training", "sim"),
    ("hpo", "store", "synth"),
    ("app", "view", "demo", "benchmarks"),
    ("commands", "cli"),
)
RANK = {package: rank for rank, layer in enumerate(LAYERS) for package in layer}
#: beside the layers: the judge works on any grasp file, so it knows nothing of how grasps are made;
#: the viewer draws scenes and knows nothing of evolution or labelling
FORBIDDEN = {
    "sim": {"models", "schedulers", "sampling", "training"},
    "training": {"sim"},
    "view": {"hpo", "store", "app", "sim"},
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


def test_simulation_workers_never_load_torch():
    # a worker process imports only these: torch would cost each worker seconds and memory
    code = (
        "import sys\n"
        "import evograsp.sim, evograsp.sim.worker, evograsp.sim.parallel, evograsp.sim.protocol\n"
        "print(sorted(m for m in ('torch', 'trimesh', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"
