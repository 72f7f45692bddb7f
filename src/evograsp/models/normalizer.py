"""Map canonical poses to the model's normalised space and back (differentiable both ways).

Model space, per grasp of an object with point-cloud centroid ``c``:
``[(anchor - c - μ_a) / σ_a, (rot6d - μ_r) / σ_r, (q - μ_q) / σ_q]`` where ``anchor = t + R @ offset``
is a point in front of the palm (see ``ModelConfig.anchor_offset``). The statistics are fitted on the
(augmented) training poses and stored in the checkpoint.
"""

from __future__ import annotations

import torch
from torch import nn

from evograsp.pose import POSE_DIM, ROT, TRANS, make_pose, rot6d_to_matrix

#: joints that never move in the data (MultiDex wrists) would get σ = 0: floor it (radians / metres).
MIN_STD = 0.02


class PoseNormalizer(nn.Module):
    def __init__(self, anchor_offset: tuple[float, float, float], pose_dim: int = POSE_DIM):
        super().__init__()
        self.register_buffer("offset", torch.tensor(anchor_offset, dtype=torch.float32))
        self.register_buffer("mean", torch.zeros(pose_dim))
        self.register_buffer("std", torch.ones(pose_dim))

    @torch.no_grad()
    def fit(self, poses: torch.Tensor, centroids: torch.Tensor) -> None:
        """Set the statistics from canonical poses (N, pose_dim) of objects with centroids (N, 3)."""
        v = self._raw(poses.to(self.mean), centroids.to(self.mean))
        self.mean.copy_(v.mean(0))
        self.std.copy_(v.std(0).clamp_min(MIN_STD))

    def _raw(self, poses: torch.Tensor, centroids: torch.Tensor) -> torch.Tensor:
        rot = rot6d_to_matrix(poses[:, ROT])
        anchor = poses[:, TRANS] + (rot @ self.offset[:, None])[..., 0]
        return torch.cat([anchor - centroids, poses[:, ROT], poses[:, 9:]], -1)

    def normalize(self, poses: torch.Tensor, centroids: torch.Tensor) -> torch.Tensor:
        """Canonical (B, pose_dim) + centroids (B, 3) → model space (B, pose_dim)."""
        return (self._raw(poses, centroids) - self.mean) / self.std

    def denormalize(self, x: torch.Tensor, centroids: torch.Tensor) -> torch.Tensor:
        """Model space (B, pose_dim) + centroids (B, 3) → canonical poses (B, pose_dim) with an orthonormal rotation."""
        v = x * self.std + self.mean
        rot = rot6d_to_matrix(v[:, 3:9])
        trans = v[:, 0:3] + centroids - (rot @ self.offset[:, None])[..., 0]
        return make_pose(trans, rot, v[:, 9:])
