"""Physics-guided sampling: each stochastic step's noise is replaced by a step of the same norm
along −∇ E(x̂0), E = |SRF + SPF + w · ERF| evaluated on the step's denoised estimate (the anchors'
rule, w = 0.2). The last step adds no noise, so it is never guided.

With a table under the object (``table``: each grasp's plane height, normal +z, object frame) E also has
``table_weight · Σ max(0, h + TABLE_MARGIN − z)`` over the hand's surface points: the depth under the plane,
summed like ERF, so the step also lifts a hand that sinks into the table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from evograsp.hand import HandModel
from evograsp.physics import physics_terms

ERF_WEIGHT = 0.2
TABLE_WEIGHT = 1.0
TABLE_MARGIN = 0.003  # m: aim this far above the table (the pre-grasp and squeeze move the hand a few mm)


@dataclass(frozen=True)
class PhysicsGuidance:
    hand: HandModel
    erf_weight: float = ERF_WEIGHT
    #: 1 = the anchors' full replacement; λ < 1 mixes √(1-λ²) z + λ (guided direction) · ‖z‖
    strength: float = 1.0
    #: ERF as the total depth of penetrating hand points ("sum") or the deepest one ("max")
    erf_reduce: str = "sum"
    table_weight: float = TABLE_WEIGHT

    def energy(self, poses: torch.Tensor, distance: Callable, table: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 9 + the hand's joints) canonical poses → (B,) E; ``table``: (B,) plane heights (None: no table)."""
        t = physics_terms(self.hand, poses, distance, erf_reduce=self.erf_reduce)
        energy = (t.srf + t.spf + self.erf_weight * t.erf).abs()
        if table is None:
            return energy
        z = self.hand.surface_points(poses)[..., 2]
        return energy + self.table_weight * torch.relu(table[:, None] + TABLE_MARGIN - z).sum(-1)

    def descent(
        self, x0: torch.Tensor, to_pose: Callable, distance: Callable, table: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Unit direction of steepest descent of E at ``x0`` (B, D) in model space, and the gradient norm (B, 1)."""
        with torch.enable_grad():
            x = x0.detach().requires_grad_(True)
            (grad,) = torch.autograd.grad(self.energy(to_pose(x), distance, table).sum(), x)
        norm = grad.norm(dim=-1, keepdim=True)
        return torch.where(norm > 1e-12, -grad / norm.clamp_min(1e-12), torch.zeros_like(grad)), norm

    def noise(
        self,
        x0: torch.Tensor,
        noise: torch.Tensor,
        to_pose: Callable,
        distance: Callable,
        table: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The guided replacement for ``noise`` (B, D) given the denoised estimate ``x0`` (B, D) in model
        space; ``to_pose`` maps model space to canonical poses (differentiably)."""
        direction, norm = self.descent(x0, to_pose, distance, table)
        guided = direction * noise.norm(dim=-1, keepdim=True)
        guided = torch.where(norm > 1e-12, guided, noise)  # nothing to follow: keep the noise
        if self.strength >= 1.0:
            return guided
        return (1 - self.strength**2) ** 0.5 * noise + self.strength * guided

    def refine(
        self,
        x: torch.Tensor,
        to_pose: Callable,
        distance: Callable,
        steps: int,
        size: float,
        table: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """``steps`` normalised descent steps of length ``size`` (model-space units) on the final sample:
        an optional polish after the last (unguided) step, beyond the anchors' rule."""
        for _ in range(steps):
            direction, _ = self.descent(x, to_pose, distance, table)
            x = x + size * direction
        return x
