"""Benchmark of the shake test (evograsp.sim) on real MultiDex test grasps.

    python bench/bench_eval.py [--data-root ../shared/data] [--per-object 10] [--memory-grasps 1000] [--out FILE]
    python bench/bench_eval.py --convergence [--per-object 30]

Default run: grasps/s per core (serial) and on 2 worker processes (parallel speedup) under ``--protocol``
(default: the current one, v2),
then a ``--memory-grasps`` run on 2 workers whose peak worker RSS (sampled from /proc, Linux) is
reported; prints a table and writes ``bench/results/eval.json``. ``--convergence``: the same grasps at dt 4 / 2 / 1 ms, verdict
agreement with the finest, written to ``bench/results/eval_convergence.json`` (docs/EVAL.md).
Throughput is reported against wall time and against worker CPU time (the per-core cost, robust to
other processes sharing the machine).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import time
from pathlib import Path

# Worker processes are spawned and re-import this module: keep its top level to the standard
# library so that a worker holds what the evaluator needs (numpy, mujoco), not torch, and the
# memory figure is the evaluator's own.
RESULTS = Path(__file__).resolve().parent / "results"


def _subset(grasps, per_object: int, total: int | None = None):
    """The first ``per_object`` grasps of each object (or, with ``total``, round-robin until that many)."""
    import torch

    idx = [grasps.indices_of(k) for k in range(len(grasps.objects))]
    if total is None:
        keep = torch.cat([i[:per_object] for i in idx])
    else:
        order = [int(i[j]) for j in range(max(len(i) for i in idx)) for i in idx if j < len(i)]
        keep = torch.tensor(order[:total])
    return grasps.subset(keep.sort().values)


def _run(grasps, protocol, workers: int) -> dict:
    from evograsp.sim import evaluate_set

    t0 = time.perf_counter()
    res = evaluate_set(grasps, protocol=protocol, workers=workers, progress=True)
    wall = time.perf_counter() - t0
    s = res.summary()
    return {"res": res, "summary": s, "wall_s": wall, "grasps": len(grasps),
            "grasps_per_s": len(grasps) / wall, "grasps_per_cpu_s": s["grasps_per_s_per_worker"]}  # fmt: skip


class WorkerMemory:
    """Peak resident memory of this process's child processes (the workers), sampled from /proc.

    ``getrusage(RUSAGE_CHILDREN)`` cannot be used: a spawned worker starts as a fork of this
    process, and Linux keeps that pre-exec image's resident size in its high-water mark."""

    def __init__(self, period: float = 0.5):
        import threading

        self.peak_mb = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, args=(period,), daemon=True)

    def _children(self):
        me = str(os.getpid())
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[1] == me:
                yield stat.parent

    def _poll(self, period: float):
        while not self._stop.wait(period):
            for proc in self._children():
                try:
                    status = (proc / "status").read_text()
                except OSError:
                    continue
                for line in status.splitlines():
                    if line.startswith(("VmHWM:", "VmRSS:")):
                        self.peak_mb = max(self.peak_mb, int(line.split()[1]) / 1024)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def speed_and_memory(grasps, args) -> dict:
    import numpy as np

    from evograsp.console import print_table
    from evograsp.sim import get_protocol

    proto = get_protocol(args.protocol)
    out = {"protocol": proto.version, "timestep_s": proto.timestep}
    rows = []
    if args.per_object:
        sub = _subset(grasps, args.per_object)
        serial = _run(sub, proto, 1)
        parallel = _run(sub, proto, 2)
        same = all(np.array_equal(serial["res"].objects[n].displacement_mm, parallel["res"].objects[n].displacement_mm,
                                  equal_nan=True) for n in serial["res"].objects)  # fmt: skip
        for label, r in (("serial (1 worker)", serial), ("2 worker processes", parallel)):
            rows.append([label, r["grasps"], r["wall_s"], r["grasps_per_s"], r["grasps_per_cpu_s"]])
        out.update({
            "grasps": len(sub),
            "serial": {k: v for k, v in serial.items() if k not in ("res", "summary")},
            "parallel_2": {k: v for k, v in parallel.items() if k not in ("res", "summary")},
            "speedup_2_workers": serial["wall_s"] / parallel["wall_s"],
            "parallel_identical_to_serial": same, "suc6_subset": serial["summary"]["suc6"],
        })  # fmt: skip
    if args.memory_grasps:
        big = _subset(grasps, 0, total=args.memory_grasps)
        with WorkerMemory() as mem_probe:
            mem = _run(big, proto, 2)
        parent_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        rows.append([f"{len(big)} grasps, 2 workers", len(big), mem["wall_s"], mem["grasps_per_s"], mem["grasps_per_cpu_s"]])
        out["memory_run"] = {"grasps": len(big), "wall_s": mem["wall_s"], "grasps_per_s": mem["grasps_per_s"],
                             "grasps_per_cpu_s": mem["grasps_per_cpu_s"], "suc6": mem["summary"]["suc6"],
                             "worker_peak_rss_mb": mem_probe.peak_mb, "parent_peak_rss_mb": parent_rss}  # fmt: skip
    print_table(["run", "grasps", "wall s", "grasps/s", "grasps per CPU-s"], rows,
                title=f"shake test {proto.version}, dt {proto.timestep * 1e3:g} ms")  # fmt: skip
    if "speedup_2_workers" in out:
        print(f"speedup on 2 workers: {out['speedup_2_workers']:.2f}x; parallel bit-identical to serial: "
              f"{out['parallel_identical_to_serial']}")  # fmt: skip
    if "memory_run" in out:
        m = out["memory_run"]
        print(f"{m['grasps']}-grasp run: peak worker RSS {m['worker_peak_rss_mb']:.0f} MB, parent {m['parent_peak_rss_mb']:.0f} MB")
    return out


def convergence(grasps, args) -> dict:
    import numpy as np

    from evograsp.console import print_table
    from evograsp.sim import get_protocol

    base = get_protocol(args.protocol)
    sub = _subset(grasps, args.per_object)
    runs = {}
    for dt in (0.004, 0.002, 0.001):
        proto = base if dt == base.timestep else base.with_(version=f"{base.version}-dt{dt * 1e3:g}ms", timestep=dt)
        runs[dt] = _run(sub, proto, 2)
    fine = runs[0.001]
    cat = lambda r, a: np.concatenate([getattr(o, a) for o in r["res"].objects.values()])  # noqa: E731
    rows, table = [], []
    for dt, r in runs.items():
        agree6 = float((cat(r, "suc6") == cat(fine, "suc6")).mean())
        agree_dir = float((cat(r, "directions") == cat(fine, "directions")).mean())
        s = r["summary"]
        row = {"protocol": s["protocol"], "timestep_ms": dt * 1e3, "suc6": s["suc6"], "suc1": s["suc1"], "agree_suc6_with_1ms": agree6,
               "agree_directions_with_1ms": agree_dir, "squeeze_drift_mm": s["squeeze_drift_mm"],
               "grasps_per_cpu_s": r["grasps_per_cpu_s"], "unstable": s["num_unstable"]}  # fmt: skip
        table.append(row)
        rows.append([f"{dt * 1e3:g}", s["suc6"], s["suc1"], agree6, agree_dir, s["squeeze_drift_mm"], r["grasps_per_cpu_s"]])
    print_table(["dt ms", "Suc.6", "Suc.1", "Suc.6 verdicts = 1 ms", "directions = 1 ms", "drift mm", "grasps per CPU-s"],
                rows, title=f"timestep convergence, {base.version}, {len(sub)} MultiDex test grasps")  # fmt: skip
    return {"protocol": base.version, "grasps": len(sub), "per_object": args.per_object, "rows": table}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", type=Path, default=None, help="folder holding MultiDex_UR (default: from $EVOGRASP_DATA)")
    ap.add_argument("--per-object", type=int, default=10, help="grasps per test object for the timed runs (0: skip)")
    ap.add_argument("--memory-grasps", type=int, default=1000, help="size of the memory run (0: skip)")
    ap.add_argument("--convergence", action="store_true", help="run the dt 4/2/1 ms study instead")
    ap.add_argument("--out", type=Path, default=None, help="JSON to write (default bench/results/eval*.json)")
    ap.add_argument("--protocol", default=None, help="shake-test protocol (default: the current one)")
    args = ap.parse_args()
    from evograsp.console import write_json
    from evograsp.data import load_dataset
    from evograsp.paths import find_data

    root = args.data_root / "MultiDex_UR" if args.data_root else find_data("MultiDex_UR")
    if root is None or not root.is_dir():
        print("bench_eval: MultiDex_UR not found; pass --data-root (the folder that holds MultiDex_UR)", file=sys.stderr)
        return 2
    grasps = load_dataset("multidex", root, split="test")
    # the load average tells a reader how much of the cores other processes took during the run
    info = {"machine": platform.machine(), "python": platform.python_version(), "cpus": len(os.sched_getaffinity(0)),
            "load_average_at_start": os.getloadavg()[0]}  # fmt: skip
    if args.convergence:
        out = convergence(grasps, args)
        path = args.out or RESULTS / "eval_convergence.json"
    else:
        out = speed_and_memory(grasps, args)
        path = args.out or RESULTS / "eval.json"
    info["load_average_at_end"] = os.getloadavg()[0]
    out.update(info)
    write_json(path, out)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
