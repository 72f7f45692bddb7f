"""The held-out evaluation of each round: a sample the run never trains on, judged by an evaluator."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import torch

from evograsp.evolution.hands import bound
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


@dataclass(frozen=True)
class SimEvaluator:
    """The shake test as a held-out :class:`Evaluator` (made by :func:`sim_evaluator`): Suc.6, Suc.1 and
    Pen. (mm) of ``hand``'s grasps (None: the model's, bound by the Evolver, :meth:`for_hand`; used alone,
    the default hand)."""

    protocol: object
    workers: int | None = None
    table: object = None
    hand: str | None = None

    def for_hand(self, hand) -> SimEvaluator:
        """This evaluator judging ``hand``'s grasps (refused if it was made for another hand's)."""
        return bound(self, hand, "the held-out evaluator")

    def __call__(self, obj: GraspObject, poses: torch.Tensor) -> dict:
        from evograsp.hand import DEFAULT_HAND
        from evograsp.sim import evaluate_object

        res = evaluate_object(
            obj,
            poses,
            protocol=self.protocol,
            workers=self.workers,
            progress=False,
            table=self.table,
            hand=self.hand or DEFAULT_HAND,
        )
        return {"suc6": res.suc6, "suc1": res.suc1, "pen_mm": res.pen_mm}


def sim_evaluator(protocol=None, workers: int | None = None, table=None, hand=None) -> SimEvaluator:
    """Held-out evaluator for :class:`~evograsp.evolution.evolve.Evolver`: the shake test's Suc.6 and Suc.1
    verdicts and Pen. (mm), under ``protocol`` (default: the current one); on ``table`` (a
    :class:`~evograsp.data.table.Table`) its tabletop variant (v3 → v3-table). ``hand``: whose grasps it
    judges (None: the model's, bound by the Evolver)."""
    from evograsp.hand import get_hand
    from evograsp.sim import get_protocol, tabletop_protocol

    protocol = get_protocol(protocol) if table is None else tabletop_protocol(protocol)
    return SimEvaluator(protocol, workers, table, None if hand is None else get_hand(hand).name)
