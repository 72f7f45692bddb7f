"""Log-probability ratios of sampled trajectories under the adapted policy vs the reference."""

from __future__ import annotations

import contextlib
from typing import NamedTuple

import torch

from evograsp.evolution.config import TARGETS
from evograsp.evolution.lora import AdaptedModel
from evograsp.evolution.loss import gaussian_kl, gaussian_log_ratio
from evograsp.schedulers import ConsistencyScheduler


class StepTerms(NamedTuple):
    """One scored transition's terms: log-ratio (N,), KL to the reference (N,), the consistency
    estimate f_θ(x_n, τ_n) (N, D) its mean is made of, and the policy's mean and standard deviation
    (N, D) — what a KL to another reference needs (:meth:`kl_to`)."""

    log_ratio: torch.Tensor
    kl: torch.Tensor
    estimate: torch.Tensor
    mean: torch.Tensor
    std: torch.Tensor

    def kl_to(self, mean_ref: torch.Tensor) -> torch.Tensor:
        """KL(πθ ‖ N(mean_ref, σ²)) per row (N,): the same step against another reference's means."""
        return gaussian_kl(self.mean, mean_ref, self.std)


def _consistency_estimate(
    model: AdaptedModel,
    tokens: torch.Tensor,
    obj_index: torch.Tensor,
    trajectory: torch.Tensor,
    timesteps: list[int],
    step: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(f(x_n, τ_n), ᾱ_s) of the ``step``-th transition under the network as it is called: the
    consistency estimate of the final grasp; the step's mean is √ᾱ_s f."""
    cfg = model.model.config
    sch = ConsistencyScheduler(cfg.schedule, cfg.consistency)
    sch.set_timesteps(timesteps=timesteps)
    t, s = timesteps[step], timesteps[step + 1]
    x_t = trajectory[step]
    tt = torch.full((len(x_t),), t, dtype=torch.long)
    return sch.consistency_function(model(x_t, tt, tokens, obj_index), t, x_t), sch.alpha_bar(s, x_t)


class Estimate(NamedTuple):
    """A reference's consistency estimate f(x_n, τ_n) of one transition (N, D) and that step's ᾱ_s: the
    step's mean is √ᾱ_s f (:attr:`mean`); the depth tether measures f itself."""

    f: torch.Tensor
    alpha_bar: torch.Tensor

    @property
    def mean(self) -> torch.Tensor:
        return self.alpha_bar.sqrt() * self.f


def reference_estimates(
    model: AdaptedModel,
    tokens: torch.Tensor,
    obj_index: torch.Tensor,
    trajectory: torch.Tensor,
    timesteps: list[int],
    step: int,
    adapted: bool = False,
) -> Estimate:
    """A reference policy's :class:`Estimate` of the ``step``-th transition, without gradients: the base
    network (adapter disabled), or with ``adapted=True`` the adapted network as it is now — a reference
    that moves with the policy (see ``EvolveConfig.reference``)."""
    with torch.no_grad(), contextlib.nullcontext() if adapted else model.reference():
        return Estimate(*_consistency_estimate(model, tokens, obj_index, trajectory, timesteps, step))


def transition_terms(
    model: AdaptedModel,
    tokens: torch.Tensor,
    obj_index: torch.Tensor,
    trajectory: torch.Tensor,
    timesteps: list[int],
    step: int,
    target: str = "next",
    mean_ref: torch.Tensor | None = None,
) -> StepTerms:
    """(log-ratio (N,), KL(πθ ‖ πref) (N,), consistency estimate f_θ(x_n, τ_n) (N, D)) of the
    ``step``-th stochastic transition: log πθ(x_{n-1} | x_n) − log πref(x_{n-1} | x_n) and its KL.

    trajectory (K + 1, N, D): x at τ_K (initial noise), …, the final sample; ``step`` in 0 … K − 2.
    Differentiable in the adapter's parameters; the reference pass runs without gradients.

    ``target="next"`` scores the next sample x_{n-1}. ``"endpoint"`` scores, under the same Gaussian,
    √ᾱ_s x_0 — where the trajectory actually ended, without the noise: the step's consistency estimate
    is pulled towards the final grasps of preferred trajectories and pushed from the others'. With
    guided sampling the next sample's offset from the mean is the physics step, set by the state, so it
    says little about what was preferred; the offset to the endpoint carries what the later steps did.
    ``mean_ref`` (N, D): the reference's means if already computed (:func:`reference_estimates`;
    default: the base network's, computed here).
    """
    if target not in TARGETS:
        raise ValueError(f"target must be one of {TARGETS}")
    f, a_s = _consistency_estimate(model, tokens, obj_index, trajectory, timesteps, step)
    mean = a_s.sqrt() * f
    if mean_ref is None:
        mean_ref = reference_estimates(model, tokens, obj_index, trajectory, timesteps, step).mean
    x_s = a_s.sqrt() * trajectory[-1] if target == "endpoint" else trajectory[step + 1]
    std = (1 - a_s).sqrt().expand_as(mean)
    return StepTerms(gaussian_log_ratio(x_s, mean, mean_ref, std), gaussian_kl(mean, mean_ref, std), f, mean, std)


def pull_targets(final: torch.Tensor, obj_index: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Where each labelled trajectory's consistency estimates are pulled (``EvolveConfig.pull``):
    final (N, D) the trajectories' final samples (model space), obj_index (N,), labels (N,) → (N, D).

    A preferred trajectory: its own final grasp. A non-preferred one: the nearest (Euclidean, model
    space) preferred final grasp of the same object in the batch. NaN rows: unlabelled trajectories,
    and those of an object with no preferred grasp in the batch (nothing to pull towards).
    """
    out = torch.full_like(final, float("nan"))
    for k in obj_index.unique():
        idx = torch.nonzero(obj_index == k).flatten()
        lab = labels[idx]
        pos = idx[lab > 0]
        if len(pos) == 0:
            continue
        nearest = pos[torch.cdist(final[idx], final[pos]).argmin(1)]
        nearest = torch.where(lab > 0, idx, nearest)
        use = lab != 0
        out[idx[use]] = final[nearest[use]]
    return out


def pull_distance(estimate: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Mean over the rows with a target of ‖f_θ(x_n) − target‖² (0 when no row has one)."""
    ok = ~targets.isnan().any(-1)
    if not ok.any():
        return estimate.sum() * 0.0
    return (estimate[ok] - targets[ok]).pow(2).sum(-1).mean()
