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


def fold_wrist(hand: HandModel, poses: torch.Tensor) -> torch.Tensor:
    """The same hand with its wrist joints at 0 and its root moved so that every body past the wrist is
    where it was (a rigid wrist, as DexGraspBench's hand without one). Poses of a hand without a wrist
    come back unchanged."""
    w = hand.description.wrist_joints
    if w == 0 or len(poses) == 0:
        return poses
    body = hand.tree.joint.index(w - 1)  # the body the last wrist joint moves: the palm
    rot, pos = hand.link_frames(poses)
    root_r, root_p = hand.root_placing(body, rot[:, body], pos[:, body])
    out = poses.clone()
    out[:, :3], out[:, 3:6], out[:, 6:9] = root_p, root_r[..., 0], root_r[..., 1]
    out[:, 9 : 9 + w] = 0.0
    return out


def staged_waypoints(hand: HandModel, poses: torch.Tensor, distance, protocol) -> tuple[torch.Tensor, torch.Tensor]:
    """The pre-grasp and squeeze poses (B, 9 + J) evograsp gives a grasp that brings none of its own, for an
    execution in three waypoints (protocol ``execution="staged"``; what ``evograsp export`` writes):

    * squeeze: each finger joint with a hand surface point within ``squeeze_distance`` of the object is
      moved ``squeeze_torque / kp`` rad (``kp``: the hand's own where it has one, ``Protocol.for_hand``) the way
      that presses those points into it (:mod:`~evograsp.sim.squeeze`):
      a blocked finger then presses with the squeeze torque;
    * pre-grasp: the root backed off ``pregrasp_distance`` against the palm normal and each flexion joint
      opened by its share ``pregrasp_open``, at most ``pregrasp_open_max`` rad (:func:`pregrasp`).

    ``distance``: the object's signed distance function (an SDF grid)."""
    from evograsp.sim.squeeze import squeeze_targets

    p = protocol.for_hand(hand.description)  # the squeeze offset follows the hand's own servo gain
    pos, q = pregrasp(hand, poses, p.pregrasp_distance, p.pregrasp_open, p.pregrasp_open_max)
    pre = torch.cat([pos, poses[:, 3:9], q], 1)
    sq = poses.clone()
    sq[:, 9:] = squeeze_targets(hand, poses, distance, p.squeeze_offset, p.squeeze_distance)
    return pre, sq
