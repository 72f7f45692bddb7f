"""Grasp data: the canonical format and loaders for the benchmark datasets."""

from __future__ import annotations

from pathlib import Path

from evograsp.data.format import GraspSet, ObjectRef, check_hand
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


def load_for_hand(
    fmt: str, root: str | Path, hand: str, split: str = "all", limit: int | None = None, where: str | None = None
) -> GraspSet:
    """The dataset :func:`load_dataset` reads, as the grasps of the hand named ``hand``: a
    DexGraspBench folder (whose files do not say their hand) is read as that hand's; any other source
    records its hand (a grasp file its own, the benchmark datasets the ShadowHand), which must be ``hand``
    (:func:`~evograsp.data.format.check_hand`: one line naming ``where``, default ``fmt:root``, and the
    ``--hand`` to pass)."""
    from evograsp.data.dexgraspbench import load_dexgraspbench
    from evograsp.hand.registry import get_hand

    name = get_hand(hand).name  # an unknown --hand is refused before anything is read
    if fmt == "dexgraspbench":
        root = Path(root)
        if not root.is_dir():
            raise InputError(f"data root not found: {root}")
        return load_dexgraspbench(root, split=split, limit=limit, hand=name)
    grasps = load_dataset(fmt, root, split=split, limit=limit)
    return check_hand(grasps, name, where or (str(root) if fmt == "grasps" else f"{fmt}:{root}"))


__all__ = ["FORMATS", "GraspSet", "ObjectRef", "load_dataset", "load_for_hand"]
