"""The canonical grasp file (see docs/FORMAT.md): one ``.safetensors`` file.

Tensors:
    ``poses``         (N, 33) float32 — canonical poses in each grasp's object frame (another hand's: 9 + its joints)
    ``object_index``  (N,) int64      — index into the ``objects`` list of the metadata
    ``extra.<name>``  (N, ...)        — optional per-grasp arrays (e.g. ``extra.limit_violation``)

Metadata (the safetensors header's ``evograsp`` entry, JSON):
    ``format`` = "evograsp.grasps", ``version`` = 1, ``joint_names``, ``objects`` = list of
    ``{"name", "mesh", "scale"}`` (mesh path absolute, or relative to the grasp file), ``info`` (free-form);
    ``hand`` (a registry name, :mod:`evograsp.hand.registry`) only for a hand other than the ShadowHand, whose
    files stay as they were.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from evograsp.errors import InputError
from evograsp.hand.registry import DEFAULT_HAND, get_hand
from evograsp.jsonio import dumps
from evograsp.paths import atomic_write_bytes

FORMAT_NAME = "evograsp.grasps"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class ObjectRef:
    """Where an object's mesh is and the scale to apply to its vertices (metres after scaling)."""

    name: str
    mesh: str
    scale: float = 1.0

    def to_json(self) -> dict:
        return {"name": self.name, "mesh": self.mesh, "scale": self.scale}


@dataclass
class GraspSet:
    """Grasps of one or more objects in the canonical format, of the hand named ``hand`` (the ShadowHand)."""

    poses: torch.Tensor
    object_index: torch.Tensor
    objects: list[ObjectRef]
    extras: dict[str, torch.Tensor] = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    hand: str = DEFAULT_HAND

    def __post_init__(self):
        self.poses = torch.as_tensor(self.poses, dtype=torch.float32)
        self.object_index = torch.as_tensor(self.object_index, dtype=torch.int64)
        dim = get_hand(self.hand).pose_dim
        if self.poses.ndim != 2 or self.poses.shape[1] != dim:
            raise InputError(f"grasp poses must have shape (N, {dim}), got {tuple(self.poses.shape)}")
        if self.object_index.shape != (self.poses.shape[0],):
            raise InputError(
                f"object_index must have shape ({self.poses.shape[0]},), got {tuple(self.object_index.shape)}"
            )
        n_obj = len(self.objects)
        if len(self.poses) and (self.object_index.min() < 0 or self.object_index.max() >= n_obj):
            raise InputError(f"object_index refers to objects outside the {n_obj} listed")
        for k, v in self.extras.items():
            if v.shape[:1] != (len(self.poses),):
                raise InputError(f"extra '{k}' has {v.shape[0] if v.ndim else 0} rows for {len(self.poses)} grasps")

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    def indices_of(self, obj: int) -> torch.Tensor:
        return torch.nonzero(self.object_index == obj).flatten()

    def subset(self, idx: torch.Tensor) -> GraspSet:
        """The grasps at ``idx`` (objects list kept whole)."""
        idx = torch.as_tensor(idx, dtype=torch.long)
        return GraspSet(
            self.poses[idx],
            self.object_index[idx],
            list(self.objects),
            {k: v[idx] for k, v in self.extras.items()},
            dict(self.info),
            self.hand,
        )

    def first_per_object(self, n: int) -> GraspSet:
        """The first ``n`` grasps of each object, in file order."""
        keep = torch.cat([self.indices_of(k)[:n] for k in range(len(self.objects))])
        return self.subset(keep.sort().values)

    def counts(self) -> list[int]:
        return torch.bincount(self.object_index, minlength=len(self.objects)).tolist()

    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically (a reader sees the old file or the new one, never half)."""
        path = Path(path)
        tensors = {"poses": self.poses.contiguous(), "object_index": self.object_index.contiguous()}
        tensors.update({f"extra.{k}": v.contiguous() for k, v in self.extras.items()})
        meta = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "joint_names": list(get_hand(self.hand).joint_names),
            "objects": [o.to_json() for o in self.objects],
            "info": self.info,
            "hand": self.hand,  # a file records its hand (one written before hands had names is the ShadowHand's)
        }
        atomic_write_bytes(path, st_save(tensors, metadata={"evograsp": dumps(meta)}))
        return path

    @staticmethod
    def load(path: str | os.PathLike) -> GraspSet:
        """Read a canonical grasp file; relative mesh paths are resolved against the file's folder."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"grasp file not found: {path}")
        raw = path.read_bytes()
        try:
            tensors = st_load(raw)
            header_len = int.from_bytes(raw[:8], "little")
            header = json.loads(raw[8 : 8 + header_len])
        except (SafetensorError, ValueError, json.JSONDecodeError) as e:
            raise InputError(f"{path} is not a valid evograsp grasp file (safetensors): {e}") from None
        meta_raw = (header.get("__metadata__") or {}).get("evograsp")
        if meta_raw is None:
            raise InputError(f"{path} is a safetensors file but not an evograsp grasp file (no 'evograsp' metadata)")
        meta = _parse_meta(path, meta_raw)
        if meta.get("format") != FORMAT_NAME or int(meta.get("version", 0)) > FORMAT_VERSION:
            raise InputError(f"{path}: unsupported grasp format {meta.get('format')} v{meta.get('version')}")
        hand = meta.get("hand", DEFAULT_HAND)
        try:
            names = get_hand(hand).joint_names
        except InputError as e:
            raise InputError(f"{path}: {e}") from None
        if list(meta.get("joint_names", [])) != list(names):
            raise InputError(f"{path}: joint names/order differ from the {hand} hand's")
        for key in ("poses", "object_index"):
            if key not in tensors:
                raise InputError(f"{path}: missing tensor '{key}'")
        objects = []
        for o in meta["objects"]:
            mesh = Path(o["mesh"])
            if o["mesh"] and not mesh.is_absolute():
                mesh = path.parent / mesh
            objects.append(ObjectRef(o["name"], str(mesh) if o["mesh"] else "", float(o.get("scale", 1.0))))
        extras = {k[len("extra.") :]: v for k, v in tensors.items() if k.startswith("extra.")}
        try:
            return GraspSet(tensors["poses"], tensors["object_index"], objects, extras, meta.get("info", {}), hand)
        except InputError as e:
            raise InputError(f"{path}: {e}") from None


def _parse_meta(path: Path, raw) -> dict:
    """The ``evograsp`` metadata, its shape checked: a file written by another tool (or edited by hand)
    is refused in one line rather than failing deep inside a command."""
    bad = f"{path}: the 'evograsp' metadata of this grasp file is malformed"
    try:
        meta = json.loads(raw)
    except (json.JSONDecodeError, TypeError):
        raise InputError(f"{bad} (not JSON); rewrite it with GraspSet.save or a 'data convert'") from None
    if not isinstance(meta, dict):
        raise InputError(f"{bad} (not a JSON object)")
    objects = meta.get("objects")
    if not isinstance(objects, list):
        raise InputError(f"{bad}: 'objects' must be a list of {{name, mesh, scale}}")
    for o in objects:
        if not (
            isinstance(o, dict)
            and isinstance(o.get("name"), str)
            and isinstance(o.get("mesh"), str)
            and isinstance(o.get("scale", 1.0), (int, float))
            and not isinstance(o.get("scale", 1.0), bool)
            and math.isfinite(o.get("scale", 1.0))
            and o.get("scale", 1.0) > 0
        ):
            raise InputError(
                f"{bad}: each object must be {{name: str, mesh: str, scale: positive number}}, got {o!r:.80}"
            )
    if not isinstance(meta.get("info", {}), dict) or not isinstance(meta.get("joint_names", []), list):
        raise InputError(f"{bad}: 'info' must be an object and 'joint_names' a list")
    if not isinstance(meta.get("version", 0), int) or not isinstance(meta.get("hand", DEFAULT_HAND), str):
        raise InputError(f"{bad}: 'version' must be an integer and 'hand' a name")
    return meta


def check_hand(grasps: GraspSet, hand: str, where: str | os.PathLike) -> GraspSet:
    """``grasps`` if they are of the hand named ``hand`` (a command's ``--hand``), else a one-line
    :class:`InputError` naming ``where`` (the file or dataset read) and the ``--hand`` its grasps need."""
    name = get_hand(hand).name
    if grasps.hand != name:
        raise InputError(f"{where}: grasps of the {grasps.hand} hand; pass --hand {grasps.hand}")
    return grasps
