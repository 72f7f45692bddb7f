"""Choice of the output's last steps: the projection's finger reach and over-sampling with ranking.

On *training* objects only (16 procedural objects of the ``train`` stream, 8 MultiDex training objects;
never an evaluation object), the shipped consistency model, 4 guided steps, under ``--protocol``
(default: the current one):

    python bench/bench_projection.py [--data-root DIR] [--workers 2] [--out FILE]

For each projection setting (no reach term, the finger reach at 3 and 5 cm) it draws 3 × 32 grasps an
object, projects and judges all of them, and reports, for over-sampling k = 1, 2, 3, the 32 kept: the
first 32 (k = 1) or the first 32 by ``rank_key`` (what ``GraspSampler(oversample=k)`` keeps) among the
first 32 k. The time column is the
sampler's work for that setting (draw 32 k, project, rank), timed apart from the judging. Prints a table and writes
``bench/results/projection.json``. Seeds are fixed: the same command gives the same verdicts.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from evograsp.console import print_table, write_json
from evograsp.data import load_dataset
from evograsp.hand import load_hand
from evograsp.models import GraspModel
from evograsp.models.shipped import shipped_model_path
from evograsp.objects import load_object
from evograsp.paths import find_data
from evograsp.sampling import GraspSampler
from evograsp.sampling import projection as P
from evograsp.sim import evaluate_object, get_protocol
from evograsp.synth.sources import procedural_objects

RESULTS = Path(__file__).resolve().parent / "results"
NUM = 32
OVERSAMPLE = (1, 2, 3)
REACHES = (("no reach", 0.0), ("reach 3 cm", 0.03), ("reach 5 cm", 0.05))


def training_objects(data_root: Path | None, folder: Path):
    procedural = [(o.name, o.mesh, o.scale) for o in procedural_objects("train", 16, folder)]
    root = (data_root / "MultiDex_UR") if data_root else find_data("MultiDex_UR")
    refs = load_dataset("multidex", root, split="train", limit=1).objects
    return [load_object(m, s, name=n) for n, m, s in procedural + [(r.name, r.mesh, r.scale) for r in refs[1::5][:8]]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-root", type=Path, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--protocol", default=None, help="shake-test protocol (default: the current one)")
    ap.add_argument("--meshes", type=Path, default=Path.home() / ".cache" / "evograsp" / "procedural-train")
    ap.add_argument("--project-steps", type=int, default=None, help="projection steps (default: the library's)")
    ap.add_argument("--reaches", default=None, help="comma-separated row labels to run (default: all)")
    ap.add_argument("--out", type=Path, default=RESULTS / "projection.json")
    args = ap.parse_args()
    protocol = get_protocol(args.protocol)
    torch.set_num_threads(1)
    objs = training_objects(args.data_root, args.meshes)
    model = GraspModel.from_pretrained(shipped_model_path("consistency"))
    hand = load_hand()
    steps = P.PROJECT_STEPS if args.project_steps is None else args.project_steps
    wanted = None if args.reaches is None else set(args.reaches.split(","))
    rows = []
    for label, reach in REACHES:
        if wanted is not None and label not in wanted:
            continue
        # the same draws for every k: judge 3 × 32 once, keep per k what the sampler would keep
        drawn = GraspSampler.raw(model)
        weight = P.REACH_WEIGHT if reach else 0.0
        kept = {k: {"suc6": [], "pen": [], "div": [], "time": []} for k in OVERSAMPLE}
        for i, obj in enumerate(objs):
            raw = drawn.sample(obj, NUM * max(OVERSAMPLE), steps=4, seed=i).poses
            poses = P.project_out(hand, raw, obj.sdf, steps, reach=reach or P.REACH, reach_weight=weight)
            key = P.rank_key(hand, poses, obj.sdf)
            ev = evaluate_object(obj, poses, protocol=protocol, workers=args.workers, progress=False)
            for k in OVERSAMPLE:
                idx = torch.argsort(key[: NUM * k], stable=True)[:NUM].numpy() if k > 1 else np.arange(NUM)
                ok = ev.suc6[idx]
                kept[k]["suc6"].append(ok.mean())
                kept[k]["pen"].append(np.nanmean(ev.pen_mm[idx]))
                joints = poses[idx][ok][:, 9:].numpy()
                if len(joints) >= 2:
                    kept[k]["div"].append(joints.std(0).mean())
                t0 = time.perf_counter()  # what GraspSampler(oversample=k) does, with this row's reach
                many = drawn.sample(obj, NUM * k, steps=4, seed=i).poses
                many = P.project_out(hand, many, obj.sdf, steps, reach=reach or P.REACH, reach_weight=weight)
                torch.argsort(P.rank_key(hand, many, obj.sdf), stable=True)[:NUM]
                kept[k]["time"].append(time.perf_counter() - t0)
        for k in OVERSAMPLE:
            r = kept[k]
            rows.append({"projection": label, "reach_m": reach, "oversample": k, "suc6": float(np.mean(r["suc6"])),
                         "pen_mm": float(np.mean(r["pen"])), "diversity": float(np.mean(r["div"])),
                         "time_per_object_s": float(np.mean(r["time"]))})  # fmt: skip
            print(rows[-1], flush=True)
    title = f"projection and ranking on {len(objs)} training objects, protocol {protocol.version}"
    cols = ["projection", "oversample", "Suc.6", "Pen. (mm)", "diversity", "time / object (s)"]
    keys = ["projection", "oversample", "suc6", "pen_mm", "diversity", "time_per_object_s"]
    print_table(cols, [[r[c] for c in keys] for r in rows], title=title)
    write_json(args.out, {"protocol": protocol.version, "objects": [o.name for o in objs], "grasps_per_object": NUM,
                          "steps": 4, "project_steps": steps, "rows": rows, "threads": 1})  # fmt: skip


if __name__ == "__main__":
    main()
