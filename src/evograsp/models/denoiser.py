"""The pose denoiser: predicts the noise ε of a noisy normalised pose. It knows nothing of schedules."""

from __future__ import annotations

import torch
from torch import nn

from evograsp.models.config import DenoiserConfig
from evograsp.models.layers import MLP, Attention, timestep_embedding


class ResBlock(nn.Module):
    """Pre-norm MLP residual block, conditioned on the timestep by scale and shift (FiLM)."""

    def __init__(self, width: int, ratio: int, dropout: float):
        super().__init__()
        self.norm = nn.LayerNorm(width, elementwise_affine=False)
        self.film = nn.Linear(width, 2 * width)
        self.mlp = nn.Sequential(
            nn.Linear(width, ratio * width), nn.SiLU(), nn.Dropout(dropout), nn.Linear(ratio * width, width)
        )

    def forward(self, x: torch.Tensor, temb: torch.Tensor) -> torch.Tensor:
        scale, shift = self.film(temb).chunk(2, -1)
        return x + self.mlp(self.norm(x) * (1 + scale) + shift)


class CrossAttentionBlock(nn.Module):
    """Each pose token attends to its own object's tokens.

    Keys and values are projected once per object. When the grasps come in equal contiguous groups
    per object (training batches and sampling both do), the group's poses form one query sequence
    against that object's tokens, which is the same computation without copying tokens per grasp.
    """

    def __init__(self, width: int, heads: int, dropout: float):
        super().__init__()
        self.norm = nn.LayerNorm(width)
        self.attn = Attention(width, heads, dropout)

    def forward(self, x: torch.Tensor, tokens: torch.Tensor, obj_index: torch.Tensor, grouped: bool) -> torch.Tensor:
        h = self.norm(x)
        if grouped:
            out = self.attn(h.view(tokens.shape[0], -1, h.shape[-1]), tokens).reshape_as(h)
        else:
            out = self.attn(h[:, None], tokens[obj_index])[:, 0]
        return x + out


def is_grouped(obj_index: torch.Tensor, n_obj: int) -> bool:
    """Whether obj_index is 0…0 1…1 … (n_obj equal contiguous blocks)."""
    b = obj_index.shape[0]
    if n_obj == 0 or b % n_obj:
        return False
    return bool(torch.equal(obj_index, torch.arange(n_obj, device=obj_index.device).repeat_interleave(b // n_obj)))


class Denoiser(nn.Module):
    """ε(x_t, t | object tokens). x (B, pose_dim), t (B,), tokens (n_obj, M, width), obj_index (B,)
    into the tokens: objects are encoded once each, however many grasps share them."""

    def __init__(self, cfg: DenoiserConfig):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        self.inp = nn.Linear(cfg.pose_dim, w)
        self.time = MLP([cfg.time_embedding, w, w])
        self.res = nn.ModuleList(ResBlock(w, cfg.mlp_ratio, cfg.dropout) for _ in range(cfg.blocks))
        self.cross = nn.ModuleList(CrossAttentionBlock(w, cfg.heads, cfg.dropout) for _ in range(cfg.blocks))
        self.out_norm = nn.LayerNorm(w)
        self.out = nn.Linear(w, cfg.pose_dim)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor, t: torch.Tensor, tokens: torch.Tensor, obj_index: torch.Tensor) -> torch.Tensor:
        temb = self.time(timestep_embedding(t, self.cfg.time_embedding))
        h = self.inp(x)
        grouped = is_grouped(obj_index, tokens.shape[0])
        for res, cross in zip(self.res, self.cross):
            h = res(h, temb)
            h = cross(h, tokens, obj_index, grouped)
        return self.out(self.out_norm(h))
