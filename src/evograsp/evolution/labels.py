"""What a preference source gives a batch: its labels, and where the source knows them each grasp's
success and goal. A module of its own, with no torch work and no evograsp import, so that the sources,
the loop and the store's adapter (:mod:`evograsp.evolution.human`) all read it without reading each other."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

PREFERRED, NOT_PREFERRED, UNLABELLED = 1, -1, 0


@dataclass
class Labels:
    """labels (N,) int64 in {+1, −1, 0}; ``success`` (N,) bool where the source knows it;
    ``info`` per-grasp arrays / scalars (e.g. penetration) for logging; ``goal`` (N,) bool: whether a
    grasp is what the source asks for, where that is more than success (the adaptive learning rate
    follows it)."""

    labels: torch.Tensor
    success: torch.Tensor | None = None
    info: dict = field(default_factory=dict)
    goal: torch.Tensor | None = None

    @property
    def success_rate(self) -> float | None:
        return None if self.success is None else float(self.success.float().mean())

    @property
    def goal_rate(self) -> float | None:
        """Share of grasps that meet the source's goal (its success rate when it sets no goal)."""
        return self.success_rate if self.goal is None else float(self.goal.float().mean())
