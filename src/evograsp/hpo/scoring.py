"""Log-probability ratios of sampled trajectories under the adapted policy vs the reference."""

from __future__ import annotations

import torch

from evograsp.hpo.loss import gaussian_kl, gaussian_log_ratio
from evograsp.hpo.lora import AdaptedModel
from evograsp.schedulers import ConsistencyScheduler


#: what each scored step's Gaussian is evaluated at: the step's next sample x_{n-1} (the paper's HPO), or
#: the trajectory's final grasp x_0 noised as the step would (√ᾱ_s x_0) — see :func:`transition_terms`
TARGETS = ("next", "endpoint")


def transition_log_ratios(model: AdaptedModel, tokens: torch.Tensor, obj_index: torch.Tensor,
                          trajectory: torch.Tensor, timesteps: list[int], step: int, target: str = "next") -> torch.Tensor:  # fmt: skip
    """log πθ(x_{n-1} | x_n) − log πref(x_{n-1} | x_n) for the ``step``-th stochastic transition.

    trajectory (K + 1, N, D): x at τ_K (initial noise), …, the final sample; ``step`` in 0 … K − 2.
    Differentiable in the adapter's parameters; the reference pass runs without gradients.
    """
    return transition_terms(model, tokens, obj_index, trajectory, timesteps, step, target)[0]


def transition_terms(model: AdaptedModel, tokens: torch.Tensor, obj_index: torch.Tensor, trajectory: torch.Tensor,
                     timesteps: list[int], step: int, target: str = "next") -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """(log-ratio, KL(πθ ‖ πref)) of the ``step``-th stochastic transition, each (N,).

    ``target="next"`` scores the next sample x_{n-1}. ``"endpoint"`` scores, under the same Gaussian,
    √ᾱ_s x_0 — where the trajectory actually ended, without the noise: the step's consistency estimate
    is pulled towards the final grasps of preferred trajectories and pushed from the others'. With
    guided sampling the next sample's offset from the mean is the physics step, set by the state, so it
    says little about what was preferred; the offset to the endpoint carries what the later steps did.
    """
    if target not in TARGETS:
        raise ValueError(f"target must be one of {TARGETS}")
    cfg = model.model.config
    sch = ConsistencyScheduler(cfg.schedule, cfg.consistency)
    sch.timesteps = torch.tensor(timesteps)
    t, s = timesteps[step], timesteps[step + 1]
    x_t, x_s = trajectory[step], trajectory[step + 1]
    tt = torch.full((len(x_t),), t, dtype=torch.long)
    a_s = sch.alpha_bar(s, x_t)
    if target == "endpoint":
        x_s = a_s.sqrt() * trajectory[-1]
    std = (1 - a_s).sqrt().expand_as(x_t)
    mean = a_s.sqrt() * sch.consistency_function(model(x_t, tt, tokens, obj_index), t, x_t)
    with torch.no_grad(), model.reference():
        mean_ref = a_s.sqrt() * sch.consistency_function(model(x_t, tt, tokens, obj_index), t, x_t)
    return gaussian_log_ratio(x_s, mean, mean_ref, std), gaussian_kl(mean, mean_ref, std)


def num_scored_steps(timesteps: list[int]) -> int:
    return max(0, len(timesteps) - 1)
