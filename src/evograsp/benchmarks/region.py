"""A region preference: evolving away from a forbidden sphere on each object, where the starting model's
grasps touch it most; the share of held-out grasps touching it per round, and their Suc.6."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import torch

from evograsp.benchmarks.common import Table, machine, models_hand, protocol_version, save_result
from evograsp.benchmarks.evolution import evolve_objects, seed_runs, seed_summary, sim_source
from evograsp.benchmarks.plots import plot_curves
from evograsp.evolution import EvolveConfig, Region, RegionPreference, sim_evaluator, touches_region
from evograsp.models import GraspModel
from evograsp.objects import GraspObject
from evograsp.physics.terms import CONTACT_TOLERANCE
from evograsp.sampling import GraspSampler


def forbidden_region(cm: str, obj: GraspObject, radius: float = 0.025, num: int = 64, seed: int = 0) -> Region:
    """A sphere on the object's surface where the starting model's grasps touch it most (so there is
    something to unlearn): the cloud point with the most hand contacts within ``radius`` (the model's hand)."""
    from evograsp.hand import load_hand

    model = GraspModel.from_pretrained(cm)
    res = GraspSampler.raw(model).sample(obj, num, steps=4, guided=True, seed=seed)
    pts = load_hand(hand=model.config.hand).surface_points(res.poses).detach()
    contact = pts[obj.sdf(pts).detach() < CONTACT_TOLERANCE]
    if len(contact) == 0:
        c = obj.points[0]
    else:
        counts = (torch.cdist(obj.points, contact) < radius).sum(-1)
        c = obj.points[int(counts.argmax())]
    return Region.sphere(c, radius)


def region_benchmark(
    cm: str,
    objects: list[GraspObject],
    out: Path,
    cfg: EvolveConfig | None = None,
    workers: int | None = None,
    protocol=None,
    seeds: list[int] | None = None,
) -> dict:
    """A region preference: the share of held-out grasps touching a forbidden region per round (and
    Suc.6); with several ``seeds`` means over seeds, their standard errors and each seed's change.
    Always per object, whatever ``cfg.mode``: each object has a region of its own."""
    cfg = replace(cfg or EvolveConfig(), mode="per-object")
    hand = models_hand(cm)  # the held-out grasps are judged and touch the region as this hand's
    regions = {o.name: forbidden_region(cm, o) for o in objects}

    def evaluator_for(obj):
        sim = sim_evaluator(protocol, workers=workers, hand=hand)
        region = regions[obj.name]

        def evaluate(o, poses):
            return {**sim(o, poses), "touching": touches_region(o, poses, region, hand=hand).float()}

        return evaluate

    def one(c: EvolveConfig, folder: Path) -> dict[str, list[dict]]:
        return evolve_objects(
            cm,
            objects,
            c,
            folder,
            lambda o: RegionPreference(regions[o.name], sim_source(c, protocol, workers)),
            evaluator_for,
            desc=f"region preference seed {c.seed}",
        )

    runs = seed_runs(seeds, cfg, Path(out) / "region", one)
    summ = seed_summary(runs, {"touching": "eval_touching", "suc6": "eval_suc6", "pen_mm": "eval_pen_mm"})
    touch, suc = summ["touching"], summ["suc6"]
    drops = [1 - c[-1] / max(c[0], 1e-9) for c in (summ["per_seed"][str(s)]["touching"] for s in summ["seeds"])]
    data = {
        "benchmark": "region",
        "protocol": protocol_version(protocol),
        "hand": hand,
        "config": cfg.to_dict(),
        "objects": [o.name for o in objects],
        "regions": {k: {"centre": v.centre, "radius": v.radius} for k, v in regions.items()},
        "touching": touch,
        "suc6": suc,
        "pen_mm": summ["pen_mm"],
        "touching_drop_relative": 1 - touch[-1] / max(touch[0], 1e-9),
        "suc6_change": suc[-1] - suc[0],
        "touching_se": summ["touching_se"],
        "suc6_se": summ["suc6_se"],
        "touching_drop_relative_per_seed": drops,
        "suc6_change_per_seed": summ["suc6_change_per_seed"],
        "suc6_change_se": summ["suc6_change_se"],
        "pen_change_mm": summ["pen_mm_change_mean"],
        "seeds": summ["seeds"],
        "per_object": runs[0][1],
        "per_seed": summ["per_seed"],
        "machine": machine(),
    }
    rows = [[r, touch[r], summ["touching_se"][r], suc[r], summ["suc6_se"][r]] for r in range(len(touch))]
    save_result(
        out,
        "region",
        data,
        [
            Table(
                "Region preference: share of held-out grasps touching the forbidden region "
                f"(mean over {len(objects)} objects and {len(summ['seeds'])} seed(s), ± SE over seeds)",
                ["round", "touching", "± SE", "Suc.6", "± SE"],
                rows,
            ),
            Table(
                "Region preference: change after the last round, per seed",
                ["seed", "touching drop (relative)", "Suc.6 change"],
                [[s, d, c] for s, d, c in zip(summ["seeds"], drops, summ["suc6_change_per_seed"])],
            ),
        ],
    )
    plot_curves({"touching the region": touch, "Suc.6": suc}, "share", Path(out) / "region.png")
    return data
