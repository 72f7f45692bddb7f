"""The pipelines benchmark: what the network gives raw beside what a user gets, in one run.

Four or five pipelines on the same objects with the same seeds, interleaved (object by object, each object's
pipelines in a rotated order, so that a change in the machine's load falls on all of them alike):

* the raw network: CM-4 guided, no projection, no over-sampling;
* the raw CM-1 (one step: nothing to guide);
* the default pipeline (the hand's, :func:`~evograsp.sampling.defaults.sampling_defaults`: CM-4 guided + the
  projection out of the object + best-of-3 over-sampling), what ``GraspSampler(model).sample`` and ``evograsp
  grasp --hand`` give;
* the teacher, DDPM-100 guided, raw;
* where the hand's default ranks its candidates by a critic, the default pipeline ranked by the contact gap
  instead (the same draws: what the critic adds).

Columns: Suc.6 and Pen. (mm) under the protocol, diversity (the judge's: the joints' spread over the
successful grasps, :meth:`~evograsp.sim.evaluate.EvaluationResult.summary`, averaged over the objects with
one), the time per object for the grasps asked (the sampler's own ``seconds``: the very call whose grasps
are judged, post-processing included, conditioning cached beforehand) and the speed against the teacher
measured in this run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evograsp.benchmarks.common import Table, machine, protocol_version, result_name, save_result
from evograsp.console import progress
from evograsp.models import GraspModel
from evograsp.objects import GraspObject
from evograsp.sampling import RAW_SAMPLING, SAMPLING, GraspSampler, SamplingConfig, sampling_defaults


@dataclass(frozen=True)
class Pipeline:
    name: str
    #: "cm" or "teacher": which of the benchmark's models samples
    model: str
    config: SamplingConfig


def default_pipelines(teacher_steps: int = 100, steps: int = SAMPLING.steps, hand: str | None = None) -> list[Pipeline]:
    """The four rows: raw CM-``steps`` guided, raw CM-1, the default pipeline (``hand``'s own defaults:
    :func:`~evograsp.sampling.defaults.sampling_defaults`), the raw teacher."""
    raw = RAW_SAMPLING.replace(steps=steps)
    one = RAW_SAMPLING.replace(steps=1, guided=False)  # one step adds no noise, so there is nothing to guide
    default = sampling_defaults(hand).replace(steps=steps)
    teacher = RAW_SAMPLING.replace(steps=teacher_steps)
    return [
        Pipeline(raw.label("CM"), "cm", raw),
        Pipeline(one.label("CM"), "cm", one),
        Pipeline(default.label("CM") + " (default)", "cm", default),
        Pipeline(teacher.label("teacher DDPM"), "teacher", teacher),
    ]


def measure(
    models: dict[str, GraspModel],
    rows: list[Pipeline],
    objects: list[GraspObject],
    num: int,
    seed: int = 0,
    workers: int | None = None,
    protocol=None,
    desc: str = "pipelines",
) -> list[dict]:
    """Every pipeline on every object (seed ``seed + k`` for object k, the same for each pipeline),
    interleaved; judged; one dict per pipeline. ``models``: a pipeline's ``model`` → the network (all of
    one hand, whose grasps they are judged as)."""
    from evograsp.errors import InputError
    from evograsp.hand import load_hand
    from evograsp.sim import evaluate_object

    hands = {m.config.hand for m in models.values()}
    if len(hands) != 1:
        raise InputError(f"the pipelines compare the models of one hand, got {', '.join(sorted(hands))}")
    (name,) = hands
    hand = load_hand(n_surface=512, hand=name)  # the samplers' guidance points, loaded once
    runs = {p.name: GraspSampler(models[p.model], p.config, hand=hand) for p in rows}
    for p in rows:  # warm-up: the timed calls below are steady-state
        runs[p.name].sample(objects[0], 2, steps=min(p.config.steps, 2), seed=seed)
    per = {p.name: {"results": [], "times": []} for p in rows}
    for k, obj in enumerate(progress(objects, desc=desc, unit="obj")):
        for j in range(len(rows)):
            p = rows[(j + k) % len(rows)]
            smp = runs[p.name]
            smp.objects([obj])  # conditioning (FPS/kNN) once per object, outside the timed call
            res = smp.sample(obj, num, seed=seed + k)
            per[p.name]["times"].append(res.seconds)
            per[p.name]["results"].append(
                evaluate_object(obj, res.poses, protocol=protocol, workers=workers, progress=False, hand=name)
            )
    out = []
    for p in rows:
        results, times = per[p.name]["results"], per[p.name]["times"]
        out.append(
            {
                "name": p.name,
                "model": p.model,
                "config": p.config.to_dict(),
                # what picked the kept grasps ("critic", "contact gap"; None: nothing was over-sampled)
                "ranking": runs[p.name].ranking_name if p.config.oversample > 1 else None,
                "suc6": float(np.concatenate([r.suc6 for r in results]).mean()),
                "suc1": float(np.concatenate([r.suc1 for r in results]).mean()),
                "pen_mm": float(np.concatenate([r.pen_mm for r in results]).mean()),
                "diversity": float(np.mean([r.summary()["diversity"] for r in results if r.suc6.any()] or [np.nan])),
                "time_per_object_s": float(np.mean(times)),
                "objects": {
                    o.name: {"suc6": float(r.suc6.mean()), "pen_mm": float(r.pen_mm.mean()), "time_s": t}
                    for o, r, t in zip(objects, results, times)
                },
            }
        )
    return out


def pipelines(
    teacher: str,
    cm: str,
    objects: list[GraspObject],
    out: Path,
    num: int = 32,
    seed: int = 0,
    workers: int | None = None,
    teacher_steps: int = 100,
    steps: int = SAMPLING.steps,
    protocol=None,
) -> dict:
    """Run :func:`default_pipelines` on ``objects``; writes ``pipelines.json`` and ``pipelines.md``
    (``pipelines_<hand>.*`` for another hand than the ShadowHand: :func:`~evograsp.benchmarks.common.result_name`)."""
    version = protocol_version(protocol)
    models = {"cm": GraspModel.from_pretrained(cm), "teacher": GraspModel.from_pretrained(teacher)}
    rows = default_pipelines(teacher_steps, steps, models["cm"].config.hand)
    default = rows[2].config
    if GraspSampler(models["cm"], default).ranking_name == "critic":
        # the default's own candidates kept by the contact gap instead: what the hand's critic adds, same run
        rows.append(Pipeline(default.label("CM") + ", contact-gap ranking", "cm", default.replace(ranking="contact")))
    results = measure(models, rows, objects, num, seed, workers, protocol)
    ref = next(r for r in results if r["model"] == "teacher")
    for r in results:
        r["speed_vs_teacher"] = ref["time_per_object_s"] / r["time_per_object_s"]
    data = {
        "benchmark": "pipelines",
        "protocol": version,
        "hand": models["cm"].config.hand,
        "models": {"cm": cm, "teacher": teacher},
        "objects": [o.name for o in objects],
        "num_objects": len(objects),
        "grasps_per_object": num,
        "seed": seed,
        "rows": results,
        "reference_row": ref["name"],
        "machine": machine(),
    }
    save_result(out, result_name("pipelines", data["hand"]), data, [table(data)])
    return data


def table(data: dict) -> Table:
    n = data["grasps_per_object"]
    title = (
        f"Pipelines — raw network, default post-processing and teacher on the same {data['num_objects']} objects "
        f"and seeds, protocol {data['protocol']}"
    )
    cols = ["pipeline", "Suc.6", "Pen. (mm)", "diversity", f"s / {n} grasps", "× teacher"]
    rows = [
        [r["name"], r["suc6"], r["pen_mm"], r["diversity"], r["time_per_object_s"], f"{r['speed_vs_teacher']:.1f}×"]
        for r in data["rows"]
    ]
    return Table(title, cols, rows)
