"""Sanity statistics of a converted dataset: penetration, contacts, joint-limit violations."""

from __future__ import annotations

import torch

from evograsp.console import progress
from evograsp.data.format import GraspSet
from evograsp.hand import load_hand
from evograsp.objects import load_object
from evograsp.physics import contact_count, penetration_mm

MIN_CONTACTS = 3


def _stats(pen: torch.Tensor, contacts: torch.Tensor, viol: torch.Tensor) -> dict:
    return {
        "num_grasps": len(pen),
        "penetration_mm_median": float(pen.median()) if len(pen) else float("nan"),
        "penetration_mm_p95": float(torch.quantile(pen, 0.95)) if len(pen) else float("nan"),
        "contact_ratio": float((contacts >= MIN_CONTACTS).float().mean()) if len(pen) else float("nan"),
        "limit_violations": int((viol > 1e-6).sum()),
        "limit_violation_max_rad": float(viol.max()) if len(viol) else 0.0,
    }


def check_grasps(grasps: GraspSet, batch: int = 512) -> dict:
    """Per object and overall: grasp count, median / 95th-percentile max penetration (mm), share of
    grasps with ≥ 3 contact candidates within 5 mm, joint-limit violations (before clamping)."""
    hand = load_hand(hand=grasps.hand)  # the set's own hand (a LEAP file has 25-number poses)
    viol_all = grasps.extras.get("limit_violation", torch.zeros(len(grasps)))
    objects, pens, cons, viols = {}, [], [], []
    for k in progress(range(len(grasps.objects)), desc="checking objects", unit="obj"):
        idx = grasps.indices_of(k)
        if len(idx) == 0:
            continue
        ref = grasps.objects[k]
        obj = load_object(ref.mesh, ref.scale, name=ref.name)
        pen, con = [], []
        with torch.no_grad():
            for s in range(0, len(idx), batch):
                p = grasps.poses[idx[s : s + batch]]
                pen.append(penetration_mm(hand, p, obj.sdf))
                con.append(contact_count(hand, p, obj.sdf))
        pen, con, viol = torch.cat(pen), torch.cat(con), viol_all[idx]
        objects[ref.name] = _stats(pen, con, viol)
        pens.append(pen), cons.append(con), viols.append(viol)
    overall = _stats(torch.cat(pens), torch.cat(cons), torch.cat(viols))
    overall["num_objects"] = len(objects)
    overall["objects"] = objects
    overall["skipped_objects"] = grasps.info.get("skipped_objects", [])
    return overall
