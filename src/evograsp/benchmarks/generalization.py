"""The generalization benchmark: the shipped generator on objects outside its training data.

Object sets: the DexGraspNet sample (one mug at five scales), a seeded held-out procedural set (the
``heldout`` seed stream of :mod:`evograsp.objects.procedural`, which the data engine refuses), and the
10 MultiDex test objects. ``num`` grasps each with the default generation path (CM guided + the
projection out of the object), judged with the default protocol and, on the same grasps, with v1.
Speed: the generator's time per object beside the teacher's 100 guided steps, measured in this run.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from evograsp.benchmarks.common import Table, machine, models_hand, multidex_root, protocol_version, save_result
from evograsp.console import progress
from evograsp.data.format import GraspSet, ObjectRef
from evograsp.models import GraspModel
from evograsp.objects import load_object
from evograsp.paths import cache_dir, find_data
from evograsp.sampling import DEFAULT_OVERSAMPLE, DEFAULT_PROJECT_STEPS, GraspSampler

HELDOUT_PROCEDURAL = 20
#: objects the teacher is timed on (timing only: 100 guided steps cost about a minute an object)
TEACHER_TIMED = 2
TARGETS = {
    "unseen_suc6": 0.75,
    "unseen_pen_mm": 3.0,
    "multidex_suc6": 0.85,
    "diversity_vs_gt": 0.8,
    "time_per_32_s": 0.5,
    "speedup_vs_teacher": 30.0,
}


def object_sets(root=None, dexgraspnet_root=None, heldout: int = HELDOUT_PROCEDURAL, multidex: int | None = None):
    """name → (object refs, ground-truth grasps or None); a set whose data is absent is left out."""
    from evograsp.data import load_dataset
    from evograsp.synth.sources import procedural_objects

    sets: dict[str, tuple[list[ObjectRef], GraspSet | None]] = {}
    dgn = Path(dexgraspnet_root) if dexgraspnet_root else find_data("dexgraspnet_sample")
    if dgn is not None:
        gs = load_dataset("dexgraspnet", dgn)
        sets["dexgraspnet"] = (list(gs.objects), gs)
    procs = procedural_objects("heldout", heldout, cache_dir("procedural"))
    sets["procedural-heldout"] = ([ObjectRef(o.name, o.mesh, o.scale) for o in procs], None)
    try:
        md = load_dataset("multidex", multidex_root(root), split="test")
    except Exception as e:
        print(f"generalization: MultiDex test set left out ({e})")
    else:
        refs = md.objects[:multidex]
        keep = torch.isin(md.object_index, torch.arange(len(refs)))
        sets["multidex-test"] = (refs, md.subset(torch.nonzero(keep).flatten()))
    return sets


def _set_row(summary: dict, times: list[float] | None) -> dict:
    per_obj = summary["objects"]
    return {
        "suc6": summary["suc6"],
        "suc1": summary["suc1"],
        "pen_mm": summary["pen_mm"],
        "max_penetration_mm": summary["max_penetration_mm"],
        "admissible": summary["admissible"],
        "diversity": summary["diversity"],
        "objects_suc6": {k: v["suc6"] for k, v in per_obj.items()},
        "time_per_object_s": float(np.mean(times)) if times else float("nan"),
    }


def generalization(
    cm: str,
    teacher: str,
    out: Path,
    num: int = 32,
    seed: int = 0,
    workers: int | None = None,
    steps: int = 4,
    project: int = DEFAULT_PROJECT_STEPS,
    oversample: int = DEFAULT_OVERSAMPLE,
    heldout: int = HELDOUT_PROCEDURAL,
    multidex: int | None = None,
    root=None,
    dexgraspnet_root=None,
    protocol=None,
    teacher_timed: int = TEACHER_TIMED,
    teacher_steps: int = 100,
) -> dict:
    from evograsp.sim import evaluate_set

    version = protocol_version(protocol)
    # the grasps judged by the protocol asked for, and by v2 and v1 beside it (their keys: the versions)
    judges = list(dict.fromkeys([version, "v2", "v1"]))
    hand = models_hand(cm, teacher)  # the generator's grasps are judged as its hand's
    sets = object_sets(root, dexgraspnet_root, heldout, multidex)
    sampler = GraspSampler(GraspModel.from_pretrained(cm), project_steps=project, oversample=oversample)
    results, all_objects = {}, []
    for set_name, (refs, gt) in sets.items():
        objs = [load_object(r.mesh, r.scale, name=r.name) for r in refs]
        all_objects += objs
        sampler.sample(objs[0], 2, steps=min(steps, 2), seed=seed)  # warm-up
        poses, index, times = [], [], []
        for k, obj in enumerate(progress(objs, desc=f"generalization {set_name}", unit="obj")):
            sampler.objects([obj])  # conditioning once per object, outside the timed call
            t0 = time.perf_counter()
            res = sampler.sample(obj, num, steps=steps, guided=True, seed=seed + k)
            times.append(time.perf_counter() - t0)
            poses.append(res.poses)
            index.append(torch.full((num,), k, dtype=torch.long))
        grasps = GraspSet(torch.cat(poses), torch.cat(index), list(refs), hand=hand)
        row = {"objects": [r.name for r in refs]}
        for label in judges:
            proto = protocol if label == version else label
            s = evaluate_set(grasps, protocol=proto, workers=workers, progress=False).summary()
            row[label] = _set_row(s, times)
        if gt is not None:
            s = evaluate_set(gt.first_per_object(num), protocol=protocol, workers=workers, progress=False).summary()
            row["ground_truth"] = _set_row(s, None)
        results[set_name] = row
    timing = _teacher_timing(teacher, all_objects[:teacher_timed], num, teacher_steps, seed)
    timing["cm_time_per_object_s"] = float(np.mean([r[version]["time_per_object_s"] for r in results.values()]))
    timing["speedup"] = timing["teacher_time_per_object_s"] / timing["cm_time_per_object_s"]
    data = {
        "benchmark": "generalization",
        "protocol": version,
        "judges": judges,
        "model": cm,
        "hand": hand,
        "config": {
            "num": num,
            "steps": steps,
            "project": project,
            "oversample": oversample,
            "seed": seed,
            "heldout": heldout,
        },
        "sets": results,
        "unseen": _unseen(results, judges),
        "timing": timing,
        "targets": TARGETS,
        "machine": machine(),
    }
    save_result(out, "generalization", data, tables(data))
    return data


def _teacher_timing(teacher: str, objs, num: int, steps: int, seed: int) -> dict:
    """The teacher's guided sampling time per object (no judging: it is the speed reference)."""
    sampler = GraspSampler.raw(GraspModel.from_pretrained(teacher))
    times = []
    for k, obj in enumerate(objs):
        sampler.objects([obj])
        t0 = time.perf_counter()
        sampler.sample(obj, num, steps=steps, guided=True, seed=seed + k)
        times.append(time.perf_counter() - t0)
    return {"teacher_steps": steps, "teacher_objects": len(objs), "teacher_time_per_object_s": float(np.mean(times))}


def _unseen(results: dict, judges: list[str]) -> dict:
    """Means over the sets outside training (every set but MultiDex test), set by set."""
    names = [n for n in results if n != "multidex-test"]
    out = {"sets": names}
    for label in judges:
        out[label] = {k: float(np.mean([results[n][label][k] for n in names])) for k in ("suc6", "suc1", "pen_mm")}
    return out


def tables(data: dict) -> list[Table]:
    rows = []
    judges = data.get("judges", ["v2", "v1"])  # results written before v3 judged by these two
    for name, r in data["sets"].items():
        for label in judges:
            x = r[label]
            rows.append(
                [
                    name,
                    label,
                    x["suc6"],
                    x["suc1"],
                    x["pen_mm"],
                    x["admissible"],
                    x["diversity"],
                    x["time_per_object_s"],
                ]
            )
        if "ground_truth" in r:
            x = r["ground_truth"]
            rows.append(
                [
                    name,
                    f"dataset grasps ({data['protocol']})",
                    x["suc6"],
                    x["suc1"],
                    x["pen_mm"],
                    x["admissible"],
                    x["diversity"],
                    "—",
                ]
            )
    u = data["unseen"]
    for label in judges:
        rows.append(
            ["unseen (mean of sets)", label, u[label]["suc6"], u[label]["suc1"], u[label]["pen_mm"], "", "", ""]
        )
    cfg, t = data["config"], data["timing"]
    k = cfg.get("oversample", 1)  # results written before the option had none
    generator = f"CM-{cfg['steps']} guided + project {cfg['project']}" + (f", best of {k}×" if k > 1 else "")
    title = (
        f"Generalization: {generator}, {cfg['num']} grasps per object, "
        f"protocol {data['protocol']} ({', '.join(j for j in judges if j != data['protocol'])} on the same grasps)"
    )
    speed = Table(
        f"Speed: {cfg['num']} grasps per object, this run",
        ["generator", "time / object (s)", "speed-up"],
        [
            [f"teacher DDPM-{t['teacher_steps']} guided", t["teacher_time_per_object_s"], "1×"],
            [generator, t["cm_time_per_object_s"], f"{t['speedup']:.1f}×"],
        ],
    )
    cols = ["set", "judge", "Suc.6", "Suc.1", "Pen. (mm)", "admissible", "diversity", "time / object (s)"]
    return [Table(title, cols, rows), speed]
