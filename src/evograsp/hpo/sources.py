"""What an evolution run learns from, as types: a preference source labels fresh samples; a batch
source (the labelling store) brings batches labelled elsewhere and runs one round per batch.

The concrete sources are in :mod:`evograsp.hpo.preferences` (sim, region, any function) and
:mod:`evograsp.store.preference` (human labels); these protocols are what the loop relies on.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import torch

from evograsp.hpo.preferences import Labels
from evograsp.objects import GraspObject
from evograsp.sampling import SampleResult

if TYPE_CHECKING:
    from evograsp.hpo.evolve import Evolver


class PreferenceSource(Protocol):
    """Labels grasps of one object: +1 preferred, −1 not, 0 left out (with, where it knows them, each
    grasp's success and its goal). ``name`` is recorded with the run's settings."""

    name: str

    def __call__(self, obj: GraspObject, poses: torch.Tensor) -> Labels: ...


@runtime_checkable
class BatchSource(Protocol):
    """Batches labelled outside the loop (a human in the labelling app): ``evolve`` runs one round of
    ``evolver`` per labelled, unused batch (at most ``limit``) and returns those rounds' records."""

    name: str

    def evolve(self, evolver: Evolver, limit: int | None = None) -> list[dict]: ...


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
