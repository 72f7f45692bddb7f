"""Grasps written for other tools with the waypoints the judge executes (one source of truth).

A protocol that executes three waypoints (pre-grasp, grasp, squeeze) gives a grasp without its own the
ones of :func:`evograsp.sim.pregrasp.staged_waypoints`; what this module writes is exactly what such a
protocol simulates, so another tool's verdict on the file judges the same motion as ours.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
import trimesh

from evograsp.data.dexgraspbench import (
    canonical_to_qpos,
    dgb_hand,
    grasp_dict,
    processed_folder_of,
    save_grasp_dict,
    scale_folder,
    write_object_folder,
)


def export_dexgraspbench(grasps, out: str | Path, protocol=None, progress: bool = True) -> dict:
    """Write a grasp set in DexGraspBench's layout under ``out`` and return the index: its hand's (the
    ShadowHand, LEAP or Allegro: :data:`evograsp.data.dexgraspbench.DGB_HANDS`), for its ``hand=<name>``.

    The pre-grasp and squeeze are the grasp's own (extras ``pregrasp`` / ``squeeze``) or, for a grasp
    without them, the ones ``protocol`` executes (:func:`evograsp.sim.pregrasp.staged_waypoints`). An
    object whose mesh lies in a DexGraspBench object folder is referenced there; any other is written as
    one under ``out/_objects/`` from the convex pieces the judge simulates. ``out/index.json`` maps
    every grasp, in file order, to its file."""
    from evograsp.console import progress as progress_bar
    from evograsp.hand import load_hand
    from evograsp.objects import load_object
    from evograsp.paths import atomic_write_text
    from evograsp.sim.pregrasp import staged_waypoints
    from evograsp.sim.protocol import get_protocol

    spec = dgb_hand(grasps.hand)  # a hand DexGraspBench lacks is refused before anything is written
    proto = get_protocol(protocol)
    out = Path(out)
    hand = load_hand(dtype=torch.float64, hand=spec.hand)
    own = "pregrasp" in grasps.extras and "squeeze" in grasps.extras
    entries: list[dict | None] = [None] * len(grasps)
    next_id: dict[Path, int] = {}
    bar = progress_bar(total=len(grasps), desc="export dexgraspbench", unit="grasp") if progress else None
    try:
        for k, ref in enumerate(grasps.objects):
            idx = grasps.indices_of(k)
            if not len(idx):
                continue
            poses = grasps.poses[idx].to(torch.float64)
            folder = processed_folder_of(ref.mesh) if ref.mesh else None
            g = None
            if folder is not None:
                obj_path, scale, name = str(folder), ref.scale, folder.name
            else:
                g = load_object(ref.mesh, ref.scale, name=ref.name)
                name = "".join(c if c.isalnum() or c in "-_." else "_" for c in ref.name)
                folder = out / "_objects" / name
                volume = float(sum(abs(trimesh.Trimesh(v, f, process=False).volume) for v, f in g.convex_parts))
                write_object_folder(folder, g.convex_parts, volume)
                obj_path, scale = str(folder.resolve()), 1.0
            if own:
                pre = grasps.extras["pregrasp"][idx].to(torch.float64)
                sq = grasps.extras["squeeze"][idx].to(torch.float64)
            else:
                if g is None:
                    g = load_object(ref.mesh, ref.scale, name=ref.name)
                pre, sq = staged_waypoints(hand, poses, g.sdf, proto)
            qp = {"pregrasp_qpos": canonical_to_qpos(pre, spec.hand), "grasp_qpos": canonical_to_qpos(poses, spec.hand)}
            qp["squeeze_qpos"] = canonical_to_qpos(sq, spec.hand)
            target = out / name / scale_folder(scale)
            target.mkdir(parents=True, exist_ok=True)
            for row, i in enumerate(idx.tolist()):
                n = next_id.get(target, 0)
                next_id[target] = n + 1
                path = target / f"{n}.npy"
                save_grasp_dict(path, grasp_dict(obj_path, scale, {key: v[row] for key, v in qp.items()}))
                entries[i] = {"index": i, "object": ref.name, "file": str(path.relative_to(out))}
                if bar is not None:
                    bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    index = {
        "format": "evograsp.dexgraspbench-export/1",
        "hand": spec.hand,
        "dexgraspbench_hand": spec.config,  # its hand=<config> (config/hand/<config>.yaml)
        "protocol": proto.version,
        "waypoints": "the grasps' own" if own else f"protocol {proto.version}'s rule",
        "grasps": [e for e in entries if e is not None],
    }
    atomic_write_text(out / "index.json", json.dumps(index, indent=1))
    return index
