"""What every dataset loader does once its poses are in the canonical convention: clamp the joints to
the hand's limits (the amount clamped kept as ``extras['limit_violation']``, radians) and assemble one
:class:`~evograsp.data.format.GraspSet`, object by object."""

from __future__ import annotations

import torch

from evograsp.data.format import GraspSet, ObjectRef
from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.hand.registry import DEFAULT_HAND, HandDescription, get_hand
from evograsp.pose import make_pose


class GraspCollector:
    def __init__(self, hand: str | HandDescription = DEFAULT_HAND):
        self.hand = load_hand(dtype=torch.float64, hand=get_hand(hand).name)
        self.objects: list[ObjectRef] = []
        self._poses: list[torch.Tensor] = []
        self._index: list[torch.Tensor] = []
        self._violation: list[torch.Tensor] = []

    def add(self, obj: ObjectRef, trans: torch.Tensor, rot: torch.Tensor, joints: torch.Tensor) -> None:
        """The grasps of one object: root translations (B, 3), rotations (B, 3, 3), joints (B, J) (the
        canonical ShadowHand's: 24)."""
        clamped = self.hand.clamp_joints(joints)
        self._violation.append((joints - clamped).abs().amax(1))
        self._poses.append(make_pose(trans, rot, clamped))
        self._index.append(torch.full((len(joints),), len(self.objects)))
        self.objects.append(obj)

    def grasp_set(self, info: dict, none_found: str) -> GraspSet:
        """All the grasps added; ``none_found`` is the :class:`InputError` message when there are none."""
        if not self._poses:
            raise InputError(none_found)
        extras = {"limit_violation": torch.cat(self._violation).float()}
        return GraspSet(torch.cat(self._poses), torch.cat(self._index), self.objects, extras, info, self.hand.name)
