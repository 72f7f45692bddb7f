"""One round's learning: N_ft passes of the HPO (or Diffusion-DPO) loss over the scored transitions of
the labelled batches, and the paper's adaptive learning rate between rounds."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from evograsp.evolution.batch import Batch
from evograsp.evolution.config import EvolveConfig
from evograsp.evolution.lora import AdaptedModel
from evograsp.evolution.loss import diffusion_dpo_loss, hpo_loss
from evograsp.evolution.scoring import (
    Estimate,
    pull_distance,
    pull_targets,
    reference_estimates,
    transition_terms,
)

#: (model-space estimates (N, D), their objects' indices (N,)) → each one's depth in the object, mm (N,),
#: differentiable in the estimates (see :meth:`evograsp.evolution.evolve.Evolver.depth_measure`)
DepthFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def adapt_lr(
    lr: float,
    success: float | None,
    previous: float | None,
    cfg: EvolveConfig,
    n: int | None = None,
    scale: float = 1.0,
) -> float:
    """The next round's learning rate from the goal rate ``success`` of the batch just labelled (and the
    one before it, ``previous``), by ``cfg.lr_rule``.

    "headroom": ``scale`` × lr_max × (1 − success), within [lr_min, lr_max] — the step in proportion to
    the share of the batch that still misses the goal (``scale``: each collapse of the run so far
    multiplied it by ``cfg.collapse_lr``). "paper": the paper's adaptive rate, smaller steps once it
    improves, larger when it regresses; with ``n`` (grasps behind each rate), a change within
    ``cfg.lr_band`` standard errors of the difference of two such rates counts as no change: on 32
    grasps a rate moves by ±12 points between two draws of the same model, and reacting to that is a
    random walk of the learning rate. Either way a source without a goal rate leaves ``lr`` as it is.
    """
    if cfg.lr_rule == "headroom":
        return lr if success is None else min(max(scale * cfg.lr_max * (1.0 - success), cfg.lr_min), cfg.lr_max)
    if success is None or previous is None or success == previous:
        return lr
    if n:
        p = (success + previous) / 2
        if abs(success - previous) <= cfg.lr_band * math.sqrt(2 * p * (1 - p) / n):
            return lr
    lr = lr * (cfg.lr_down if success > previous else cfg.lr_up)
    return min(max(lr, cfg.lr_min), cfg.lr_max)


def finetune(
    model: AdaptedModel,
    tokens,
    optimizer: torch.optim.Optimizer,
    batches: list[Batch],
    cfg: EvolveConfig,
    lr: float,
    generator: torch.Generator,
    depth: DepthFn | None = None,
) -> dict:
    """N_ft passes over the K-1 scored transitions of this round's batch (the last) and the replayed
    ones; one Adam step per transition on the mean of the batches' losses. ``tokens``: the objects'
    encoding. Returns the mean loss, the implicit preference accuracy on this round's batch, the largest
    mean |log-ratio|, the mean KL to the reference of the last update and, with a pull, its mean
    squared distance. ``depth``: what the depth tether (``cfg.depth_tether``) measures the estimates with
    (required when it is on)."""
    if cfg.depth_tether and depth is None:
        raise ValueError("the depth tether needs a depth function")
    n_steps = len(batches[-1].timesteps) - 1
    model.eval()

    steps = range(n_steps)

    def estimates(adapted: bool) -> list[list[Estimate]]:
        return [
            [reference_estimates(model, tokens, b.obj_index, b.trajectory, b.timesteps, s, adapted) for s in steps]
            for b in batches
        ]

    with torch.no_grad():
        # the reference is fixed during the round: its estimates once, before the first update
        ref_est = estimates(cfg.reference == "previous")
        # the base network's, for the anchor (a KL to the base whatever the reference) and the depth
        # tether (its depth at each scored state is the yardstick): one pass serves both
        base_est = ref_est if cfg.reference == "base" else estimates(False) if cfg.anchor or cfg.depth_tether else None
        refs = [[e.mean for e in row] for row in ref_est]
        anchors = [[e.mean for e in row] for row in base_est] if cfg.anchor else [None] * len(batches)
        base_depth = (
            [[depth(e.f, b.obj_index) for e in row] for row, b in zip(base_est, batches)]
            if cfg.depth_tether
            else [None] * len(batches)
        )
    judged = cfg.pull_to == "judged"
    pulls_to = [pull_targets(b.final(judged), b.obj_index, b.labels) if cfg.pull else None for b in batches]
    model.train()
    for g in optimizer.param_groups:
        g["lr"] = lr
    losses, ratios, kls, pulls, excess = [], [], [], [], []
    for _ in range(cfg.n_ft):
        for n in steps:
            loss = 0.0
            for b, ref, to, anchor, deep in zip(batches, refs, pulls_to, anchors, base_depth):
                terms = transition_terms(model, tokens, b.obj_index, b.trajectory, b.timesteps, n, cfg.target, ref[n])
                r, kl, estimate = terms.log_ratio, terms.kl, terms.estimate
                if anchor is not None:
                    loss = loss + cfg.anchor * terms.kl_to(anchor[n]).mean()
                if cfg.loss == "hpo":
                    loss = loss + hpo_loss(r, b.labels, cfg.beta, cfg.clip, cfg.balance)
                else:
                    loss = loss + diffusion_dpo_loss(r, b.labels, cfg.beta, cfg.clip, generator)
                if cfg.kl:
                    loss = loss + cfg.kl * kl.mean()
                if deep is not None:
                    over = torch.relu(depth(estimate, b.obj_index) - deep[n]).mean()
                    loss = loss + cfg.depth_tether * over
                    excess.append(float(over.detach()))
                if cfg.pull:
                    pull = pull_distance(estimate, to)
                    loss = loss + cfg.pull * pull
                    pulls.append(float(pull.detach()))
                ratios.append(float(r.detach().abs().mean()))
                kls.append(float(kl.detach().mean()))
            loss = loss / len(batches)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(float(loss.detach()))
    last = len(batches) * n_steps  # the KL terms of the last pass
    return {
        "loss": sum(losses) / max(len(losses), 1),
        "pref_accuracy": preference_accuracy(model, tokens, batches[-1], refs[-1], cfg),
        "max_abs_log_ratio": max(ratios, default=0.0),
        "kl": sum(kls[-last:]) / max(len(kls[-last:]), 1),
        **({"pull": sum(pulls[-last:]) / max(len(pulls[-last:]), 1)} if cfg.pull else {}),
        **({"depth_excess_mm": sum(excess[-last:]) / max(len(excess[-last:]), 1)} if cfg.depth_tether else {}),
    }


def preference_accuracy(
    model: AdaptedModel, tokens, batch: Batch, refs: list[torch.Tensor], cfg: EvolveConfig
) -> float:
    """Share of (preferred, not preferred) pairs whose implicit reward (Σ_n log-ratio) ranks the preferred
    grasp higher, after the update (NaN without both kinds)."""
    model.eval()
    with torch.no_grad():
        reward = sum(
            transition_terms(
                model, tokens, batch.obj_index, batch.trajectory, batch.timesteps, n, cfg.target, refs[n]
            ).log_ratio
            for n in range(len(batch.timesteps) - 1)
        )
    pos, neg = reward[batch.labels > 0], reward[batch.labels < 0]
    return float((pos[:, None] > neg[None, :]).float().mean()) if len(pos) and len(neg) else float("nan")
