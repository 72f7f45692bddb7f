"""Evolving a set of objects: which objects share an adapter, where each run's folder is, and running them.

``EvolveConfig.mode`` groups the objects: ``per-object`` gives each object its own adapter (and run
folder), ``dataset`` one adapter on all of them. The folders: ``out`` itself for a single run, else
``out/<object>`` per object; with ``nested`` (the benchmarks, which keep several runs side by side)
every run has a sub-folder, ``out/<object>`` or ``out/dataset`` for the shared one.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from evograsp.console import progress
from evograsp.evolution.config import EvolveConfig
from evograsp.evolution.evaluation import Evaluator
from evograsp.evolution.evolve import Evolver
from evograsp.evolution.feedback import BatchSource, PreferenceSource
from evograsp.objects import GraspObject

#: the run folder of the one adapter of a dataset-mode run, with ``nested``
DATASET_RUN = "dataset"


@dataclass(frozen=True)
class RunPlan:
    """One adapter's run: its objects and its folder."""

    objects: tuple[GraspObject, ...]
    folder: Path

    @property
    def name(self) -> str:
        return ", ".join(o.name for o in self.objects)


@dataclass(frozen=True)
class RunResult:
    """A finished run: with a preference source its whole log (round 0 first); with a batch source the
    records of the rounds learnt now (none when the store held nothing new)."""

    plan: RunPlan
    records: list[dict]


def plan_runs(objects: Sequence[GraspObject], mode: str, out: str | Path, nested: bool = False) -> list[RunPlan]:
    """The runs that evolve ``objects`` in ``mode`` (one of :data:`~evograsp.evolution.config.MODES`,
    checked by :class:`~evograsp.evolution.config.EvolveConfig`)."""
    out = Path(out)
    per_object = mode == "per-object"
    groups = [(o,) for o in objects] if per_object else [tuple(objects)]
    if len(groups) == 1 and not nested:
        return [RunPlan(groups[0], out)]
    return [RunPlan(g, out / (g[0].name if per_object else DATASET_RUN)) for g in groups]


def evolve_runs(
    base: str | Path,
    plans: Sequence[RunPlan],
    cfg: EvolveConfig,
    source_for: Callable[[RunPlan], PreferenceSource | BatchSource],
    evaluator_for: Callable[[RunPlan], Evaluator | None] = lambda plan: None,
    fresh: bool = False,
    desc: str = "evolving objects",
) -> list[RunResult]:
    """Run every plan from the model at ``base`` (``fresh``: delete its folder first, else resume it).

    A preference source runs rounds up to ``cfg.rounds`` and plots them; a batch source (the label
    store) learns one round per labelled, unused batch, at most ``cfg.rounds`` of them.
    """
    results = []
    for plan in progress(plans, desc=desc, unit="run") if len(plans) > 1 else plans:
        if fresh and plan.folder.exists():
            shutil.rmtree(plan.folder)
        source = source_for(plan)
        evolver = Evolver(base, list(plan.objects), source, cfg, plan.folder, evaluator_for(plan))
        if isinstance(source, BatchSource):
            records = evolver.learn_from(source, limit=cfg.rounds)
            if records:
                evolver.plot()
        else:
            records = evolver.run()
        results.append(RunResult(plan, records))
    return results
