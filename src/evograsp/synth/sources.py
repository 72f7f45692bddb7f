"""The objects the data engine makes grasps for: mesh files and procedural families.

Every source is a :class:`SynthObject` with a mesh file on disk, because the canonical grasp format
refers to meshes by path: procedural meshes are written (atomically, as STL) into the run folder.
Evaluation objects are refused here, once, for every caller: the MultiDex test objects and anything
named like a procedural held-out object never become training data.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from evograsp.data.splits import MULTIDEX_TEST
from evograsp.errors import InputError
from evograsp.objects.procedural import procedural_mesh
from evograsp.paths import atomic_write_bytes

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
#: object names the engine must never learn from (benchmark evaluation objects)
_HELDOUT = re.compile(r"^proc-heldout-")


@dataclass(frozen=True)
class SynthObject:
    name: str
    mesh: str  # a mesh file
    scale: float = 1.0
    source: str = "mesh"  # "mesh" or "procedural"


def evaluation_object(name: str) -> bool:
    """Whether ``name`` is an evaluation object (MultiDex test, with or without its dataset prefix;
    a procedural held-out object)."""
    bare = {n.split("+", 1)[1] for n in MULTIDEX_TEST}
    return name in MULTIDEX_TEST or name in bare or bool(_HELDOUT.match(name))


def mesh_objects(folder: str | Path, scale: float = 1.0) -> tuple[list[SynthObject], list[str]]:
    """The meshes under ``folder`` (recursively), named by file stem (``<top folder>+<stem>`` where two
    share a stem, as MultiDex names its objects); evaluation objects are left out and returned by name
    as the second value (conservatively: a mesh whose stem alone names one is left out too)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"--meshes: not a folder: {folder}")
    files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in MESH_SUFFIXES and p.is_file())
    if not files:
        raise InputError(f"--meshes: no mesh files ({', '.join(MESH_SUFFIXES)}) under {folder}")
    stems = [p.stem for p in files]
    out, excluded = [], []
    for p in files:
        name = p.stem if stems.count(p.stem) == 1 else f"{p.relative_to(folder).parts[0]}+{p.stem}"
        if evaluation_object(name) or evaluation_object(p.stem):
            excluded.append(name)
            continue
        out.append(SynthObject(name, str(p.resolve()), scale, "mesh"))
    return out, excluded


def procedural_objects(split: str, count: int, folder: str | Path, start: int = 0) -> list[SynthObject]:
    """``count`` procedural objects of ``split`` from index ``start``, their meshes written to ``folder``
    (the ``heldout`` split is for benchmarks: the engine refuses it)."""
    if count < 0:
        raise InputError(f"--procedural must be non-negative, got {count}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(start, start + count):
        spec, mesh = procedural_mesh(split, i)
        path = folder / f"{spec.name}.stl"
        if not path.exists():
            atomic_write_bytes(path, mesh.export(file_type="stl"))
        out.append(SynthObject(spec.name, str(path), 1.0, "procedural"))
    return out
