"""Choice of the sampling guidance: the shipped consistency model, 4 steps, on 10 MultiDex *training*
objects (every 4th; the test objects are kept for the reported tables) × 32 grasps, under ``--protocol``
(default: the current one).

    python bench/bench_guidance.py [--data-root DIR] [--workers 2] [--protocol v2] [--out FILE]

Rows: unguided; the anchors' rule with ERF weight w = 0.2, 1 and 5; each followed by 10 physics
descent steps on the final sample (`--refine 10`), and w 5 with 30; the projection out of the object
(``project_steps``, :mod:`evograsp.sampling.projection`) after unguided and guided sampling. Prints a table and writes
``bench/results/guidance.json``. Seeds are fixed: the same command gives the same verdicts.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from evograsp.console import print_table, write_json
from evograsp.data import load_dataset
from evograsp.models import GraspModel
from evograsp.models.shipped import shipped_model_path
from evograsp.objects import load_object
from evograsp.paths import find_data
from evograsp.sampling import GraspSampler
from evograsp.sim import evaluate_object, get_protocol

RESULTS = Path(__file__).resolve().parent / "results"
CONFIGS = [("unguided", {}, False), ("w 0.2 (anchors)", {"erf_weight": 0.2}, True), ("w 1", {"erf_weight": 1.0}, True),
           ("w 0.2 + refine 10", {"erf_weight": 0.2, "refine_steps": 10}, True),
           ("w 1 + refine 10", {"erf_weight": 1.0, "refine_steps": 10}, True), ("w 5", {"erf_weight": 5.0}, True),
           ("w 5 + refine 10", {"erf_weight": 5.0, "refine_steps": 10}, True),
           ("w 5 + refine 30", {"erf_weight": 5.0, "refine_steps": 30}, True),
           ("unguided + project 30", {"project_steps": 30}, False), ("w 0.2 + project 15", {"project_steps": 15}, True),
           ("w 0.2 + project 30", {"project_steps": 30}, True), ("w 0.2 + project 60", {"project_steps": 60}, True),
           ("w 0.2 + refine 10 + project 30", {"refine_steps": 10, "project_steps": 30}, True)]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-root", type=Path, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--protocol", default=None, help="shake-test protocol (default: the current one)")
    ap.add_argument("--out", type=Path, default=RESULTS / "guidance.json")
    args = ap.parse_args()
    protocol = get_protocol(args.protocol)
    torch.set_num_threads(1)
    root = (args.data_root / "MultiDex_UR") if args.data_root else find_data("MultiDex_UR")
    refs = load_dataset("multidex", root, split="train", limit=1).objects
    objs = [load_object(r.mesh, r.scale, name=r.name) for r in refs[::4][:10]]
    model = GraspModel.from_pretrained(shipped_model_path("consistency"))
    rows = []
    for name, kw, guided in CONFIGS:
        sampler = GraspSampler.raw(model, **kw)
        suc, pen, times, ungated = [], [], [], []
        for k, obj in enumerate(objs):
            sampler.objects([obj])
            t0 = time.perf_counter()
            res = sampler.sample(obj, 32, steps=4, guided=guided, seed=k)
            times.append(time.perf_counter() - t0)
            ev = evaluate_object(obj, res.poses, protocol=protocol, workers=args.workers, progress=False)
            suc.append(ev.suc6)
            pen.append(ev.pen_mm)
            ungated.append(ev.sim_suc6)
        rows.append({"config": name, "suc6": float(np.concatenate(suc).mean()), "pen_mm": float(np.concatenate(pen).mean()),
                     "suc6_ungated": float(np.concatenate(ungated).mean()),
                     "admissible": float((np.concatenate(pen) <= (protocol.max_penetration or np.inf) * 1e3).mean()),
                     "time_per_object_s": float(np.mean(times))})  # fmt: skip
        print(rows[-1], flush=True)
    print_table(["config", "Suc.6", "Suc.6 ungated", "admissible", "Pen. (mm)", "time / object (s)"],
                [[r["config"], r["suc6"], r["suc6_ungated"], r["admissible"], r["pen_mm"], r["time_per_object_s"]]
                 for r in rows], title=f"guidance on 10 MultiDex training objects, protocol {protocol.version}")  # fmt: skip
    write_json(args.out, {"protocol": protocol.version, "objects": [o.name for o in objs], "grasps_per_object": 32,
                          "steps": 4, "rows": rows, "threads": 1})  # fmt: skip


if __name__ == "__main__":
    main()
