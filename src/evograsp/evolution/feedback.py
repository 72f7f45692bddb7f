"""What an evolution run learns from, as types: a preference source labels fresh samples; a batch
source (the labelling store) brings batches labelled elsewhere, one :class:`LabelledBatch` per round.

The concrete sources are in :mod:`evograsp.evolution.preferences` (sim, region, any function) and
:mod:`evograsp.evolution.human` (human labels from the store); these protocols are what the loop
(:class:`~evograsp.evolution.evolve.Evolver`) relies on. A source never drives the loop: the loop asks it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import torch

from evograsp.evolution.labels import Labels
from evograsp.objects import GraspObject
from evograsp.sampling import SampleResult


def _nothing(*args) -> None:
    return None


@dataclass
class LabelledBatch:
    """One round's worth of labels from a batch source: the ``sample`` and its ``labels`` as
    :meth:`~evograsp.evolution.evolve.Evolver.learn` takes them, ``tags`` for the round's record (where the batch
    came from), and what the source is told afterwards: ``learnt(round, record)`` once the round is saved,
    ``failed()`` if it was not."""

    sample: SampleResult
    labels: Labels
    tags: dict = field(default_factory=dict)
    learnt: Callable[[int, dict], None] = _nothing
    failed: Callable[[], None] = _nothing


class PreferenceSource(Protocol):
    """Labels grasps of one object: +1 preferred, −1 not, 0 left out (with, where it knows them, each
    grasp's success and its goal). ``name`` is recorded with the run's settings."""

    name: str

    def __call__(self, obj: GraspObject, poses: torch.Tensor) -> Labels: ...


@runtime_checkable
class BatchSource(Protocol):
    """Batches labelled outside the loop (a human in the labelling app): ``batches`` yields the labelled,
    unused batches of ``objects`` sampled from the model at ``base_path`` (at most ``limit``), one at a time:
    the next one only once the loop has learnt (or failed on) the last."""

    name: str

    def batches(
        self, objects: Sequence[GraspObject], base_path: str | Path, run_dir: str | Path, limit: int | None = None
    ) -> Iterator[LabelledBatch]: ...


def label_sample(source: PreferenceSource, objects: Sequence[GraspObject], res: SampleResult) -> Labels:
    """Labels of a sample of several objects from ``source``, object by object, joined in sample order;
    ``success``, ``goal`` and each per-grasp ``info`` array (penetration, score, touching, …) only where
    the source gives them for every object."""
    labels, success, goals, infos, where = [], [], [], [], []
    for k, obj in enumerate(objects):
        where.append(torch.nonzero(res.obj_index == k).flatten())
        n = len(where[-1])
        lab = source(obj, res.poses[where[-1]])
        labels.append(lab.labels)
        if lab.success is not None:
            success.append(lab.success)
        if lab.goal is not None:
            goals.append(lab.goal)
        infos.append({key: v for key, v in lab.info.items() if isinstance(v, torch.Tensor) and v.shape[:1] == (n,)})
    # object by object → sample order
    order = torch.empty(len(res.obj_index), dtype=torch.long)
    order[torch.cat(where)] = torch.arange(len(order))

    def joined(parts: list[torch.Tensor]) -> torch.Tensor:
        return torch.cat(parts)[order]

    def every(parts: list[torch.Tensor]) -> torch.Tensor | None:
        return joined(parts) if len(parts) == len(objects) else None

    shared = set.intersection(*(set(i) for i in infos)) if infos else set()
    info = {key: joined([i[key] for i in infos]) for key in sorted(shared)}
    return Labels(joined(labels), every(success), info, every(goals))
