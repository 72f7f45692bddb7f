"""``evograsp bench``: every benchmark of the paper's result structure, full or ``--quick``.

Writes ``<out>/<name>.json`` + ``<name>.md`` (+ plots) per benchmark and ``<out>/results.md``
assembling them; docs/RESULTS.md is generated from the folder's JSON by :mod:`evograsp.benchmarks.report`
(``evograsp bench --report docs/RESULTS.md``).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

from evograsp.benchmarks import (
    degraded,
    evolution_curve,
    generalization,
    generation,
    hyper,
    pipelines,
    region,
    round_timing,
)
from evograsp.benchmarks import evolution_objects as object_sets  # a function of that name is here
from evograsp.benchmarks.common import (
    machine,
    models_hand,
    multidex_test_objects,
    portable,
    protocol_version,
    result_name,
)
from evograsp.console import write_json
from evograsp.evolution.config import EvolveConfig
from evograsp.jsonio import dumps

BENCHMARKS = (
    "table1",
    "pipelines",
    "table2",
    "steps",
    "evolution",
    "degraded",
    "region",
    "hyper",
    "round_timing",
    "cross_dataset",
    "generalization",
)
#: the paper's Fig. 3 / Fig. 6 use 6 MultiDex test objects
EVOLUTION_OBJECTS = 6


@dataclass(frozen=True)
class Models:
    teacher: str
    cm: str
    cm_plain: str | None = None  # distilled without physics (Table 2)
    cm_degraded: str | None = None  # distilled from a teacher trained on noisy poses (Fig. 6)


@dataclass(frozen=True)
class Sizes:
    objects: int | None  # None = all 10 test objects
    grasps: int
    rounds: int
    hyper_objects: int
    hyper_rounds: int
    #: held-out grasps per object and round of the evolution benchmarks (the same seeds every round)
    eval_grasps: int = 64
    teacher_steps: int = 100

    @staticmethod
    def of(quick: bool) -> Sizes:
        return (
            Sizes(objects=3, grasps=8, rounds=2, hyper_objects=1, hyper_rounds=1, eval_grasps=8)
            if quick
            else Sizes(objects=None, grasps=32, rounds=10, hyper_objects=2, hyper_rounds=3)
        )


@dataclass(frozen=True)
class _Run:
    """What every benchmark of one invocation shares: its models, objects, sizes and evolution settings."""

    models: Models
    out: Path
    cfg: EvolveConfig  # the evolution benchmarks' settings, with this run's rounds, grasps and held-out grasps
    sz: Sizes
    objs: list
    evo_objs: list
    hand: str
    quick: bool
    workers: int | None
    protocol: str | None
    root: Path | None
    dexgraspnet_root: Path | None
    seeds: list[int] | None
    object_set: str

    @property
    def evo_kw(self) -> dict:
        return {"workers": self.workers, "protocol": self.protocol, "seeds": self.seeds, "object_set": self.object_set}


def run(
    models: Models,
    out: Path,
    cfg: EvolveConfig | None = None,
    quick: bool = False,
    only: tuple[str, ...] = BENCHMARKS,
    root=None,
    dexgraspnet_root=None,
    workers: int | None = None,
    rounds: int | None = None,
    protocol: str | None = None,
    evolution_seeds: tuple[int, ...] | None = None,
    evolution_objects: str = "evaluation",
) -> dict:
    """Run the benchmarks ``only`` into ``out`` and assemble ``results.md``. ``cfg``: the evolution
    benchmarks' settings (:class:`~evograsp.evolution.config.EvolveConfig`; its mode, labels, top k, … reach
    every one of them) but for its rounds, grasps and held-out grasps, which are the run's :class:`Sizes`
    (``rounds``: the rounds instead); ``evolution_seeds``: the seeds of the evolution, degraded and region
    benchmarks (None: ``cfg.seed``); ``evolution_objects``: their object set
    (:data:`~evograsp.benchmarks.evolution_objects.OBJECT_SETS`; ``evaluation`` by default, ``tuning`` for
    choosing settings, ``multidex`` the six MultiDex test objects of the benchmarks before 2026-12-16)."""
    out = Path(out)
    # every benchmark compares models of one hand (refused here otherwise, before any runs) and says which
    hand = models_hand(models.teacher, models.cm, models.cm_plain, models.cm_degraded)
    sz = Sizes.of(quick)
    if rounds is not None:
        sz = replace(sz, rounds=rounds)
    objs = multidex_test_objects(root, sz.objects)
    ctx = _Run(
        models=models,
        out=out,
        cfg=replace(cfg or EvolveConfig(), rounds=sz.rounds, num=sz.grasps, eval_num=sz.eval_grasps),
        sz=sz,
        objs=objs,
        evo_objs=_evolution_objects(evolution_objects, objs, only, root, dexgraspnet_root, sz),
        hand=hand,
        quick=quick,
        workers=workers,
        protocol=protocol,
        root=root,
        dexgraspnet_root=dexgraspnet_root,
        seeds=list(evolution_seeds) if evolution_seeds else None,
        object_set=evolution_objects,
    )
    done, timings = {}, {}
    for name in only:
        t0 = time.perf_counter()
        result = _RUNNERS[name](ctx, done)
        if result is not None:  # None: its model or data is missing
            done[name] = result
        timings[name] = time.perf_counter() - t0
    return _summarise(ctx, done, timings)


def _evolution_objects(object_set: str, objs: list, only, root, dexgraspnet_root, sz: Sizes) -> list:
    """The objects of the benchmarks that evolve (evolution, degraded, region): ``object_set``'s."""
    if object_set == "multidex":  # the benchmarks' set before 2026-12-16: the first MultiDex test objects
        return objs[: min(EVOLUTION_OBJECTS, len(objs))]
    if not set(only) & {"evolution", "degraded", "region"}:
        return []  # loaded only for the benchmarks that evolve on them
    limit = min(EVOLUTION_OBJECTS, sz.objects or EVOLUTION_OBJECTS)
    return object_sets.evolution_objects(object_set, root, dexgraspnet_root, limit=limit)


def _summarise(ctx: _Run, done: dict, timings: dict) -> dict:
    """summary.json, a line of runs.jsonl, and results.md of every benchmark in the folder."""
    summary = {
        "protocol": protocol_version(ctx.protocol),
        "hand": ctx.hand,
        "quick": ctx.quick,
        "sizes": ctx.sz.__dict__,
        "models": portable(ctx.models.__dict__),
        "benchmarks": list(done),
        "seconds": timings,
        "machine": machine(),
    }
    runs = ctx.out / "runs.jsonl"  # one line per invocation: which benchmarks, how long, on what
    with runs.open("a") as f:
        f.write(dumps(summary) + "\n")
    write_json(ctx.out / "summary.json", summary)
    # results.md gathers every benchmark present in the folder, so ``--only`` runs add up
    assemble(ctx.out, list(BENCHMARKS))
    return summary


# one function a benchmark: (the run, the results so far) → its result, None when its model or data is missing


def _table1(c: _Run, done: dict) -> dict:
    m, sz = c.models, c.sz
    kw = {"workers": c.workers, "teacher_steps": sz.teacher_steps, "protocol": c.protocol}
    return generation.table1(m.teacher, m.cm, c.objs, c.out, sz.grasps, **kw)


def _pipelines(c: _Run, done: dict) -> dict:
    m, sz = c.models, c.sz
    kw = {"workers": c.workers, "teacher_steps": sz.teacher_steps, "protocol": c.protocol}
    return pipelines.pipelines(m.teacher, m.cm, c.objs, c.out, sz.grasps, **kw)


def _table2(c: _Run, done: dict) -> dict | None:
    if not c.models.cm_plain:
        return None
    kw = {"workers": c.workers, "protocol": c.protocol}
    return generation.table2(c.models.cm_plain, c.models.cm, c.objs, c.out, c.sz.grasps, **kw)


def _steps(c: _Run, done: dict) -> dict:
    return generation.steps_curve(c.models.cm, c.objs, c.out, c.sz.grasps, workers=c.workers, protocol=c.protocol)


def _evolution(c: _Run, done: dict) -> dict:
    name = result_name("evolution", c.hand)  # evolution_<hand>.json beside the ShadowHand's
    return evolution_curve.evolution_curve(c.models.cm, c.evo_objs, c.out, c.cfg, name=name, **c.evo_kw)


def _degraded(c: _Run, done: dict) -> dict | None:
    if not c.models.cm_degraded:
        return None
    curve = evolution_curve.evolution_curve(c.models.cm_degraded, c.evo_objs, c.out, c.cfg, name="degraded", **c.evo_kw)
    # the original model's curve: this run's, a finished one of the same configuration in out, or run now
    base = (
        done.get("evolution")
        or evolution_curve.stored_curve(
            c.out, result_name("evolution", c.hand), c.cfg, c.evo_objs, c.protocol, c.seeds, c.hand
        )
        or _evolution(c, done)
    )
    return degraded.compare_degraded(curve, base, c.out)


def _region(c: _Run, done: dict) -> dict:
    objs = c.evo_objs[:2] if not c.quick else c.evo_objs[:1]
    kw = {"workers": c.workers, "protocol": c.protocol, "seeds": c.seeds}
    return region.region_benchmark(c.models.cm, objs, c.out, c.cfg, **kw)


def _hyper(c: _Run, done: dict) -> dict:
    objs = hyper_objects(c.objs, c.sz.hyper_objects, done, c.out)
    base = replace(c.cfg, rounds=c.sz.hyper_rounds)
    return hyper.hyperparameter_table(c.models.cm, objs, c.out, base, workers=c.workers, protocol=c.protocol)


def _round_timing(c: _Run, done: dict) -> dict:
    return round_timing.round_timing(c.models.cm, c.objs[0], c.out, protocol=c.protocol)


def _cross_dataset(c: _Run, done: dict) -> dict | None:
    if not c.dexgraspnet_root:
        return None
    kw = {"workers": c.workers, "protocol": c.protocol}
    return generation.cross_dataset(c.models.cm, c.dexgraspnet_root, c.out, c.sz.grasps, **kw)


def _generalization(c: _Run, done: dict) -> dict:
    return generalization.generalization(
        c.models.cm,
        c.models.teacher,
        c.out,
        c.sz.grasps,
        workers=c.workers,
        heldout=3 if c.quick else generalization.HELDOUT_PROCEDURAL,
        multidex=c.sz.objects,
        root=c.root,
        dexgraspnet_root=c.dexgraspnet_root,
        protocol=c.protocol,
        teacher_timed=1 if c.quick else generalization.TEACHER_TIMED,
    )


_RUNNERS = {
    "table1": _table1,
    "pipelines": _pipelines,
    "table2": _table2,
    "steps": _steps,
    "evolution": _evolution,
    "degraded": _degraded,
    "region": _region,
    "hyper": _hyper,
    "round_timing": _round_timing,
    "cross_dataset": _cross_dataset,
    "generalization": _generalization,
}
assert tuple(_RUNNERS) == BENCHMARKS


def hyper_objects(objs: list, n: int, done: dict, out: Path) -> list:
    """The ``n`` objects with the most room to improve: the lowest round-0 held-out Suc.6 of the
    evolution benchmark (this run's, else the one in ``out``); the first ``n`` when there is none
    (an object the model already grasps every time can only get worse)."""
    evo = done.get("evolution")
    if evo is None and (Path(out) / "evolution.json").exists():
        evo = json.loads((Path(out) / "evolution.json").read_text())
    if not evo:
        return objs[:n]
    start = {o: log[0]["eval_suc6"] for o, log in evo["per_object"].items() if log}
    ranked = sorted((o for o in objs if o.name in start), key=lambda o: start[o.name])
    return ranked[:n] or objs[:n]


def assemble(out: Path, names: list[str]) -> Path:
    """Concatenate the markdown tables (and plot links) of those of ``names`` present in ``out``
    into ``<out>/results.md``."""
    parts = []
    md_name = {"steps": "steps_curve", "hyper": "hyperparameters"}
    for n in names:
        md = out / f"{md_name.get(n, n)}.md"
        if md.exists():
            parts.append(md.read_text().strip())
        for png in (f"{md_name.get(n, n)}.png",) + (("degraded_vs_original.png",) if n == "degraded" else ()):
            if (out / png).exists():
                parts.append(f"![{n}]({png})")
    path = out / "results.md"
    path.write_text("\n\n".join(parts) + "\n")
    return path
