"""One grasp set from several (a dataset plus synthesised data, for training)."""

from __future__ import annotations

import torch

from evograsp.data.format import GraspSet
from evograsp.errors import InputError


def concat_sets(sets: list[GraspSet]) -> GraspSet:
    """The grasps of ``sets`` in order, each set's objects listed after the previous set's (an object
    in two sets is listed twice); extras kept where every set has them."""
    if not sets:
        raise InputError("no grasp sets to merge")
    if len(sets) == 1:
        return sets[0]
    hands = sorted({s.hand for s in sets})
    if len(hands) > 1:
        raise InputError(f"grasp sets of different hands cannot be merged: {', '.join(hands)}")
    poses, index, objects, offset = [], [], [], 0
    for s in sets:
        poses.append(s.poses)
        index.append(s.object_index + offset)
        objects += s.objects
        offset += len(s.objects)
    common = set.intersection(*(set(s.extras) for s in sets))
    extras = {k: torch.cat([s.extras[k] for s in sets]) for k in sorted(common)}
    info = {"merged": [s.info for s in sets]}
    return GraspSet(torch.cat(poses), torch.cat(index), objects, extras, info, hand=hands[0])
