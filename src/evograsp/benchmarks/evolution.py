"""How the evolution benchmarks evolve (default protocol unless ``protocol=``): the objects of a benchmark
evolved from one model, over one or several seeds, and the per-round curves summarised over objects and
seeds. The benchmarks themselves live beside it, one idea a module: the evolution curve (paper Fig. 3,
:mod:`~evograsp.benchmarks.evolution_curve`), the degraded model (Fig. 6, :mod:`~evograsp.benchmarks.degraded`),
a region preference (:mod:`~evograsp.benchmarks.region`), the hyperparameter table in small
(:mod:`~evograsp.benchmarks.hyper`) and one round's time split (:mod:`~evograsp.benchmarks.round_timing`);
their objects in :mod:`~evograsp.benchmarks.evolution_objects`.

Each object evolves its own adapter (per-object mode) or all share one (dataset mode); every round is
judged on a held-out sample drawn with seeds of its own, never on the grasps it trained on.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from evograsp.evolution import EvolveConfig, SimPreference, evolve_runs, plan_runs
from evograsp.objects import GraspObject


def seed_stats(values) -> tuple[float, float]:
    """(mean, standard error of the mean) of per-seed values (SE 0 for one seed)."""
    v = np.asarray(list(values), dtype=np.float64)
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0


def evolve_objects(
    base: str,
    objects: list[GraspObject],
    cfg: EvolveConfig,
    out: Path,
    source_for,
    evaluator_for,
    fresh: bool = True,
    desc: str = "",
) -> dict[str, list[dict]]:
    """Per-round logs per object name. In dataset mode (``cfg.mode``: an object-independent source and
    evaluator) each object's log is the shared run's with that object's held-out means as ``eval_*``."""
    plans = plan_runs(objects, cfg.mode, out, nested=True)
    results = evolve_runs(
        base,
        plans,
        cfg,
        lambda plan: source_for(plan.objects[0]),
        lambda plan: evaluator_for(plan.objects[0]),
        fresh=fresh,
        desc=desc or "evolving objects",
    )
    if cfg.mode == "dataset":
        (log,) = (res.records for res in results)

        def of(r: dict, name: str) -> dict:
            own = r.get("eval_objects", {}).get(name) or {k[5:]: v for k, v in r.items() if k.startswith("eval_")}
            return {
                **{k: v for k, v in r.items() if not k.startswith("eval_")},
                **{f"eval_{k}": v for k, v in own.items()},
            }

        return {o.name: [of(r, o.name) for r in log] for o in objects}
    return {res.plan.objects[0].name: res.records for res in results}


def mean_curve(logs: dict[str, list[dict]], key: str) -> list[float]:
    """Per round, the mean over objects of ``key``; NaN for a round without it (eval_every > 1). Records
    are matched by their ``round``, not their place in the log: a resumed run's log need not be in order."""
    by_round = [{rec.get("round", i): rec for i, rec in enumerate(v)} for v in logs.values()]
    rounds = min(len(v) for v in by_round)
    out = []
    for r in range(rounds):
        vals = [log[r][key] for log in by_round if r in log and log[r].get(key) is not None]
        out.append(float(np.mean(vals)) if vals else float("nan"))
    return out


def sim_source(cfg: EvolveConfig, protocol=None, workers: int | None = None) -> SimPreference:
    """The shake-test preference of a configuration (its label rule and top k)."""
    return SimPreference(
        top_k=cfg.top_k, protocol=protocol, workers=workers, rule=cfg.labels, depth_weight=cfg.depth_weight
    )


def seed_runs(seeds, cfg: EvolveConfig, run_dir: Path, one) -> list[tuple[int, dict[str, list[dict]]]]:
    """(seed, per-object logs) of each seed: ``one(cfg, folder)`` runs one; a single seed (or None: the
    configuration's own) keeps the run folders where they always were, several go to ``seed_<s>/``."""
    seeds = [cfg.seed] if not seeds else list(seeds)
    if len(seeds) == 1:
        return [(seeds[0], one(replace(cfg, seed=seeds[0]), run_dir))]
    return [(s, one(replace(cfg, seed=s), run_dir / f"seed_{s}")) for s in seeds]


def seed_summary(runs, keys: dict[str, str]) -> dict:
    """Per round means over seeds (and standard errors) of each ``{name: log key}``, each seed's curve,
    and each seed's change from round 0 to the last round with its mean and standard error."""
    out: dict = {"seeds": [s for s, _ in runs]}
    per_seed = {str(s): {n: mean_curve(logs, k) for n, k in keys.items()} for s, logs in runs}
    for n in keys:
        curves = np.array([per_seed[str(s)][n] for s, _ in runs])
        out[n] = [float(x) for x in curves.mean(0)]
        out[f"{n}_se"] = [seed_stats(c)[1] for c in curves.T]
        changes = curves[:, -1] - curves[:, 0]
        out[f"{n}_change_per_seed"] = [float(c) for c in changes]
        out[f"{n}_change_mean"], out[f"{n}_change_se"] = seed_stats(changes)
    out["per_seed"] = {s: {**v, "per_object": logs} for (s, v), (_, logs) in zip(per_seed.items(), runs)}
    return out
