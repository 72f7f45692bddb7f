"""Generation benchmarks: the paper's Table 1 (MultiDex column + time), Table 2 (ablation) and
Fig. 7 (steps vs success and time), on the MultiDex test objects × 32 grasps, under the default
protocol unless one is given (``protocol=``; ``evograsp bench --protocol``)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evograsp.benchmarks.common import Table, machine, models_hand, protocol_version, save_result
from evograsp.benchmarks.plots import plot_methods
from evograsp.console import progress
from evograsp.models import GraspModel
from evograsp.objects import GraspObject
from evograsp.plotting import pyplot, save_figure
from evograsp.sampling import DEFAULT_PROJECT_STEPS as P
from evograsp.sampling import GraspSampler


@dataclass(frozen=True)
class Row:
    name: str
    model: str
    steps: int
    guided: bool
    refine: int = 0  # physics descent steps after guided sampling (0: the anchors' rule only)
    project: int = 0  # steps of the projection out of the object that ends sampling


def measure_row(row: Row, objects: list[GraspObject], num: int, seed: int, workers: int | None, protocol=None) -> dict:
    """Sample ``num`` grasps per object (timed, one object at a time), judge them (as the grasps of the
    row's model's hand), aggregate."""
    from evograsp.sim import evaluate_object

    # the row's pipeline exactly: the raw network plus only the post-processing the row names
    model = GraspModel.from_pretrained(row.model)
    hand = model.config.hand
    sampler = GraspSampler.raw(model, refine_steps=row.refine, project_steps=row.project)
    sampler.sample(objects[0], 2, steps=min(row.steps, 2), guided=row.guided, seed=seed)  # warm-up
    times, results = [], []
    for k, obj in enumerate(objects):
        sampler.objects([obj])  # conditioning (FPS/kNN) once per object, outside the timed call
        t0 = time.perf_counter()
        res = sampler.sample(obj, num, steps=row.steps, guided=row.guided, seed=seed + k)
        times.append(time.perf_counter() - t0)
        results.append(evaluate_object(obj, res.poses, protocol=protocol, workers=workers, progress=False, hand=hand))
    suc6 = np.concatenate([r.suc6 for r in results])
    per_obj = {
        o.name: {
            "suc6": float(r.suc6.mean()),
            "suc1": float(r.suc1.mean()),
            "pen_mm": float(r.pen_mm.mean()),
            "time_s": t,
        }
        for o, r, t in zip(objects, results, times)
    }
    return {
        "name": row.name,
        "model": row.model,
        "hand": hand,
        "steps": row.steps,
        "guided": row.guided,
        "refine": row.refine,
        "project": row.project,
        "suc6": float(suc6.mean()),
        "suc1": float(np.concatenate([r.suc1 for r in results]).mean()),
        "pen_mm": float(np.concatenate([r.pen_mm for r in results]).mean()),
        "diversity": float(np.mean([r.summary()["diversity"] for r in results if r.suc6.any()] or [np.nan])),
        "time_per_object_s": float(np.mean(times)),
        "objects": per_obj,
    }


def run_rows(
    rows: list[Row], objects, num: int, seed: int, workers: int | None, desc: str, protocol=None
) -> list[dict]:
    return [measure_row(r, objects, num, seed, workers, protocol) for r in progress(rows, desc=desc, unit="row")]


def table1_rows(teacher: str, cm: str, teacher_steps: int = 100) -> list[Row]:
    rows = [
        Row(f"teacher DDPM-{teacher_steps} guided", teacher, teacher_steps, True),
        Row(f"teacher DDPM-{teacher_steps} unguided", teacher, teacher_steps, False),
    ]
    for guided in (True, False):
        rows += [Row(f"CM-{k} {'guided' if guided else 'unguided'}", cm, k, guided) for k in (1, 2, 4, 8)]
    # beyond the anchors: guided sampling followed by a short physics descent (`evograsp grasp`'s default)
    rows += [Row(f"CM-{k} guided + project {P}", cm, k, True, project=P) for k in (4, 8)]
    return rows


def _table(title: str, results: list[dict], ref: str | None) -> Table:
    t_ref = next((r["time_per_object_s"] for r in results if r["name"] == ref), None)
    cols = ["method", "Suc.6", "Suc.1", "Pen. (mm)", "diversity", "time / object (s)"] + (["speed-up"] if t_ref else [])
    rows = []
    for r in results:
        row = [r["name"], r["suc6"], r["suc1"], r["pen_mm"], r["diversity"], r["time_per_object_s"]]
        if t_ref:
            row.append(f"{t_ref / r['time_per_object_s']:.1f}×")
        rows.append(row)
    return Table(title, cols, rows)


def table1(
    teacher: str,
    cm: str,
    objects,
    out: Path,
    num: int = 32,
    seed: int = 0,
    workers=None,
    teacher_steps=100,
    protocol=None,
) -> dict:
    version = protocol_version(protocol)
    hand = models_hand(teacher, cm)
    results = run_rows(table1_rows(teacher, cm, teacher_steps), objects, num, seed, workers, "table 1", protocol)
    ref = results[0]["name"]
    data = {
        "benchmark": "table1",
        "protocol": version,
        "hand": hand,
        "num_objects": len(objects),
        "grasps_per_object": num,
        "rows": results,
        "machine": machine(),
        "reference_row": ref,
    }
    save_result(out, "table1", data, [_table(f"Table 1 — MultiDex test objects, protocol {version}", results, ref)])
    plot_methods(data, Path(out) / "table1.png")
    return data


def table2(
    cm_plain: str,
    cm_pgd: str,
    objects,
    out: Path,
    num: int = 32,
    seed: int = 0,
    workers=None,
    steps: int = 4,
    protocol=None,
) -> dict:
    rows = [
        Row("CM only", cm_plain, steps, False),
        Row("+ PGD (physics in distillation)", cm_pgd, steps, False),
        Row("+ PGS (physics-guided sampling)", cm_plain, steps, True),
        Row("+ PGD + PGS", cm_pgd, steps, True),
        Row(f"+ PGD + PGS + project {P} (beyond the paper)", cm_pgd, steps, True, project=P),
    ]
    hand = models_hand(cm_plain, cm_pgd)
    results = run_rows(rows, objects, num, seed, workers, "table 2", protocol)
    data = {
        "benchmark": "table2",
        "protocol": protocol_version(protocol),
        "hand": hand,
        "steps": steps,
        "num_objects": len(objects),
        "grasps_per_object": num,
        "rows": results,
        "machine": machine(),
    }
    save_result(
        out,
        "table2",
        data,
        [_table(f"Table 2 — ablation (CM-{steps}), protocol {protocol_version(protocol)}", results, None)],
    )
    plot_methods(data, Path(out) / "table2.png")
    return data


def steps_curve(
    cm: str,
    objects,
    out: Path,
    num: int = 32,
    seed: int = 0,
    workers=None,
    steps=(1, 2, 4, 8, 16),
    guided: bool = True,
    protocol=None,
) -> dict:
    rows = [Row(f"CM-{k} {'guided' if guided else 'unguided'}", cm, k, guided) for k in steps]
    hand = models_hand(cm)
    results = run_rows(rows, objects, num, seed, workers, "steps curve", protocol)
    data = {
        "benchmark": "steps_curve",
        "protocol": protocol_version(protocol),
        "hand": hand,
        "rows": results,
        "machine": machine(),
    }
    title = f"Fig. 7 — sampling steps vs success and time, protocol {protocol_version(protocol)}"
    save_result(out, "steps_curve", data, [_table(title, results, None)])
    plot_steps(results, Path(out) / "steps_curve.png")
    return data


def plot_steps(results: list[dict], path: Path) -> Path:
    k = [r["steps"] for r in results]
    fig, ax1 = pyplot().subplots(figsize=(5.5, 3.6))
    ax1.plot(k, [r["suc6"] for r in results], "o-", color="tab:blue", label="Suc.6")
    ax1.set_xscale("log", base=2)
    ax1.set_xticks(k, [str(x) for x in k])
    ax1.set_xlabel("sampling steps")
    ax1.set_ylabel("Suc.6", color="tab:blue")
    ax2 = ax1.twinx()
    ax2.plot(k, [r["time_per_object_s"] for r in results], "s--", color="tab:red", label="time")
    ax2.set_ylabel("time per object, 32 grasps (s)", color="tab:red")
    ax1.grid(alpha=0.3)
    return save_figure(fig, path)


def cross_dataset(
    cm: str, dexgraspnet_root, out: Path, num: int = 32, seed: int = 0, workers=None, steps: int = 4, protocol=None
) -> dict:
    """The shipped model on an unseen dataset's objects (the DexGraspNet sample, each scale an object),
    next to that dataset's own grasps as the reference (judged as its own hand's grasps)."""
    from evograsp.data import load_dataset
    from evograsp.objects import load_object
    from evograsp.sim import evaluate_object

    hand = models_hand(cm)
    gs = load_dataset("dexgraspnet", dexgraspnet_root)
    objects = [load_object(o.mesh, o.scale, name=o.name) for o in gs.objects]
    model_rows = run_rows(
        [
            Row(f"CM-{steps} guided + project {P}", cm, steps, True, project=P),
            Row(f"CM-{steps} guided", cm, steps, True),
            Row(f"CM-{steps} unguided", cm, steps, False),
        ],
        objects,
        num,
        seed,
        workers,
        "cross-dataset",
        protocol,
    )
    gt = [
        evaluate_object(
            o, gs.poses[gs.indices_of(k)][:num], protocol=protocol, workers=workers, progress=False, hand=gs.hand
        )
        for k, o in enumerate(objects)
    ]
    gt_row = {
        "name": "dataset grasps (reference)",
        "suc6": float(np.concatenate([r.suc6 for r in gt]).mean()),
        "suc1": float(np.concatenate([r.suc1 for r in gt]).mean()),
        "pen_mm": float(np.concatenate([r.pen_mm for r in gt]).mean()),
        "diversity": float(np.mean([r.summary()["diversity"] for r in gt if r.suc6.any()] or [np.nan])),
        "time_per_object_s": float("nan"),
    }
    results = [gt_row, *model_rows]
    data = {
        "benchmark": "cross_dataset",
        "protocol": protocol_version(protocol),
        "hand": hand,
        "dataset": "dexgraspnet sample",
        "dataset_hand": gs.hand,
        "objects": [o.name for o in objects],
        "rows": results,
        "machine": machine(),
    }
    title = f"Cross-dataset: unseen DexGraspNet objects, protocol {protocol_version(protocol)}"
    save_result(out, "cross_dataset", data, [_table(title, results, None)])
    return data
