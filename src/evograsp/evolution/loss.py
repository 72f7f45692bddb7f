"""Handpose-wise Preference Optimisation (HPO) losses over consistency-sampling transitions.

Policy of one sampling step τ_n → τ_{n-1}: π(x_{n-1} | x_n) = N(√ᾱ_s f(x_n, τ_n), (1 − ᾱ_s) I) — the
consistency step's re-noising Gaussian (see :mod:`evograsp.schedulers.consistency`). We score the
*next* sample x_{n-1} (the anchor code scores the step's input x_n, which carries no information
about the action taken). With physics guidance on, x_{n-1} was produced with the guided noise; we
still score it under the model's own Gaussian above, so preferred guided grasps pull the model's
mean towards where guidance took them. The final step is deterministic (no density): with θ equal
to the sampling policy its log-ratio gradient would be zero anyway, so only the K − 1 stochastic
transitions are scored (K ≥ 2).

Log-ratios are computed in closed form, log πθ − log πref = ((μθ − μref) · (2x − μθ − μref)) / (2σ²),
with no exponentials, and each one is clamped to ±``clip`` (zero gradient beyond): a trust region
like the anchor's ratio clip to [0.9, 1.1], expressed in log space so it holds for any dimension.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def gaussian_log_ratio(x: torch.Tensor, mean: torch.Tensor, mean_ref: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """log N(x; mean, σ²) − log N(x; mean_ref, σ²) per row: (B, D) → (B,)."""
    return ((mean - mean_ref) * (2 * x - mean - mean_ref)).sum(-1) / (2 * std.pow(2).mean(-1))


def gaussian_kl(mean: torch.Tensor, mean_ref: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """KL(N(mean, σ²) ‖ N(mean_ref, σ²)) per row: (B, D) → (B,). The trust region's penalty: unlike
    the clip, it pulls back a policy that has drifted far from the reference on any sample."""
    return (mean - mean_ref).pow(2).sum(-1) / (2 * std.pow(2).mean(-1))


def clip_log_ratio(r: torch.Tensor, clip: float | None) -> torch.Tensor:
    if clip is None:
        return r
    return torch.clamp(r, -clip, clip)


def hpo_loss(
    log_ratio: torch.Tensor, labels: torch.Tensor, beta: float, clip: float | None = None, balance: bool = True
) -> torch.Tensor:
    """The HPO loss of one step: −log σ(β Σ_i h_i r_i).

    log_ratio (N,), labels (N,) in {+1, -1, 0} (0 = unlabelled, ignored). ``balance=True`` averages
    each group (Σ over preferred / n₊ − Σ over not preferred / n₋), so unequal group sizes do not tilt
    the objective; ``balance=False`` is the literal sum.
    """
    r = clip_log_ratio(log_ratio, clip)
    h = labels.to(r.dtype)
    if balance:
        pos, neg = (h > 0), (h < 0)
        s = r.new_zeros(())
        if pos.any():
            s = s + r[pos].mean()
        if neg.any():
            s = s - r[neg].mean()
    else:
        s = (h * r).sum()
    return -F.logsigmoid(beta * s)


def diffusion_dpo_loss(
    log_ratio: torch.Tensor,
    labels: torch.Tensor,
    beta: float,
    clip: float | None = None,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Paired Diffusion-DPO: preferred and non-preferred samples are paired (randomly, the smaller group
    cycled), loss = mean over pairs of −log σ(β (r_w − r_l))."""
    r = clip_log_ratio(log_ratio, clip)
    win = torch.nonzero(labels > 0).flatten()
    lose = torch.nonzero(labels < 0).flatten()
    if len(win) == 0 or len(lose) == 0:
        return r.sum() * 0.0
    n = max(len(win), len(lose))
    win = win[torch.randperm(len(win), generator=generator)].repeat((n + len(win) - 1) // len(win))[:n]
    lose = lose[torch.randperm(len(lose), generator=generator)].repeat((n + len(lose) - 1) // len(lose))[:n]
    return -F.logsigmoid(beta * (r[win] - r[lose])).mean()
