"""The held-out evaluation of each round: a sample the run never trains on, judged by an evaluator."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol

import torch

from evograsp.objects import GraspObject
from evograsp.sampling import GraspSampler


class Evaluator(Protocol):
    """Judges grasps of one object: ``{metric: (N,) per-grasp values}`` (e.g. ``suc6``, ``pen_mm``);
    each round logs the mean of every metric as ``eval_<metric>``."""

    def __call__(self, obj: GraspObject, poses: torch.Tensor) -> Mapping[str, torch.Tensor]: ...


def held_out(
    sampler: GraspSampler,
    objects: Sequence[GraspObject],
    evaluator: Evaluator,
    num: int,
    steps: int,
    guided: bool,
    seed: int,
    table: list[float] | None = None,
) -> dict:
    """``num`` grasps per object sampled with ``seed`` and judged: ``eval_<metric>`` = the mean of each
    per-grasp metric over all objects, and with several objects each one's means (``eval_objects``).
    ``table``: each object's table height (the sampling keeps the hand above it)."""
    with torch.no_grad():
        res = sampler.sample(list(objects), num, steps, guided, seed=seed, table=table)
    metrics: dict[str, list] = {}
    per_object = {}
    for k, obj in enumerate(objects):
        got = {
            key: torch.as_tensor(v, dtype=torch.float32).reshape(-1)
            for key, v in evaluator(obj, res.poses[res.obj_index == k]).items()
        }
        per_object[obj.name] = {key: float(v.mean()) for key, v in got.items()}
        for key, v in got.items():
            metrics.setdefault(key, []).append(v)
    out = {f"eval_{key}": float(torch.cat(v).mean()) for key, v in metrics.items()}
    if len(objects) > 1:  # one adapter on several objects: each object's means too
        out["eval_objects"] = per_object
    return out


def sim_evaluator(protocol=None, workers: int | None = None, table=None) -> Evaluator:
    """Held-out evaluator for :class:`~evograsp.hpo.evolve.Evolver`: the shake test's Suc.6 and Suc.1
    verdicts and Pen. (mm), under ``protocol`` (default: the current one); on ``table`` (a
    :class:`~evograsp.data.table.Table`) its tabletop variant (v3 → v3-table)."""
    from evograsp.sim import evaluate_object, get_protocol, tabletop_protocol

    protocol = get_protocol(protocol) if table is None else tabletop_protocol(protocol)

    def evaluate(obj: GraspObject, poses: torch.Tensor) -> dict:
        res = evaluate_object(obj, poses, protocol=protocol, workers=workers, progress=False, table=table)
        return {"suc6": res.suc6, "suc1": res.suc1, "pen_mm": res.pen_mm}

    return evaluate
