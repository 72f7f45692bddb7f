"""The squeeze targets of the shake test: one signed gradient step of the finger joints (pure torch).

The anchors' test moves every hand surface point that is within 5 mm of the object 0.2 along its
outward normal and takes one Adam step (lr 0.5) on the finger joints towards those targets; Adam's
first step is ``lr · sign(gradient)``, so each finger joint that moves a near point moves 0.5 rad in
the direction that pushes the near points, summed, into the object; the other joints keep their
angle. We compute the same with the canonical hand's fixed surface points and the object's SDF.
"""

from __future__ import annotations

import torch

from evograsp.hand import HandModel
from evograsp.physics.terms import Distance

#: The ShadowHand's finger joints (its two wrist joints never squeeze, as in the anchor); another hand's
#: are all but its description's ``wrist_joints`` leading ones.
FINGER_JOINTS = slice(2, 24)
#: |gradient| at or below this counts as zero (no near point moves the joint).
ZERO_GRADIENT = 1e-9


def squeeze_targets(
    hand: HandModel, poses: torch.Tensor, distance: Distance, step: float, threshold: float, batch: int = 256
) -> torch.Tensor:
    """Servo targets (B, J) for poses (B, 9 + J) within the joint limits: each finger joint moved by
    ``step`` rad in the sign of d/dq Σ_near nᵢ·pᵢ, where near = |distance(pᵢ)| < ``threshold``, then
    clamped to the limits."""
    out = []
    for s in range(0, len(poses), batch):
        pose = poses[s : s + batch].detach().to(hand.dtype)
        q = pose[:, 9:].clone().requires_grad_(True)
        full = torch.cat([pose[:, :9], q], 1)
        frames = hand.link_frames(full)
        pts = hand.surface_points(full, frames)
        nrm = hand.transform_normals(full, hand.surface, frames).detach()
        with torch.no_grad():
            near = distance(pts).abs() < threshold
        (grad,) = torch.autograd.grad((near * (pts * nrm).sum(-1)).sum(), q)
        delta = torch.where(grad.abs() > ZERO_GRADIENT, torch.sign(grad) * step, torch.zeros_like(grad))
        delta[:, : hand.description.wrist_joints] = 0.0
        out.append(hand.clamp_joints(q.detach() + delta))
    return torch.cat(out) if out else poses.new_zeros((0, hand.num_joints))
