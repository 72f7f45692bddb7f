"""Projection of sampled grasps out of the object: the output's last step, so a hand can take it.

A generated hand that sinks into the object is not a grasp a robot can execute (protocol v2 fails it
as generated). The projection moves each grasp's root translation and joint angles, a few Adam steps
from where the sampler left them, to minimise

    Σ_points max(0, margin − d(p))²  +  w_contact · Σ_near-contacts max(0, d(c) − margin)²

over the hand's surface points p and its palmar contact candidates c that lie within ``near`` of the
surface (d: the object's signed distance, negative inside). The first term pushes every point that is
inside, or closer than ``margin``, out along the SDF gradient; the second keeps the pads that were
touching from drifting further than ``margin`` off the surface, so the hand backs out of the object
without letting go of it (the two meet at ``margin``, so they never pull against each other). The rotation is
kept. Joints stay within their limits. Stateless and batched; differentiable terms only, no simulator.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from evograsp.hand import HandModel
from evograsp.pose import TRANS

#: defaults chosen on MultiDex *training* objects (bench/bench_guidance.py, docs/GENERATION.md)
PROJECT_STEPS = 30
MARGIN = 0.001  # m: aim a millimetre outside, so the hand ends at the surface, not in it
NEAR = 0.01  # m: contact candidates this close to the surface are held on it
CONTACT_WEIGHT = 0.1
LR_TRANSLATION = 5e-4  # m per Adam step (Adam's steps are about lr long)
LR_JOINTS = 5e-3  # rad per Adam step


def project_out(
    hand: HandModel,
    poses: torch.Tensor,
    distance: Callable[[torch.Tensor], torch.Tensor],
    steps: int = PROJECT_STEPS,
    margin: float = MARGIN,
    near: float = NEAR,
    contact_weight: float = CONTACT_WEIGHT,
) -> torch.Tensor:
    """Poses (B, 9 + the hand's joints) moved out of the object by ``steps`` Adam steps (module docstring)."""
    if steps <= 0 or len(poses) == 0:
        return poses
    dtype = hand.dtype
    base = poses.detach().to(dtype)
    t = base[:, TRANS].clone().requires_grad_(True)
    q = base[:, 9:].clone().requires_grad_(True)  # any hand's joints (JOINTS is the ShadowHand's)
    rot = base[:, 3:9]
    opt = torch.optim.Adam([{"params": [t], "lr": LR_TRANSLATION}, {"params": [q], "lr": LR_JOINTS}])
    best = base.clone()
    best_e = torch.full((len(base),), float("inf"), dtype=dtype)
    with torch.enable_grad():
        for k in range(steps + 1):
            pose = torch.cat([t, rot, q], 1)
            frames = hand.link_frames(pose)
            d = distance(hand.surface_points(pose, frames))
            dc = distance(hand.contact_points(pose, frames))
            off = (dc.abs() < near).detach() * torch.relu(dc - margin)
            energy = torch.relu(margin - d).pow(2).sum(-1) + contact_weight * off.pow(2).sum(-1)
            with torch.no_grad():  # each grasp keeps its best iterate: Adam's momentum can overshoot
                better = energy < best_e
                best[better] = pose[better].detach()
                best_e = torch.where(better, energy.detach(), best_e)
            if k == steps:
                break
            opt.zero_grad()
            energy.sum().backward()
            opt.step()
            with torch.no_grad():
                q.copy_(hand.clamp_joints(q))
    return best.to(poses.dtype)
