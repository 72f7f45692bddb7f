"""Choosing the evolution defaults on tuning objects only (``evograsp.benchmarks.evolution_objects.TUNING_SET``:
MultiDex training objects and procedural training objects, never an evaluation object).

    python bench/bench_evolution_tuning.py --out /tmp/tuning --objects 4 --rounds 6 --seeds 0,1 \\
        --config base= --config graded=labels=graded,top_k=8 --config project=project=30

Each ``--config NAME=key=value,...`` overrides :class:`~evograsp.evolution.config.EvolveConfig` fields (the
rest are the defaults); every configuration runs the evolution curve on the same tuning objects and
seeds and one line per configuration is printed and written to ``<out>/tuning.jsonl``: held-out Suc.6
gain (mean ± SE over seeds, each seed's), Pen. change, the training batches' success, collapses.
``--benchmark region`` runs the region preference instead (a forbidden sphere where the starting
model touches the object most, :func:`~evograsp.benchmarks.region.region_benchmark`) and reports the
touching share's relative drop and the Suc.6 change; ``--model bench/checkpoints/cm_degraded`` evolves
the degraded model (room to improve where the shipped model already holds most grasps);
``--eval-every 10`` judges the held-out sample at rounds 0 and 10 only.
Sized for a shared 2-core machine: one torch thread, one simulation worker.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def parse_config(text: str) -> tuple[str, dict]:
    """``NAME=key=value,...``: the configuration's name and its :class:`~evograsp.evolution.config.EvolveConfig`
    overrides (:func:`evograsp.overrides.parse_overrides`)."""
    from evograsp.errors import InputError
    from evograsp.evolution.config import EvolveConfig
    from evograsp.overrides import parse_overrides

    name, _, body = text.partition("=")
    try:
        return name, parse_overrides(body, EvolveConfig())
    except InputError as e:
        raise SystemExit(str(e)) from None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--objects", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--num", type=int, default=32)
    ap.add_argument("--eval-num", type=int, default=32)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--config", action="append", default=[], help="NAME=key=value,... (repeatable)")
    ap.add_argument("--model", default=None, help="consistency model (default: shipped)")
    ap.add_argument("--eval-every", type=int, default=1, help="held-out evaluation every N rounds (and the last)")
    ap.add_argument(
        "--benchmark",
        choices=("evolution", "region"),
        default="evolution",
        help="the evolution curve, or the region preference (forbidden region where round 0 touches most)",
    )
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from evograsp.benchmarks.evolution_curve import evolution_curve
    from evograsp.benchmarks.evolution_objects import evolution_objects
    from evograsp.benchmarks.region import region_benchmark
    from evograsp.evolution.config import EvolveConfig
    from evograsp.models.shipped import shipped_model_path

    cm = args.model or str(shipped_model_path("consistency"))
    objs = evolution_objects("tuning", limit=args.objects)
    seeds = [int(s) for s in args.seeds.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    for text in args.config or ["base="]:
        name, over = parse_config(text)
        cfg = EvolveConfig(rounds=args.rounds, num=args.num, eval_num=args.eval_num, eval_every=args.eval_every, **over)
        t0 = time.perf_counter()
        if args.benchmark == "region":
            data = region_benchmark(cm, objs, args.out / name, cfg, workers=1, seeds=seeds)
            keys = ("touching_drop_relative", "touching_drop_relative_per_seed", "suc6_change", "suc6_change_per_seed")
            measured = {"touching_start": data["touching"][0], "touching_end": data["touching"][-1]}
        else:
            data = evolution_curve(cm, objs, args.out / name, cfg, workers=1, seeds=seeds, object_set="tuning")
            keys = ("suc6_gain", "suc6_gain_se", "suc6_gain_per_seed", "train_suc6", "collapses")
            measured = {"suc6_end": data["suc6"][-1], "pen_start": data["pen_mm"][0]}
        row = {
            "benchmark": args.benchmark,
            "config": name,
            "model": args.model or "shipped",
            "overrides": over,
            "objects": data["objects"],
            "rounds": args.rounds,
            "seeds": seeds,
            "suc6_start": data["suc6"][0],
            **measured,
            **{k: data[k] for k in keys},
            "pen_change_mm": data["pen_change_mm"],
            "seconds": time.perf_counter() - t0,
        }
        with (args.out / "tuning.jsonl").open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
