"""``evograsp bench``: every benchmark of the paper's result structure, full or ``--quick``.

Writes ``<out>/<name>.json`` + ``<name>.md`` (+ plots) per benchmark and ``<out>/results.md``
assembling them; docs/RESULTS.md is that file plus the commands, machine and the paper's numbers.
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
from evograsp.benchmarks import evolution_objects as object_sets  # run() has an option of that name
from evograsp.benchmarks.common import machine, models_hand, multidex_test_objects, portable, protocol_version
from evograsp.console import write_json
from evograsp.hpo.config import MODES, EvolveConfig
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
_D = EvolveConfig()  # the evolution benchmarks' defaults are the settings' own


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


def run(
    models: Models,
    out: Path,
    quick: bool = False,
    only: tuple[str, ...] = BENCHMARKS,
    root=None,
    dexgraspnet_root=None,
    workers: int | None = None,
    rounds: int | None = None,
    evolution_steps: int = _D.steps,
    evolution_seed: int = _D.seed,
    evolution_mode: str = MODES[0],
    evolution_target: str = _D.target,
    evolution_reference: str = _D.reference,
    evolution_kl: float = _D.kl,
    evolution_pull: float = _D.pull,
    evolution_pull_to: str = _D.pull_to,
    evolution_depth_weight: float = _D.depth_weight,
    evolution_anchor: float = _D.anchor,
    evolution_depth_tether: float = _D.depth_tether,
    evolution_lr_rule: str = _D.lr_rule,
    evolution_lr: float = _D.lr,
    evolution_lr_max: float = _D.lr_max,
    protocol: str | None = None,
    evolution_eval_every: int = _D.eval_every,
    evolution_seeds: tuple[int, ...] | None = None,
    evolution_objects: str = "evaluation",
    evolution_labels: str = _D.labels,
    evolution_top_k: int = _D.top_k,
    evolution_project: int = _D.project,
) -> dict:
    """``evolution_seeds``: the seeds of the evolution, degraded and region benchmarks (None: the one
    ``evolution_seed``); ``evolution_objects``: their object set
    (:data:`~evograsp.benchmarks.evolution_objects.OBJECT_SETS`; ``evaluation`` by default, ``tuning`` for
    choosing settings, ``multidex`` the six MultiDex test objects of the benchmarks before 2026-12-16)."""
    out = Path(out)
    # every benchmark compares models of one hand (refused here otherwise, before any runs) and says which
    hand = models_hand(models.teacher, models.cm, models.cm_plain, models.cm_degraded)
    sz = Sizes.of(quick)
    if rounds is not None:
        sz = replace(sz, rounds=rounds)
    objs = multidex_test_objects(root, sz.objects)
    if evolution_objects == "multidex":  # the benchmarks' set before 2026-12-16: the first MultiDex test objects
        evo_objs = objs[: min(EVOLUTION_OBJECTS, len(objs))]
    elif not set(only) & {"evolution", "degraded", "region"}:
        evo_objs = []  # loaded only for the benchmarks that evolve on them
    else:
        evo_objs = object_sets.evolution_objects(
            evolution_objects, root, dexgraspnet_root, limit=min(EVOLUTION_OBJECTS, sz.objects or EVOLUTION_OBJECTS)
        )
    seeds = list(evolution_seeds) if evolution_seeds else None
    evo_cfg = EvolveConfig(
        rounds=sz.rounds,
        num=sz.grasps,
        eval_num=sz.eval_grasps,
        steps=evolution_steps,
        seed=evolution_seed,
        target=evolution_target,
        reference=evolution_reference,
        kl=evolution_kl,
        pull=evolution_pull,
        pull_to=evolution_pull_to,
        depth_weight=evolution_depth_weight,
        anchor=evolution_anchor,
        depth_tether=evolution_depth_tether,
        lr_rule=evolution_lr_rule,
        lr=evolution_lr,
        lr_max=evolution_lr_max,
        eval_every=evolution_eval_every,
        labels=evolution_labels,
        top_k=evolution_top_k,
        project=evolution_project,
        mode=evolution_mode,
    )
    evo_kw = {"seeds": seeds, "object_set": evolution_objects}
    done, timings = {}, {}
    for name in only:
        t0 = time.perf_counter()
        if name in ("table1", "pipelines"):  # the teacher beside the consistency model, the same arguments
            run = generation.table1 if name == "table1" else pipelines.pipelines
            done[name] = run(
                models.teacher,
                models.cm,
                objs,
                out,
                sz.grasps,
                workers=workers,
                teacher_steps=sz.teacher_steps,
                protocol=protocol,
            )
        elif name == "table2" and models.cm_plain:
            done[name] = generation.table2(
                models.cm_plain, models.cm, objs, out, sz.grasps, workers=workers, protocol=protocol
            )
        elif name == "steps":
            done[name] = generation.steps_curve(models.cm, objs, out, sz.grasps, workers=workers, protocol=protocol)
        elif name == "evolution":
            done[name] = evolution_curve.evolution_curve(
                models.cm, evo_objs, out, evo_cfg, workers=workers, protocol=protocol, **evo_kw
            )
        elif name == "degraded" and models.cm_degraded:
            done[name] = evolution_curve.evolution_curve(
                models.cm_degraded,
                evo_objs,
                out,
                evo_cfg,
                name="degraded",
                workers=workers,
                protocol=protocol,
                **evo_kw,
            )
            # the original model's curve: this run's, a finished one of the same configuration in out, or run now
            base = (
                done.get("evolution")
                or evolution_curve.stored_curve(out, "evolution", evo_cfg, evo_objs, protocol, seeds, hand)
                or evolution_curve.evolution_curve(
                    models.cm,
                    evo_objs,
                    out,
                    evo_cfg,
                    workers=workers,
                    protocol=protocol,
                    **evo_kw,
                )
            )
            done[name] = degraded.compare_degraded(done[name], base, out)
        elif name == "region":
            done[name] = region.region_benchmark(
                models.cm,
                evo_objs[:2] if not quick else evo_objs[:1],
                out,
                evo_cfg,
                workers=workers,
                protocol=protocol,
                seeds=seeds,
            )
        elif name == "hyper":
            base = replace(evo_cfg, rounds=sz.hyper_rounds)
            done[name] = hyper.hyperparameter_table(
                models.cm,
                hyper_objects(objs, sz.hyper_objects, done, out),
                out,
                base,
                workers=workers,
                protocol=protocol,
            )
        elif name == "round_timing":
            done[name] = round_timing.round_timing(models.cm, objs[0], out, protocol=protocol)
        elif name == "cross_dataset" and dexgraspnet_root:
            done[name] = generation.cross_dataset(
                models.cm, dexgraspnet_root, out, sz.grasps, workers=workers, protocol=protocol
            )
        elif name == "generalization":
            done[name] = generalization.generalization(
                models.cm,
                models.teacher,
                out,
                sz.grasps,
                workers=workers,
                heldout=3 if quick else generalization.HELDOUT_PROCEDURAL,
                multidex=sz.objects,
                root=root,
                dexgraspnet_root=dexgraspnet_root,
                protocol=protocol,
                teacher_timed=1 if quick else generalization.TEACHER_TIMED,
            )
        timings[name] = time.perf_counter() - t0
    summary = {
        "protocol": protocol_version(protocol),
        "hand": hand,
        "quick": quick,
        "sizes": sz.__dict__,
        "models": portable(models.__dict__),
        "benchmarks": list(done),
        "seconds": timings,
        "machine": machine(),
    }
    runs = out / "runs.jsonl"  # one line per invocation: which benchmarks, how long, on what
    with runs.open("a") as f:
        f.write(dumps(summary) + "\n")
    write_json(out / "summary.json", summary)
    # results.md gathers every benchmark present in the folder, so ``--only`` runs add up
    assemble(out, list(BENCHMARKS))
    return summary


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
