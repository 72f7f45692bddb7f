"""The polishing rounds on held-out objects: the raw network of every round, and the default pipeline.

    python bench/bench_polish.py --run RUN [--num 16] [--workers 2] [--rows raw4,raw1,default] [--out FILE]
    python bench/bench_polish.py --models NAME=PATH,... --objects train --rows default,project10,project5 ...

``RUN`` is an ``evograsp train polish`` folder. For the model it started from (round 0) and each finished
round's model, the rows asked for (raw CM-4 guided, raw CM-1, the default pipeline) on the 10 MultiDex
*test* objects (polishing draws on the training split only), every model on the same objects with the
same seeds, judged by the default protocol (:func:`evograsp.benchmarks.pipelines.measure`). Suc.6 is given
with a 95 % interval over the objects (t interval of the per-object rates), so that a round's change can be
told from the objects' spread. Prints a table and writes ``bench/results/polish.json``.
``--models`` measures named model folders instead of a run's rounds, and ``--objects train`` 10 MultiDex
*training* objects (every fourth from the second) instead of the test objects: where the post-processing of
a polished model is chosen (the ``project10``, ``project5``, ``project10-best2`` rows). Round 0 is the run's
``--model`` folder as it is now: once a polished model is shipped over it, the one it started from is in git.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from evograsp.benchmarks.common import machine, multidex_root, multidex_test_objects, portable, protocol_version
from evograsp.benchmarks.pipelines import Pipeline, default_pipelines, measure
from evograsp.console import print_table, write_json
from evograsp.data import load_dataset
from evograsp.jsonio import read_json
from evograsp.models import GraspModel
from evograsp.objects import load_object
from evograsp.sampling import SAMPLING

RESULTS = Path(__file__).resolve().parent / "results"
_RAW4, _RAW1, _DEFAULT, _ = default_pipelines()
ROWS = {
    "raw4": _RAW4,
    "raw1": _RAW1,
    "default": _DEFAULT,
    **{
        name: Pipeline(SAMPLING.replace(**kw).label("CM"), "cm", SAMPLING.replace(**kw))
        for name, kw in (
            ("project10", {"project_steps": 10}),
            ("project5", {"project_steps": 5}),
            ("project10-best2", {"project_steps": 10, "oversample": 2}),
        )
    },
}
T95 = {9: 2.262}  # two-sided 95 % t quantile for n − 1 degrees of freedom (10 objects)


def interval(rates: list[float]) -> float:
    n = len(rates)
    if n < 2:
        return float("nan")
    t = T95.get(n - 1, 1.96)
    return float(t * np.std(rates, ddof=1) / np.sqrt(n))


def training_objects():
    """10 MultiDex training objects (every fourth from the second), loaded."""
    refs = load_dataset("multidex", multidex_root(), split="train", limit=1).objects[1::4][:10]
    return [load_object(r.mesh, r.scale, name=r.name) for r in refs]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, default=None, help="an evograsp train polish folder")
    ap.add_argument("--models", default=None, help="NAME=PATH,... model folders to measure instead of a run's rounds")
    ap.add_argument("--objects", choices=("test", "train"), default="test", help="MultiDex test or training objects")
    ap.add_argument("--num", type=int, default=16, help="grasps per object")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rows", default="raw4,raw1", help=f"comma-separated, of {', '.join(ROWS)}")
    ap.add_argument("--rounds", default=None, help="comma-separated rounds to measure (default: 0 and every finished)")
    ap.add_argument("--out", type=Path, default=RESULTS / "polish.json")
    args = ap.parse_args()
    if (args.run is None) == (args.models is None):
        ap.error("give --run or --models")
    cfg = None
    if args.run is not None:
        cfg = read_json(args.run / "polish_config.json")
        models = {0: Path(cfg["model"])}
        for r in range(1, cfg["rounds"] + 1):
            if (args.run / f"round{r}" / "model" / "model.safetensors").is_file():
                models[r] = args.run / f"round{r}" / "model"
        if args.rounds:
            models = {r: p for r, p in models.items() if r in {int(x) for x in args.rounds.split(",")}}
    else:
        models = dict(item.split("=", 1) for item in args.models.split(","))
    rows = [ROWS[k] for k in args.rows.split(",")]
    objects = multidex_test_objects() if args.objects == "test" else training_objects()
    results = []
    for r, path in models.items():
        for row in measure({"cm": GraspModel.from_pretrained(path)}, rows, objects, args.num, workers=args.workers):
            rates = [o["suc6"] for o in row["objects"].values()]
            results.append({**row, "round": r, "model_path": str(path), "suc6_ci95": interval(rates)})
    table = [
        [
            r["round"],
            r["name"],
            f"{r['suc6']:.3f} ± {r['suc6_ci95']:.3f}",
            f"{r['pen_mm']:.2f}",
            f"{r['diversity']:.3f}",
            f"{r['time_per_object_s']:.3f}",
        ]
        for r in results
    ]
    title = f"Polishing: {len(objects)} MultiDex {args.objects} objects × {args.num}, protocol {protocol_version()}"
    cols = ["round / model", "pipeline", "Suc.6 (95 %)", "Pen. (mm)", "diversity", f"s / {args.num}"]
    print_table(cols, table, title)
    data = {
        "benchmark": "polish",
        "protocol": protocol_version(),
        "run_config": cfg,
        "object_set": args.objects,
        "objects": [o.name for o in objects],
        "grasps_per_object": args.num,
        "rows": results,
        "machine": machine(),
    }
    write_json(args.out, portable(data))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
