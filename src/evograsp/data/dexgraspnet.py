"""DexGraspNet, raw layout: ``dataset/<code>.npy`` + ``meshdata/<code>/coacd/decomposed.obj``.

Each ``.npy`` is a numpy object array of dicts ``{'qpos': {name: float}, 'scale': float}``. It needs
``allow_pickle=True``, so this is the one place where evograsp unpickles: the unpickler is
restricted to the numpy reconstruction helpers and builtin scalars/dicts (anything else is refused),
and every value that comes out is type- and range-checked.

``qpos``: ``WRJTx/y/z`` palm position (object frame, metres, after scaling), ``WRJRx/y/z`` static xyz
Euler angles (scipy ``from_euler('xyz')``), 22 finger joints in OpenAI naming. The object is the mesh
times ``scale``: the same code at two scales is two objects.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from evograsp.data.collect import GraspCollector
from evograsp.data.conventions import palm_to_canonical
from evograsp.data.format import GraspSet, ObjectRef
from evograsp.data.safe_npy import load_object_npy
from evograsp.errors import InputError
from evograsp.hand import MJCF_JOINT_NAMES

FINGER_JOINTS = MJCF_JOINT_NAMES[2:]  # no wrist in DexGraspNet


def read_npy(path: Path) -> np.ndarray:
    """A DexGraspNet object array, unpickled with only numpy's own helpers allowed."""
    return load_object_npy(path, "DexGraspNet grasp file", "a DexGraspNet object array")


def _grasp_values(path: Path, i: int, item) -> tuple[np.ndarray, float]:
    if not isinstance(item, dict) or "qpos" not in item or "scale" not in item:
        raise InputError(f"{path}: entry {i} is not a {{'qpos', 'scale'}} dict")
    qpos = item["qpos"]
    keys = ["WRJTx", "WRJTy", "WRJTz", "WRJRx", "WRJRy", "WRJRz", *FINGER_JOINTS]
    missing = [k for k in keys if k not in qpos]
    if missing:
        raise InputError(f"{path}: entry {i} lacks qpos keys {missing[:4]}")
    vals = np.array([float(qpos[k]) for k in keys], dtype=np.float64)
    scale = float(item["scale"])
    if not np.isfinite(vals).all() or not np.isfinite(scale) or scale <= 0:
        raise InputError(f"{path}: entry {i} has non-finite values or a non-positive scale")
    return vals, scale


def load_dexgraspnet(root: str | Path, split: str = "all", limit: int | None = None) -> GraspSet:
    """Convert raw DexGraspNet grasps. ``split``: DexGraspNet's raw release has no object split,
    so 'all' is the default; a ``splits/{train,test}.txt`` (one code per line) under ``root`` is honoured."""
    root = Path(root)
    files = sorted((root / "dataset").glob("*.npy"))
    if not files:
        raise InputError(f"{root}: no DexGraspNet grasp files (expected dataset/<code>.npy)")
    wanted = None
    if split != "all":
        lst = root / "splits" / f"{split}.txt"
        if not lst.is_file():
            raise InputError(f"{root}: split '{split}' needs {lst} (DexGraspNet's raw layout has no split files)")
        wanted = {line.strip() for line in lst.read_text().splitlines() if line.strip()}
    grasps, skipped = GraspCollector(), []
    for f in files:
        code = f.stem
        if wanted is not None and code not in wanted:
            continue
        mesh = root / "meshdata" / code / "coacd" / "decomposed.obj"
        if not mesh.is_file():
            skipped.append(code)
            continue
        arr = read_npy(f).reshape(-1)
        by_scale: dict[float, list] = {}
        for i, item in enumerate(arr):
            vals, scale = _grasp_values(f, i, item)
            by_scale.setdefault(round(scale, 6), []).append(vals)
        for scale, rows in sorted(by_scale.items()):
            rows = np.stack(rows[:limit] if limit else rows)
            rot = torch.tensor(Rotation.from_euler("xyz", rows[:, 3:6]).as_matrix())
            r, t = palm_to_canonical(rot, torch.tensor(rows[:, :3]))
            q = torch.cat([torch.zeros(len(rows), 2, dtype=torch.float64), torch.tensor(rows[:, 6:])], 1)
            grasps.add(ObjectRef(f"{code}@{scale:g}", str(mesh.resolve()), scale), t, r, q)
    info = {"source": "dexgraspnet", "root": str(root.resolve()), "split": split, "skipped_objects": skipped}
    return grasps.grasp_set(info, f"{root}: no DexGraspNet grasps with meshes in split '{split}'")
