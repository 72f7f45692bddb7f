"""Grasp data: the canonical format and loaders for the benchmark datasets."""

from __future__ import annotations

from pathlib import Path

from evograsp.data.format import GraspSet, ObjectRef
from evograsp.errors import InputError

FORMATS = ("multidex", "dexgraspnet", "dga", "dexgraspbench", "grasps")


def load_dataset(fmt: str, root: str | Path, split: str = "all", limit: int | None = None) -> GraspSet:
    """Load a benchmark dataset into the canonical format (``grasps``: ``root`` is a canonical grasp
    file). ``limit``: at most that many grasps per object."""
    from evograsp.data.dexgraspbench import load_dexgraspbench
    from evograsp.data.dexgraspnet import load_dexgraspnet
    from evograsp.data.dga import load_dga
    from evograsp.data.multidex import load_multidex
    from evograsp.data.splits import SPLITS

    if split not in SPLITS:
        raise InputError(f"unknown split '{split}' (use one of {', '.join(SPLITS)})")
    root = Path(root)
    if fmt == "grasps":  # a canonical grasp file (e.g. written by ``data synth``); it has no splits
        if split != "all":
            raise InputError(f"a canonical grasp file has no '{split}' split (use --split all)")
        grasps = GraspSet.load(root)
        return grasps.first_per_object(limit) if limit else grasps
    if not root.is_dir():
        raise InputError(f"data root not found: {root}")
    loaders = {
        "multidex": load_multidex,
        "dexgraspnet": load_dexgraspnet,
        "dga": load_dga,
        "dexgraspbench": load_dexgraspbench,
    }
    if fmt not in loaders:
        raise InputError(f"unknown dataset format '{fmt}' (use one of {', '.join(FORMATS)})")
    return loaders[fmt](root, split=split, limit=limit)


__all__ = ["FORMATS", "GraspSet", "ObjectRef", "load_dataset"]
