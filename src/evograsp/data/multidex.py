"""MultiDex in the DexGrasp-Anything layout (``MultiDex_UR``).

``shadowhand/*.pt`` is a dict ``{'info', 'metadata'}``, metadata a list of tuples
``(qpos (33,), R (3, 3), object_name, robot_name)``: qpos = URDF-root translation + rot6d + 24 URDF
joints, expressed in a frame where the object's points are ``R p``. In the object's own frame the
hand's rotation is ``Rᵀ · rot(qpos)`` and its translation ``Rᵀ t``.
Meshes: ``object/<dataset>/<name>/<name>.stl`` for ``<dataset>+<name>``, in metres.
"""

from __future__ import annotations

from pathlib import Path

import torch

from evograsp.data.collect import GraspCollector
from evograsp.data.conventions import urdf_to_canonical
from evograsp.data.format import GraspSet, ObjectRef
from evograsp.data.safe_torch import load_pt
from evograsp.data.splits import MULTIDEX_TEST, in_split
from evograsp.errors import InputError
from evograsp.pose import rot6d_to_matrix


def find_annotation(root: Path) -> Path:
    files = sorted((root / "shadowhand").glob("*.pt")) if (root / "shadowhand").is_dir() else []
    if not files:
        raise InputError(f"{root}: no MultiDex annotation file (expected shadowhand/*.pt in the MultiDex_UR layout)")
    return files[0]


def mesh_path(root: Path, object_name: str) -> Path:
    dataset, _, name = object_name.partition("+")
    return root / "object" / dataset / name / f"{name}.stl"


def load_multidex(root: str | Path, split: str = "all", limit: int | None = None) -> GraspSet:
    """Convert MultiDex grasps of ``split`` into the canonical format (joints clamped to the canonical
    limits; the amount clamped is kept as ``extras['limit_violation']``, radians)."""
    root = Path(root)
    ann = find_annotation(root)
    data = load_pt(ann)
    meta = data.get("metadata") if isinstance(data, dict) else None
    if not isinstance(meta, list):
        raise InputError(f"{ann}: expected a dict with a 'metadata' list")
    rows: dict[str, list] = {}
    for i, item in enumerate(meta):
        if not (isinstance(item, (tuple, list)) and len(item) >= 3):
            raise InputError(f"{ann}: metadata[{i}] is not a (qpos, R, object_name, robot) tuple")
        qpos, rot, name = item[0], item[1], item[2]
        if not isinstance(name, str) or not in_split(name, split, MULTIDEX_TEST):
            continue
        qpos, rot = torch.as_tensor(qpos, dtype=torch.float64), torch.as_tensor(rot, dtype=torch.float64)
        if qpos.shape != (33,) or rot.shape != (3, 3):
            raise InputError(
                f"{ann}: metadata[{i}] has qpos {tuple(qpos.shape)} / R {tuple(rot.shape)}, expected (33,) / (3, 3)"
            )
        rows.setdefault(name, []).append((qpos, rot))
    skipped = sorted(n for n in rows if not mesh_path(root, n).is_file())
    names = sorted(n for n in rows if n not in skipped)
    grasps = GraspCollector()
    for name in names:
        items = rows[name][:limit] if limit else rows[name]
        qpos = torch.stack([q for q, _ in items])
        obj_rot = torch.stack([r for _, r in items])
        hand_rot = obj_rot.transpose(1, 2) @ rot6d_to_matrix(qpos[:, 3:9])
        trans = (obj_rot.transpose(1, 2) @ qpos[:, :3, None])[..., 0]
        r, t, q = urdf_to_canonical(hand_rot, trans, qpos[:, 9:])
        grasps.add(ObjectRef(name, str(mesh_path(root, name).resolve()), 1.0), t, r, q)
    info = {"source": "multidex", "root": str(root.resolve()), "split": split, "skipped_objects": skipped}
    return grasps.grasp_set(info, f"{root}: no MultiDex grasps with meshes in split '{split}'")
