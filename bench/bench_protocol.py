"""Calibration of the shake-test protocols on real grasps and on broken copies of them, for any hand.

    python bench/bench_protocol.py [--protocols v1 v2] [--per-object 8] [--dexgraspnet 0]
                                   [--set v2:squeeze_torque=0.3 ...] [--cases real in2 away5 ...] [--out FILE]
    python bench/bench_protocol.py --hand leap --grasps RUN/grasps.safetensors [--per-object 8] [...]

Sets (ShadowHand): the MultiDex test ground truth (``--per-object`` grasps of each of the 10 test objects; 0:
all 1,377) and the DexGraspNet sample (its 5 scales; ``--dexgraspnet`` grasps per scale, 0: all 246). Any
hand: ``--grasps FILE`` (repeatable), canonical grasp files of ``--hand`` (for LEAP and Allegro, a
``data synth`` run's ``grasps.safetensors``: grasps that passed the judge when made; ``--per-object`` of
each object). ``--hand`` other than the ShadowHand has no published datasets: ``--grasps`` is its sets.
Cases, each a copy of the real grasps:

* ``real``: as published (or as synthesised);
* ``in2``: the whole hand moved 2 cm along root → object centre (into the object);
* ``away5`` / ``away10``: moved 5 / 10 cm along object centre → palm centre (off the object);
* ``open``: every finger joint at its open angle (0 for the ShadowHand; the hand's ``open_joints``) at
  the grasp's wrist pose;
* ``random``: a random rotation and random joint angles with the palm 2 cm off a random surface point.

The palm is the body every fingertip hangs from (the ShadowHand's ``robot0:palm``; LEAP's and Allegro's
root, ``palm``); its centre in the root frame is the ShadowHand's constant (0, 0, 0.29) m and, for
another hand, the mean of that body's surface points with the joints at 0.

Prints Suc.6 (and the simulation's own verdict before the admissibility gate) per protocol, set and
case, and writes ``bench/results/protocol.json``. ``--set NAME:field=value`` evaluates a variant of
protocol NAME (e.g. ``v2:max_penetration=0.004``); each variant gets its own version string.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
CASES = ("real", "in2", "away5", "away10", "open", "random")
#: m, root frame: a palm centre measured by hand for the ShadowHand (kept: its numbers stay what they were)
PALM_CENTRE = {"shadow": (0.0, 0.0, 0.29)}


def _centre(obj):
    return obj.points.double().mean(0)


def palm_body(hand) -> int:
    """The tree index of the body every fingertip hangs from (the deepest common ancestor)."""
    parent = hand.tree.parent
    chains = []
    for name in hand.description.fingertip_bodies:
        i, chain = hand.body_names.index(name), []
        while i >= 0:
            chain.append(i)
            i = parent[i]
        chains.append(chain[::-1])
    common = 0
    for column in zip(*chains):
        if len(set(column)) > 1:
            break
        common = column[0]
    return common


def palm_centre(hand):
    """The palm's centre in the root frame (see the module docstring)."""
    import torch

    if hand.name in PALM_CENTRE:
        return torch.tensor(PALM_CENTRE[hand.name], dtype=torch.float64)
    zero = torch.zeros(1, hand.pose_dim, dtype=torch.float64)
    zero[0, 3] = zero[0, 7] = 1.0
    k = palm_body(hand)
    pts = hand.surface_points(zero)[0][hand.surface.body.to(hand.device) == k]
    return pts.mean(0)


def broken(case: str, obj, poses, seed: int = 0, hand_name: str = "shadow"):
    """A copy of ``poses`` (N, 9 + J) of the hand ``hand_name`` broken the way ``case`` says (see the module
    docstring)."""
    import torch

    from evograsp.hand import load_hand
    from evograsp.pose import make_pose

    hand = load_hand(dtype=torch.float64, hand=hand_name)
    desc = hand.description
    p = poses.clone().double()
    if case == "real":
        return p
    if case.startswith("in"):  # along forearm root → object centre
        inward = _centre(obj) - p[:, :3]
        p[:, :3] += float(case[2:]) / 100.0 * inward / inward.norm(dim=1, keepdim=True)
        return p
    if case.startswith("away"):  # along object centre → palm centre
        palm = hand.link_frames(p)[1][:, palm_body(hand)]  # the ShadowHand's: body 2, robot0:palm
        out = palm - _centre(obj)
        p[:, :3] += float(case[4:]) / 100.0 * out / out.norm(dim=1, keepdim=True)
        return p
    if case == "open":
        w = desc.wrist_joints
        p[:, 9 + w :] = torch.tensor(desc.open_joints[w:], dtype=torch.float64)
        return p
    if case == "random":
        g = torch.Generator().manual_seed(seed)
        n = len(p)
        q, _ = torch.linalg.qr(torch.randn(n, 3, 3, generator=g, dtype=torch.float64))
        q = q * torch.sign(torch.det(q))[:, None, None]  # a proper rotation
        lo, hi = hand.joint_lower, hand.joint_upper
        joints = lo + (hi - lo) * torch.rand(n, hand.num_joints, generator=g, dtype=torch.float64)
        surf = obj.points.double()[torch.randint(len(obj.points), (n,), generator=g)]
        palm = palm_centre(hand)  # palm centre in the root frame
        normal = torch.tensor(desc.palm_normal, dtype=torch.float64)
        t = surf - (q @ (palm + 0.02 * normal))  # the palm centre 2 cm off the point, facing it or not
        return make_pose(t, q, joints)
    raise ValueError(f"unknown case {case}")


def _protocols(names: list[str], sets: list[str]):
    from evograsp.sim import get_protocol
    from evograsp.sim.protocol import protocol_variant

    out = {n: get_protocol(n) for n in names}
    for s in sets:
        p = protocol_variant(s)
        out[p.version] = p
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-root", type=Path, default=None)
    ap.add_argument("--protocols", nargs="*", default=["v1", "v2"])
    ap.add_argument("--set", dest="sets", action="append", default=[],
                    help="NAME:field=value[,field=value...]: a variant of protocol NAME")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    ap.add_argument("--per-object", type=int, default=8, help="MultiDex test grasps per object (0: all)")
    ap.add_argument("--dexgraspnet", type=int, default=0, help="DexGraspNet grasps per scale (0: all)")
    ap.add_argument("--datasets", nargs="*", default=None,
                    help="multidex and/or dexgraspnet (ShadowHand; default: both, none with --grasps)")
    ap.add_argument("--hand", default="shadow", help="shadow, leap or allegro (the --grasps files' hand)")
    ap.add_argument("--grasps", type=Path, action="append", default=[],
                    help="a canonical grasp file of --hand as one more set (repeatable)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", type=Path, default=RESULTS / "protocol.json")
    args = ap.parse_args(argv)

    import numpy as np
    import torch

    from evograsp.benchmarks.common import machine, multidex_root
    from evograsp.console import write_json
    from evograsp.data import GraspSet, load_dataset
    from evograsp.data.format import check_hand
    from evograsp.hand import get_hand
    from evograsp.objects import load_object
    from evograsp.paths import find_data
    from evograsp.sim import evaluate_object

    protocols = _protocols(args.protocols, args.sets)
    hand = get_hand(args.hand).name
    datasets = args.datasets if args.datasets is not None else ([] if args.grasps else ["multidex", "dexgraspnet"])
    sets = {}
    for f in args.grasps:
        gs = check_hand(GraspSet.load(f), hand, f)
        sets[f"grasps:{f.parent.name or f.stem}"] = gs.first_per_object(args.per_object) if args.per_object else gs
    if "multidex" in datasets:
        sets["multidex"] = load_dataset("multidex", multidex_root(args.data_root), split="test", limit=args.per_object or None)
    if "dexgraspnet" in datasets:
        root = (args.data_root / "dexgraspnet_sample") if args.data_root else find_data("dexgraspnet_sample")
        sets["dexgraspnet"] = load_dataset("dexgraspnet", root, limit=args.dexgraspnet or None)
    for set_name, gs in sets.items():  # the datasets are ShadowHand grasps: another --hand needs --grasps
        check_hand(gs, hand, set_name)
    rows, table = [], []
    for set_name, gs in sets.items():
        objects = [load_object(o.mesh, o.scale, name=o.name) for o in gs.objects]
        for case in args.cases:
            per_obj = [(o, broken(case, o, gs.poses[gs.indices_of(k)], seed=k, hand_name=hand))
                       for k, o in enumerate(objects) if len(gs.indices_of(k))]
            for pname, proto in protocols.items():
                t0 = time.perf_counter()
                res = [evaluate_object(o, p, protocol=proto, workers=args.workers, progress=False, hand=hand)
                       for o, p in per_obj]
                cat = lambda a: np.concatenate([getattr(r, a) for r in res])  # noqa: E731
                cpu = sum(r.sim_seconds for r in res)
                n = len(cat("suc6"))
                finite = lambda x: x[np.isfinite(x)]  # noqa: E731
                row = {
                    "set": set_name, "hand": hand, "case": case, "protocol": pname, "grasps": n,
                    "suc6": float(cat("suc6").mean()), "suc1": float(cat("suc1").mean()),
                    "suc6_ungated": float(cat("sim_suc6").mean()), "admissible": float(cat("admissible").mean()),
                    "held": float(cat("squeeze_held").mean()),
                    "pen_mm_mean": float(finite(cat("pen_mm")).mean()), "pen_mm_median": float(np.median(finite(cat("pen_mm")))),
                    "pen_mm_p90": float(np.percentile(finite(cat("pen_mm")), 90)),
                    "approach_drift_mm": float(np.median(finite(cat("approach_drift_mm")))) if len(finite(cat("approach_drift_mm"))) else None,
                    "squeeze_drift_mm": float(np.median(finite(cat("squeeze_drift_mm")))) if len(finite(cat("squeeze_drift_mm"))) else None,
                    "unstable": int(cat("unstable").sum()), "grasps_per_cpu_s": n / cpu if cpu else None,
                    "wall_s": time.perf_counter() - t0,
                    "per_object": {r.name: float(r.suc6.mean()) for r in res},
                    "verdicts": cat("suc6").astype(int).tolist(),
                }  # fmt: skip
                rows.append(row)
                line = (f"{set_name:12s} {case:7s} {pname:28s} n={n:4d} Suc.6 {row['suc6']:.3f} (sim {row['suc6_ungated']:.3f}, "
                        f"adm {row['admissible']:.2f}, held {row['held']:.2f}) pen med {row['pen_mm_median']:.1f} "
                        f"drift app {row['approach_drift_mm'] or 0:.1f} sq {row['squeeze_drift_mm'] or 0:.1f} mm  "
                        f"{row['grasps_per_cpu_s'] or 0:.1f} g/cpu-s")  # fmt: skip
                print(line, flush=True)
                table.append(line)
    data = {"benchmark": "protocol", "hand": hand, "grasps": [str(f) for f in args.grasps], "protocols": {k: v.for_hand(get_hand(hand)).to_json() for k, v in protocols.items()}, "rows": rows,
            "per_object": args.per_object, "dexgraspnet_per_scale": args.dexgraspnet, "machine": machine()}  # fmt: skip
    write_json(args.out, data)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
