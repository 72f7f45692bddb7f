"""Object encoder: a pure-PyTorch PointNet++-style set abstraction with a small transformer on top.

Farthest point sampling and k-nearest neighbours depend only on distances, so they are invariant to
the rigid motions used for augmentation: :func:`build_point_index` computes them once per object and
the encoder only gathers.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from evograsp.models.config import EncoderConfig
from evograsp.models.layers import MLP, Attention

#: length scales (m) that bring relative coordinates to O(1) at each level
LEVEL1_SCALE, LEVEL2_SCALE, POSITION_SCALE = 0.02, 0.05, 0.1


def farthest_point_indices(points: torch.Tensor, k: int) -> torch.Tensor:
    """(N, 3) → (k,) indices chosen greedily farthest from those already chosen, starting at index 0."""
    n = points.shape[0]
    k = min(k, n)
    idx = torch.zeros(k, dtype=torch.long)
    dist = torch.full((n,), float("inf"), dtype=points.dtype)
    for i in range(1, k):
        dist = torch.minimum(dist, (points - points[idx[i - 1]]).pow(2).sum(-1))
        idx[i] = torch.argmax(dist)
    return idx


def knn_indices(queries: torch.Tensor, points: torch.Tensor, k: int) -> torch.Tensor:
    """(Q, 3), (N, 3) → (Q, k) indices of the k nearest points to each query."""
    return torch.cdist(queries, points).topk(min(k, points.shape[0]), largest=False).indices


@dataclass(frozen=True)
class PointIndex:
    """Gather indices of one object's point cloud: level-1 centres (C1,) and neighbours (C1, K1) into the
    points; level-2 centres (C2,) and neighbours (C2, K2) into the level-1 centres."""

    centres1: torch.Tensor
    neighbours1: torch.Tensor
    centres2: torch.Tensor
    neighbours2: torch.Tensor

    def select(self, ids: torch.Tensor) -> PointIndex:
        """The indices of the objects ``ids`` of a stacked index (each field's first dimension)."""
        return PointIndex(*(getattr(self, f)[ids] for f in ("centres1", "neighbours1", "centres2", "neighbours2")))

    @staticmethod
    def stack(items: list[PointIndex]) -> PointIndex:
        return PointIndex(
            *(
                torch.stack([getattr(i, f) for i in items])
                for f in ("centres1", "neighbours1", "centres2", "neighbours2")
            )
        )


def build_point_index(points: torch.Tensor, cfg: EncoderConfig) -> PointIndex:
    """FPS + kNN for one (N, 3) cloud."""
    points = points.detach().to(torch.float32)
    c1 = farthest_point_indices(points, cfg.level1_centres)
    n1 = knn_indices(points[c1], points, cfg.level1_neighbours)
    c2 = farthest_point_indices(points[c1], cfg.num_tokens)
    n2 = knn_indices(points[c1][c2], points[c1], cfg.level2_neighbours)
    return PointIndex(c1, n1, c2, n2)


def _gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x (B, N, C), idx (B, ...) → (B, ..., C)."""
    b = x.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(x, 1, flat[..., None].expand(-1, -1, x.shape[-1]))
    return out.reshape(idx.shape + (x.shape[-1],))


class TransformerLayer(nn.Module):
    def __init__(self, width: int, heads: int):
        super().__init__()
        self.norm1 = nn.LayerNorm(width)
        self.attn = Attention(width, heads)
        self.norm2 = nn.LayerNorm(width)
        self.mlp = MLP([width, 2 * width, width])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.norm1(x)
        x = x + self.attn(h, h)
        return x + self.mlp(self.norm2(x))


class PointEncoder(nn.Module):
    """Point cloud with normals (B, N, 6) → object tokens (B, num_tokens, width)."""

    def __init__(self, cfg: EncoderConfig):
        super().__init__()
        self.cfg = cfg
        self.level1 = MLP([6, cfg.level1_width, cfg.level1_width], last_act=True)
        self.level2 = MLP([3 + cfg.level1_width, cfg.level2_width, cfg.level2_width], last_act=True)
        self.proj = nn.Linear(cfg.level2_width, cfg.width)
        self.pos = MLP([3, cfg.width, cfg.width])
        self.layers = nn.ModuleList(TransformerLayer(cfg.width, cfg.heads) for _ in range(cfg.self_attention_layers))
        self.norm = nn.LayerNorm(cfg.width)

    def forward(self, cloud: torch.Tensor, index: PointIndex) -> torch.Tensor:
        xyz, nrm = cloud[..., :3], cloud[..., 3:6]
        c1 = _gather(xyz, index.centres1)  # (B, C1, 3)
        nb_xyz = _gather(xyz, index.neighbours1)  # (B, C1, K1, 3)
        nb_nrm = _gather(nrm, index.neighbours1)
        f1 = self.level1(torch.cat([(nb_xyz - c1[:, :, None]) / LEVEL1_SCALE, nb_nrm], -1)).amax(2)  # (B, C1, W1)
        c2 = _gather(c1, index.centres2)  # (B, C2, 3)
        nb2_xyz = _gather(c1, index.neighbours2)  # (B, C2, K2, 3)
        nb2_f = _gather(f1, index.neighbours2)
        f2 = self.level2(torch.cat([(nb2_xyz - c2[:, :, None]) / LEVEL2_SCALE, nb2_f], -1)).amax(2)  # (B, C2, W2)
        tokens = self.proj(f2) + self.pos(c2 / POSITION_SCALE)
        for layer in self.layers:
            tokens = layer(tokens)
        return self.norm(tokens)
