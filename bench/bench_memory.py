"""Peak resident memory of training and of ``evograsp grasp``, each in a fresh process.

    python bench/bench_memory.py [--data-root ../shared/data] [--train-steps 40]

Training: the shipped teacher's configuration (8 objects × 32 grasps, physics terms, SO(3)
augmentation) for ``--train-steps`` steps on the MultiDex training split — the peak is reached in the
first steps, since every batch has the same size. Generation: 32 guided grasps (CM-4 + refinement)
for a bundled demo object. Targets: training ≤ 8 GB, ``evograsp grasp`` ≤ 2 GB. Prints a table and
writes ``bench/results/memory.json``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from evograsp.console import print_table, write_json
from evograsp.paths import find_data

RESULTS = Path(__file__).resolve().parent / "results"
TARGETS_GB = {"train teacher": 8.0, "grasp (CM-4 guided, 32)": 2.0}


def peak_rss_gb(cmd: list[str]) -> tuple[float, float]:
    """Run ``cmd`` under /usr/bin/time-like accounting: (peak RSS in GB, wall seconds)."""
    code = ("import resource, subprocess, sys; r = subprocess.run(sys.argv[1:]); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr); sys.exit(r.returncode)")  # fmt: skip
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", code, *cmd], capture_output=True, text=True,
                         env={**os.environ, "EVOGRASP_NO_PROGRESS": "1"})  # fmt: skip
    if res.returncode != 0:
        raise SystemExit(f"bench_memory: {' '.join(cmd)} failed: {res.stderr.strip().splitlines()[-2:]}")
    return int(res.stderr.strip().splitlines()[-1]) / 1024**2, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-root", type=Path, default=None)
    ap.add_argument("--train-steps", type=int, default=40)
    args = ap.parse_args()
    root = (args.data_root / "MultiDex_UR") if args.data_root else find_data("MultiDex_UR")
    if root is None:
        raise SystemExit("bench_memory: MultiDex_UR not found (pass --data-root or set EVOGRASP_DATA)")
    evograsp = [sys.executable, "-m", "evograsp.cli"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        from evograsp.demo.objects import demo_meshes

        mesh = Path(tmp) / "bottle.stl"
        demo_meshes()["bottle"].export(mesh)
        cases = {
            "train teacher": evograsp + ["train", "teacher", "--root", str(root), "--out", f"{tmp}/run",
                                         "--steps", str(args.train_steps), "--threads", "2"],
            "grasp (CM-4 guided, 32)": evograsp + ["grasp", "--mesh", str(mesh), "--num", "32", "--out", f"{tmp}/g.safetensors"],
        }  # fmt: skip
        for name, cmd in cases.items():
            gb, wall = peak_rss_gb(cmd)
            rows.append({"case": name, "peak_rss_gb": gb, "target_gb": TARGETS_GB[name], "wall_s": wall,
                         "within_target": gb <= TARGETS_GB[name]})  # fmt: skip
    print_table(["case", "peak RSS (GB)", "target (GB)", "wall (s)"],
                [[r["case"], r["peak_rss_gb"], r["target_gb"], r["wall_s"]] for r in rows])  # fmt: skip
    write_json(RESULTS / "memory.json", {"rows": rows, "train_steps": args.train_steps})


if __name__ == "__main__":
    main()
