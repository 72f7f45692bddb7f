"""The DexGrasp-Anything ``.pt`` layout used for DexGraspNet, RealDex and DexGRAB.

``{'info': {'num_per_object': {...}, ...}, 'metadata': [dict, ...]}`` with per grasp
``translations`` (3,), ``rotations`` (3, 3), ``joint_positions`` (24,) in URDF order, ``scale`` and
``object_name``. DexGrasp-Anything composes as Y = a(x + b): the URDF hand's root is at
``rotations @ translations`` with orientation ``rotations`` in the object frame (the object scaled by
``scale``). Splits: ``grasp.json`` (``_train_split`` / ``_test_split``) in the root where present
(DexGraspNet, RealDex); DexGRAB's explicit list otherwise (file name containing "DexGRAB").
Meshes: the first ``<object_name>.{obj,ply,stl}`` found under the root.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from evograsp.data.collect import GraspCollector
from evograsp.data.conventions import urdf_to_canonical
from evograsp.data.format import GraspSet, ObjectRef
from evograsp.data.safe_torch import load_pt
from evograsp.data.splits import DEXGRAB_TEST, in_split
from evograsp.errors import InputError

MESH_SUFFIXES = (".obj", ".ply", ".stl")


def _splits(root: Path, ann: Path) -> tuple[set[str], set[str] | None]:
    split_file = root / "grasp.json"
    if split_file.is_file():
        try:
            data = json.loads(split_file.read_text())
            return set(data["_test_split"]), set(data["_train_split"])
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise InputError(f"{split_file}: expected _train_split and _test_split lists ({e})") from None
    if "dexgrab" in ann.name.lower():
        return set(DEXGRAB_TEST), None
    return set(), None


def _mesh_index(root: Path) -> dict[str, Path]:
    index: dict[str, Path] = {}
    for p in sorted(root.rglob("*")):
        if p.suffix.lower() in MESH_SUFFIXES and p.stem not in index:
            index[p.stem] = p
    return index


def _tensor(mdata: dict, key: str, shape: tuple, where: str) -> torch.Tensor:
    if key not in mdata:
        raise InputError(f"{where}: missing '{key}'")
    t = torch.as_tensor(mdata[key], dtype=torch.float64)
    if tuple(t.shape) != shape:
        raise InputError(f"{where}: '{key}' has shape {tuple(t.shape)}, expected {shape}")
    return t


def load_dga(root: str | Path, split: str = "all", limit: int | None = None, file: str | None = None) -> GraspSet:
    root = Path(root)
    if file:
        ann = root / file
    else:
        pts = sorted(root.glob("*.pt"))
        if len(pts) != 1:
            raise InputError(f"{root}: expected exactly one DexGrasp-Anything .pt file, found {len(pts)}")
        ann = pts[0]
    data = load_pt(ann)
    if not isinstance(data, dict) or not isinstance(data.get("metadata"), list):
        raise InputError(f"{ann}: expected a dict with a 'metadata' list")
    test, train = _splits(root, ann)
    if split != "all" and not test:
        raise InputError(f"{root}: no split information (grasp.json) for split '{split}'")
    groups: dict[tuple[str, float], list] = {}
    for i, m in enumerate(data["metadata"]):
        where = f"{ann}: metadata[{i}]"
        if not isinstance(m, dict):
            raise InputError(f"{where} is not a dict")
        name = m.get("object_name")
        if not isinstance(name, str):
            raise InputError(f"{where}: 'object_name' must be a string")
        if not in_split(name, split, test, train):
            continue
        scale = float(m.get("scale", 1.0))
        if not scale > 0:
            raise InputError(f"{where}: scale must be positive")
        row = (
            _tensor(m, "translations", (3,), where),
            _tensor(m, "rotations", (3, 3), where),
            _tensor(m, "joint_positions", (24,), where),
        )
        groups.setdefault((name, round(scale, 6)), []).append(row)
    meshes = _mesh_index(root)
    grasps, skipped = GraspCollector(), []
    for (name, scale), rows in sorted(groups.items()):
        if name not in meshes:
            skipped.append(name)
            continue
        rows = rows[:limit] if limit else rows
        t = torch.stack([r[0] for r in rows])
        rot = torch.stack([r[1] for r in rows])
        q_urdf = torch.stack([r[2] for r in rows])
        r, tc, q = urdf_to_canonical(rot, (rot @ t[..., None])[..., 0], q_urdf)
        label = name if sum(1 for k in groups if k[0] == name) == 1 else f"{name}@{scale:g}"
        grasps.add(ObjectRef(label, str(meshes[name].resolve()), scale), tc, r, q)
    info = {
        "source": "dga",
        "root": str(root.resolve()),
        "file": ann.name,
        "split": split,
        "skipped_objects": sorted(set(skipped)),
    }
    return grasps.grasp_set(info, f"{root}: no grasps with meshes in split '{split}'")
