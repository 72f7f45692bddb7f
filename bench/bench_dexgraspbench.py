"""DexGraspBench's own evaluator on evograsp grasps, beside evograsp's judges on the same grasps.

    python bench/bench_dexgraspbench.py --dgb-root PATH [--dgb-python PATH]
        (--grasps FILE.safetensors [FILE ...] | --dgb-grasps DIR) [--label NAME]
        [--protocols dexgraspbench v2] [--workers 2] [--run-dir DIR] [--out FILE]
    python bench/bench_dexgraspbench.py --report bench/results/dexgraspbench_*.json   # markdown tables

``--dgb-root``: a DexGraspBench checkout you provide (github JYChen18/DexGraspBench; it is not
pip-installable and has no licence file, so evograsp never copies it). Its ``third_party/mujoco_menagerie``
must hold Menagerie's ``shadow_hand`` folder. ``--dgb-python``: the interpreter of the environment its
README asks for (mujoco 3.3.2, numpy 1.26, hydra-core, transforms3d, trimesh, scikit-learn, qpsolvers,
imageio, scipy, usd-core, torch); default ``<dgb-root>/../venv/bin/python``, else ``python3``.

What runs, per grasp source:

1. ``--grasps``: the canonical files are exported (``evograsp export --format dexgraspbench``: each grasp
   with the pre-grasp and squeeze of ``--waypoints`` protocol, default the current one) into
   ``<run-dir>/<label>/graspdata``; ``--dgb-grasps``: a DexGraspBench grasp folder (e.g. its
   ``output/example_shadow/graspdata``, BODex's 400 example grasps) is used as it is.
2. DexGraspBench's ``task=eval`` (its defaults, ``hand=shadow``) and ``task=stat`` run in its checkout, their
   output in ``<run-dir>/<label>/`` (``task=eval`` skips grasps it has already judged: a rerun resumes).
3. The grasp folder is read back (``evograsp data convert --format dexgraspbench``) and judged by each of
   ``--protocols``, so both judges see the same three waypoints of every grasp; an object the export wrote
   (``graspdata/_objects``) is judged as the source set's object, whose convex pieces the export wrote (read
   back, its ``mesh/coacd.obj`` would be decomposed again into other pieces than DexGraspBench's).
4. Per object and in all: each judge's success rate, DexGraspBench's success, verdict agreement and
   Cohen's κ, penetration by both measures; every grasp's verdicts in the JSON (default
   ``bench/results/dexgraspbench_<label>.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def kappa(a: np.ndarray, b: np.ndarray) -> float:
    """Cohen's κ of two boolean verdict vectors (NaN when chance agreement is total)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if not len(a):
        return float("nan")
    po = float((a == b).mean())
    pa, pb = a.mean(), b.mean()
    pe = float(pa * pb + (1 - pa) * (1 - pb))
    return float("nan") if pe >= 1.0 else (po - pe) / (1.0 - pe)


def run_dgb(dgb_root: Path, python: str, save_dir: Path, grasp_dir: Path, workers: int, hand: str = "shadow") -> dict:
    """DexGraspBench's task=eval then task=stat; → their wall times and stat's log lines."""
    out = {}
    for task in ("eval", "stat"):
        cmd = [
            python,
            "src/main.py",
            f"task={task}",
            f"hand={hand}",
            "exp_name=evograsp",
            f"save_dir={save_dir}",
            f"grasp_dir={grasp_dir}",
            f"n_worker={workers}",
        ]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=dgb_root, capture_output=True, text=True)
        out[f"{task}_seconds"] = time.perf_counter() - t0
        log = (proc.stdout + proc.stderr).splitlines()
        if proc.returncode != 0:
            sys.exit(f"DexGraspBench task={task} failed (exit {proc.returncode}):\n" + "\n".join(log[-20:]))
        if task == "stat":
            out["stat_log"] = [line.split(" - ", 1)[-1] for line in log if "INFO" in line][-20:]
    return out


def dgb_verdicts(grasp_dir: Path, eval_dir: Path, files: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """DexGraspBench's success flag and penetration (mm) per grasp file (False / NaN where it wrote none:
    its evaluator logs an exception and moves on)."""
    from evograsp.data.dexgraspbench import read_npy_dict

    ok, pen = np.zeros(len(files), bool), np.full(len(files), np.nan)
    for i, rel in enumerate(files):
        path = eval_dir / rel
        if path.is_file():
            d = read_npy_dict(path)
            ok[i] = bool(d.get("succ_flag", False))
            pen[i] = 1e3 * float(d.get("ho_pene", np.nan))
    return ok, pen


def source_objects(objects: list, grasp_dir: Path, sources: list) -> list:
    """The objects of a grasp folder read back (``load_dexgraspbench``), those the export wrote itself (under
    ``<grasp_dir>/_objects/``, from the convex pieces our judge simulates) replaced by the source sets' own: read
    back from ``mesh/coacd.obj`` they would be decomposed again into other pieces than the ones DexGraspBench
    collides (``urdf/meshes``), so both judges would not meet the same object."""
    written = (grasp_dir / "_objects").resolve()
    by_folder = {}
    for src in sources:
        for ref in src.objects:
            by_folder.setdefault("".join(c if c.isalnum() or c in "-_." else "_" for c in ref.name), ref)
    out = []
    for ref in objects:
        mesh = Path(ref.mesh).resolve() if ref.mesh else None
        folder = mesh.parent.parent if mesh is not None else None
        src = by_folder.get(folder.name) if folder is not None and folder.parent == written else None
        out.append(src if src is not None and abs(ref.scale - 1.0) < 1e-9 else ref)
    return out


def report(paths: list[Path]) -> str:
    """Markdown tables of stored results (docs/RESULTS.md): one row per run and judge, then per object."""
    lines = [
        "| grasps | n | judge | its success | DexGraspBench's success | agreement | κ | Pen. (SDF, mm) | contact Pen. (mm) | DexGraspBench Pen. (mm) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    per_object = []
    for p in paths:
        d = json.loads(Path(p).read_text())
        a = d["table"]["ALL"]
        for name in d["protocols"]:
            j = a[name]
            lines.append(
                f"| {d['label']} | {a['n']} | {name} | {j['success']:.3f} | {a['dgb_success']:.3f} | "
                f"{j['agreement']:.3f} | {_fmt(j['kappa'])} | {_fmt(j['pen_mm'])} | {_fmt(j['contact_pen_mm'])} | "
                f"{a['dgb_pen_mm']:.2f} |"
            )
        names = list(d["protocols"])
        if names:
            per_object.append(f"\n{d['label']}, per object (success / agreement / κ):\n")
            per_object.append("| object | n | DexGraspBench | " + " | ".join(names) + " |")
            per_object.append("|---|---|---|" + "---|" * len(names))
            for obj, row in d["table"].items():
                if obj == "ALL":
                    continue
                cells = [f"{row[n]['success']:.2f} / {row[n]['agreement']:.2f} / {_fmt(row[n]['kappa'])}" for n in names]
                per_object.append(f"| {obj} | {row['n']} | {row['dgb_success']:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines + per_object)


def _fmt(x) -> str:
    return "–" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.2f}"


def main(argv: list[str] | None = None) -> None:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--report"]:
        print(report([Path(p) for p in argv[1:]]))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dgb-root", type=Path, required=True)
    ap.add_argument("--dgb-python", default=None)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--grasps", type=Path, nargs="+")
    src.add_argument("--dgb-grasps", type=Path)
    ap.add_argument("--label", default=None, help="name of this run (default: from the source)")
    ap.add_argument("--protocols", nargs="*", default=["dexgraspbench", "v2"], help="names or NAME:field=value,...")
    ap.add_argument("--limit", type=int, default=None, help="with --grasps: the first N grasps of each object")
    ap.add_argument(
        "--waypoints",
        default=None,
        help="protocol (or NAME:field=value,...) whose pre-grasp and squeeze the export writes",
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--hand", default="shadow", help="shadow, leap or allegro (DexGraspBench's hand=<name>)")
    ap.add_argument("--run-dir", type=Path, default=None, help="default: <dgb-root>/output/evograsp_runs")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    from evograsp import jsonio
    from evograsp.console import print_table
    from evograsp.data.dexgraspbench import load_dexgraspbench
    from evograsp.data.format import GraspSet
    from evograsp.data.merge import concat_sets
    from evograsp.hand import get_hand
    from evograsp.sim import evaluate_set
    from evograsp.sim.export import export_dexgraspbench
    from evograsp.sim.protocol import protocol_variant as get_protocol

    dgb_root = args.dgb_root.resolve()
    if not (dgb_root / "src" / "main.py").is_file():
        sys.exit(f"{dgb_root} is not a DexGraspBench checkout (no src/main.py)")
    python = args.dgb_python or str(dgb_root.parent / "venv" / "bin" / "python")
    if not os.path.exists(python):
        python = "python3"
    label = args.label or (args.dgb_grasps.parent.name if args.dgb_grasps else args.grasps[0].stem)
    run = (args.run_dir or dgb_root / "output" / "evograsp_runs").resolve() / label
    if args.dgb_grasps:
        grasp_dir = args.dgb_grasps.resolve()
        waypoints, dgb_hand = "the grasps' own", args.hand
    else:
        grasp_dir = run / "graspdata"
        if not (grasp_dir / "index.json").is_file():
            data = concat_sets([GraspSet.load(p) for p in args.grasps])
            if args.limit:
                data = data.first_per_object(args.limit)
            export_dexgraspbench(data, grasp_dir, get_protocol(args.waypoints))
        index = json.loads((grasp_dir / "index.json").read_text())
        waypoints, dgb_hand = index["waypoints"], index.get("dexgraspbench_hand", args.hand)
    run.mkdir(parents=True, exist_ok=True)
    timing = run_dgb(dgb_root, python, run, grasp_dir, args.workers, dgb_hand)

    grasps = load_dexgraspbench(grasp_dir, hand=args.hand)
    if args.grasps:
        grasps.objects = source_objects(grasps.objects, grasp_dir, [GraspSet.load(p) for p in args.grasps])
    files = grasps.info["files"]
    theirs, their_pen = dgb_verdicts(grasp_dir, run / "evaluation", files)
    objects = [grasps.objects[int(k)].name for k in grasps.object_index]
    judged = {}
    for name in args.protocols:
        t0 = time.perf_counter()
        res = evaluate_set(grasps, protocol=get_protocol(name), workers=args.workers)
        ver = res.verdicts()
        ok = np.zeros(len(grasps), bool)
        pen, cpen = np.full(len(grasps), np.nan), np.full(len(grasps), np.nan)
        for r in res.objects.values():
            ok[r.grasp_index] = r.suc6
            pen[r.grasp_index] = r.pen_mm
            if r.contact_pen_mm is not None:
                cpen[r.grasp_index] = r.contact_pen_mm
        judged[name] = dict(
            ok=ok, pen=pen, cpen=cpen, reasons=[v["reason"] for v in ver], seconds=time.perf_counter() - t0
        )

    by_obj = defaultdict(list)
    for i, o in enumerate(objects):
        by_obj[o].append(i)
    cols = ["object", "n", "DGB suc", "DGB pen mm"]
    for name in args.protocols:
        cols += [f"{name} suc", "agree", "κ"]
    rows, table = [], {}
    for o, idx in [*by_obj.items(), ("ALL", list(range(len(grasps))))]:
        idx = np.asarray(idx)
        row = [o, len(idx), theirs[idx].mean(), float(np.nanmean(their_pen[idx]))]
        entry = {
            "n": len(idx),
            "dgb_success": float(theirs[idx].mean()),
            "dgb_pen_mm": float(np.nanmean(their_pen[idx])),
        }
        for name in args.protocols:
            ours = judged[name]["ok"][idx]
            agree = float((ours == theirs[idx]).mean())
            k = kappa(ours, theirs[idx])
            row += [ours.mean(), agree, k]
            entry[name] = {
                "success": float(ours.mean()),
                "agreement": agree,
                "kappa": k,
                "ours_pass_dgb_fail": int((ours & ~theirs[idx]).sum()),
                "ours_fail_dgb_pass": int((~ours & theirs[idx]).sum()),
                "pen_mm": float(np.nanmean(judged[name]["pen"][idx])),
                "contact_pen_mm": float(np.nanmean(judged[name]["cpen"][idx])),
            }
        rows.append(row)
        table[o] = entry
    print_table(cols, rows, title=f"DexGraspBench's evaluator and evograsp's judges: {label} ({len(grasps)} grasps)")
    out = args.out or RESULTS / f"dexgraspbench_{label}.json"
    result = {
        "label": label,
        "source": [p.name for p in args.grasps] if args.grasps else "DexGraspBench grasp folder " + grasp_dir.name,
        # what made the grasps, as each source file records it (the model; the ranking that kept them)
        "made_by": [
            json.loads(m)
            for m in sorted(
                {json.dumps({k: GraspSet.load(p).info.get(k) for k in ("model", "ranking")}) for p in args.grasps or []}
            )
        ],
        "waypoints": waypoints,
        "dexgraspbench": {"commit": _commit(dgb_root), **timing},
        # each as it judges this hand (its own servo and mount constants, where it has them: Protocol.for_hand)
        "protocols": {n: get_protocol(n).for_hand(get_hand(args.hand)).to_json() for n in args.protocols},
        "table": table,
        "grasps": [
            {
                "index": i,
                "file": files[i],
                "object": objects[i],
                "dgb_success": bool(theirs[i]),
                "dgb_pen_mm": None if np.isnan(their_pen[i]) else float(their_pen[i]),
                **{n: {"success": bool(judged[n]["ok"][i]), "reason": judged[n]["reasons"][i]} for n in args.protocols},
            }
            for i in range(len(grasps))
        ],
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    text = jsonio.dumps(result, indent=1, default=lambda x: x.item())  # numpy scalars as numbers
    text = text.replace(str(run.parent), "<run-dir>").replace(str(dgb_root), "<dgb-root>")  # no machine paths
    out.write_text(text + "\n")
    print(f"wrote {out}")


def _commit(root: Path) -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True).stdout.strip()
    except OSError:
        return None


if __name__ == "__main__":
    main()
