"""SPF, ERF, SRF and the penetration metric: batched, differentiable, stateless.

``distance`` is any callable mapping points (B, N, 3) to signed distances (B, N) (negative inside),
e.g. an :class:`~evograsp.objects.sdf.SDFGrid` or an :class:`SDFBank` bound to per-grasp objects.

* **SPF** (surface pulling): for each grasp, the sum over palmar contact candidates that lie within
  ``threshold`` (2 cm) of the surface of their unsigned distance — its gradient pulls nearby pads onto
  the surface and ignores fingers that are far away (they are not meant to touch).
* **ERF** (external-penetration repulsion): per grasp, the largest depth of hand surface points inside
  the object, max(0, -d).
* **sphere depth**: per grasp, the largest depth of the hand's capsules inside the object, from their axis
  spheres: max(0, radius − d(centre)). Surface points miss what pokes in between them (a convex piece's
  edge, a curve meeting the capsule's curve); the spheres do not (``geometry.capsule_spheres``).
* **SRF** (self-penetration repulsion): per grasp, Σ max(0, threshold − ‖k_i − k_j‖) over keypoint pairs
  on different fingers (threshold 2 cm).

All three are in metres (SRF: metres summed over pairs). :func:`penetration_mm` is ERF in mm. They take any
:class:`~evograsp.hand.HandModel` (the ShadowHand or another registered hand): every point set they use is
the hand's own, made by its description's point rules (docs/HANDS.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from evograsp.hand.model import HandModel

Distance = Callable[[torch.Tensor], torch.Tensor]
SPF_THRESHOLD = 0.02
SRF_THRESHOLD = 0.02
#: a hand surface point this close to the object's surface (or inside it) touches it, metres
CONTACT_TOLERANCE = 0.005


@dataclass
class PhysicsTerms:
    spf: torch.Tensor  # (B,)
    erf: torch.Tensor  # (B,)
    srf: torch.Tensor  # (B,)

    def total(self, w_spf: float = 1.0, w_erf: float = 1.0, w_srf: float = 1.0) -> torch.Tensor:
        return w_spf * self.spf + w_erf * self.erf + w_srf * self.srf


def spf(
    hand: HandModel, pose: torch.Tensor, distance: Distance, threshold: float = SPF_THRESHOLD, frames=None
) -> torch.Tensor:
    d = distance(hand.contact_points(pose, frames)).abs()
    return torch.where(d < threshold, d, torch.zeros_like(d)).sum(-1)


def erf(hand: HandModel, pose: torch.Tensor, distance: Distance, frames=None) -> torch.Tensor:
    # Only each grasp's deepest point carries a gradient: find it without autograd, then evaluate that
    # one point again with it. Same value and gradient as the max over all points, without a backward
    # pass through B × 2048 points (most of the cost of the three terms).
    frames = hand.link_frames(pose) if frames is None else frames
    with torch.no_grad():
        points = hand.surface_points(pose, frames)
        finder = getattr(distance, "deepest", None)  # SDFGrid / BoundSDF skip points that cannot be inside
        deepest = finder(points) if finder is not None else distance(points).argmin(-1)  # (B,)
    rot, pos = frames
    body = hand.surface.body[deepest]
    grasp = torch.arange(len(deepest), device=deepest.device)
    point = (rot[grasp, body] @ hand.surface.local[deepest][..., None])[..., 0] + pos[grasp, body]  # (B, 3)
    return torch.relu(-distance(point[:, None]))[:, 0]


def sphere_depth(hand: HandModel, pose: torch.Tensor, distance: Distance, frames=None) -> torch.Tensor:
    """(B,) m: the deepest axis sphere's depth inside the object, max(0, radius − d(centre)) (0: a hand
    without capsules). No gradient."""
    with torch.no_grad():
        centres = hand.sphere_centres(pose, frames)
        if centres.shape[1] == 0:
            return centres.new_zeros(centres.shape[0])
        return torch.relu(hand.sphere_radius - distance(centres)).amax(-1)


def erf_total(hand: HandModel, pose: torch.Tensor, distance: Distance, frames=None) -> torch.Tensor:
    """Total depth Σ max(0, −d) over all hand surface points (B,): a smoother energy than ERF's max,
    every penetrating point gets a gradient (used by sampling guidance)."""
    return torch.relu(-distance(hand.surface_points(pose, frames))).sum(-1)


def srf(hand: HandModel, pose: torch.Tensor, threshold: float = SRF_THRESHOLD, frames=None) -> torch.Tensor:
    k = hand.keypoint_positions(pose, frames)
    i, j = hand.keypoint_pairs[:, 0], hand.keypoint_pairs[:, 1]
    # eps inside the sqrt keeps the gradient finite for coincident keypoints
    dist = ((k.index_select(1, i) - k.index_select(1, j)).pow(2).sum(-1) + 1e-12).sqrt()
    return torch.relu(threshold - dist).sum(-1)


def physics_terms(hand: HandModel, pose: torch.Tensor, distance: Distance, erf_reduce: str = "max") -> PhysicsTerms:
    """All three terms, sharing one forward-kinematics pass. pose (B, hand.pose_dim) → three (B,) tensors."""
    frames = hand.link_frames(pose)
    pen = erf(hand, pose, distance, frames=frames) if erf_reduce == "max" else erf_total(hand, pose, distance, frames)
    return PhysicsTerms(spf(hand, pose, distance, frames=frames), pen, srf(hand, pose, frames=frames))


def penetration_mm(hand: HandModel, pose: torch.Tensor, distance: Distance) -> torch.Tensor:
    """Per grasp, the max depth (mm) of hand surface points inside the object. (B, hand.pose_dim) → (B,)."""
    return erf(hand, pose, distance) * 1000.0


def contact_count(
    hand: HandModel, pose: torch.Tensor, distance: Distance, tol: float = CONTACT_TOLERANCE
) -> torch.Tensor:
    """Per grasp, the number of contact candidates within ``tol`` (5 mm) of the surface. (B, hand.pose_dim) → (B,)."""
    return (distance(hand.contact_points(pose)).abs() < tol).sum(-1)
