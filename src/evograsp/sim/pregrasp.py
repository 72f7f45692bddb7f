"""The pre-grasp a hand starts from when the protocol executes grasps like a robot (pure torch).

Rule (protocol v2, ``docs/EVAL.md``): the hand root is backed off ``distance`` against the palm's
outward normal (so the hand then approaches along it), and each flexion joint gives up the share
``open_fraction`` of its way from the hand's open configuration (1: straight fingers and an open thumb;
the ShadowHand's open configuration is all zeros). Palm normal, flexion joints and open configuration
come from the hand's description (:mod:`evograsp.hand.registry`). A flat hand backed off along
its palm normal clears any convex object that lies in front of its palm at the grasp; the fingers
then close onto the object from outside, as a robot's would.
"""

from __future__ import annotations

import torch

from evograsp.hand.model import HandModel
from evograsp.pose import rot6d_to_matrix


def pregrasp(
    hand: HandModel, poses: torch.Tensor, distance: float, open_fraction: float, open_max: float | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """→ pre-grasp root positions (B, 3) and joint angles (B, J) for poses (B, 9 + J) (joints within the limits)."""
    desc = hand.description
    rot = rot6d_to_matrix(poses[:, 3:9])
    normal = rot @ torch.tensor(desc.palm_normal, dtype=poses.dtype)
    pos = poses[:, :3] - distance * normal
    q = poses[:, 9:].clone()
    flex = list(desc.flexion_joints)
    open_q = torch.tensor([desc.open_joints[i] for i in flex], dtype=poses.dtype)
    # q − open is exactly q for the ShadowHand's zero open configuration: its pre-grasps are unchanged
    opening = (q[:, flex] - open_q) * open_fraction
    if open_max is not None:
        opening = opening.clamp(-open_max, open_max)
    q[:, flex] = q[:, flex] - opening
    return pos, hand.clamp_joints(q)
